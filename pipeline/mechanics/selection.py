"""Fast selection of a policy's force map at many directions (docs/method.md section 5).

A policy (policies.py) is a list of stages, each a finite set of linear force maps F = phi u
with a rule. Here the stages are compiled into stacked arrays (:class:`CompiledStage`, whose
quadratic forms and rows the volume and the switch location use too) and packed into flat
arrays (:class:`PackedPolicy`) for the compiled kernel (selection_kernels.select_maps) that
applies them to directions one at a time:

- admissibility of map c at u: every unit row a of [K phi; guard] has a . u >= -tol |u|
  (tol = ADMISSIBLE_TOL); an inadmissible map has norm inf;
- torque norm^2 of map c: a quadratic form u^T Q_c u for l2 (Q_c = W_c^T W_c, W_c the
  l2-optimal torque map of phi_c), max_i u^T Q_ci u for l2_per_robot, max_v (L_c u)_v^2 with
  L_c = Y (T + S phi_c) for linf (Y = System.linf_rows: the dual vertices of every robot's
  null-space minimax, the identity for arms without a null space);
- rule ``best``: the admissible map of least norm; ``least_squeeze``: among the admissible
  maps of least total normal force n . (phi u) (relative tie tolerance SQUEEZE_RTOL), the one
  of least norm; ties keep the first map;
- scope: a direction is handled by the stage whose scope it is in (``zero``: ax = ay = 0,
  ``in_cone``: Q_lin in some friction cone, ``outside``, ``all``).

The quadratic forms are stored as the coefficients of :func:`monomials`. The result of a
selection (this one or an exact solver's, exact/) is a :class:`Selection`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pipeline.mechanics import selection_kernels as K
from pipeline.mechanics.deadline import check_deadline
from pipeline.mechanics.policies import ForceMap, Stage
from pipeline.mechanics.system import System


@dataclass
class Selection:
    """The realised force distribution at each of N directions.

    Attributes:
        index: (N,) int into ``maps``, the map whose labels (class, pusher) the direction
            takes (-1: no admissible distribution, radius 0); None when not requested.
        piece: (N,) int64 key of the smooth piece of r the direction lies on: a pure
            function of the direction (equal keys, same piece; -1 where inadmissible). For
            linear-map policies it is ``index``; for the exact solvers a code of the
            optimum's active set (exact/).  None when not requested.
        forces: (N, 2m) N and torques (N, nw) weighted, per unit direction (None when not
            requested).
        norm: (N,) torque norm of the unit-scaled direction (inf where inadmissible).
        maps: the force maps ``index`` points into.
    """

    index: np.ndarray | None
    piece: np.ndarray | None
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
    """A stage's maps as stacked arrays (packed for the kernel by :func:`pack`; the volume
    and the switch location read the quadratic forms and squeeze rows).

    adm (c, r, 3): unit rows; map c is admissible at u iff adm[c] @ u >= -tol |u|.
    quad (c, 6) or per-robot (m, c, 6): torque norm^2 as a quadratic form (l2 norms),
    coefficients of :func:`monomials`.
    lin (c, v, 3): linf norm rows, norm = max_v |lin[c, v] . u| (v = nw without redundant
    arms: the torque maps themselves). squeeze (c, 3).
    """

    stage: Stage
    offset: int
    adm: np.ndarray
    quad: np.ndarray | None
    quad_robot: np.ndarray | None
    lin: np.ndarray | None
    squeeze: np.ndarray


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
    else:
        raw = np.array([system.T + system.S @ mp.phi for mp in stage.maps]).reshape(-1, system.nw, 3)
        lin = system.linf_rows @ raw
    normals = np.concatenate([c.normal for c in system.contacts])
    squeeze = np.array([normals @ mp.phi for mp in stage.maps]).reshape(-1, 3)
    return CompiledStage(stage, offset, adm, quad, quad_robot, lin, squeeze)


class CompiledStages(list):
    """A policy's compiled stages (a list of :class:`CompiledStage`), with their packed
    arrays for the compiled selection kernel (:attr:`packed`, built once)."""

    def __init__(self, system: System, stages):
        super().__init__(stages)
        self.system = system

    @cached_property
    def packed(self) -> PackedPolicy:
        return pack(self.system, self)


def compile_stages(system: System, stages: list[Stage]) -> CompiledStages:
    out, off = [], 0
    for st in stages:
        out.append(compile_stage(system, st, off))
        off += len(st.maps)
    return CompiledStages(system, out)


@dataclass
class PackedPolicy:
    """The stages as the flat arrays of selection_kernels.select_maps (its module doc):
    stage_lo, stage_hi (S,) their maps' range, stage_rule, stage_scope (S,) codes; rows
    (R, 3) every map's live admissibility rows, map c's at row_start[c]:row_start[c + 1];
    kind the torque norm's code, Q (C, k, 6) its quadratic forms (k = 1 for l2, m for
    l2_per_robot; k = 0 for linf), L (C, v, 3) its linf rows (v = 0 otherwise), SQ (C, 3)
    the squeeze rows; scoped: some stage's scope is not ``all``."""

    stage_lo: np.ndarray
    stage_hi: np.ndarray
    stage_rule: np.ndarray
    stage_scope: np.ndarray
    rows: np.ndarray
    row_start: np.ndarray
    kind: int
    Q: np.ndarray
    L: np.ndarray
    SQ: np.ndarray
    scoped: bool


def pack(system: System, compiled: list[CompiledStage]) -> PackedPolicy:
    """The :class:`PackedPolicy` of compiled stages (their maps in order)."""
    maps_rows, lo, hi, rule, scope = [], [], [], [], []
    for cs in compiled:
        lo.append(cs.offset)
        hi.append(cs.offset + len(cs.stage.maps))
        rule.append(K.LEAST_SQUEEZE if cs.stage.rule == "least_squeeze" else K.BEST)
        scope.append(SCOPE_CODES[cs.stage.scope])
        for a in cs.adm[:len(cs.stage.maps)]:
            maps_rows.append(a[np.any(a != 0.0, axis=1)])
    counts = [len(r) for r in maps_rows]
    row_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    rows = np.ascontiguousarray(np.vstack(maps_rows) if sum(counts) else np.zeros((0, 3)))
    n_maps = int(row_start.size - 1)
    norm = system.spec.torque_norm
    Q, L = np.zeros((n_maps, 0, 6)), np.zeros((n_maps, 0, 3))
    if norm == "l2":
        kind = K.L2
        Q = np.concatenate([cs.quad for cs in compiled], axis=0).reshape(n_maps, 1, 6)
    elif norm == "l2_per_robot":
        kind = K.L2_PER_ROBOT
        Q = np.concatenate([cs.quad_robot.transpose(1, 0, 2) for cs in compiled], axis=0)
    else:
        kind = K.LINF
        L = np.concatenate([cs.lin for cs in compiled], axis=0)
    SQ = np.concatenate([cs.squeeze for cs in compiled], axis=0).reshape(n_maps, 3)
    as_int = lambda x: np.array(x, dtype=np.int64)
    return PackedPolicy(as_int(lo), as_int(hi), as_int(rule), as_int(scope), rows, row_start,
                        kind, np.ascontiguousarray(Q), np.ascontiguousarray(L),
                        np.ascontiguousarray(SQ), any(cs.stage.scope != "all" for cs in compiled))


#: directions per block: the scopes are computed (numpy) and the kernel called per block
BLOCK = 4096

SCOPE_CODES = {"zero": K.ZERO, "in_cone": K.IN_CONE, "outside": K.OUTSIDE, "all": K.ALL}


def _scopes(system: System, ut: np.ndarray) -> np.ndarray:
    """The scope code (n,) of directions ut (3, n): ``zero`` (ax = ay = 0 to 1e-12 |u|),
    ``in_cone`` (Q_lin in some friction cone, within ADMISSIBLE_TOL |(ax, ay)|) or
    ``outside``."""
    mono = monomials(ut)
    unorm = np.sqrt(mono[0] + mono[1] + mono[2])
    rho = np.hypot(ut[0], ut[1])                               # |(ax, ay)|
    zero = rho <= 1e-12 * unorm
    Kf, per = system.force_cone_rows                           # rows per contact
    kq = Kf @ ut[:2]                                           # sign only: m0 > 0
    qtol = -ADMISSIBLE_TOL * rho
    incone = np.zeros(ut.shape[1], bool)
    off = 0
    for r in per:
        incone |= kq[off:off + r].min(axis=0) >= qtol
        off += r
    return np.where(zero, K.ZERO, np.where(incone, K.IN_CONE, K.OUTSIDE)).astype(np.int64)


def _select_block(system: System, compiled: list[CompiledStage], U: np.ndarray):
    """(index, norm^2), both (n,), of the policy at the directions U (n, 3): the compiled
    kernel (selection_kernels.select_maps) on the packed stages."""
    pk = compiled.packed if isinstance(compiled, CompiledStages) else pack(system, compiled)
    ut = np.ascontiguousarray(np.asarray(U, dtype=float).T)
    if not ut.flags.writeable:      # one compiled signature: a read-only U (a dataset's
        ut = ut.copy()              # columns) is copied, not compiled a second time
    n = ut.shape[1]
    scope = _scopes(system, ut) if pk.scoped else np.zeros(n, dtype=np.int64)
    index, norm2 = np.empty(n, dtype=np.int64), np.empty(n)
    K.select_maps(ut, scope, pk.stage_lo, pk.stage_hi, pk.stage_rule, pk.stage_scope, pk.rows,
                  pk.row_start, pk.kind, pk.Q, pk.L, pk.SQ, float(system.m0), ADMISSIBLE_TOL,
                  SQUEEZE_RTOL, index, norm2)
    return index, norm2


def select_index(system: System, compiled: list[CompiledStage], U: np.ndarray) -> np.ndarray:
    """The index (N,) of the map the policy chooses at each direction of U (N, 3) (-1:
    none), equal to ``select(...).index``."""
    U = np.asarray(U, float)
    index = np.empty(U.shape[0], np.int64)
    for s in range(0, U.shape[0], BLOCK):
        index[s:s + BLOCK] = _select_block(system, compiled, U[s:s + BLOCK])[0]
    return index


def select(system: System, compiled: list[CompiledStage], U: np.ndarray, *,
           details: bool = True, with_index: bool = True) -> Selection:
    """Apply the policy's compiled stages to directions U (N, 3).

    The directions are taken in blocks of ``BLOCK``; in each the compiled kernel chooses
    every direction's map (selection_kernels.select_maps: admissibility row by row, the
    norms where the rule needs them). With ``details`` the forces and weighted torques of
    the chosen map are returned too; without ``with_index`` (and details) only the norm is
    (index None).
    """
    U = np.asarray(U, float)
    n = U.shape[0]
    with_index = with_index or details
    index = np.empty(n, np.int64)
    norm2 = np.empty(n)
    for s in range(0, n, BLOCK):
        check_deadline()
        index[s:s + BLOCK], norm2[s:s + BLOCK] = _select_block(system, compiled, U[s:s + BLOCK])
    if not with_index:
        index = None
    norm = np.sqrt(np.maximum(norm2, 0.0))
    maps = [mp for cs in compiled for mp in cs.stage.maps]
    forces = torques = None
    if details:
        phis = np.array([mp.phi for mp in maps]) if maps else np.zeros((0, 2 * system.m, 3))
        forces = np.zeros((n, 2 * system.m))
        has = index >= 0
        forces[has] = np.einsum("nfj,nj->nf", phis[index[has]], U[has])
        torques = system.torques(U, forces)
    return Selection(index=index, piece=index, forces=forces, torques=torques, norm=norm,
                     maps=maps)
