"""First exit along rays for the linear-map policies with bias terms (docs/method.md
section 10).

With gravity or motion every force map of a policy (policies.py) is affine,
F = phi u + f0, with affine guards, and the torques are affine, w = T u + w0 + S F. Along a
ray u = s d (s >= 0, d fixed) everything a map needs is then closed form in s:

- admissibility (cone rows K F >= 0 and guards): linear inequalities alpha s + beta >= 0,
  with alpha = row_u . d, beta = row_0; so an interval [lo, hi] of s (possibly empty);
  with rows of unit length (row_u, row_0), they are relaxed to
  alpha s + beta >= -(tol s |d| + tol0 |K_j| f), f the stage's largest |f0|, tol =
  ADMISSIBLE_TOL as for the homogeneous rows a . u >= -tol |u|, tol0 = OFFSET_TOL the
  rounding of a constant;
- torque budget: l2, ||W s d + w0_c||^2 = a s^2 + 2 b s + c <= 1 (a = |W d|^2,
  b = (W d) . w0_c, c = |w0_c|^2, W and w0_c l2-projected as in System): an interval
  between the roots of a convex quadratic; l2_per_robot: one such quadratic per robot,
  intersected; linf: -1 <= (L s d + l0_c)_j <= 1, linear rows (redundant arms: the rows
  Y (L s d + l0_c) with Y = System.linf_rows, the dual form of the best null-space motion);
- the stage scopes of the paper policies follow Q = m0 (s d_xy - g): ``in_cone`` is the
  union over contacts of the intervals where K_i Q >= 0, ``outside`` its complement (the
  2^m intersections of the contacts' complements), ``zero`` the whole ray when Q vanishes
  on it (g = 0 and d_xy = 0), else nothing.

The rule then decides where a map counts. ``best``: the set at s is non-empty within the
budget iff some admissible map of the stage is within it (the least norm is <= 1), so the
stage contributes, for every scope piece p and map c, the interval
scope_p cap adm_c cap budget_c. ``least_squeeze``: the chosen maps (least total normal
force n . F, affine in s, among the admissible ones, ties within SQUEEZE_RTOL) only change
at admissibility ends and where two maps' squeezes cross; between consecutive such events
(the windows) the tie set is fixed and read off at the window's midpoint, so the stage
contributes scope_p cap window_j cap adm_c cap budget_c for every tied c.

The set along the ray is the union of these closed intervals (the atoms), and the first
exit r(d) = sup{s : s' d in A for all s' in [0, s]} is the end of the connected part of
that union which contains 0: starting from r = max hi over the atoms containing 0, r is
extended to the largest hi of any atom with lo <= r until it stops growing (at most one
pass per atom, a few in practice). No atom contains 0: r = 0. Everything is vectorised
over the directions of a block, as arrays (atoms, n).

Shortcuts that change no number (each is the general computation's result, bit for bit):
a least-squeeze stage whose maps all fit their budget up to the stage's reach R (every map's
admissible part before R within its budget) does not depend on which map the rule
chooses, so it needs no windows: alone in the policy (min_squeeze) its exit is R where the
fitting parts join from 0 (other rays take the windows), inside a policy (class_C, no
index wanted) its atoms are those of rule ``best``, whose union is the same; the first
exit depends on the union of the atoms only, so atoms empty on every ray of a block are
dropped (scope pieces empty on every ray of a block make none), the maps of a stage whose
intervals start at 0 on every ray of a block count as one, [0, max hi] (no index wanted),
only atoms starting at 0 somewhere are looked at for the start, and a ray at the largest
atom end stops. The padding rows of :func:`split_rows` are taken without a product.
tests/test_first_exit_paths.py checks all of it against a brute-force exit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.mechanics.policies import ForceMap, Stage
from pipeline.mechanics.selection import (
    ADMISSIBLE_TOL,
    BLOCK,
    SQUEEZE_RTOL,
    monomials,
    quad_coeffs,
)
from pipeline.mechanics.system import System

#: the relaxation of an admissibility row's constant K_j f0, relative to its size |K_j| f
#: (f the stage's largest |f0|): the rounding of an offset that is 0 in exact arithmetic.
#: ADMISSIBLE_TOL (1e-10) there admitted ~1e-7 N outside a nearly frictionless cone where
#: a map's offset is ~1e3 N, and first exits 5e-5 too far (random_spec(default_rng(49)),
#: mu < 0.05, gravity and spin, l2)
OFFSET_TOL = 1e-12
#: directions per block of the first exit: a block takes some hundred array operations
#: whatever its size, so it is larger than selection's BLOCK (its arrays still fit in cache)
RAY_BLOCK = 2 * BLOCK

#: relative (and absolute, in units of s) slack with which an atom starting at lo continues
#: the connected part ending at r (roots of different rows that meet up to rounding)
JOIN_RTOL = 1e-9


@dataclass
class RayStage:
    """One stage compiled for rays (shapes: c maps, r rows, k quadratics per map).

    adm_u (c, r, 3), adm_0 (c, r): admissibility rows (unit length, identically vanishing
    rows zeroed) adm_u . u + adm_0 >= 0; adm_tol = adm_0 relaxed by OFFSET_TOL times the
    size of the constant (|K_j| times the stage's largest |f0| for cone rows: K_j f0 may be
    a rounded 0); adm: the same rows from :func:`split_rows` (bud likewise, None without).
    bud_u (c, w, 3), bud_0 (c, w): linear budget rows
    (linf), w = 0 otherwise. qa (k, c, 6), qb (k, c, 3), qc (k, c): budget quadratics
    a s^2 + 2 b s + c <= 1 with a = qa . monomials(d), b = qb . d, c = qc (l2: k = 1,
    l2_per_robot: k = m, linf: k = 0). sq_u (c, 3), sq_0 (c,): squeeze n . F. cones: the
    policy's cone rows (:func:`cone_rows`, relaxed and exact), shared by its stages, None
    when no stage is scoped by Q.
    """

    stage: Stage
    offset: int
    adm_u: np.ndarray
    adm_0: np.ndarray
    adm_tol: np.ndarray
    adm: SplitRows
    bud_u: np.ndarray
    bud_0: np.ndarray
    bud: SplitRows | None
    qa: np.ndarray
    qb: np.ndarray
    qc: np.ndarray
    sq_u: np.ndarray
    sq_0: np.ndarray
    cones: tuple[SplitRows, SplitRows] | None


def _offset(mp: ForceMap, system: System) -> np.ndarray:
    return mp.offset if mp.offset is not None else np.zeros(2 * system.m)


def _projected(system: System, raw: np.ndarray) -> np.ndarray:
    """The l2-optimal weighted torques P_i raw_i of raw torques (nw,) or (nw, 3)."""
    return np.concatenate([system.P[i] @ raw[sl] for i, sl in enumerate(system.slices)])


def compile_ray_stage(system: System, stage: Stage, offset: int, *,
                      cones: tuple[SplitRows, SplitRows] | None) -> RayStage:
    K, _ = system.cone_rows
    c = len(stage.maps)
    rows_u, rows_0, rows_s = [], [], []
    # the stage's force scale: an offset that is 0 in exact arithmetic (an active set that
    # fixes the internal forces) comes out as rounding of this size
    fscale = max((float(np.linalg.norm(_offset(mp, system))) for mp in stage.maps), default=0.0)
    for mp in stage.maps:
        f0 = _offset(mp, system)
        g0 = mp.guard0 if mp.guard0 is not None else np.zeros(len(mp.guard))
        ru = np.vstack([K @ mp.phi, mp.guard])
        r0 = np.concatenate([K @ f0, g0])
        # the size of each constant: |K_j| fscale for cone rows, fscale for guards (forces)
        size = np.concatenate([np.linalg.norm(K, axis=1) * fscale,
                               np.maximum(np.abs(g0), fscale)])
        nr = np.sqrt(np.sum(ru * ru, axis=1) + r0 * r0)
        live = nr > 1e-12 * max(1.0, system.m0, float(nr.max(initial=0.0)))
        scale = np.where(live, nr, 1.0)
        rows_u.append(np.where(live[:, None], ru / scale[:, None], 0.0))
        rows_0.append(np.where(live, r0 / scale, 0.0))
        rows_s.append(np.where(live, np.maximum(size, np.abs(r0)) / scale, 0.0))
    r = max((len(x) for x in rows_u), default=0)
    adm_u, adm_0, adm_s = np.zeros((c, r, 3)), np.zeros((c, r)), np.zeros((c, r))
    for k in range(c):
        adm_u[k, :len(rows_u[k])] = rows_u[k]
        adm_0[k, :len(rows_0[k])] = rows_0[k]
        adm_s[k, :len(rows_s[k])] = rows_s[k]
    norm = system.spec.torque_norm
    nw = system.nw
    bud_u, bud_0 = np.zeros((c, 0, 3)), np.zeros((c, 0))
    parts = [[sl] for sl in system.slices] if norm == "l2_per_robot" else [[slice(0, nw)]]
    k = 0 if norm == "linf" else len(parts)
    qa, qb, qc = np.zeros((k, c, 6)), np.zeros((k, c, 3)), np.zeros((k, c))
    if norm == "linf":
        L = np.array([system.T + system.S @ mp.phi for mp in stage.maps]).reshape(c, nw, 3)
        L0 = np.array([system.w0 + system.S @ _offset(mp, system)
                       for mp in stage.maps]).reshape(c, nw)
        if any(h.shape[1] for h in system.H):
            # redundant arms: with the best null-space motions the norm of the torques
            # raw = L s + L0 is max_v |Y_v . raw| (System.linf_rows), the same linear rows
            Y = system.linf_rows
            L = np.einsum("vw,cwk->cvk", Y, L)
            L0 = L0 @ Y.T
        bud_u = np.concatenate([-L, L], axis=1)         # 1 - w_j >= 0, 1 + w_j >= 0
        bud_0 = np.concatenate([1.0 - L0, 1.0 + L0], axis=1)
    else:
        for j, mp in enumerate(stage.maps):
            W = system.torque_map_l2(mp.phi)
            w0c = _projected(system, system.w0 + system.S @ _offset(mp, system))
            for i, (sl,) in enumerate(parts):
                qa[i, j] = quad_coeffs(W[sl].T @ W[sl])
                qb[i, j] = W[sl].T @ w0c[sl]
                qc[i, j] = w0c[sl] @ w0c[sl]
    normals = np.concatenate([ct.normal for ct in system.contacts])
    sq_u = np.array([normals @ mp.phi for mp in stage.maps]).reshape(c, 3)
    sq_0 = np.array([normals @ _offset(mp, system) for mp in stage.maps]).reshape(c)
    adm_tol = adm_0 + OFFSET_TOL * adm_s
    adm = split_rows(adm_u, adm_tol, tol=ADMISSIBLE_TOL)
    bud = split_rows(bud_u, bud_0, tol=0.0) if bud_u.shape[1] else None
    return RayStage(stage, offset, adm_u, adm_0, adm_tol, adm, bud_u, bud_0, bud, qa, qb,
                    qc, sq_u, sq_0, cones)


def compile_ray_stages(system: System, stages: list[Stage]) -> list[RayStage]:
    scoped = any(st.scope in ("in_cone", "outside") for st in stages)
    cones = ((cone_rows(system, tol=ADMISSIBLE_TOL), cone_rows(system, tol=0.0)) if scoped
             else None)
    out, off = [], 0
    for st in stages:
        out.append(compile_ray_stage(system, st, off, cones=cones))
        off += len(st.maps)
    return out


# ----------------------------------------------------------------------------- intervals

#: the |u| coefficient of the padding row of the failing rows: lo = 1 / (PAD |d|) < 1e-290
#: is read as 0 (a finite stand-in for inf keeps the products free of inf * 0)
PAD = 1e300


@dataclass(frozen=True)
class SplitRows:
    """Rows of :func:`split_rows` for :func:`ray_interval`: hold (c, rh, 4), fail
    (c, rf, 4); the same laid out for the products, row by row without the last
    (padding) row, C-contiguous: hold_by_row (rh - 1, c, 4), fail_by_row (rf - 1, c, 4),
    and real (c,) bool, the maps with a failing row that is not padding, whose rows alone
    are real_by_row (rf - 1, c_real, 4)."""

    hold: np.ndarray
    fail: np.ndarray
    hold_by_row: np.ndarray
    fail_by_row: np.ndarray
    real: np.ndarray
    real_by_row: np.ndarray


def _by_row(rows: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(rows[:, :-1].transpose(1, 0, 2))


def split_rows(rows_u: np.ndarray, rows_0: np.ndarray, *, tol: float) -> SplitRows:
    """Rows alpha . u + tol |alpha| |u| + beta' >= 0 (rows_u (c, r, 3), beta' = rows_0 (c,
    r), the caller's relaxed constants; the u-part's relaxation relative to its own size, as
    a . u >= -tol |a| |u| for homogeneous rows: rows of unit length (alpha, beta) whose
    constant dominates have |alpha| << 1, and tol |u| alone let first exits with gravity
    drift with the scale, by 2.6e-5 relative at torque limits and gravity x 1e4), prepared for :func:`ray_interval` as :class:`SplitRows`
    (hold (c, rh, 4), fail (c, rf, 4)): the rows that hold at u = 0 (beta' >= 0) scaled by
    -1 / beta', the others by 1 / -beta', each with the coefficient of |u| as a 4th column;
    padded so that every map has at least one row of each kind (a zero row; a row
    (0, 0, 0, PAD), whose v = PAD |d| gives lo = 0): the last row of each kind is that
    padding for every map (:func:`_row_extreme` takes it without a product)."""
    c, r = rows_0.shape
    b = rows_0
    full = np.concatenate([rows_u, tol * np.linalg.norm(rows_u, axis=2)[..., None]],
                          axis=2)                                           # (c, r, 4)
    hold = b >= 0.0
    rh = int(hold.sum(axis=1).max(initial=0)) + 1
    rf = int((~hold).sum(axis=1).max(initial=0)) + 1
    H, F = np.zeros((c, rh, 4)), np.zeros((c, rf, 4))
    F[..., 3] = PAD
    for k in range(c):
        h = hold[k]
        bh = np.maximum(b[k, h], 1e-300)                 # beta' = 0: the row binds at once
        H[k, :h.sum()] = -full[k, h] / bh[:, None]
        F[k, :(~h).sum()] = full[k, ~h] / -b[k, ~h][:, None]
    real = (F[..., :3].any(axis=2) | (F[..., 3] != PAD)).any(axis=1)
    return SplitRows(H, F, _by_row(H), _by_row(F), real, _by_row(F[real]))


def _inf_mask(keep: np.ndarray, *, sign: float) -> np.ndarray:
    """sign * inf where ``keep``, -sign * inf elsewhere (float array of keep's shape): with
    np.minimum (sign +1) or np.maximum (sign -1) it selects x where keep and -inf / +inf
    elsewhere, like np.where but without a branch per element (np.where on a mask without
    pattern costs several times a product here)."""
    m = keep.astype(float)
    m -= 0.5
    m *= sign * np.inf
    return m


def _keep(x: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """x where ``keep``, -inf elsewhere (np.where(keep, x, -inf) for x not NaN)."""
    return np.minimum(x, _inf_mask(keep, sign=1.0))


def ray_interval(rows: SplitRows, d4: np.ndarray):
    """{s >= 0 : every row holds at s d} per map and ray, (lo, hi) each (c, n), empty as
    lo > hi; d4 = (d, |d|) of the rays, (4, n). A row holding at 0 ends the interval at
    s = 1 / v where v = -alpha' / beta' > 0; a failing row starts it at 1 / v where
    v = alpha' / -beta' > 0, and never (lo = inf) where v <= 0. So hi = 1 / max v over the
    holding rows and lo = 1 / min v over the failing ones: one product per row kind."""
    c, real = rows.hold.shape[0], rows.real
    with np.errstate(divide="ignore", over="ignore"):
        vh = _row_extreme(rows.hold_by_row, c, d4, np.maximum, pad=0.0)
        hi = np.divide(1.0, vh, out=vh)                  # vh >= 0 (the zero row): 1/0 = inf
        # maps whose failing rows are all padding have v = PAD |d|: no product for them
        if real.all():
            lo = _fail_start(rows.fail_by_row, c, d4)
        else:
            lo = np.empty((c, d4.shape[1]))
            lo[~real] = _fail_start(np.empty((0, 1, 4)), 1, d4)
            if real.any():
                lo[real] = _fail_start(rows.real_by_row, int(real.sum()), d4)
    return lo, hi


def _row_extreme(per: np.ndarray, c: int, d4: np.ndarray, op, *, pad) -> np.ndarray:
    """op (np.maximum or np.minimum) over k of rows[:, k] @ d4, (c, n), for rows (c, r, 4)
    from :func:`split_rows`, given row by row without the last (per (r - 1, c, 4)), which
    is its padding for every map (a zero row: the product is +0; the row (0, 0, 0, PAD):
    PAD |d|), given as ``pad`` (a scalar or (n,)) and taken last, in its place, without a
    product. One (c, 4) x (4, n) product per other row into one buffer, so that no
    (c r, n) array is made."""
    if not len(per):
        acc = np.empty((c, d4.shape[1]))
        acc[...] = pad
        return acc
    acc = per[0] @ d4
    if len(per) > 1:
        buf = np.empty_like(acc)
        for row in per[1:]:
            np.matmul(row, d4, out=buf)
            op(acc, buf, out=acc)
    return op(acc, pad, out=acc)


def _fail_start(per: np.ndarray, c: int, d4: np.ndarray) -> np.ndarray:
    """lo (c, n) of :func:`ray_interval` from the failing rows of c maps, row by row as in
    :func:`_row_extreme`: 1 / min v where that is > 0, inf elsewhere, and 0 below 1e-290
    (the padding row)."""
    vf = _row_extreme(per, c, d4, np.minimum, pad=PAD * d4[3])
    # 1 / vf where vf > 0, inf elsewhere: vf <= 0 becomes +0 (max(vf, 0), then + 0.0 turns
    # a -0.0 into +0.0), whose reciprocal is inf; vf > 0 is left as it is
    np.maximum(vf, 0.0, out=vf)
    vf += 0.0
    lo = np.divide(1.0, vf, out=vf)
    lo[lo < 1e-290] = 0.0
    return lo


def quadratic_interval(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """{s >= 0 : a s^2 + 2 b s + c <= 1} for a convex quadratic (a >= 0, b^2 <= a c as for a
    squared norm |s x + y|^2), elementwise: (lo, hi), empty as lo > hi. Roots in the stable
    form q = -(b + sign(b) sqrt(disc)), s = q / a and (c - 1) / q; the flat (a = 0) and
    empty (disc < 0) cases are patched only where they occur."""
    cm1 = c - 1.0
    disc = b * b - a * cm1
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.maximum(disc, 0.0)
        np.sqrt(q, out=q)
        np.copysign(q, b, out=q)
        q += b
        np.negative(q, out=q)
        r1, r2 = q / a, np.divide(cm1, q, out=q)
    lo = np.fmin(r1, r2)
    hi = np.fmax(r1, r2, out=r1)
    np.maximum(lo, 0.0, out=lo)
    flat = a <= 0.0                                  # then b = 0: all s or none
    empty = disc < 0.0
    if flat.any():
        lo = np.where(flat, 0.0, lo)
        hi = np.where(flat, np.where(c <= 1.0, np.inf, -np.inf), hi)
        empty &= ~flat
    if empty.any():
        hi = np.where(empty, -np.inf, hi)
    return lo, hi


def _map_intervals(rs: RayStage, d4: np.ndarray, mono: np.ndarray):
    """(adm_lo, adm_hi, lo, hi), each (c, n): the admissible interval of every map on the
    rays d4 = (d, |d|) (4, n) and its part within the budget."""
    alo, ahi = ray_interval(rs.adm, d4)
    lo, hi = alo, ahi
    if rs.bud is not None:
        blo, bhi = ray_interval(rs.bud, d4)
        lo, hi = np.maximum(lo, blo), np.minimum(hi, bhi)
    dt = d4[:3]
    for qa, qb, qc in zip(rs.qa, rs.qb, rs.qc):
        a, b = qa @ mono, qb @ dt
        if np.all(qc < 1.0) and np.all(a > 0.0):
            # every map within budget at 0 (c < 1) and no flat ray: the roots have opposite
            # signs, so quadratic_interval's lo is 0 (and lo >= 0 already) and its hi is
            # the larger root, computed the same way
            hi = np.minimum(hi, _positive_root(a, b, qc[:, None] - 1.0))
            continue
        qlo, qhi = quadratic_interval(a, b, qc[:, None])
        lo, hi = np.maximum(lo, qlo), np.minimum(hi, qhi)
    return alo, ahi, lo, hi


def _positive_root(a: np.ndarray, b: np.ndarray, cm1: np.ndarray) -> np.ndarray:
    """The hi of :func:`quadratic_interval` (same operations) where a > 0 and c - 1 = cm1
    < 0: disc = b^2 - a (c - 1) > 0, q = -(b + sign(b) sqrt(disc)), hi = max(q / a,
    (c - 1) / q)."""
    q = b * b - a * cm1
    np.sqrt(q, out=q)
    np.copysign(q, b, out=q)
    q += b
    np.negative(q, out=q)
    r1 = q / a
    return np.fmax(r1, np.divide(cm1, q, out=q), out=r1)


def cone_rows(system: System, *, tol: float) -> SplitRows:
    """The rows of "Q(s) = m0 s d_xy + q0 is in cone i", one "map" per contact, from
    :func:`split_rows` (m maps): unit cone rows K_i, constants K_i q0, relaxed by
    ``tol`` (|u| and |q0|)."""
    K, per = system.force_cone_rows
    q0 = system.balance_offset("force")
    r = max(per)
    rows, b = np.zeros((len(per), r, 3)), np.zeros((len(per), r))
    offs = np.cumsum([0] + list(per))
    for i in range(len(per)):
        Kn = K[offs[i]:offs[i + 1]] / np.linalg.norm(K[offs[i]:offs[i + 1]], axis=1)[:, None]
        rows[i, :per[i], :2] = system.m0 * Kn
        b[i, :per[i]] = Kn @ q0 + tol * np.linalg.norm(q0)
        b[i, per[i]:] = 1.0                         # padding: 0 . u + 1 >= 0 always holds
    return split_rows(rows, b, tol=tol)


def _scope_pieces(system: System, scope: str, d4: np.ndarray, cones):
    """(lo, hi), each (P, n): the pieces of the ray on which the stage's scope holds;
    ``cones``: ((lo, hi) relaxed, (lo, hi) exact), each (m, n), of every contact's cone along
    the rays (:func:`cone_rows`). ``in_cone`` takes the relaxed intervals and ``outside``
    the closed complement of the exact ones, so that the two overlap by the tolerance and
    leave no gap between them."""
    n = d4.shape[1]
    if scope == "all":
        return np.zeros((1, n)), np.full((1, n), np.inf)
    q0 = system.balance_offset("force")
    # Q = m0 s d_xy + q0 vanishes along the whole ray only without weight and for d_xy = 0
    zero_ray = (np.hypot(d4[0], d4[1]) <= 1e-12 * d4[3] if not np.any(q0)
                else np.zeros(n, bool))
    if scope == "zero":
        return np.zeros((1, n)), np.where(zero_ray, np.inf, -np.inf)[None]
    (lo, hi), (los, his) = cones
    if scope == "outside":                          # complement of the union: 2^m pieces
        m = len(los)
        lo, hi = np.empty((2 ** m, n)), np.empty((2 ** m, n))
        lo[:], hi[:] = 0.0, np.inf
        for mask in range(2 ** m):
            # piece [0, lo_i] (bit i 0) or [hi_i, inf] (bit i 1) of each contact's complement
            # (exact maxima and minima: the order of the terms changes nothing)
            for i in range(m):
                if (mask >> i) & 1:
                    np.maximum(lo[mask], his[i], out=lo[mask])
                else:
                    np.minimum(hi[mask], los[i], out=hi[mask])
    return lo, (np.where(zero_ray[None], -np.inf, hi) if np.any(zero_ray) else hi)


def _squeeze_windows(system: System, rs: RayStage, d4: np.ndarray, alo, ahi, lo, hi, *,
                     carry: bool):
    """A least-squeeze stage on the rays: (a_lo, a_hi) (c, W, n), the part of map c's
    budget interval on window j where c is among the chosen maps (a_hi = -inf where not),
    with ``carry`` its start carried back over the windows before on which c is chosen too,
    and the windows' ends th (W, n)."""
    c, n = len(rs.stage.maps), d4.shape[1]
    dt, dnorm = d4[:3], d4[3]
    su = rs.sq_u @ dt                                               # (c, n)
    j, k = np.triu_indices(c, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = -(rs.sq_0[j] - rs.sq_0[k])[:, None] / (su[j] - su[k])
    # only events where some map is still within its budget can matter, and a crossing only
    # inside both maps' admissible intervals
    reach = np.max(np.where(lo <= hi, hi, -np.inf), axis=0)
    inside = ((cross >= np.maximum(alo[j], alo[k])) & (cross <= np.minimum(ahi[j], ahi[k])))
    ev = np.concatenate([alo, ahi, np.where(inside, cross, np.inf)])
    ev = np.where((ev > 0.0) & (ev < reach), ev, np.inf)
    # reach itself ends a window: the events dropped beyond it must not shift the last
    # window's midpoint past them
    ev = np.concatenate([ev, np.where(np.isfinite(reach) & (reach > 0.0), reach, np.inf)[None]])
    t = np.sort(np.concatenate([np.zeros((1, n)), ev, np.full((1, n), np.inf)]), axis=0)
    used = int(np.isfinite(t).sum(axis=0).max())                    # rows not inf everywhere
    t = t[:used + 1]
    tl, th = t[:-1], t[1:]                                          # (W, n)
    live = np.isfinite(tl)
    mid = np.where(np.isfinite(th), 0.5 * (tl + th), np.where(live, 2.0 * tl + 1.0, 0.0))
    adm = (alo[:, None] <= mid[None]) & (mid[None] <= ahi[:, None]) & live  # (c, W, n)
    sq = np.where(adm, su[:, None] * mid[None] + rs.sq_0[:, None, None], np.inf)
    smin = sq.min(axis=0)
    stol = SQUEEZE_RTOL * (np.abs(np.where(np.isfinite(smin), smin, 0.0))
                           + system.m0 * (mid * dnorm + np.linalg.norm(system.gravity)))
    with np.errstate(invalid="ignore"):
        tie = adm & (sq <= smin + stol)
    # a map tied on consecutive windows is one atom: carry its start across them, so that
    # the exit needs no pass per window
    a_lo = np.maximum(tl[None], lo[:, None])                        # (c, W, n)
    a_hi = np.where(tie, np.minimum(th[None], hi[:, None]), -np.inf)
    for j in range(1, a_lo.shape[1] if carry else 0):
        on = tie[:, j] & tie[:, j - 1] & (a_hi[:, j - 1] >= tl[j]) & (a_lo[:, j] <= tl[j])
        a_lo[:, j] = np.where(on, a_lo[:, j - 1], a_lo[:, j])
    return a_lo, a_hi, th


def _nonempty(lo: np.ndarray, hi: np.ndarray, index: np.ndarray) -> list:
    """[(lo, hi, index)] without the atoms (rows) empty on every ray, [] if none is left."""
    some = (lo <= hi).any(axis=1)
    if some.all():
        return [(lo, hi, index)]
    return [(lo[some], hi[some], index[some])] if some.any() else []


def _merge_from_zero(lo: np.ndarray, hi: np.ndarray, index: np.ndarray):
    """(lo, hi, index) of the maps (c, n) with the maps whose interval starts at 0 on every
    ray of the block merged into one, [0, max hi] (in the place and with the index of the
    first of them): [0, a] and [0, b] are [0, max(a, b)] together, empty where both are
    (hi < 0), so every union with the pieces of the scope, hence the first exit, is the
    same."""
    zero = ~np.any(lo, axis=1)                       # lo is +0 or -0 on every ray
    if zero.sum() < 2:
        return lo, hi, index
    first = np.flatnonzero(zero)
    rows = np.flatnonzero(~zero)
    j = int(np.searchsorted(rows, first[0]))
    rows = np.insert(rows, j, first[0])
    hi2 = hi[rows]
    np.max(hi[first], axis=0, out=hi2[j])
    return lo[rows], hi2, index[rows]


def _atoms(system: System, rs: RayStage, d4: np.ndarray, mono: np.ndarray, cones, *,
           with_index: bool = True) -> list:
    """The stage's atoms as a list of parts (lo, hi, index), (A_k, n), (A_k, n), (A_k,)
    (index: global map per atom row), in the order piece, map (, window), without the atoms
    empty on every ray of the block (they take part in nothing).

    A least-squeeze stage on a block where every map fits its budget
    (:func:`_fits_budget`) and no index is wanted has the atoms of rule ``best``: their
    union is that of the windows' atoms (every window's chosen maps are admissible, hence
    within budget, throughout it), and the first exit depends on the union only."""
    c, n = len(rs.stage.maps), d4.shape[1]
    alo, ahi, lo, hi = _map_intervals(rs, d4, mono)
    plo, phi = _scope_pieces(system, rs.stage.scope, d4, cones)
    # a piece empty on every ray of the block makes only empty atoms: none are made
    some = (plo <= phi).any(axis=1)
    if not some.all():
        plo, phi = plo[some], phi[some]
    index = rs.offset + np.arange(c)
    if rs.stage.rule == "best" or (not with_index and _fits_budget(alo, ahi, lo, hi)[0].all()):
        if not with_index:
            lo, hi, index = _merge_from_zero(lo, hi, index)
        if rs.stage.scope == "all":                 # the piece [0, inf): lo >= 0 already
            return _nonempty(lo, hi, index)
        return [part for p in range(plo.shape[0])
                for part in _nonempty(np.maximum(plo[p], lo), np.minimum(phi[p], hi), index)]
    a_lo, a_hi, th = _squeeze_windows(system, rs, d4, alo, ahi, lo, hi, carry=True)
    P, W = plo.shape[0], th.shape[0]
    a_lo = np.maximum(plo[:, None, None], a_lo[None])               # (P, c, W, n)
    a_hi = np.minimum(phi[:, None, None], a_hi[None])
    return _nonempty(a_lo.reshape(-1, n), a_hi.reshape(-1, n), np.tile(np.repeat(index, W), P))


def connected_exit(lo: np.ndarray, hi: np.ndarray, index: np.ndarray, *,
                   with_index: bool = True):
    """(r, which), (n,) each: the end of the connected part containing 0 of the union of the
    closed intervals [lo_a, hi_a] (atoms a, arrays (A, n), lo >= 0), and the ``index`` of
    an atom reaching it (-1 and r = 0 when no atom contains 0; which None unless
    ``with_index``). Each pass extends r over the atoms starting before it (JOIN_RTOL), on
    the rays that grew in the previous pass only."""
    # masked maxima as products: an atom left out contributes 0 (or NaN, which fmax skips)
    # in place of -inf, which changes no comparison with r >= 0 and no maximum above it
    nonempty = lo <= hi
    # only the atoms starting at 0 on some ray (lo >= 0: lo is +-0 there) can contain 0
    z = np.flatnonzero(~np.all(lo, axis=1))
    if not z.size:                                  # no atom contains 0 on any ray
        z = np.zeros(1, int)
    l0, h0 = (lo, hi) if z.size == lo.shape[0] else (lo[z], hi[z])
    at0 = l0 <= 0.0
    held = np.any(at0 & (l0 <= h0), axis=0)                   # lo >= 0: [0, hi] with hi >= 0
    with np.errstate(invalid="ignore"):
        r = np.fmax.reduce(h0 * at0, axis=0)
        # hi of the non-empty atoms (0 or NaN for the others): the scan below takes them
        # as h * (l <= reach) = hi * (lo <= min(hi, reach)), the same products bit for bit
        hn = hi * nonempty
        top = np.fmax.reduce(hn, axis=0)
    r = np.where(held, r, 0.0) + 0.0                          # + 0.0: no -0.0 from the products
    # a ray already at the largest end of any atom cannot grow
    active = np.flatnonzero(held & (r < top))
    l, h = lo, hn
    while active.size:
        if active.size < l.shape[1]:
            # take/compress keep the columns C-contiguous (fancy indexing along axis 1
            # gives a Fortran-ordered copy, on which the reductions over axis 0 crawl)
            l, h = np.take(lo, active, axis=1), np.take(hn, active, axis=1)
        ra = r[active]
        reach = ra * (1.0 + JOIN_RTOL) + JOIN_RTOL
        with np.errstate(invalid="ignore"):
            cand = np.fmax.reduce(h * (l <= reach), axis=0)
        grow = cand > ra
        r[active[grow]] = cand[grow]
        grow &= cand < top[active]                    # those at the top are done
        active = active[grow]
        l, h = np.compress(grow, l, axis=1), np.compress(grow, h, axis=1)
    if not with_index:
        return r, None
    reach = r * (1.0 + JOIN_RTOL) + JOIN_RTOL
    match = (lo <= reach) & (hi >= r) & (hi > -np.inf) & nonempty
    return r, np.where(held, index[np.argmax(match, axis=0)], -1)


def _fits_budget(alo, ahi, lo, hi):
    """(fits (n,) bool, R (n,), h (c, n)) of a least-squeeze stage on the rays, from its
    maps' admissible intervals [alo, ahi] and their parts within the budget [lo, hi]
    (c, n): R = max hi over the maps within the budget somewhere (h = hi there, -inf
    elsewhere); fits where every map's admissible part before R lies within its budget
    ([alo, min(ahi, R)) in [lo, hi], so lo = alo) and every map within the budget somewhere
    is admissible before R (alo < R). Then which of the admissible maps the rule chooses
    does not matter up to R: on every window of :func:`_squeeze_windows` the chosen maps
    are admissible throughout it (their admissibility ends are window ends), hence within
    budget throughout it, and beyond R no map is."""
    has = lo <= hi
    h = _keep(hi, has)
    R = h.max(axis=0)
    end = np.minimum(ahi, R)
    fits = (~((alo <= ahi) & (alo < end)) | ((lo <= alo) & (hi >= end))) & (~has | (alo < R))
    return fits.all(axis=0), R, h


def _within_budget_exit(alo, ahi, lo, hi):
    """The rays on which a least-squeeze stage of scope ``all`` needs no windows, and their
    exit: (ok (n,) bool, R (n,), c (n,) the map reaching R), from the maps' intervals as in
    :func:`_fits_budget`. Where the maps fit their budget, the windows' scan reaches R
    exactly (r is a window end every time) provided some map is admissible at every s in
    [0, R]: the parts [lo, hi] joined strictly (no gap, no tolerance) from 0 reach R. Then
    r = R, and the map of the last window is the one map with hi = R (ok is False where
    another admissible map, within budget somewhere or not, has hi >= R and lo within
    JOIN_RTOL of R, or R <= 0 or R = inf). Other rays (ok False) take the windows."""
    ok, R, h = _fits_budget(alo, ahi, lo, hi)
    ok &= (R > 0.0) & (R < np.inf)
    r = np.max(_keep(h, lo <= 0.0), axis=0)
    for _ in range(h.shape[0]):
        grow = ok & (r < R)
        if not grow.any():
            break
        nxt = np.max(_keep(h, lo <= r), axis=0)
        ok &= (nxt > r) | (r >= R)
        r = nxt
    # no other admissible map's hi reaches R with its lo within JOIN_RTOL of R, even one
    # whose budget part is empty (lo > hi): the scan takes a chosen map's end once its
    # start is that close to r, empty or not
    top = (hi >= R) & (lo <= R * (1.0 + JOIN_RTOL) + JOIN_RTOL) & (alo <= ahi)
    ok &= (r >= R) & (top.sum(axis=0) == 1)
    return ok, R, np.argmax(top, axis=0)


def _squeeze_scan(system: System, rs: RayStage, d4: np.ndarray, mono: np.ndarray):
    """(r, which) of a policy that is one least-squeeze stage of scope ``all`` (min_squeeze):
    the rays of :func:`_within_budget_exit` take its exit; the others the windows in order,
    r extended over the chosen maps' parts that start by r (twice per window, for two
    chosen maps that meet inside it); a window not covered to its end ends the scan. Exact
    as the atoms: a part that starts in a later window starts after r."""
    alo, ahi, lo, hi = _map_intervals(rs, d4, mono)
    ok, r, k = _within_budget_exit(alo, ahi, lo, hi)
    which = rs.offset + k
    rest = np.flatnonzero(~ok)
    if rest.size:
        r[rest], which[rest] = _window_scan(system, rs, *(np.take(x, rest, axis=1)
                                                          for x in (d4, alo, ahi, lo, hi)))
    return r, which


def _window_scan(system: System, rs: RayStage, d4: np.ndarray, alo, ahi, lo, hi):
    """(r, which) by the windows of :func:`_squeeze_windows` (see :func:`_squeeze_scan`)."""
    a_lo, a_hi, th = _squeeze_windows(system, rs, d4, alo, ahi, lo, hi, carry=False)
    n = d4.shape[1]
    r = np.zeros(n)
    which = np.full(n, -1)
    alive = np.ones(n, bool)
    started = np.zeros(n, bool)
    for j in range(th.shape[0]):
        for _ in range(2):
            reach = r * (1.0 + JOIN_RTOL) + JOIN_RTOL
            key = np.where(a_lo[:, j] <= reach, a_hi[:, j], -np.inf)
            k = np.argmax(key, axis=0)
            ext = key[k, np.arange(n)]
            if j == 0:
                started |= ext >= 0.0
            take = alive & (ext >= r) & ((ext > r) | (which < 0))
            r = np.where(take, ext, r)
            which = np.where(take, rs.offset + k, which)
        alive &= r >= th[j] * (1.0 - JOIN_RTOL) - JOIN_RTOL
        if not alive.any():
            break
    which = np.where(started, which, -1)
    return np.where(started, r, 0.0), which


def first_exit(system: System, stages: list[RayStage], U: np.ndarray, *,
               with_index: bool = True):
    """First-exit radii r (N,) along the rays s U_k (U (N, 3), any length: r in units of
    s) and the global index (N,) of the map realised at the exit (-1: none at s = 0, r = 0;
    None unless ``with_index``)."""
    U = np.asarray(U, float)
    N = U.shape[0]
    scoped = any(rs.stage.scope in ("in_cone", "outside") for rs in stages)
    crows = stages[0].cones if scoped else None
    # a stage of scope ``zero`` holds on no ray when the object has weight (q0 != 0)
    q0 = system.balance_offset("force")
    live = [rs for rs in stages if rs.stage.maps and not (rs.stage.scope == "zero" and np.any(q0))]
    r = np.empty(N)
    which = np.empty(N, int) if with_index else None
    # blocks of equal size near RAY_BLOCK (at most 1.5 RAY_BLOCK): a block's fixed cost is
    # not spent on a short last one
    size = max(1, -(-N // max(1, round(N / RAY_BLOCK))))
    for s in range(0, N, size):
        d4 = np.empty((4, min(size, N - s)))
        d4[:3] = U[s:s + size].T
        mono = monomials(d4[:3])
        d4[3] = np.sqrt(mono[0] + mono[1] + mono[2])
        if len(stages) == 1 and stages[0].stage.scope == "all" and \
                stages[0].stage.rule == "least_squeeze":
            r[s:s + size], w = _squeeze_scan(system, stages[0], d4, mono)
            if with_index:
                which[s:s + size] = w
            continue
        cones = tuple(ray_interval(rows, d4) for rows in crows) if scoped else None
        parts = [part for rs in live
                 for part in _atoms(system, rs, d4, mono, cones, with_index=with_index)]
        if not parts:                               # no atom at all: r = 0 everywhere
            r[s:s + size] = 0.0
            if with_index:
                which[s:s + size] = -1
            continue
        lo, hi, idx = (np.concatenate(x) if len(parts) > 1 else x[0] for x in zip(*parts))
        r[s:s + size], w = connected_exit(lo, hi, idx, with_index=with_index)
        if with_index:
            which[s:s + size] = w
    return r, which


def hold(system: System, stages: list[RayStage]) -> tuple[float, int]:
    """(hold torque, global map index) at u = 0: the policy's torque norm there (inf and -1
    when no map of the stage in scope is admissible). Scope by Q = q0 = -m0 g; admissible:
    every row adm_0 + tol |adm_0| >= 0; norm: sqrt(max_k qc) (l2 norms), max_j |l0_j| (linf)."""
    q0 = system.balance_offset("force")
    K, per = system.force_cone_rows
    kq = K @ q0
    incone, off = False, 0
    for r in per:
        incone |= bool(kq[off:off + r].min() >= -ADMISSIBLE_TOL * np.linalg.norm(q0))
        off += r
    scope = "zero" if not np.any(q0) else ("in_cone" if incone else "outside")
    for rs in stages:
        if rs.stage.scope not in ("all", scope) or not rs.stage.maps:
            continue
        adm = np.all(rs.adm_tol >= 0.0, axis=1)
        if rs.bud_u.shape[1]:
            nw = rs.bud_0.shape[1] // 2
            norm = np.max(np.abs(rs.bud_0[:, nw:] - 1.0), axis=1)
        else:
            norm = np.sqrt(np.max(rs.qc, axis=0))
        norm = np.where(adm, norm, np.inf)
        if rs.stage.rule == "least_squeeze":
            sq = np.where(adm, rs.sq_0, np.inf)
            smin = sq.min()
            stol = SQUEEZE_RTOL * ((abs(smin) if np.isfinite(smin) else 0.0)
                                   + system.m0 * np.linalg.norm(system.gravity))
            norm = np.where(sq <= smin + stol, norm, np.inf)
        k = int(np.argmin(norm))
        if not np.isfinite(norm[k]):
            return float("inf"), -1
        return float(norm[k]), rs.offset + k
    return float("inf"), -1
