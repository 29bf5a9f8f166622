"""The report of a sweep dataset: paper-style figures, sweep figures, tables and, for the
paper's dataset, the check of the paper's claims -- all read from the dataset, never recomputed.

``build_report(data_dir, out_dir=None)`` writes into ``out_dir`` (default
``reports/<manifest name>/``)::

    index.md, index.html          # the walk-through; index.html is self-contained
    figures/*.png, figures/*.pdf  # PNG at 200 dpi and PDF of every figure
    tables/*.csv, *.md, *.tex     # cases, region pieces, policy comparison, claims

A missing or foreign dataset directory raises :class:`pipeline.errors.DatasetError`.
"""
from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import DatasetError
from pipeline.report.load import Dataset, load_dataset, provenance

__all__ = ["build_report", "load_dataset", "DatasetError"]

#: without a figures list in the config, at most this many case figures are drawn
MAX_AUTO_CASE_FIGURES = 12


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-") or "x"


def _mu_match(v, mu) -> bool:
    try:
        return len(v) == len(mu) and bool(np.allclose(np.asarray(v, float), np.asarray(mu, float)))
    except (TypeError, ValueError):
        return False


def _figure_specs(ds: Dataset, base: pd.DataFrame) -> tuple[list[dict], str]:
    specs = ds.report_section().get("figures") or []
    specs = [s for s in specs if isinstance(s, dict)]
    if specs:
        return specs, "config"
    out = []
    for _, r in base.drop_duplicates(["system", "friction", "policy"]).iterrows():
        out.append({"id": f"Case {len(out) + 1}", "system": r["system"],
                    "mu": list(r["mu_pair"]), "policy": r["policy"]})
        if len(out) >= MAX_AUTO_CASE_FIGURES:
            break
    return out, "auto"


def _match_spec(ds: Dataset, spec: dict, base_mask: pd.Series) -> pd.DataFrame:
    c = ds.cases
    m = pd.Series(True, index=c.index)
    for key, val in spec.items():
        if key in ("id", "title", "caption"):
            continue
        if key == "mu":
            m &= c["mu_pair"].map(lambda v: _mu_match(v, val))
        elif key in c.columns:
            m &= c[key].map(lambda v: _mu_match(v, val) if isinstance(val, list)
                            else (str(v) == str(val) or _mu_match([v], [val])
                                  if not isinstance(v, (list, np.ndarray)) else False))
    hit = c[m]
    if len(hit) > 1:
        pref = hit[base_mask.loc[hit.index]]
        if len(pref):
            hit = pref
    return hit


def _caption_numbers(row) -> str:
    parts = []
    if pd.notna(row["area"]):
        parts.append(f"area {row['area']:.4g} m^2/s^4")
    if pd.notna(row.get("volume")):
        parts.append(f"volume {row['volume']:.4g} m^2 rad/s^6")
    if pd.notna(row.get("alpha_max")):
        parts.append(f"alpha in [-{row['alpha_min']:.4g}, {row['alpha_max']:.4g}] rad/s^2")
    if pd.notna(row.get("r_min")):
        parts.append(f"radius {row['r_min']:.4g}-{row['r_max']:.4g} m/s^2")
    return "; ".join(parts)


def build_report(data_dir, out_dir=None) -> Path:
    """Build the report of the dataset in ``data_dir``; return the output directory.

    Raises:
        DatasetError: ``data_dir`` is missing, not a dataset, or damaged.
    """
    from pipeline.report import figures as F
    from pipeline.report import tables as T
    from pipeline.report.claims import check_claims, is_paper_dataset
    from pipeline.report.html import render_html, render_markdown

    t0 = time.perf_counter()
    ds = load_dataset(data_dir)
    out = Path(out_dir) if out_dir is not None else Path("reports") / ds.name
    fig_dir, tab_dir = out / "figures", out / "tables"
    fig_dir.mkdir(parents=True, exist_ok=True)
    tab_dir.mkdir(parents=True, exist_ok=True)
    prov = provenance(ds)
    base_mask = ds.base_mask()
    base = ds.cases[base_mask]
    base_ok = base[base["status"] == "ok"]
    blocks: list = []
    notes: list[str] = []

    n_ok = int((ds.cases["status"] == "ok").sum())
    blocks += [("h", 1, f"Report: dataset `{ds.name}`"),
               ("p", f"{len(ds.cases)} cases ({n_ok} ok, {len(ds.cases) - n_ok} failed) in "
                     f"{len(set(ds.cases['system']))} systems; dataset `{ds.path}`. "
                     "Everything below is read from the dataset; nothing is recomputed."),
               ("p", "Units: accelerations a_x, a_y in m/s^2, angular acceleration alpha in "
                     "rad/s^2, areas of the alpha = 0 section in m^2/s^4, volumes in "
                     "m^2 rad/s^6; angles in degrees. Force-direction angles are measured from "
                     "+x, counter-clockwise.")]

    # ---------------------------------------------------------------- failed cases
    failed = ds.failed_cases
    if len(failed):
        ft = pd.DataFrame({"case_id": failed["case_id"], "system": failed["system"],
                           "friction": failed["friction"], "policy": failed["policy"],
                           "status": failed["status"], "message": failed["message"]})
        blocks += [("h", 2, "Failed cases"),
                   ("p", f"{len(failed)} case(s) did not produce a set (status != ok). They "
                         "appear in the tables with their status and are left out of every "
                         "figure."),
                   ("table", ft.reset_index(drop=True), "", {}, None)]

    # ---------------------------------------------------------------- case figures
    specs, origin = _figure_specs(ds, base_ok)
    blocks.append(("h", 2, "Paper-style figures" if origin == "config" else "Case figures"))
    blocks.append(("p", "Left: the alpha = 0 section in the (a_x, a_y) plane -- the boundary "
                        "(solid), the region wedges of force direction (shaded, labelled), the "
                        "friction cones drawn from the origin (edges at normal +- atan(mu)) and, "
                        "for the paper policies, the full ellipse of each piece (dashed; fitted "
                        "exactly to the piece's boundary samples). Right: the sections in the "
                        "(a_x, alpha) and (a_y, alpha) planes."
                        + ("" if origin == "config" else
                           f" (The config lists no figures; one figure per system, friction "
                           f"and policy, at most {MAX_AUTO_CASE_FIGURES}.)")))
    for spec in specs:
        fid = str(spec.get("id", "figure"))
        hit = _match_spec(ds, spec, base_mask)
        desc = ", ".join(f"{k}={v}" for k, v in spec.items() if k != "id")
        if not len(hit):
            notes.append(f"{fid}: no case matches ({desc}); skipped.")
            blocks.append(("p", f"**{fid}**: no case in the dataset matches {desc}; skipped."))
            continue
        row = hit.iloc[0]
        if row["status"] != "ok":
            notes.append(f"{fid}: case {row['case_id']} failed ({row['status']}); skipped.")
            blocks.append(("p", f"**{fid}**: case `{row['case_id']}` has status "
                                f"**{row['status']}** ({row['message'] or 'no message'}); "
                                "no figure."))
            continue
        try:
            fig = F.case_figure(ds, row["case_id"], fid)
            paths = F.save(fig, fig_dir, _slug(fid))
        except Exception as exc:  # noqa: BLE001 - a figure must never break the report
            notes.append(f"{fid}: figure failed ({type(exc).__name__}: {exc}).")
            blocks.append(("p", f"**{fid}**: the figure could not be drawn ({exc})."))
            continue
        more = f" ({len(hit)} matching cases, the first shown)" if len(hit) > 1 else ""
        cap = (f"{fid}. {row['system']}, {row['policy']}, mu = {row['friction']} (case "
               f"`{row['case_id']}`){more}: {_caption_numbers(row)}.")
        blocks.append(("fig", paths["png"], cap, {"pdf": paths["pdf"]}))

    # ---------------------------------------------------------------- overlays
    blocks += [("h", 2, "All policies, per system and friction pair"),
               ("p", "The alpha = 0 boundaries of every policy of one system and friction pair. "
                     "optimal_force contains every force-balance policy; optimal_wrench is the "
                     "physically consistent capability set (method.md section 5).")]
    for (system, fr), g in base.groupby(["system", "friction"], sort=False):
        ok = g[g["status"] == "ok"]
        bad = g[g["status"] != "ok"]
        title = f"{system}, $\\mu$ = {fr}: all policies"
        if not len(ok):
            blocks.append(("p", f"{system}, mu = {fr}: no ok case; no overlay."))
            continue
        ids = [cid for p in F.policy_order(ok["policy"]) for cid in ok[ok["policy"] == p]["case_id"]]
        fig = F.overlay_figure(ds, ids, title)
        paths = F.save(fig, fig_dir, f"overlay-{_slug(system)}-{_slug(fr)}")
        cap = f"{system}, mu = {fr}: alpha = 0 boundaries of " + ", ".join(
            F.variant_label(r) for _, r in ok.set_index("case_id").loc[ids].iterrows()) + "."
        if len(bad):
            cap += " Not shown (failed): " + ", ".join(
                f"{r['policy']} ({r['status']})" for _, r in bad.iterrows()) + "."
        blocks.append(("fig", paths["png"], cap, {"pdf": paths["pdf"]}))

    # ---------------------------------------------------------------- tables
    ct = T.cases_table(ds)
    rt = T.regions_table(ds)
    pt = T.comparison_table(ds)
    tp = {"cases": T.write_table(ct, tab_dir, "cases", "Cases"),
          "regions": T.write_table(rt, tab_dir, "regions", "Region pieces"),
          "comparison": T.write_table(pt, tab_dir, "policy_comparison", "Policy comparison")}

    # ---------------------------------------------------------------- policy comparison
    blocks += [("h", 2, "Policy comparison"),
               ("p", "Area of the alpha = 0 section and volume of the 3-D set per system, "
                     "friction pair and policy, with their ratios to optimal_force of the same "
                     "system and friction (1 = as large as the optimal force distribution).")]
    for system, g in pt.groupby("system", sort=False):
        if g["area"].notna().sum() and (g["friction"].nunique() > 1 or g["policy"].nunique() > 1):
            fig = F.policy_bars(g, f"{system}: area per policy")
            paths = F.save(fig, fig_dir, f"bars-{_slug(system)}")
            blocks.append(("fig", paths["png"], f"{system}: area of the alpha = 0 section per "
                                                 "friction pair and policy.", {"pdf": paths["pdf"]}))
    blocks.append(("table", pt, "Policy comparison", {k: v for k, v in tp["comparison"].items()},
                   None))

    # ---------------------------------------------------------------- sweeps
    sweep_blocks = _sweep_section(ds, F, fig_dir)
    if sweep_blocks:
        blocks += [("h", 2, "Sweeps")] + sweep_blocks

    # ---------------------------------------------------------------- claims
    claims_rows = []
    if is_paper_dataset(ds):
        claims = check_claims(ds)
        blocks += [("h", 2, "The paper's claims"),
                   ("p", "Each claim of the paper's text (method.md section 7), checked from the "
                         "stored results.")]
        for i, cl in enumerate(claims, 1):
            blocks += [("h", 3, f"Claim {i}: {cl.key}"), ("p", cl.statement),
                       ("verdict", cl.verdict, cl.summary)]
            if cl.table is not None and len(cl.table):
                stem = f"claim-{i}-{_slug(cl.key)}"
                tpaths = T.write_table(cl.table, tab_dir, stem, f"Claim {i}: {cl.key}")
                blocks.append(("table", cl.table, "", {"csv": tpaths["csv"]}, None))
            claims_rows.append({"claim": i, "key": cl.key, "verdict": cl.verdict,
                                "statement": cl.statement, "numbers": cl.summary})
        T.write_table(pd.DataFrame(claims_rows), tab_dir, "claims", "Claims")
        (out / "claims.json").write_text(json.dumps(claims_rows, indent=2))

    # ---------------------------------------------------------------- tables inline
    blocks += [("h", 2, "Cases"),
               ("p", "One row per case. alpha_min/alpha_max: the set reaches alpha = -alpha_min "
                     "and +alpha_max (rad/s^2); r_min/r_max: smallest and largest radius of the "
                     "alpha = 0 section (m/s^2); isotropy = r_min / r_max."),
               ("table", ct.drop(columns=["message"]) if not len(failed) else ct, "Cases",
                tp["cases"], None),
               ("h", 2, "Region pieces"),
               ("p", "One row per piece: a maximal arc of force direction with one region and "
                     "one realised force map (class A/B/C; pusher: the robot applying the object "
                     "force, or the class-C edge pair). ellipse_area is the area of the piece's "
                     "full ellipse (paper policies under the l2 norm only)."),
               ("table", rt, "Region pieces", tp["regions"], 60)]

    # ---------------------------------------------------------------- provenance
    libs = ", ".join(f"{k} {v}" for k, v in sorted(prov["library_versions"].items())) or "unknown"
    blocks += [("h", 2, "Provenance"),
               ("list", [f"dataset: `{prov['dataset']}` (name `{prov['name']}`, schema "
                         f"{prov['schema_version']}, complete: {prov['complete']})",
                         f"config hash: `{prov['config_hash']}`",
                         f"pipeline version: {prov['package_version']}",
                         f"git commit: `{prov['git_commit']}` (dirty: {prov['git_dirty']})",
                         f"libraries: {libs}",
                         f"report built in {{BUILD_TIME}} s"])]
    if notes:
        blocks += [("h", 3, "Notes"), ("list", notes)]
    if prov["config"]:
        blocks += [("h", 3, "Config"), ("pre", prov["config"])]

    elapsed = time.perf_counter() - t0
    blocks = [_fill_time(b, elapsed) for b in blocks]
    (out / "index.md").write_text(render_markdown(blocks, out))
    (out / "index.html").write_text(render_html(blocks, out, f"Report: {ds.name}"))
    return out


def _fill_time(block, elapsed: float):
    if block[0] == "list":
        return ("list", [x.replace("{BUILD_TIME}", f"{elapsed:.1f}") for x in block[1]])
    return block


def _sweep_section(ds: Dataset, F, fig_dir: Path) -> list:
    """Figures of area/volume against each numeric sweep axis, and friction-grid heat maps."""
    blocks: list = []
    c = ds.cases
    axes = ds.numeric_axes()
    for axis in axes:
        others = [a for a in axes if a != axis]
        for system, g in c.groupby("system", sort=False):
            x = pd.to_numeric(g[axis], errors="coerce")
            if x.nunique() < 2:
                continue
            # the other numeric axes at their base value
            m = pd.Series(True, index=g.index)
            for o in others:
                bv = ds.base_value(str(system), o)
                col = pd.to_numeric(g[o], errors="coerce")
                if col.nunique() > 1:
                    hit = np.isclose(col, float(bv)) if bv is not None else None
                    if hit is None or not hit.any():
                        hit = col == col.mode().iloc[0]
                    m &= hit
            g = g[m].copy()
            nfr = g["friction"].nunique()
            if nfr > 3:
                keep = g["friction"].value_counts().index[0]
                g = g[g["friction"] == keep]
                nfr = 1
            g["series"] = [p if nfr == 1 else f"{p}, mu = {f}"
                           for p, f in zip(g["policy"], g["friction"])]
            nbad = int((g["status"] != "ok").sum())
            fig = F.sweep_figure(g, axis, f"{system}: area and volume against {axis}")
            paths = F.save(fig, fig_dir, f"sweep-{_slug(system)}-{_slug(axis)}")
            cap = f"{system}: area (and volume) against {axis}, per policy."
            if nbad:
                cap += f" {nbad} failed case(s) are marked x at zero and leave gaps."
            blocks.append(("fig", paths["png"], cap, {"pdf": paths["pdf"]}))
    # friction grids
    ok = c[ds.base_mask() & (c["status"] == "ok")]
    for system, g in ok.groupby("system", sort=False):
        mus = g["mu_pair"].map(tuple)
        if not len(mus) or any(len(m) != 2 for m in mus):
            continue
        pairs = set(mus)
        m1 = sorted({m[0] for m in pairs})
        m2 = sorted({m[1] for m in pairs})
        if len(pairs) < 4 or len(m1) < 2 or len(m2) < 2 or len(pairs) < 0.5 * len(m1) * len(m2):
            continue
        g = g.assign(mu_1=[m[0] for m in mus], mu_2=[m[1] for m in mus])
        grid = {}
        for p in F.policy_order(g["policy"]):
            h = g[g["policy"] == p]
            grid[p] = h.pivot_table(index="mu_1", columns="mu_2", values="area", aggfunc="first")
        ratios = {}
        ref = grid.get("optimal_force")
        if ref is not None:
            for num in ("class_C", "optimal_wrench"):
                if num in grid:
                    ratios[f"{num} / optimal_force"] = (grid[num] / ref).reindex(
                        index=ref.index, columns=ref.columns)
        fig = F.friction_heatmaps(grid, ratios, f"{system}: area over the friction grid")
        paths = F.save(fig, fig_dir, f"friction-grid-{_slug(system)}")
        blocks.append(("fig", paths["png"], f"{system}: area of the alpha = 0 section over "
                       "(mu_1, mu_2) per policy, and the ratios class_C / optimal_force and "
                       "optimal_wrench / optimal_force.", {"pdf": paths["pdf"]}))
    return blocks
