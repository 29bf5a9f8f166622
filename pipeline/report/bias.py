"""The report's gravity-and-motion section (docs/method.md section 10), for datasets with
biased cases: per system, the alpha = 0 boundaries under each gravity vector (how the set
shifts and changes size), and the hold torque and the area across the sweep of gravity and spin.
Everything is read from the dataset (cases, boundary), never recomputed.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.report import figures as F
from pipeline.report import tables as T
from pipeline.report.document import Block, Figure, Heading, Paragraph, Table
from pipeline.report.load import LoadedDataset


def _gravity(spec: dict) -> tuple[float, float]:
    g = spec.get("gravity") or (0.0, 0.0)
    return float(g[0]), float(g[1])


def _velocity(spec: dict) -> tuple[float, float, float]:
    v = (spec.get("object") or {}).get("velocity") or (0.0, 0.0, 0.0)
    return float(v[0]), float(v[1]), float(v[2])


def bias_frame(ds: LoadedDataset) -> pd.DataFrame:
    """The planar cases with their gravity (gx, gy), its size |g| and direction g_deg (deg,
    NaN for g = 0), the object's twist (vx, vy, omega), a label for each, and the policy
    variant (:func:`~pipeline.report.figures.variant_label`: the policy and its options that
    differ from their defaults, such as the torque norm). (Spatial cases' hold torques are in
    their sweep figures and tables, docs/method.md section 11.)"""
    c = ds.cases[ds.cases["space"] == "planar"].copy()
    g = np.array([_gravity(s) for s in c["spec"]]).reshape(-1, 2)
    v = np.array([_velocity(s) for s in c["spec"]]).reshape(-1, 3)
    c["gx"], c["gy"] = g[:, 0], g[:, 1]
    c["g_norm"] = np.hypot(g[:, 0], g[:, 1])
    c["g_deg"] = np.where(c["g_norm"] > 0, np.rad2deg(np.arctan2(g[:, 1], g[:, 0])), np.nan)
    c["vx"], c["vy"], c["omega"] = v[:, 0], v[:, 1], v[:, 2]
    c["gravity_label"] = [f"g = ({a:g}, {b:g})" for a, b in g]
    c["variant"] = [F.variant_label(r) for _, r in c.iterrows()]
    c["hold_torque"] = pd.to_numeric(c["hold_torque"], errors="coerce")
    return c


def is_bias_axis(axis: str) -> bool:
    """Whether sweep axis ``axis`` sets the gravity or the object's velocity (the section's
    own axes: gravity, gravity.1, object.velocity, object.velocity.2, ...)."""
    return axis.split(".")[0] == "gravity" or axis.split(".")[:2] == ["object", "velocity"]


def has_bias(ds: LoadedDataset) -> bool:
    """Whether any planar case of the dataset has gravity or an object velocity."""
    c = bias_frame(ds)
    return bool(((c["g_norm"] > 0) | (c[["vx", "vy", "omega"]].abs().sum(axis=1) > 0)).any())


def _boundaries_figure(ds: LoadedDataset, g: pd.DataFrame, title: str) -> plt.Figure:
    """One panel per policy variant: the alpha = 0 boundary of every gravity vector (at the
    twist group g holds), with an arrow of the gravity direction in the legend colour."""
    pols = F.variant_order(g["variant"], g["policy"])
    labels = list(dict.fromkeys(g.sort_values(["g_norm", "g_deg"])["gravity_label"]))
    cycle = iter(plt.cm.tab10(np.arange(10)))
    colours = ["black" if lab == "g = (0, 0)" else next(cycle, "grey") for lab in labels]
    with plt.rc_context(F.RC):
        fig, axes = plt.subplots(1, len(pols), figsize=(2.4 * len(pols) + 1.4, 2.8),
                                 squeeze=False, layout="constrained")
        for ax, pol in zip(axes[0], pols):
            h = g[g["variant"] == pol]
            for lab, col in zip(labels, colours):
                row = h[h["gravity_label"] == lab]
                if row.empty:
                    continue
                r = row.iloc[0]
                b = ds.boundary_of(r["case_id"], "planar")
                if r["status"] != "ok" or b.empty:
                    ax.plot([0], [0], "x", color=col, ms=5)
                    continue
                b = b.sort_values("k")
                ax.plot(np.append(b["ax"], b["ax"].iloc[0]), np.append(b["ay"], b["ay"].iloc[0]),
                        color=col, lw=0.9, label=lab)
                if r["g_norm"] > 0:
                    scale = 0.3 * float(np.max(np.hypot(b["ax"], b["ay"])))
                    ax.annotate("", xy=(scale * r["gx"] / r["g_norm"], scale * r["gy"] / r["g_norm"]),
                                xytext=(0, 0), arrowprops=dict(arrowstyle="->", color=col, lw=0.8))
            ax.plot([0], [0], "k+", ms=4)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(pol.replace(" (", "\n("))      # a variant's options on a line of their own
            ax.set_xlabel(f"$a_x$ ({F.UNIT_A})")
            ax.grid(alpha=0.3, lw=0.4)
        axes[0][0].set_ylabel(f"$a_y$ ({F.UNIT_A})")
        # every panel's lines (the first panel's case may have failed and drawn none)
        legend = {}
        for ax in axes[0]:
            for handle, name in zip(*ax.get_legend_handles_labels()):
                legend.setdefault(name, handle)
        names = [lab for lab in labels if lab in legend]
        fig.legend([legend[n] for n in names], names, loc="outside right upper", frameon=False,
                   title="gravity (m/s$^2$)")
        fig.suptitle(title)
    return fig


def gravity_ticks(g: pd.DataFrame) -> tuple[pd.Series, list[str], str]:
    """The x positions of :func:`_sweep_figure`: one per distinct gravity vector of ``g``
    (a :func:`bias_frame`), g = 0 first, then by direction and size. Returns (x per row,
    tick names, axis label): the directions in degrees where every nonzero vector has one
    size, else the vectors themselves (two sizes along one direction would share a tick)."""
    key = list(zip(g["gx"].round(9), g["gy"].round(9)))
    rows = g.assign(_key=key)
    vec = rows.drop_duplicates("_key")
    vec = vec.assign(_zero=vec["g_norm"] == 0).sort_values(["_zero", "g_deg", "g_norm"],
                                                           ascending=[False, True, True])
    pos = {k: i for i, k in enumerate(vec["_key"])}
    one_size = vec.loc[vec["g_norm"] > 0, "g_norm"].round(9).nunique() <= 1
    if one_size:
        names = ["none" if r["g_norm"] == 0 else f"{r['g_deg']:g}" for _, r in vec.iterrows()]
        label = "gravity direction (deg from +x; none: g = 0)"
    else:
        names = [f"({r['gx']:g}, {r['gy']:g})" for _, r in vec.iterrows()]
        label = "gravity vector (m/s$^2$)"
    return rows["_key"].map(pos).astype(float), names, label


def _sweep_figure(g: pd.DataFrame, title: str) -> plt.Figure:
    """Hold torque (left) and area (right) at each gravity vector (:func:`gravity_ticks`),
    one line per policy variant (the policy's colour; a marker per variant of one policy)
    and spin (line style)."""
    x, names, xlabel = gravity_ticks(g)
    g = g.assign(x=x)
    spins = sorted(g["omega"].unique())
    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "D", "v"]
    with plt.rc_context(F.RC):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(8.0, 3.0), layout="constrained")
        seen: dict[str, int] = {}
        for pol in F.variant_order(g["variant"], g["policy"]):
            policy = g.loc[g["variant"] == pol, "policy"].iloc[0]
            col = F.POLICY_STYLE.get(policy, {}).get("color", "grey")
            mk = markers[seen.get(policy, 0) % len(markers)]
            seen[policy] = seen.get(policy, 0) + 1
            for k, om in enumerate(spins):
                h = g[(g["variant"] == pol) & (g["omega"] == om)].sort_values("x")
                lab = f"{pol}, $\\omega$ = {om:g}" if len(spins) > 1 else pol
                a1.plot(h["x"], h["hold_torque"], styles[k % 4], color=col, marker=mk, ms=3,
                        lw=0.9, label=lab)
                a2.plot(h["x"], h["area"].fillna(0.0), styles[k % 4], color=col, marker=mk,
                        ms=3, lw=0.9)
        for ax in (a1, a2):
            ax.set_xticks(range(len(names)), names)
            ax.set_xlabel(xlabel)
            ax.grid(alpha=0.3, lw=0.4)
        a1.axhline(1.0, color="k", lw=0.6, ls=":")
        a1.set_ylabel("hold torque (share of the budget)")
        a2.set_ylabel(f"area ({F.UNIT_AREA})")
        fig.legend(loc="outside right upper", frameon=False, fontsize=7)
        fig.suptitle(title)
    return fig


def bias_section(ds: LoadedDataset, fig_dir: Path) -> list[Block]:
    """The section's blocks (empty when no case has gravity or motion)."""
    from pipeline.report import _slug  # the report's file-name stems (no import cycle)

    if not has_bias(ds):
        return []
    c = bias_frame(ds)
    # the figures draw one case per policy variant, gravity and spin: the other sweep axes
    # held at their base value and one friction pair per system (else a line ran through
    # the cases of every posture or friction at one gravity direction, and a panel drew the
    # first of them); the table keeps every case, with those axes as columns
    base = ds.base_mask(free=is_bias_axis).loc[c.index]
    held = [a for a in T.axis_columns(ds) if not is_bias_axis(a)]
    blocks: list[Block] = [
        Heading(2, "Gravity and motion"),
        Paragraph("With gravity or a moving object the torques have a part that does not depend "
                  "on the acceleration: the **hold torque** is the policy's torque norm at zero "
                  "acceleration (the share of the budget spent just to hold the object; above 1 "
                  "the status is `cannot_hold`), and each radius is the first exit along its "
                  "direction, so the set shifts off the origin and changes size "
                  "(docs/method.md section 10)."),
    ]
    counts = c["status"].value_counts()
    if counts.get("cannot_hold", 0):
        blocks.append(Paragraph(f"{int(counts['cannot_hold'])} case(s) cannot hold their object "
                                "(hold torque > 1): radius, area and volume 0."))
    for system, g in c[base].groupby("system", sort=False):
        fixed = [f"{a} = {T.fmt(T.axis_value(g[a].iloc[0]))}" for a in held
                 if c.loc[c["system"] == system, a].astype(str).nunique() > 1]
        if g["friction"].nunique() > 1:
            g = g[g["friction"] == g["friction"].iloc[0]]
            fixed.append(f"mu = {g['friction'].iloc[0]}")
        held_text = f" Held fixed: {', '.join(fixed)}." if fixed else ""
        base_spin = g.loc[(g["omega"] - 0).abs().idxmin(), "omega"]
        still = g[g["omega"] == base_spin]
        fig = _boundaries_figure(ds, still, f"{system}: alpha = 0 boundary per gravity vector "
                                 f"($\\omega$ = {base_spin:g} rad/s)")
        paths = F.save(fig, fig_dir, f"bias-boundaries-{_slug(system)}")
        blocks.append(Figure(paths["png"], f"{system}: the alpha = 0 section of every policy "
                             "under each gravity vector (arrows from the origin +: its direction; "
                             "black: no gravity). Gravity helps accelerations along its pull, "
                             "so the set shifts that way; the torque spent on holding and the "
                             "moved friction cones change its size." + held_text,
                             {"pdf": paths["pdf"]}))
        fig = _sweep_figure(g, f"{system}: hold torque and area across the sweep")
        paths = F.save(fig, fig_dir, f"bias-hold-{_slug(system)}")
        blocks.append(Figure(paths["png"], f"{system}: hold torque (dotted line: the budget) and "
                             "area of the alpha = 0 section at each gravity vector (by its "
                             "direction where all have one size), per policy (colour; a marker "
                             "per variant) and object spin (line style); an area of 0 is a case "
                             "that cannot hold its object." + held_text, {"pdf": paths["pdf"]}))
    for a in held:
        c[a] = c[a].map(T.axis_value)
    table = (c[["system", "friction"] + held + ["variant", "gravity_label", "omega", "status",
                                                 "hold_torque", "area"]]
             .rename(columns={"variant": "policy", "gravity_label": "gravity",
                              "omega": "omega (rad/s)"}))
    blocks.append(Table(table.reset_index(drop=True), "Hold torque and area per biased case",
                        max_rows=40))
    return blocks

