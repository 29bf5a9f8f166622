"""One case: a system plus a policy, and its acceleration set (the core's public object).

``Case(spec)`` builds the system and answers, for any batch of directions d (N, 3) in
(ax, ay, alpha), the radial function r(d) = sup{ s >= 0 : s d in A } (so r is positively
homogeneous of degree -1; for unit d it is the distance to the boundary in m/s^2 / rad/s^2
units), the boundary details, the pieces and region arcs of the alpha = 0 section with their
areas, the section's area, the 3-D volume and the radii along +-alpha.

Without bias terms every policy's norm at s d is s times its norm at d, so r(d) = 1 / norm(d)
(:meth:`Case.radius`). With gravity or motion (docs/method.md section 10) r(d)
is the first exit sup{s >= 0 : s' d in A for all s' in [0, s]}, not homogeneous; for the
linear-map policies it is computed in closed form along each ray (first_exit.py). Then the
hold torque (the policy's torque norm at u = 0) may exceed 1: the case cannot hold its
object, every radius is 0 and so are the area and the volume. The area is that of the
star-shaped set {s d : 0 <= s < r(d)} (the same adaptive quadrature), the volume comes from
the general tensor quadrature on the sphere (sets.sphere_integral; the piecewise-ellipsoid
closed form needs r homogeneous), and the boundary's forces, torques and region are those
at the exit point r d, region by the object force Q = m0 (r d_xy - g).
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, fields, replace
from functools import cached_property, lru_cache

import numpy as np

from pipeline.errors import InputError
from pipeline.mechanics import exact, first_exit, selection
from pipeline.mechanics import policies as pol
from pipeline.mechanics.deadline import check_deadline
from pipeline.mechanics.directions import check_directions
from pipeline.mechanics.regions import (
    RegionArc,
    direction_flags,
    region_arcs,
    region_boundaries_deg,
    region_labels,
)
from pipeline.mechanics.sets import (
    ellipsoid_volume_by_meridians,
    integrate_arcs,
    locate_switches,
    piecewise_sphere_integral,
    sphere_integral,
)
from pipeline.mechanics.spec import PAPER_POLICIES, CaseSpec
from pipeline.mechanics.system import System

AREA_RTOL = 1e-12
VOLUME_RTOL = 1e-4
VOLUME_RTOL_MERIDIAN = 1e-7
SWITCH_GRID = 2880
MAX_KINK_PLANES = 96
CHUNK = 8192
#: evaluations of r allowed for one volume (fast policies / iterative exact solvers)
VOLUME_BUDGET = 4_000_000
VOLUME_BUDGET_SLOW = 400_000
#: refinement levels of the tensor volume quadrature (each has 4x the points): the budget,
#: not the level, is what ends a slowly converging volume
VOLUME_MAX_LEVEL = 8


#: the CaseSpec fields that ``System(spec)`` does not read (it reads the robots, the object
#: and the bias terms): specs that differ only in these have equal systems
SYSTEM_FREE_FIELDS = ("policy", "torque_norm", "class_b_pusher", "class_b_squeeze")
#: systems kept by :func:`shared_system` (per process)
SHARED_SYSTEMS = 16


def system_key(spec: CaseSpec) -> CaseSpec:
    """``spec`` with :data:`SYSTEM_FREE_FIELDS` at their defaults: specs with equal keys
    have equal systems."""
    defaults = {f.name: f.default for f in fields(CaseSpec) if f.name in SYSTEM_FREE_FIELDS}
    return replace(spec, **defaults)


@lru_cache(maxsize=SHARED_SYSTEMS)
def _system_template(key: CaseSpec) -> System:
    return System(key)


def shared_system(spec: CaseSpec) -> System:
    """``System(spec)``, built once per :func:`system_key` (e.g. for the policies and torque
    norms a sweep evaluates at one posture; the last :data:`SHARED_SYSTEMS` keys are kept):
    a shallow copy of that key's system with ``spec`` as its spec. The copies share the
    arrays (arms, torque maps), which nothing modifies after construction; each computes
    its own cached properties. Raises what ``System(spec)`` raises (nothing is kept then)."""
    system = copy.copy(_system_template(system_key(spec)))
    system.spec = spec
    return system


@lru_cache(maxsize=SHARED_SYSTEMS)
def _circle_nodes(b0: float, n: int) -> np.ndarray:
    """(n, 3) directions (cos t, sin t, 0) of the alpha = 0 circle at the n angles
    t = linspace(b0, b0 + 2 pi, n, endpoint=False) (rad), read only: computed once per
    first region boundary b0 (cases of equal contacts share it)."""
    nodes = Case._planar(np.linspace(b0, b0 + 2 * np.pi, n, endpoint=False))
    nodes.setflags(write=False)
    return nodes


@dataclass(frozen=True)
class Boundary:
    """Boundary points of N directions. Arrays: directions (N, 3) as given, radius (N,),
    point (N, 3) = radius * direction, region (N,) str, klass (N,) str ("none" where no
    admissible distribution), pusher (N,) str, forces (N, 2m) N, torques (N, nw) weighted
    (dimensionless), internal (N,) N. Forces and torques are those at the boundary point."""

    directions: np.ndarray
    radius: np.ndarray
    point: np.ndarray
    region: np.ndarray
    klass: np.ndarray
    pusher: np.ndarray
    forces: np.ndarray
    torques: np.ndarray
    internal: np.ndarray


@dataclass(frozen=True)
class Piece:
    """A maximal arc of the alpha = 0 section with one region and one realised force map.

    theta in deg (start in [0, 360), end > start); area in m^2/s^4 of the set inside the
    arc; ellipse_area (alpha = 0 section of the piece map's full ellipsoid) and
    ellipsoid_volume only for linear-map policies under the l2 norm, else None.
    """

    piece: int
    region: str
    theta_start_deg: float
    theta_end_deg: float
    klass: str
    pusher: str
    area: float
    ellipse_area: float | None
    ellipsoid_volume: float | None


class Case:
    """A case's acceleration set. See the module docstring."""

    def __init__(self, spec: CaseSpec, *, system: System | None = None):
        """``system``: ``System(spec)`` built already (e.g. :func:`shared_system`), else
        built here; InputError if its spec is not ``spec``."""
        if system is not None and system.spec != spec:
            raise InputError("Case(spec, system=...): the system was built for another spec "
                             "(use System(spec) or shared_system(spec))")
        self.spec = spec
        self.system = System(spec) if system is None else system
        self._linear = exact.uses_linear_maps(self.system)
        self._biased = spec.has_bias
        self._stages = pol.policy_stages(self.system) if self._linear else None
        self._compiled = selection.compile_stages(self.system, self._stages) if self._linear else None
        self._solver = None if self._linear else exact.make_solver(self.system)
        # with bias: linear-map policies take the closed-form first exit of first_exit.py,
        # the exact solvers (linf, l2_per_robot) their own first_exit and hold_torque
        self._rays = (first_exit.compile_ray_stages(self.system, self._stages)
                      if self._biased and self._linear else None)
        # at u = 0 without bias F = 0 is admissible and every torque is 0
        if not self._biased:
            self._hold = 0.0
        elif self._linear:
            self._hold = first_exit.hold(self.system, self._rays)[0]
        else:
            self._hold = float(self._solver.hold_torque)
        # paper policies: a piece is an arc of one linear force map (one ellipsoid part);
        # exact sets: a piece is a region arc (no single ellipsoid exists)
        self._map_pieces = spec.policy in PAPER_POLICIES

    @property
    def hold_torque(self) -> float:
        """The policy's torque norm at u = 0 (dimensionless; 0 without bias, inf when no
        admissible distribution holds the object)."""
        return self._hold

    @property
    def cannot_hold(self) -> bool:
        """Whether holding the object takes more than the torque budget (hold_torque > 1)."""
        return self._hold > 1.0

    # ----- per direction ---------------------------------------------------------------
    def _exit(self, U: np.ndarray, *, with_index: bool = True):
        """Biased cases: (first-exit radius (N,), global map index at the exit (N,), -1:
        none; None unless ``with_index``)."""
        check_deadline()                                # the sweep's case budget
        if self.cannot_hold:
            return np.zeros(U.shape[0]), np.full(U.shape[0], -1)
        if not self._linear:
            r, sel = self._solver_exit(U, details=False)
            return r, sel.index
        return first_exit.first_exit(self.system, self._rays, U, with_index=with_index)

    def _exit_selection(self, U: np.ndarray, *, details: bool) -> selection.Selection:
        """Biased cases: the Selection at the exit points r d: norm = 1 / r, forces and
        torques at the point itself (not per unit direction); piece keys combine the map
        and the region flags of Q there, so both changes are pieces."""
        if not self._linear:
            return self._exact_exit_selection(U, details=details)
        r, index = self._exit(U)
        maps = [mp for st in self._stages for mp in st.maps]
        scale = np.where(np.isfinite(r), r, 0.0)
        P = U * scale[:, None]
        Q = self.system.object_force(P) + self.system.balance_offset("force")
        Q = np.where(np.isfinite(r)[:, None], Q, self.system.object_force(U))
        cones, pushes = direction_flags(self.system.contacts, Q)
        bits = 1 << np.arange(2 * self.system.m)
        code = np.concatenate([cones, pushes], axis=1).astype(np.int64) @ bits
        piece = np.where(index >= 0, index * (1 << (2 * self.system.m)) + code, -1)
        forces = torques = None
        if details:
            phis = np.array([mp.phi for mp in maps])
            f0s = np.array([mp.offset for mp in maps])
            forces = np.zeros((U.shape[0], 2 * self.system.m))
            has = index >= 0
            forces[has] = np.einsum("nfj,nj->nf", phis[index[has]], P[has]) + f0s[index[has]]
            torques = self.system.torques(P, forces, offset=True)
        with np.errstate(divide="ignore"):
            norm = 1.0 / r
        return selection.Selection(index=index, piece=piece, forces=forces, torques=torques,
                                   norm=norm, maps=maps)

    def _solver_exit(self, U: np.ndarray, *, details: bool):
        """The exact solver's first exit in chunks of CHUNK directions (bounded memory)."""
        parts = [self._solver.first_exit(U[k:k + CHUNK], details=details)
                 for k in range(0, U.shape[0], CHUNK)] or [self._solver.first_exit(U, details=details)]
        if len(parts) == 1:
            return parts[0]
        cat = lambda name: (None if getattr(parts[0][1], name) is None
                            else np.concatenate([getattr(p[1], name) for p in parts]))
        sel = selection.Selection(index=cat("index"), piece=cat("piece"), forces=cat("forces"),
                                  torques=cat("torques"), norm=cat("norm"), maps=parts[0][1].maps)
        return np.concatenate([p[0] for p in parts]), sel

    def _exact_exit_selection(self, U: np.ndarray, *, details: bool) -> selection.Selection:
        """Biased exact sets: the solver's Selection at the exit points r d (forces and
        torques there), with norm = 1 / r as for the linear-map policies."""
        n = U.shape[0]
        if self.cannot_hold:
            maps = self._solver(U[:1], details=False).maps
            return selection.Selection(
                index=np.full(n, -1), piece=np.full(n, -1),
                forces=np.zeros((n, 2 * self.system.m)) if details else None,
                torques=np.zeros((n, self.system.T.shape[0])) if details else None,
                norm=np.full(n, np.inf), maps=maps)
        r, sel = self._solver_exit(U, details=details)
        with np.errstate(divide="ignore"):
            norm = 1.0 / r
        return selection.Selection(index=sel.index, piece=sel.piece, forces=sel.forces,
                                   torques=sel.torques, norm=norm, maps=sel.maps)

    def _select(self, U: np.ndarray, *, details: bool = True,
                with_index: bool = True) -> selection.Selection:
        """The policy at directions U (N, 3); index and piece may be None unless ``with_index``."""
        check_deadline()                                # the sweep's case budget
        U = np.atleast_2d(np.asarray(U, float))
        if U.ndim != 2 or U.shape[1] != 3:
            raise ValueError(f"directions must have shape (N, 3), got {U.shape}")
        if self._biased:
            return self._exit_selection(U, details=details)
        if self._linear:                                # blocked inside select
            return selection.select(self.system, self._compiled, U, details=details,
                                    with_index=with_index)
        order = self._solver.direction_order(U)
        if order is None:
            return self._select_chunks(U, details=details)
        sel = self._select_chunks(np.take(U, order, axis=0), details=details)  # its order
        inv = np.empty_like(order)
        inv[order] = np.arange(order.size)
        back = lambda x: None if x is None else x[inv]
        return selection.Selection(index=back(sel.index), piece=back(sel.piece),
                                   forces=back(sel.forces), torques=back(sel.torques),
                                   norm=back(sel.norm), maps=sel.maps)

    def _select_chunks(self, U: np.ndarray, *, details: bool) -> selection.Selection:
        """The exact solver at directions U (N, 3), CHUNK at a time (bounds the memory of one
        evaluation)."""
        if U.shape[0] <= CHUNK:
            return self._solver(U, details=details)
        parts = []
        for k in range(0, U.shape[0], CHUNK):
            check_deadline()
            parts.append(self._solver(U[k:k + CHUNK], details=details))
        cat = lambda name: (None if getattr(parts[0], name) is None
                            else np.concatenate([getattr(p, name) for p in parts]))
        return selection.Selection(index=cat("index"), piece=cat("piece"), forces=cat("forces"),
                                   torques=cat("torques"), norm=cat("norm"), maps=parts[0].maps)

    def radius(self, directions) -> np.ndarray:
        """r(d) for directions (N, 3): (N,) radii; 0 where no admissible distribution.
        With bias the first exit along s d (in units of s for a d that is not unit).
        ValueError for rows that are not finite real numbers (check_directions)."""
        U, s = check_directions(directions, homogeneous=not self._biased)
        if self._biased:                            # s = 1: r is not homogeneous
            return self._exit(U, with_index=False)[0]
        scaled = bool((s != 1.0).any())             # else U / s and r / s are U and r exactly
        sel = self._select(U / s[:, None] if scaled else U, details=False, with_index=False)
        with np.errstate(divide="ignore"):
            r = 1.0 / sel.norm                      # norm inf (inadmissible) -> radius 0
        return r / s if scaled else r

    def _unit_radius(self, U: np.ndarray) -> np.ndarray:
        """:meth:`radius` at directions U (N, 3) the case made itself: finite, unit length
        (so check_directions would return them unchanged with s = 1, and dividing by s is
        exact), hence the same numbers without the check and the scaling."""
        if self._biased:
            return self._exit(U, with_index=False)[0]
        sel = self._select(U, details=False, with_index=False)
        with np.errstate(divide="ignore"):
            return 1.0 / sel.norm

    def boundary(self, directions) -> Boundary:
        """Radii and the boundary details at each direction (see :class:`Boundary`)."""
        U, s = check_directions(directions, homogeneous=not self.spec.has_bias)
        unit = U / s[:, None]
        sel = self._select(unit)
        ok = np.isfinite(sel.norm)
        with np.errstate(divide="ignore"):
            r = np.where(ok, 1.0 / sel.norm, 0.0)
        scale = np.where(np.isfinite(r), r, 0.0)
        region, klass, pusher = self._labels(unit, sel)
        if self._biased:                    # forces and torques are those at the point already
            forces, torques = sel.forces, sel.torques
        else:
            forces, torques = sel.forces * scale[:, None], sel.torques * scale[:, None]
        r = r / s
        return Boundary(U, r, U * r[:, None], region, klass, pusher, forces, torques,
                        self.system.internal(forces, self.spec.balance))

    def _labels(self, U: np.ndarray, sel: selection.Selection) -> tuple[np.ndarray, ...]:
        """Region, class and pusher (object arrays (N,)) of directions U and their selection;
        class "none" and pusher "" where no distribution is admissible. With bias the region
        is that of Q = m0 (r d_xy - g) at the exit point (of d_xy where r is inf)."""
        klass = np.array([m.klass for m in sel.maps] + ["none"], dtype=object)
        pusher = np.array([m.pusher for m in sel.maps] + [""], dtype=object)
        Q = self.system.object_force(U)
        if self._biased:
            with np.errstate(divide="ignore"):
                r = 1.0 / sel.norm
            fin = np.isfinite(r)
            Q = np.where(fin[:, None], self.system.object_force(U * np.where(fin, r, 0.0)[:, None])
                         + self.system.balance_offset("force"), Q)
        region = region_labels(self.system.contacts, Q)
        return region, klass[sel.index], pusher[sel.index]      # index -1: the appended entry

    def piece_key(self, directions) -> np.ndarray:
        """Integer key of the smooth piece of r at each direction (-1: none): the realised
        force map for linear-map policies, the solver's active-set code for exact sets; a
        pure function of the direction (only equality between keys has a meaning)."""
        if self._linear and not self._biased:           # the map index, without the norms
            check_deadline()
            U = np.atleast_2d(np.asarray(directions, float))
            if U.ndim != 2 or U.shape[1] != 3:
                raise ValueError(f"directions must have shape (N, 3), got {U.shape}")
            return selection.select_index(self.system, self._compiled, U)
        return self._select(directions, details=False).piece

    # ----- alpha = 0 section -----------------------------------------------------------
    def regions(self) -> list[RegionArc]:
        """Region arcs of force direction (docs/method.md section 6)."""
        return region_arcs(self.system.contacts)

    @staticmethod
    def _planar(t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])

    @cached_property
    def _breaks(self) -> tuple[float, np.ndarray]:
        """(b0, breaks): the alpha = 0 circle's first region boundary b0 and every angle in
        [b0, b0 + 2 pi] (both ends included, rad, sorted) where the region, the feasibility or
        the piece key changes: the section's sub-arcs, and the volume's meridian breaks."""
        fixed = np.deg2rad(region_boundaries_deg(self.system.contacts))
        b0 = fixed[0]
        fixed = np.unique(np.concatenate([fixed, self._feasibility_edges(b0), [b0 + 2 * np.pi]]))
        grid = b0 + np.linspace(0, 2 * np.pi, SWITCH_GRID, endpoint=False)
        pts = np.unique(np.concatenate([fixed, grid]))
        mids = 0.5 * (pts[:-1] + pts[1:])
        keyf = lambda t: self.piece_key(self._planar(t))
        keys = keyf(mids)
        change = np.flatnonzero(keys[:-1] != keys[1:])
        is_fixed = np.isin(pts[1:-1][change], fixed)
        change = change[~is_fixed]
        switches = locate_switches(keyf, mids[change], mids[change + 1]) if change.size else np.zeros(0)
        return float(b0), np.unique(np.concatenate([fixed, switches]))

    @cached_property
    def _section(self):
        b0, breaks = self._breaks
        lo, hi = breaks[:-1], breaks[1:]
        mid = 0.5 * (lo + hi)
        mid_u = self._planar(mid)
        sel = self._select(mid_u, details=False)
        regions, klasses, pushers = self._labels(mid_u, sel)
        f = lambda t: 0.5 * self._unit_radius(self._planar(t)) ** 2
        sub_area, err = integrate_arcs(f, lo, hi, rtol=AREA_RTOL)
        # merge sub-arcs into pieces: same region and (for linear-map policies) same map
        pieces: list[dict] = []
        for a, b, reg, k, kl, pu, ar in zip(lo, hi, regions, sel.index, klasses, pushers, sub_area):
            pk = (reg, int(k)) if self._map_pieces else (reg,)
            if pieces and pieces[-1]["key"] == pk:
                pieces[-1]["end"] = b
                pieces[-1]["area"] += ar
            else:
                pieces.append(dict(key=pk, start=a, end=b, region=reg, klass=kl, pusher=pu,
                                   area=ar, map=int(k)))
        out = []
        for n, p in enumerate(pieces):
            ell_a = ell_v = None
            if (self._map_pieces and self.spec.torque_norm == "l2" and p["map"] >= 0
                    and not self._biased):
                ell_a, ell_v = self._ellipse_of(p["map"])
            s = float(np.mod(np.rad2deg(p["start"]), 360.0))
            out.append(Piece(n, str(p["region"]), s, s + float(np.rad2deg(p["end"] - p["start"])),
                             str(p["klass"]),
                             str(p["pusher"]), float(p["area"]), ell_a, ell_v))
        nodes_r = self._unit_radius(_circle_nodes(b0, 4 * SWITCH_GRID))
        return dict(pieces=out, area=float(np.sum(sub_area)), area_error=err, breaks=breaks,
                    r_min=float(np.min(nodes_r)), r_max=float(np.max(nodes_r)))

    def _feasibility_edges(self, b0: float) -> np.ndarray:
        """Angles in [b0, b0 + 2 pi) where the alpha = 0 circle crosses a facet f . u = 0 of
        the exact solvers' feasible cone (rad): there r jumps to 0, so they are breaks
        known in closed form, theta = atan2(-f_x, f_y) and that + pi."""
        feas = None if self._linear else (self._solver.jump_planes() if self._biased
                                          else self._solver.feas)
        if feas is None or feas.size == 0:
            return np.zeros(0)
        f = feas[np.linalg.norm(feas[:, :2], axis=1) > 1e-12]
        th = np.arctan2(-f[:, 0], f[:, 1])
        return b0 + np.mod(np.concatenate([th, th + np.pi]) - b0, 2 * np.pi)

    def _ellipse_of(self, index: int) -> tuple[float | None, float | None]:
        """alpha = 0 ellipse area pi / sqrt(det Q_2) and ellipsoid volume
        (4 pi / 3) / sqrt(det Q) of the map's full ellipsoid {u : u^T Q u <= 1}, Q = W^T W."""
        mp = [m for st in self._stages for m in st.maps][index]
        W = self.system.torque_map_l2(mp.phi)
        Q = W.T @ W
        d2, d3 = np.linalg.det(Q[:2, :2]), np.linalg.det(Q)
        area = float(np.pi / np.sqrt(d2)) if d2 > 1e-300 else None
        vol = float(4 * np.pi / 3 / np.sqrt(d3)) if d3 > 1e-300 else None
        return area, vol

    def pieces(self) -> list[Piece]:
        """Pieces of the alpha = 0 section in increasing angle (see :class:`Piece`)."""
        return self._section["pieces"]

    def area(self) -> float:
        """Area of the alpha = 0 section, m^2/s^4 (relative error <= 1e-12 estimated)."""
        return self._section["area"]

    @cached_property
    def _volume(self) -> tuple[float, float]:
        if self._biased:
            # r is not homogeneous: no ellipsoid closed form, no switch planes through 0
            if self.cannot_hold:
                return 0.0, 0.0
            closed = None if self._linear else self._solver.exact_volume()   # linf: a polytope
            if closed is not None:
                return closed, 0.0
            return sphere_integral(lambda d: self.radius(d) ** 3 / 3.0, self._breaks[1],
                                   rtol=VOLUME_RTOL, max_level=VOLUME_MAX_LEVEL,
                                   max_points=VOLUME_BUDGET)
        if self._linear and self.spec.torque_norm == "l2":
            # piecewise ellipsoidal: closed form in latitude between the switch surfaces
            quad = np.vstack([cs.quad for cs in self._compiled])
            return ellipsoid_volume_by_meridians(
                self.piece_key, quad, self._breaks[1], planes=self._jump_planes(),
                quadrics=self._kink_quadrics(), rtol=VOLUME_RTOL_MERIDIAN)
        if self._linear and self.spec.torque_norm == "linf":
            # r = 1 / max_v |lin_v . u| of the chosen map: a polytope's piece, the max walked
            # in closed form along each meridian (its kinks are no breaks)
            lin = np.concatenate([cs.lin for cs in self._compiled], axis=0)
            planes, conditions = self._conditional_planes(linf_ties=True)
            return ellipsoid_volume_by_meridians(
                self.piece_key, None, self._breaks[1], planes=planes,
                quadrics=np.zeros((0, 3, 3)), rtol=VOLUME_RTOL, lin=lin,
                plane_conditions=conditions)
        if self._linear and self.spec.torque_norm == "l2_per_robot":
            # r = 1 / max_i ||W_i u|| of the chosen map: between the per-robot tie cones
            # (kink quadrics) one robot's ellipsoid, form g m + i of map g, robot i
            quad_robot = np.concatenate([cs.quad_robot for cs in self._compiled], axis=1)
            m = quad_robot.shape[0]

            def choose(d: np.ndarray) -> np.ndarray:
                k = self.piece_key(d)
                mono = selection.monomials(np.ascontiguousarray(d.T))          # (6, N)
                forms = np.einsum("ink,kn->ni", quad_robot[:, np.maximum(k, 0)], mono)
                return np.where(k >= 0, k * m + np.argmax(forms, axis=1), -1)

            planes, conditions = self._conditional_planes()
            quadrics, quadric_conditions = self._conditional_quadrics()
            return ellipsoid_volume_by_meridians(
                choose, quad_robot.transpose(1, 0, 2).reshape(-1, 6), self._breaks[1],
                planes=planes, quadrics=quadrics, rtol=VOLUME_RTOL, plane_conditions=conditions,
                quadric_conditions=quadric_conditions)
        if not self._linear:
            closed = self._solver.exact_volume()        # e.g. linf: a polytope
            if closed is not None:
                return closed, 0.0
            pieces = self._solver.ellipsoid_pieces()
            if pieces is not None:
                # closed form in latitude on the ellipsoidal pieces, Gauss-Legendre elsewhere
                quad, choice = pieces
                return ellipsoid_volume_by_meridians(
                    lambda d: choice(d, self.piece_key(d)), quad, self._breaks[1],
                    planes=self._jump_planes(), quadrics=self._kink_quadrics(),
                    rtol=VOLUME_RTOL, cubed_radius=lambda d: self._unit_radius(d) ** 3,
                    max_points=VOLUME_BUDGET_SLOW)
            # piecewise smooth between switches of the solver's active set, the switch
            # curves unknown: nested adaptive Gauss-Kronrod, each switch located from the
            # piece keys the solver returns with the radii (one call for both)
            # meridian breaks: only where r may jump (the feasible cone's facets through
            # the alpha axis); the section's key switches are no singularity of the
            # meridians' integrals, which the longitude quadrature refines where it needs
            b0 = self._breaks[0]
            return piecewise_sphere_integral(self._cubed_radius_and_key,
                                             np.append(self._feasibility_edges(b0), b0),
                                             planes=self._jump_planes(),
                                             quadrics=self._kink_quadrics(), rtol=VOLUME_RTOL,
                                             max_points=VOLUME_BUDGET_SLOW)
        return sphere_integral(lambda d: self.radius(d) ** 3 / 3.0, self._breaks[1],
                               planes=self._jump_planes(), quadrics=self._kink_quadrics(),
                               rtol=VOLUME_RTOL, max_level=VOLUME_MAX_LEVEL,
                               max_points=VOLUME_BUDGET)

    def _cubed_radius_and_key(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """r(d)^3 / 3 and the piece key at unit directions U (N, 3) the case made itself
        (:meth:`_unit_radius`, :meth:`piece_key`), from one evaluation of the policy."""
        sel = self._select(U, details=False)
        with np.errstate(divide="ignore"):
            r = 1.0 / sel.norm
        return r ** 3 / 3.0, sel.piece

    def _kink_quadrics(self) -> np.ndarray:
        """Quadric cones d^T D d = 0 where r kinks, for linear-map policies: ties between
        the robots' norms of one map (l2_per_robot) and between the maps of a paper-policy
        stage (l2 norms); for the exact solvers those they know in closed form
        (ExactSolver.kink_quadrics). Shape (Q, 3, 3)."""
        if not self._linear:
            return self._solver.kink_quadrics()
        return self._conditional_quadrics()[0]

    def _conditional_quadrics(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear-map policies: the kink cones of :meth:`_kink_quadrics` (Q, 3, 3) and, for
        each, condition rows G (Q, q, 3) as in :meth:`_conditional_planes`: a tie between
        the robots of map a only matters where a is admissible, a tie between maps a and b
        (paper policies) where both are."""
        forms, conds = [], []
        if self.spec.torque_norm == "linf":
            return np.zeros((0, 3, 3)), np.zeros((0, 0, 3))
        for cs in self._compiled:
            c = len(cs.stage.maps)
            # the stage's compiled norm^2 forms: per robot (m, c, 6) or stacked (1, c, 6)
            coef = cs.quad_robot if cs.quad_robot is not None else cs.quad[None]
            per_map = [[selection.quad_matrix(coef[i, k]) for i in range(coef.shape[0])]
                       for k in range(c)]
            if self.spec.torque_norm == "l2_per_robot":
                for k, qs in enumerate(per_map):
                    ties = [a - b for j, a in enumerate(qs) for b in qs[j + 1:]]
                    forms += ties
                    conds += [cs.adm[k]] * len(ties)
            if self.spec.policy in PAPER_POLICIES and c > 1:
                tot = [(k, q) for k, qs in enumerate(per_map) for q in qs]
                for j, (ka, a) in enumerate(tot):
                    for kb, b in tot[j + 1:]:
                        forms.append(a - b)
                        conds.append(np.concatenate([cs.adm[ka], cs.adm[kb]]) if ka != kb
                                     else cs.adm[ka])
        if not forms:
            return np.zeros((0, 3, 3)), np.zeros((0, 0, 3))
        q = max(g.shape[0] for g in conds)
        G = np.array([np.concatenate([g, np.zeros((q - g.shape[0], 3))]) for g in conds])
        return np.array(forms).reshape(-1, 3, 3), G.reshape(len(forms), q, 3)

    def _jump_planes(self, *, kinks: bool = True) -> np.ndarray:
        """Planes through the origin across which r may jump (or kink): admissibility rows
        of the linear maps and squeeze ties (linear-map policies), feasibility facets (exact
        solvers); with ``kinks`` the kink planes too while they are few. Rows (P, 3),
        deduplicated up to sign and scale."""
        if self._linear:
            rows = []
            for cs in self._compiled:
                rows.append(cs.adm.reshape(-1, 3))
                rows += [mp.switch for mp in cs.stage.maps]
                if cs.stage.rule == "least_squeeze":
                    sq = cs.squeeze
                    rows.append((sq[:, None, :] - sq[None, :, :]).reshape(-1, 3))
            kinks = []
            for cs in self._compiled:
                if cs.lin is not None:                  # linf kinks: |w_j| = |w_k| in one map
                    j, k = np.triu_indices(cs.lin.shape[1], 1)
                    kinks += [(cs.lin[:, j] - cs.lin[:, k]).reshape(-1, 3),
                              (cs.lin[:, j] + cs.lin[:, k]).reshape(-1, 3)]
            h = np.vstack(rows) if rows else np.zeros((0, 3))
            kink = np.vstack(kinks) if kinks else np.zeros((0, 3))
        else:
            h = self._solver.feas
            kink = self._solver.kink_planes()
        h = self._normalise_planes(h)
        kink = self._normalise_planes(kink)
        # every plane adds a latitude panel on every meridian: kinks only while they are few
        return np.vstack([h, kink]) if kinks and len(kink) <= MAX_KINK_PLANES else h

    def _conditional_planes(self, *, linf_ties: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Linear-map policies: the planes of :meth:`_jump_planes` (without kink planes) with,
        for each, where it can be a break: plane h_i (P, 3), condition rows G_i (P, q, 3), a
        crossing d of plane i changes the chosen map only if G_i d >= 0 (zero rows: padding).
        Admissibility row j of map a: only where a's other rows hold (else a is inadmissible
        on both sides); the squeeze tie of maps a, b (and, ``linf_ties``, their norm ties,
        :meth:`_linf_tie_planes`): only where both are admissible (an inadmissible map's
        order is never asked); a map's switch planes: only where it is admissible. Not
        deduplicated (a plane with several conditions is several rows)."""
        hs, gs = [np.zeros((0, 3))], [np.zeros((0, 0, 3))]

        def add(h, g):
            hs.append(np.asarray(h, float).reshape(-1, 3))
            gs.append(np.broadcast_to(g, (hs[-1].shape[0],) + g.shape))

        for cs in self._compiled:
            adm = cs.adm                                         # (c, r, 3)
            c, r = adm.shape[:2]
            for a in range(c):
                for j in range(r):
                    add(adm[a, j], np.delete(adm[a], j, axis=0))
                mp = cs.stage.maps[a]
                if mp.switch.size:
                    add(mp.switch, adm[a])
            pairs = [(a, b) for a in range(c) for b in range(a + 1, c)]
            for a, b in pairs:
                both = np.concatenate([adm[a], adm[b]])
                if cs.stage.rule == "least_squeeze":
                    add(cs.squeeze[a] - cs.squeeze[b], both)
            if linf_ties:
                for a, b in pairs:
                    ties = self._linf_tie_planes(cs, a, b)
                    if ties.size:
                        add(ties, np.concatenate([adm[a], adm[b]]))
        q = max(g.shape[1] for g in gs)
        G = np.concatenate([np.concatenate([g, np.zeros((g.shape[0], q - g.shape[1], 3))], axis=1)
                            for g in gs])
        return np.vstack(hs), G

    @staticmethod
    def _linf_tie_planes(cs, a: int, b: int) -> np.ndarray:
        """Linear-map policies under linf: the planes lin_a,v . u = +-lin_b,w . u on which
        maps a, b of the compiled stage ``cs`` can tie in norm (max_v |lin_a,v . u| =
        max_w |lin_b,w . u|), where the norm decides between them: any pair of a "best"
        stage, a pair of a least-squeeze stage whose squeeze rows are equal (relative 1e-9);
        no rows for the other pairs. Rows (P, 3)."""
        sq = cs.squeeze
        if cs.stage.rule != "best" and (np.linalg.norm(sq[a] - sq[b])
                                        > 1e-9 * (np.linalg.norm(sq[a]) + np.linalg.norm(sq[b]))):
            return np.zeros((0, 3))
        la, lb = cs.lin[a][:, None, :], cs.lin[b][None, :, :]
        return np.vstack([(la - lb).reshape(-1, 3), (la + lb).reshape(-1, 3)])

    @staticmethod
    def _normalise_planes(h: np.ndarray) -> np.ndarray:
        h = h[np.linalg.norm(h, axis=1) > 1e-12]
        h = h / np.linalg.norm(h, axis=1)[:, None]
        h = h * np.where(h[:, 2:3] < 0, -1.0, 1.0)
        h = h[np.abs(h[:, 2]) > 1e-12]              # meridian planes are already theta breaks
        return np.unique(np.round(h, 12), axis=0)

    def volume(self) -> float:
        """Volume of the 3-D set (m^2 rad / s^6), to 1e-4 relative unless the evaluation budget
        ends it first; ``summary()['volume_error']`` is the error estimate either way: the
        last difference of two refinement levels (sets.sphere_integral,
        sets.ellipsoid_volume_by_meridians) or the summed panel estimates of the kink-aware
        quadrature of the exact l2_per_robot sets of m >= 3 robots
        (sets.piecewise_sphere_integral)."""
        return self._volume[0]

    @property
    def alpha_max(self) -> float:
        """Radius along +alpha, rad/s^2."""
        return float(self._unit_radius(np.array([[0.0, 0.0, 1.0]]))[0])

    @property
    def alpha_min(self) -> float:
        """Radius along -alpha (a positive number: the set reaches alpha = -alpha_min)."""
        return float(self._unit_radius(np.array([[0.0, 0.0, -1.0]]))[0])

    def summary(self, *, volume: bool = True) -> dict:
        """Scalar results: area, area_error, volume, volume_error, alpha_max, alpha_min,
        r_min, r_max (extreme radii on the alpha = 0 section), hold_torque; and the spatial
        cases' volume_linear, volume_linear_error, volume_angular, volume_angular_error
        (None for a planar case)."""
        s = self._section
        v, ve = self._volume if volume else (None, None)
        return dict(area=s["area"], area_error=s["area_error"], volume=v, volume_error=ve,
                    alpha_max=self.alpha_max, alpha_min=self.alpha_min,
                    r_min=s["r_min"], r_max=s["r_max"], hold_torque=self.hold_torque,
                    volume_linear=None, volume_linear_error=None,
                    volume_angular=None, volume_angular_error=None)

    # ----- notebook --------------------------------------------------------------------
    #: what :meth:`plot` can draw
    PLOT_KINDS = ("planar", "ax_alpha", "ay_alpha", "scene")

    def __repr__(self) -> str:
        """System, policy, options and the results computed so far (never computes any)."""
        s = self.spec
        mu = ", ".join(f"{r.mu:g}" for r in s.robots)
        parts = [f"{s.name!r}", f"policy={s.policy}", f"torque_norm={s.torque_norm}",
                 f"balance={s.balance}", f"robots={s.m}", f"mu=({mu})"]
        if s.policy == "class_B":
            parts += [f"class_b_pusher={s.class_b_pusher}", f"class_b_squeeze={s.class_b_squeeze}"]
        done = self.__dict__                             # the cached results, if computed
        if "_section" in done:
            sec = done["_section"]
            parts += [f"area={sec['area']:.6g} m^2/s^4", f"pieces={len(sec['pieces'])}",
                      f"r=[{sec['r_min']:.4g}, {sec['r_max']:.4g}] m/s^2"]
        if "_volume" in done:
            parts.append(f"volume={done['_volume'][0]:.6g} m^2 rad/s^6")
        return f"Case({', '.join(parts)})"

    def plot(self, ax=None, kind: str = "planar", *, n: int = 720):
        """Draw the case on ``ax`` (a new figure if None) and return the Axes.

        ``kind``: ``planar`` -- the alpha = 0 section over the region wedges, with the
        friction-cone edges and the pieces' full ellipses (the report's left panel);
        ``ax_alpha`` / ``ay_alpha`` -- the section through directions (cos t, 0, sin t) /
        (0, cos t, sin t); ``scene`` -- the arms, object, contacts and friction cones. The
        sections are drawn from :meth:`radius` at ``n`` directions t_k = 2 pi k / n, with the
        report's drawing code (:mod:`pipeline.report.figures`, :mod:`pipeline.report.scene`);
        ``planar`` also needs :meth:`pieces` (computed once, as for :meth:`area`).

        Raises:
            InputError: ``kind`` is not one of :attr:`PLOT_KINDS`, or ``n`` < 3.
        """
        if kind not in self.PLOT_KINDS:
            raise InputError(f"unknown plot kind {kind!r}; valid kinds: {', '.join(self.PLOT_KINDS)}")
        if int(n) != n or n < 3:
            raise InputError(f"plot: n must be an integer >= 3 (directions per section), got {n!r}")
        # lazily: the mechanics core imports neither matplotlib nor pandas
        import matplotlib.pyplot as plt
        import pandas as pd

        from pipeline.report import figures, geometry, scene

        if ax is None:
            _, ax = plt.subplots(figsize=(6.0, 4.2) if kind == "planar" else (5.0, 4.0),
                                 layout="constrained")
        if kind == "scene":
            return scene.draw_scene(ax, self.spec)
        t = 2 * np.pi * np.arange(int(n)) / n
        c, s, z = np.cos(t), np.sin(t), np.zeros_like(t)
        if kind == "planar":
            d = np.column_stack([c, s, z])
            pieces = pd.DataFrame([asdict(p) for p in self.pieces()])
            handles = figures.draw_planar_section(
                ax, directions=d, radius=self.radius(d), regions=pieces,
                cones=geometry.cone_edges(self.spec.to_dict()))
        else:
            d = np.column_stack([c, z, s] if kind == "ax_alpha" else [z, c, s])
            handles = figures.draw_alpha_sections(ax, {kind: (d, self.radius(d))})
        if len(handles) > 1:                             # one line: the title names it
            ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                      frameon=False, fontsize="small")
        return ax
