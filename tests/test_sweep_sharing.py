"""The sweep's shared work gives the numbers of the unshared path: systems shared between the
policies of one posture, arm states between the friction pairs of one posture, all of a case's sample sets in one boundary evaluation, the config
hash taken while the cases are checked, the section's own directions without the check."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import systems as S

from pipeline.config import load_sweep
from pipeline.config.plan import config_hash
from pipeline.errors import InputError
from pipeline.mechanics import directions as dirs
from pipeline.mechanics.arms import arm_state, shared_arm_state
from pipeline.mechanics.case import Case, shared_system, system_key
from pipeline.mechanics.regions import region_boundaries_deg
from pipeline.mechanics.spec import POLICIES, TORQUE_NORMS
from pipeline.storage.parquet import boundary_table

CONFIG = """\
name: sharing-test
samples: {planar: 12, spatial: 0, sections: 4}
parallel: {workers: 1, batch_size: 4}
sweep:
  policy: [class_B, optimal_wrench]
  mu: [[0.5, 0.5], [0.1, 0.9]]
  robots.0.q_deg.1: [-120, -60]
systems:
  s:
""" + S.case_I_yaml()


def _same(a, b) -> None:
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("make", [S.case_I_spec, S.case_II_spec])
def test_a_shared_system_gives_the_numbers_of_its_own(make):
    """Every policy and torque norm at two postures, built in an interleaved order from the
    shared systems, against a case built from its own System: equal radii and summaries,
    bit for bit."""
    rng = np.random.default_rng(3)
    U = S.unit_dirs(rng, 200)
    specs = []
    for q in ((90.0, -90.0), (90.0, -60.0)):
        base = make(0.4, 0.7)
        r0 = dataclasses.replace(base.robots[0], q_deg=q + base.robots[0].q_deg[2:])
        specs += [dataclasses.replace(base, robots=(r0, base.robots[1]), policy=p,
                                      torque_norm=n) for p in POLICIES for n in TORQUE_NORMS]
    specs = specs[::2] + specs[1::2]
    for spec in specs:
        shared, own = Case(spec, system=shared_system(spec)), Case(spec)
        assert shared.system.spec is spec
        _same(shared.radius(U), own.radius(U))
        assert shared.summary(volume=False) == own.summary(volume=False)
    assert len({system_key(s) for s in specs}) == 2


def test_a_shared_arm_state_is_that_of_its_own_robot():
    """Robots that differ in friction and normal only share one arm state (read only),
    equal bit for bit to arm_state of each; another posture or contact point has its own."""
    base = S.case_I_spec().robots[0]
    variants = [dataclasses.replace(base, mu=mu, normal_deg=nd)
                for mu in (0.1, 0.5, 0.9) for nd in (0.0, 30.0)]
    shared = [shared_arm_state(r, index=0) for r in variants]
    assert all(a is shared[0] for a in shared)
    for r, a in zip(variants, shared):
        own = arm_state(r, index=0)
        for f in dataclasses.fields(own):
            _same(getattr(a, f.name), getattr(own, f.name))
            assert not getattr(a, f.name).flags.writeable
    moved = dataclasses.replace(base, q_deg=(90.0, -60.0))
    shifted = dataclasses.replace(base, point=(-0.5, 0.25))
    for r in (moved, shifted):
        a = shared_arm_state(r, index=0)
        assert a is not shared[0]
        _same(a.joints, arm_state(r, index=0).joints)


def test_a_system_of_another_spec_is_refused():
    spec = S.case_I_spec(policy="class_B")
    other = S.case_I_spec(0.3, 0.3, policy="class_B")
    with pytest.raises(InputError, match="another spec"):
        Case(spec, system=shared_system(other))


def test_one_boundary_evaluation_of_all_sample_sets_equals_one_per_set():
    case = Case(S.case_I_spec(policy="class_C"))
    sets = dirs.sample_directions(planar_n=36, spatial_n=20, sections_n=12)
    whole = case.boundary(np.vstack([d for _, d in sets]))
    table = boundary_table(case_id="c", kind=[(k, len(d)) for k, d in sets], boundary=whole)
    start = 0
    for kind, d in sets:
        part = case.boundary(d)
        rows = table.slice(start, len(d))
        assert rows.column("kind").to_pylist() == [kind] * len(d)
        assert rows.column("k").to_pylist() == list(range(len(d)))
        _same(rows.column("radius").to_numpy(), part.radius)
        _same(np.array(rows.column("forces").to_pylist()), part.forces)
        assert rows.column("region").to_pylist() == list(part.region)
        start += len(d)
    assert start == table.num_rows
    with pytest.raises(ValueError, match="cover"):
        boundary_table(case_id="c", kind=[("planar", 3)], boundary=whole)


def test_the_config_hash_of_the_check_equals_a_second_pass(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(CONFIG)
    cfg = load_sweep(path)
    assert cfg.cases.hashed is not None
    streamed = dataclasses.replace(cfg, cases=list(cfg.cases))     # no digest kept
    assert config_hash(cfg) == config_hash(streamed)
    other = dataclasses.replace(cfg, parallel=dataclasses.replace(cfg.parallel, batch_size=3))
    assert config_hash(other) == config_hash(dataclasses.replace(other, cases=list(cfg.cases)))
    assert config_hash(other) != config_hash(cfg)


@pytest.mark.parametrize("bias", [False, True])
def test_the_sections_extreme_radii_are_those_of_the_public_radius(bias):
    """r_min and r_max of the alpha = 0 section (taken without the direction check) against
    Case.radius on the same 4 x 2880 nodes; alpha_max/min against radius on +-alpha."""
    opts = {"gravity": (0.0, -0.3)} if bias else {}
    spec = dataclasses.replace(S.case_I_spec(policy="class_B"), **opts)
    case = Case(spec)
    assert not case.cannot_hold
    b0 = np.deg2rad(region_boundaries_deg(case.system.contacts))[0]
    t = np.linspace(b0, b0 + 2 * np.pi, 4 * 2880, endpoint=False)
    r = case.radius(np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)]))
    s = case.summary(volume=False)
    assert (s["r_min"], s["r_max"]) == (r.min(), r.max())
    assert s["alpha_max"] == case.radius([[0, 0, 1]])[0]
    assert s["alpha_min"] == case.radius([[0, 0, -1]])[0]
