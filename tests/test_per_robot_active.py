"""The active-set path of the l2_per_robot cone program for m >= 3 robots
(pipeline/mechanics/exact/per_robot_active.py): its certified radii against cvxpy + Clarabel
(systems.ExactReference, independent kinematics and dynamics), its boundary forces against
the cones and torque norms computed here, its results independent of what was evaluated
before (learned anchors), and its pieces (cells, the vertex LP) against direct computations."""
from __future__ import annotations

import numpy as np
import pytest
import systems as S
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.mechanics.case import Case
from pipeline.mechanics.exact import per_robot_active as pa
from pipeline.mechanics.exact import per_robot_kernels as pk

RTOL, ATOL = 1e-7, 1e-9


def random_three_robots(seed: int, policy: str):
    """Three random robots with 2-4-link arms under l2_per_robot."""
    return S.random_spec(np.random.default_rng(seed), m=3, n_links=(2, 4), mu=(0.2, 1.2),
                         policy=policy, torque_norm="l2_per_robot")


def random_four_robots(seed: int, policy: str):
    """Four random robots with 2-4-link arms under l2_per_robot."""
    return S.random_spec(np.random.default_rng(seed), m=4, n_links=(2, 4), mu=(0.2, 1.2),
                         policy=policy, torque_norm="l2_per_robot")


def path_radii(case: Case, U: np.ndarray):
    """(certified (N,), r (N,)) of the active-set path alone at feasible unit directions U:
    r = 1 / max_i ||a_i + G_i lam|| at its lam."""
    sv = case._solver
    a, cu = U @ sv.A.T, U @ sv.KF0.T
    done, lam, _ = sv.active_path.solve(U, a, cu)
    W = a + lam @ sv.G.T
    t = np.sqrt(((W * W) @ sv.ind).max(axis=1))
    return done, 1.0 / t


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), four=st.booleans(),
       policy=st.sampled_from(["optimal_force", "optimal_wrench"]))
def test_certified_radii_against_clarabel(seed, four, policy):
    """Random 3- and 4-robot systems: after 1500 directions (anchors solved, some learned),
    the directions the active-set path certifies have radii equal to cvxpy + Clarabel's
    (1e-7), and it certifies most of them."""
    spec = (random_four_robots if four else random_three_robots)(seed, policy)
    case = Case(spec)
    rng = np.random.default_rng(seed % 1000)
    case.radius(S.unit_dirs(rng, 1500))
    U = S.unit_dirs(rng, 400)
    U = U[case._solver.feasible(U)]
    if len(U) < 20:
        return
    done, r = path_radii(case, U)
    assert done.mean() > 0.7
    ref = S.ExactReference(spec, "force" if policy == "optimal_force" else "wrench",
                           "l2_per_robot")
    k = np.flatnonzero(done)[:25]
    want = np.array([ref.radius(u) for u in U[k]])
    np.testing.assert_allclose(r[k], want, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("make,seed", [(random_four_robots, 3), (random_four_robots, 11),
                                       (random_three_robots, 5)])
def test_boundary_forces_admissible_with_unit_norm(make, seed):
    """At the boundary points r d (wrench balance, where the optimal forces are often not
    unique and the path moves them on the face of optima), the forces the path returns lie
    in the friction cones, balance the object and give a largest weighted torque norm of 1,
    all computed here from the robots' own kinematics and dynamics."""
    spec = make(seed, "optimal_wrench")
    case = Case(spec)
    rng = np.random.default_rng(seed)
    U = S.unit_dirs(rng, 300)
    case.radius(U)                                   # anchors and learned anchors
    bd = case.boundary(U)
    ok = bd.radius > 0
    assert ok.sum() > 50
    for k in np.flatnonzero(ok)[:120]:
        F = bd.forces[k].reshape(-1, 2)
        for rb, f in zip(spec.robots, F):
            assert S.in_cone_ref(rb, f, tol=1e-7, scale=np.abs(F).max())
        np.testing.assert_allclose(F.sum(axis=0), spec.object_mass * bd.point[k, :2],
                                   atol=1e-8 * (1 + np.abs(F).max()))
        norms = S.robot_torque_norms(spec, bd.point[k], bd.forces[k], "l2")
        np.testing.assert_allclose(norms.max(), 1.0, rtol=1e-7)


def test_results_do_not_depend_on_history():
    """Radii and piece keys of a set of directions on a fresh case equal those on a case
    that first evaluated (and learned from) other directions, shuffled."""
    spec = random_four_robots(8, "optimal_force")
    rng = np.random.default_rng(2)
    U = S.unit_dirs(rng, 500)
    fresh = Case(spec)
    r0, k0 = fresh.radius(U), fresh.piece_key(U)
    used = Case(spec)
    used.radius(S.unit_dirs(rng, 3000))
    perm = rng.permutation(len(U))
    np.testing.assert_allclose(used.radius(U[perm]), r0[perm], rtol=1e-10)
    np.testing.assert_array_equal(used.piece_key(U[perm]), k0[perm])


def test_many_directions_come_back_in_the_callers_order():
    """Case solves ORDER_MIN or more directions of the active-set path in the solver's order
    (ConicPerRobotSolver.direction_order) and returns them in the caller's. The order is a
    permutation that keeps each cube of a 16^3 grid over [-1, 1]^3 in one run, the given
    order inside it; radii, piece keys and boundary points of 900 random directions in one
    call equal those of the same directions in calls of 300 (below ORDER_MIN: no
    reordering), each on a fresh case."""
    spec = random_three_robots(4, "optimal_wrench")
    U = S.unit_dirs(np.random.default_rng(4), 900)
    one, parts = Case(spec), Case(spec)
    order = one._solver.direction_order(U)
    np.testing.assert_array_equal(np.sort(order), np.arange(len(U)))
    c = np.minimum(np.floor((U[order] + 1.0) * 8.0).astype(int), 15)
    cube = (c[:, 0] * 16 + c[:, 1]) * 16 + c[:, 2]
    runs = np.flatnonzero(np.diff(cube) != 0)
    assert len(runs) + 1 == len(np.unique(cube))        # every cube in one run
    inside = np.diff(cube) == 0
    assert np.all(np.diff(order)[inside] > 0)            # the given order inside a cube
    assert parts._solver.direction_order(U[:300]) is None
    r1 = one.radius(U)
    r2 = np.concatenate([parts.radius(U[k:k + 300]) for k in range(0, len(U), 300)])
    assert (r1 > 0).sum() > 200
    np.testing.assert_allclose(r1, r2, rtol=1e-10)
    np.testing.assert_array_equal(
        one.piece_key(U), np.concatenate([parts.piece_key(U[k:k + 300])
                                          for k in range(0, len(U), 300)]))
    np.testing.assert_allclose(one.boundary(U).point, r1[:, None] * U, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_directions_solved_by_the_exact_path_are_certified_next_time(policy):
    """What the exact path solved once (interior point, polish) comes back as a learned
    anchor: a second call on the same directions certifies every direction the first call
    certified or solved exactly, with the same radii (1e-10), even where the optimum is
    not unique (a face: the start's position on it is kept, not the least-norm point)."""
    spec = random_four_robots(5, policy)
    case = Case(spec)
    U = S.unit_dirs(np.random.default_rng(4), 4000)
    U = U[case._solver.feasible(U)]
    assert not path_radii(Case(spec), U)[0].all()     # the exact path is needed at first
    r1 = case.radius(U)
    done, r2 = path_radii(case, U)
    solved = r1 > 0
    assert done[solved].mean() > 0.998
    np.testing.assert_allclose(r2[done], r1[done], rtol=1e-10)


def test_no_feasible_cell_centre_against_clarabel():
    """A near-frictionless contact (mu = 0.007, found by hypothesis: random_spec(
    default_rng(11603), m = 3), optimal_wrench) leaves no cell centre feasible, so the path
    has no anchor and no set table: its directions go to the exact path (a first call used
    to fail on the missing table), radii against Clarabel, and a second call certifies
    them from what the first learned."""
    spec = S.random_spec(np.random.default_rng(11603), m=3, n_links=(2, 4),
                         policy="optimal_wrench", torque_norm="l2_per_robot")
    case = Case(spec)
    assert not case._solver.feasible(pa.cell_centres()).any()
    nsum = -sum(S.normal_vec(r) for r in spec.robots)
    U = np.vstack([S.unit_dirs(np.random.default_rng(1), 8),
                   [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [*nsum, 0.0], [*nsum, 0.3]]])
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    ref = S.ExactReference(spec, "wrench", "l2_per_robot")
    want = np.array([ref.radius(u) for u in U])
    assert (want > 1e-3).any()                  # some direction is feasible (pure rotation)
    np.testing.assert_allclose(case.radius(U), want, rtol=RTOL, atol=ATOL)
    feas = case._solver.feasible(U)
    done, r2 = path_radii(case, U[feas])
    assert done.all()
    np.testing.assert_allclose(r2, want[feas], rtol=RTOL, atol=ATOL)


def test_cells_and_centres():
    """Every cell centre lies in its own cell; cells have equal area (equal counts of
    uniformly random directions, within sampling error)."""
    C = pa.cell_centres()
    np.testing.assert_array_equal(pa.cell_of(C), np.arange(pa.NZ * pa.NPHI))
    np.testing.assert_array_equal(pa.cell_of(3.0 * C), np.arange(pa.NZ * pa.NPHI))
    U = S.unit_dirs(np.random.default_rng(0), 400_000)
    counts = np.bincount(pa.cell_of(U), minlength=pa.NZ * pa.NPHI)
    mean = len(U) / counts.size
    assert np.all(np.abs(counts - mean) < 6 * np.sqrt(mean))


def test_vertex_lp_against_linprog():
    """lp_vertex_max (enumerated vertices) equals scipy's HiGHS on random bounded LPs
    max y_last s.t. M y >= beta."""
    from scipy.optimize import linprog
    rng = np.random.default_rng(4)
    for _ in range(20):
        e = int(rng.integers(2, 4))
        M = rng.normal(size=(7, e))
        M = np.vstack([M, np.eye(e), -np.eye(e)])              # a box keeps it bounded
        beta = np.concatenate([rng.normal(size=7) - 2.0, -3.0 * np.ones(2 * e)])
        bases, inv = pa.lp_bases(M)
        y, val = pa.lp_vertex_max(M, bases, inv, beta[None], np.array([1e-12]))
        c = np.zeros(e)
        c[-1] = -1.0
        res = linprog(c, A_ub=-M, b_ub=-beta, bounds=[(None, None)] * e, method="highs")
        if res.status == 2:
            assert val[0] == -np.inf
        else:
            np.testing.assert_allclose(val[0], -res.fun, rtol=1e-9, atol=1e-9)
            assert np.all(M @ y[0] >= beta - 1e-9)


@pytest.mark.parametrize("seed,policy", [(3, "optimal_force"), (13, "optimal_wrench")])
def test_null_space_sets_against_clarabel(seed, policy):
    """Random 4-robot systems: the directions the path certifies on a set solved in the null
    space of its cone rows (a vertex: three or more tight robots, |T| + |A| = p + 1, Newton
    on the primal equations; other sets: Newton on the reduced KKT equations) have radii
    equal to cvxpy + Clarabel's (1e-7), for both kinds."""
    spec = random_four_robots(seed, policy)
    case = Case(spec)
    rng = np.random.default_rng(seed)
    case.radius(S.unit_dirs(rng, 1500))
    U = S.unit_dirs(rng, 600)
    U = U[case._solver.feasible(U)]
    done, r = path_radii(case, U)
    path = case._solver.active_path
    code = case.piece_key(U)
    rows = path._table_rows(np.maximum(code, 0))
    ref = S.ExactReference(spec, "force" if policy == "optimal_force" else "wrench",
                           "l2_per_robot")
    for kind, least in ((pk.VERTEX, 5), (pk.NULL, 5)):
        sel = np.flatnonzero(done & (code >= 0) & (path._table["kind"][rows] == kind))
        assert sel.size >= least
        k = sel[:12]
        np.testing.assert_allclose(r[k], [ref.radius(u) for u in U[k]], rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("four", [False, True])
def test_exact_path_against_clarabel(four):
    """The exact path alone (phase I, interior point, the first set's Newton in the compiled
    kernel, the numpy polish for the rest) on random 3- and 4-robot systems: radii equal to
    cvxpy + Clarabel's (1e-7), and the compiled first set certifies most directions."""
    spec = (random_four_robots if four else random_three_robots)(7, "optimal_force")
    case = Case(spec)
    sv = case._solver
    U = S.unit_dirs(np.random.default_rng(9), 200)
    U = U[sv.feasible(U)]
    a, cu = U @ sv.A.T, U @ sv.KF0.T
    lam, _, ok, pset, _ = sv._solve_full(U, a, cu)
    assert ok.all()
    x, k0, _, _ = sv._ipm(a, cu)
    first = sv._complementary_set(a, cu, x, k0)
    assert sv.active_path.polish(U, a, cu, x, k0, first)[0].mean() > 0.9
    W = a + lam @ sv.G.T
    r = 1.0 / np.sqrt(((W * W) @ sv.ind).max(axis=1))
    ref = S.ExactReference(spec, "force", "l2_per_robot")
    np.testing.assert_allclose(r[:25], [ref.radius(u) for u in U[:25]], rtol=RTOL, atol=ATOL)


def test_direction_slots_against_cells():
    """The compiled sources of the rounds (per_robot_kernels.direction_slots) equal their
    direct construction from cell_of: per direction the learned anchor of its cell in each
    grid (-1 where none or the previous grid's), then its anchor cell's candidates, on
    random directions, the cell centres and directions on the cells' edges."""
    rng = np.random.default_rng(6)
    grids = ((8, 16), (4, 8))
    nz, nphi = 4, 8
    band = rng.integers(0, 3, size=40)
    edge = np.column_stack([np.cos(2 * np.pi * rng.integers(0, 16, 40) / 16),
                            np.sin(2 * np.pi * rng.integers(0, 16, 40) / 16),
                            np.zeros(40)]) * np.sqrt(1 - ((band - 1) / 2.0) ** 2)[:, None]
    edge[:, 2] = (band - 1) / 2.0
    U = np.vstack([S.unit_dirs(rng, 3000), pa.cell_centres(nz, nphi), edge, np.eye(3), -np.eye(3),
                   2.5 * S.unit_dirs(rng, 50)])
    # learned anchors: some cells empty, some sharing the previous grid's anchor
    tables = [rng.integers(-1, 5, size=gz * gp) for gz, gp in grids]
    cand = rng.integers(-1, 50, size=(nz * nphi, 3))
    slots = np.empty((len(U), len(grids) + 3), dtype=np.int64)
    pk.direction_slots(U[:, 2] / np.linalg.norm(U, axis=1), np.arctan2(U[:, 1], U[:, 0]), nz,
                       nphi, cand, tuple(tables), np.array(grids, dtype=np.int64), slots)
    want = np.full_like(slots, -1)
    prev = np.full(len(U), -1)
    for g, (gz, gp) in enumerate(grids):
        v = tables[g][pa.cell_of(U, gz, gp)]
        want[:, g] = np.where((v >= 0) & (v != prev), v, -1)
        prev = v
    want[:, len(grids):] = cand[pa.cell_of(U, nz, nphi)]
    np.testing.assert_array_equal(slots, want)


@pytest.mark.parametrize("seed,policy", [(3, "optimal_force"), (11, "optimal_wrench")])
def test_later_candidates_against_clarabel(seed, policy):
    """The compiled rounds (per_robot_kernels.attempt_rounds) with the learned anchors and
    each direction's own cell anchor taken out: what the neighbouring cells' anchors (other
    active sets, tried in order in one call, the face recentring included) certify has radii
    equal to cvxpy + Clarabel's (1e-7)."""
    spec = random_four_robots(seed, policy)
    case = Case(spec)
    rng = np.random.default_rng(seed)
    case.radius(S.unit_dirs(rng, 1000))
    sv = case._solver
    path = sv.active_path
    U = S.unit_dirs(rng, 1500)
    U = np.ascontiguousarray(U[sv.feasible(U)])
    a, cu = U @ sv.A.T, U @ sv.KF0.T
    usable, active, D, z0, slope = path.anchors()
    cand = path.candidates()[pa.cell_of(U)]
    slots = np.ascontiguousarray(cand[:, 1:])            # the neighbours' anchors only
    has = (slots >= 0).any(axis=1)
    anchors = (D, z0, slope, active, path._anchor_rows)
    z, done, code, _, _ = path._rounds(U, a, cu, np.flatnonzero(has), slots[has], 0, anchors,
                                       anchors)
    assert done.sum() >= 10
    k = np.flatnonzero(has)[done][:15]
    lam = z[done][:15, :sv.p]
    W = a[k] + lam @ sv.G.T
    r = 1.0 / np.sqrt(((W * W) @ sv.ind).max(axis=1))
    ref = S.ExactReference(spec, "force" if policy == "optimal_force" else "wrench",
                           "l2_per_robot")
    np.testing.assert_allclose(r, [ref.radius(u) for u in U[k]], rtol=RTOL, atol=ATOL)
    # the piece code is the multipliers' above POSITIVE, as the rest of the path's
    bits = 1 << np.arange(z.shape[1] - sv.p - 1)
    np.testing.assert_array_equal(code[done], (z[done, sv.p + 1:] > pa.POSITIVE) @ bits)


@pytest.mark.parametrize("seed,policy", [(5, "optimal_force"), (11, "optimal_wrench")])
def test_anchors_learned_from_certified_directions_against_clarabel(seed, policy):
    """Directions the rounds certify only after their own cell's anchor failed are learned
    (ActiveSetPath.solve): the anchors they leave, tried alone at nearby directions (a
    start from their scaled solution, not the nearby direction's own), certify radii equal
    to cvxpy + Clarabel's (1e-7), with piece keys equal to a fresh case's."""
    spec = random_four_robots(seed, policy)
    case = Case(spec)
    rng = np.random.default_rng(seed)
    sv = case._solver
    path = sv.active_path
    learned = []
    learn = path.learn
    path.learn = lambda U, *args, **kw: (learned.append(U.copy()), learn(U, *args, **kw))
    U = S.unit_dirs(rng, 3000)
    U = np.ascontiguousarray(U[sv.feasible(U)])
    a, cu = U @ sv.A.T, U @ sv.KF0.T
    case.radius(U[:500])                             # anchors, some learned by the exact path
    learned.clear()
    done, _, _ = path.solve(U, a, cu)                # the active path alone: what it learns
    assert learned and sum(len(x) for x in learned) >= 5
    L = path._learned
    src = L["n"] - np.arange(1, min(sum(len(x) for x in learned), 20) + 1)   # the newest
    V = L["u"][src] + 1e-3 * S.unit_dirs(rng, src.size)
    V = np.ascontiguousarray(V / np.linalg.norm(V, axis=1)[:, None])
    V_ok = sv.feasible(V)
    V, src = np.ascontiguousarray(V[V_ok]), src[V_ok]
    av, cv = V @ sv.A.T, V @ sv.KF0.T
    pool = (L["u"], L["z"], L["slope"], L["set"], L["row"])
    z, ok, code, _, _ = path._rounds(V, av, cv, np.arange(V.shape[0]), src.reshape(-1, 1), 1,
                                     pool, pool)
    assert ok.sum() >= 3
    W = av[ok] + z[ok, :sv.p] @ sv.G.T
    r = 1.0 / np.sqrt(((W * W) @ sv.ind).max(axis=1))
    ref = S.ExactReference(spec, "force" if policy == "optimal_force" else "wrench",
                           "l2_per_robot")
    np.testing.assert_allclose(r, [ref.radius(v) for v in V[ok]], rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(code[ok], Case(spec).piece_key(V[ok]))


def _kkt_verdict(sv, i0, A, u, z, tol):
    """(own, certified, margin) of z = (lam, t, k, mu) for the one-robot set (i0, A) at u,
    from the KKT residual and the slacks in plain numpy (the module doc of
    per_robot_kernels; data a = A u, c_u = K F0 u): margin the least distance of a
    slack to its threshold, relative (tiny: the verdict is a rounding's)."""
    p, m, r = sv.p, sv.system.m, sv.C.shape[0]
    d = p + 1
    lam, t, k, mu = z[:p], z[p], z[d:d + m], z[d + m:]
    a, cu = sv.A @ u, sv.KF0 @ u
    w = a + sv.G @ lam
    nn = np.array([w[sl] @ w[sl] for sl in sv.slices])
    lrow = cu + sv.C @ lam
    act = np.zeros(r, bool)
    act[A] = True
    tight = np.arange(m) == i0
    stat = 2.0 * sum(k[i] * sv.G[sl].T @ w[sl] for i, sl in enumerate(sv.slices)) - sv.C.T @ mu
    res = np.concatenate([stat, [1.0 - 2.0 * t * k.sum()], np.where(tight, t * t - nn, k),
                          np.where(act, lrow, mu)])
    lscale = 1.0 + np.abs(cu).max()
    own = bool(np.abs(res).max() <= tol * (lscale + t * t) and t > 0
               and (z[d:] >= -tol).all())
    slack = np.concatenate([(t * t - nn + tol * t * t) / (t * t),
                            (lrow + tol * lscale) / lscale])
    good = own and bool((slack >= 0).all())
    # the set's own rows sit at their thresholds' distance tol: the margin is the others'
    off = np.concatenate([~tight, ~act])
    return own, good, np.abs(slack[off]).min(initial=np.inf)


def _least_squares_lam(sv, i0, A, u):
    """The least-norm lam of min ||a_i + G_i lam|| s.t. C_A lam + c_A = 0 (robot i0, rows A)
    at u, by the null space of C_A (singular values of G_i Z below 1e-10 ||G_i|| dropped:
    G_i Z vanishes where the cone rows leave the robot nothing to move)."""
    from scipy.linalg import null_space
    sl, CA = sv.slices[i0], sv.C[A]
    lp = np.linalg.lstsq(CA, -sv.KF0[A] @ u, rcond=None)[0] if A.size else np.zeros(sv.p)
    Z = null_space(CA) if A.size else np.eye(sv.p)
    Ub, sb, Vb = np.linalg.svd(sv.G[sl] @ Z, full_matrices=False)
    keep = sb > 1e-10 * np.linalg.norm(sv.G[sl], 2)
    y = Vb[keep].T @ ((Ub[:, keep].T @ -(sv.A[sl] @ u + sv.G[sl] @ lp)) / sb[keep])
    return lp + Z @ y


def test_single_verdict_against_numpy_kkt():
    """The one-robot sets' closed form and certificate from their affine form
    (per_robot_kernels._single_verdict, ActiveSetPath._single_form) on random 3- and
    4-robot systems: at the path's certified directions of one tight robot (started at
    their solution), and for every set of one tight robot and at most two active cone rows
    at random directions (of random length) and random starts, lam minimises the robot's
    torque on the set's cone rows (:func:`_least_squares_lam`; lam's component along the
    free directions the start's) and the verdict (own KKT conditions; certified) equals the
    one of the KKT residual and slacks computed here (:func:`_kkt_verdict`): optima, sets
    that hold their own conditions but break another constraint, and sets that do not."""
    from itertools import combinations
    counts = np.zeros(3, int)
    for make, seed in ((random_four_robots, 3), (random_three_robots, 5),
                       (random_four_robots, 8)):
        case = Case(make(seed, "optimal_force"))
        sv = case._solver
        path = sv.active_path
        p, m, r, nw = sv.p, sv.system.m, sv.C.shape[0], sv.G.shape[0]
        q = p + 1 + m + r
        rng = np.random.default_rng(seed)
        U = S.unit_dirs(rng, 400)
        U = U[sv.feasible(U)]
        done, lam, code = path.solve(U, U @ sv.A.T, U @ sv.KF0.T)
        bits = (code[:, None] >> np.arange(m + r)) & 1
        opt = np.flatnonzero(done & (bits[:, :m].sum(axis=1) == 1))
        # (robot, rows, starts: (u, lam_0) pairs or None for 25 random ones)
        sets = [(int(np.flatnonzero(bits[n, :m])[0]), tuple(np.flatnonzero(bits[n, m:])),
                 [(U[n], lam[n])]) for n in opt[:60]]
        sets += [(i0, A, None) for i0 in range(m) for size in range(3)
                 for A in combinations(range(r), size)]
        for i0, A, starts in sets:
            T, A = np.array([i0]), np.array(A, dtype=np.int64)
            Lam, Nu = path._single(T, A)
            form, free = path._single_form(T, A, Lam, Nu)
            V = sv._free(T, A)[0]
            act = np.isin(np.arange(r), A)
            for k in range(25 if starts is None else len(starts)):
                z = rng.normal(size=q)
                if starts is None:
                    u = S.unit_dirs(rng, 1)[0] * rng.uniform(0.1, 10.0)
                else:
                    u, z[:p] = starts[k]
                lam0 = z[:p].copy()
                own, good = pk._single_verdict(
                    u, z, 0, i0, V.shape[1], act, form[None], free[None], Nu[None],
                    path._starts, sv.POLISH_TOL, 1.0 + np.abs(sv.KF0 @ u).max(), np.empty(q),
                    np.empty(nw), np.empty(r), np.empty(q))
                own_ref, good_ref, margin = _kkt_verdict(sv, i0, A, u, z, sv.POLISH_TOL)
                if margin < 1e-9:
                    continue
                assert (own, good) == (own_ref, good_ref)
                counts += [good, own and not good, not own]
                if own:
                    ref = _least_squares_lam(sv, i0, A, u)
                    P = V @ V.T
                    np.testing.assert_allclose(z[:p] - P @ z[:p], ref - P @ ref, rtol=1e-8,
                                               atol=1e-9 * np.abs(u).max())
                    np.testing.assert_allclose(V.T @ z[:p], V.T @ lam0, atol=1e-9)
    assert (counts > 50).all(), counts


@pytest.mark.parametrize("make,seed,policy", [(random_four_robots, 3, "optimal_force"),
                                              (random_three_robots, 5, "optimal_wrench")])
def test_single_affine_verdict_as_full_certificate(make, seed, policy, monkeypatch):
    """Radii and piece keys with the one-robot sets certified from their affine form equal
    those with the full KKT residual (FAST_SINGLE off), on fresh cases."""
    spec = make(seed, policy)
    U = S.unit_dirs(np.random.default_rng(seed), 2000)
    fast = Case(spec)
    r0, k0 = fast.radius(U), fast.piece_key(U)
    monkeypatch.setattr(pa, "FAST_SINGLE", False)
    full = Case(spec)
    np.testing.assert_allclose(full.radius(U), r0, rtol=1e-12)
    np.testing.assert_array_equal(full.piece_key(U), k0)
    rows = full._solver.active_path._table
    assert not rows["sfast"][rows["kind"] == pk.SINGLE].any()


@pytest.mark.parametrize("seed,policy", [(3, "optimal_force"), (13, "optimal_wrench"),
                                         (21, "optimal_force")])
def test_null_space_certificates_against_numpy_kkt(seed, policy):
    """Random 4-robot systems: every solution the compiled rounds certify on a set solved in
    the null space of its cone rows (kinds VERTEX and NULL, whose certificate's residual is
    evaluated from the null-space solve's own torques: per_robot_kernels._null_residual)
    satisfies the KKT conditions of the cone program, evaluated here in plain numpy from
    w = a + G lam: stationarity 2 sum_i k_i G_i^T w_i = C^T mu and 2 t sum_i k_i = 1, primal
    feasibility (||w_i|| <= t, C lam + c_u >= 0), dual feasibility (k, mu >= 0) and
    complementarity (each constraint tight or its multiplier 0), to twice the certificate's
    tolerance (POLISH_TOL relative); and its radius equals cvxpy + Clarabel's (1e-7)."""
    spec = random_four_robots(seed, policy)
    case = Case(spec)
    sv = case._solver
    path = sv.active_path
    rng = np.random.default_rng(seed)
    case.radius(S.unit_dirs(rng, 1500))
    seen = []
    rounds = path._rounds

    def spy(U, a, cu, rows, *args, **kw):
        out = rounds(U, a, cu, rows, *args, **kw)
        seen.append((U[rows], a[rows], cu[rows], out[0].copy(), out[1].copy()))
        return out

    path._rounds = spy
    try:
        U = S.unit_dirs(rng, 800)
        U = U[sv.feasible(U)]
        path.solve(U, U @ sv.A.T, U @ sv.KF0.T)
    finally:
        del path._rounds
    p, m = sv.p, sv.system.m
    d = p + 1
    tol = 2.0 * sv.POLISH_TOL
    bits = 1 << np.arange(m + sv.C.shape[0], dtype=np.int64)
    checked = {pk.VERTEX: 0, pk.NULL: 0}
    picked = []
    for Ur, a, cu, z, done in seen:
        code = (z[:, d:] > pa.POSITIVE).astype(np.int64) @ bits
        kind = path._table["kind"][path._table_rows(np.where(done, code, 0))]
        sel = np.flatnonzero(done & np.isin(kind, [pk.VERTEX, pk.NULL]))
        for kd in checked:
            checked[kd] += int((kind[sel] == kd).sum())
        z, a, cu = z[sel], a[sel], cu[sel]
        lam, t, k, mu = z[:, :p], z[:, p], z[:, d:d + m], z[:, d + m:]
        W = a + lam @ sv.G.T
        norm2 = np.stack([(W[:, sl] ** 2).sum(axis=1) for sl in sv.slices], axis=1)
        grad = sum(2.0 * k[:, i, None] * (W[:, sl] @ sv.G[sl])
                   for i, sl in enumerate(sv.slices))
        lrow = cu + lam @ sv.C.T
        scale = 1.0 + np.abs(cu).max(axis=1) + t * t
        assert np.all(t > 0)
        assert np.all(np.abs(grad - mu @ sv.C).max(axis=1) <= tol * scale)
        assert np.all(np.abs(1.0 - 2.0 * t * k.sum(axis=1)) <= tol * scale)
        s = (t * t)[:, None] - norm2
        assert np.all(s >= -tol * (t * t)[:, None])
        assert np.all(lrow >= -tol * (scale - t * t)[:, None])
        assert np.all(k >= -tol) and np.all(mu >= -tol)
        assert np.all((np.abs(s) <= tol * scale[:, None]) | (np.abs(k) <= tol * scale[:, None]))
        assert np.all((np.abs(lrow) <= tol * scale[:, None])
                      | (np.abs(mu) <= tol * scale[:, None]))
        picked += [(u, tt) for u, tt in zip(Ur[sel], t)]
    assert checked[pk.VERTEX] >= 5
    ref = S.ExactReference(spec, "force" if policy == "optimal_force" else "wrench",
                           "l2_per_robot")
    for u, tt in picked[:10]:
        np.testing.assert_allclose(1.0 / tt, ref.radius(u), rtol=RTOL, atol=ATOL)
