"""Space geometry of the report of spatial systems (docs/method.md section 11): triangulated
surfaces of sets sampled along sphere directions, the volume they enclose, friction-cone
wireframes and the box drawn for the object. Pure NumPy on arrays; lengths in m unless a
docstring says otherwise, unit vectors of shape (3,).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from pipeline.errors import InputError

#: |n . z| above this: the cone's first tangent is built from the world x axis, not z
#: (docs/method.md section 11, pyramid cones)
TANGENT_SWITCH = 1.0 - 1e-6


def sphere_faces(directions: np.ndarray) -> np.ndarray:
    """Triangles (F, 3) of vertex indices triangulating the unit sphere through the unit
    ``directions`` (N, 3), each ordered counter-clockwise seen from outside
    (det[d_i, d_j, d_k] > 0). For N points in convex general position F = 2N - 4 (Euler).
    Raises ValueError if some direction is not a hull vertex."""
    d = np.asarray(directions, float)
    hull = ConvexHull(d)
    if len(hull.vertices) != len(d):
        raise ValueError(f"{len(d) - len(hull.vertices)} of {len(d)} directions are not on "
                         "the hull (not unit or repeated)")
    f = hull.simplices.copy()
    flip = np.einsum("ij,ij->i", d[f[:, 0]], np.cross(d[f[:, 1]], d[f[:, 2]])) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return f


def radial_surface(directions: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closed surface of a star-shaped set sampled along unit ``directions`` (N, 3) with
    radii ``radius`` (N,) >= 0: vertices v_k = r_k d_k (N, 3) and the faces (F, 3) of
    :func:`sphere_faces` of the directions (outward where every r_k > 0). Non-finite radii
    raise ValueError (an unbounded set has no surface)."""
    d = np.asarray(directions, float)
    r = np.asarray(radius, float)
    if d.ndim != 2 or d.shape[1] != 3 or r.shape != (len(d),):
        raise ValueError(f"directions must be (N, 3) and radius (N,); got {d.shape}, {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError(f"{int((~np.isfinite(r)).sum())} radii are not finite")
    return r[:, None] * d, sphere_faces(d)


def enclosed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by the closed, outward-oriented triangle surface (vertices (N, 3),
    faces (F, 3)): by the divergence theorem V = 1/6 sum_f det[v_a, v_b, v_c] (the signed
    tetrahedra with the origin). For :func:`radial_surface` of a set this is the
    polyhedral approximation of 1/3 int_{S^2} r(d)^3 dS."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, int)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def cone_frame(normal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact frame (t1, t2, n) of docs/method.md section 11: n the unit normal, t1 the
    unit projection of the world z axis on the tangent plane (of the world x axis when
    |n . z| > :data:`TANGENT_SWITCH`), t2 = n x t1 (so (t1, t2, n) is right-handed).

    Raises:
        InputError: ``normal`` is zero or not finite.
    """
    n = np.asarray(normal, float).reshape(3)
    size = float(np.linalg.norm(n))
    if not np.isfinite(size) or size == 0:
        raise InputError(f"a cone normal must be a finite non-zero vector; got {n.tolist()}")
    n = n / size
    axis = np.array([1.0, 0.0, 0.0]) if abs(n[2]) > TANGENT_SWITCH else np.array([0.0, 0.0, 1.0])
    t1 = axis - (axis @ n) * n
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1), n


def cone_rays(normal, *, mu: float, k: int) -> np.ndarray:
    """Unit rays (k, 3) on the boundary of the friction cone about ``normal`` with half-angle
    atan(mu): e_j = (n + mu (cos phi_j t1 + sin phi_j t2)) / sqrt(1 + mu^2),
    phi_j = 2 pi j / k, in the frame of :func:`cone_frame`. For a pyramid cone of K sides
    these are its edges (k = K); for a circular cone, k generators of it."""
    if k < 3:
        raise InputError(f"a cone needs k >= 3 rays; got {k}")
    t1, t2, n = cone_frame(normal)
    phi = 2.0 * np.pi * np.arange(k) / k
    e = n + mu * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)
    return e / np.sqrt(1.0 + mu * mu)


def cone_wire(point, normal, *, mu: float, length: float, cone: str = "circular",
              pyramid_k: int = 0, n_rim: int = 48, n_generators: int = 8) -> list[np.ndarray]:
    """The wireframe of contact i's friction cone, apex at ``point`` (3,) and opening along the
    inward ``normal``: a list of polylines (k, 3). ``circular``: the rim circle (n_rim + 1
    points, closed) at slant length ``length`` and ``n_generators`` generators from the apex;
    ``pyramid``: the ``pyramid_k`` edges of :func:`cone_rays` and the closed rim polygon
    through their ends. Every generator makes the angle atan(mu) with the normal.

    Raises:
        InputError: an unknown ``cone`` (valid: circular, pyramid) or pyramid_k < 3.
    """
    p = np.asarray(point, float).reshape(3)
    if cone == "circular":
        rim = p + length * cone_rays(normal, mu=mu, k=n_rim)
        gens = p + length * cone_rays(normal, mu=mu, k=n_generators)
    elif cone == "pyramid":
        if pyramid_k < 3:
            raise InputError(f"a pyramid cone needs pyramid_k >= 3; got {pyramid_k}")
        rim = gens = p + length * cone_rays(normal, mu=mu, k=pyramid_k)
    else:
        raise InputError(f"unknown cone {cone!r}; valid cones: circular, pyramid")
    return [np.vstack([rim, rim[:1]])] + [np.vstack([p, g]) for g in gens]


def equivalent_box(mass: float, inertia) -> tuple[np.ndarray, np.ndarray]:
    """The uniform box with the object's mass and inertia: its axes R (3, 3) (columns: the
    principal axes of ``inertia``, a right-handed frame) and half side lengths h (3,) (m).
    A box of sides L_x, L_y, L_z has I_x = m (L_y^2 + L_z^2) / 12 (and cyclically), so
    L_x^2 = 6 (I_y + I_z - I_x) / m on the principal moments.

    Raises:
        InputError: mass <= 0, inertia not symmetric positive definite, or moments that break
            the triangle inequality I_x <= I_y + I_z (no body has them).
    """
    J = np.asarray(inertia, float).reshape(3, 3)
    if not mass > 0:
        raise InputError(f"the object's mass must be > 0; got {mass}")
    if not np.allclose(J, J.T, rtol=1e-9, atol=1e-12):
        raise InputError("the object's inertia must be symmetric")
    moments, R = np.linalg.eigh(J)
    if moments[0] <= 0:
        raise InputError(f"the object's inertia must be positive definite; moments {moments}")
    if np.linalg.det(R) < 0:
        R[:, 2] = -R[:, 2]
    sq = 6.0 * (moments.sum() - 2.0 * moments) / mass
    if np.any(sq < -1e-12 * moments.sum() / mass):
        raise InputError(f"principal moments {moments.tolist()} break the triangle inequality; "
                         "no body has them")
    return R, 0.5 * np.sqrt(np.clip(sq, 0.0, None))


def object_box(mass: float, inertia, points) -> tuple[np.ndarray, np.ndarray]:
    """The box drawn for the object: the axes R and the proportions of
    :func:`equivalent_box`, its half sides h scaled by s so that every contact point
    (``points`` (m, 3), m from the mass centre) lies inside or on it and the farthest on its
    surface: s = max_i max_k |(R^T p_i)_k| / h_k over the sides h_k > 0 (s = 1 when every
    point is the mass centre). Returns (R (3, 3), s h (3,)).

    Raises:
        InputError: as :func:`equivalent_box`.
    """
    R, half = equivalent_box(mass, inertia)
    local = np.abs(np.asarray(points, float).reshape(-1, 3) @ R)
    pos = half > 1e-12 * max(float(half.max()), 1e-300)
    s = float(np.max(local[:, pos] / half[pos])) if pos.any() else 0.0
    return R, half * (s if s > 0 else 1.0)


def box_edges(R: np.ndarray, half: np.ndarray, centre=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The 12 edges (12, 2, 3) of the box centre + R diag(half) [-1, 1]^3."""
    c = np.asarray(centre, float)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    pts = c + (corners * np.asarray(half, float)) @ np.asarray(R, float).T
    pairs = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if np.count_nonzero(corners[i] != corners[j]) == 1]
    return np.array([[pts[i], pts[j]] for i, j in pairs])


def clip_polyline(points: np.ndarray, lo, hi) -> list[np.ndarray]:
    """The parts (each (k, 3), k >= 2) of the polyline ``points`` (K, 3) inside the box
    [lo, hi] (3,) each: every segment p + s (q - p), s in [0, 1], is cut to the s-interval
    where lo <= p + s (q - p) <= hi (Liang-Barsky); consecutive kept pieces that meet are
    joined into one polyline."""
    P = np.asarray(points, float).reshape(-1, 3)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    out: list[list[np.ndarray]] = []
    for p, q in zip(P[:-1], P[1:]):
        d = q - p
        s0, s1 = 0.0, 1.0
        for k in range(3):
            if d[k] == 0:
                if not lo[k] <= p[k] <= hi[k]:
                    s0, s1 = 1.0, 0.0
                continue
            a, b = sorted(((lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]))
            s0, s1 = max(s0, a), min(s1, b)
        if s0 > s1:
            continue
        a, b = p + s0 * d, p + s1 * d
        if out and s0 == 0.0 and np.array_equal(out[-1][-1], a):
            out[-1].append(b)
        else:
            out.append([a, b])
    return [np.array(x) for x in out]
