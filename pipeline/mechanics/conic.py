"""A batched primal-dual interior-point method for many small cone programs at once.

Each of N programs (one per direction) is

    minimise c^T x   s.t.   G x + s = h_k,   s in K = R_+^l x Q^{q_1} x ... x Q^{q_m},

with the same c (n,), G (d, n) and cone K for all of them and its own h_k (d,); Q^q is the
second-order cone {(s0, s1) in R x R^(q-1) : s0 >= ||s1||}. The dual is
max -h^T z s.t. G^T z + c = 0, z in K.

The method is the infeasible-start path-following method of CVXOPT's ``coneqp`` (L.
Vandenberghe, "The CVXOPT linear and quadratic cone program solvers", 2010), with
Nesterov-Todd scaling and Mehrotra's predictor-corrector, vectorised over the N programs:

- scaling W (symmetric, per cone) with W z = W^{-1} s = lam; on R_+: W = diag(sqrt(s / z));
  on Q^q: W = beta (2 v v^T - J), J = diag(1, -1, ..., -1), beta = (|s|_J / |z|_J)^(1/2),
  v = (w + e) / sqrt(2 (w_0 + 1)), w = (s / |s|_J + J z / |z|_J) / (2 gamma),
  gamma^2 = (1 + s^T z / (|s|_J |z|_J)) / 2, |x|_J = sqrt(x_0^2 - ||x_1||^2);
  W^{-1} = (2 J v v^T J - J) / beta;
- Newton system, for a right-hand side (r_x, r_z, r_c):
  G^T dz = -r_x, G dx + ds = -r_z, lam o (W^{-1} ds + W dz) = r_c, reduced to the normal
  equations (G^T W^{-2} G) dx = -r_x - G^T W^{-1} (W^{-1} r_z + lam <> r_c) (an n x n solve
  per program; o the Jordan product, <> its inverse);
- predictor r_c = -lam o lam, step a; sigma = (1 - a)^3; corrector
  r_c = -lam o lam - (W^{-1} ds_a) o (W dz_a) + sigma mu e, mu = s^T z / (l + m);
  steps 0.99 of the way to the cones' boundary, at most 1.

A program has converged when ||r_z|| <= feas_tol max(1, ||h||), ||r_x|| <= feas_tol and
s^T z <= gap_rtol max(1, |c^T x|); each program stops on its own. The start is CVXOPT's:
the least-squares x and the least-norm dual z, each shifted into the cones.

The programs are the last axis of every array (x (n, N), s and z (d, N)), so each step is
a few operations on contiguous rows of length N; second-order cones of equal size that
follow each other are one (k, q, N) block, so the Python loops run over the distinct cone
sizes, never over programs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Cones:
    """The cone K: ``l`` nonnegative rows first, then second-order cones of sizes ``q``."""

    l: int
    q: tuple[int, ...]

    @property
    def dim(self) -> int:
        return self.l + sum(self.q)

    @property
    def degree(self) -> int:
        """The barrier degree l + len(q) (mu = s^T z / degree on the central path)."""
        return self.l + len(self.q)

    def groups(self) -> list[tuple[slice, int, int]]:
        """(slice, k, q) per run of k consecutive second-order cones of size q."""
        out, off, i = [], self.l, 0
        while i < len(self.q):
            j = i
            while j < len(self.q) and self.q[j] == self.q[i]:
                j += 1
            k, q = j - i, self.q[i]
            out.append((slice(off, off + k * q), k, q))
            off += k * q
            i = j
        return out

    def heads(self) -> np.ndarray:
        """Index (len(q),) of each second-order cone's first row (its s0) in the cone vector."""
        return self.l + np.cumsum((0,) + self.q[:-1]).astype(int) if self.q else np.zeros(0, int)

    def identity(self) -> np.ndarray:
        """e (dim,): ones on R_+, (1, 0, ..., 0) on each Q."""
        e = np.zeros(self.dim)
        e[:self.l] = 1.0
        e[self.heads()] = 1.0
        return e


@dataclass
class ConicResult:
    """Per program (N rows): x (N, n), s and z (N, d), converged (N,) bool, iterations."""

    x: np.ndarray
    s: np.ndarray
    z: np.ndarray
    converged: np.ndarray
    iterations: int


def _blk(y: np.ndarray, sl: slice, k: int, q: int) -> np.ndarray:
    """The (k, q, N) view of a run of k cones of size q in y (d, N)."""
    return y[sl].reshape(k, q, y.shape[-1])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_j a[:, j] b[:, j] over the cone axis of (k, q, N) blocks: (k, N)."""
    if a.shape[1] == 0:
        return np.zeros((a.shape[0],) + a.shape[2:])
    out = a[:, 0] * b[:, 0]
    for j in range(1, a.shape[1]):
        out += a[:, j] * b[:, j]
    return out


def jordan(cones: Cones, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u o v (d, N): u_j v_j on R_+; (u^T v, u0 v1 + v0 u1) on each Q."""
    out = np.empty_like(u)
    out[:cones.l] = u[:cones.l] * v[:cones.l]
    for g in cones.groups():
        ub, vb, ob = _blk(u, *g), _blk(v, *g), _blk(out, *g)
        ob[:, 0] = _dot(ub, vb)
        ob[:, 1:] = ub[:, :1] * vb[:, 1:] + vb[:, :1] * ub[:, 1:]
    return out


def jordan_solve(cones: Cones, lam: np.ndarray, r: np.ndarray) -> np.ndarray:
    """x (d, N) with lam o x = r (lam interior): r_j / lam_j on R_+; on each Q
    x0 = (lam0 r0 - lam1.r1) / (lam0^2 - ||lam1||^2), x1 = (r1 - x0 lam1) / lam0."""
    out = np.empty_like(r)
    out[:cones.l] = r[:cones.l] / lam[:cones.l]
    for g in cones.groups():
        lb, rb, ob = _blk(lam, *g), _blk(r, *g), _blk(out, *g)
        l0, l1, r0, r1 = lb[:, 0], lb[:, 1:], rb[:, 0], rb[:, 1:]
        x0 = (l0 * r0 - _dot(l1, r1)) / (l0 * l0 - _dot(l1, l1))
        ob[:, 0] = x0
        ob[:, 1:] = (r1 - x0[:, None] * l1) / l0[:, None]
    return out


def max_step(cones: Cones, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """Largest a (N,) with x + a dx in K, for x interior (inf if the whole ray is): the ratio
    test on R_+; on Q the least positive root of (x0 + a dx0)^2 - ||x1 + a dx1||^2, a
    quadratic A a^2 + B a + C with C > 0 (a ray from inside leaves Q only through a root)."""
    out = np.full(x.shape[-1], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        if cones.l:
            xl, dl = x[:cones.l], dx[:cones.l]
            out = np.where(dl < 0, -xl / dl, np.inf).min(axis=0)
        for g in cones.groups():
            xb, db = _blk(x, *g), _blk(dx, *g)
            if g[2] == 1:                        # Q^1 = R_+: the ratio test (a double root)
                x0, d0 = xb[:, 0], db[:, 0]
                out = np.minimum(out, np.where(d0 < 0, -x0 / d0, np.inf).min(axis=0))
                continue
            A = db[:, 0] ** 2 - _dot(db[:, 1:], db[:, 1:])
            B = 2.0 * (xb[:, 0] * db[:, 0] - _dot(xb[:, 1:], db[:, 1:]))
            C = xb[:, 0] ** 2 - _dot(xb[:, 1:], xb[:, 1:])
            disc = B * B - 4.0 * A * C
            sq = np.sqrt(np.maximum(disc, 0.0))
            qq = -0.5 * (B + np.where(B >= 0, sq, -sq))            # stable roots qq / A, C / qq
            r1, r2 = qq / A, C / qq
            real = disc >= 0
            r1 = np.where(real & (r1 > 0), r1, np.inf)
            r2 = np.where(real & (r2 > 0), r2, np.inf)
            out = np.minimum(out, np.minimum(r1, r2).min(axis=0))
    return out


def _interior_shift(cones: Cones, x: np.ndarray) -> np.ndarray:
    """x + (1 + t) e where t = max(-min_j x_j, ||x1|| - x0 per Q) >= 0 (x not interior);
    else x. x (d, N)."""
    t = np.full(x.shape[-1], -np.inf)
    if cones.l:
        t = np.maximum(t, -x[:cones.l].min(axis=0))
    for g in cones.groups():
        xb = _blk(x, *g)
        t = np.maximum(t, (np.sqrt(_dot(xb[:, 1:], xb[:, 1:])) - xb[:, 0]).max(axis=0))
    shift = np.where(t >= -1e-8 * np.maximum(1.0, np.abs(x).max(axis=0)), 1.0 + t, 0.0)
    return x + cones.identity()[:, None] * shift[None]


class _Scaling:
    """Nesterov-Todd scaling of (s, z) (d, N), both interior: lam = W z = W^{-1} s."""

    def __init__(self, cones: Cones, s: np.ndarray, z: np.ndarray):
        self.cones = cones
        l = cones.l
        self.d = np.sqrt(s[:l] / z[:l])                             # W on R_+ (l, N)
        self.soc = []                                               # (beta, v, J v) per run
        for g in cones.groups():
            sb, zb = _blk(s, *g), _blk(z, *g)
            sj = np.sqrt(np.maximum(sb[:, 0] ** 2 - _dot(sb[:, 1:], sb[:, 1:]), 0.0))
            zj = np.sqrt(np.maximum(zb[:, 0] ** 2 - _dot(zb[:, 1:], zb[:, 1:]), 0.0))
            sn, zn = sb / sj[:, None], zb / zj[:, None]
            gamma = np.sqrt(0.5 * (1.0 + _dot(sn, zn)))
            v = sn                                                  # w = (sn + J zn) / (2 gamma)
            v[:, 0] += zn[:, 0]
            v[:, 1:] -= zn[:, 1:]
            v /= (2.0 * gamma)[:, None]
            v[:, 0] += 1.0                                          # v = (w + e) / sqrt(2 (w0 + 1))
            v /= np.sqrt(2.0 * v[:, 0])[:, None]
            jv = v.copy()
            jv[:, 1:] *= -1.0
            self.soc.append((np.sqrt(sj / zj), v, jv))

    def apply(self, y: np.ndarray, *, inverse: bool = False) -> np.ndarray:
        """W y or W^{-1} y for y (d, N)."""
        out = np.empty_like(y)
        l = self.cones.l
        out[:l] = y[:l] / self.d if inverse else y[:l] * self.d
        for g, (beta, v, jv) in zip(self.cones.groups(), self.soc):
            yb, ob = _blk(y, *g), _blk(out, *g)
            vec, scale = (jv, 1.0 / beta) if inverse else (v, beta)
            np.multiply(vec, (2.0 * _dot(vec, yb))[:, None], out=ob)
            ob[:, 0] -= yb[:, 0]
            ob[:, 1:] += yb[:, 1:]
            ob *= scale[:, None]
        return out

    def normal_matrix(self, G: np.ndarray, GG: np.ndarray) -> np.ndarray:
        """G^T W^{-2} G (N, n, n) for one constant G (d, n); GG (l, n * n) holds the outer
        products G_j G_j^T of the nonnegative rows. On R_+, W^{-2} = diag(1 / d^2); on Q,
        with u = J v, W^{-2} = (4 (u.u) u u^T - 2 (u v^T + v u^T) + I) / beta^2, so
        G_b^T W^{-2} G_b = (4 (u.u) a a^T - 2 (a b^T + b a^T) + G_b^T G_b) / beta^2 with
        a = G_b^T u, b = G_b^T v."""
        N = self.d.shape[-1]
        l, n = self.cones.l, G.shape[1]
        H = (GG.T @ (1.0 / (self.d * self.d))).reshape(n, n, N) if l else np.zeros((n, n, N))
        for (sl, k, q), (beta, v, jv) in zip(self.cones.groups(), self.soc):
            Gb = G[sl].reshape(k, q, n)
            ib2 = 1.0 / (beta * beta)                                   # (k, N)
            uu = 4.0 * _dot(jv, jv) * ib2
            for i in range(k):
                a = Gb[i].T @ jv[i]                                     # (n, N)
                b = Gb[i].T @ v[i]
                ab = a[:, None] * b[None]
                H += (uu[i] * a)[:, None] * a[None]
                H -= (2.0 * ib2[i]) * (ab + ab.transpose(1, 0, 2))
                H += (Gb[i].T @ Gb[i])[:, :, None] * ib2[i]
        return np.ascontiguousarray(H.transpose(2, 0, 1))


def solve_conic(c: np.ndarray, G: np.ndarray, h: np.ndarray, cones: Cones, *,
                gap_rtol: float = 1e-10, feas_tol: float = 1e-9,
                max_iter: int = 60) -> ConicResult:
    """Solve the N programs min c^T x s.t. G x + s = h_k, s in K (module doc).

    c (n,), G (d, n) of full column rank, h (N, d). Programs that do not converge within
    ``max_iter`` steps, or whose Newton system becomes singular (infeasible, unbounded, or
    without a strictly feasible point), are returned with converged False and their last
    iterate. Returns x (N, n), s and z (N, d).
    """
    n_prog, d = h.shape
    n = G.shape[1]
    GG = (G[:cones.l, :, None] * G[:cones.l, None, :]).reshape(cones.l, n * n)
    e = cones.identity()[:, None]
    nu = cones.degree
    ht = np.ascontiguousarray(h.T)                                  # (d, N)
    Gp = np.linalg.pinv(G)                                          # (n, d)
    x = Gp @ ht                                                     # least squares x
    s = _interior_shift(cones, ht - G @ x)
    z = _interior_shift(cones, np.repeat(-(Gp.T @ c)[:, None], n_prog, axis=1))
    hn = np.maximum(1.0, np.linalg.norm(ht, axis=0))
    converged = np.zeros(n_prog, bool)
    act = np.arange(n_prog)
    it = 0
    for it in range(max_iter + 1):
        xa, sa, za = x[:, act], s[:, act], z[:, act]
        rx = G.T @ za + c[:, None]
        rz = sa + G @ xa - ht[:, act]
        gap = (sa * za).sum(axis=0)
        done = ((np.sqrt((rz * rz).sum(axis=0)) <= feas_tol * hn[act])
                & (np.sqrt((rx * rx).sum(axis=0)) <= feas_tol)
                & (gap <= gap_rtol * np.maximum(1.0, np.abs(c @ xa))))
        converged[act[done]] = True
        if done.all() or it == max_iter:
            break
        keep = ~done
        act = act[keep]
        xa, sa, za, rx, rz, gap = xa[:, keep], sa[:, keep], za[:, keep], rx[:, keep], rz[:, keep], gap[keep]
        with np.errstate(all="ignore"):
            W = _Scaling(cones, sa, za)
            lam = W.apply(za)
            H = W.normal_matrix(G, GG)                                  # (N, n, n)
            Wirz = W.apply(rz, inverse=True)

            def newton(qc):
                """(dx, ds, dz, W^{-1} ds, W dz) for the right-hand side lam <> r_c = qc."""
                y = Wirz + qc
                rhs = -rx - G.T @ W.apply(y, inverse=True)
                dx = solve_batched(H, rhs.T).T
                dzs = W.apply(G @ dx, inverse=True) + y
                dss = qc - dzs
                return dx, W.apply(dss), W.apply(dzs, inverse=True), dss, dzs

            ll = jordan(cones, lam, lam)
            dx, ds, dz, dss, dzs = newton(-lam)                         # lam <> (-lam o lam)
            a = np.minimum(1.0, np.minimum(max_step(cones, sa, ds), max_step(cones, za, dz)))
            sigma = (1.0 - a) ** 3
            rc = -ll - jordan(cones, dss, dzs) + e * (sigma * gap / nu)[None]
            dx, ds, dz, _, _ = newton(jordan_solve(cones, lam, rc))
            a = np.minimum(1.0, 0.99 * np.minimum(max_step(cones, sa, ds), max_step(cones, za, dz)))
            ok = (np.isfinite(a) & np.isfinite(dx).all(axis=0) & np.isfinite(ds).all(axis=0)
                  & np.isfinite(dz).all(axis=0))
        if not ok.all():                # a failed step (singular system): stop there
            act, xa, sa, za, dx, ds, dz, a = (act[ok], xa[:, ok], sa[:, ok], za[:, ok],
                                              dx[:, ok], ds[:, ok], dz[:, ok], a[ok])
        x[:, act] = xa + a * dx
        s[:, act] = sa + a * ds
        z[:, act] = za + a * dz
    return ConicResult(x.T.copy(), s.T.copy(), z.T.copy(), converged, it)


def solve_batched(H: np.ndarray, g: np.ndarray, *, least_squares: bool = False) -> np.ndarray:
    """x (N, n) with H x = g for a stack H (N, n, n), g (N, n), by LU; NaN rows where H or g
    is not finite. If some H is exactly singular: NaN for those, or with ``least_squares``
    the least-squares solution (SVD) of the whole stack (the KKT systems of a polish, whose
    near-singular members are better served by it than by LU)."""
    out = np.full(g.shape, np.nan)
    good = np.all(np.isfinite(H), axis=(1, 2)) & np.all(np.isfinite(g), axis=1)
    try:
        out[good] = np.linalg.solve(H[good], g[good][..., None])[..., 0]
        return out
    except np.linalg.LinAlgError:
        pass
    idx = np.flatnonzero(good)
    if least_squares:
        try:
            out[idx] = np.einsum("nij,nj->ni", np.linalg.pinv(H[idx]), g[idx])
        except np.linalg.LinAlgError:
            pass
        return out
    sign, _ = np.linalg.slogdet(H[idx])                # LU for the invertible ones only
    idx = idx[sign != 0]
    out[idx] = np.linalg.solve(H[idx], g[idx][..., None])[..., 0]
    return out
