"""Shared system builders and independent reference computations for the mechanics tests.

Builders (plain functions, no downloads): :func:`robot`, :func:`case_I_spec`,
:func:`case_II_spec`, :func:`case_III_spec`, :func:`three_arm_spec`, :func:`random_spec` (numpy Generator) and the
hypothesis strategy :func:`spec_strategy`; in the YAML input shape, :func:`robot_dict`,
:func:`case_I_dict` (a dict) and :func:`case_I_yaml` (the text of its ``robots:`` block).

References (written from textbook formulas, never calling the code under test):
planar forward kinematics, the analytic tip Jacobian, the mass matrix as the Hessian of the
kinetic energy of the links, the per-robot torque maps, the exact radii as a cvxpy/Clarabel
program, and the linf null-space minimax by scipy linprog.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize
from hypothesis import assume
from hypothesis import strategies as st

from pipeline.mechanics.spec import CaseSpec, RobotSpec

M0 = 1.0
J0 = 1.0 / 6.0


# =========================================================================== builders

def robot(q_deg, point, normal_deg, mu, *, length=None, mass=None, com=None, inertia=None,
          torque_limit=None) -> RobotSpec:
    """A RobotSpec; defaults: unit links, unit masses, uniform rods, taumax 1."""
    n = len(q_deg)
    length = tuple(float(x) for x in (length if length is not None else [1.0] * n))
    mass = tuple(float(x) for x in (mass if mass is not None else [1.0] * n))
    com = tuple(float(x) for x in (com if com is not None else [l / 2 for l in length]))
    inertia = tuple(float(x) for x in (inertia if inertia is not None
                                       else [m * l * l / 12 for m, l in zip(mass, length)]))
    torque_limit = tuple(float(x) for x in (torque_limit if torque_limit is not None else [1.0] * n))
    return RobotSpec(length=length, mass=mass, com=com, inertia=inertia, torque_limit=torque_limit,
                     q_deg=tuple(float(x) for x in q_deg), point=(float(point[0]), float(point[1])),
                     normal_deg=float(normal_deg), mu=float(mu))


def case_spec(robots, *, policy="class_B", torque_norm="l2", class_b_pusher="best",
              class_b_squeeze="contact_line", object_mass=M0, object_inertia=J0, name="test"):
    return CaseSpec(robots=tuple(robots), object_mass=float(object_mass),
                    object_inertia=float(object_inertia), policy=policy, torque_norm=torque_norm,
                    class_b_pusher=str(class_b_pusher), class_b_squeeze=class_b_squeeze, name=name)


def case_I_spec(mu1=0.5, mu2=0.5, policy="class_B", **opts) -> CaseSpec:
    """Paper case I (docs/method.md section 7): 2-link arms, opposed normals."""
    return case_spec([robot((90, -90), (-0.5, 0.0), 0.0, mu1),
                      robot((90, 90), (0.5, 0.0), 180.0, mu2)], policy=policy, name="case-I", **opts)


def case_II_spec(mu1=0.5, mu2=0.5, policy="class_B", **opts) -> CaseSpec:
    """Paper case II: 3-link arms, opposed normals."""
    return case_spec([robot((90, -45, -45), (-0.5, 0.0), 0.0, mu1),
                      robot((90, 45, 45), (0.5, 0.0), 180.0, mu2)], policy=policy, name="case-II", **opts)


def case_III_spec(mu1=0.5, mu2=0.5, policy="class_B", **opts) -> CaseSpec:
    """Paper case III: robot 1 pushes along its last link at 45 deg."""
    return case_spec([robot((90, -90, 45), (-0.5, 0.0), 45.0, mu1),
                      robot((90, 45, 45), (0.5, 0.0), 180.0, mu2)], policy=policy, name="case-III", **opts)


def three_arm_spec(policy="min_squeeze", **opts) -> CaseSpec:
    """Case II plus a third 3-link arm at q = (0, 60, 30) deg touching (0, -0.5) with normal
    90 deg, mu 0.5 everywhere (issue 15's three-robot system, bench/corners.py)."""
    return case_spec([robot((90, -45, -45), (-0.5, 0.0), 0.0, 0.5),
                      robot((90, 45, 45), (0.5, 0.0), 180.0, 0.5),
                      robot((0, 60, 30), (0.0, -0.5), 90.0, 0.5)], policy=policy,
                     name="three-3link", **opts)


def robot_dict(x: float, normal: float, q=(90, -90), mu=0.5, **links) -> dict:
    """A robot in the YAML shape touching (x, 0) with inward normal ``normal`` deg (two unit
    links unless ``links`` says otherwise)."""
    n = len(q)
    return {"links": {"length": [1.0] * n, "mass": [1.0] * n, **links}, "q_deg": list(q),
            "contact": {"point": [x, 0.0], "normal_deg": normal, "mu": mu}}


def case_I_dict(**extra) -> dict:
    """Paper case I (as :func:`case_I_spec`) as a system dict in the YAML shape."""
    return {"robots": [robot_dict(-0.5, 0), robot_dict(0.5, 180, q=(90, 90))], **extra}


def case_I_yaml(*, mu: float | None = None, indent: int = 4) -> str:
    """The ``robots:`` block of paper case I (as :func:`case_I_spec`) as YAML text, indented
    by ``indent`` spaces to sit under a system name; the contacts give ``mu`` when not None
    (else the sweep must give it, e.g. by a ``mu`` axis)."""
    friction = "" if mu is None else f", mu: {mu}"
    pad = " " * indent
    return (f"{pad}robots:\n"
            f"{pad}  - links: {{length: [1, 1], mass: [1, 1]}}\n"
            f"{pad}    q_deg: [90, -90]\n"
            f"{pad}    contact: {{point: [-0.5, 0.0], normal_deg: 0{friction}}}\n"
            f"{pad}  - links: {{length: [1, 1], mass: [1, 1]}}\n"
            f"{pad}    q_deg: [90, 90]\n"
            f"{pad}    contact: {{point: [0.5, 0.0], normal_deg: 180{friction}}}\n")


def _conditioned(length, q_rad, min_rcond=0.05) -> bool:
    sv = np.linalg.svd(jacobian(length, q_rad), compute_uv=False)
    return sv[-1] / sv[0] > min_rcond


def random_robot(rng: np.random.Generator, n_links: int, point, normal_deg, mu) -> RobotSpec:
    """A random well-conditioned arm (sigma_min/sigma_max(J) > 0.05)."""
    while True:
        length = rng.uniform(0.4, 1.4, n_links)
        q = rng.uniform(-170, 170, n_links)
        if _conditioned(length, np.deg2rad(q)):
            break
    mass = rng.uniform(0.3, 2.0, n_links)
    com = length * rng.uniform(0.15, 0.85, n_links)
    inertia = mass * length ** 2 * rng.uniform(0.02, 0.2, n_links)
    tmax = rng.uniform(0.5, 3.0, n_links)
    return robot(q, point, normal_deg, mu, length=length, mass=mass, com=com, inertia=inertia,
                 torque_limit=tmax)


def random_spec(rng: np.random.Generator, m=2, n_links=(2, 4), mu=(0.0, 1.5), **opts) -> CaseSpec:
    """m random robots with 2..4 links, contacts on a circle around the object's centre
    (distinct points), random normals and frictions, random object mass/inertia."""
    ang = rng.uniform(0, 2 * np.pi) + np.arange(m) * 2 * np.pi / m + rng.uniform(-0.6, 0.6, m) / m
    robots = []
    for i in range(m):
        rad = rng.uniform(0.2, 0.8)
        p = (rad * np.cos(ang[i]), rad * np.sin(ang[i]))
        # normals roughly inward with spread, sometimes arbitrary
        nd = np.rad2deg(ang[i] + np.pi) + rng.uniform(-80, 80)
        n = int(rng.integers(n_links[0], n_links[1] + 1))
        robots.append(random_robot(rng, n, p, nd, rng.uniform(*mu)))
    return case_spec(robots, object_mass=rng.uniform(0.5, 2.0), object_inertia=rng.uniform(0.05, 0.5),
                     **opts)


def spec_strategy(m=2, n_links=(2, 4), mu=(0.0, 1.5), **opts):
    """Hypothesis strategy of random CaseSpecs (draws a seed, then :func:`random_spec`;
    seeds shrink towards 0, which is enough for reproduction)."""
    from hypothesis import strategies as st
    return st.integers(0, 2 ** 32 - 1).map(
        lambda s: random_spec(np.random.default_rng(s), m=m, n_links=n_links, mu=mu, **opts))


def with_options(spec: CaseSpec, **kw) -> CaseSpec:
    from dataclasses import replace
    return replace(spec, **kw)


# =========================================================================== directions

def planar(theta_deg, alpha=0.0) -> np.ndarray:
    t = np.deg2rad(np.atleast_1d(np.asarray(theta_deg, float)))
    return np.column_stack([np.cos(t), np.sin(t), np.full_like(t, alpha)])


def unit_dirs(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


# =========================================================================== kinematics

def abs_angles(q_rad) -> np.ndarray:
    return np.cumsum(np.asarray(q_rad, float))


def joint_positions(length, q_rad, base=(0.0, 0.0)) -> np.ndarray:
    """Joint positions (n + 1, 2): joint 1 at the base, the tip last."""
    th = abs_angles(q_rad)
    steps = np.column_stack([np.asarray(length) * np.cos(th), np.asarray(length) * np.sin(th)])
    return np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]) + np.asarray(base)


def tip_position(length, q_rad) -> np.ndarray:
    return joint_positions(length, q_rad)[-1]


def jacobian(length, q_rad) -> np.ndarray:
    """Analytic tip Jacobian: column j = sum_{k >= j} l_k (-sin th_k, cos th_k)."""
    th = abs_angles(q_rad)
    l = np.asarray(length, float)
    cols = [np.array([-np.sum(l[j:] * np.sin(th[j:])), np.sum(l[j:] * np.cos(th[j:]))])
            for j in range(len(l))]
    return np.column_stack(cols)


def kinetic_energy(length, mass, com, inertia, q_rad, qdot) -> float:
    """T = sum_k 1/2 m_k |v_k|^2 + 1/2 I_k w_k^2 from the link velocities
    v_k = sum_{i<k} l_i w_i (-sin th_i, cos th_i) + c_k w_k (-sin th_k, cos th_k), w_k = sum_{j<=k} qdot_j."""
    th = abs_angles(q_rad)
    w = np.cumsum(np.asarray(qdot, float))
    T = 0.0
    v_joint = np.zeros(2)
    for k in range(len(length)):
        perp = np.array([-np.sin(th[k]), np.cos(th[k])])
        v = v_joint + com[k] * w[k] * perp
        T += 0.5 * mass[k] * v @ v + 0.5 * inertia[k] * w[k] ** 2
        v_joint = v_joint + length[k] * w[k] * perp
    return T


def mass_matrix_energy(length, mass, com, inertia, q_rad) -> np.ndarray:
    """M = Hessian of the kinetic energy in qdot (exact for a quadratic form by
    polarisation: M_ij = T(e_i + e_j) - T(e_i) - T(e_j), M_ii = 2 T(e_i))."""
    n = len(length)
    E = np.eye(n)
    t = [kinetic_energy(length, mass, com, inertia, q_rad, E[i]) for i in range(n)]
    M = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            M[i, j] = 2 * t[i] if i == j else (
                kinetic_energy(length, mass, com, inertia, q_rad, E[i] + E[j]) - t[i] - t[j])
    return M


def mass_matrix_2link(l1, m1, m2, c1, c2, I1, I2, q2) -> np.ndarray:
    """Textbook 2-link planar arm mass matrix (e.g. Spong, Robot Modeling and Control, 7.4)."""
    h = m2 * l1 * c2 * np.cos(q2)
    M11 = m1 * c1 ** 2 + I1 + m2 * (l1 ** 2 + c2 ** 2) + I2 + 2 * h
    M12 = m2 * c2 ** 2 + I2 + h
    M22 = m2 * c2 ** 2 + I2
    return np.array([[M11, M12], [M12, M22]])


def jacobian_2link(l1, l2, q1, q2) -> np.ndarray:
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


# =========================================================================== torque maps

def robot_dynamics(r: RobotSpec):
    """Independent (M, J, base, D) of one robot from the formulas above."""
    q = np.deg2rad(r.q_deg)
    M = mass_matrix_energy(r.length, r.mass, r.com, r.inertia, q)
    J = jacobian(r.length, q)
    base = np.asarray(r.point) - tip_position(r.length, q)
    D = np.diag(1.0 / np.asarray(r.torque_limit))
    return M, J, base, D


def contact_B(point) -> np.ndarray:
    return np.array([[1.0, 0.0, -point[1]], [0.0, 1.0, point[0]]])


def robot_maps(r: RobotSpec):
    """(T, S, H) of one robot: w = T u + S f + H z, T = D M J^+ B, S = D J^T, H = D M N."""
    M, J, _, D = robot_dynamics(r)
    N = scipy.linalg.null_space(J)
    return D @ M @ np.linalg.pinv(J) @ contact_B(r.point), D @ J.T, D @ M @ N


def robot_torque_l2(r: RobotSpec, u, f) -> np.ndarray:
    """Weighted torques of one robot with the l2-least null-space motion (least squares)."""
    T, S, H = robot_maps(r)
    a = T @ u + S @ f
    if H.shape[1] == 0:
        return a
    z, *_ = np.linalg.lstsq(H, -a, rcond=None)
    return a + H @ z


def robot_torque_linf(r: RobotSpec, u, f) -> float:
    """min_z max_j |(T u + S f + H z)_j| by scipy linprog (HiGHS)."""
    T, S, H = robot_maps(r)
    a = T @ u + S @ f
    k = H.shape[1]
    if k == 0:
        return float(np.max(np.abs(a)))
    n = a.size
    c = np.zeros(k + 1)
    c[-1] = 1.0
    A = np.vstack([np.hstack([H, -np.ones((n, 1))]), np.hstack([-H, -np.ones((n, 1))])])
    b = np.concatenate([-a, a])
    res = scipy.optimize.linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * (k + 1), method="highs",
                                 options=dict(primal_feasibility_tolerance=1e-10,
                                              dual_feasibility_tolerance=1e-10))
    assert res.status == 0, res.message
    return float(res.fun)


def robot_torque_norms(spec: CaseSpec, u, F, norm: str) -> np.ndarray:
    """Per-robot torque norms ||w_i||_2 (l2, l2_per_robot) or max_j |w_ij| (linf), each with its
    own optimal null-space motion, for direction u (3,) and stacked forces F (2m,)."""
    out = []
    for i, r in enumerate(spec.robots):
        f = F[2 * i:2 * i + 2]
        if norm == "linf":
            out.append(robot_torque_linf(r, u, f))
        else:
            out.append(np.linalg.norm(robot_torque_l2(r, u, f)))
    return np.array(out)


def total_norm(spec: CaseSpec, u, F, norm: str) -> float:
    per = robot_torque_norms(spec, u, F, norm)
    return float(np.sqrt(np.sum(per ** 2)) if norm == "l2" else np.max(per))


# =========================================================================== contacts

def normal_vec(r: RobotSpec) -> np.ndarray:
    a = np.deg2rad(r.normal_deg)
    return np.array([np.cos(a), np.sin(a)])


def tangent_vec(r: RobotSpec) -> np.ndarray:
    n = normal_vec(r)
    return np.array([-n[1], n[0]])


def edge_vec(r: RobotSpec, sign: int) -> np.ndarray:
    return (normal_vec(r) + sign * r.mu * tangent_vec(r)) / np.hypot(1.0, r.mu)


def in_cone_ref(r: RobotSpec, f, tol=1e-9, scale=0.0) -> bool:
    """|t.f| <= mu n.f, with a tolerance tol max(|f|, scale) (plus 1e-13 N for numerically
    zero forces); ``scale`` is the size of the whole distribution the force belongs to."""
    s = tol * max(np.linalg.norm(f), scale) + 1e-13
    return abs(tangent_vec(r) @ f) <= r.mu * (normal_vec(r) @ f) + s


def on_edge_ref(r: RobotSpec, f, tol=1e-9) -> bool:
    """f is a nonnegative multiple of one edge ray of the cone."""
    nf = np.linalg.norm(f)
    if nf <= tol:
        return True
    return any(np.linalg.norm(f / nf - edge_vec(r, s)) <= tol * 10 for s in (1, -1))


def cone_matrix(r: RobotSpec) -> np.ndarray:
    """Rows k with k . f >= 0 iff f in the cone: mu n -+ t (and n, which is implied for mu > 0)."""
    n, t = normal_vec(r), tangent_vec(r)
    return np.array([r.mu * n - t, r.mu * n + t, n])


# =========================================================================== exact reference

#: Clarabel's tolerances for the reference programs of the tests
CLARABEL_OPTS = dict(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11, tol_ktratio=1e-9,
                     max_iter=400)
#: the references' retry where Clarabel cannot reach CLARABEL_OPTS' 1e-11
LOOSE = dict(tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9)


def solve_clarabel(cp, prob, opts=CLARABEL_OPTS) -> str:
    """prob.solve by Clarabel at ``opts``, again at LOOSE where that fails or ends
    inaccurate (Clarabel stalls on some programs at 1e-11: its solution at 1e-9 is
    accurate, its stalled one may be off by 1e-6; on random_spec(default_rng(68399))'s
    hold program with gravity its dual residual climbed to 3.7e-4, a SolverError).
    Returns prob.status."""
    try:
        prob.solve(solver="CLARABEL", **opts)
        again = prob.status.endswith("_inaccurate")
    except cp.error.SolverError:
        again = True
    if again:
        prob.solve(solver="CLARABEL", **{**opts, **LOOSE})
    return prob.status


def least_squeeze_lp(spec: CaseSpec, balance: str, u) -> float | None:
    """Least total normal force sum_i n_i . f_i over the cone forces that balance the object
    at u = (ax, ay, alpha) (m0 (a - g) = sum_i f_i; under wrench balance also
    J0 alpha = sum_i p_i x f_i), by scipy linprog (HiGHS); None if no cone forces balance it."""
    m = spec.m
    c = np.concatenate([normal_vec(r) for r in spec.robots])
    Aeq = np.hstack([np.eye(2)] * m)
    beq = spec.object_mass * (np.asarray(u, float)[:2] - np.asarray(spec.gravity, float))
    if balance == "wrench":
        Aeq = np.vstack([Aeq, np.concatenate([[-r.point[1], r.point[0]] for r in spec.robots])])
        beq = np.append(beq, spec.object_inertia * u[2])
    Aub = scipy.linalg.block_diag(*[-cone_matrix(r) for r in spec.robots])
    res = scipy.optimize.linprog(c, A_ub=Aub, b_ub=np.zeros(Aub.shape[0]), A_eq=Aeq, b_eq=beq,
                                 bounds=[(None, None)] * (2 * m), method="highs")
    if res.status == 2:
        return None
    assert res.status == 0, res.message
    return float(res.fun)


def norm_constraints(cp, norm: str, W: list, bound) -> list:
    """cvxpy constraints torque norm <= bound on the robots' weighted torques W (a list of
    expressions, robot by robot): l2 over all joints, l2 per robot, or the largest |w|."""
    if norm == "l2":
        return [cp.norm(cp.hstack(W), 2) <= bound]
    if norm == "l2_per_robot":
        return [cp.norm(w, 2) <= bound for w in W]
    return [cp.norm(w, "inf") <= bound for w in W]


class ExactReference:
    """Exact radii by a conic program (cvxpy + Clarabel), built once per system with the
    direction as a Parameter:

        max s  s.t.  sum_i f_i = m0 s (dx, dy)   [+ sum_i p_i x f_i = J0 s dalpha  (wrench)]
                     K_i f_i >= 0,  w_i = T_i s d + S_i f_i + H_i z_i,  ||w|| <= 1

    ||w|| is the stacked 2-norm (l2), max_i ||w_i||_2 (l2_per_robot) or max |w_ij| (linf).
    T, S, H come from :func:`robot_maps` (independent kinematics/dynamics).

    :meth:`min_squeeze_radius` is the two-stage program: an LP (scipy HiGHS) for the least total
    normal force at u = d, then the least torque norm among the (near-)optimal forces.
    """

    def __init__(self, spec: CaseSpec, balance: str, norm: str):
        import cvxpy as cp
        self.cp = cp
        self.spec, self.balance, self.norm = spec, balance, norm
        m = spec.m
        self.d = cp.Parameter(3)
        s = cp.Variable(nonneg=True)
        F = [cp.Variable(2) for _ in range(m)]
        maps = [robot_maps(r) for r in spec.robots]
        Z = [cp.Variable(H.shape[1]) if H.shape[1] else None for _, _, H in maps]
        u = cp.Variable(3)
        cons = [u == s * self.d]
        cons += self._balance(F, u)
        cons += [cone_matrix(r) @ f >= 0 for r, f in zip(spec.robots, F)]
        W = []
        for (T, S, H), f, z in zip(maps, F, Z):
            w = T @ u + S @ f
            if z is not None:
                w = w + H @ z
            W.append(w)
        cons += self._norm_cons(W, 1.0)
        self.s = s
        self.prob = cp.Problem(cp.Maximize(s), cons)
        # min_squeeze stage 1 (LP at u = d) and stage 2 (least norm with the squeeze bounded)
        normals = [normal_vec(r) for r in spec.robots]
        self.sq_bound = cp.Parameter()
        F2 = [cp.Variable(2) for _ in range(m)]
        Z2 = [cp.Variable(H.shape[1]) if H.shape[1] else None for _, _, H in maps]
        t = cp.Variable()
        W2 = []
        for (T, S, H), f, z in zip(maps, F2, Z2):
            w = T @ self.d + S @ f
            if z is not None:
                w = w + H @ z
            W2.append(w)
        sq2 = sum(n @ f for n, f in zip(normals, F2))
        cons2 = (self._balance(F2, self.d) + [cone_matrix(r) @ f >= 0 for r, f in zip(spec.robots, F2)]
                 + [sq2 <= self.sq_bound] + self._norm_cons(W2, t))
        self.qp = cp.Problem(cp.Minimize(t), cons2)

    def _balance(self, F, u):
        spec = self.spec
        cons = [sum(F) == spec.object_mass * u[:2]]
        if self.balance == "wrench":
            mom = sum(r.point[0] * f[1] - r.point[1] * f[0] for r, f in zip(spec.robots, F))
            cons.append(mom == spec.object_inertia * u[2])
        return cons

    def _norm_cons(self, W, bound):
        return norm_constraints(self.cp, self.norm, W, bound)

    SOLVER_OPTS = CLARABEL_OPTS

    def radius(self, d) -> float:
        self.d.value = np.asarray(d, float)
        status = solve_clarabel(self.cp, self.prob, self.SOLVER_OPTS)
        assert status in ("optimal", "optimal_inaccurate"), status
        return float(self.s.value)

    def least_squeeze(self, d) -> float | None:
        """Stage 1: least total normal force at u = d (:func:`least_squeeze_lp`)."""
        return least_squeeze_lp(self.spec, self.balance, d)

    def min_squeeze_radius(self, d) -> float:
        cp = self.cp
        self.d.value = np.asarray(d, float)
        opt = self.least_squeeze(d)
        if opt is None:
            return 0.0
        # the least slack first: where the torque norm falls steeply as the squeeze bound is
        # relaxed, 1e-10 moved the radius by 1.2e-7 (random_spec(default_rng(950457)), m = 4,
        # linf; 1e-12 gave the solver's value to 1.2e-9)
        for slack in (1e-12, 1e-11, 1e-10, 1e-9, 1e-8):
            self.sq_bound.value = opt + slack * (abs(opt) + self.spec.object_mass)
            try:
                self.qp.solve(solver="CLARABEL", **self.SOLVER_OPTS)
            except cp.error.SolverError:
                continue
            if self.qp.status in ("optimal", "optimal_inaccurate"):
                return 1.0 / float(self.qp.value)
        raise AssertionError(f"stage-2 program failed at d = {d}")


# =========================================================================== paper policies

def object_force(spec: CaseSpec, u) -> np.ndarray:
    return spec.object_mass * np.asarray(u, float)[:2]


def class_b_candidates(spec: CaseSpec, u):
    """Independent class-B distributions (list of (pusher 1-based, F (4,))) at direction u,
    for the pushers allowed by spec.class_b_pusher and spec.class_b_squeeze: f_i = Q + lam e,
    f_j = -lam e with the least lam >= 0 putting f_i in C_i (docs/method.md section 5)."""
    Q = object_force(spec, u)
    pushers = [0, 1] if spec.class_b_pusher == "best" else [int(spec.class_b_pusher) - 1]
    out = []
    for i in pushers:
        j = 1 - i
        ri, rj = spec.robots[i], spec.robots[j]
        if normal_vec(ri) @ Q < 0:
            continue
        if spec.class_b_squeeze == "normal":
            e = -normal_vec(rj)
        else:
            e = np.asarray(rj.point) - np.asarray(ri.point)
            e = e / np.linalg.norm(e)
        if not in_cone_ref(rj, -e, tol=1e-12):
            continue
        lo, hi = 0.0, np.inf
        feasible = True
        for k in cone_matrix(ri):
            ke, kq = k @ e, k @ Q
            if ke > 1e-14:
                lo = max(lo, -kq / ke)
            elif ke < -1e-14:
                hi = min(hi, -kq / ke)
            elif kq < 0:
                feasible = False
        if not feasible or lo > hi * (1 + 1e-12) + 1e-14:
            continue
        F = np.zeros(4)
        F[2 * i:2 * i + 2] = Q + lo * e
        F[2 * j:2 * j + 2] = -lo * e
        out.append((i + 1, F))
    return out


def class_c_candidates(spec: CaseSpec, u):
    """Independent class-C distributions: list of ((s1, s2), F, total normal force)."""
    Q = object_force(spec, u)
    r1, r2 = spec.robots
    out = []
    for s1 in (1, -1):
        for s2 in (1, -1):
            E = np.column_stack([edge_vec(r1, s1), edge_vec(r2, s2)])
            if abs(np.linalg.det(E)) < 1e-12:
                continue
            a = np.linalg.solve(E, Q)
            if np.all(a >= 0):
                F = np.concatenate([a[0] * E[:, 0], a[1] * E[:, 1]])
                out.append(((s1, s2), F, a[0] / np.hypot(1, r1.mu) + a[1] / np.hypot(1, r2.mu)))
    return out


def paper_radius(spec: CaseSpec, u, norm: str | None = None) -> float:
    """Independent radius of the paper policies (class A in the cones, else class B or C)."""
    norm = norm or spec.torque_norm
    Q = object_force(spec, u)
    if np.linalg.norm(Q) <= 1e-12 * np.linalg.norm(u):
        return 1.0 / total_norm(spec, u, np.zeros(2 * spec.m), norm)
    inside = [i for i, r in enumerate(spec.robots) if in_cone_ref(r, Q, tol=0)]
    if inside:
        best = 0.0
        for i in inside:
            F = np.zeros(2 * spec.m)
            F[2 * i:2 * i + 2] = Q
            best = max(best, 1.0 / total_norm(spec, u, F, norm))
        return best
    if spec.policy == "class_B":
        cands = class_b_candidates(spec, u)
        return max([1.0 / total_norm(spec, u, F, norm) for _, F in cands], default=0.0)
    cands = class_c_candidates(spec, u)
    if not cands:
        return 0.0
    least = min(c[2] for c in cands)
    return max(1.0 / total_norm(spec, u, F, norm) for _, F, sq in cands
               if sq <= least + 1e-9 * (abs(least) + spec.object_mass))


@st.composite
def arm_specs(draw, n_min=2, n_max=4, *, min_rcond=1e-3):
    """Hypothesis strategy: a random planar arm (RobotSpec) of n_min..n_max links with
    positive masses and inertias, a random contact and mu, and a posture whose tip Jacobian
    has sigma_min / sigma_max > ``min_rcond`` (away from singular postures)."""
    n = draw(st.integers(n_min, n_max))
    fl = lambda lo, hi: st.floats(lo, hi, allow_nan=False)
    length = [draw(fl(0.3, 1.5)) for _ in range(n)]
    mass = [draw(fl(0.1, 3.0)) for _ in range(n)]
    com = [l * draw(fl(0.0, 1.0)) for l in length]
    inertia = [draw(fl(0.01, 0.5)) for _ in range(n)]   # > 0, as the config requires
    tmax = [draw(fl(0.2, 5.0)) for _ in range(n)]
    q = [draw(fl(-179.0, 179.0)) for _ in range(n)]
    sv = np.linalg.svd(jacobian(length, np.deg2rad(q)), compute_uv=False)
    assume(sv[-1] / sv[0] > min_rcond)
    point = (draw(fl(-1.0, 1.0)), draw(fl(-1.0, 1.0)))
    return robot(q, point, draw(fl(-180, 180)), draw(fl(0, 1.5)), length=length, mass=mass,
                 com=com, inertia=inertia, torque_limit=tmax)
