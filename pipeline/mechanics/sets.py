"""Integrals of a star-shaped set given by its radial function (docs/method.md section 5).

For a set A = { s d : 0 <= s <= r(d) } in (ax, ay, alpha) space:

- area of the alpha = 0 section inside an arc [t_a, t_b] of direction angle t (rad):
      a = 1/2 int_{t_a}^{t_b} r(cos t, sin t, 0)^2 dt          (m^2/s^4)
- volume:  V = 1/3 int_{S^2} r(d)^3 dOmega, with d = (cos p cos t, cos p sin t, sin p),
      dOmega = cos p dp dt                                         (m^2 rad / s^6)

r is smooth between breakpoints (piece boundaries), so both are computed by composite
Gauss-Legendre quadrature: adaptive bisection of panels for the area (stops when the
summed panel error estimates are below the requested relative tolerance), and a
tensor-product rule refined globally for the volume (the difference between the last two
refinements is the error estimate), or, where r is smooth between switches of a known
piece key on unknown curves, nested adaptive Gauss-Kronrod panels cut at the located
switches (:func:`piecewise_sphere_integral`).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.mechanics.deadline import check_deadline

_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
_GL8_X, _GL8_W = np.polynomial.legendre.leggauss(8)
MAX_PANEL = 0.1  # rad


def _gl(f: Callable[[np.ndarray], np.ndarray], *intervals: tuple[np.ndarray, np.ndarray]
        ) -> list[np.ndarray]:
    """16-point Gauss-Legendre integrals of f on panels [lo, hi] (rad), for each (lo, hi)
    of ``intervals`` (arrays of panels), f evaluated once at the nodes of all of them."""
    halves = [0.5 * (hi - lo) for lo, hi in intervals]
    nodes = [(0.5 * (hi + lo))[:, None] + h[:, None] * _GL_X[None, :]
             for (lo, hi), h in zip(intervals, halves)]
    vals = np.split(f(np.concatenate([x.ravel() for x in nodes])),
                    np.cumsum([x.size for x in nodes])[:-1])
    return [h * (v.reshape(x.shape) @ _GL_W) for h, v, x in zip(halves, vals, nodes)]


def integrate_arcs(f: Callable[[np.ndarray], np.ndarray], starts: np.ndarray, ends: np.ndarray,
                   *, rtol: float = 1e-12, max_iter: int = 60,
                   max_points: int = 100_000) -> tuple[np.ndarray, float]:
    """Integrals of f over each arc [starts[i], ends[i]] (rad), f smooth inside each arc.

    Returns (integrals (K,), estimated absolute error of their sum). Panels are at most
    MAX_PANEL wide and bisected until each one's error estimate |I_1 - I_2| (one 16-point
    rule against two) is below rtol |I| h / L, or until the estimates of all panels still
    open plus those accepted sum to below rtol |I| / 1000: either way the summed estimate
    is below rtol |I|. (The second test ends the refinement of tiny panels where f is known
    only to a relative accuracy coarser than rtol, e.g. an iterative solver's: their
    estimates stay at that noise times h, above rtol |I| h / L however small h gets, yet
    add up to little.) Bounded: refinement also ends when the next level would evaluate f
    at more than ``max_points`` points; the open panels then count with their estimates.
    """
    starts = np.asarray(starts, float)
    ends = np.asarray(ends, float)
    arcs = np.flatnonzero(~(ends <= starts))                   # empty arcs: no panels
    out = np.zeros(len(starts))
    if not arcs.size:
        return out, 0.0
    owner, lo, hi = _panels(starts[arcs], ends[arcs], MAX_PANEL)
    owner = arcs[owner]
    total_len = float(np.sum(hi - lo))
    scale = None
    err_sum = 0.0
    for _ in range(max_iter):
        check_deadline()
        mid = 0.5 * (lo + hi)
        whole, left, right = _gl(f, (lo, hi), (lo, mid), (mid, hi))
        halves = left + right
        if scale is None:
            scale = abs(float(np.sum(halves)))
        err = np.abs(whole - halves)
        tol = rtol * max(scale, 1e-300) * (hi - lo) / total_len
        done = (err <= tol) | (hi - lo < 1e-13)
        np.add.at(out, owner[done], halves[done])
        err_sum += float(np.sum(err[done]))
        if done.all():
            return out, err_sum
        keep = ~done
        open_err = float(np.sum(err[keep]))
        if (err_sum + open_err <= 1e-3 * rtol * scale
                or 2 * 48 * int(np.count_nonzero(keep)) > max_points):  # 3 rules of 16 a panel
            np.add.at(out, owner[keep], halves[keep])
            return out, err_sum + open_err
        owner = np.concatenate([owner[keep], owner[keep]])
        lo, hi = np.concatenate([lo[keep], mid[keep]]), np.concatenate([mid[keep], hi[keep]])
    np.add.at(out, owner, _gl(f, (lo, hi))[0])
    return out, float("inf")


def latitude_breaks(t: np.ndarray, planes: np.ndarray, quadrics: np.ndarray) -> np.ndarray:
    """Latitudes (T, B) in [-pi/2, pi/2] where the planes h . d = 0 (P, 3) and the quadric
    cones d^T D d = 0 (Q, 3, 3) cross the meridians at longitudes t (T,) (rad); a missing
    crossing is reported as -pi/2 (a harmless zero-width panel).

    On the meridian d = (cos p c, sin p), c = (cos t, sin t), s = tan p: a plane crosses at
    s = -(h_xy . c) / h_a, a quadric where D_33 s^2 + 2 (c . D_12,3) s + c^T D_2 c = 0.
    """
    out = [np.zeros((t.size, 0))]
    ct, st = np.cos(t), np.sin(t)
    if planes.size:
        num = -(np.outer(ct, planes[:, 0]) + np.outer(st, planes[:, 1]))
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = np.arctan(num / planes[:, 2])
        out.append(np.where(np.abs(planes[:, 2]) > 1e-14, cross, -np.pi / 2))
    if quadrics.size:
        qa = (np.outer(ct * ct, quadrics[:, 0, 0]) + np.outer(st * st, quadrics[:, 1, 1])
              + 2 * np.outer(ct * st, quadrics[:, 0, 1]))
        qb = np.outer(ct, quadrics[:, 0, 2]) + np.outer(st, quadrics[:, 1, 2])
        qc = np.broadcast_to(quadrics[:, 2, 2], qa.shape)
        disc = qb * qb - qa * qc
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(np.where(disc >= 0, disc, np.nan))
            big = np.abs(qc) > 1e-14
            s1 = np.where(big, (-qb + root) / qc, -qa / (2 * qb))
            s2 = np.where(big, (-qb - root) / qc, np.nan)
        for sr in (s1, s2):
            out.append(np.where(np.isfinite(sr), np.arctan(sr), -np.pi / 2))
    return np.concatenate(out, axis=1)


def _panels(starts: np.ndarray, ends: np.ndarray, panel: float) -> tuple[np.ndarray, ...]:
    """Split each interval [starts[i], ends[i]] into n_i = max(1, ceil(len / panel)) equal
    panels: (owner (M,) int, lo (M,), hi (M,)), interval after interval, the edges those of
    ``np.linspace(a, b, n + 1)`` (k step + a, step = (b - a) / n, the last edge b itself)."""
    starts, ends = np.asarray(starts, float), np.asarray(ends, float)
    n = np.maximum(1, np.ceil((ends - starts) / panel)).astype(np.int64)
    owner = np.repeat(np.arange(starts.size), n)
    k = (np.arange(owner.size) - np.repeat(np.cumsum(n) - n, n)).astype(float)
    step = ((ends - starts) / n)[owner]
    a = starts[owner]
    lo = k * step + a
    hi = (k + 1.0) * step + a
    last = np.cumsum(n) - 1
    hi[last] = ends
    return owner, lo, hi


def _longitude_nodes(tb: np.ndarray, ends: np.ndarray, panel: float) -> tuple[np.ndarray, np.ndarray]:
    """8-point Gauss-Legendre nodes and weights in longitude, panels <= ``panel`` wide
    between consecutive breaks."""
    _, t_lo, t_hi = _panels(tb, ends, panel)
    t = ((0.5 * (t_lo + t_hi))[:, None] + 0.5 * (t_hi - t_lo)[:, None] * _GL8_X).ravel()
    wt = (0.5 * (t_hi - t_lo)[:, None] * _GL8_W).ravel()
    return t, wt


def _until_converged(values, *, rtol: float) -> tuple[float, float]:
    """First value of a refinement sequence that agrees with the previous one to rtol
    (relative); else the last one. Returns (value, |value - previous|), inf without two."""
    prev = prev_diff = None
    for val in values:
        if prev is not None:
            prev_diff = abs(val - prev)
            if prev_diff <= rtol * max(abs(val), 1e-300) or (val == 0.0 and prev == 0.0):
                return val, prev_diff
        prev = val
    return prev, float("inf") if prev_diff is None else float(prev_diff)


def ellipsoid_volume_by_meridians(choose: Callable[[np.ndarray], np.ndarray], quad: np.ndarray,
                                  theta_breaks: np.ndarray, *, planes: np.ndarray,
                                  quadrics: np.ndarray, rtol: float = 1e-8,
                                  max_level: int = 6,
                                  cubed_radius: Callable[[np.ndarray], np.ndarray] | None = None,
                                  max_points: int = 4_000_000,
                                  lin: np.ndarray | None = None,
                                  plane_conditions: np.ndarray | None = None,
                                  quadric_conditions: np.ndarray | None = None) -> tuple[float, float]:
    """Volume 1/3 int r^3 dOmega of a set that is, piece by piece, part of an ellipsoid:
    r(d) = (d^T Q_k d)^(-1/2) with k = choose(d) (-1: r = 0), the choice constant between
    the given meridians, planes and quadric cones.

    Polyhedral pieces instead (``lin`` (K, V, 3) given, ``quad`` None): r(d) = 1 / max_v
    |lin[k, v] . d|, the piece of a polytope; the kinks of the max need not be breaks, the
    latitude integral follows the max line by line in closed form (:func:`_envelope_integral`).

    ``plane_conditions`` (P, q, 3): plane i's crossing of a meridian at d is a break only
    where plane_conditions[i] @ d >= -1e-9 (every row; zero rows pad), elsewhere the caller
    knows the choice does not change across it; ``quadric_conditions`` (Q, q, 3) the same
    for the quadric cones' crossings. Segments of zero width are not chosen.

    Pieces that are not ellipsoidal: where choose gives -2 the segment is integrated by
    8-point Gauss-Legendre of ``cubed_radius(d)`` = r(d)^3 (d (M, 3) unit) in latitude, on
    equal panels at most pi / (8 2^level) wide (the tensor rule's latitude panels of
    :func:`sphere_integral` at that level), so such segments converge with the levels too;
    a level whose segments of this kind would take more than ``max_points`` evaluations is
    not computed (the last two computed levels then give value and error).

    On a meridian at longitude t, with A = c^T Q_2 c, B = c . Q_12,3, C = Q_33, the latitude
    integral has the closed form
        int_{p_a}^{p_b} r^3 cos p dp = [ (C sin p + B cos p) / ((AC - B^2) sqrt(q(p))) ],
        q(p) = A cos^2 p + 2 B sin p cos p + C sin^2 p,
    applied between consecutive latitude breaks (one ``choose`` call per segment). The
    longitude integral is 8-point Gauss-Legendre on panels between the meridian breaks,
    halved until two levels agree to rtol. ``quad``: (K, 6) coefficients
    [Q00, Q11, Q22, Q01, Q02, Q12] of each map. Returns (value, |last - previous|).
    """
    tb = np.sort(np.mod(np.asarray(theta_breaks, float), 2 * np.pi))
    if tb.size == 0:
        tb = np.array([0.0])
    ends = np.append(tb[1:], tb[0] + 2 * np.pi)
    planes = np.asarray(planes, float).reshape(-1, 3)
    quadrics = np.asarray(quadrics, float).reshape(-1, 3, 3)
    conditions = None
    if plane_conditions is not None or quadric_conditions is not None:
        # one condition block per latitude_breaks column: planes, then both roots of each cone
        P, Q = planes.shape[0], quadrics.shape[0]
        block = lambda g, n: (np.zeros((n, 0, 3)) if g is None or np.size(g) == 0
                              else np.asarray(g, float).reshape(n, -1, 3))
        pc, qc = block(plane_conditions, P), block(quadric_conditions, Q)
        q = max(pc.shape[1], qc.shape[1])
        pad = lambda g: np.concatenate([g, np.zeros((g.shape[0], q - g.shape[1], 3))], axis=1)
        conditions = np.concatenate([pad(pc), pad(qc), pad(qc)])
    return _until_converged(_meridian_levels(choose, quad, tb, ends, planes, quadrics, max_level,
                                             cubed_radius, max_points, lin, conditions),
                            rtol=rtol)


def _envelope_integral(A: np.ndarray, B: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """int_lo^hi cos p / g(p)^3 dp with g(p) = max_v |A_v cos p + B_v sin p| > 0, for N
    latitude intervals in [-pi/2, pi/2] at once: A, B (N, V), lo, hi (N,) (rad).

    With x = tan p, g = cos p max_v |A_v + B_v x|, the upper envelope of the 2V lines
    +-(A_v + B_v x): convex and piecewise linear in x, and cos p dp / g^3 = dx / (a + b x)^3
    on each of its pieces. So the integral is walked from lo: the active line (a, b) is the
    largest at p (ties: the one growing fastest in p), it stays the largest until the first crossing
    x = (a - A_w) / (B_w - b) of a line of larger slope B_w > b, and on [p_a, p_b] of one line
        int cos p / (a cos p + b sin p)^3 dp = sin(p_b - p_a) (g_a cos p_b + g_b cos p_a)
                                               / (2 g_a^2 g_b^2),   g = a cos p + b sin p,
    (exact, also at the poles). At most 2V steps, each vectorised over the intervals."""
    A2, B2 = np.concatenate([A, -A], axis=1), np.concatenate([B, -B], axis=1)
    out = np.zeros(lo.size)
    p0 = lo.astype(float).copy()
    rows = np.arange(lo.size)
    scale = np.abs(A2).max(axis=1) + np.abs(B2).max(axis=1)
    for _ in range(A2.shape[1] + 1):
        if not rows.size:
            break
        a2, b2, p, end = A2[rows], B2[rows], p0[rows], hi[rows]
        cp, sp = np.cos(p)[:, None], np.sin(p)[:, None]
        v = a2 * cp + b2 * sp
        tie = v >= v.max(axis=1, keepdims=True) - 1e-13 * scale[rows, None]
        # among the tied, the one growing fastest: dv/dp = -a sin p + b cos p (= the larger
        # slope b at a finite x; the larger intercept a at the pole p = -pi/2)
        j = np.argmax(np.where(tie, b2 * cp - a2 * sp, -np.inf), axis=1)
        a, b = a2[np.arange(rows.size), j], b2[np.arange(rows.size), j]
        with np.errstate(divide="ignore", invalid="ignore"):
            pc = np.arctan((a[:, None] - a2) / (b2 - b[:, None]))
        pc = np.where((b2 > b[:, None]) & (pc > p[:, None]), pc, np.inf)
        p1 = np.minimum(pc.min(axis=1), end)
        ga = a * np.cos(p) + b * np.sin(p)
        gb = a * np.cos(p1) + b * np.sin(p1)
        with np.errstate(divide="ignore", invalid="ignore"):
            val = np.sin(p1 - p) * (ga * np.cos(p1) + gb * np.cos(p)) / (2 * ga * ga * gb * gb)
        out[rows] += np.where(p1 > p, val, 0.0)
        p0[rows] = p1
        rows = rows[p1 < end]
    return out


def _latitude_gl(cubed_radius, t: np.ndarray, lo: np.ndarray, hi: np.ndarray, width: float,
                 max_points: int | None) -> np.ndarray | None:
    """int_lo^hi r^3 cos p dp on the meridians at longitudes t (all (S,)): 8-point
    Gauss-Legendre on equal panels at most ``width`` wide; None if that takes more than
    ``max_points`` evaluations of r."""
    n_sub = np.maximum(1, np.ceil((hi - lo) / width)).astype(np.int64)
    total = int(n_sub.sum())
    if max_points is not None and 8 * total > max_points:
        return None
    seg = np.repeat(np.arange(lo.size), n_sub)
    j = np.arange(total) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    h = ((hi - lo) / n_sub)[seg]
    a = lo[seg] + j * h
    p = (a + 0.5 * h)[:, None] + 0.5 * h[:, None] * _GL8_X           # (M, 8)
    cp = np.cos(p)
    ts = t[seg][:, None]
    d = np.stack([cp * np.cos(ts), cp * np.sin(ts), np.sin(p)], axis=-1)
    vals = cubed_radius(d.reshape(-1, 3)).reshape(p.shape)
    vals = np.where(np.isfinite(vals), vals, 0.0)
    return np.bincount(seg, weights=0.5 * h * ((vals * cp) @ _GL8_W), minlength=lo.size)


def _held_breaks(lat: np.ndarray, ct: np.ndarray, st: np.ndarray, conditions: np.ndarray,
                 *, block: int = 2_000_000) -> np.ndarray:
    """The crossing latitudes lat (T, B) of meridians at longitudes with cos, sin = ct, st
    (T,) whose conditions hold (:func:`ellipsoid_volume_by_meridians`: conditions[b] @ x >=
    -1e-9 at the crossing x of column b), the others moved to -pi/2 (zero-width segments),
    then only as many columns kept as the meridian with the most held crossings needs
    (sorted; the columns cut hold -pi/2 on every meridian). Meridians in blocks of about
    ``block`` crossings (bounded memory)."""
    out = lat.copy()
    step = max(1, block // max(1, lat.shape[1]))
    for a in range(0, lat.shape[0], step):
        la = lat[a:a + step]
        cp = np.cos(la)
        x0, x1, x2 = cp * ct[a:a + step, None], cp * st[a:a + step, None], np.sin(la)
        held = np.ones(la.shape, bool)
        for g in np.moveaxis(conditions, 1, 0):               # row j of every condition (B, 3)
            held &= x0 * g[:, 0] + x1 * g[:, 1] + x2 * g[:, 2] >= -1e-9
        out[a:a + step] = np.where(held, la, -np.pi / 2)
    out = np.sort(out, axis=1)
    n_held = int(np.max(np.sum(out > -np.pi / 2, axis=1), initial=0))
    return out[:, out.shape[1] - n_held:]


def _meridian_levels(choose, quad, tb, ends, planes, quadrics, max_level, cubed_radius=None,
                     max_points=None, lin=None, conditions=None):
    """Volume estimates of :func:`ellipsoid_volume_by_meridians`, one per refinement level."""
    for level in range(max_level + 1):
        check_deadline()
        t, wt = _longitude_nodes(tb, ends, MAX_PANEL * 2.0 / 2 ** level)
        half = np.full((t.size, 1), np.pi / 2)
        ct, st = np.cos(t)[:, None], np.sin(t)[:, None]
        lat = latitude_breaks(t, planes, quadrics)
        if conditions is not None and lat.shape[1] and conditions.shape[1]:
            lat = _held_breaks(lat, ct[:, 0], st[:, 0], conditions)
        edges = np.sort(np.concatenate([-half, half, lat], axis=1), axis=1)
        lo, hi = edges[:, :-1], edges[:, 1:]
        mid = 0.5 * (lo + hi)
        cm = np.cos(mid)
        d = np.stack([cm * ct, cm * st, np.sin(mid)], axis=-1)
        k = np.full(mid.shape, -1)
        wide = hi > lo
        k[wide] = choose(d[wide])
        if lin is not None:
            seg = np.zeros(k.shape)
            ti, si = np.nonzero((k >= 0) & (hi > lo))
            rows = lin[k[ti, si]]                                    # (n, V, 3)
            A = rows[..., 0] * ct[ti] + rows[..., 1] * st[ti]
            seg[ti, si] = _envelope_integral(A, rows[..., 2], lo[ti, si], hi[ti, si])
            yield float(np.sum(seg, axis=1) @ wt) / 3.0
            continue
        # (T, S, 6); no forms at all where no map is ever chosen (every k < 0: e.g. two
        # frictionless contacts under wrench balance, an empty set)
        q = quad[np.maximum(k, 0)] if len(quad) else np.zeros(k.shape + (6,))
        A = q[..., 0] * ct ** 2 + q[..., 1] * st ** 2 + 2 * q[..., 3] * ct * st
        B = q[..., 4] * ct + q[..., 5] * st
        C = q[..., 2]
        det = A * C - B * B

        def prim(sp, cp):                   # at latitudes p with sin p, cos p = sp, cp
            qq = np.maximum(A * cp * cp + 2 * B * sp * cp + C * sp * sp, 1e-300)
            return (C * sp + B * cp) / (det * np.sqrt(qq))

        se, ce = np.sin(edges), np.cos(edges)           # of every edge once: hi, lo are views
        with np.errstate(divide="ignore", invalid="ignore"):
            seg = prim(se[:, 1:], ce[:, 1:]) - prim(se[:, :-1], ce[:, :-1])
            # a form of rank 1 on this meridian plane (AC = B^2): the closed form degenerates;
            # r = 1 / |linear| is smooth on the segment, so 16-point Gauss-Legendre serves
            flat = det <= 1e-9 * (np.abs(A) + np.abs(B) + np.abs(C)) ** 2
            used = (k >= 0) & (hi > lo)
            fi = np.nonzero(flat & used)
            if fi[0].size:
                h2 = 0.5 * (hi[fi] - lo[fi])[:, None]
                pn = 0.5 * (hi[fi] + lo[fi])[:, None] + h2 * _GL_X
                sp, cp = np.sin(pn), np.cos(pn)
                qn = A[fi][:, None] * cp * cp + 2 * B[fi][:, None] * sp * cp + C[fi][:, None] * sp * sp
                seg[fi] = np.sum(h2 * _GL_W * cp * np.maximum(qn, 1e-300) ** -1.5, axis=-1)
            seg = np.where(used, seg, 0.0)
        num = (k == -2) & (hi > lo)
        if num.any():
            if cubed_radius is None:
                raise ValueError("choose gave -2 (not an ellipsoid) but no cubed_radius")
            ti, si = np.nonzero(num)
            part = _latitude_gl(cubed_radius, t[ti],
                                lo[ti, si], hi[ti, si], np.pi / (8 * 2 ** level),
                                max_points if level else None)
            if part is None:
                return
            seg[ti, si] = part
        yield float(np.sum(seg, axis=1) @ wt) / 3.0


def _sphere_breaks(theta_breaks, planes, quadrics):
    """(meridian breaks sorted in [0, 2 pi) (at least one), the end of each one's longitude
    interval, planes (P, 3), quadrics (Q, 3, 3)) of a sphere quadrature's arguments."""
    tb = np.sort(np.mod(np.asarray(theta_breaks, float), 2 * np.pi))
    if tb.size == 0:
        tb = np.array([0.0])
    ends = np.append(tb[1:], tb[0] + 2 * np.pi)
    planes = np.zeros((0, 3)) if planes is None else np.asarray(planes, float).reshape(-1, 3)
    quadrics = (np.zeros((0, 3, 3)) if quadrics is None
                else np.asarray(quadrics, float).reshape(-1, 3, 3))
    return tb, ends, planes, quadrics


def sphere_integral(f: Callable[[np.ndarray], np.ndarray], theta_breaks: np.ndarray, *,
                    planes: np.ndarray | None = None, quadrics: np.ndarray | None = None,
                    rtol: float = 1e-5, max_level: int = 4,
                    max_points: int = 4_000_000) -> tuple[float, float]:
    """int over S^2 of f(d) dOmega, f smooth between the given breaks.

    Breaks: meridians at longitudes ``theta_breaks`` (rad), great circles {d : h . d = 0}
    for each row h of ``planes`` (P, 3), and cones {d : d^T D d = 0} for each symmetric D of
    ``quadrics`` (Q, 3, 3) -- the surfaces where f may jump or kink. On the meridian at
    longitude t, with c = (cos t, sin t) and s = tan p, a quadric crosses where
    D_33 s^2 + 2 (c . D_12,3) s + c^T D_2 c = 0.
    f takes unit directions (M, 3). Cells: longitude panels between the meridians; on each
    longitude node, latitude panels over [-pi/2, pi/2] split at the latitudes where the
    planes cross that meridian (tan p = -(h_xy . c) / h_a); 8-point Gauss-Legendre in both.
    All panels are halved each level until two levels agree to rtol, or the next level would
    need more than ``max_points`` evaluations of f. Returns (value, |last - previous|): the
    second number is the error estimate, also when rtol was not reached.
    """
    tb, ends, planes, quadrics = _sphere_breaks(theta_breaks, planes, quadrics)
    return _until_converged(_tensor_levels(f, tb, ends, planes, quadrics, max_level, max_points),
                            rtol=rtol)


def _tensor_levels(f, tb, ends, planes, quadrics, max_level, max_points):
    """Integral estimates of :func:`sphere_integral`, one per refinement level, while the
    evaluation budget lasts."""
    for level in range(max_level + 1):
        check_deadline()
        t, wt = _longitude_nodes(tb, ends, MAX_PANEL * 2.0 / 2 ** level)
        n_p = 8 * 2 ** level
        uniform = np.broadcast_to(np.linspace(-np.pi / 2, np.pi / 2, n_p + 1), (t.size, n_p + 1))
        edges = np.sort(np.concatenate([uniform, latitude_breaks(t, planes, quadrics)], axis=1), axis=1)
        if level and edges.size * 8 > max_points:
            return
        lo, hi = edges[:, :-1], edges[:, 1:]                          # (T, P)
        p = (0.5 * (lo + hi))[..., None] + 0.5 * (hi - lo)[..., None] * _GL8_X
        wp = 0.5 * (hi - lo)[..., None] * _GL8_W                       # (T, P, 8)
        cp, sp = np.cos(p), np.sin(p)
        d = np.stack([cp * np.cos(t)[:, None, None], cp * np.sin(t)[:, None, None], sp], axis=-1)
        vals = f(d.reshape(-1, 3)).reshape(p.shape)
        yield float(np.sum(np.sum(vals * wp * cp, axis=(1, 2)) * wt))


def locate_switches(key: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray,
                    *, iters: int = 14, split: int = 16, rounds: int = 16) -> np.ndarray:
    """Every angle in (lo, hi) where key(t) changes, for intervals lo < hi (rad), vectorised.

    Multisection: each step evaluates the key at ``split - 1`` interior points of every
    bracket and keeps the sub-bracket of the first change after lo, so ``iters`` steps
    shrink a bracket by split^iters (16^14 ~ 7e16). If the key just past the change still
    differs from key(hi), the rest of the interval is searched again (up to ``rounds``
    changes per interval). Returns the switch angles, sorted.
    """
    lo = np.asarray(lo, float).copy()
    hi = np.asarray(hi, float).copy()
    k_end = key(hi)
    frac = np.arange(1, split) / split
    found = []
    for _ in range(rounds):
        if lo.size == 0:
            break
        a, b = lo.copy(), hi.copy()
        k_lo = key(a)
        for _ in range(iters):
            check_deadline()
            pts = a[:, None] + (b - a)[:, None] * frac            # (n, split - 1)
            ks = key(pts.ravel()).reshape(pts.shape)
            diff = ks != k_lo[:, None]
            first = np.where(diff.any(axis=1), np.argmax(diff, axis=1), split - 1)
            grid = np.concatenate([a[:, None], pts, b[:, None]], axis=1)
            rows = np.arange(a.size)
            a, b = grid[rows, first], grid[rows, first + 1]
        found.append(0.5 * (a + b))
        more = (key(b) != k_end) & (b < hi)
        lo, hi, k_end = b[more], hi[more], k_end[more]
    return np.sort(np.concatenate(found)) if found else np.zeros(0)


# 15-point Gauss-Kronrod rule (QUADPACK qk15) on [-1, 1], nodes ascending; the 7-point
# Gauss rule is embedded at the odd positions (its weights there, 0 elsewhere)
_K15_POS = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                     0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                     0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                     0.207784955007898467600689403773245])
_K15_WPOS = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                      0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                      0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                      0.204432940075298892414161999234649])
_G7_WPOS = np.array([0.0, 0.129484966168869693270611432679082, 0.0,
                     0.279705391489276667901467771423780, 0.0,
                     0.381830050505118944950369775488975, 0.0])
GK15_X = np.concatenate([-_K15_POS, [0.0], _K15_POS[::-1]])
GK15_WK = np.concatenate([_K15_WPOS, [0.209482141084727828012999174891714], _K15_WPOS[::-1]])
GK15_WG = np.concatenate([_G7_WPOS, [0.417959183673469387755102040816327], _G7_WPOS[::-1]])
#: widest initial panel of :func:`piecewise_sphere_integral`: longitude, latitude (rad)
KINK_PANEL_T = 0.5
KINK_PANEL_P = np.pi / 4
#: bracket width (rad) at which the location of a key switch ends (the exact solvers are
#: slow within ~1e-6 of a switch, so no closer)
SWITCH_WIDTH = 3e-4
#: half-width of the two points around a predicted switch, a fraction of the bracket
SWITCH_EPS = 0.1
#: the meridians' and the longitude integral's tolerances, fractions of rtol
INNER_RTOL, OUTER_RTOL = 0.25, 1.0
#: refinement rounds of one :func:`_adaptive_lines` at most
MAX_ROUNDS = 60


class _Budget:
    """Evaluations of the integrand left (shared by the longitude and latitude passes)."""

    def __init__(self, max_points: int):
        self.left = int(max_points)

    def take(self, n: int) -> bool:
        """Whether n more evaluations fit; if so they are counted."""
        if n > self.left:
            return False
        self.left -= n
        return True


def _gk_rules(vals: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Kronrod integrals, |Kronrod - Gauss|) of panels with node values vals (n, 15)."""
    k = half * (vals @ GK15_WK)
    return k, np.abs(k - half * (vals @ GK15_WG))


def _split_panels(g, lo, hi, brk_lo, brk_hi, cut_panel, cut_at, cut_brk, cut_drop):
    """Panels (group g, [lo, hi], whether each edge is a break) with the panels cut_panel cut
    at cut_at (several cuts of one panel allowed; cut_brk: whether the new edge is a break;
    cut_drop: the piece starting at that cut is dropped). Returns the new panel arrays,
    kept panels first in their order, then the new ones, and the number kept."""
    cut = np.zeros(g.size, bool)
    cut[cut_panel] = True
    keep = ~cut
    pc = np.flatnonzero(cut)
    # edges of the cut panels: their lo and the cuts, sorted per panel; each starts a piece
    own = np.concatenate([pc, cut_panel])
    val = np.concatenate([lo[pc], cut_at])
    bl = np.concatenate([brk_lo[pc], cut_brk])
    drop = np.concatenate([np.zeros(pc.size, bool), cut_drop])
    order = np.lexsort((val, own))
    own, val, bl, drop = own[order], val[order], bl[order], drop[order]
    last = np.append(own[1:] != own[:-1], True)
    end = np.where(last, hi[own], np.append(val[1:], 0.0))
    end_b = np.where(last, brk_hi[own], np.append(bl[1:], False))
    piece = (end > val) & ~drop
    own, val, end, bl, end_b = own[piece], val[piece], end[piece], bl[piece], end_b[piece]
    cat = lambda a, b: np.concatenate([a[keep], b])
    return (cat(g, g[own]), cat(lo, val), cat(hi, end), cat(brk_lo, bl), cat(brk_hi, end_b),
            int(np.count_nonzero(keep)))


def _to_refine(g: np.ndarray, err: np.ndarray, tol: np.ndarray, n_groups: int) -> np.ndarray:
    """Panels to bisect: in each group whose summed error exceeds its tol, the fewest panels
    of largest error whose errors leave at most tol / 2 for the others. (M,) bool."""
    total = np.bincount(g, weights=err, minlength=n_groups)
    order = np.lexsort((-err, g))
    gs, es = g[order], err[order]
    start = np.concatenate([[0.0], np.cumsum(total)])[gs]
    rest = total[gs] - (np.cumsum(es) - es - start)     # this panel's error and the smaller ones
    pick = np.zeros(g.size, bool)
    pick[order] = (total[gs] > tol[gs]) & (rest > 0.5 * tol[gs])
    return pick


def _switch_steps(width: np.ndarray) -> int:
    """Trisection steps that shrink brackets of these widths below SWITCH_WIDTH (a bound of
    :func:`_locate_key_switches`' steps while its predictions hit, charged to the budget)."""
    top = float(np.max(width, initial=0.0))
    return max(0, int(np.ceil(np.log(max(top, SWITCH_WIDTH) / SWITCH_WIDTH) / np.log(3.0))))


def _locate_key_switches(fun, g, a, b, fa, fb, ka, a2, fa2, b2, fb2):
    """Brackets narrower than SWITCH_WIDTH around one point where the key changes inside each
    bracket [a, b] of group g (key ka at a, another at b; values fa, fb). a2 < a and b2 > b
    (NaN: unknown) are further points of the two sides, values fa2, fb2. fun(g, x) as in
    :func:`_adaptive_lines`.

    Each step evaluates two points of every open bracket and keeps the sub-bracket of the
    first change after a. Where both sides have two points, the function is continuous and
    its two branches cross at an angle (a kink), the crossing of the two sides' secant lines
    predicts the switch: the points are the prediction -+ eps (eps a fraction of the
    bracket, first SWITCH_EPS, quartered after a hit and doubled after a miss; at least
    0.45 SWITCH_WIDTH), so a good prediction shrinks the bracket by 1 / (2 eps); without
    one the points trisect it. Every step keeps a valid bracket, so a wrong prediction only
    costs a step. Returns (a, b, f(a), f(b)) of the final
    brackets: key ka at a, another at b."""
    a, b, fa, fb = a.copy(), b.copy(), fa.copy(), fb.copy()
    a2, fa2, b2, fb2 = a2.copy(), fa2.copy(), b2.copy(), fb2.copy()
    frac = np.full(a.size, SWITCH_EPS)
    act = np.flatnonzero(b - a > SWITCH_WIDTH)
    for _ in range(MAX_ROUNDS):
        if not act.size:
            break
        check_deadline()
        A, B, FA, FB = a[act], b[act], fa[act], fb[act]
        w = B - A
        with np.errstate(divide="ignore", invalid="ignore"):
            sl = (FA - fa2[act]) / (A - a2[act])
            sr = (fb2[act] - FB) / (b2[act] - B)
            xs = (FB - FA + sl * A - sr * B) / (sl - sr)       # FA + sl (x - A) = FB + sr (x - B)
        good = np.isfinite(xs) & (xs > A) & (xs < B)
        eps = np.maximum(0.45 * SWITCH_WIDTH, frac[act] * w)
        x1 = np.where(good, np.maximum(xs - eps, A + 1e-3 * w), A + w / 3)
        x2 = np.where(good, np.minimum(xs + eps, B - 1e-3 * w), A + 2 * w / 3)
        x2 = np.maximum(x2, x1 + 1e-3 * w)
        vals, ks, _ = fun(np.repeat(g[act], 2), np.column_stack([x1, x2]).ravel())
        vals, ks = vals.reshape(-1, 2), np.asarray(ks).reshape(-1, 2)
        diff = ks != ka[act, None]
        j = np.where(diff[:, 0], 0, np.where(diff[:, 1], 1, 2))
        rows = np.arange(act.size)
        grid = np.column_stack([A, x1, x2, B])
        gval = np.column_stack([FA, vals, FB])
        left = j >= 1                                    # grid[j - 1]: another point of a's side
        a2[act] = np.where(left, grid[rows, np.maximum(j - 1, 0)], a2[act])
        fa2[act] = np.where(left, gval[rows, np.maximum(j - 1, 0)], fa2[act])
        right = j <= 1                                   # grid[j + 2]: another point of b's side
        b2[act] = np.where(right, grid[rows, np.minimum(j + 2, 3)], b2[act])
        fb2[act] = np.where(right, gval[rows, np.minimum(j + 2, 3)], fb2[act])
        a[act], b[act] = grid[rows, j], grid[rows, j + 1]
        fa[act], fb[act] = gval[rows, j], gval[rows, j + 1]
        # a hit narrows the next window, a miss widens it
        frac[act] = np.where(good & (j == 1), np.maximum(0.25 * frac[act], 0.005),
                             np.where(good, np.minimum(2 * frac[act], 0.3), frac[act]))
        act = act[b[act] - a[act] > SWITCH_WIDTH]
    return a, b, fa, fb


def _key_brackets(fun, g, lo, hi, brk_hi, X, V, KK, picked):
    """Brackets of key switches in the panels ``picked`` of :func:`_adaptive_lines` (nodes X,
    values V, keys KK (n, 15) of every panel): between two nodes with different keys, and
    between a picked panel's end node and the next panel's first across an edge that is no
    break (the edge itself is evaluated then, so that every bracket lies inside one panel).
    Returns (panel, group, a, b, f(a), f(b), key at a, a2, f(a2), b2, f(b2)) of each bracket:
    a2, b2 the neighbouring nodes of the same keys as a, b (NaN where there is none)."""
    pk = np.flatnonzero(picked)
    pi, ni = np.nonzero(KK[pk, 1:] != KK[pk, :-1])
    pi = pk[pi]
    nan = np.full(pi.size, np.nan)
    lm, rm = np.maximum(ni - 1, 0), np.minimum(ni + 2, 14)
    has_l = (ni >= 1) & (KK[pi, lm] == KK[pi, ni])
    has_r = (ni + 2 <= 14) & (KK[pi, rm] == KK[pi, ni + 1])
    out = [(pi, g[pi], X[pi, ni], X[pi, ni + 1], V[pi, ni], V[pi, ni + 1], KK[pi, ni],
            np.where(has_l, X[pi, lm], nan), np.where(has_l, V[pi, lm], nan),
            np.where(has_r, X[pi, rm], nan), np.where(has_r, V[pi, rm], nan))]
    order = np.lexsort((lo, g))
    A, B = order[:-1], order[1:]
    across = ((g[A] == g[B]) & (hi[A] == lo[B]) & ~brk_hi[A] & (KK[A, -1] != KK[B, 0])
              & (picked[A] | picked[B]))
    A, B = A[across], B[across]
    if A.size:
        e = hi[A]
        fe, ke, _ = fun(g[A], e)
        ke = np.asarray(ke)
        in_a = ke != KK[A, -1]                  # the switch is before the edge: in panel A
        nan = np.full(A.size, np.nan)
        out.append((np.where(in_a, A, B), g[A], np.where(in_a, X[A, -1], e),
                    np.where(in_a, e, X[B, 0]), np.where(in_a, V[A, -1], fe),
                    np.where(in_a, fe, V[B, 0]), np.where(in_a, KK[A, -1], ke),
                    nan, nan, nan, nan))
    return [np.concatenate(parts) for parts in zip(*out)]


def _adaptive_lines(fun, g, lo, hi, brk_lo, brk_hi, n_groups, rtol, budget, *, keys: bool):
    """Integrals of piecewise smooth functions along n_groups lines, by adaptive 15-point
    Gauss-Kronrod panels, starting from the panels [lo, hi] of group g (edges flagged as
    breaks or not).

    fun(g, x) (x (M,) points of groups g (M,)) returns (values, keys or None, node errors or
    None): the values' own absolute errors (e.g. inner integrals) are added to each panel's
    error |Kronrod - Gauss| with the Kronrod weights. With ``keys`` (the function is smooth
    where the key is constant) every panel with a key switch seen between its nodes
    (:func:`_key_brackets`) is cut there: the switch is bracketed to below SWITCH_WIDTH
    (:func:`_locate_key_switches`), the bracket [a, b] taken out of the panel and integrated
    by the trapezoid rule, error estimate (b - a) max(|f(b) - f(a)| / 2, |f(m) - (f(a) +
    f(b)) / 2|), m the bracket's midpoint (a bound where f is monotone on [a, b], and where
    f is two lines meeting at the switch: the trapezoid's error is then (b - a) / 2 times
    the kink's height above the chord, at most twice the midpoint's; the first term alone
    missed kinks where f peaks, as the least of two radii does: 1.3x below the actual error
    on two random ellipsoids), and the panel's two parts, smooth, get rules of their own. Other
    panels are bisected while their group's summed error exceeds rtol times its summed
    |integral| (the fewest of largest error, :func:`_to_refine`). Ends when nothing is cut,
    or when the budget cannot pay the next round (the estimates then are those of the panels
    evaluated so far, errors included). Returns (integrals (n_groups,), errors (n_groups,)).
    """
    K = E = np.zeros(0)
    X = V = np.zeros((0, 15))
    KK = np.zeros((0, 15), np.int64)
    gap_k, gap_e = np.zeros(n_groups), np.zeros(n_groups)
    n_old = 0
    budget.take(15 * g.size)                  # the first round is paid even past the budget
    for _ in range(MAX_ROUNDS):
        check_deadline()
        half = 0.5 * (hi[n_old:] - lo[n_old:])
        x = (0.5 * (hi[n_old:] + lo[n_old:]))[:, None] + half[:, None] * GK15_X
        vals, kk, node_err = fun(np.repeat(g[n_old:], 15), x.ravel())
        vals = vals.reshape(x.shape)
        k_new, e_new = _gk_rules(vals, half)
        if node_err is not None:
            e_new = e_new + half * (node_err.reshape(x.shape) @ GK15_WK)
        K, E = np.concatenate([K[:n_old], k_new]), np.concatenate([E[:n_old], e_new])
        n = g.size
        scale = rtol * (np.bincount(g, weights=np.abs(K), minlength=n_groups) + np.abs(gap_k))
        tol = np.maximum(np.maximum(scale - gap_e, 0.25 * scale), 1e-300)
        pick = _to_refine(g, E, tol, n_groups) & (hi - lo > 1e-9)
        cuts = [(np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool), np.zeros(0, bool))]
        switched = np.zeros(n, bool)
        if keys:
            X, V = np.concatenate([X[:n_old], x]), np.concatenate([V[:n_old], vals])
            KK = np.concatenate([KK[:n_old], np.asarray(kk).reshape(x.shape)])
            # every panel with a switch seen between its nodes: |K - G| may be small by
            # chance on a kinked panel (and kinks of one sign add up over the meridians)
            br = _key_brackets(fun, g, lo, hi, brk_hi, X, V, KK, np.ones(n, bool))
            p, ba, bb = br[0], br[2], br[3]
            ok = (hi[p] - lo[p] > 2 * SWITCH_WIDTH) & (bb > ba)
            p, bg, *rest = (v[ok] for v in br)
            if p.size:
                if not budget.take(p.size * (2 * _switch_steps(rest[1] - rest[0]) + 1)):
                    break
                a, b, fa, fb = _locate_key_switches(fun, bg, *rest)
                fm = fun(bg, 0.5 * (a + b))[0]
                gap_k += np.bincount(bg, weights=0.5 * (b - a) * (fa + fb), minlength=n_groups)
                gap_e += np.bincount(bg, weights=(b - a) * np.maximum(
                    0.5 * np.abs(fb - fa), np.abs(fm - 0.5 * (fa + fb))), minlength=n_groups)
                switched[p] = True
                one = np.ones(p.size, bool)
                cuts.append((np.concatenate([p, p]), np.concatenate([a, b]),
                             np.concatenate([one, one]), np.concatenate([one, ~one])))
        pb = np.flatnonzero(pick & ~switched)
        cuts.append((pb, 0.5 * (lo[pb] + hi[pb]), np.zeros(pb.size, bool), np.zeros(pb.size, bool)))
        cp, at, brk, drop = (np.concatenate(c) for c in zip(*cuts))
        if not cp.size:
            break
        new = _split_panels(g, lo, hi, brk_lo, brk_hi, cp, at, brk, drop)
        if not budget.take(15 * (new[0].size - new[-1])):
            if not switched.any():
                break
            # the switches' cuts only (their brackets are paid and integrated already)
            sp = np.flatnonzero(np.isin(cp, np.flatnonzero(switched)))
            cp, at, brk, drop = cp[sp], at[sp], brk[sp], drop[sp]
            new = _split_panels(g, lo, hi, brk_lo, brk_hi, cp, at, brk, drop)
            budget.left = 0
        keep = np.ones(n, bool)
        keep[cp] = False
        K, E = K[keep], E[keep]
        if keys:
            X, V, KK = X[keep], V[keep], KK[keep]
        g, lo, hi, brk_lo, brk_hi, n_old = new
    m = K.size
    return (np.bincount(g[:m], weights=K, minlength=n_groups) + gap_k,
            np.bincount(g[:m], weights=E, minlength=n_groups) + gap_e)


def piecewise_sphere_integral(f: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                              theta_breaks: np.ndarray, *, planes: np.ndarray | None = None,
                              quadrics: np.ndarray | None = None, rtol: float = 1e-4,
                              max_points: int = 400_000) -> tuple[float, float]:
    """int over S^2 of a function that is smooth between switches of a known key, with the
    switch curves unknown: f(d) (d (M, 3) unit) returns (values (M,), integer keys (M,)),
    the value smooth where the key is constant (continuous or not across a switch).

    Nested adaptive Gauss-Kronrod (docs/method.md section 8, :func:`_adaptive_lines`): along
    each meridian at longitude t, g(t) = int f cos p dp by 15-point Gauss-Kronrod panels
    (first: at most KINK_PANEL_P wide between the latitudes where the ``planes`` and
    ``quadrics`` cross the meridian, :func:`latitude_breaks`), every key switch seen between
    two nodes located and cut out (so each panel is smooth: spectral convergence), panels
    bisected while the meridian's error estimate exceeds INNER_RTOL rtol |g(t)|; then
    int g(t) dt the same way over longitude panels (first: at most KINK_PANEL_T wide between
    ``theta_breaks``, where f may jump), the meridians' errors weighted in, bisected while
    the summed error exceeds OUTER_RTOL rtol of the integral (g has weak singularities where
    a switch curve is tangent to a meridian). Bounded: about ``max_points`` evaluations of f
    (switch location included); a pass the budget cannot pay is not made. Returns (value,
    error estimate): the summed estimates of every panel and switch bracket of both
    directions, also when rtol was not reached.
    """
    tb, ends, planes, quadrics = _sphere_breaks(theta_breaks, planes, quadrics)
    budget = _Budget(max_points)

    def meridians(_, t):
        """(g(t), None, error of g(t)) at longitudes t (T,)."""
        half = np.full((t.size, 1), np.pi / 2)
        quarter = np.linspace(-np.pi / 2, np.pi / 2, int(np.ceil(np.pi / KINK_PANEL_P)) + 1)
        lat = np.clip(latitude_breaks(t, planes, quadrics), -np.pi / 2, np.pi / 2)
        edges = np.concatenate([-half, half, lat, np.broadcast_to(quarter[1:-1], (t.size, quarter.size - 2))],
                               axis=1)
        is_brk = np.concatenate([np.ones((t.size, 2 + lat.shape[1]), bool),
                                 np.zeros((t.size, quarter.size - 2), bool)], axis=1)
        order = np.argsort(edges, axis=1, kind="stable")
        edges = np.take_along_axis(edges, order, axis=1)
        is_brk = np.take_along_axis(is_brk, order, axis=1)
        lo, hi = edges[:, :-1], edges[:, 1:]
        wide = hi > lo
        g = np.broadcast_to(np.arange(t.size)[:, None], lo.shape)[wide]
        ct, st = np.cos(t), np.sin(t)

        def line(gi, p):
            cp = np.cos(p)
            vals, keys = f(np.column_stack([cp * ct[gi], cp * st[gi], np.sin(p)]))
            return vals * cp, np.asarray(keys), None

        v, e = _adaptive_lines(line, g, lo[wide], hi[wide], is_brk[:, :-1][wide],
                               is_brk[:, 1:][wide], t.size, rtol * INNER_RTOL, budget, keys=True)
        return v, None, e

    _, t_lo, t_hi = _panels(tb, ends, KINK_PANEL_T)
    first = np.isin(t_lo, tb)
    last = np.isin(t_hi, ends)
    v, e = _adaptive_lines(meridians, np.zeros(t_lo.size, np.int64), t_lo, t_hi, first, last, 1,
                           rtol * OUTER_RTOL, budget, keys=False)
    return float(v[0]), float(e[0])
