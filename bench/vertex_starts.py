"""How far a VERTEX attempt's first-order start is from its solution, and how many Newton
steps a better start would save (issue 15, session 17: no timing, a diagnostic).

    python bench/vertex_starts.py [--system random-4] [--policy optimal_force] [--n 20000]

After one ``Case.radius`` call on N seeded random unit directions (``l2_per_robot``), every
fourth direction whose own cell's anchor (per_robot_active.ActiveSetPath.anchors) has a
VERTEX set is started as the compiled kernel starts it (the anchor's z plus dz/du (u - u_a),
then eta = Z^T (lam - L u) and t: per_robot_kernels._null_start) and solved by the same
null-space Newton in numpy (the |T| equations t^2 = ||w_i||^2 in (eta, t), the kernel's
stopping rule NEWTON_RTOL x POLISH_TOL x (1 + max |c_u| + t^2), no step-halving rule).
Printed: quantiles of |u - u_a| and of the start's error max |x0 - x*| / (1 + t*), and the
steps Newton needs from x* + f (x0 - x*) for f = 1 (today's start) down to 1e-3 (a start f
times as accurate), counts for 0, 1, 2, ... steps.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.common import random_unit  # noqa: E402
from bench.corners import spec_of  # noqa: E402
from pipeline.mechanics.case import Case  # noqa: E402
from pipeline.mechanics.exact import per_robot_active as pa  # noqa: E402
from pipeline.mechanics.exact import per_robot_kernels as pk  # noqa: E402

FACTORS = (1.0, 0.3, 0.1, 0.03, 0.01, 1e-3)
MAX_STEPS = 12


def _system(x, w0, GZ, tidx, starts, e):
    """F (|T|,) and J (|T|, |T|) of the vertex equations at x = (eta, t)."""
    W = w0 + GZ @ x[:e]
    F = np.array([x[e] ** 2 - W[starts[i]:starts[i + 1]] @ W[starts[i]:starts[i + 1]]
                  for i in tidx])
    J = np.array([np.r_[-2.0 * W[starts[i]:starts[i + 1]] @ GZ[starts[i]:starts[i + 1]],
                        2.0 * x[e]] for i in tidx])
    return F, J


def newton_steps(x, w0, GZ, tidx, starts, e, ftol):
    """(steps to |F| <= ftol, x there), MAX_STEPS where it did not get there."""
    for step in range(MAX_STEPS):
        F, J = _system(x, w0, GZ, tidx, starts, e)
        if np.abs(F).max() <= ftol:
            return step, x
        x = x - np.linalg.solve(J, F)
    return MAX_STEPS, x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--system", default="random-4")
    ap.add_argument("--policy", default="optimal_force")
    ap.add_argument("--n", type=int, default=20_000)
    args = ap.parse_args()
    case = Case(spec_of(args.system, policy=args.policy, torque_norm="l2_per_robot"))
    U = random_unit(args.n)
    case.radius(U)
    path = case._solver.active_path
    sv = path.solver
    usable, active, D, z0, slope = path.anchors()
    t, rows, starts = path._table, path._anchor_rows, path._starts
    p, m = sv.p, sv.system.m
    tol = pa.NEWTON_RTOL * sv.POLISH_TOL
    cells = pa.cell_of(U)
    counts = {f: np.zeros(MAX_STEPS + 1, int) for f in FACTORS}
    du_err = []
    for n in range(0, U.shape[0], 4):
        u, c = U[n], cells[n]
        if not usable[c] or t["kind"][rows[c]] != pk.VERTEX:
            continue
        st = rows[c]
        e = t["pe"][st]
        Z, GZ = t["ZX"][st][:, :e], t["GZ"][st][:, :e]
        du = u - D[c]
        zp = z0[c] + slope[c] @ du
        tidx = np.flatnonzero(active[c, :m])
        w0 = sv.A @ u + t["GL"][st] @ u
        x0 = np.r_[Z.T @ (zp[:p] - t["Lp"][st] @ u), zp[p]]
        ftol = tol * (1.0 + np.abs(sv.KF0 @ u).max(initial=0.0) + x0[e] ** 2)
        k, xs = newton_steps(x0.copy(), w0, GZ, tidx, starts, e, ftol)
        if k >= MAX_STEPS:
            continue
        for _ in range(2):                  # x* to rounding
            F, J = _system(xs, w0, GZ, tidx, starts, e)
            xs = xs - np.linalg.solve(J, F)
        du_err.append((np.linalg.norm(du), np.abs(x0 - xs).max() / (1.0 + abs(xs[e]))))
        for f in FACTORS:
            counts[f][newton_steps(xs + f * (x0 - xs), w0, GZ, tidx, starts, e, ftol)[0]] += 1
    du_err = np.array(du_err).reshape(-1, 2)
    q = (0.1, 0.5, 0.9)
    print(f"{args.system} {args.policy}: {du_err.shape[0]} VERTEX cell-anchor starts")
    print("|u - u_a| quantiles 10/50/90 %:", np.quantile(du_err[:, 0], q))
    print("start error quantiles:", np.quantile(du_err[:, 1], q))
    for f in FACTORS:
        print(f"start error x {f:g}: steps 0..{MAX_STEPS}:", counts[f].tolist())


if __name__ == "__main__":
    main()
