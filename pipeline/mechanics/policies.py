"""Force-distribution policies as finite sets of linear force maps (docs/method.md section 5):
the maps and the stages that say which rule applies where; selection.py applies them.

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
(an LP face's torque-least point is one of these candidates). The other exact policies
(``linf``, ``l2_per_robot``) are not a finite set of maps: exact/.

Bias terms (gravity, motion; docs/method.md section 10): with E F = b u + b0 and
w = T u + w0 + S F every map is affine, F = phi u + f0, with guards guard @ u + guard0 >= 0:
the paper classes follow the object force Q = L u + q0, q0 = -m0 g, in place of Q_lin, and
the active-set maps take f0 from the same KKT system with b0 and w0 on the right. Without
bias the offsets are None and nothing else changes (first_exit.py uses them).
Spatial systems: phi (3m, 6), K from pyramid cones; the classes stay planar.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations
from math import comb

import numpy as np

from pipeline.mechanics.contacts import in_cone
from pipeline.mechanics.system import System, parametrise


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
        offset: (2m,) f0 of the affine map F = phi u + f0, N (None: no bias, f0 = 0).
        guard0: (g,) constants of the affine guards guard @ u + guard0 >= 0 (None: 0).
    """

    key: str
    klass: str
    pusher: str
    phi: np.ndarray
    guard: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    switch: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    offset: np.ndarray | None = None
    guard0: np.ndarray | None = None


@dataclass(frozen=True)
class Stage:
    scope: str          # zero | in_cone | outside | all
    maps: list[ForceMap]
    rule: str           # best | least_squeeze


def _lin(system: System) -> np.ndarray:
    """Q_lin = L u: L = m0 [I_2 0], shape (2, 3)."""
    return system.m0 * np.eye(2, 3)


def _q0(system: System) -> np.ndarray | None:
    """q0 = -m0 g of the object force Q = L u + q0 (2,), N; None without bias."""
    return system.balance_offset("force") if system.has_bias else None


def zero_map(system: System) -> ForceMap:
    f0 = np.zeros(2 * system.m) if system.has_bias else None
    return ForceMap("0", "A", "", np.zeros((2 * system.m, 3)), offset=f0)


def class_a_maps(system: System) -> list[ForceMap]:
    """A_i: robot i applies the whole object force Q."""
    out = []
    q0 = _q0(system)
    for i in range(system.m):
        phi = np.zeros((2 * system.m, 3))
        phi[2 * i:2 * i + 2] = _lin(system)
        f0 = None
        if q0 is not None:
            f0 = np.zeros(2 * system.m)
            f0[2 * i:2 * i + 2] = q0
        out.append(ForceMap(f"A{i + 1}", "A", str(i + 1), phi, offset=f0))
    return out


def squeeze_direction(system: System, *, pusher: int, other: int) -> np.ndarray:
    """Unit direction e of the class-B squeeze on the pusher (docs/method.md section 5)."""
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
    q0 = _q0(system)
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
            f0 = g0 = None
            if q0 is not None:                          # lam = ell . u + ell0
                ell0 = -(K[k] @ q0) / ke
                f0 = np.zeros(4)
                f0[2 * i:2 * i + 2] = q0 + e * ell0
                f0[2 * j:2 * j + 2] = -e * ell0
                g0 = np.array([ell0, system.contacts[i].normal @ q0])
            out.append(ForceMap(f"B{i + 1}{'+-'[k]}", "B", str(i + 1), phi, guard,
                                offset=f0, guard0=g0))
    return out


def class_c_maps(system: System) -> list[ForceMap]:
    """C_ss': both forces on edges of their cones, summing to Q_lin (m = 2)."""
    out = []
    L = _lin(system)
    q0 = _q0(system)
    c1, c2 = system.contacts
    for s1 in (1, -1):
        for s2 in (1, -1):
            E = np.column_stack([c1.edge(s1), c2.edge(s2)])
            if abs(np.linalg.det(E)) < 1e-12:
                continue
            coef = np.linalg.solve(E, L)                # a = coef u, (2, 3)
            phi = np.vstack([np.outer(c1.edge(s1), coef[0]), np.outer(c2.edge(s2), coef[1])])
            name = f"1{'+-'[s1 < 0]}2{'+-'[s2 < 0]}"
            f0 = g0 = None
            if q0 is not None:                          # a = coef u + coef0
                g0 = np.linalg.solve(E, q0)
                f0 = np.concatenate([c1.edge(s1) * g0[0], c2.edge(s2) * g0[1]])
            out.append(ForceMap(f"C{name}", "C", name, phi, coef.copy(), offset=f0, guard0=g0))
    return out


#: with more candidate active sets than this (four robots and more), rule ``best`` keeps only
#: the candidates whose critical region has an interior (:func:`_has_interior`), rule
#: ``least_squeeze`` those that can attain the least squeeze (:func:`_dual_support`)
PRUNE_CANDIDATES = 64


def _has_interior(A: np.ndarray, b: np.ndarray) -> bool:
    """Whether {u in R^3 : A u + b >= 0} has an interior point: the LP max s s.t.
    A_i u + b_i >= s |A_i| (rows with A_i = 0: b_i >= 0), s <= 1, |u|_inf <= 1e6, by
    scipy's HiGHS; True where s* > 1e-9 (or the LP fails: keep)."""
    from scipy.optimize import linprog

    nrm = np.linalg.norm(A, axis=1)
    flat = nrm <= 1e-14
    if np.any(b[flat] < -1e-12):
        return False
    A, b, nrm = A[~flat], b[~flat], nrm[~flat]
    if not len(A):
        return True
    # each row divided by its norm (the same LP): HiGHS drops matrix entries below 1e-9, and
    # the multiplier rows scale with the inverse square of the torque limits (limits x 1e4
    # pruned 15 of 59 maps of a four-robot system that have an interior)
    A, b = A / nrm[:, None], b / nrm
    # variables (u, s): minimise -s subject to -A u + s <= b
    res = linprog(np.r_[np.zeros(A.shape[1]), -1.0], A_ub=np.hstack([-A, np.ones((len(A), 1))]),
                  b_ub=b, bounds=[(-1e6, 1e6)] * A.shape[1] + [(None, 1.0)], method="highs")
    return not res.success or -res.fun > 1e-9


def _dual_support(Cs: np.ndarray, c: np.ndarray) -> bool:
    """Whether c = Cs^T mu for some mu >= 0 (scipy's NNLS; residual <= 1e-9 max(1, |c|)):
    the LP min c.lam s.t. Cs lam >= b has an optimum at a point where the rows Cs are
    active (its dual is supported on them)."""
    from scipy.optimize import nnls

    tol = 1e-9 * max(1.0, float(np.linalg.norm(c)))
    if not len(Cs):
        return float(np.linalg.norm(c)) <= tol
    return nnls(Cs.T, c)[1] <= tol


def _refined_solve(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with M x = b (M (n, n), b (n,) or (n, k)): numpy's solve and one step of iterative
    refinement, x += M^-1 (b - M x). The refinement brings the residual b - M x to the
    rounding of its own evaluation; for the KKT systems below that is what keeps a map's
    active rows K_A phi identically zero (below the 1e-12 cut of selection.compile_stage):
    with nearly frictionless contacts (mu ~ 1e-3, nearly parallel cone rows) one solve left
    them at up to 2e-12 and a wrong map was chosen (random_spec(default_rng(1068)), m = 4,
    min_squeeze)."""
    x = np.linalg.solve(M, b)
    return x + np.linalg.solve(M, b - M @ x)


def active_set_maps(system: System, *, balance: str, klass: str) -> list[ForceMap]:
    """The l2-optimal force map of every candidate active set (see module doc). For rule
    ``best`` (klass "opt") with more than PRUNE_CANDIDATES candidates, a candidate is kept
    only where its critical region, the u at which it is the QP optimum, has an interior:
    its inactive rows K F >= 0 and its multipliers nu <= 0 (KKT with the sign of the block
    system above). Every other candidate is the optimum on a set of measure zero at most,
    where a kept one attains the same optimum (the QP is strictly convex), so the radius,
    the forces and the selected piece are those of the full set. For rule
    ``least_squeeze`` (klass "squeeze") likewise a candidate is kept only where the least
    total normal force n.F can be attained with its active rows (those it holds as
    equalities and those identically 0 on it): the LP over lam, min (N^T n).lam, has a dual
    mu >= 0 supported on them (:func:`_dual_support`); elsewhere its squeeze exceeds the
    least one on an open set, so it is chosen only within the squeeze-tie tolerance of a
    set of measure zero."""
    par = parametrise(system, balance)
    F0, N, K, p = par.F0, par.N, par.K, par.p
    A = system.torque_map_l2(F0)
    G = np.vstack([system.P[i] @ (system.S @ N)[sl] for i, sl in enumerate(system.slices)])
    C = K @ N
    GG, GA = G.T @ G, G.T @ A
    bias = system.has_bias
    if bias:      # F = F0 u + f00 + N lam, w = A u + a0 + G lam (l2-projected)
        E, _ = system.balance_matrix(balance)
        f00 = np.linalg.pinv(E) @ system.balance_offset(balance)
        raw0 = system.w0 + system.S @ f00
        a0 = np.concatenate([system.P[i] @ raw0[sl] for i, sl in enumerate(system.slices)])
        Ga0 = G.T @ a0
    maps, seen = [], []
    # contacts that make the balance matrix rank-deficient (e.g. every contact at one point
    # under the wrench balance) balance the object only where R u + r0 = 0: every map
    # carries that condition as the guards R u + r0 >= 0 and -(R u + r0) >= 0
    guard = np.vstack([par.R, -par.R])
    guard0 = np.concatenate([par.r0, -par.r0]) if bias else None
    prune = sum(comb(K.shape[0], s) for s in range(p + 1)) > PRUNE_CANDIDATES
    if klass == "squeeze":
        cvec = N.T @ np.concatenate([c.normal for c in system.contacts])
    for size in range(0, p + 1):
        for rows in combinations(range(K.shape[0]), size):
            rows = list(rows)
            Cs = C[rows]
            if size and np.linalg.matrix_rank(Cs, tol=1e-10) < size:
                continue
            kkt = np.block([[GG, Cs.T], [Cs, np.zeros((size, size))]])
            rhs = np.vstack([-GA, -(K[rows] @ F0)])
            try:
                sol = _refined_solve(kkt, rhs)
            except np.linalg.LinAlgError:
                continue
            phi = F0 + N @ sol[:p]
            f0 = None
            if bias:
                sol0 = _refined_solve(kkt, np.concatenate([-Ga0, -(K[rows] @ f00)]))
                f0 = f00 + N @ sol0[:p]
            free = np.setdiff1d(np.arange(K.shape[0]), rows)     # the inactive rows
            if prune and klass == "opt":
                Ar = np.vstack([K[free] @ phi, -sol[p:]])
                br = np.concatenate([K[free] @ f0, -sol0[p:]]) if bias else np.zeros(len(Ar))
                if not _has_interior(Ar, br):
                    continue
            if prune and klass == "squeeze":
                zero = np.linalg.norm(K[free] @ phi, axis=1) <= 1e-12
                if bias:
                    zero &= np.abs(K[free] @ f0) <= 1e-12
                if not _dual_support(C[np.concatenate([rows, free[zero]]).astype(int)], cvec):
                    continue
            ident = phi if f0 is None else np.column_stack([phi, f0])
            # the maps kept so far that equal this one (np.allclose's test, rtol = atol =
            # 1e-12, against all of them in one comparison)
            Q = np.asarray(seen) if seen else np.empty((0,) + ident.shape)
            same = np.flatnonzero(np.all(np.abs(ident - Q) <= 1e-12 + 1e-12 * np.abs(Q),
                                         axis=(1, 2)))
            if len(same):     # one map, reached by several active sets: keep all their planes
                k = int(same[0])
                maps[k] = ForceMap(maps[k].key, klass, "", maps[k].phi, guard,
                                   switch=np.vstack([maps[k].switch, sol[p:]]), offset=f0,
                                   guard0=guard0)
                continue
            seen.append(ident)
            maps.append(ForceMap("S" + ",".join(map(str, rows)), klass, "", phi, guard,
                                 switch=sol[p:].copy(), offset=f0, guard0=guard0))
    return maps


def policy_stages(system: System) -> list[Stage]:
    """The stages of the case's policy (linear-map policies only)."""
    pol = system.spec.policy
    if pol in ("class_B", "class_C"):
        outside = (Stage("outside", class_b_maps(system), "best") if pol == "class_B"
                   else Stage("outside", class_c_maps(system), "least_squeeze"))
        return [Stage("zero", [zero_map(system)], "best"),
                Stage("in_cone", class_a_maps(system), "best"), outside]
    balance = system.spec.balance
    if pol == "min_squeeze":
        return [Stage("all", active_set_maps(system, balance=balance, klass="squeeze"), "least_squeeze")]
    return [Stage("all", active_set_maps(system, balance=balance, klass="opt"), "best")]
