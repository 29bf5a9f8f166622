"""Radial-function benchmarks (issue items 1 and 2).

1. ``throughput``: ``Case.radius(U)`` for every system x policy x torque norm, single
   process, at N = 720 (the alpha = 0 circle; ms per call) and at N = 100000 random unit
   directions (directions per second); median of >= 5 timed calls after one warm-up call.
   For the l2 norm also the same directions in blocks of 10000 (one call per block).
2. ``reference``: the same radii solved one direction at a time with Clarabel's own Python
   API and with cvxpy (+ Clarabel), on a subset of directions: time per direction, the speed
   ratio against the vectorised radius, the largest relative difference of the radii.

Reference problems (all per direction d, variables f (2m), z (n_i - 2 per robot), s):

- ``single-stage`` SOCP/LP (the ``optimal_*`` policies, under the policy's balance model):
  max s  s.t.  E f = b d s,  K f >= 0,  w = T d s + S f + H z,  ||w|| <= 1
  (l2: one second-order cone over all joints; l2_per_robot: one per robot; linf: |w_j| <= 1).
  Every feasible problem has the point s = 0, f = 0; a direction without an admissible
  distribution has optimum s = 0 (radius 0).
- ``two-stage`` (``min_squeeze``): LP c* = min sum_i n_i . f s.t. E f = b d, K f >= 0 (wrench
  balance; infeasible: radius 0), then SOCP/LP min t s.t. the same constraints,
  sum_i n_i . f <= c* + 1e-9 (|c*| + m0) and ||w|| <= t; radius 1/t.
- ``policy-rules`` (``class_B``, ``class_C``): the candidate distributions of docs/method.md
  section 5 written out independently per direction (class A: f_i = Q_lin for each cone
  containing Q_lin; class B: per pusher the least squeeze lam from a Clarabel LP; class C: the
  four edge pairs by a 2x2 solve, least total normal force within 1e-9), then for every
  candidate force direction F the SOCP max s s.t. w = (T d + S F) s + H z, ||w|| <= 1,
  and the policy's rule (best: largest radius; class C: least normal force, then largest).
  The speed ratio of these policies is also given against the single-stage solve.
"""
from __future__ import annotations

import time
from itertools import product

import numpy as np
import scipy.sparse as sp

from bench.common import SYSTEMS, case_spec, circle, loadavg, random_unit, timeit
from pipeline.errors import PipelineError
from pipeline.mechanics.case import Case
from pipeline.mechanics.spec import PAPER_POLICIES, POLICIES, TORQUE_NORMS

N_CIRCLE = 720
N_RANDOM = 100_000
TARGET_MS_720 = 5.0
CHUNK = 10_000  # l2 rows: the N' directions also timed in blocks of CHUNK

CLARABEL_TOL = 1e-10  # tol_gap_abs, tol_gap_rel, tol_feas (defaults are 1e-8)
SQUEEZE_RTOL = 1e-9
IN_TOL = 1e-10


def _na(system: str, policy: str, norm: str, reason: str) -> dict:
    return {"system": system, "policy": policy, "torque_norm": norm, "status": "n/a",
            "reason": reason}


def build_case(system: str, policy: str, norm: str, mu=(0.5, 0.5)):
    """(Case, None) or (None, reason) for combinations the core does not implement."""
    if len(SYSTEMS[system]) != 2 and policy in PAPER_POLICIES:
        return None, f"{policy} is defined for 2 robots only (docs/method.md 5)"
    try:
        return Case(case_spec(system, policy=policy, torque_norm=norm, mu=mu)), None
    except PipelineError as exc:
        return None, f"{type(exc).__name__}: {exc}"


# ---------------------------------------------------------------------------------- 1. throughput

def throughput(*, systems=tuple(SYSTEMS), policies=POLICIES, norms=TORQUE_NORMS,
               repeats: int = 5, n_random: int = N_RANDOM, call_cap_s: float = 3.0,
               time_budget_s: float | None = None, min_n: int = N_CIRCLE,
               log=print) -> list[dict]:
    """Time ``Case.radius`` (see the module docstring).

    For the N = ``n_random`` measurement, a combination whose single call would take longer
    than ``call_cap_s`` (predicted from the N = 720 timing) is measured on the first
    N' < N of the same random directions, N' chosen for a call of about ``call_cap_s``;
    the row records N' (``random_n_measured``, at least ``min_n``). Rates are N' / median
    time. ``time_budget_s`` (quick runs only) lets a timing stop before ``repeats`` calls.
    """
    U720 = circle(N_CIRCLE)
    Ubig = random_unit(n_random)
    rows = []
    for system, policy, norm in product(systems, policies, norms):
        case, reason = build_case(system, policy, norm)
        if case is None:
            rows.append(_na(system, policy, norm, reason))
            log(f"  radius {system:11s} {policy:14s} {norm:12s} n/a ({reason[:60]})")
            continue
        spec = case.spec
        load0 = loadavg()
        build = timeit(lambda: Case(spec), repeats=repeats, budget_s=time_budget_s)
        t720 = timeit(lambda: case.radius(U720), repeats=repeats, budget_s=time_budget_s)
        per_dir = t720["median_s"] / N_CIRCLE
        n_meas = n_random
        if per_dir * n_random > call_cap_s:
            n_meas = int(max(min_n, min(n_random, round(call_cap_s / per_dir, -2))))
        U = Ubig[:n_meas]
        tbig = timeit(lambda: case.radius(U), warmup=lambda: case.radius(U[:1000]),
                      repeats=repeats, budget_s=time_budget_s)
        r = case.radius(U)
        chunked = None
        if norm == "l2" and n_meas >= 4 * CHUNK:
            # the same directions in blocks of CHUNK (one radius call per block)
            chunked = timeit(lambda: [case.radius(U[i:i + CHUNK]) for i in range(0, n_meas, CHUNK)],
                             warmup=lambda: case.radius(U[:CHUNK]), repeats=repeats,
                             budget_s=time_budget_s)
        row = {
            "system": system, "policy": policy, "torque_norm": norm, "status": "ok",
            "m": spec.m, "n_joints": case.system.nw,
            "build_ms": 1e3 * build["median_s"],
            "circle_n": N_CIRCLE, "circle_ms": 1e3 * t720["median_s"],
            "circle_ms_min": 1e3 * t720["min_s"], "circle_ms_max": 1e3 * t720["max_s"],
            "circle_repeats": t720["repeats"],
            "circle_dirs_per_s": N_CIRCLE / t720["median_s"],
            "circle_cpu_ms": 1e3 * t720["cpu_median_s"],
            "random_n": n_random, "random_n_measured": n_meas,
            "random_s": tbig["median_s"], "random_s_min": tbig["min_s"],
            "random_s_max": tbig["max_s"], "random_repeats": tbig["repeats"],
            "random_dirs_per_s": n_meas / tbig["median_s"],
            "random_cpu_s": tbig["cpu_median_s"],
            "random_dirs_per_cpu_s": n_meas / max(tbig["cpu_median_s"], 1e-12),
            "random_zero_fraction": float(np.mean(r == 0.0)),
            "random_chunk": CHUNK if chunked else None,
            "random_chunked_dirs_per_s": n_meas / chunked["median_s"] if chunked else None,
            "random_chunked_dirs_per_cpu_s": n_meas / max(chunked["cpu_median_s"], 1e-12) if chunked else None,
            "loadavg_before": load0, "loadavg_after": loadavg(),
        }
        rows.append(row)
        log(f"  radius {system:11s} {policy:14s} {norm:12s} 720: {row['circle_ms']:8.2f} ms   "
            f"random: {row['random_dirs_per_s']:12.0f} dirs/s (N={n_meas})")
    return rows


# ---------------------------------------------------------------------------------- 2. references

def _settings():
    import clarabel

    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = CLARABEL_TOL
    return st


class ClarabelReference:
    """Per-direction reference solves of one case with Clarabel's Python API."""

    def __init__(self, case: Case):
        import clarabel

        self.cl = clarabel
        self.case = case
        s = self.sys = case.system
        self.m, self.nw = s.m, s.nw
        self.nf = 2 * s.m
        self.ks = [h.shape[1] for h in s.H]
        self.kz = int(sum(self.ks))
        self.Hz = np.zeros((s.nw, self.kz))
        off = 0
        for i, sl in enumerate(s.slices):
            self.Hz[sl, off:off + self.ks[i]] = s.H[i]
            off += self.ks[i]
        self.E, self.b = s.balance_matrix(case.spec.balance)
        self.K = s.cone_rows[0]
        self.normals = np.concatenate([c.normal for c in s.contacts])
        self.norm_kind = case.spec.torque_norm
        self.settings = _settings()
        self.statuses: dict[str, int] = {}

    # -- low level
    def _solve(self, P, q, blocks):
        """blocks: list of (A rows (k, n), b (k,), cone kind, cone size)."""
        cl = self.cl
        A = np.vstack([blk[0] for blk in blocks])
        bb = np.concatenate([blk[1] for blk in blocks])
        cones = []
        for _, _, kind, size in blocks:
            if kind == "zero":
                cones.append(cl.ZeroConeT(size))
            elif kind == "nonneg":
                cones.append(cl.NonnegativeConeT(size))
            else:
                cones.append(cl.SecondOrderConeT(size))
        n = A.shape[1]
        Pm = sp.csc_matrix((n, n)) if P is None else sp.csc_matrix(P)
        solver = cl.DefaultSolver(Pm, q, sp.csc_matrix(A), bb, cones, self.settings)
        sol = solver.solve()
        status = str(sol.status)
        self.statuses[status] = self.statuses.get(status, 0) + 1
        return sol, status

    def _norm_blocks(self, W: np.ndarray, w0: np.ndarray, *, t_col: np.ndarray | None):
        """Constraints ||W x + w0|| <= 1 (t_col None) or <= t (t_col: t's unit column)."""
        n = W.shape[1]
        blocks = []
        tvec = np.zeros(n) if t_col is None else t_col
        one = 0.0 if t_col is not None else 1.0
        if self.norm_kind == "linf":
            # slack = t - (W x + w0) >= 0 and t + (W x + w0) >= 0
            blocks.append((W - tvec[None, :], np.full(self.nw, one) - w0, "nonneg", self.nw))
            blocks.append((-W - tvec[None, :], np.full(self.nw, one) + w0, "nonneg", self.nw))
            return blocks
        groups = [slice(0, self.nw)] if self.norm_kind == "l2" else self.sys.slices
        for g in groups:
            k = g.stop - g.start
            A = np.vstack([-tvec[None, :], -W[g]])
            bb = np.concatenate([[one], w0[g]])
            blocks.append((A, bb, "soc", k + 1))
        return blocks

    def single_stage(self, d: np.ndarray) -> float:
        """max s over all admissible distributions (module docstring)."""
        nf, kz, nE = self.nf, self.kz, self.E.shape[0]
        n = nf + kz + 1
        q = np.zeros(n)
        q[-1] = -1.0
        bal = np.zeros((nE, n))
        bal[:, :nf] = self.E
        bal[:, -1] = -(self.b @ d)
        cone = np.zeros((self.K.shape[0], n))
        cone[:, :nf] = -self.K
        W = np.hstack([self.sys.S, self.Hz, (self.sys.T @ d)[:, None]])
        blocks = [(bal, np.zeros(nE), "zero", nE), (cone, np.zeros(len(cone)), "nonneg", len(cone))]
        blocks += self._norm_blocks(W, np.zeros(self.nw), t_col=None)
        sol, status = self._solve(None, q, blocks)
        if status not in ("Solved", "AlmostSolved"):
            return float("nan")
        return max(float(sol.x[-1]), 0.0)

    def two_stage(self, d: np.ndarray) -> float:
        """min_squeeze: least total normal force, then least torque norm (module docstring)."""
        nf, kz, nE = self.nf, self.kz, self.E.shape[0]
        nK = self.K.shape[0]
        rhs = self.b @ d
        blocks = [(self.E, rhs, "zero", nE), (-self.K, np.zeros(nK), "nonneg", nK)]
        sol, status = self._solve(None, self.normals.copy(), blocks)
        if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
            return 0.0
        if status not in ("Solved", "AlmostSolved"):
            return float("nan")
        cstar = float(self.normals @ np.asarray(sol.x))
        tol = SQUEEZE_RTOL * (abs(cstar) + self.sys.m0)
        n = nf + kz + 1
        q = np.zeros(n)
        q[-1] = 1.0
        pad = lambda M: np.hstack([M, np.zeros((M.shape[0], n - M.shape[1]))])
        blocks = [(pad(self.E), rhs, "zero", nE), (pad(-self.K), np.zeros(nK), "nonneg", nK),
                  (pad(self.normals[None, :]), np.array([cstar + tol]), "nonneg", 1)]
        W = np.hstack([self.sys.S, self.Hz, np.zeros((self.nw, 1))])
        tcol = np.zeros(n)
        tcol[-1] = 1.0
        blocks += self._norm_blocks(W, self.sys.T @ d, t_col=tcol)
        sol, status = self._solve(None, q, blocks)
        if status not in ("Solved", "AlmostSolved"):
            return float("nan")
        t = float(sol.x[-1])
        return 1.0 / t if t > 0 else float("inf")

    def fixed_force(self, d: np.ndarray, F: np.ndarray) -> float:
        """max s s.t. w = (T d + S F) s + H z, ||w|| <= 1 (forces F per unit s)."""
        n = self.kz + 1
        q = np.zeros(n)
        q[-1] = -1.0
        W = np.hstack([self.Hz, (self.sys.T @ d + self.sys.S @ F)[:, None]])
        blocks = self._norm_blocks(W, np.zeros(self.nw), t_col=None)
        blocks.append((np.eye(n)[-1:] * -1.0, np.zeros(1), "nonneg", 1))   # s >= 0
        sol, status = self._solve(None, q, blocks)
        if status in ("DualInfeasible", "AlmostDualInfeasible"):
            return float("inf")
        if status not in ("Solved", "AlmostSolved"):
            return float("nan")
        return max(float(sol.x[-1]), 0.0)

    def _in_cone(self, i: int, f: np.ndarray) -> bool:
        c = self.sys.contacts[i]
        return bool(np.all(c.cone_rows @ f >= -IN_TOL * max(np.linalg.norm(f), 1e-300)))

    def _least_lambda(self, Kp: np.ndarray, Q: np.ndarray, e: np.ndarray) -> float | None:
        """Clarabel LP min lam s.t. Kp (Q + lam e) >= 0, lam >= 0 (None if infeasible)."""
        A = np.vstack([-(Kp @ e)[:, None], [[-1.0]]])
        bb = np.concatenate([Kp @ Q, [0.0]])
        sol, status = self._solve(None, np.array([1.0]), [(A, bb, "nonneg", len(bb))])
        if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
            return None
        if status not in ("Solved", "AlmostSolved"):
            return None
        return max(float(sol.x[0]), 0.0)

    def policy_rules(self, d: np.ndarray) -> float:
        """class_B / class_C radius from the written-out rules (module docstring)."""
        s = self.sys
        spec = self.case.spec
        Q = s.m0 * d[:2]
        if np.linalg.norm(Q) <= 1e-12 * np.linalg.norm(d):
            return self.fixed_force(d, np.zeros(self.nf))
        cands = []                                      # (F, normal force)
        for i in range(2):
            if self._in_cone(i, Q):
                F = np.zeros(4)
                F[2 * i:2 * i + 2] = Q
                cands.append(F)
        if cands:
            return max(self.fixed_force(d, F) for F in cands)
        if spec.policy == "class_B":
            pushers = [0, 1] if spec.class_b_pusher == "best" else [int(spec.class_b_pusher) - 1]
            for i in pushers:
                j = 1 - i
                ci, cj = s.contacts[i], s.contacts[j]
                if ci.normal @ Q < -IN_TOL * np.linalg.norm(Q):
                    continue
                if spec.class_b_squeeze == "normal":
                    e = -cj.normal
                else:
                    e = (cj.point - ci.point) / np.linalg.norm(cj.point - ci.point)
                if not self._in_cone(j, -e):
                    continue
                lam = self._least_lambda(ci.cone_rows, Q, e)
                if lam is None:
                    continue
                F = np.zeros(4)
                F[2 * i:2 * i + 2] = Q + lam * e
                F[2 * j:2 * j + 2] = -lam * e
                cands.append(F)
            return max((self.fixed_force(d, F) for F in cands), default=0.0)
        # class_C
        c1, c2 = s.contacts
        pairs = []
        for s1, s2 in product((1, -1), (1, -1)):
            Emat = np.column_stack([c1.edge(s1), c2.edge(s2)])
            if abs(np.linalg.det(Emat)) < 1e-12:
                continue
            a = np.linalg.solve(Emat, Q)
            if np.any(a < -IN_TOL * np.linalg.norm(Q)):
                continue
            F = np.concatenate([a[0] * c1.edge(s1), a[1] * c2.edge(s2)])
            pairs.append((float(self.normals @ F), F))
        if not pairs:
            return 0.0
        least = min(p[0] for p in pairs)
        tol = SQUEEZE_RTOL * (abs(least) + s.m0 * np.linalg.norm(d))
        return max(self.fixed_force(d, F) for sq, F in pairs if sq <= least + tol)

    def policy_radius(self, d: np.ndarray) -> float:
        pol = self.case.spec.policy
        if pol in PAPER_POLICIES:
            return self.policy_rules(d)
        if pol == "min_squeeze":
            return self.two_stage(d)
        return self.single_stage(d)


class CvxpyReference:
    """The single-stage problem in cvxpy (Clarabel solver), compiled once with a parameter
    for d (DPP) and solved once per direction."""

    def __init__(self, case: Case):
        import cvxpy as cp

        self.cp = cp
        s = case.system
        E, b = s.balance_matrix(case.spec.balance)
        K = s.cone_rows[0]
        ks = [h.shape[1] for h in s.H]
        self.d = cp.Parameter(3)
        self.Td = cp.Parameter(s.nw)          # T d (parameter, to keep the problem DPP)
        self.bd = cp.Parameter(E.shape[0])    # b d
        f = cp.Variable(2 * s.m)
        scale = cp.Variable()
        z = cp.Variable(int(sum(ks))) if sum(ks) else None
        w = self.Td * scale + s.S @ f
        if z is not None:
            Hz = np.zeros((s.nw, int(sum(ks))))
            off = 0
            for i, sl in enumerate(s.slices):
                Hz[sl, off:off + ks[i]] = s.H[i]
                off += ks[i]
            w = w + Hz @ z
        cons = [E @ f == self.bd * scale, K @ f >= 0]
        kind = case.spec.torque_norm
        if kind == "l2":
            cons.append(cp.norm(w, 2) <= 1)
        elif kind == "l2_per_robot":
            cons += [cp.norm(w[sl], 2) <= 1 for sl in s.slices]
        else:
            cons.append(cp.norm(w, "inf") <= 1)
        self.T, self.b = s.T, b
        self.scale = scale
        self.prob = cp.Problem(cp.Maximize(scale), cons)
        self.statuses: dict[str, int] = {}

    def single_stage(self, d: np.ndarray) -> float:
        self.Td.value = self.T @ d
        self.bd.value = self.b @ d
        self.prob.solve(solver=self.cp.CLARABEL, tol_gap_abs=CLARABEL_TOL, tol_gap_rel=CLARABEL_TOL,
                        tol_feas=CLARABEL_TOL)
        st = str(self.prob.status)
        self.statuses[st] = self.statuses.get(st, 0) + 1
        if self.scale.value is None:
            return float("nan")
        return max(float(self.scale.value), 0.0)


def _compare(r_vec: np.ndarray, r_ref: np.ndarray) -> dict:
    """Largest relative difference over directions with a nonzero radius; zeros: a radius
    below 1e-7 x the largest radius of the subset counts as 0 (the solvers return s ~ 1e-10
    rather than exactly 0 where no distribution exists)."""
    r_vec, r_ref = np.asarray(r_vec, float), np.asarray(r_ref, float)
    finite = np.isfinite(r_ref)
    big = max(float(np.max(np.abs(r_vec))), float(np.max(np.abs(r_ref[finite]), initial=0.0)), 1e-300)
    thr = 1e-7 * big
    z_vec, z_ref = r_vec <= thr, r_ref <= thr
    both = ~z_vec & ~z_ref & finite
    rel = np.abs(r_vec[both] - r_ref[both]) / np.abs(r_ref[both])
    return {
        "n": int(r_vec.size), "n_zero_both": int(np.sum(z_vec & z_ref)),
        "n_zero_mismatch": int(np.sum(z_vec != z_ref)), "n_failed": int(np.sum(~finite)),
        "max_rel_diff": float(rel.max()) if rel.size else 0.0,
        "median_rel_diff": float(np.median(rel)) if rel.size else 0.0,
        "max_abs_diff_at_zero": float(np.max(np.abs(r_vec - r_ref)[z_vec | z_ref], initial=0.0)),
    }


def _per_direction(fn, D) -> tuple[np.ndarray, float]:
    """Radii and the median wall time per direction (each direction timed separately)."""
    out, times = [], []
    for d in D:
        t0 = time.perf_counter()
        out.append(fn(d))
        times.append(time.perf_counter() - t0)
    return np.array(out), float(np.median(times))


def reference_directions(n: int) -> np.ndarray:
    """n/2 directions of the alpha = 0 circle (evenly spread over the 720) and n/2 random
    unit directions (the first of the N = 100000 set)."""
    half = n // 2
    idx = np.linspace(0, N_CIRCLE, half, endpoint=False).astype(int)
    return np.vstack([circle(N_CIRCLE)[idx], random_unit(N_RANDOM)[:n - half]])


def reference(throughput_rows: list[dict], *, systems=tuple(SYSTEMS), policies=POLICIES,
              norms=TORQUE_NORMS, n_clarabel: int = 200, n_cvxpy: int = 100,
              log=print) -> list[dict]:
    """Per-direction Clarabel / cvxpy solves against ``Case.radius`` (module docstring).

    Speed ratio = (reference time per direction) x (vectorised rate at N = 100000, from
    ``throughput_rows``); also against the N = 720 call (``ratio_vs_circle``).
    """
    rates = {(r["system"], r["policy"], r["torque_norm"]): r for r in throughput_rows
             if r.get("status") == "ok"}
    D = reference_directions(n_clarabel)
    Dc = D[np.linspace(0, len(D), n_cvxpy, endpoint=False).astype(int)] if n_cvxpy else D[:0]
    rows = []
    for system, policy, norm in product(systems, policies, norms):
        case, reason = build_case(system, policy, norm)
        if case is None:
            rows.append(_na(system, policy, norm, reason))
            continue
        ref = ClarabelReference(case)
        r_vec = case.radius(D)
        kind = {"class_B": "policy-rules", "class_C": "policy-rules",
                "min_squeeze": "two-stage"}.get(policy, "single-stage")
        ref.policy_radius(D[0])                           # warm-up (imports, first solve)
        r_ref, t_ref = _per_direction(ref.policy_radius, D)
        if kind == "single-stage":
            r_single, t_single = r_ref, t_ref
        else:
            r_single, t_single = _per_direction(ref.single_stage, D)
        row = {"system": system, "policy": policy, "torque_norm": norm, "status": "ok",
               "reference": kind, "n_directions": len(D),
               "clarabel_ms_per_dir": 1e3 * t_ref,
               "clarabel_single_stage_ms_per_dir": 1e3 * t_single,
               "accuracy_clarabel": _compare(r_vec, r_ref),
               "clarabel_statuses": dict(ref.statuses)}
        if kind != "single-stage":
            row["single_stage_vs_policy_max_rel"] = _compare(r_vec, r_single)["max_rel_diff"]
        if n_cvxpy:
            cref = CvxpyReference(case)
            cref.single_stage(Dc[0])                       # warm-up: compiles the problem
            r_cv, t_cv = _per_direction(cref.single_stage, Dc)
            row["cvxpy_n_directions"] = len(Dc)
            row["cvxpy_ms_per_dir"] = 1e3 * t_cv
            row["cvxpy_statuses"] = dict(cref.statuses)
            idx = np.linspace(0, len(D), n_cvxpy, endpoint=False).astype(int)
            # cvxpy solves the single-stage problem: compare it with Clarabel's single stage,
            # and with the vectorised radius where that is the policy's problem
            row["cvxpy_vs_clarabel_single_stage"] = _compare(r_single[idx], r_cv)
            if kind == "single-stage":
                row["accuracy_cvxpy"] = _compare(r_vec[idx], r_cv)
        tp = rates.get((system, policy, norm))
        if tp:
            row["vectorised_dirs_per_s"] = tp["random_dirs_per_s"]
            row["ratio_vs_clarabel"] = t_ref * tp["random_dirs_per_s"]
            row["ratio_vs_clarabel_single_stage"] = t_single * tp["random_dirs_per_s"]
            row["ratio_vs_clarabel_circle"] = t_ref * tp["circle_dirs_per_s"]
            if n_cvxpy:
                row["ratio_vs_cvxpy"] = t_cv * tp["random_dirs_per_s"]
        rows.append(row)
        acc = row["accuracy_clarabel"]
        log(f"  ref    {system:11s} {policy:14s} {norm:12s} {kind:12s} clarabel "
            f"{row['clarabel_ms_per_dir']:.3f} ms/dir  cvxpy {row.get('cvxpy_ms_per_dir', float('nan')):.2f} "
            f"ms/dir  ratio {row.get('ratio_vs_clarabel', float('nan')):8.1f}x  max rel "
            f"{acc['max_rel_diff']:.1e}  zero mismatch {acc['n_zero_mismatch']}")
    return rows
