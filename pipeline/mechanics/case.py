"""One case: a system plus a policy, and its acceleration set (the core's public object).

``Case(spec)`` builds the system and answers, for any batch of directions d (N, 3) in
(ax, ay, alpha), the radial function r(d) = sup{ s >= 0 : s d in A } (so r is positively
homogeneous of degree -1; for unit d it is the distance to the boundary in m/s^2 / rad/s^2
units), the boundary details, the pieces and region arcs of the alpha = 0 section with their
areas, the section's area, the 3-D volume and the radii along +-alpha.

Without bias terms every policy's norm at s d is s times its norm at d, so r(d) = 1 / norm(d)
(:meth:`Case.radius`); with a bias (method-bias-spatial.md 1) r(d) becomes the first exit
along the ray, which the selection (selection.py) and each exact solver (exact/) must
answer themselves, and :meth:`Case.radius` takes it from them instead of 1 / norm.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pipeline.errors import MechanicsError
from pipeline.mechanics import exact, selection
from pipeline.mechanics import policies as pol
from pipeline.mechanics.deadline import check_deadline
from pipeline.mechanics.directions import check_directions
from pipeline.mechanics.regions import RegionArc, region_arcs, region_boundaries_deg, region_labels
from pipeline.mechanics.sets import (
    ellipsoid_volume_by_meridians,
    integrate_arcs,
    locate_switches,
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

    def __init__(self, spec: CaseSpec):
        if spec.has_bias:  # the policies do not take the affine terms yet
            raise MechanicsError("gravity and object velocity are not supported by the policies yet")
        self.spec = spec
        self.system = System(spec)
        self._linear = exact.uses_linear_maps(spec)
        self._stages = pol.policy_stages(self.system) if self._linear else None
        self._compiled = selection.compile_stages(self.system, self._stages) if self._linear else None
        self._solver = None if self._linear else exact.make_solver(self.system)
        # paper policies: a piece is an arc of one linear force map (one ellipsoid part);
        # exact sets: a piece is a region arc (no single ellipsoid exists)
        self._map_pieces = spec.policy in PAPER_POLICIES

    # ----- per direction ---------------------------------------------------------------
    def _select(self, U: np.ndarray, *, details: bool = True,
                with_index: bool = True) -> selection.Selection:
        """The policy at directions U (N, 3); index and piece may be None unless ``with_index``."""
        check_deadline()                                # the sweep's case budget
        U = np.atleast_2d(np.asarray(U, float))
        if U.ndim != 2 or U.shape[1] != 3:
            raise ValueError(f"directions must have shape (N, 3), got {U.shape}")
        if self._linear:                                # blocked inside select
            return selection.select(self.system, self._compiled, U, details=details,
                                    with_index=with_index)
        if U.shape[0] > CHUNK:                          # bound the memory of one evaluation
            parts = [self._select(U[k:k + CHUNK], details=details) for k in range(0, U.shape[0], CHUNK)]
            cat = lambda name: (None if getattr(parts[0], name) is None
                                else np.concatenate([getattr(p, name) for p in parts]))
            return selection.Selection(index=cat("index"), piece=cat("piece"), forces=cat("forces"),
                                       torques=cat("torques"), norm=cat("norm"), maps=parts[0].maps)
        return self._solver(U, details=details)

    def radius(self, directions) -> np.ndarray:
        """r(d) for directions (N, 3): (N,) radii; 0 where no admissible distribution.
        ValueError for rows that are not finite real numbers (check_directions)."""
        U, s = check_directions(directions, homogeneous=not self.spec.has_bias)
        sel = self._select(U / s[:, None], details=False, with_index=False)
        with np.errstate(divide="ignore"):
            return 1.0 / sel.norm / s              # norm inf (inadmissible) -> radius 0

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
        forces = sel.forces * scale[:, None]
        r = r / s
        return Boundary(U, r, U * r[:, None], region, klass, pusher, forces,
                        sel.torques * scale[:, None],
                        self.system.internal(forces, self.spec.balance))

    def _labels(self, U: np.ndarray, sel: selection.Selection) -> tuple[np.ndarray, ...]:
        """Region, class and pusher (object arrays (N,)) of directions U and their selection;
        class "none" and pusher "" where no distribution is admissible."""
        klass = np.array([m.klass for m in sel.maps] + ["none"], dtype=object)
        pusher = np.array([m.pusher for m in sel.maps] + [""], dtype=object)
        region = region_labels(self.system.contacts, self.system.object_force(U))
        return region, klass[sel.index], pusher[sel.index]      # index -1: the appended entry

    def piece_key(self, directions) -> np.ndarray:
        """Integer key of the smooth piece of r at each direction (-1: none): the realised
        force map for linear-map policies, the solver's active-set code for exact sets; a
        pure function of the direction (only equality between keys has a meaning)."""
        return self._select(directions, details=False).piece

    # ----- alpha = 0 section -----------------------------------------------------------
    def regions(self) -> list[RegionArc]:
        """Region arcs of force direction (method.md section 6)."""
        return region_arcs(self.system.contacts)

    @staticmethod
    def _planar(t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])

    @cached_property
    def _section(self):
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
        breaks = np.unique(np.concatenate([fixed, switches]))
        lo, hi = breaks[:-1], breaks[1:]
        mid = 0.5 * (lo + hi)
        mid_u = self._planar(mid)
        sel = self._select(mid_u, details=False)
        regions, klasses, pushers = self._labels(mid_u, sel)
        f = lambda t: 0.5 * self.radius(self._planar(t)) ** 2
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
            if self._map_pieces and self.spec.torque_norm == "l2" and p["map"] >= 0:
                ell_a, ell_v = self._ellipse_of(p["map"])
            s = float(np.mod(np.rad2deg(p["start"]), 360.0))
            out.append(Piece(n, str(p["region"]), s, s + float(np.rad2deg(p["end"] - p["start"])),
                             str(p["klass"]),
                             str(p["pusher"]), float(p["area"]), ell_a, ell_v))
        nodes_r = self.radius(self._planar(np.linspace(b0, b0 + 2 * np.pi, 4 * SWITCH_GRID, endpoint=False)))
        return dict(pieces=out, area=float(np.sum(sub_area)), area_error=err, breaks=breaks,
                    r_min=float(np.min(nodes_r)), r_max=float(np.max(nodes_r)))

    def _feasibility_edges(self, b0: float) -> np.ndarray:
        """Angles in [b0, b0 + 2 pi) where the alpha = 0 circle crosses a facet f . u = 0 of
        the exact solvers' feasible cone (rad): there r jumps to 0, so they are breaks
        known in closed form, theta = atan2(-f_x, f_y) and that + pi."""
        if self._linear or self._solver.feas.size == 0:
            return np.zeros(0)
        f = self._solver.feas[np.linalg.norm(self._solver.feas[:, :2], axis=1) > 1e-12]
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
        if self._linear and self.spec.torque_norm == "l2":
            # piecewise ellipsoidal: closed form in latitude between the switch surfaces
            quad = np.vstack([cs.quad for cs in self._compiled])
            return ellipsoid_volume_by_meridians(
                self.piece_key, quad, self._section["breaks"], planes=self._jump_planes(),
                quadrics=self._kink_quadrics(), rtol=VOLUME_RTOL_MERIDIAN)
        if not self._linear:
            closed = self._solver.exact_volume()        # e.g. linf: a polytope
            if closed is not None:
                return closed, 0.0
        return sphere_integral(lambda d: self.radius(d) ** 3 / 3.0, self._section["breaks"],
                               planes=self._jump_planes(), quadrics=self._kink_quadrics(),
                               rtol=VOLUME_RTOL, max_level=VOLUME_MAX_LEVEL,
                               max_points=VOLUME_BUDGET if self._linear else VOLUME_BUDGET_SLOW)

    def _kink_quadrics(self) -> np.ndarray:
        """Quadric cones d^T D d = 0 where r kinks, for linear-map policies: ties between
        the robots' norms of one map (l2_per_robot) and between the maps of a paper-policy
        stage (l2 norms). Shape (Q, 3, 3)."""
        if not self._linear or self.spec.torque_norm == "linf":
            return np.zeros((0, 3, 3))
        forms = []
        for cs in self._compiled:
            c = len(cs.stage.maps)
            # the stage's compiled norm^2 forms: per robot (m, c, 6) or stacked (1, c, 6)
            coef = cs.quad_robot if cs.quad_robot is not None else cs.quad[None]
            per_map = [[selection.quad_matrix(coef[i, k]) for i in range(coef.shape[0])]
                       for k in range(c)]
            if self.spec.torque_norm == "l2_per_robot":
                for qs in per_map:
                    forms += [a - b for k, a in enumerate(qs) for b in qs[k + 1:]]
            if self.spec.policy in PAPER_POLICIES and c > 1:
                tot = [q for qs in per_map for q in qs]
                forms += [a - b for k, a in enumerate(tot) for b in tot[k + 1:]]
        return np.array(forms).reshape(-1, 3, 3)

    def _jump_planes(self) -> np.ndarray:
        """Planes through the origin across which r may jump (or kink): admissibility rows
        of the linear maps and squeeze ties (linear-map policies), feasibility facets (exact
        solvers). Rows (P, 3), deduplicated up to sign and scale."""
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
        return np.vstack([h, kink]) if len(kink) <= MAX_KINK_PLANES else h

    @staticmethod
    def _normalise_planes(h: np.ndarray) -> np.ndarray:
        h = h[np.linalg.norm(h, axis=1) > 1e-12]
        h = h / np.linalg.norm(h, axis=1)[:, None]
        h = h * np.where(h[:, 2:3] < 0, -1.0, 1.0)
        h = h[np.abs(h[:, 2]) > 1e-12]              # meridian planes are already theta breaks
        return np.unique(np.round(h, 12), axis=0)

    def volume(self) -> float:
        """Volume of the 3-D set (m^2 rad / s^6): refined until two successive levels agree to
        1e-4 relative or the evaluation budget is spent; ``summary()['volume_error']`` is the
        last difference either way (see sets.sphere_integral)."""
        return self._volume[0]

    @property
    def alpha_max(self) -> float:
        """Radius along +alpha, rad/s^2."""
        return float(self.radius([[0.0, 0.0, 1.0]])[0])

    @property
    def alpha_min(self) -> float:
        """Radius along -alpha (a positive number: the set reaches alpha = -alpha_min)."""
        return float(self.radius([[0.0, 0.0, -1.0]])[0])

    def summary(self, *, volume: bool = True) -> dict:
        """Scalar results: area, area_error, volume, volume_error, alpha_max, alpha_min,
        r_min, r_max (extreme radii on the alpha = 0 section)."""
        s = self._section
        v, ve = self._volume if volume else (None, None)
        return dict(area=s["area"], area_error=s["area_error"], volume=v, volume_error=ve,
                    alpha_max=self.alpha_max, alpha_min=self.alpha_min,
                    r_min=s["r_min"], r_max=s["r_max"])
