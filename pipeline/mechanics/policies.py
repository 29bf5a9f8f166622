"""Force-distribution policies as finite sets of linear force maps (method.md section 5):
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

Where a new term goes: a bias (E F = b u + b0, w = T u + w0 + S F) makes every map affine,
F = phi u + f0 (f0 from the same KKT system with b0 and w0 on the right), so a ForceMap gains
an offset and its admissibility rows a constant; the paper classes follow Q = m0 (a - g).
Spatial systems: phi (3m, 6), K from pyramid cones; the classes stay planar.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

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
    par = parametrise(system, balance)
    F0, N, K, p = par.F0, par.N, par.K, par.p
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
    balance = system.spec.balance
    if pol == "min_squeeze":
        return [Stage("all", active_set_maps(system, balance=balance, klass="squeeze"), "least_squeeze")]
    return [Stage("all", active_set_maps(system, balance=balance, klass="opt"), "best")]
