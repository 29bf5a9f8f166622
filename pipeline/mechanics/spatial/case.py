"""One spatial case: URDF arms, a 3-D object, and its acceleration set (docs/method.md,
spatial systems). The spatial counterpart of :class:`pipeline.mechanics.case.Case`.

``SpatialCase(spec)`` answers, for directions d (N, 6) in u = (ax, ay, az, alpha_x,
alpha_y, alpha_z), the first exit r(d) = sup{ s >= 0 : s' d in A for all s' in [0, s] }
(without bias terms the radial function, r(c d) = r(d) / c):

- optimal_force / optimal_wrench: A is convex and holds 0 when hold_torque <= 1, so r is
  the largest feasible s: the homogenised cone program of spatial/programs.py, all
  directions in one batched interior-point solve;
- min_squeeze: at u the distribution with the least total normal force (ties: the least
  torque norm). Without bias it is homogeneous in u, so r(d) = 1 / norm(d). With bias the
  exit along the ray is a root of g(s) = norm(s d) - 1 (g = inf where no distribution):
  g(0) = hold_torque - 1 <= 0, and the wrench first exit r_w (one active-set solve of the
  first-exit program, the policy's balance being the wrench) bounds it, because the norm
  of min_squeeze's distribution at u is at least the least norm of any distribution there,
  which is 1 at r_w d and above 1 (or no distribution) beyond: g(r_w) >= 0. Where g(r_w)
  <= 0, r = r_w; where the ray never leaves the wrench set (r_w = inf), the bracket comes
  from s = 1, 4, 16, ... until the point s d is outside A (at most EXPAND_STEPS steps,
  else r = inf). In the bracket [lo, hi] (g(lo) <= 0 < g(hi)), Illinois' regula falsi
  (the secant of the two ends, the value of an end kept twice in a row halved), a
  bisection where g(hi) is not finite or the bracket did not halve in two steps, until
  hi - lo <= EXIT_RTOL hi (at most ROOT_STEPS steps); r = lo, the last point inside. Every
  step is one batched solve for all open directions: about 9 norms per direction in all,
  against ~40 for bisection from the growing bracket. Each step's two programs of a ray
  start from that ray's last solutions (WARM_SQUEEZE; SpatialPrograms.squeeze_norm's
  ``warm``: Newton on their cone-state pattern, certified, else the interior point and its
  polish, then Clarabel). g is only piecewise smooth (and,
  with circular cones, the tie-broken norm is determined to ~1e-5 relative: the
  distributions within the tie tolerance form a thin slab), so this finds an exit in the
  bracket, the first one unless A is left and re-entered within it.

hold_torque is the policy's torque norm at u = 0 (0 without bias; inf when no
distribution holds the object); above 1 the case cannot hold its object and every radius,
the area and the volumes are 0. The area of the (ax, ay) section at az = alpha = 0 and the
volumes of the linear set (ax, ay, az at alpha = 0) and angular set (alpha at a = 0) are
those of the star-shaped sets {s d : 0 <= s < r(d)}: 1/2 int r^2 dt (mechanics/sets.py) and
1/3 int r^3 dOmega (:func:`sphere_levels`, a nested rule: each level reuses every radius of
the one before), with their error estimates.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pipeline.errors import InputError
from pipeline.mechanics.case import Boundary, Case
from pipeline.mechanics.deadline import check_deadline
from pipeline.mechanics.directions import check_directions
from pipeline.mechanics.sets import integrate_arcs
from pipeline.mechanics.spatial.programs import SpatialPrograms
from pipeline.mechanics.spatial.spec import SPATIAL_POLICIES, SpatialCaseSpec
from pipeline.mechanics.spatial.system import SpatialSystem
from pipeline.mechanics.spec import TORQUE_NORMS

#: area quadrature: relative tolerance and evaluation budget
AREA_RTOL, AREA_POINTS = 1e-7, 40_000
#: the area's relative tolerance for min_squeeze with bias, whose exit is determined to about
#: 1e-5 (module doc): at AREA_RTOL the quadrature spent its whole budget on that noise
SQUEEZE_AREA_RTOL = 1e-5
#: volume quadrature (sphere_levels): relative tolerance, the first level whose agreement
#: with the one before may end the refinement, evaluation budget
VOLUME_RTOL, VOLUME_MIN_LEVEL, VOLUME_POINTS = 1e-3, 2, 120_000
#: directions on the (ax, ay) circle for r_min / r_max
EXTREME_N = 720
#: min_squeeze with bias: bracket growth factor and steps (rays the wrench set never
#: leaves), root steps and the relative bracket width that ends them (1e-9: the exit is
#: determined to ~1e-5 only, module doc; 1e-11 took ~2 more steps per direction)
EXPAND_FACTOR, EXPAND_STEPS, ROOT_STEPS, EXIT_RTOL = 4.0, 40, 80, 1e-9
#: min_squeeze with bias: each step's two programs of a ray start from that ray's last
#: solutions (SpatialPrograms.squeeze_norm's warm; False: every program from cold)
WARM_SQUEEZE = True


@dataclass(frozen=True)
class SceneRobot:
    """One robot of a :class:`SpatialScene` (world axes, m).

    Attributes:
        joints: (k + 2, 3) the base origin, the k chain joints (base to tip) and the tip
            point last (= the contact point), from Pinocchio's forward kinematics.
        point: (3,) contact point.  normal: (3,) inward unit normal.  mu: friction.
        cone: "circular" or "pyramid:K".  edges: (K, 3) unit edge rays of the cone (24
            samples of a circular cone).
    """

    joints: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    mu: float
    cone: str
    edges: np.ndarray


@dataclass(frozen=True)
class SpatialScene:
    """What the report draws of a spatial case: ``robots`` (one :class:`SceneRobot` per
    robot, spec order) and ``centre`` (3,), the object's mass centre (the origin)."""

    robots: tuple[SceneRobot, ...]
    centre: np.ndarray


def _embed(d3: np.ndarray, *, angular: bool) -> np.ndarray:
    """(M, 6) directions from (M, 3): in the linear (a) or angular (alpha) half."""
    out = np.zeros((d3.shape[0], 6))
    if angular:
        out[:, 3:] = d3
    else:
        out[:, :3] = d3
    return out


def _clenshaw_curtis(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Clenshaw-Curtis rule of n (even) intervals for int_{-1}^{1} g(z) dz at z = cos(phi):
    (phi_j = j pi / n (n + 1,), w_j), w_j = (c_j / n) (1 - sum_{k=1}^{n/2} b_k cos(2 k phi_j)
    / (4 k^2 - 1)), c_j = 1 at the ends else 2, b_k = 1 for k = n/2 else 2. Exact for
    polynomials of degree n; the nodes of n are those of 2n with even j."""
    phi = np.pi * np.arange(n + 1) / n
    k = np.arange(1, n // 2 + 1)
    b = np.where(k == n // 2, 1.0, 2.0)
    w = 1.0 - (b / (4.0 * k ** 2 - 1.0)) @ np.cos(2.0 * np.outer(k, phi))
    c = np.full(n + 1, 2.0)
    c[0] = c[-1] = 1.0
    return phi, c * w / n


def _turn(axis, angle: float) -> np.ndarray:
    """The rotation matrix (3, 3) of ``angle`` rad about ``axis`` (Rodrigues' formula,
    R = I + sin(a) K + (1 - cos(a)) K^2, K the cross-product matrix of the unit axis)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


#: the fixed turn of the quadrature grid of :func:`sphere_levels` (1 rad about (1, 2, 3)):
#: the integral does not depend on it, but without it nodes lie on the coordinate planes and
#: axes (the poles, longitudes 0 and 90 deg), exactly where a flat set -- two contacts on the
#: x axis cannot spin the object about x, so the angular set lies in alpha_x = 0 -- has its
#: only positive radii, and such a set of volume 0 would get a positive one
GRID_TURN = _turn((1.0, 2.0, 3.0), 1.0)


def sphere_levels(f, *, base: int = 8, max_points: int = VOLUME_POINTS):
    """Estimates of int over S^2 of f(d) dOmega, one per level k = 0, 1, ...: the product of
    the periodic trapezoid rule in longitude (2 base 2^k nodes) and Clenshaw-Curtis in
    z = cos(polar angle) (base 2^k intervals; the two poles once each),

        I_k = sum_j sum_i (2 pi / n_t) w_j f(sin p_j cos t_i, sin p_j sin t_i, cos p_j).

    Both rules are nested under doubling, so level k + 1 evaluates f (unit directions
    (M, 3) -> (M,)) only at its new nodes: the total count is that of the last level,
    (2 base 2^k) (base 2^k - 1) + 2. Yields (level, evaluations so far, I_k) while the next
    level fits in ``max_points`` evaluations (level 0 always). The grid is turned by
    :data:`GRID_TURN` (f is evaluated at GRID_TURN d)."""
    vals = None
    for k in range(64):
        n, nt = base * 2 ** k, 2 * base * 2 ** k
        count = nt * (n - 1) + 2
        if k and count > max_points:
            return
        check_deadline()
        phi, w = _clenshaw_curtis(n)
        t = 2.0 * np.pi * np.arange(nt) / nt
        new = np.ones((n - 1, nt), bool)
        full = np.empty((n - 1, nt))
        if vals is not None:      # interior row r of level k - 1 is row 2 r + 1 here
            full[1::2, ::2] = vals[0]
            new[1::2, ::2] = False
        rows, cols = np.nonzero(new)
        p = phi[1:-1][rows]
        d = np.stack([np.sin(p) * np.cos(t[cols]), np.sin(p) * np.sin(t[cols]), np.cos(p)], axis=1)
        if vals is None:
            d = np.vstack([d, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
        fv = f(d @ GRID_TURN.T)
        full[rows, cols] = fv[:rows.size]
        poles = fv[rows.size:] if vals is None else vals[1]
        vals = (full, poles)
        yield k, count, float(2.0 * np.pi / nt * (w[1:-1] @ full.sum(axis=1))
                              + 2.0 * np.pi * (w[0] * poles[0] + w[-1] * poles[1]))


class SpatialCase:
    """A spatial case's acceleration set. See the module docstring."""

    def __init__(self, spec: SpatialCaseSpec):
        if spec.policy not in SPATIAL_POLICIES:
            raise InputError(f"policy {spec.policy!r} is not available for a spatial system; "
                             f"valid policies: {', '.join(SPATIAL_POLICIES)}")
        if spec.torque_norm not in TORQUE_NORMS:
            raise InputError(f"unknown torque_norm {spec.torque_norm!r}; valid norms: "
                             f"{', '.join(TORQUE_NORMS)}")
        self.spec = spec
        self.system = SpatialSystem(spec)
        self.programs = SpatialPrograms(self.system, spec.balance)
        self._biased = spec.has_bias
        self._squeeze = spec.policy == "min_squeeze"
        if not self._biased:
            self._hold = 0.0
            self._hold_forces = np.zeros(3 * spec.m)
        else:
            zero = np.zeros((1, 6))
            val, x = (self.programs.squeeze_norm(zero) if self._squeeze
                      else self.programs.norm_at(zero))
            self._hold = float(val[0])
            self._hold_forces = (self.programs.forces(zero, x, homogenised=False)[0]
                                 if np.isfinite(val[0]) else np.zeros(3 * spec.m))

    @property
    def hold_torque(self) -> float:
        """The policy's torque norm at u = 0 (0 without bias, inf when no admissible
        distribution holds the object)."""
        return self._hold

    @property
    def cannot_hold(self) -> bool:
        """Whether holding the object takes more than the torque budget (hold_torque > 1)."""
        return self._hold > 1.0

    # ----- per direction ---------------------------------------------------------------
    def _exit(self, U: np.ndarray, *, forces: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(r (N,), F (N, 3m)) along the rows of U: the first exit and the distribution at
        the exit point (the hold distribution where r = 0, zeros where r = inf); with
        ``forces`` False (radii only) F is the hold distribution where the first exit is
        one cone program per direction (not min_squeeze)."""
        n = U.shape[0]
        F = np.tile(self._hold_forces, (n, 1))
        if self.cannot_hold:
            return np.zeros(n), F
        pr = self.programs
        if not self._squeeze:
            t, x = pr.exit_t(U)
            with np.errstate(divide="ignore"):
                r = 1.0 / t
            if not forces:
                return r, F
            ok = np.isfinite(r) & (r > 0)
            F[ok] = pr.forces(U[ok], x[ok], homogenised=True)
            F[np.isinf(r)] = 0.0
            return r, F
        if not self._biased:
            val, x = pr.squeeze_norm(U)
            with np.errstate(divide="ignore"):
                r = 1.0 / val
            ok = np.isfinite(r) & (r > 0)
            F[ok] = pr.forces(U[ok] * r[ok, None], x[ok], homogenised=False) if ok.any() else F[ok]
            F[np.isinf(r)] = 0.0
            return r, F
        return self._squeeze_exit(U, F)

    def _squeeze_exit(self, U: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """min_squeeze with bias: the bracket [0, r_w] of the wrench exit (or bracketing
        where r_w = inf), then the safeguarded root step (module doc), all directions of U
        (N, 6) at once."""
        pr = self.programs
        n = U.shape[0]
        live = np.flatnonzero(np.any(U != 0, axis=1))
        r = np.full(n, np.inf)
        lo, hi = np.zeros(n), np.full(n, np.inf)
        glo, ghi = np.full(n, self._hold - 1.0), np.full(n, np.inf)
        xlo = np.zeros((n, pr.at_G.shape[1]))
        if not live.size:
            return r, F

        store = pr.warm_starts(n) if WARM_SQUEEZE else None

        def g(idx, s):              # the squeeze norm minus the budget at s U[idx]
            val, x = pr.squeeze_norm(U[idx] * s[:, None],
                                     warm=None if store is None else (store, idx))
            return val - 1.0, x

        def inside(idx, s, gs, x):  # the points s U[idx] with gs <= 0 are the new lo
            keep = gs <= 0.0
            k = idx[keep]
            lo[k], glo[k], xlo[k] = s[keep], gs[keep], x[keep]
            k = idx[~keep]
            hi[k], ghi[k] = s[~keep], gs[~keep]
            return keep

        # the wrench exit bounds this one: min_squeeze's norm at u is at least the least norm
        # of any distribution there, which is 1 at r_w and above 1 (or none) beyond it
        t, _ = pr.exit_t(U[live])
        with np.errstate(divide="ignore"):
            rw = 1.0 / t
        done = live[rw == 0.0]
        r[done] = 0.0
        have = np.isfinite(rw) & (rw > 0.0)
        fin, s = live[have], rw[have]
        if fin.size:
            hi[fin] = s                     # (where g(r_w) <= 0, lo = hi = r_w: r = r_w)
            inside(fin, s, *g(fin, s))
        # no wrench exit (the ray never leaves that set): s = 1, 4, 16, ... until outside
        open_ = live[np.isinf(rw)]
        s = np.ones(open_.size)
        for _ in range(EXPAND_STEPS):
            if not open_.size:
                break
            gs, x = g(open_, s)
            keep = inside(open_, s, gs, x)
            open_, s = open_[keep], s[keep] * EXPAND_FACTOR
        root = live[np.isfinite(hi[live])]
        # Illinois' regula falsi on g in [lo, hi] (g(lo) <= 0 < g(hi)), a bisection where
        # g(hi) is not finite or the bracket did not halve in two steps
        side = np.zeros(n, np.int8)          # +1: lo moved last, -1: hi moved last
        w2, w1 = np.full(n, np.inf), np.full(n, np.inf)
        for _ in range(ROOT_STEPS):
            w = hi[root] - lo[root]
            root = root[w > EXIT_RTOL * hi[root]]
            if not root.size:
                break
            a, b, ga, gb = lo[root], hi[root], glo[root], ghi[root]
            w = b - a
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                sec = a - ga * w / (gb - ga)
            slow = w > 0.5 * w2[root]
            sec = np.where(np.isfinite(sec) & ~slow, sec, a + 0.5 * w)
            pad = 0.25 * EXIT_RTOL * b
            sec = np.clip(sec, a + pad, b - pad)
            w2[root], w1[root] = w1[root], w
            gs, x = g(root, sec)
            keep = inside(root, sec, gs, x)
            # Illinois: the end kept twice in a row has its value halved
            again_lo = ~keep & (side[root] == -1)        # hi moved twice: halve g(lo)
            again_hi = keep & (side[root] == 1)          # lo moved twice: halve g(hi)
            glo[root[again_lo]] *= 0.5
            ghi[root[again_hi]] *= 0.5
            side[root] = np.where(keep, 1, -1)
        ends = live[np.isfinite(hi[live])]
        r[ends] = lo[ends]
        ok = np.flatnonzero(np.isfinite(r) & (r > 0))
        if ok.size:
            F[ok] = pr.forces(U[ok] * r[ok, None], xlo[ok], homogenised=False)
        F[np.isinf(r)] = 0.0
        return r, F

    def radius(self, directions) -> np.ndarray:
        """r(d) for directions (N, 6): (N,) radii (m/s^2 or rad/s^2 for unit d); 0 where no
        admissible distribution, inf where the ray never leaves the set. With bias the first
        exit along s d (in units of s for a d that is not unit). ValueError for rows that are
        not finite real numbers or a shape other than (N, 6) (check_directions)."""
        U, s = check_directions(directions, homogeneous=not self._biased, dim=6)
        return self._exit(U / s[:, None], forces=False)[0] / s

    def boundary(self, directions) -> Boundary:
        """Radii and the boundary details at each direction (N, 6): points r d, forces
        (N, 3m) and weighted torques (N, nw) at the boundary point (with the best
        null-space motion), internal = the total normal force sum_i n_i . f_i (N);
        region/klass/pusher "spatial"/"exact"/""."""
        U, s = check_directions(directions, homogeneous=not self._biased, dim=6)
        unit = U / s[:, None]
        r, F = self._exit(unit)
        P = unit * np.where(np.isfinite(r), r, 0.0)[:, None]
        W = self.system.torques(P, F, offset=True)
        n = U.shape[0]
        r = r / s
        return Boundary(U, r, U * np.where(np.isfinite(r), r, 0.0)[:, None],
                        np.full(n, "spatial", dtype=object), np.full(n, "exact", dtype=object),
                        np.full(n, "", dtype=object), F, W, F @ self.system.normal_rows)

    def pieces(self) -> list:
        """No regions or pieces for spatial cases: []."""
        return []

    # ----- sets ------------------------------------------------------------------------
    @staticmethod
    def _planar(t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.size, 6))
        out[:, 0], out[:, 1] = np.cos(t), np.sin(t)
        return out

    @cached_property
    def _section(self) -> dict:
        """The (ax, ay) section at az = alpha = 0: area 1/2 int r^2 dt (adaptive
        Gauss-Legendre, rtol AREA_RTOL (SQUEEZE_AREA_RTOL for min_squeeze with bias),
        budget AREA_POINTS) and r_min / r_max over EXTREME_N directions."""
        nodes_r = self.radius(self._planar(2 * np.pi * np.arange(EXTREME_N) / EXTREME_N))
        if self.cannot_hold:
            return dict(area=0.0, area_error=0.0, r_min=0.0, r_max=0.0)
        f = lambda t: 0.5 * self.radius(self._planar(t)) ** 2
        rtol = SQUEEZE_AREA_RTOL if self._squeeze and self._biased else AREA_RTOL
        area, err = integrate_arcs(f, np.array([0.0]), np.array([2 * np.pi]), rtol=rtol,
                                   max_points=AREA_POINTS)
        return dict(area=float(area.sum()), area_error=float(err),
                    r_min=float(nodes_r.min()), r_max=float(nodes_r.max()))

    def _volume(self, *, angular: bool) -> tuple[float, float]:
        """(1/3 int r^3 dOmega, |I_k - I_(k-1)|) at the first level k >= VOLUME_MIN_LEVEL
        of :func:`sphere_levels` where two levels agree to VOLUME_RTOL (relative), else at
        the last level within VOLUME_POINTS radii."""
        if self.cannot_hold:
            return 0.0, 0.0
        f = lambda d: self.radius(_embed(d, angular=angular)) ** 3 / 3.0
        prev = val = err = None
        for k, _, val in sphere_levels(f, max_points=VOLUME_POINTS):
            if prev is not None:
                err = abs(val - prev)
                if k >= VOLUME_MIN_LEVEL and (err <= VOLUME_RTOL * abs(val) or val == prev):
                    break
            prev = val
        return val, (float("inf") if err is None else float(err))

    @cached_property
    def _volume_linear(self) -> tuple[float, float]:
        return self._volume(angular=False)

    @cached_property
    def _volume_angular(self) -> tuple[float, float]:
        return self._volume(angular=True)

    def area(self) -> float:
        """Area of the (ax, ay) section at az = alpha = 0, m^2/s^4."""
        return self._section["area"]

    def volume_linear(self) -> float:
        """Volume of the linear set (ax, ay, az) at alpha = 0, m^3/s^6: refined until two
        levels of :func:`sphere_levels` agree to VOLUME_RTOL (from level VOLUME_MIN_LEVEL,
        ~2000 radii) or the budget VOLUME_POINTS is spent; the error estimate (their
        difference) is ``summary()['volume_linear_error']``."""
        return self._volume_linear[0]

    def volume_angular(self) -> float:
        """Volume of the angular set (alpha_x, alpha_y, alpha_z) at a = 0, rad^3/s^6 (as
        :meth:`volume_linear`)."""
        return self._volume_angular[0]

    @property
    def alpha_max(self) -> float:
        """Radius along +alpha_z, rad/s^2."""
        return float(self.radius([[0, 0, 0, 0, 0, 1.0]])[0])

    @property
    def alpha_min(self) -> float:
        """Radius along -alpha_z (a positive number)."""
        return float(self.radius([[0, 0, 0, 0, 0, -1.0]])[0])

    def summary(self, *, volume: bool = True) -> dict:
        """Scalar results with the keys of the planar summary (volume, volume_error None;
        r_min / r_max over the (ax, ay) section; alpha_max / alpha_min along +-alpha_z) plus
        volume_linear, volume_linear_error, volume_angular, volume_angular_error (None
        unless ``volume``)."""
        s = self._section
        vl, vle = self._volume_linear if volume else (None, None)
        va, vae = self._volume_angular if volume else (None, None)
        return dict(area=s["area"], area_error=s["area_error"], volume=None, volume_error=None,
                    alpha_max=self.alpha_max, alpha_min=self.alpha_min, r_min=s["r_min"],
                    r_max=s["r_max"], hold_torque=self.hold_torque,
                    volume_linear=vl, volume_linear_error=vle,
                    volume_angular=va, volume_angular_error=vae)

    # ----- report ----------------------------------------------------------------------
    def scene(self) -> SpatialScene:
        """The arms (chain joints from Pinocchio's forward kinematics), contacts, cones and
        the object's mass centre, world axes (see :class:`SpatialScene`)."""
        robots = []
        for arm, c in zip(self.system.arms, self.system.contacts):
            k = 24 if c.cone == "circular" else c.k
            robots.append(SceneRobot(
                joints=np.vstack([arm.arm.base, arm.joints]), point=c.point.copy(),
                normal=c.normal.copy(), mu=c.mu,
                cone="circular" if c.cone == "circular" else f"pyramid:{c.k}", edges=c.edges(k)))
        return SpatialScene(robots=tuple(robots), centre=np.zeros(3))

    def __repr__(self) -> str:
        """System, policy, options and the results computed so far (never computes any)."""
        s = self.spec
        mu = ", ".join(f"{r.mu:g}" for r in s.robots)
        arms = ", ".join(f"{r.urdf}:{r.tip}" for r in s.robots)
        parts = [f"{s.name!r}", "space=spatial", f"policy={s.policy}",
                 f"torque_norm={s.torque_norm}", f"balance={s.balance}", f"robots=[{arms}]",
                 f"mu=({mu})", f"hold_torque={self._hold:.4g}"]
        done = self.__dict__
        if "_section" in done:
            sec = done["_section"]
            parts += [f"area={sec['area']:.6g} m^2/s^4",
                      f"r=[{sec['r_min']:.4g}, {sec['r_max']:.4g}] m/s^2"]
        if "_volume_linear" in done:
            parts.append(f"volume_linear={done['_volume_linear'][0]:.6g} m^3/s^6")
        if "_volume_angular" in done:
            parts.append(f"volume_angular={done['_volume_angular'][0]:.6g} rad^3/s^6")
        return f"SpatialCase({', '.join(parts)})"


def build_case(spec) -> SpatialCase | Case:
    """The case object of a spec: SpatialCase for a SpatialCaseSpec, else the planar Case."""
    if isinstance(spec, SpatialCaseSpec):
        return SpatialCase(spec)
    return Case(spec)
