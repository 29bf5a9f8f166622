"""Sample directions d = (dax, day, dalpha) at which a case's boundary is evaluated.

All directions are unit vectors in the raw coordinates (ax, ay, alpha) -- m/s^2, m/s^2 and
rad/s^2 are mixed without scaling, exactly as ``Case.radius`` expects them.

- ``planar``   : d_k = (cos t_k, sin t_k, 0),  t_k = 360 k / N deg, k = 0..N-1.
- ``ax_alpha`` : d_k = (cos t_k, 0, sin t_k)  (the (ax, alpha) section plane).
- ``ay_alpha`` : d_k = (0, cos t_k, sin t_k)  (the (ay, alpha) section plane).
- ``spatial``  : a Fibonacci sphere of N points, deterministic and quasi-uniform:
  ``z_k = 1 - (2k + 1)/N``, ``rho_k = sqrt(1 - z_k^2)``, ``phi_k = k * pi (3 - sqrt 5)``
  (the golden angle), ``d_k = (rho_k cos phi_k, rho_k sin phi_k, z_k)``, with z the alpha
  axis. Every point gets an equal share 4 pi / N of the sphere's area.

Spatial cases take 6-D directions u = (ax, ay, az, alpha_x, alpha_y, alpha_z), in their
kinds :data:`SPATIAL_KINDS` (m/s^2 and rad/s^2 are not mixed within one set):

- ``planar``  : (cos t_k, sin t_k, 0, 0, 0, 0), t_k = 360 k / N deg (the (ax, ay) circle at
  az = 0, alpha = 0);
- ``linear``  : (s_k, 0, 0, 0) with s_k the Fibonacci sphere above, in (ax, ay, az) at
  alpha = 0;
- ``angular`` : (0, 0, 0, s_k), the same sphere in (alpha_x, alpha_y, alpha_z) at a = 0.
"""
from __future__ import annotations

import numpy as np

KINDS = ("planar", "spatial", "ax_alpha", "ay_alpha")
#: the kinds of sample directions of a spatial case (6-D directions)
SPATIAL_KINDS = ("planar", "linear", "angular")
GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))


def _angles(n: int) -> np.ndarray:
    """t_k = 2 pi k / n (radians), k = 0..n-1."""
    return 2.0 * np.pi * np.arange(n) / n


def planar(n: int) -> np.ndarray:
    """``(n, 3)`` directions (cos t_k, sin t_k, 0)."""
    t = _angles(n)
    return np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])


def section(n: int, *, kind: str) -> np.ndarray:
    """``(n, 3)`` directions in an alpha plane: ``ax_alpha`` (cos t, 0, sin t) or
    ``ay_alpha`` (0, cos t, sin t)."""
    t = _angles(n)
    zero = np.zeros(n)
    if kind == "ax_alpha":
        return np.column_stack([np.cos(t), zero, np.sin(t)])
    if kind == "ay_alpha":
        return np.column_stack([zero, np.cos(t), np.sin(t)])
    raise ValueError(f"unknown section kind {kind!r}; expected ax_alpha or ay_alpha")


def spatial(n: int) -> np.ndarray:
    """``(n, 3)`` Fibonacci-sphere directions (see the module docstring)."""
    k = np.arange(n)
    z = 1.0 - (2.0 * k + 1.0) / n if n else np.zeros(0)
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = k * GOLDEN_ANGLE
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def sample_directions(*, planar_n: int, spatial_n: int, sections_n: int
                      ) -> list[tuple[str, np.ndarray]]:
    """The ``(kind, directions)`` sets of a sweep, in table order; empty sets are left out."""
    sets = [("planar", planar(planar_n)), ("spatial", spatial(spatial_n)),
            ("ax_alpha", section(sections_n, kind="ax_alpha")),
            ("ay_alpha", section(sections_n, kind="ay_alpha"))]
    return [(kind, d) for kind, d in sets if len(d)]


def planar_6d(n: int) -> np.ndarray:
    """``(n, 6)`` directions (cos t_k, sin t_k, 0, 0, 0, 0): :func:`planar` in 6-D."""
    out = np.zeros((n, 6))
    out[:, :2] = planar(n)[:, :2]
    return out


def linear(n: int) -> np.ndarray:
    """``(n, 6)`` directions (s_k, 0, 0, 0): the Fibonacci sphere :func:`spatial` in
    (ax, ay, az), alpha = 0."""
    out = np.zeros((n, 6))
    out[:, :3] = spatial(n)
    return out


def angular(n: int) -> np.ndarray:
    """``(n, 6)`` directions (0, 0, 0, s_k): the Fibonacci sphere :func:`spatial` in
    (alpha_x, alpha_y, alpha_z), a = 0."""
    out = np.zeros((n, 6))
    out[:, 3:] = spatial(n)
    return out


def spatial_sample_directions(*, planar_n: int, spatial_n: int
                              ) -> list[tuple[str, np.ndarray]]:
    """The ``(kind, directions (N, 6))`` sets of a spatial case, in table order (kinds
    :data:`SPATIAL_KINDS`; ``spatial_n`` directions for each sphere); empty sets are left
    out."""
    sets = [("planar", planar_6d(planar_n)), ("linear", linear(spatial_n)),
            ("angular", angular(spatial_n))]
    return [(kind, d) for kind, d in sets if len(d)]


#: directions whose length is outside [1 / SCALE_BOUND, SCALE_BOUND] are scaled to unit
#: length before evaluation (their squares would overflow or underflow)
SCALE_BOUND = 1e100


def check_directions(directions, *, homogeneous: bool = True, dim: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Directions given to ``Case.radius``/``boundary`` as ``(U (N, dim) float, s (N,))``
    (dim = 3 planar (ax, ay, alpha), 6 spatial (a, alpha)),
    with U / s[:, None] safe to evaluate: s = |d| where |d| is outside
    [1e-100, 1e100] (so that row becomes a unit vector), else 1.0 (the row is unchanged,
    bit for bit). Without bias terms r(c d) = r(d) / c, so r(d) = r(d / s) / s; with them
    (``homogeneous=False``) r is not homogeneous and s is 1 everywhere.

    Raises ValueError naming the rows that are not finite real numbers (NaN, inf, None,
    complex, text) or when the shape is not (N, dim) / (dim,).
    """
    raw = np.atleast_2d(np.asarray(directions))
    if raw.ndim != 2 or raw.shape[1] != dim:
        raise ValueError(f"directions must have shape (N, {dim}), got {raw.shape}")
    if raw.dtype.kind in "fiu":                 # the fast path: a real array
        U = raw.astype(float, copy=False)
    else:                                       # objects, complex, text, booleans
        raw = np.atleast_2d(np.asarray(directions, dtype=object))
        real = np.vectorize(lambda x: isinstance(x, (int, float, np.integer, np.floating))
                            and not isinstance(x, (bool, np.bool_)), otypes=[bool])(raw)
        U = np.full(raw.shape, np.nan)
        U[real] = raw[real].astype(float)
    # one reduction over the whole array first (the rows only when some entry is not
    # finite): np.all(..., axis=1) along the short axis costs ~20x more
    bad = (np.zeros(0, np.int64) if np.isfinite(U).all()
           else np.flatnonzero(~np.all(np.isfinite(U), axis=1)))
    if bad.size:
        shown = ", ".join(str(i) for i in bad[:10]) + (", …" if bad.size > 10 else "")
        raise ValueError(f"directions must be finite real numbers; rows {shown} "
                         f"({bad.size} of {len(U)}) are not, e.g. row {bad[0]} = "
                         f"{raw[bad[0]].tolist()}")
    s = np.ones(len(U))
    if not homogeneous:                       # r is not homogeneous: nothing is rescaled
        return U, s
    # max_j |d_j|, within a factor sqrt(dim) of |d|, never overflows: column by column
    # (the same maximum as np.max(np.abs(U), axis=1), without its short-axis reduction)
    length = np.abs(U[:, 0])
    for j in range(1, dim):
        np.maximum(length, np.abs(U[:, j]), out=length)
    far = (length > SCALE_BOUND) | ((length < 1.0 / SCALE_BOUND) & (length > 0))
    if far.any():
        Uf = U[far] / length[far, None]
        s[far] = length[far] * np.linalg.norm(Uf, axis=1)
    return U, s
