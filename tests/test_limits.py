"""Limits: the degenerate two-robot geometry (both robots pushing the same way), the case
time budget, config bombs and caps, non-finite directions, unbounded sets and solver
failures as statuses."""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
import systems as S
from test_sweep import ROOT, read_all, subprocess_env

from pipeline.config import load_sweep, parse_sweep
from pipeline.config.yaml_io import parse_yaml
from pipeline.errors import CaseTimeoutError, ConfigError, MechanicsError
from pipeline.mechanics.case import Case
from pipeline.mechanics.deadline import case_deadline
from pipeline.sweep.runner import run_sweep

# case I's arms, both contact normals at 0 deg: both robots push along +x
SAME_WAY = S.case_spec([S.robot((90, -90), (-0.5, 0.0), 0.0, 0.5),
                        S.robot((90, 90), (0.5, 0.0), 0.0, 0.5)],
                       policy="optimal_force", torque_norm="l2_per_robot")


# ---------------------------------------------------------------------------------- degenerate

def test_same_way_pushers_radii_match_the_conic_program():
    """Near theta = 0 the minimax's g' is a tiny constant on a vertex of the admissible
    polygon and steep past it (regula falsi stalled there, radii 6e-6 off): the radii now
    match the cvxpy/Clarabel program."""
    case = Case(SAME_WAY)
    ref = S.ExactReference(SAME_WAY, "force", "l2_per_robot")
    degs = np.r_[359.99839, 359.99908, 359.99976, 0.00045, 0.00114, 0.0032, 5.0, 20.0, 340.0]
    U = S.planar(degs)
    got = case.radius(U)
    want = np.array([ref.radius(u) for u in U])
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_same_way_pushers_area_is_finite_and_equals_a_simple_quadrature():
    """The section's area (it ran for minutes: every panel's estimate sat at the solver's
    noise) ends, and equals 1/2 int r^2 by composite Simpson between the region breaks."""
    case = Case(SAME_WAY)
    area = case.area()
    assert np.isfinite(area) and case.summary(volume=False)["area_error"] <= 1e-12 * area
    # r > 0 on [-atan(1/2), atan(1/2)] (the feasibility facets, where r jumps to 0: the
    # end nodes are nudged inside), 0 elsewhere; r kinks at 0, a node between two panels
    edge = np.arctan(0.5)
    t = np.linspace(-edge, edge, 4001)
    t[0], t[-1] = t[0] + 1e-13, t[-1] - 1e-13
    f = 0.5 * case.radius(np.column_stack([np.cos(t), np.sin(t), 0 * t])) ** 2
    h = t[2] - t[1]
    simpson = h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())
    assert area == pytest.approx(simpson, rel=1e-9)


# ---------------------------------------------------------------------------------- budget

def test_deadline_stops_the_computation_with_case_timeout_error():
    """A spent budget raises (here at once: 1 ns is over before the first check, where 0.01 s
    was not once the area took less); the error is a MechanicsError with status error, and
    nothing is left armed after the block."""
    case = Case(SAME_WAY)
    start = time.monotonic()
    with pytest.raises(CaseTimeoutError, match="time budget of 1e-09 s") as info:
        with case_deadline(1e-9):
            case.area()
    assert isinstance(info.value, MechanicsError) and info.value.status == "error"
    assert time.monotonic() - start < 30
    assert Case(S.case_I_spec()).area() > 0          # no budget outside the block


BUDGET_CONFIG = """\
name: budget
samples: {planar: 12}
parallel: {workers: 2, batch_size: 1, case_timeout_s: 1.0e-9}
sweep:
  policy: [class_B, optimal_force]
systems:
  s:
    torque_norm: l2_per_robot
""" + S.case_I_yaml(mu=0.5)


@pytest.mark.parametrize("backend", ["loky", "threading"])
def test_case_over_budget_is_an_error_row_and_the_sweep_goes_on(tmp_path, backend):
    path = tmp_path / "s.yaml"
    path.write_text(BUDGET_CONFIG)
    cfg = load_sweep(path)
    assert cfg.parallel.case_timeout_s == 1e-9
    summary = run_sweep(cfg, out_dir=tmp_path / "d", backend=backend, progress=False)
    assert summary.status_counts == {"error": 2}
    cases = read_all(tmp_path / "d")["cases"]
    assert cases["message"].str.contains("exceeded its time budget").all()
    assert cases["area"].isna().all()


@pytest.mark.parametrize("value", [0, -1, "10", True, None])
def test_case_timeout_must_be_a_positive_number(value):
    data = parse_yaml(BUDGET_CONFIG, source="t.yaml")
    data["parallel"]["case_timeout_s"] = value
    with pytest.raises(ConfigError, match="parallel.case_timeout_s"):
        parse_sweep(data, source="t.yaml")


def test_case_timeout_defaults_to_600_s():
    data = parse_yaml(BUDGET_CONFIG, source="t.yaml")
    del data["parallel"]["case_timeout_s"]
    assert parse_sweep(data, source="t.yaml").parallel.case_timeout_s == 600.0


# ---------------------------------------------------------------------------------- bombs, caps

def _laughs(levels: int = 9) -> str:
    """A billion-laughs chain: anchor k repeats anchor k-1 ten times (10^levels leaves)."""
    lines = ["x-l0: &l0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"x-l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 10) + "]"
              for k in range(1, levels)]
    return "\n".join(lines) + "\n"


SYSTEM = "systems:\n  s:\n" + S.case_I_yaml(mu=0.5)


def _validate_limited(tmp_path, text: str, *, memory_mb: int = 1500) -> subprocess.CompletedProcess:
    """``python -m pipeline validate`` on ``text`` under an address-space limit."""
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    code = ("import resource, sys; "
            f"resource.setrlimit(resource.RLIMIT_AS, ({memory_mb} << 20, {memory_mb} << 20)); "
            "from pipeline.cli import main; sys.exit(main(sys.argv[1:]))")
    return subprocess.run([sys.executable, "-c", code, "validate", str(path)],
                          env=subprocess_env(), cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("where", ["defaults", "system", "axis", "report", "name"])
def test_alias_bombs_are_refused_with_exit_2_under_a_memory_limit(tmp_path, where):
    bomb = "*l8"
    body = {
        "defaults": f"name: b\ndefaults: {{object: {{mass: {bomb}}}}}\n" + SYSTEM,
        "system": "name: b\n" + SYSTEM + f"    object: {{mass: {bomb}}}\n",
        "axis": f"name: b\nsweep: {{object.mass: {bomb}}}\n" + SYSTEM,
        "report": f"name: b\nreport: {{figures: {bomb}}}\n" + SYSTEM,
        "name": f"name: {bomb}\n" + SYSTEM,
    }[where]
    res = _validate_limited(tmp_path, _laughs() + body)
    assert res.returncode == 2, res.stderr
    assert "bomb.yaml" in res.stderr and "aliases" in res.stderr
    assert len(res.stderr) < 1000


def test_a_long_flow_list_is_refused_while_read(tmp_path, monkeypatch, capsys):
    """A flow list (no aliases) of more values than MAX_NODES is refused by the node count
    while it is composed. MAX_NODES is lowered to 2,500 here (3,000 values; the real
    250,000 takes PyYAML's pure-Python scanner ~10 s); the alias-bomb tests above run
    against the real limit in a real process."""
    from pipeline.cli import main
    from pipeline.config import yaml_io

    monkeypatch.setattr(yaml_io, "MAX_NODES", 2_500)
    numbers = ", ".join(["1.5"] * 3_000)
    path = tmp_path / "long.yaml"
    path.write_text(f"name: b\nsweep: {{object.mass: [{numbers}]}}\n" + SYSTEM)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "more than 2,500 values" in err, err


def test_huge_linspace_is_refused_without_allocating(tmp_path):
    text = "name: b\nsweep: {robots.0.q_deg.1: {linspace: [-150, -30, 1000000000]}}\n" + SYSTEM
    res = _validate_limited(tmp_path, text, memory_mb=1000)
    assert res.returncode == 2, res.stderr
    assert "linspace.2: an axis of 1,000,000,000 values" in res.stderr


def test_total_case_count_is_capped_before_expanding():
    axes = ("sweep:\n  robots.0.q_deg.1: {linspace: [-150, -30, 10000]}\n"
            "  robots.1.q_deg.1: {linspace: [30, 150, 10000]}\n")
    start = time.monotonic()
    with pytest.raises(ConfigError, match="100,000,000 cases"):
        parse_sweep(parse_yaml("name: b\n" + axes + SYSTEM, source="t"), source="t")
    assert time.monotonic() - start < 10


def test_a_huge_value_in_an_error_message_is_truncated():
    text = "name: b\n" + SYSTEM + "    object: {mass: [" + ", ".join(["2.5"] * 50_000) + "]}\n"
    with pytest.raises(ConfigError) as info:
        parse_sweep(parse_yaml(text, source="t"), source="t")
    assert "object.mass" in str(info.value) and "2.5, ...]" in str(info.value)
    assert len(str(info.value)) < 300


# ---------------------------------------------------------------------------------- directions

@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, None, 1j, "x"])
@pytest.mark.parametrize("method", ["radius", "boundary"])
def test_non_finite_directions_raise_naming_the_rows(bad, method):
    case = Case(S.case_I_spec())
    rows = [[1.0, 0.0, 0.0], [0.0, 1.0, bad], [0.0, 0.0, 1.0], [bad, 0.0, 0.0]]
    with pytest.raises(ValueError, match=r"rows 1, 3 \(2 of 4\)"):
        getattr(case, method)(rows)


@pytest.mark.parametrize("spec", [S.case_I_spec(), S.case_III_spec(policy="optimal_wrench",
                                                                     torque_norm="linf")])
@pytest.mark.parametrize("c", [1e300, 1e-300, 1e200])
def test_radius_is_homogeneous_of_degree_minus_one_at_extreme_scales(spec, c):
    """r(c d) = r(d) / c (no bias terms); |d| = 1e300 overflowed to r = 0."""
    case = Case(spec)
    U = S.planar(np.arange(0, 360, 15.0), alpha=0.3)
    np.testing.assert_allclose(case.radius(c * U) * c, case.radius(U), rtol=1e-12)
    b = case.boundary(c * U)
    want = case.boundary(U).point
    np.testing.assert_allclose(b.point, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


# ---------------------------------------------------------------------------------- statuses

def _single_case_sweep(tmp_path, robots_yaml: str, **options) -> dict:
    opts = "".join(f"    {k}: {v}\n" for k, v in options.items())
    path = tmp_path / "s.yaml"
    path.write_text("name: x\nsamples: {planar: 12, spatial: 20}\nparallel: {workers: 1}\n"
                    "systems:\n  s:\n" + opts + robots_yaml)
    run_sweep(load_sweep(path), out_dir=tmp_path / "d", backend="threading", progress=False)
    return read_all(tmp_path / "d")["cases"].iloc[0].to_dict()


def test_infinite_radius_is_status_unbounded_not_ok(tmp_path):
    """Robot 1 touches the object's centre, robot 2's links weigh 1e-320 kg: under force
    balance a pure alpha moves robot 1's tip not at all and needs no force, and robot 2's
    torques underflow to 0, so the radius along alpha is infinite in floating point; the
    row says unbounded, with null numbers."""
    light = "mass: [1.0e-320, 1.0e-320], inertia: [1.0e-320, 1.0e-320]}"
    robots = S.case_I_yaml(mu=0.5).replace("[-0.5, 0.0]", "[0.0, 0.0]")
    head, tail = robots.rsplit("mass: [1, 1]}", 1)
    row = _single_case_sweep(tmp_path, head + light + tail, policy="optimal_force",
                             torque_norm="linf")
    assert row["status"] == "unbounded" and "alpha_max = inf" in row["message"]
    assert row["alpha_max"] is None or np.isnan(row["alpha_max"])


def _scaled_case_I(*, mass: float, limit: float, policy: str, norm: str):
    """Case I with every mass and inertia (links and object) times ``mass`` and every
    torque limit ``limit``."""
    robots = [S.robot(q, p, nd, 0.5, mass=[mass] * 2, inertia=[mass / 12] * 2,
                      torque_limit=[limit] * 2)
              for q, p, nd in (((90, -90), (-0.5, 0.0), 0.0), ((90, 90), (0.5, 0.0), 180.0))]
    return S.case_spec(robots, policy=policy, torque_norm=norm, object_mass=mass,
                       object_inertia=mass * S.J0)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
@pytest.mark.parametrize(("mass", "limit"), [(1e-12, 1.0), (1e-6, 1.0), (1e6, 1.0), (1.0, 1e12),
                                             (1e-12, 1e12), (1.0, 1e-12)])
def test_linf_radii_scale_with_the_masses_and_torque_limits(policy, mass, limit):
    """Every weighted torque is linear in the masses and in 1 / torque limit, so r scales
    as limit / mass (linf: the dual vertices of masses 1e-12 were rounded to 0 at an
    absolute 12 decimals, and those of limits 1e12 had multipliers below the dual
    feasibility tolerance: bounded sets were marked unbounded, or radii 70 % off)."""
    U = S.unit_dirs(np.random.default_rng(4), 400)
    base = Case(_scaled_case_I(mass=1.0, limit=1.0, policy=policy, norm="linf"))
    case = Case(_scaled_case_I(mass=mass, limit=limit, policy=policy, norm="linf"))
    c = limit / mass
    np.testing.assert_allclose(case.radius(U) / c, base.radius(U), rtol=1e-9)
    assert case.alpha_max / c == pytest.approx(base.alpha_max, rel=1e-9)
    if c <= 1e12:            # the polytope's vertices (qhull) at unit scale: not 1e24
        assert case.volume() / c ** 3 == pytest.approx(base.volume(), rel=1e-9)


def test_qhull_failure_is_a_solver_error_message(tmp_path, monkeypatch):
    """A qhull failure in the linf volume is the case's error row with a one-line message.
    qhull is made to fail (its multi-line error text) rather than fed a bad polytope: which
    inputs it refuses depends on the scipy version (contacts 1e-11 apart failed with older
    scipy; scipy 1.17 builds that flat polytope, volume 3.5e-11 for a slab of area 1.16 and
    half-thickness 2e-11)."""
    import scipy.spatial

    def failing_hull(points, *args, **kwargs):
        raise scipy.spatial.QhullError("QH6154 Qhull precision error: initial simplex is flat\n"
                                       "While executing:  | qhull i Qt")
    monkeypatch.setattr(scipy.spatial, "ConvexHull", failing_hull)
    row = _single_case_sweep(tmp_path, S.case_I_yaml(mu=0.5), policy="optimal_wrench",
                             torque_norm="linf")
    assert row["status"] == "error"
    assert row["message"].startswith("linf volume: qhull could not build")
    assert "QH6154" in row["message"] and "\n" not in row["message"]
