"""Fast selection of a policy's force map at many directions (docs/method.md section 5).

A policy (policies.py) is a list of stages, each a finite set of linear force maps F = phi u
with a rule. Here the stages are compiled into stacked arrays and applied to directions in
blocks:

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

The quadratic forms are stored as the coefficients of :func:`monomials`, so that a block of
n directions costs one (c, 6) x (6, n) product per stage. The result of a selection (this
one or an exact solver's, exact/) is a :class:`Selection`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    """A stage's maps as stacked arrays for vectorised evaluation.

    adm (c, r, 3): unit rows; map c is admissible at u iff adm[c] @ u >= -tol |u|.
    quad (c, 6) or per-robot (m, c, 6): torque norm^2 as a quadratic form (l2 norms),
    coefficients of :func:`monomials`.
    lin (c, v, 3): linf norm rows, norm = max_v |lin[c, v] . u| (v = nw without redundant
    arms: the torque maps themselves); lin_rows (v, c, 3) the same, row v of every map
    together. squeeze (c, 3).
    """

    stage: Stage
    offset: int
    adm: np.ndarray
    quad: np.ndarray | None
    quad_robot: np.ndarray | None
    lin: np.ndarray | None
    squeeze: np.ndarray
    adm_rows: np.ndarray | None = None        # (r c, 3): block j holds row j of every map
    lin_rows: np.ndarray | None = None        # (v, c, 3): lin with its first two axes swapped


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
    c, r = adm.shape[:2]
    # row j of every map stacked: adm_rows @ ut is (r c, n), block j = row j of all maps
    adm_rows = adm.transpose(1, 0, 2).reshape(r * c, 3).copy() if r else None
    lin_rows = None if lin is None else np.ascontiguousarray(lin.transpose(1, 0, 2))
    return CompiledStage(stage, offset, adm, quad, quad_robot, lin, squeeze, adm_rows, lin_rows)


def compile_stages(system: System, stages: list[Stage]) -> list[CompiledStage]:
    out, off = [], 0
    for st in stages:
        out.append(compile_stage(system, st, off))
        off += len(st.maps)
    return out


BLOCK = 4096   # directions per evaluation block: a stage's (rows, BLOCK) arrays stay in cache


def _stage_norms(cs: CompiledStage, ut: np.ndarray, mono: np.ndarray) -> np.ndarray:
    """Squared torque norm (c, n) of every map of the stage at directions ut (3, n);
    ``mono`` (6, n) = monomials of ut."""
    if cs.quad is not None:
        return cs.quad @ mono
    if cs.quad_robot is not None:
        out = cs.quad_robot[0] @ mono
        for q in cs.quad_robot[1:]:
            np.maximum(out, q @ mono, out=out)
        return out
    # linf: max over the rows v of |lin[:, v] u|, one (c, n) block at a time (stays in cache)
    out = np.abs(cs.lin_rows[0] @ ut)
    for rows in cs.lin_rows[1:]:
        t = rows @ ut
        np.maximum(out, np.abs(t, out=t), out=out)
    return np.multiply(out, out, out=out)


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


def _squeeze_ties(sq: np.ndarray, unorm: np.ndarray, m0: float) -> tuple[np.ndarray, np.ndarray]:
    """(smin (n,), tie (c, n)): the least squeeze of each direction over the maps (inf:
    none admissible) and the maps within SQUEEZE_RTOL (|smin| + m0 |u|) of it."""
    smin = sq.min(axis=0)
    stol = SQUEEZE_RTOL * (np.abs(np.where(np.isfinite(smin), smin, 0.0)) + m0 * unorm)
    with np.errstate(invalid="ignore"):
        tie = sq <= smin + stol
    return smin, tie


def _least_squeeze_index(cs: CompiledStage, ut: np.ndarray, mono: np.ndarray, tol: np.ndarray,
                         unorm: np.ndarray, m0: float) -> np.ndarray:
    """The map (n,) a least-squeeze stage chooses at ut (3, n) (-1: none admissible), as
    :func:`_select_block` chooses it, but with the norms computed only at the directions
    where several admissible maps tie in squeeze (the norm decides only there)."""
    sq = cs.squeeze @ ut                                       # (c, n)
    if cs.adm_rows is not None:
        low = _least_row(cs.adm_rows @ ut, sq.shape[0])
        low += tol
        sq = np.where(low < 0.0, np.inf, sq)
    smin, tie = _squeeze_ties(sq, unorm, m0)
    idx = np.where(np.isfinite(smin), np.argmax(tie, axis=0), -1)
    many = np.flatnonzero(np.isfinite(smin) & (np.count_nonzero(tie, axis=0) > 1))
    if many.size:
        nm = _stage_norms(cs, np.ascontiguousarray(ut[:, many]), np.ascontiguousarray(mono[:, many]))
        key = np.where(tie[:, many] & np.isfinite(sq[:, many]), nm, np.inf)
        idx[many] = _first_min(key, key.min(axis=0))
    return idx


def _store(out: np.ndarray | None, value: np.ndarray, cols: np.ndarray | None,
           scope: np.ndarray | None) -> np.ndarray:
    """Where the stage's ``scope`` (n,) holds (all of it for None), ``value`` in ``out``:
    ``value`` (n,) at the block's directions, or only at the scope's columns ``cols``."""
    if scope is None:
        return value
    if cols is not None:
        out[cols] = value
    else:
        np.copyto(out, value, where=scope)
    return out


def _select_block(system: System, compiled: list[CompiledStage], ut: np.ndarray, *,
                  with_index: bool = True, with_norm: bool = True):
    """(index, norm^2), both (n,), of the policy at the directions ut (3, n); index None
    unless ``with_index``; norm^2 None without ``with_norm`` (then least-squeeze stages
    skip the norms where no tie needs them, :func:`_least_squeeze_index`).

    A stage of several maps is evaluated at the columns of its scope only (gathered), when
    they are at least 2 and not the whole block: each column of a matrix product
    (c >= 2, n >= 2) and every elementwise step is computed from that direction alone, so
    the numbers are those of the whole block. (A product with one row or one column is a
    matrix-vector product, whose rounding depends on the length: such stages and scopes
    are evaluated on the whole block; so is a least-squeeze stage's index without norms,
    which gathers the tied directions itself.)"""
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
        if not with_norm and st.rule != "best":      # its own gather: the whole block
            chosen = _least_squeeze_index(cs, ut, mono, tol, unorm, system.m0)
            index = _store(index, np.where(chosen >= 0, cs.offset + chosen, -1), None, scope)
            continue
        cols = None
        u, mo, tl, un = ut, mono, tol, unorm
        if scope is not None and c >= 2:
            cols = np.flatnonzero(scope)
            if 2 <= cols.size < n:
                u, mo, tl, un = ut[:, cols], mono[:, cols], tol[cols], unorm[cols]
            else:
                cols = None
        nm = _stage_norms(cs, u, mo)
        if cs.adm_rows is not None:                  # inadmissible maps: norm inf
            low = _least_row(cs.adm_rows @ u, c)
            low += tl
            nm = np.where(low < 0.0, np.inf, nm)
        if st.rule == "best":
            key = nm
        else:
            sq = np.where(nm == np.inf, np.inf, cs.squeeze @ u)
            key = np.where(_squeeze_ties(sq, un, system.m0)[1], nm, np.inf)
        best = key.min(axis=0)
        norm2 = _store(norm2, best, cols, scope)
        if with_index:
            k = _first_min(key, best)
            index = _store(index, np.where(k >= 0, cs.offset + k, -1), cols, scope)
    return index, (norm2 if with_norm else None)


def select_index(system: System, compiled: list[CompiledStage], U: np.ndarray) -> np.ndarray:
    """The index (N,) of the map the policy chooses at each direction of U (N, 3) (-1:
    none), equal to ``select(...).index`` without computing the norms it does not need."""
    U = np.asarray(U, float)
    index = np.empty(U.shape[0], int)
    for s in range(0, U.shape[0], BLOCK):
        ut = np.ascontiguousarray(U[s:s + BLOCK].T)
        index[s:s + BLOCK] = _select_block(system, compiled, ut, with_norm=False)[0]
    return index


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
    return Selection(index=index, piece=index, forces=forces, torques=torques, norm=norm,
                     maps=maps)
