"""The two-robot l2_per_robot solver by faces (exact/per_robot_pair.py): its one-variable
minimax against a dense search, and its radii against the cvxpy + Clarabel program on
directions that reach every kind of candidate (the plane with one or both robots tight,
the edges, the vertices)."""
from __future__ import annotations

import numpy as np
import pytest
import systems as S
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from pipeline.mechanics.case import Case
from pipeline.mechanics.exact.per_robot_pair import PerRobotSolver, line_minimax


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3, 3, allow_nan=False), min_size=6, max_size=6),
       st.floats(-4, 0), st.floats(0, 4), st.booleans())
def test_line_minimax_against_bounded_search(coef, lo, hi, flat):
    """min over [lo, hi] of max(f_1, f_2), two convex quadratics (f_2 linear when ``flat``;
    alpha_1 > 0, as in the solver, whose lam directions all move some torque), against
    scipy's bounded scalar minimiser and a fine grid."""
    a1, a2 = abs(coef[0]) + 1e-3, 0.0 if flat else abs(coef[1])
    b1, b2, g1, g2 = coef[2:]
    h = lambda s: max(a1 * s * s + 2 * b1 * s + g1, a2 * s * s + 2 * b2 * s + g2)
    s, val, _ = line_minimax(np.array([a1, a2]), np.array([[b1], [b2]]), np.array([[g1], [g2]]),
                             np.array([lo]), np.array([hi]))
    grid = np.linspace(lo, hi, 20001)
    best = min(min(h(x) for x in grid), minimize_scalar(h, bounds=(lo, hi), method="bounded",
                                                        options={"xatol": 1e-12}).fun)
    assert lo <= s[0] <= hi
    assert val[0] == pytest.approx(h(s[0]), rel=1e-12, abs=1e-12)
    assert val[0] <= best + 1e-9 * (1 + abs(best))


def test_every_kind_of_candidate_against_clarabel():
    """Radii at 1e-7 of the conic program on directions of the paper's cases whose optima
    cover every kind of candidate: the plane (or the lam axis) with robot 1, robot 2 or
    both tight, the edges and the vertices of the admissible polygon (or the axis' ends),
    up to 5 directions of each kind present per case; together the cases reach them all."""
    seen = set()
    rng = np.random.default_rng(0)
    for make in (S.case_I_spec, S.case_II_spec, S.case_III_spec):
        for policy in ("optimal_force", "optimal_wrench"):
            spec = make(policy=policy, torque_norm="l2_per_robot")
            case = Case(spec)
            assert isinstance(case._solver, PerRobotSolver)
            U = S.unit_dirs(np.random.default_rng(3), 3000)
            keys = case.piece_key(U)
            r = case._solver.C.shape[0]
            if policy == "optimal_force":      # key layout: module doc of per_robot_pair
                kind = np.select([keys < 0, keys < 3, keys < 3 + 3 * r], ["none", "plane", "edge"],
                                 "vertex")
            else:                              # p = 1: the lam axis and its ends
                kind = np.select([keys < 0, keys < 3], ["none", "plane"], "vertex")
            kind = np.where(kind == "plane", np.char.add("plane", keys.astype(str)), kind)
            chosen = []
            for k in set(kind.tolist()) - {"none"}:
                at = np.flatnonzero(kind == k)
                chosen += list(rng.choice(at, size=min(5, at.size), replace=False))
                seen.add(k)
            ref = S.ExactReference(spec, "force" if policy == "optimal_force" else "wrench",
                                   "l2_per_robot")
            want = np.array([ref.radius(u) for u in U[chosen]])
            np.testing.assert_allclose(case.radius(U[chosen]), want, rtol=1e-7, atol=1e-9)
    assert {"plane0", "plane1", "plane2", "edge", "vertex"} <= seen


@settings(max_examples=8, deadline=None)
@given(S.spec_strategy(m=2, n_links=(2, 4)), st.sampled_from(["optimal_force", "optimal_wrench"]))
def test_random_two_robot_systems_against_clarabel(spec, policy):
    """Random two-robot systems with 2-4-link arms: the radii at 24 random directions equal
    the conic program's to 1e-7 (absolute 1e-8: where the radius is 0 the reference, solved
    to 1e-9, returns up to ~2e-9, seen for random_spec(default_rng(377426)))."""
    spec = S.with_options(spec, policy=policy, torque_norm="l2_per_robot")
    U = S.unit_dirs(np.random.default_rng(9), 24)
    ref = S.ExactReference(spec, "force" if policy == "optimal_force" else "wrench", "l2_per_robot")
    want = np.array([ref.radius(u) for u in U])
    np.testing.assert_allclose(Case(spec).radius(U), want, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("make", [S.case_I_spec, S.case_II_spec])
def test_many_directions_in_the_solvers_order_come_back_in_the_callers(make):
    """900 random directions in one call (grouped by cube, each plane root's Newton started
    from the previous direction's: PerRobotSolver.direction_order, CARRY_ROOT) come back in
    the caller's order: radii equal those of the same directions one call each (started at
    the secant) to 1e-12 and the conic program's to 1e-7 at 30 of them; piece keys equal."""
    spec = make(policy="optimal_force", torque_norm="l2_per_robot")
    case = Case(spec)
    U = S.unit_dirs(np.random.default_rng(5), 900)
    assert case._solver.direction_order(U) is not None
    r, keys = case.radius(U), case.piece_key(U)
    assert (r > 0).sum() > 300
    alone = np.array([case.radius(u[None])[0] for u in U[:150]])
    np.testing.assert_allclose(r[:150], alone, rtol=1e-12)
    np.testing.assert_array_equal(keys[:150], [case.piece_key(u[None])[0] for u in U[:150]])
    ref = S.ExactReference(spec, "force", "l2_per_robot")
    pick = np.arange(0, 900, 30)
    want = np.array([ref.radius(u) for u in U[pick]])
    np.testing.assert_allclose(r[pick], want, rtol=1e-7, atol=1e-9)


@settings(max_examples=8, deadline=None)
@given(S.spec_strategy(m=2, n_links=(2, 4)))
def test_vertex_first_gives_the_full_scans_optima(spec):
    """Random two-robot systems under force balance: the previous direction's vertex, kept
    where its KKT certificate holds (VERTEX_FIRST), gives the same radii (1e-12) and piece
    keys as the plane's root and the edges' scan at every one of 700 random directions."""
    spec = S.with_options(spec, policy="optimal_force", torque_norm="l2_per_robot")
    U = S.unit_dirs(np.random.default_rng(2), 700)
    got = {}
    for first in (False, True):
        case = Case(spec)
        case._solver.VERTEX_FIRST = first
        got[first] = case.radius(U), case.piece_key(U)
    np.testing.assert_allclose(got[True][0], got[False][0], rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(got[True][1], got[False][1])
