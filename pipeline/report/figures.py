"""Report figures (matplotlib), drawn from the dataset; the boundary lines of case
figures and overlays come from :class:`pipeline.report.curves.Curves` (the stored
samples, refined between them on the rebuilt case when it reproduces them).

- :func:`case_figure`: a paper-style figure of one case -- left, the alpha = 0 section in the
  (ax, ay) plane (boundary, shaded region wedges, friction cones from the origin, the full
  ellipses of the pieces dashed); right, the (ax, alpha) and (ay, alpha) sections. Its two
  panels are drawn by :func:`draw_planar_section` and :func:`draw_alpha_sections`, which
  draw on any Axes from arrays (``Case.plot`` uses them too).
- :func:`overlay_figure`: every policy's alpha = 0 boundary of one system and friction pair.
- :func:`sweep_figure`: area (and volume, when the dataset has it) against one numeric sweep
  axis, per policy and friction pair.
- :func:`friction_heatmaps`: area per policy, and policy ratios, over a (mu_1, mu_2) grid.
- :func:`policy_bars`: area per policy and friction pair of one system.

Every figure function returns the :class:`matplotlib.figure.Figure` (the caller saves and
closes it); figures are made with pyplot under the active backend (the command line selects
Agg), so importing this module changes no global state. The plotted boundary lines carry
gids (``boundary-planar``, ``boundary-ax_alpha``, ``boundary-ay_alpha``, ``ellipse-<piece>``)
so they can be read back.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Wedge

from pipeline.report.curves import Curves
from pipeline.report.geometry import (
    cone_edges,
    ellipse_xy,
    fit_ellipse,
    in_arc,
    region_arcs,
)
from pipeline.report.load import OPTION_DEFAULTS, LoadedDataset
from pipeline.storage.schema import RESULT_STATUSES

DPI = 200
FIGSIZE_CASE = (7.0, 3.6)
RC = {
    "font.size": 8.5, "axes.titlesize": 9, "axes.labelsize": 8.5, "xtick.labelsize": 8,
    "ytick.labelsize": 8, "legend.fontsize": 8, "figure.titlesize": 9.5,
    "pdf.fonttype": 42, "savefig.dpi": DPI,
}
REGION_COLOURS = {
    "C1": "#cfe3f7", "C2": "#fde2c4", "C1C2": "#d9d2ec", "P1": "#d3efd0", "P2": "#f7d3d8",
    "P1P2": "#e6dcf3", "none": "#e4e4e4", "zero": "#ffffff",
}
_EXTRA = ["#f3f0c8", "#cdeeee", "#f0d9c8", "#dfe9c6"]
#: one colour per robot of a scene or cone plot, distinct up to eight robots (four before:
#: robot 5 of a five-arm system took robot 1's colour)
ROBOT_COLOURS = ["#1f5fa8", "#c0392b", "#2e8b57", "#8e44ad", "#d35400", "#17a2b8",
                 "#7f6000", "#e84393"]
POLICY_STYLE = {
    "class_B": dict(color="#1f77b4", ls="-"),
    "class_C": dict(color="#d62728", ls="--"),
    "optimal_force": dict(color="#2ca02c", ls="-."),
    "optimal_wrench": dict(color="#000000", ls="-"),
    "min_squeeze": dict(color="#9467bd", ls=":"),
}
POLICY_ORDER = list(POLICY_STYLE)
UNIT_A = "m/s$^2$"
UNIT_ALPHA = "rad/s$^2$"
UNIT_AREA = "m$^2$/s$^4$"
UNIT_VOLUME = "m$^2$ rad/s$^6$"


def policy_order(policies) -> list[str]:
    ps = list(dict.fromkeys(policies))
    return sorted(ps, key=lambda p: (POLICY_ORDER.index(p) if p in POLICY_ORDER else 99, p))


class RegionPalette:
    """Fill colours of region labels: :data:`REGION_COLOURS`, and for any other label the
    next colour of a short cycle, in the order the labels are first asked for (one palette
    per report, so a label keeps its colour across figures)."""

    def __init__(self) -> None:
        self._extra: dict[str, str] = {}

    def colour(self, label: str) -> str:
        if label in REGION_COLOURS:
            return REGION_COLOURS[label]
        if label not in self._extra:
            self._extra[label] = _EXTRA[len(self._extra) % len(_EXTRA)]
        return self._extra[label]


def _mu_override(spec: dict, mu: tuple) -> dict:
    """The case spec with each contact's mu set to the case's mu (the sweep's value wins)."""
    if not mu:
        return spec
    robots = []
    for i, r in enumerate(spec.get("robots", []) or []):
        r = dict(r)
        c = dict(r.get("contact", {}) or {})
        if i < len(mu) and np.isfinite(mu[i]):
            c["mu"] = mu[i]
        r["contact"] = c
        robots.append(r)
    return dict(spec, robots=robots)


# ------------------------------------------------------------------------------- case figure

def case_title(row, fig_id: str | None = None) -> str:
    head = f"{fig_id}: " if fig_id else ""
    mu = row["mu_pair"]
    mus = ", ".join(f"$\\mu_{i + 1}$ = {m:g}" for i, m in enumerate(mu))
    return f"{head}{row['system']}, {variant_label(row)}, {mus}"


def draw_planar_section(ax: Axes, *, directions, radius, regions: pd.DataFrame | None = None,
                        cones=(), palette: RegionPalette | None = None,
                        show_ellipses: bool = True, line=None) -> list:
    """Draw the alpha = 0 section of one case on ``ax``; return the legend handles.

    The boundary is the closed polyline of the points r_k (d_x, d_y)_k (m/s^2, gid
    ``boundary-planar``) of the directions ``directions`` (N, 3), in angle order, and their
    radii ``radius`` (N,). ``regions``: the case's pieces (columns piece, region,
    theta_start_deg, theta_end_deg, ellipse_area: the regions table's rows, or
    :meth:`Case.pieces`), drawn as shaded region wedges (``palette``'s colours) and, where
    ellipse_area is finite, the full ellipse fitted to the piece's samples (dashed, gid
    ``ellipse-<piece>``). ``cones``: :func:`pipeline.report.geometry.cone_edges` rows, drawn
    as friction-cone edges from the origin. Equal aspect, limits 1.2 max r. ``line``: the
    boundary polyline ``(x, y)`` to draw instead of the samples' (e.g. refined between them).
    """
    palette = palette if palette is not None else RegionPalette()
    regions = regions if regions is not None else pd.DataFrame()
    U = np.asarray(directions, float).reshape(-1, 3)
    r = np.asarray(radius, float)
    theta = np.mod(np.degrees(np.arctan2(U[:, 1], U[:, 0])), 360.0)
    handles: list = []
    R = 1.2 * _finite_max(r)
    seen_regions = []
    for lab, a0, a1 in region_arcs(regions) if len(regions) else []:
        ax.add_patch(Wedge((0, 0), R * 1.5, a0, a1, facecolor=palette.colour(lab),
                           edgecolor="none", zorder=0))
        ax.plot([0, R * 1.5 * math.cos(math.radians(a0))],
                [0, R * 1.5 * math.sin(math.radians(a0))], color="#b0b0b0", lw=0.4, zorder=0.5)
        mid = math.radians(0.5 * (a0 + a1))
        # on a square at 0.9 R: outside the set (which reaches at most R / 1.2)
        cx, cy = math.cos(mid), math.sin(mid)
        scale = 0.9 * R / max(abs(cx), abs(cy))
        ax.text(scale * cx, scale * cy, lab, ha="center", va="center", fontsize=7.5,
                color="#333333", zorder=5,
                bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
        if lab not in seen_regions:
            seen_regions.append(lab)
    for i, _n, lo, hi in cones:
        col = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        for ang in (lo, hi):
            ax.plot([0, 1.5 * R * math.cos(math.radians(ang))],
                    [0, 1.5 * R * math.sin(math.radians(ang))], color=col, lw=0.9, zorder=2)
        handles.append(Line2D([], [], color=col, lw=0.9, label=f"cone of robot {i + 1}"))
    n_ell = 0
    if show_ellipses and len(r) and len(regions):
        for _, p in regions.iterrows():
            area = p.get("ellipse_area")
            if area is None or not np.isfinite(area):      # None: Case.pieces() of no ellipse
                continue
            m = in_arc(theta, p["theta_start_deg"], p["theta_end_deg"])
            abc = fit_ellipse(theta[m], r[m])
            if abc is None:
                continue
            ex, ey = ellipse_xy(abc)
            ax.plot(ex, ey, color="#555555", lw=0.6, ls=(0, (4, 3)), zorder=3,
                    gid=f"ellipse-{int(p['piece'])}")
            n_ell += 1
    if n_ell:
        handles.append(Line2D([], [], color="#555555", lw=0.6, ls=(0, (4, 3)),
                              label="full ellipses of the pieces"))
    if len(r):
        x, y = line if line is not None else _closed(U[:, 0] * r, U[:, 1] * r)
        ax.plot(x, y, color="black", lw=1.4, zorder=4, gid="boundary-planar")
        handles.insert(0, Line2D([], [], color="black", lw=1.4, label=r"boundary ($\alpha$ = 0)"))
    else:
        ax.text(0, 0, "no planar boundary samples", ha="center", va="center")
    ax.plot([0], [0], marker="+", color="black", ms=5, zorder=5)
    ax.set_xlim(-R, R)
    ax.set_ylim(-R, R)
    ax.set_aspect("equal")
    ax.set_xlabel(f"$a_x$ ({UNIT_A})")
    ax.set_ylabel(f"$a_y$ ({UNIT_A})")
    ax.set_title(r"linear acceleration, $\alpha$ = 0", fontsize=8.5)
    return handles + [Patch(facecolor=palette.colour(l), edgecolor="#999999", lw=0.4,
                            label=f"region {l}") for l in seen_regions]


#: the two angular sections: the acceleration component each plots against alpha, and style
ALPHA_SECTIONS = {
    "ax_alpha": dict(column=0, name="$a_x$", color="#1f5fa8", ls="-"),
    "ay_alpha": dict(column=1, name="$a_y$", color="#c0392b", ls="--"),
}


def draw_alpha_sections(ax: Axes, sections: dict) -> list:
    """Draw angular sections of one case on ``ax``; return the legend handles.

    ``sections`` maps a kind of :data:`ALPHA_SECTIONS` (``ax_alpha``: directions
    (cos t, 0, sin t); ``ay_alpha``: (0, cos t, sin t)) to ``(directions (N, 3), radius
    (N,))``, or ``(directions, radius, (x, y))`` with the polyline to draw instead of the
    samples' (e.g. refined between them); each is drawn as the closed polyline of the points r_k (d_a, d_alpha)_k (m/s^2
    against rad/s^2, gid ``boundary-<kind>``). Each axis is scaled to its own data (the
    units differ: no equal aspect).
    """
    handles: list = []
    ext = []
    for kind, (directions, radius, *line) in sections.items():
        U = np.asarray(directions, float).reshape(-1, 3)
        r = np.asarray(radius, float)
        if not len(r):
            continue
        st = ALPHA_SECTIONS[kind]
        x, y = line[0] if line else _closed(U[:, st["column"]] * r, U[:, 2] * r)
        ax.plot(x, y, color=st["color"], lw=1.3, ls=st["ls"], gid=f"boundary-{kind}")
        handles.append(Line2D([], [], color=st["color"], lw=1.3, ls=st["ls"],
                              label=f"({st['name']}, $\\alpha$) section"))
        ext += [np.nanmax(np.abs(x)), np.nanmax(np.abs(y))]
    if not handles:
        ax.text(0.5, 0.5, "no (a, $\\alpha$) section samples\nin this dataset",
                ha="center", va="center", transform=ax.transAxes)
    else:
        # an empty set (every radius 0) keeps unit axes, not a singular range
        ex = 1.12 * (max([v for v in ext[0::2] if np.isfinite(v)], default=0.0) or 1.0)
        ea = 1.12 * (max([v for v in ext[1::2] if np.isfinite(v)], default=0.0) or 1.0)
        ax.set_xlim(-ex, ex)
        ax.set_ylim(-ea, ea)
        ax.axhline(0, color="#999999", lw=0.4, zorder=0)
        ax.axvline(0, color="#999999", lw=0.4, zorder=0)
        ax.grid(alpha=0.25, lw=0.4)
    one = ALPHA_SECTIONS[next(iter(sections))]["name"] if len(sections) == 1 else None
    ax.set_xlabel(f"{one or '$a_x$ or $a_y$'} ({UNIT_A})")
    ax.set_ylabel(rf"$\alpha$ ({UNIT_ALPHA})")
    ax.set_title(f"({one}, $\\alpha$) section" if one else "angular acceleration sections",
                 fontsize=8.5)
    return handles


def _closed(x, y):
    """The polyline (x, y) closed by repeating its first point."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x):
        x, y = np.append(x, x[0]), np.append(y, y[0])
    return x, y


def _finite_max(r: np.ndarray) -> float:
    """The largest finite radius, 1 when there is none (the panels' scale)."""
    v = float(np.nanmax(r)) if len(r) else 1.0
    return v if np.isfinite(v) and v > 0 else 1.0


def _samples(b: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Directions (N, 3) and radii (N,) of boundary rows."""
    return b[["dx", "dy", "dalpha"]].to_numpy(float), b["radius"].to_numpy(float)


def case_figure(ds: LoadedDataset, case_id: str, fig_id: str | None = None, *,
                palette: RegionPalette, curves: Curves | None = None,
                show_ellipses: bool = True) -> plt.Figure:
    """Paper-style figure of one ok case (see the module docstring); region wedges are filled
    with ``palette``'s colours; boundaries from ``curves`` (default: a new
    :class:`~pipeline.report.curves.Curves` of ``ds``)."""
    curves = curves if curves is not None else Curves(ds)
    row = ds.cases.set_index("case_id").loc[case_id]
    row = row.copy()
    row["case_id"] = case_id
    spec = _mu_override(row["spec"] if isinstance(row["spec"], dict) else {}, row["mu_pair"])
    d, r = _samples(ds.boundary_of(case_id, "planar"))
    with plt.rc_context(RC):
        fig, (axl, axr) = plt.subplots(1, 2, figsize=FIGSIZE_CASE, layout="constrained")
        fig.suptitle(case_title(row, fig_id))
        regions = ds.regions_of(case_id)
        # the boundary lines: refined between the stored samples (spans from the stored
        # samples; the refined curves move them < 1 %)
        R = 1.2 * _finite_max(r)
        line = curves.curve(case_id, "planar", span=(2 * R, 2 * R)) if len(r) else None
        planar = draw_planar_section(axl, directions=d, radius=r, regions=regions,
                                     cones=cone_edges(spec), palette=palette,
                                     show_ellipses=show_ellipses, line=line)
        stored = {k: b for k in ALPHA_SECTIONS if len(b := ds.boundary_of(case_id, k))}
        ext = [(b[["ax", "ay"]].abs().max().max(), b["alpha"].abs().max()) for b in stored.values()]
        span = (2.24 * max([v[0] for v in ext] + [1e-9]), 2.24 * max([v[1] for v in ext] + [1e-9]))
        sections = {k: (*_samples(b), curves.curve(case_id, k, span=span)) for k, b in stored.items()}
        alpha = draw_alpha_sections(axr, sections)
        # region swatches + lines in one legend below both panels
        patches = [h for h in planar if isinstance(h, Patch)]
        lines = [h for h in planar if not isinstance(h, Patch)]
        fig.legend(handles=lines + alpha + patches, loc="outside lower center", ncol=4,
                   frameon=False, handlelength=2.2, columnspacing=1.2)
    return fig


# ------------------------------------------------------------------------------- overlay

VARIANT_LS = [(0, (1, 1)), (0, (5, 1, 1, 1)), (0, (3, 2))]


def variant_label(row) -> str:
    """The policy name, plus the options that differ from their defaults."""
    extra = [f"{k.replace('class_b_', '')} {row[k]}" for k, v in OPTION_DEFAULTS.items()
             if k in row.index and isinstance(row[k], str) and row[k] and row[k] != v]
    return row["policy"] + (f" ({', '.join(extra)})" if extra else "")


def variant_order(variants, policies) -> list[str]:
    """The distinct variant labels of ``variants`` (pairwise with ``policies``, the policy of
    each) in :func:`policy_order` of their policies, in order of first appearance within a
    policy."""
    policy_of = dict(zip(variants, policies))
    order = policy_order(policy_of.values())
    return sorted(policy_of, key=lambda v: order.index(policy_of[v]))


def overlay_figure(ds: LoadedDataset, case_ids: list[str], title: str, *,
                   curves: Curves | None = None) -> plt.Figure:
    """alpha = 0 boundaries of several cases (one per policy) in one (ax, ay) plot;
    boundaries from ``curves`` (default: a new :class:`~pipeline.report.curves.Curves`)."""
    curves = curves if curves is not None else Curves(ds)
    rows = ds.cases.set_index("case_id").loc[case_ids]
    seen: dict[str, int] = {}
    stored = [ds.boundary_of(cid, "planar") for cid in case_ids]
    # the panel's span from the stored samples (the refined curves move it < 1 %)
    ext = [float(np.nanmax(np.abs(b[["ax", "ay"]].to_numpy()))) for b in stored if len(b)]
    span = 2.2 * max(ext + [1e-9])
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(5.2, 3.8), layout="constrained")
        xs, ys = [0.0], [0.0]
        for cid, row in rows.iterrows():
            if not len(ds.boundary_of(cid, "planar")):
                continue
            x, y = curves.curve(cid, "planar", span=(span, span))
            st = dict(POLICY_STYLE.get(row["policy"], dict(color="grey", ls="-")))
            label = variant_label(row)
            n_before = seen.setdefault(row["policy"], 0)
            seen[row["policy"]] += 1
            if n_before:                              # a variant of a policy already drawn
                st["ls"] = VARIANT_LS[(n_before - 1) % len(VARIANT_LS)]
                st["alpha"] = 0.8
            ax.plot(x, y, lw=1.3, label=label, gid=f"overlay-{cid}", **st)
            xs += [float(np.nanmin(x)), float(np.nanmax(x))]
            ys += [float(np.nanmin(y)), float(np.nanmax(y))]
        # the data's bounding box (with the origin), equal aspect
        span = max(max(xs) - min(xs), max(ys) - min(ys), 1e-9)
        m = 0.06 * span
        lims = []
        for v in (xs, ys):
            lo, hi = min(v) - m, max(v) + m
            short = span / 1.4 + 2 * m - (hi - lo)  # keep the box no longer than 1.4 : 1
            if short > 0:
                lo, hi = lo - short / 2, hi + short / 2
            lims.append((lo, hi))
        ax.set_xlim(*lims[0])
        ax.set_ylim(*lims[1])
        ax.axhline(0, color="#999999", lw=0.4, zorder=0)
        ax.axvline(0, color="#999999", lw=0.4, zorder=0)
        ax.set_aspect("equal")
        ax.set_xlabel(f"$a_x$ ({UNIT_A})")
        ax.set_ylabel(f"$a_y$ ({UNIT_A})")
        ax.set_title(title)
        # the policies beside the panel; variants' long labels below it, in two columns (a
        # tall legend beside the panel ran into the title)
        long = max((len(t) for t in ax.get_legend_handles_labels()[1]), default=0) > 24
        fig.legend(loc="outside lower center" if long else "outside right upper",
                   ncol=2 if long else 1, frameon=False, title="policy")
    return fig


# ------------------------------------------------------------------------------- sweeps

#: line style and marker of the friction pairs of one sweep figure, in order
FRICTION_STYLES = [("-", "o"), ("--", "s"), (":", "^"), ("-.", "D")]


#: the y label of each quantity a sweep figure can plot
SWEEP_LABELS = {
    "area": f"area of the $\\alpha$ = 0 section ({UNIT_AREA})",
    "volume": f"volume of the set ({UNIT_VOLUME})",
    "volume_linear": "volume of the linear set (m$^3$/s$^6$)",
    "volume_angular": "volume of the angular set (rad$^3$/s$^6$)",
    "hold_torque": "hold torque (share of the budget)",
}
#: the title's word for each quantity
SWEEP_TITLES = {"area": "area", "volume": "volume", "volume_linear": "linear volume",
                "volume_angular": "angular volume", "hold_torque": "hold torque"}
#: what a spatial system's sweep figure plots (docs/method.md section 11), when present
SPATIAL_SWEEP = ("area", "volume_linear", "volume_angular", "hold_torque")


def sweep_figure(df: pd.DataFrame, axis: str, *, system: str, fixed: list[str],
                 columns: tuple[str, ...] | None = None) -> plt.Figure:
    """Area of the alpha = 0 section, and volume when ``df`` has any, against the numeric
    column ``axis`` (two panels then); or one panel per column of ``columns`` (keys of
    :data:`SWEEP_LABELS`, e.g. :data:`SPATIAL_SWEEP` for a spatial system, whose area is its
    (ax, ay) section's). One line per policy variant (colour of the policy)
    and friction pair (line style and marker of the pair), sorted by axis value. NaN values
    (failed cases: status singular, unbounded, error) leave gaps, marked x at zero; a case
    with an empty set (cannot_hold, infeasible) is drawn at its 0 (its hold torque at its
    value). The title says what is plotted and
    ``fixed`` (texts like ``object.mass = 1``) the axes held fixed."""
    if columns is None:
        columns = ("area", "volume") if df["volume"].notna().any() else ("area",)
    frictions = list(dict.fromkeys(df["friction"]))
    labels = {cid: variant_label(r) for cid, r in df.set_index("case_id").iterrows()}
    df = df.assign(variant=df["case_id"].map(labels))
    with plt.rc_context(RC):
        ncols = len(columns)
        fig, axes = plt.subplots(1, ncols, figsize=({1: 5.2, 2: 7.6}.get(ncols, 2.9 * ncols), 3.4),
                                 layout="constrained", squeeze=False)
        panels = list(zip(columns, axes[0]))
        handles: dict[str, Line2D] = {}
        pols = policy_order(df["policy"])
        groups = sorted(df.groupby(["variant", "friction"], sort=False),
                        key=lambda kg: (frictions.index(kg[0][1]),
                                        pols.index(kg[1]["policy"].iloc[0]), kg[0][0]))
        for (variant, fr), g in groups:
            g = g.sort_values(axis)
            pol = g["policy"].iloc[0]
            colour = POLICY_STYLE.get(pol, dict(color="grey"))["color"]
            ls, marker = FRICTION_STYLES[frictions.index(fr) % len(FRICTION_STYLES)]
            if len(frictions) == 1:                  # one pair: the policy's own style
                ls = POLICY_STYLE.get(pol, dict(ls="-"))["ls"]
            n_var = len({v for v in df.loc[df["policy"] == pol, "variant"]})
            alpha = 1.0 if n_var == 1 or variant == pol else 0.65
            x = pd.to_numeric(g[axis], errors="coerce")
            label = variant if len(frictions) == 1 else f"{variant}, $\\mu$ = {fr}"
            for col, a in panels:
                a.plot(x, g[col], color=colour, ls=ls, marker=marker, ms=3, lw=1.1,
                       alpha=alpha, label=label, gid=f"sweep-{col}-{variant}-{fr}")
                # failures only: an empty set's 0 (cannot_hold, infeasible) is on the line
                bad = ~g["status"].isin(RESULT_STATUSES)
                if bad.any():
                    a.plot(x[bad], np.zeros(int(bad.sum())), ls="none", marker="x",
                           color=colour, ms=5)
            handles[label] = Line2D([], [], color=colour, ls=ls, marker=marker, ms=3, lw=1.1,
                                    alpha=alpha, label=label)
        for col, a in panels:
            a.set_ylabel(SWEEP_LABELS[col])
            if col == "hold_torque":
                a.axhline(1.0, color="k", lw=0.6, ls=":")
            a.set_xlabel(axis_label(axis))
            a.grid(alpha=0.3, lw=0.4)
            a.set_ylim(bottom=0)
        what = " and ".join(", ".join(SWEEP_TITLES[c] for c in columns).rsplit(", ", 1))
        fig.suptitle(f"{system}: {what} against {axis}"
                     + (f"\nheld fixed: {', '.join(fixed)}" if fixed else ""))
        # one column per friction pair (the legend fills columns first)
        ncol = len(frictions) if len(frictions) > 1 else min(3, len(handles))
        fig.legend(handles=list(handles.values()), loc="outside lower center",
                   ncol=max(ncol, 1), frameon=False)
    return fig


def axis_label(axis: str) -> str:
    units = {"object.mass": "kg", "object.inertia": "kg m$^2$"}
    if axis in units:
        return f"{axis} ({units[axis]})"
    if "q_deg" in axis or axis.endswith("normal_deg"):
        return f"{axis} (deg)"
    if "length" in axis or "point" in axis:
        return f"{axis} (m)"
    if "links.mass" in axis:
        return f"{axis} (kg)"
    if "torque_limit" in axis:
        return f"{axis} (N m)"
    return axis


def friction_heatmaps(grid: dict[str, pd.DataFrame], ratios: dict[str, pd.DataFrame],
                      title: str) -> plt.Figure:
    """Heat maps over (mu_1, mu_2): area per policy (``grid``: policy -> pivot table with
    index mu_1 and columns mu_2) and the given ratio tables."""
    panels = [(f"area, {p}", t, "viridis") for p, t in grid.items()] + \
             [(name, t, "RdYlBu") for name, t in ratios.items()]
    n = len(panels)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    with plt.rc_context(RC):
        fig, axes = plt.subplots(nrows, ncols, figsize=(2.5 * ncols + 0.6, 2.5 * nrows + 0.5),
                                 layout="constrained", squeeze=False)
        for a in axes.flat[n:]:
            a.set_visible(False)
        for a, (name, t, cmap) in zip(axes.flat, panels):
            vals = t.to_numpy(float)
            im = a.imshow(vals, origin="lower", cmap=cmap, aspect="auto")
            a.set_xticks(range(t.shape[1]), [f"{v:g}" for v in t.columns], rotation=45)
            a.set_yticks(range(t.shape[0]), [f"{v:g}" for v in t.index])
            a.set_xlabel(r"$\mu_2$")
            a.set_ylabel(r"$\mu_1$")
            a.set_title(name, fontsize=8)
            if vals.size <= 64:
                for (i, j), v in np.ndenumerate(vals):
                    if np.isfinite(v):
                        a.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=6.5,
                               color="white" if cmap == "viridis" and v < np.nanmean(vals) else "black")
            fig.colorbar(im, ax=a, shrink=0.85,
                         label=UNIT_AREA if name.startswith("area") else "ratio")
        fig.suptitle(title)
    return fig


#: hatches of a policy's second, third, ... variant in :func:`policy_bars` (the first: none)
VARIANT_HATCHES = ("//", "..", "xx", "\\\\", "++", "oo")


def policy_bars(table: pd.DataFrame, title: str) -> plt.Figure:
    """Grouped bars: area per friction pair (groups) and policy variant (bars; the policy
    and the options of :func:`variant_label` that ``table`` has as columns): the policy's
    colour, its second and further variants hatched; an area of 0 (an empty set) marked x."""
    fr = list(dict.fromkeys(table["friction"]))
    table = table.assign(_v=[variant_label(r) for _, r in table.iterrows()])
    policy_of = dict(zip(table["_v"], table["policy"]))
    variants = variant_order(table["_v"], table["policy"])
    w = 0.8 / max(len(variants), 1)
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(6.0 + 0.3 * max(0, len(variants) - 5), 3.0),
                               layout="constrained")
        for j, v in enumerate(variants):
            p = policy_of[v]
            k = [u for u in variants if policy_of[u] == p].index(v)
            g = table[table["_v"] == v].groupby("friction", sort=False)["area"].first()
            vals = [float(g.get(f, np.nan)) for f in fr]
            xb = np.arange(len(fr)) + (j - (len(variants) - 1) / 2) * w
            colour = POLICY_STYLE.get(p, {}).get("color", "grey")
            ax.bar(xb, vals, width=w, color=colour, label=v,
                   hatch=VARIANT_HATCHES[(k - 1) % len(VARIANT_HATCHES)] if k else None,
                   edgecolor="white" if k else None, linewidth=0)
            zero = np.asarray(vals) == 0          # an empty set: a bar of no height, marked
            ax.plot(xb[zero], np.zeros(int(zero.sum())), ls="none", marker="x", ms=6,
                    color=colour, clip_on=False)
        ax.set_xticks(range(len(fr)), [f"$\\mu$ = {f}" for f in fr])
        ax.set_ylabel(f"area ({UNIT_AREA})")
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3, lw=0.4)
        fig.legend(loc="outside right upper", frameon=False, title="policy")
    return fig


def save(fig: plt.Figure, out_dir: Path, stem: str) -> dict:
    """Save PNG (200 dpi) and PDF, close the figure; return {'png': path, 'pdf': path}."""
    out_dir.mkdir(parents=True, exist_ok=True)
    png, pdf = out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"
    fig.savefig(png, dpi=DPI, bbox_inches="tight", pad_inches=0.04)
    fig.savefig(pdf, bbox_inches="tight", pad_inches=0.04)
    plt.close(fig)
    return {"png": png, "pdf": pdf}
