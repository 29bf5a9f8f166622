"""The scene (pipeline.report.scene): arms from the forward kinematics, object, contacts and
friction cones; and the report's scene figure beside each case figure."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import systems as S
from matplotlib.patches import Circle, Rectangle

from pipeline.config.load import load_sweep
from pipeline.errors import InputError
from pipeline.report import build_report
from pipeline.report.scene import CONE_LENGTH, draw_scene
from pipeline.sweep.runner import run_sweep

SPECS = {"I": S.case_I_spec(0.3, 0.7), "II": S.case_II_spec(0.1, 0.9), "III": S.case_III_spec()}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def drawn(spec, **kw) -> tuple[dict, plt.Axes]:
    _, ax = plt.subplots()
    assert draw_scene(ax, spec, **kw) is ax
    return {ln.get_gid(): ln.get_xydata() for ln in ax.get_lines() if ln.get_gid()}, ax


def planar_fk(robot) -> np.ndarray:
    """Joint positions (n + 1, 2), base first, by hand: link k points along the cumulative
    angle q_1 + ... + q_k, and the base sits where the tip lands on the contact point."""
    joints = [np.zeros(2)]
    angle = 0.0
    for length, q in zip(robot.length, robot.q_deg):
        angle += math.radians(q)
        joints.append(joints[-1] + length * np.array([math.cos(angle), math.sin(angle)]))
    joints = np.array(joints)
    return joints - joints[-1] + np.asarray(robot.point)


def random_specs(n: int = 6):
    rng = np.random.default_rng(11)
    return [S.random_spec(rng, m=int(rng.integers(2, 4)), n_links=(2, 5)) for _ in range(n)]


@pytest.mark.parametrize("spec", list(SPECS.values()) + random_specs(),
                         ids=list(SPECS) + [f"random-{k}" for k in range(6)])
def test_links_follow_the_planar_forward_kinematics(spec):
    lines, _ = drawn(spec)
    for i, robot in enumerate(spec.robots, 1):
        arm = lines[f"arm-{i}"]
        assert arm.shape == (robot.n_links + 1, 2)
        np.testing.assert_allclose(arm, planar_fk(robot), rtol=0, atol=1e-12)
        np.testing.assert_allclose(arm[-1], robot.point, rtol=0, atol=1e-12)   # tip on contact
        steps = np.linalg.norm(np.diff(arm, axis=0), axis=1)
        np.testing.assert_allclose(steps, robot.length, rtol=1e-12)            # rigid links
        np.testing.assert_array_equal(lines[f"contact-{i}"], [robot.point])


@pytest.mark.parametrize("name", list(SPECS))
def test_cones_open_atan_mu_about_the_inward_normal(name):
    spec = SPECS[name]
    lines, ax = drawn(spec)
    (body,) = [p for p in ax.patches if p.get_gid() == "object"]
    h = body.get_width() / 2
    for i, robot in enumerate(spec.robots, 1):
        lo, apex, hi = lines[f"cone-{i}"]
        np.testing.assert_allclose(apex, robot.point, atol=1e-15)
        ang = [math.degrees(math.atan2(*(e - apex)[::-1])) for e in (lo, hi)]
        half = math.degrees(math.atan(robot.mu))
        for got, want in zip(ang, (robot.normal_deg - half, robot.normal_deg + half)):
            assert math.isclose((got - want + 180) % 360 - 180, 0, abs_tol=1e-9)
        for e in (lo, hi):                  # edges of the object's size, pointing into it
            assert np.linalg.norm(e - apex) == pytest.approx(CONE_LENGTH * h, rel=1e-12)
        inward = np.asarray(robot.point) + 1e-3 * np.array(
            [math.cos(math.radians(robot.normal_deg)), math.sin(math.radians(robot.normal_deg))])
        assert np.max(np.abs(inward)) < h


def test_the_object_reaches_the_farthest_contact():
    spec = SPECS["III"]
    _, ax = drawn(spec)
    (box,) = [p for p in ax.patches if isinstance(p, Rectangle) and p.get_gid() == "object"]
    assert box.get_xy() == (-0.5, -0.5) and box.get_width() == box.get_height() == 1.0
    _, ax = drawn(spec, shape="circle")
    (disc,) = [p for p in ax.patches if isinstance(p, Circle) and p.get_gid() == "object"]
    assert disc.get_radius() == pytest.approx(0.5) and tuple(disc.center) == (0, 0)


def test_unknown_shape_lists_the_shapes():
    with pytest.raises(InputError, match="'ellipse'.*box, circle"):
        drawn(SPECS["I"], shape="ellipse")


CONFIG = """\
name: scene-test
samples: {planar: 12, spatial: 0, sections: 0}
parallel: {workers: 1, batch_size: 2}
sweep:
  policy: [class_C]
systems:
  s:
""" + S.case_I_yaml(mu=0.5) + """
report:
  figures:
    - {id: "Fig. A", system: s, policy: class_C}
"""


def test_report_draws_the_scene_next_to_each_case_figure(tmp_path: Path):
    (tmp_path / "sweep.yaml").write_text(CONFIG)
    run_sweep(load_sweep(tmp_path / "sweep.yaml"), out_dir=tmp_path / "data", workers=1,
              progress=False)
    out = build_report(tmp_path / "data", tmp_path / "report")
    assert (out / "figures" / "fig-a-scene.png").is_file()
    assert (out / "figures" / "fig-a-scene.pdf").is_file()
    md = (out / "index.md").read_text()
    case_at, scene_at = md.index("(figures/fig-a.png)"), md.index("(figures/fig-a-scene.png)")
    assert case_at < scene_at                                  # right after the case figure
    assert "Notes" not in md                                   # no figure failed


def test_five_robots_are_drawn_in_five_colours():
    """Each arm of a five-robot system has a colour of its own, its cone the same (the
    palette had four colours, so robot 5 was drawn in robot 1's, planar and spatial)."""
    from matplotlib.colors import to_hex
    spec = S.random_spec(np.random.default_rng(5), m=5, n_links=(2, 3))
    _, ax = drawn(spec)
    arms = {ln.get_gid(): to_hex(ln.get_color()) for ln in ax.get_lines()
            if (ln.get_gid() or "").startswith(("arm-", "cone-"))}
    assert len({arms[f"arm-{i}"] for i in range(1, 6)}) == 5
    assert all(arms[f"cone-{i}"] == arms[f"arm-{i}"] for i in range(1, 6))
