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

The programs are small (a few variables, a few dozen rows), so the method runs compiled
(conic_kernels.py, numba), one program after the other: the cost of a program is its
arithmetic (about 20 iterations of a few hundred operations), with no per-program
interpreter overhead and no per-iteration array allocation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.mechanics import conic_kernels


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


def solve_conic(c: np.ndarray, G: np.ndarray, h: np.ndarray, cones: Cones, *,
                gap_rtol: float = 1e-10, feas_tol: float = 1e-9,
                max_iter: int = 60) -> ConicResult:
    """Solve the N programs min c^T x s.t. G x + s = h_k, s in K (module doc).

    c (n,), G (d, n) of full column rank, h (N, d). Programs that do not converge within
    ``max_iter`` steps, or whose Newton system becomes singular (infeasible, unbounded, or
    without a strictly feasible point), are returned with converged False and their last
    iterate. Returns x (N, n), s and z (N, d); ``iterations`` the most any program took.
    """
    f = lambda a: np.ascontiguousarray(a, dtype=float)
    c, G, h = f(c), f(G), f(np.atleast_2d(h))
    Gp = np.linalg.pinv(G)                                          # (n, d)
    x, s, z, conv, it = conic_kernels.ipm_batch(
        c, G, Gp, -(Gp.T @ c), h, cones.l, cones.heads().astype(np.int64),
        np.asarray(cones.q, np.int64), gap_rtol, feas_tol, max_iter)
    return ConicResult(x, s, z, conv, int(it))


def solve_batched(H: np.ndarray, g: np.ndarray, *, least_squares: bool = False) -> np.ndarray:
    """x with H x = g for a stack H (N, n, n) and g (N, n), or g (N, n, k) (k right-hand
    sides, one factorisation each: x (N, n, k)), by LU; NaN rows where H or g is not
    finite. If some H is exactly singular: NaN for those, or with ``least_squares`` the
    least-squares solution (SVD) of the whole stack (the KKT systems of a polish, whose
    near-singular members are better served by it than by LU)."""
    vector = g.ndim == 2
    g = g[..., None] if vector else g
    out = np.full(g.shape, np.nan)
    good = np.all(np.isfinite(H), axis=(1, 2)) & np.all(np.isfinite(g), axis=(1, 2))
    try:
        out[good] = np.linalg.solve(H[good], g[good])
        return out[..., 0] if vector else out
    except np.linalg.LinAlgError:
        pass
    idx = np.flatnonzero(good)
    if least_squares:
        try:
            out[idx] = np.linalg.pinv(H[idx]) @ g[idx]
        except np.linalg.LinAlgError:
            pass
        return out[..., 0] if vector else out
    sign, _ = np.linalg.slogdet(H[idx])                # LU for the invertible ones only
    idx = idx[sign != 0]
    out[idx] = np.linalg.solve(H[idx], g[idx])
    return out[..., 0] if vector else out
