"""Force-distribution policies as finite sets of linear force maps (method.md section 5).

Every policy used here realises, at each direction u, one of finitely many linear force maps
F = phi u (phi of shape (2m, 3), stacked forces f_1x, f_1y, f_2x, ...), chosen by a rule:

- ``best``: among the admissible maps (every f_i in its cone, the map's guards >= 0), the one
  with the least torque norm (the largest radius);
- ``least_squeeze``: among the admissible maps, the least total normal force sum_i n_i . f_i,
  then the least torque norm.

A policy is a list of :class:`Stage` s; a direction is handled by the stage whose scope it is in:
``zero`` (ax = ay = 0: no contact force needed), ``in_cone`` (Q_lin in some cone), ``outside``
(in no cone) or ``all``. No admissible map in its stage: radius 0.

Paper policies (force balance, m = 2 for classes B and C):
  class A  A_i : f_i = Q_lin, the others 0                                 (rule best)
  class B  B_ik: f_i = Q_lin + lam e, f_j = -lam e, lam = -(K_ik Q)/(K_ik e) >= 0, which puts
                 f_i on the edge of C_i whose row k of K_i binds           (rule best)
  class C  C_ss': f_1 = a_1 e_1s, f_2 = a_2 e_2s', [e_1s e_2s'] a = Q_lin   (rule least_squeeze)

Exact sets with the l2 norm (any m): parametrise the forces satisfying the balance E F = b u as
F = F0 u + N lam (F0 = E^+ b, N = null(E), p = dim lam). The per-direction problem
min ||A u + G lam||_2 s.t. K (F0 u + N lam) >= 0 is a strictly convex QP; its optimum is the
equality-constrained minimiser for its active set, and for each candidate active set S
(|S| <= p, independent rows) that minimiser is linear in u (KKT):

    [G^T G  C_S^T] [lam]   [-G^T A u    ]
    [C_S    0    ] [nu ] = [-K_S F0 u   ],      C = K N.

So ``optimal_*`` = all these maps with rule ``best`` (the feasible candidate of least norm is the
QP optimum), and ``min_squeeze`` = the same wrench-balance maps with rule ``least_squeeze``
(an LP face's torque-least point is one of these candidates).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from pipeline.mechanics.contacts import in_cone
from pipeline.mechanics.system import System, null_basis


@dataclass(frozen=True)
class ForceMap:
    """One linear force map F = phi u.

    Attributes:
        key: piece key, unique within a policy (e.g. "A1", "B1+", "C+-", "S0,3").
        klass: "A", "B", "C", "opt" or "squeeze".
        pusher: robot applying the object force ("1"), class-C edge pair ("1+2-"), or "".
        phi: (2m, 3) force map, N per unit acceleration.
        guard: (g, 3) extra linear conditions guard @ u >= 0 for admissibility.
        switch: (s, 3) planes switch @ u = 0 where the policy may leave this map although it
            stays admissible (the KKT multipliers of an active set: nu = switch @ u).
    """

    key: str
    klass: str
    pusher: str
    phi: np.ndarray
    guard: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    switch: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


@dataclass(frozen=True)
class Stage:
    scope: str          # zero | in_cone | outside | all
    maps: list[ForceMap]
    rule: str           # best | least_squeeze


def _lin(system: System) -> np.ndarray:
    """Q_lin = L u: L = m0 [I_2 0], shape (2, 3)."""
    return system.m0 * np.eye(2, 3)


def zero_map(system: System) -> ForceMap:
    return ForceMap("0", "A", "", np.zeros((2 * system.m, 3)))


def class_a_maps(system: System) -> list[ForceMap]:
    """A_i: robot i applies the whole object force."""
    out = []
    for i in range(system.m):
        phi = np.zeros((2 * system.m, 3))
        phi[2 * i:2 * i + 2] = _lin(system)
        out.append(ForceMap(f"A{i + 1}", "A", str(i + 1), phi))
    return out


def squeeze_direction(system: System, *, pusher: int, other: int) -> np.ndarray:
    """Unit direction e of the class-B squeeze on the pusher (method.md section 5)."""
    ci, cj = system.contacts[pusher], system.contacts[other]
    if system.spec.class_b_squeeze == "normal":
        return -cj.normal
    d = cj.point - ci.point
    return d / np.linalg.norm(d)


def class_b_maps(system: System) -> list[ForceMap]:
    """B_ik for each allowed pusher i and binding cone row k (m = 2)."""
    out = []
    allowed = [0, 1] if system.spec.class_b_pusher == "best" else [int(system.spec.class_b_pusher) - 1]
    L = _lin(system)
    for i in allowed:
        j = 1 - i
        e = squeeze_direction(system, pusher=i, other=j)
        if not in_cone(system.contacts[j], -e[None])[0]:
            continue
        K = system.contacts[i].cone_rows
        for k in range(2):
            ke = K[k] @ e
            if ke <= 1e-12:
                continue
            ell = -(K[k] @ L) / ke                      # lam = ell . u
            phi = np.zeros((4, 3))
            phi[2 * i:2 * i + 2] = L + np.outer(e, ell)
            phi[2 * j:2 * j + 2] = -np.outer(e, ell)
            guard = np.vstack([ell, system.contacts[i].normal @ L])
            out.append(ForceMap(f"B{i + 1}{'+-'[k]}", "B", str(i + 1), phi, guard))
    return out


def class_c_maps(system: System) -> list[ForceMap]:
    """C_ss': both forces on edges of their cones, summing to Q_lin (m = 2)."""
    out = []
    L = _lin(system)
    c1, c2 = system.contacts
    for s1 in (1, -1):
        for s2 in (1, -1):
            E = np.column_stack([c1.edge(s1), c2.edge(s2)])
            if abs(np.linalg.det(E)) < 1e-12:
                continue
            coef = np.linalg.solve(E, L)                # a = coef u, (2, 3)
            phi = np.vstack([np.outer(c1.edge(s1), coef[0]), np.outer(c2.edge(s2), coef[1])])
            name = f"1{'+-'[s1 < 0]}2{'+-'[s2 < 0]}"
            out.append(ForceMap(f"C{name}", "C", name, phi, coef.copy()))
    return out


def active_set_maps(system: System, *, balance: str, klass: str) -> list[ForceMap]:
    """The l2-optimal force map of every candidate active set (see module doc)."""
    E, b = system.balance_matrix(balance)
    F0 = np.linalg.pinv(E) @ b
    N = null_basis(E)
    p = N.shape[1]
    K, _ = system.cone_rows
    A = system.torque_map_l2(F0)
    G = np.vstack([system.P[i] @ (system.S @ N)[sl] for i, sl in enumerate(system.slices)])
    C = K @ N
    GG, GA = G.T @ G, G.T @ A
    maps, seen = [], []
    for size in range(0, p + 1):
        for rows in combinations(range(K.shape[0]), size):
            rows = list(rows)
            Cs = C[rows]
            if size and np.linalg.matrix_rank(Cs, tol=1e-10) < size:
                continue
            kkt = np.block([[GG, Cs.T], [Cs, np.zeros((size, size))]])
            rhs = np.vstack([-GA, -(K[rows] @ F0)])
            try:
                sol = np.linalg.solve(kkt, rhs)
            except np.linalg.LinAlgError:
                continue
            phi = F0 + N @ sol[:p]
            same = [k for k, q in enumerate(seen) if np.allclose(phi, q, rtol=1e-12, atol=1e-12)]
            if same:          # one map, reached by several active sets: keep all their planes
                k = same[0]
                maps[k] = ForceMap(maps[k].key, klass, "", maps[k].phi,
                                   switch=np.vstack([maps[k].switch, sol[p:]]))
                continue
            seen.append(phi)
            maps.append(ForceMap("S" + ",".join(map(str, rows)), klass, "", phi,
                                 switch=sol[p:].copy()))
    return maps


def policy_stages(system: System) -> list[Stage]:
    """The stages of the case's policy (linear-map policies only)."""
    pol = system.spec.policy
    if pol in ("class_B", "class_C"):
        outside = (Stage("outside", class_b_maps(system), "best") if pol == "class_B"
                   else Stage("outside", class_c_maps(system), "least_squeeze"))
        return [Stage("zero", [zero_map(system)], "best"),
                Stage("in_cone", class_a_maps(system), "best"), outside]
    if pol == "min_squeeze":
        return [Stage("all", active_set_maps(system, balance="wrench", klass="squeeze"), "least_squeeze")]
    balance = "force" if pol == "optimal_force" else "wrench"
    return [Stage("all", active_set_maps(system, balance=balance, klass="opt"), "best")]


@dataclass
class Selection:
    """The realised force map at each of N directions.

    Attributes: index (N,) int into ``maps`` (-1: no admissible map, radius 0),
    forces (N, 2m) N and torques (N, nw) per unit direction (None when not requested),
    norm (N,) torque norm of the unit-scaled direction (inf where inadmissible), maps.
    """

    index: np.ndarray
    forces: np.ndarray | None
    torques: np.ndarray | None
    norm: np.ndarray
    maps: list[ForceMap]


SQUEEZE_RTOL = 1e-9
ADMISSIBLE_TOL = 1e-10


def monomials(ut: np.ndarray) -> np.ndarray:
    """(6, n) monomials [x^2, y^2, a^2, 2xy, 2xa, 2ya] of directions ut = (x, y, a) (3, n):
    u^T Q u = q(Q) @ mono for q from :func:`quad_coeffs`."""
    out = np.empty((6, ut.shape[1]))
    np.multiply(ut, ut, out=out[:3])
    np.multiply(ut[0], ut[1], out=out[3])
    np.multiply(ut[0], ut[2], out=out[4])
    np.multiply(ut[1], ut[2], out=out[5])
    out[3:] *= 2.0
    return out


def quad_coeffs(Q: np.ndarray) -> np.ndarray:
    """Coefficients (6,) of u^T Q u in :func:`monomials` for a symmetric Q (3, 3)."""
    return np.array([Q[0, 0], Q[1, 1], Q[2, 2], Q[0, 1], Q[0, 2], Q[1, 2]])


def quad_matrix(q: np.ndarray) -> np.ndarray:
    """The symmetric Q (3, 3) of coefficients q (6,) from :func:`quad_coeffs`."""
    return np.array([[q[0], q[3], q[4]], [q[3], q[1], q[5]], [q[4], q[5], q[2]]])


@dataclass
class CompiledStage:
    """A stage's maps as stacked arrays for vectorised evaluation.

    adm (c, r, 3): unit rows; map c is admissible at u iff adm[c] @ u >= -tol |u|.
    quad (c, 6) or per-robot (m, c, 6): torque norm^2 as a quadratic form (l2 norms),
    coefficients of :func:`monomials`.
    lin (c, nw, 3): torque maps for linf with non-redundant arms. squeeze (c, 3).
    """

    stage: Stage
    offset: int
    adm: np.ndarray
    quad: np.ndarray | None
    quad_robot: np.ndarray | None
    lin: np.ndarray | None
    squeeze: np.ndarray
    adm_rows: np.ndarray | None = None        # (r c, 3): block j holds row j of every map


def compile_stage(system: System, stage: Stage, offset: int) -> CompiledStage:
    K, _ = system.cone_rows
    rows = []
    for mp in stage.maps:
        r = np.vstack([K @ mp.phi, mp.guard])
        nr = np.linalg.norm(r, axis=1)
        # a row that vanishes identically (an active constraint of this map) is always met
        live = nr > 1e-12 * max(1.0, system.m0, float(nr.max(initial=0.0)))
        rows.append(np.where(live[:, None], r / np.where(live, nr, 1.0)[:, None], 0.0))
    rmax = max((len(r) for r in rows), default=0)
    adm = np.zeros((len(rows), rmax, 3))
    for k, r in enumerate(rows):
        adm[k, :len(r)] = r
    norm = system.spec.torque_norm
    quad = quad_robot = lin = None
    redundant = any(h.shape[1] for h in system.H)
    if norm in ("l2", "l2_per_robot"):
        Ws = [system.torque_map_l2(mp.phi) for mp in stage.maps]
        if norm == "l2":
            quad = np.array([quad_coeffs(W.T @ W) for W in Ws]).reshape(-1, 6)
        else:
            # (m, c, 6); built with an explicit shape so that a stage without maps (c = 0) works
            quad_robot = np.zeros((system.m, len(Ws), 6))
            for i, sl in enumerate(system.slices):
                for k, W in enumerate(Ws):
                    quad_robot[i, k] = quad_coeffs(W[sl].T @ W[sl])
    elif not redundant:
        lin = np.array([system.T + system.S @ mp.phi for mp in stage.maps]).reshape(-1, system.nw, 3)
    normals = np.concatenate([c.normal for c in system.contacts])
    squeeze = np.array([normals @ mp.phi for mp in stage.maps]).reshape(-1, 3)
    c, r = adm.shape[:2]
    # row j of every map stacked: adm_rows @ ut is (r c, n), block j = row j of all maps
    adm_rows = adm.transpose(1, 0, 2).reshape(r * c, 3).copy() if r else None
    return CompiledStage(stage, offset, adm, quad, quad_robot, lin, squeeze, adm_rows)


def compile_stages(system: System, stages: list[Stage]) -> list[CompiledStage]:
    out, off = [], 0
    for st in stages:
        out.append(compile_stage(system, st, off))
        off += len(st.maps)
    return out


BLOCK = 4096   # directions per evaluation block: a stage's (rows, BLOCK) arrays stay in cache


def _stage_norms(system: System, cs: CompiledStage, ut: np.ndarray, mono: np.ndarray) -> np.ndarray:
    """Squared torque norm (c, n) of every map of the stage at directions ut (3, n);
    ``mono`` (6, n) = monomials of ut."""
    if cs.quad is not None:
        return cs.quad @ mono
    if cs.quad_robot is not None:
        out = cs.quad_robot[0] @ mono
        for q in cs.quad_robot[1:]:
            np.maximum(out, q @ mono, out=out)
        return out
    if cs.lin is not None:
        c, w = cs.lin.shape[:2]
        t = np.abs(cs.lin.reshape(c * w, 3) @ ut).reshape(c, w, -1).max(axis=1)
        return np.multiply(t, t, out=t)
    u = ut.T
    out = np.empty((len(cs.stage.maps), ut.shape[1]))
    for k, mp in enumerate(cs.stage.maps):
        out[k] = system.norm(system.torques(u, u @ mp.phi.T)) ** 2
    return out


def _least_row(values: np.ndarray, c: int) -> np.ndarray:
    """(c, n): the least admissibility row of each of the c maps; ``values`` (r c, n) holds
    row j of every map in block j, so this is r - 1 elementwise minima of (c, n) blocks."""
    if values.shape[0] == c:
        return values
    low = np.minimum(values[:c], values[c:2 * c])
    for j in range(2 * c, values.shape[0], c):
        np.minimum(low, values[j:j + c], out=low)
    return low


def _first_min(key: np.ndarray, best: np.ndarray) -> np.ndarray:
    """(n,) index of the first row of key (c, n) equal to its column minimum ``best``
    (-1 where best is inf): argmin along axis 0 without transposing the block."""
    idx = np.zeros(key.shape[1], int)
    for k in range(key.shape[0] - 1, 0, -1):
        idx[key[k] == best] = k
    idx[best == np.inf] = -1
    return idx


def _scopes(system: System, ut: np.ndarray, unorm: np.ndarray) -> dict:
    """Boolean (n,) masks of the stage scopes at directions ut (3, n)."""
    rho = np.hypot(ut[0], ut[1])                               # |(ax, ay)|
    zero = rho <= 1e-12 * unorm
    K, per = system.force_cone_rows                            # rows per contact
    kq = K @ ut[:2]                                            # sign only: m0 > 0
    qtol = -ADMISSIBLE_TOL * rho
    incone = np.zeros(ut.shape[1], bool)
    off = 0
    for r in per:
        incone |= kq[off:off + r].min(axis=0) >= qtol
        off += r
    return {"all": None, "zero": zero, "in_cone": ~zero & incone, "outside": ~zero & ~incone}


def _select_block(system: System, compiled: list[CompiledStage], ut: np.ndarray, *,
                  with_index: bool = True):
    """(index, norm^2), both (n,), of the policy at the directions ut (3, n); index None
    unless ``with_index``."""
    n = ut.shape[1]
    mono = monomials(ut)
    unorm = np.sqrt(mono[0] + mono[1] + mono[2])
    tol = ADMISSIBLE_TOL * unorm
    scoped = any(cs.stage.scope != "all" for cs in compiled)
    scopes = _scopes(system, ut, unorm) if scoped else {"all": None}
    index = np.full(n, -1) if with_index else None
    norm2 = np.full(n, np.inf)
    for cs in compiled:
        st = cs.stage
        scope = scopes[st.scope]
        if not st.maps or (scope is not None and not scope.any()):
            continue
        c = len(st.maps)
        nm = _stage_norms(system, cs, ut, mono)
        if cs.adm_rows is not None:                  # inadmissible maps: norm inf
            low = _least_row(cs.adm_rows @ ut, c)
            low += tol
            nm = np.where(low < 0.0, np.inf, nm)
        if st.rule == "best":
            key = nm
        else:
            sq = np.where(nm == np.inf, np.inf, cs.squeeze @ ut)
            smin = sq.min(axis=0)
            stol = SQUEEZE_RTOL * (np.abs(np.where(np.isfinite(smin), smin, 0.0)) + system.m0 * unorm)
            with np.errstate(invalid="ignore"):
                tie = sq <= smin + stol
            key = np.where(tie, nm, np.inf)
        best = key.min(axis=0)
        if scope is None:
            norm2 = best
        else:
            np.copyto(norm2, best, where=scope)
        if with_index:
            k = _first_min(key, best)
            chosen = np.where(k >= 0, cs.offset + k, -1)
            if scope is None:
                index = chosen
            else:
                np.copyto(index, chosen, where=scope)
    return index, norm2


def select(system: System, compiled: list[CompiledStage], U: np.ndarray, *,
           details: bool = True, with_index: bool = True) -> Selection:
    """Apply the policy's compiled stages to directions U (N, 3).

    The directions are taken in blocks of ``BLOCK``, each as a (3, n) array, so that every
    map's norms and admissibility rows are contiguous (c, n) arrays. Every stage is
    evaluated on the whole block (a few matrix products) and its result kept where the
    direction is in the stage's scope. With ``details`` the forces and weighted torques of
    the chosen map are returned too; without ``with_index`` (and details) only the norm is
    (index None), which saves the argmin.
    """
    U = np.asarray(U, float)
    n = U.shape[0]
    with_index = with_index or details
    index = np.empty(n, int) if with_index else None
    norm2 = np.empty(n)
    for s in range(0, n, BLOCK):
        ut = np.ascontiguousarray(U[s:s + BLOCK].T)
        k, norm2[s:s + BLOCK] = _select_block(system, compiled, ut, with_index=with_index)
        if with_index:
            index[s:s + BLOCK] = k
    norm = np.sqrt(np.maximum(norm2, 0.0))
    maps = [mp for cs in compiled for mp in cs.stage.maps]
    forces = torques = None
    if details:
        phis = np.array([mp.phi for mp in maps]) if maps else np.zeros((0, 2 * system.m, 3))
        forces = np.zeros((n, 2 * system.m))
        has = index >= 0
        forces[has] = np.einsum("nfj,nj->nf", phis[index[has]], U[has])
        torques = system.torques(U, forces)
    return Selection(index, forces, torques, norm, maps)
