"""The notebook API: Case.__repr__, Case.plot and pipeline.load."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
import systems as S
from matplotlib.axes import Axes

import pipeline
from pipeline.config.load import load_sweep
from pipeline.errors import DatasetError, InputError
from pipeline.mechanics.case import Case
from pipeline.storage.schema import (
    META_CONFIG_YAML,
    META_SCHEMA_VERSION,
    SCHEMA_VERSION,
    TABLES,
)
from pipeline.sweep.runner import run_sweep

ROOT = Path(__file__).resolve().parents[1]
CONFIG = """\
name: api-test
samples: {planar: 16, spatial: 0, sections: 8}
parallel: {workers: 1, batch_size: 2}
sweep:
  policy: [class_B, optimal_force]
  mu: [[0.5, 0.5], [0.3, 0.7]]
systems:
  s:
""" + S.case_I_yaml()


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def lines_by_gid(ax: Axes) -> dict:
    return {ln.get_gid(): ln for ln in ax.get_lines() if ln.get_gid()}


def circle(n: int, kind: str) -> np.ndarray:
    """The n directions t_k = 2 pi k / n of a section: (N, 3)."""
    t = 2 * np.pi * np.arange(n) / n
    c, s, z = np.cos(t), np.sin(t), np.zeros(n)
    return np.column_stack({"planar": [c, s, z], "ax_alpha": [c, z, s],
                            "ay_alpha": [z, c, s]}[kind])


# ------------------------------------------------------------------------------------ repr

def test_repr_names_the_case_and_computes_nothing():
    case = Case(S.case_I_spec(0.3, 0.7, policy="class_C"))
    text = repr(case)
    for part in ("'case-I'", "policy=class_C", "torque_norm=l2", "balance=force", "robots=2",
                 "mu=(0.3, 0.7)"):
        assert part in text, text
    assert "class_b_pusher" not in text                 # class_B options only for class_B
    assert "area" not in text and "volume" not in text
    assert "_section" not in vars(case) and "_volume" not in vars(case)   # nothing computed


def test_repr_shows_the_results_once_computed():
    case = Case(S.case_I_spec(policy="class_B"))
    assert "class_b_pusher=best" in repr(case) and "class_b_squeeze=contact_line" in repr(case)
    area = case.area()
    text = repr(case)
    assert f"area={area:.6g} m^2/s^4" in text
    assert f"pieces={len(case.pieces())}" in text
    assert "volume" not in text                         # the volume is still not computed


# ------------------------------------------------------------------------------------ plot

@pytest.mark.parametrize("policy", ["class_B", "optimal_force"])
def test_plot_planar_draws_r_times_d(policy):
    case = Case(S.case_I_spec(0.3, 0.7, policy=policy))
    fig, given = plt.subplots()
    ax = case.plot(given, kind="planar", n=90)
    assert ax is given
    line = lines_by_gid(ax)["boundary-planar"]
    xy = line.get_xydata()
    d = circle(90, "planar")
    r = case.radius(d)
    assert len(xy) == 91 and np.array_equal(xy[0], xy[-1])          # a closed loop
    np.testing.assert_allclose(xy[:-1], d[:, :2] * r[:, None], rtol=0, atol=1e-15)
    assert ax.get_aspect() == 1.0
    assert "m/s" in ax.get_xlabel() and "m/s" in ax.get_ylabel()
    ellipses = [g for g in lines_by_gid(ax) if g.startswith("ellipse-")]
    assert bool(ellipses) == (policy == "class_B")     # only the paper policies have ellipses


@pytest.mark.parametrize("kind, column", [("ax_alpha", 0), ("ay_alpha", 1)])
def test_plot_alpha_sections_draw_r_times_d(kind, column):
    case = Case(S.case_II_spec(policy="class_C"))
    ax = case.plot(kind=kind, n=60)                     # a new figure
    assert isinstance(ax, Axes)
    xy = lines_by_gid(ax)[f"boundary-{kind}"].get_xydata()
    d = circle(60, kind)
    r = case.radius(d)
    np.testing.assert_allclose(xy[:-1, 0], r * d[:, column], rtol=0, atol=1e-15)
    np.testing.assert_allclose(xy[:-1, 1], r * d[:, 2], rtol=0, atol=1e-15)
    # the extreme alpha on the section is the radius along +-alpha (t = 90, 270 deg)
    assert xy[15, 1] == pytest.approx(case.alpha_max, rel=1e-12)
    assert xy[45, 1] == pytest.approx(-case.alpha_min, rel=1e-12)
    assert "rad/s" in ax.get_ylabel()


def test_plot_scene_draws_every_arm():
    case = Case(S.case_III_spec())
    ax = case.plot(kind="scene")
    lines = lines_by_gid(ax)
    for i, robot in enumerate(case.spec.robots, 1):
        np.testing.assert_allclose(lines[f"arm-{i}"].get_xydata()[-1], robot.point, atol=1e-12)
        assert f"cone-{i}" in lines and f"contact-{i}" in lines


def test_plot_unknown_kind_lists_the_kinds():
    case = Case(S.case_I_spec())
    with pytest.raises(InputError, match="'3d'.*planar, ax_alpha, ay_alpha, scene"):
        case.plot(kind="3d")
    with pytest.raises(InputError, match="n must be an integer >= 3"):
        case.plot(kind="planar", n=2)


def test_mechanics_imports_no_matplotlib():
    code = ("import sys, pipeline, pipeline.mechanics.case; "
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported'")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": ""}, timeout=120)
    assert res.returncode == 0, res.stderr


# ------------------------------------------------------------------------------------ load

@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("api")
    (tmp / "sweep.yaml").write_text(CONFIG)
    run_sweep(load_sweep(tmp / "sweep.yaml"), out_dir=tmp / "data", workers=1, progress=False)
    return tmp / "data"


def test_load_returns_the_tables_and_the_provenance(dataset):
    ds = pipeline.load(dataset)
    for table in TABLES:
        pd.testing.assert_frame_equal(getattr(ds, table),
                                      pd.read_parquet(dataset / f"{table}.parquet"))
    assert len(ds.cases) == 4 and set(ds.cases["status"]) == {"ok"}
    assert ds.provenance[META_SCHEMA_VERSION] == SCHEMA_VERSION
    assert ds.provenance[META_CONFIG_YAML] == CONFIG
    assert ds.manifest["name"] == "api-test"
    text = repr(ds)
    assert "api-test" in text and "cases: 4 rows" in text and len(text) < 300


def test_load_rebuilds_a_case_that_plots(dataset):
    import json

    ds = pipeline.load(dataset)
    row = ds.cases.iloc[0]
    case = pipeline.case_from_dict(json.loads(row["case"]))
    assert case.area() == pytest.approx(row["area"], rel=1e-12)
    b = ds.boundary[(ds.boundary["case_id"] == row["case_id"]) & (ds.boundary["kind"] == "planar")]
    xy = lines_by_gid(case.plot(n=len(b)))["boundary-planar"].get_xydata()
    np.testing.assert_allclose(xy[:-1], b[["ax", "ay"]].to_numpy(), rtol=1e-12, atol=1e-15)


def test_load_of_a_missing_directory_raises(tmp_path):
    with pytest.raises(DatasetError, match="no such dataset directory"):
        pipeline.load(tmp_path / "nope")
