"""The interior-point method (mechanics/conic.py, compiled in conic_kernels.py) against Clarabel on random cone
programs, and the Jordan-algebra and scaling identities it is built on."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.mechanics import conic
from pipeline.mechanics import conic_kernels as ck

HSET = settings(max_examples=12, deadline=None)


def interior_point(rng, cones: conic.Cones, n: int) -> np.ndarray:
    """n points (n, d) strictly inside K: positive rows, s0 > ||s1|| on each Q."""
    out = np.empty((n, cones.dim))
    out[:, :cones.l] = rng.uniform(0.1, 2.0, (n, cones.l))
    off = cones.l
    for q in cones.q:
        v = rng.normal(size=(n, q - 1))
        out[:, off + 1:off + q] = v
        out[:, off] = np.linalg.norm(v, axis=1) + rng.uniform(0.1, 2.0, n)
        off += q
    return out


def random_programs(rng, l: int, q: tuple[int, ...], n: int, count: int):
    """(c, G, H, cones): programs min c^T x s.t. G x + s = h_k, s in K, with a strictly
    feasible primal (h = G x + s, s interior) and a strictly feasible dual (c = -G^T z, z
    interior), hence a finite optimum attained."""
    cones = conic.Cones(l, q)
    G = rng.normal(size=(cones.dim, n))
    z = interior_point(rng, cones, 1)[0]
    c = -G.T @ z
    H = rng.normal(size=(count, n)) @ G.T + interior_point(rng, cones, count)
    return c, G, H, cones


def clarabel_optimum(c, G, h, cones) -> float | None:
    """Clarabel's optimum at tolerances 1e-10; None where it reports less than Solved."""
    import clarabel
    st_ = clarabel.DefaultSettings()
    st_.verbose = False
    st_.tol_gap_abs = st_.tol_gap_rel = st_.tol_feas = 1e-10
    kinds = ([clarabel.NonnegativeConeT(cones.l)] if cones.l else []) + \
        [clarabel.SecondOrderConeT(k) for k in cones.q]
    n = G.shape[1]
    sol = clarabel.DefaultSolver(sp.csc_matrix((n, n)), c, sp.csc_matrix(G), h, kinds, st_).solve()
    if str(sol.status) != "Solved":
        return None
    return float(c @ np.asarray(sol.x))


@HSET
@given(seed=st.integers(0, 10_000), l=st.integers(0, 6),
       q=st.lists(st.integers(1, 4), min_size=0, max_size=4), n=st.integers(1, 5))
def test_optimum_matches_clarabel(seed, l, q, n):
    if l + len(q) == 0:
        q = [3]
    rng = np.random.default_rng(seed)
    c, G, H, cones = random_programs(rng, l, tuple(q), n, 40)
    if np.linalg.matrix_rank(G) < n:
        return
    res = conic.solve_conic(c, G, H, cones)
    assert res.converged.mean() >= 0.9
    compared = 0
    for k in np.flatnonzero(res.converged)[:12]:
        ref = clarabel_optimum(c, G, H[k], cones)
        if ref is None:
            continue
        compared += 1
        got = float(c @ res.x[k])
        assert abs(got - ref) <= 1e-7 * max(1.0, abs(ref))
    assert compared >= 6


def test_converged_points_satisfy_kkt():
    """Primal and dual feasibility and the gap at every converged program (a certificate
    that needs no other solver: weak duality bounds the optimum from both sides)."""
    rng = np.random.default_rng(3)
    c, G, H, cones = random_programs(rng, 5, (3, 3, 2), 4, 500)
    res = conic.solve_conic(c, G, H, cones)
    ok = res.converged
    assert ok.mean() >= 0.95
    x, s, z = res.x[ok], res.s[ok], res.z[ok]
    assert np.abs(x @ G.T + s - H[ok]).max() <= 1e-8 * max(1.0, np.abs(H).max())
    assert np.abs(z @ G + c).max() <= 1e-8
    for u in (s, z):                                             # both in K
        assert u[:, :cones.l].min() >= -1e-12
        off = cones.l
        for q in cones.q:
            assert np.all(u[:, off] - np.linalg.norm(u[:, off + 1:off + q], axis=1) >= -1e-10)
            off += q
    pcost, dcost = x @ c, -(H[ok] * z).sum(axis=1)
    assert np.all(np.abs(pcost - dcost) <= 1e-8 * np.maximum(1.0, np.abs(pcost)))


def _cone_args(cones: conic.Cones):
    """(l, heads, qs) of the compiled kernels."""
    return cones.l, cones.heads().astype(np.int64), np.asarray(cones.q, np.int64)


@pytest.mark.parametrize("q", [(3,), (2, 4), (3, 3, 3)])
def test_jordan_and_scaling_identities(q):
    """The kernels' Jordan product, its inverse and the Nesterov-Todd scaling, per vector."""
    rng = np.random.default_rng(1)
    cones = conic.Cones(3, q)
    args = _cone_args(cones)
    d, nq = cones.dim, len(q)
    for s, z in zip(interior_point(rng, cones, 50), interior_point(rng, cones, 50)):
        r, y = rng.normal(size=d), rng.normal(size=d)
        x, back = np.empty(d), np.empty(d)
        ck.jordan_solve(*args, s, r, x)                          # s o (s <> r) = r
        ck.jordan(*args, s, x, back)
        np.testing.assert_allclose(back, r, atol=1e-10)
        # the Jordan product by its definition: u_j v_j on R_+, (u.v, u0 v1 + v0 u1) on Q
        ref, off = s[:3] * y[:3], 3
        ref = list(ref)
        for qq in q:
            u, v = s[off:off + qq], y[off:off + qq]
            ref += [u @ v] + list(u[0] * v[1:] + v[0] * u[1:])
            off += qq
        ck.jordan(*args, s, y, back)
        np.testing.assert_allclose(back, ref, rtol=1e-12, atol=1e-12)
        dd, beta, v = np.empty(d), np.empty(nq), np.empty(d)
        assert ck.nt_scaling(*args, s, z, dd, beta, v)
        wz, wis = np.empty(d), np.empty(d)                       # W z = W^{-1} s
        ck.apply_w(*args, dd, beta, v, z, wz, False)
        ck.apply_w(*args, dd, beta, v, s, wis, True)
        np.testing.assert_allclose(wz, wis, rtol=1e-10, atol=1e-12)
        ck.apply_w(*args, dd, beta, v, y, x, False)              # W^{-1} W = I
        ck.apply_w(*args, dd, beta, v, x, back, True)
        np.testing.assert_allclose(back, y, atol=1e-10)
        # W is symmetric positive definite and maps K onto K: W built column by column
        W = np.empty((d, d))
        for j in range(d):
            ck.apply_w(*args, dd, beta, v, np.eye(d)[j], W[:, j], False)
        np.testing.assert_allclose(W, W.T, atol=1e-10)
        assert np.linalg.eigvalsh(W).min() > 0


def test_max_step_is_the_cone_boundary():
    """x + a dx is on the boundary of K at a = max_step (one cone tight), inside before."""
    rng = np.random.default_rng(2)
    cones = conic.Cones(2, (3, 4))
    args = _cone_args(cones)
    x = interior_point(rng, cones, 200).T.copy()
    dx = rng.normal(size=x.shape) * 3
    a = np.array([ck.max_step(*args, x[:, k].copy(), dx[:, k].copy()) for k in range(200)])
    fin = np.isfinite(a)
    assert fin.mean() > 0.5

    def margin(y):
        parts = [y[:cones.l].min(axis=0)]
        off = cones.l
        for q in cones.q:
            parts.append(y[off] - np.linalg.norm(y[off + 1:off + q], axis=0))
            off += q
        return np.min(parts, axis=0)

    at = margin(x[:, fin] + a[fin] * dx[:, fin])
    before = margin(x[:, fin] + 0.999 * a[fin] * dx[:, fin])
    assert np.abs(at).max() <= 1e-9 * np.abs(x).max()
    assert before.min() > 0
    for alpha in (1.0, 10.0, 1e3):                   # a = inf: the whole ray stays inside
        y = x[:, ~fin] + alpha * dx[:, ~fin]
        assert np.all(margin(y) >= -1e-12 * np.abs(y).max(initial=1.0))


@pytest.mark.parametrize("n,k,n_warm", [(300, 4, 0), (500, 8, 0), (400, 6, 50), (200, 2, 30)])
def test_nearest_order_takes_each_direction_nearest_to_a_solved_one(n, k, n_warm):
    """conic_kernels.nearest_order against scipy's components of the k-NN graph and a
    direct check of Prim's rule: a permutation; as many trees as the graph (earlier sources
    joined into one) has components without an earlier source, each tree's first the least
    index of its component; every direction but a tree's first is taken at the least
    distance of an edge between a direction not yet taken and the directions taken before
    or the earlier sources (no direction left then was nearer), and its parent is the
    direction of that edge (-1 where it is an earlier source)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(n + k)
    P = rng.normal(size=(n_warm + n, 6))
    P /= np.linalg.norm(P, axis=1)[:, None]
    dist, nb = cKDTree(P).query(P[n_warm:], k=k + 1)
    nb = np.where(nb == (n_warm + np.arange(n))[:, None], -1, nb)
    dist = np.where(nb >= 0, dist, np.inf)
    order, roots, parent = ck.nearest_order(nb, np.ascontiguousarray(dist), n_warm)
    assert np.array_equal(np.sort(order), np.arange(n))
    rows, cols = [], []
    for v in range(n):
        for j in range(k + 1):
            if nb[v, j] >= 0:
                rows.append(1 + n_warm + v)
                cols.append(1 + nb[v, j])
    rows += [0] * n_warm
    cols += list(range(1, 1 + n_warm))
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(1 + n_warm + n,) * 2).tocsr()
    ncomp, label = connected_components(g, directed=False)
    assert roots == ncomp - 1
    # the edges, both ways: pool index pairs (direction v, other end) with their distance
    edges = [[] for _ in range(n)]
    for v in range(n):
        for j in range(k + 1):
            u = nb[v, j]
            if u >= 0:
                edges[v].append((dist[v, j], u))
                if u >= n_warm:
                    edges[u - n_warm].append((dist[v, j], n_warm + v))
    taken = np.zeros(n_warm + n, bool)
    taken[:n_warm] = True
    firsts = 0
    for v in order:
        keys = np.array([min([d for d, u in edges[w] if taken[u]], default=np.inf)
                         for w in range(n)])
        keys[taken[n_warm:]] = np.inf
        if np.isinf(keys[v]):               # a tree's first: nothing left is joined to the taken
            assert np.isinf(keys).all() and parent[v] == -1
            comp = np.flatnonzero(label[1 + n_warm:] == label[1 + n_warm + v])
            assert v == comp[~taken[n_warm + comp]].min()
            firsts += 1
        else:
            assert keys[v] == keys.min()
            p = parent[v]
            if p == -1:
                assert any(d == keys[v] and u < n_warm for d, u in edges[v])
            else:
                assert taken[p] and p >= n_warm and (keys[v], p) in edges[v]
        taken[n_warm + v] = True
    assert firsts == roots


@pytest.mark.parametrize("n,nb,seed", [(7, 4, 0), (4, 4, 1), (10, 3, 2), (1, 0, 3)])
def test_ldl_and_lu_solve_like_numpy(n, nb, seed):
    """conic_kernels.ldl_factor/ldl_solve (no pivoting) and lu_factor/lu_solve on the
    symmetric saddle-point matrices Newton builds, [[H, V], [V^T, 0]] with H positive
    definite, against numpy.linalg.solve; the LDL factors rebuild A; a zero leading pivot
    is refused by LDL (pivoting needed) but solved by LU."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    V = rng.normal(size=(n, nb))
    A = np.block([[M @ M.T + 0.1 * np.eye(n), V], [V.T, np.zeros((nb, nb))]])
    b = rng.normal(size=n + nb)
    ref = np.linalg.solve(A, b)
    F = A.copy()
    assert ck.ldl_factor(F, 1e-12)
    L = np.tril(F, -1) + np.eye(n + nb)
    np.testing.assert_allclose(L @ np.diag(np.diag(F)) @ L.T, A, atol=1e-10 * np.abs(A).max())
    x = b.copy()
    ck.ldl_solve(F, x)
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    F2, piv, y = A.copy(), np.zeros(n + nb, np.int64), b.copy()
    assert ck.lu_factor(F2, piv)
    ck.lu_solve(F2, piv, y)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    P = np.roll(np.eye(n + nb), nb, axis=0)          # the zero block first: a zero pivot
    B = P @ A @ P.T
    if nb:
        assert not ck.ldl_factor(B.copy(), 1e-12)
    F3, y3 = B.copy(), P @ b
    assert ck.lu_factor(F3, piv)
    ck.lu_solve(F3, piv, y3)
    np.testing.assert_allclose(P.T @ y3, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_solve_batched_one_and_several_right_hand_sides():
    """conic.solve_batched against the equations themselves: H x = g for every member (one
    right-hand side (N, n) or k of them (N, n, k), the columns as separate calls), NaN for a
    non-finite or (LU) exactly singular member, and with ``least_squares`` the normal
    equations H^T H x = H^T g of a singular one."""
    rng = np.random.default_rng(5)
    H = rng.normal(size=(7, 4, 4)) + 4.0 * np.eye(4)
    g = rng.normal(size=(7, 4, 3))
    H[2, :, 3] = 0.0                                # exactly singular
    H[2, 3, 3] = 0.0
    g[4, 1, 0] = np.nan                             # a member with a non-finite right-hand side
    x = conic.solve_batched(H, g)
    ok = np.array([True, True, False, True, False, True, True])
    assert np.isnan(x[~ok]).all() and np.isfinite(x[ok]).all()
    np.testing.assert_allclose(H[ok] @ x[ok], g[ok], atol=1e-12)
    for j in range(3):
        np.testing.assert_allclose(conic.solve_batched(H, g[..., j])[ok], x[ok, :, j],
                                   rtol=1e-13, atol=1e-14)
    y = conic.solve_batched(H, g, least_squares=True)
    Ht = np.transpose(H, (0, 2, 1))
    np.testing.assert_allclose((Ht @ H @ y)[ok | (np.arange(7) == 2)],
                               (Ht @ g)[ok | (np.arange(7) == 2)], atol=1e-10)
