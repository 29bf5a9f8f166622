"""The report of a sweep dataset: paper-style figures, sweep figures, tables and, for the
paper's dataset, the check of the paper's claims -- all read from the dataset; only the
boundary lines add points between the stored samples, from the case rebuilt from its stored
JSON (:mod:`pipeline.report.curves`). A spatial case (docs/method.md section 11) gets its
(ax, ay) section, its linear and angular sets in 3-D and its scene instead
(:mod:`pipeline.report.spatial`), and its sweeps plot the area, both volumes and the hold
torque.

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
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config.system import resolve_case
from pipeline.errors import DatasetError, InputError
from pipeline.report import figures as F
from pipeline.report import tables as T
from pipeline.report.bias import bias_section
from pipeline.report.claims import check_claims, is_paper_dataset
from pipeline.report.curves import (
    REFINE_MAX_POINTS,
    REFINE_TOL,
    REPRODUCE_RTOL,
    SQUEEZE_BIAS_RTOL,
    Curves,
)
from pipeline.report.document import (
    Banner,
    Block,
    BulletList,
    Figure,
    Heading,
    Paragraph,
    Preformatted,
    Table,
    Verdict,
    View3D,
)
from pipeline.report.html import render_html, render_markdown
from pipeline.report.load import LoadedDataset, load_dataset, provenance
from pipeline.report.scene import scene_figure
from pipeline.report.spatial import spatial_case_blocks
from pipeline.report.view3d import VIEW3D_POINTS, case_mesh, stored_mesh
from pipeline.storage import completeness_warning
from pipeline.storage.parquet import check_dir_name
from pipeline.storage.schema import DATASET_NAME_RE, EMPTY_STATUSES, MANIFEST, RESULT_STATUSES

__all__ = ["DatasetError", "build_report", "load_dataset"]

#: without a figures list in the config, at most this many case figures are drawn
MAX_AUTO_CASE_FIGURES = 12
#: the captions' words for the panels of a spatial system's sweep figure
SPATIAL_SWEEP_TEXT = {
    "area": "the area of the (a_x, a_y) section (m^2/s^4)",
    "volume_linear": "the volume of the linear set (m^3/s^6)",
    "volume_angular": "the volume of the angular set (rad^3/s^6)",
    "hold_torque": "the hold torque (dotted: the budget, 1)",
}


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-") or "x"


def _mu_match(v, mu) -> bool:
    try:
        return len(v) == len(mu) and bool(np.allclose(np.asarray(v, float), np.asarray(mu, float)))
    except (TypeError, ValueError):
        return False


def _figure_specs(ds: LoadedDataset, base: pd.DataFrame) -> tuple[list[dict], str]:
    specs = ds.report_section().get("figures") or []
    specs = [s for s in specs if isinstance(s, dict)]
    if specs:
        return specs, "config"
    out = []
    opts = T.option_cols(ds)          # (a policy's variants are figures of their own)
    for _, r in base.drop_duplicates(["system", "friction", "policy"] + opts).iterrows():
        out.append({"id": f"Case {len(out) + 1}", "system": r["system"],
                    "mu": list(r["mu_pair"]), "policy": r["policy"]} | {k: r[k] for k in opts})
        if len(out) >= MAX_AUTO_CASE_FIGURES:
            break
    return out, "auto"


def _match_spec(ds: LoadedDataset, spec: dict, base_mask: pd.Series) -> pd.DataFrame:
    c = ds.cases
    m = pd.Series(True, index=c.index)
    for key, val in spec.items():
        if key == "id":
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
        parts.append(f"alpha at a_x = a_y = 0 in [-{row['alpha_min']:.4g}, "
                     f"{row['alpha_max']:.4g}] rad/s^2")
    if pd.notna(row.get("r_min")):
        parts.append(f"radius {row['r_min']:.4g}-{row['r_max']:.4g} m/s^2")
    return "; ".join(parts)


def report_dir(data_dir, name: str, out_dir=None) -> Path:
    """The directory of a dataset's report: ``out_dir``, else reports/<name> (``name`` the
    dataset's, which must then be one safe path component: storage.schema.DATASET_NAME_RE).
    InputError if it is the dataset directory or inside it, or a name in it is too long
    (checked before anything is created)."""
    data = Path(data_dir).resolve()
    if out_dir is None:
        if not isinstance(name, str) or not DATASET_NAME_RE.match(name):
            raise DatasetError(f"{Path(data_dir) / MANIFEST}: the dataset's name {name!r} is "
                               f"not a safe directory name (letters, digits, '-' and '_'); "
                               f"give the report directory with --out")
        out = Path("reports") / name
    else:
        out = Path(out_dir)
    where = out.resolve()
    if where == data or data in where.parents:
        raise InputError(f"{out}: the report directory is the dataset directory {data_dir} "
                         f"or inside it; expected a directory outside the dataset")
    check_dir_name(out)
    return out


def build_report(data_dir, out_dir=None, *, progress: bool | None = None) -> Path:
    """Build the report of the dataset in ``data_dir``; return the output directory.

    ``progress``: a progress bar on stderr (tqdm) through the build's stages and figures;
    None (default) shows it when stderr is a terminal.

    Raises:
        DatasetError: ``data_dir`` is missing, not a dataset, or damaged.
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    ds = load_dataset(data_dir)
    out = report_dir(data_dir, ds.name, out_dir)
    fig_dir, tab_dir = out / "figures", out / "tables"
    try:
        fig_dir.mkdir(parents=True, exist_ok=True)
        tab_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the report directory: "
                         f"{exc.strerror or exc}") from None
    stages = ["tables", "case figures", "overlays", "comparison", "sweeps", "claims", "pages"]
    bar = tqdm(total=len(stages), desc=f"report {ds.name}", unit="stage", file=sys.stderr,
               disable=None if progress is None else not progress, dynamic_ncols=True)

    def stage(name: str) -> None:
        if bar.n or name != stages[0]:
            bar.update()
        bar.set_postfix_str(name)

    stage("tables")
    base_mask = ds.base_mask()
    ct, rt, pt = T.cases_table(ds), T.regions_table(ds), T.comparison_table(ds)
    files = {"cases": T.write_table(ct, tab_dir, "cases", "Cases"),
             "regions": T.write_table(rt, tab_dir, "regions", "Region pieces"),
             "comparison": T.write_table(pt, tab_dir, "policy_comparison", "Policy comparison")}
    curves = Curves(ds)
    stage("case figures")
    figures, notes = _case_figures_section(
        ds, base_mask, fig_dir, curves=curves,
        tick=lambda fid: bar.set_postfix_str(f"case figures: {fid}"))
    stage("overlays")
    blocks = (_completeness_banner(ds) + _intro_section(ds) + _failed_section(ds) + figures
              + _overlays_section(ds, base_mask, fig_dir, curves=curves))
    stage("comparison")
    blocks += _comparison_section(ds, pt, files["comparison"], fig_dir)
    stage("sweeps")
    sweeps = _sweep_section(ds, fig_dir)
    if sweeps:
        blocks += [Heading(2, "Sweeps")] + sweeps
    blocks += bias_section(ds, fig_dir)           # empty without gravity and motion
    stage("claims")
    if is_paper_dataset(ds):
        blocks += _claims_section(ds, out, tab_dir)
    stage("pages")
    blocks += _tables_section(ds, ct, rt, files)
    blocks += _provenance_section(ds, notes, elapsed=time.perf_counter() - t0)
    (out / "index.md").write_text(render_markdown(blocks, out))
    (out / "index.html").write_text(render_html(blocks, out, f"Report: {ds.name}"))
    bar.update()
    bar.close()
    return out


def _completeness_banner(ds: LoadedDataset) -> list[Block]:
    """A warning banner at the top when the dataset is incomplete (interrupted sweep)."""
    warning = completeness_warning(ds.manifest, root=ds.path)
    return [Banner(f"{warning}. This report shows only the {len(ds.cases)} cases written so "
                   f"far.")] if warning else []


def _intro_section(ds: LoadedDataset) -> list[Block]:
    n_ok = int((ds.cases["status"] == "ok").sum())
    n_empty, n_failed = len(ds.empty_cases), len(ds.failed_cases)
    counts = f"{n_ok} ok, " + (f"{n_empty} with an empty set, " if n_empty else "") + \
        f"{n_failed} failed"
    return [Heading(1, f"Report: dataset `{ds.name}`"),
            Paragraph(f"{len(ds.cases)} cases ({counts}) in "
                      f"{len(set(ds.cases['system']))} systems; dataset `{ds.path}`. "
                      "Everything below is read from the dataset, except the points that the "
                      "boundary lines add between the stored samples (see the figures)."),
            Paragraph("Units: accelerations a_x, a_y in m/s^2, angular acceleration alpha in "
                      "rad/s^2, areas of the alpha = 0 section in m^2/s^4, volumes in "
                      "m^2 rad/s^6; angles in degrees. Force-direction angles are measured "
                      "from +x, counter-clockwise.")] + ([Paragraph(
                "Spatial cases (docs/method.md section 11): u = (a_x, a_y, a_z, alpha_x, "
                "alpha_y, alpha_z); area of the (a_x, a_y) section at a_z = 0, alpha = 0 in "
                "m^2/s^4, volume of the linear set (alpha = 0) in m^3/s^6 and of the angular "
                "set (a = 0) in rad^3/s^6; no volume of the whole 6-D set (it mixes units).")]
                if ds.has_spatial else [])


def _status_table(ds: LoadedDataset, cases: pd.DataFrame, last: str) -> Table:
    """The cases' ids, system, friction, policy, options, status and column ``last``."""
    return Table(pd.DataFrame({"case_id": cases["case_id"], "system": cases["system"],
                               "friction": cases["friction"], "policy": cases["policy"]}
                              | {k: T.option_values(cases, k) for k in T.option_cols(ds)}
                              | {"status": cases["status"], last: cases[last]}
                              ).reset_index(drop=True))


def _failed_section(ds: LoadedDataset) -> list[Block]:
    """The failed cases (no result), then the cases with an empty set (a result: 0)."""
    failed, empty = ds.failed_cases, ds.empty_cases
    blocks = []
    if len(failed):
        blocks += [Heading(2, "Failed cases"),
                   Paragraph(f"{len(failed)} case(s) gave no result (status singular, "
                             "unbounded or error). They appear in the tables with their status "
                             "and empty numbers and are left out of every figure."),
                   _status_table(ds, failed, "message")]
    if len(empty):
        blocks += [Heading(2, "Cases with an empty set"),
                   Paragraph(f"{len(empty)} case(s) computed an empty acceleration set: "
                             "cannot_hold (the hold torque, the torque norm needed at zero "
                             "acceleration, exceeds 1) or infeasible (no admissible "
                             "distribution in any sampled direction). Their areas and volumes "
                             "are 0 in the tables; no boundary is drawn."),
                   _status_table(ds, empty, "hold_torque")]
    return blocks


def _refine_text(curves: Curves, case_ids) -> str:
    """The captions' account of how the boundaries of ``case_ids`` were drawn."""
    notes = {cid: curves.note(cid) for cid in case_ids}
    left = [f"`{cid}` ({n})" for cid, n in notes.items() if n]
    text = "" if len(left) == len(notes) else (
        f" Boundaries refined adaptively between the stored samples, within "
        f"{REFINE_TOL:g} of the panel width of the true curve.")
    if left:
        text += " Stored samples only for " + "; ".join(left) + "."
    return text


def _case_figures_section(ds: LoadedDataset, base_mask: pd.Series, fig_dir: Path, *,
                          curves: Curves, tick=lambda fid: None) -> tuple[list[Block], list[str]]:
    """The config's figures (or one per system, friction and policy), and the notes on the
    figures that were skipped; ``tick(figure id)`` is called before each figure."""
    base = ds.cases[base_mask]
    specs, origin = _figure_specs(ds, base[base["status"] == "ok"])
    notes: list[str] = []
    palette = F.RegionPalette()
    blocks: list[Block] = [
        Heading(2, "Paper-style figures" if origin == "config" else "Case figures"),
        Paragraph("Left: the alpha = 0 section in the (a_x, a_y) plane -- the boundary "
                  "(solid), the region wedges of force direction (shaded, labelled), the "
                  "friction cones drawn from the origin (edges at normal +- atan(mu)) and, "
                  "for the paper policies, the full ellipse of each piece (dashed; fitted "
                  "exactly to the piece's boundary samples). Right: the sections in the "
                  "(a_x, alpha) and (a_y, alpha) planes. The boundaries are drawn through "
                  "the stored samples and points added between them where the boundary "
                  "turns or changes piece: the case is rebuilt from the cases table's "
                  "`case` JSON (checked to reproduce every stored radius to "
                  f"{REPRODUCE_RTOL['planar']:g}; a spatial case's to {REPRODUCE_RTOL['spatial']:g}, "
                  f"{SQUEEZE_BIAS_RTOL:g} under min_squeeze with gravity or motion, whose exit "
                  "is determined to about 1e-5) and "
                  "its radial function refined until the drawn "
                  f"line is within {REFINE_TOL:g} of the panel's width of the true curve "
                  f"(at most {REFINE_MAX_POINTS} points a curve)."
                  + ("" if origin == "config" else
                     f" (The config lists no figures; one figure per system, friction "
                     f"and policy, at most {MAX_AUTO_CASE_FIGURES}.)"))]
    if (base["space"] == "spatial").any():
        blocks.append(Paragraph(
            "A spatial case (docs/method.md section 11) has instead: its (a_x, a_y) section "
            "at a_z = 0, alpha = 0 (from the stored `planar` samples, refined like a planar "
            "case's when the case is rebuilt), its linear set (alpha = 0) and angular set "
            "(a = 0) in 3-D as the surfaces through the stored `linear` and `angular` sphere "
            "samples (a static figure and two rotatable views, one scale on the three axes "
            "of each), and the scene of arms, object, contacts and cones, drawn from the case "
            "rebuilt from its stored JSON and the URDF texts the dataset holds -- or a note "
            "saying why it could not be rebuilt."))
    for spec in specs:
        fid = str(spec.get("id", "figure"))
        tick(fid)
        hit = _match_spec(ds, spec, base_mask)
        desc = ", ".join(f"{k}={v}" for k, v in spec.items() if k != "id")
        if not len(hit):
            notes.append(f"{fid}: no case matches ({desc}); skipped.")
            blocks.append(Paragraph(f"**{fid}**: no case in the dataset matches {desc}; "
                                    "skipped."))
            continue
        row = hit.iloc[0]
        if row["status"] == "ok" and row["space"] == "spatial":
            blocks += spatial_case_blocks(ds, row, fid, fig_dir, curves=curves, notes=notes,
                                          stem=_slug(fid))
            continue
        if row["status"] != "ok":
            notes.append(f"{fid}: case {row['case_id']} failed ({row['status']}); skipped.")
            blocks.append(Paragraph(f"**{fid}**: case `{row['case_id']}` has status "
                                    f"**{row['status']}** ({row['message'] or 'no message'}); "
                                    "no figure."))
            continue
        try:
            fig = F.case_figure(ds, row["case_id"], fid, palette=palette, curves=curves)
            paths = F.save(fig, fig_dir, _slug(fid))
        except Exception as exc:  # noqa: BLE001 - a figure must never break the report
            notes.append(f"{fid}: figure failed ({type(exc).__name__}: {exc}).")
            blocks.append(Paragraph(f"**{fid}**: the figure could not be drawn ({exc})."))
            continue
        more = f" ({len(hit)} matching cases, the first shown)" if len(hit) > 1 else ""
        cap = (f"{fid}. {row['system']}, {F.variant_label(row)}, mu = {row['friction']} (case "
               f"`{row['case_id']}`){more}: {_caption_numbers(row)}."
               + _refine_text(curves, [row["case_id"]]))
        blocks.append(Figure(paths["png"], cap, {"pdf": paths["pdf"]}))
        blocks += _scene_blocks(row, fid, fig_dir, notes)
        blocks += _view3d_block(ds, row, fid, palette, curves=curves)
    return blocks, notes


def _scene_blocks(row: pd.Series, fid: str, fig_dir: Path, notes: list[str]) -> list[Block]:
    """The scene of a case figure's case (its own small figure, next to the case figure);
    a failure is a note, never an error."""
    try:
        fig = scene_figure(resolve_case(row["spec"]), f"{fid}: the scene, mu = {row['friction']}")
        paths = F.save(fig, fig_dir, f"{_slug(fid)}-scene")
    except Exception as exc:  # noqa: BLE001 - a figure must never break the report
        notes.append(f"{fid}: scene failed ({type(exc).__name__}: {exc}).")
        return []
    cap = (f"{fid}, the scene: the arms (links from the forward kinematics of the stored "
           "postures), the object, the contact points and the friction cones (edges at the "
           "inward normal +- atan(mu)); lengths in m.")
    return [Figure(paths["png"], cap, {"pdf": paths["pdf"]})]


def _view3d_block(ds: LoadedDataset, row, fid: str, palette: F.RegionPalette, *,
                  curves: Curves) -> list[Block]:
    """The rotatable 3-D view of the case: recomputed along directions uniform in the
    scaled view when the case is rebuilt, else its stored spatial samples ([] without
    spatial samples)."""
    stored = stored_mesh(ds.boundary_of(row["case_id"], "spatial"), colour_of=palette.colour)
    if stored is None:
        return []
    case = curves.case(row["case_id"])
    if case is not None:
        mesh = case_mesh(case, scale=np.array(stored["scale"]), n=VIEW3D_POINTS,
                         colour_of=palette.colour)
        source = (f"{VIEW3D_POINTS} directions uniform in the scaled view (recomputed "
                  "from the rebuilt case; the dataset stores "
                  f"{len(stored['vertices'])} spatial samples)")
    else:
        mesh = stored
        source = (f"its {len(stored['vertices'])} stored spatial samples (Fibonacci-sphere "
                  f"directions; {curves.note(row['case_id'])})")
    sx, sy, sa = mesh["scale"]
    return [View3D(_slug(fid), mesh,
                   f"{fid} in 3-D: the boundary of the acceleration set through {source}, "
                   "triangulated as the convex hull of the unit sample directions, faces "
                   "coloured by region. Drag to rotate, wheel to zoom, double-click to "
                   f"reset. Each axis is scaled to the set's extent: a_x to {sx:.4g} m/s^2, "
                   f"a_y to {sy:.4g} m/s^2, alpha to {sa:.4g} rad/s^2.")]


def _overlays_section(ds: LoadedDataset, base_mask: pd.Series, fig_dir: Path, *,
                      curves: Curves) -> list[Block]:
    blocks: list[Block] = [
        Heading(2, "All policies, per system and friction pair"),
        Paragraph("The alpha = 0 boundaries of every policy of one system and friction pair. "
                  "optimal_force contains every force-balance policy; optimal_wrench is the "
                  "physically consistent capability set (docs/method.md section 5).")]
    for (system, fr), g in ds.cases[base_mask].groupby(["system", "friction"], sort=False):
        ok = g[g["status"] == "ok"]
        bad = g[g["status"] != "ok"]
        title = f"{system}, $\\mu$ = {fr}: all policies"
        if not len(ok):
            blocks.append(Paragraph(f"{system}, mu = {fr}: no ok case; no overlay."))
            continue
        ids = [cid for p in F.policy_order(ok["policy"])
               for cid in ok[ok["policy"] == p]["case_id"]]
        fig = F.overlay_figure(ds, ids, title, curves=curves)
        paths = F.save(fig, fig_dir, f"overlay-{_slug(system)}-{_slug(fr)}")
        cap = f"{system}, mu = {fr}: alpha = 0 boundaries of " + ", ".join(
            F.variant_label(r) for _, r in ok.set_index("case_id").loc[ids].iterrows()) + "."
        cap += _refine_text(curves, ids)
        if len(bad):
            empty = bad["status"].isin(EMPTY_STATUSES)
            why = ("empty set" if empty.all() else "failed" if not empty.any()
                   else "failed or empty set")
            cap += f" Not shown ({why}): " + ", ".join(
                f"{F.variant_label(r)} ({r['status']})" for _, r in bad.iterrows()) + "."
        blocks.append(Figure(paths["png"], cap, {"pdf": paths["pdf"]}))
    return blocks


def _comparison_section(ds: LoadedDataset, pt: pd.DataFrame, files: dict,
                        fig_dir: Path) -> list[Block]:
    """The policy comparison: per system a bar figure of its cases at the base value of
    every other sweep axis (:meth:`LoadedDataset.base_mask`; the caption names them), then
    the comparison table of every case."""
    base = ds.cases[ds.base_mask()]
    axes = T.axis_columns(ds)
    blocks: list[Block] = [
        Heading(2, "Policy comparison"),
        Paragraph("Area of the alpha = 0 section and volume of the 3-D set per system, "
                  "friction pair and policy (and each policy option that varies: the variants "
                  "of a policy are rows of their own and bars of their own, hatched), with "
                  "their ratios to optimal_force of the same system, friction and torque norm "
                  "(1 = as large as the optimal force distribution).")]
    for system, g in pt.groupby("system", sort=False):
        fixed = []
        for a in axes:              # the rows at the system's base case (bars: one per cell)
            vals = g[a].astype(str)
            if vals.nunique() > 1:
                keep = set(base.loc[base["system"] == system, a].map(T.axis_value).astype(str))
                g = g[vals.isin(keep)]
                fixed.append(f"{a} = {', '.join(sorted(keep))}")
        n_bars = len({F.variant_label(r) for _, r in g.iterrows()})
        if g["area"].notna().sum() and (g["friction"].nunique() > 1 or n_bars > 1):
            fig = F.policy_bars(g, f"{system}: area per policy")
            paths = F.save(fig, fig_dir, f"bars-{_slug(system)}")
            blocks.append(Figure(paths["png"], f"{system}: area of the alpha = 0 section per "
                                 "friction pair and policy"
                                 + (" variant" if n_bars > g["policy"].nunique() else "")
                                 + "." + (f" Held fixed: {'; '.join(fixed)}." if fixed else "")
                                 + (" An x at 0: an empty set (cannot_hold, "
                                    "infeasible)." if (g["area"] == 0).any() else ""),
                                 {"pdf": paths["pdf"]}))
    blocks.append(Table(pt, "Policy comparison", dict(files)))
    return blocks


def _claims_section(ds: LoadedDataset, out: Path, tab_dir: Path) -> list[Block]:
    """The paper's claims, each with its verdict and table; also written to ``claims.json``
    and ``tables/claims.*``."""
    blocks: list[Block] = [
        Heading(2, "The paper's claims"),
        Paragraph("Each claim of the paper's text (docs/method.md section 7), checked from the "
                  "stored results.")]
    rows = []
    for i, cl in enumerate(check_claims(ds), 1):
        blocks += [Heading(3, f"Claim {i}: {cl.key}"), Paragraph(cl.statement),
                   Verdict(cl.verdict, cl.summary)]
        if cl.table is not None and len(cl.table):
            stem = f"claim-{i}-{_slug(cl.key)}"
            paths = T.write_table(cl.table, tab_dir, stem, f"Claim {i}: {cl.key}")
            blocks.append(Table(cl.table, links={"csv": paths["csv"]}))
        rows.append({"claim": i, "key": cl.key, "verdict": cl.verdict,
                     "statement": cl.statement, "numbers": cl.summary})
    T.write_table(pd.DataFrame(rows), tab_dir, "claims", "Claims")
    (out / "claims.json").write_text(json.dumps(rows, indent=2))
    return blocks


def _tables_section(ds: LoadedDataset, ct: pd.DataFrame, rt: pd.DataFrame,
                    files: dict) -> list[Block]:
    cases = ct.drop(columns=["message"]) if not len(ds.failed_cases) else ct
    return [Heading(2, "Cases"),
            Paragraph("One row per case. alpha_min/alpha_max: the set reaches alpha = "
                      "-alpha_min and +alpha_max (rad/s^2); r_min/r_max: smallest and largest "
                      "radius of the alpha = 0 section (m/s^2); isotropy = r_min / r_max."
                      + (" Spatial cases: alpha_min/alpha_max along -+alpha_z; r_min/r_max "
                         "over the (a_x, a_y) section; volume_linear and volume_angular of "
                         "the linear and angular sets; volume is empty."
                         if ds.has_spatial else "")),
            Table(cases, "Cases", files["cases"]),
            Heading(2, "Region pieces"),
            Paragraph("One row per piece: a maximal arc of force direction with one region "
                      "and one realised force map (class A/B/C; pusher: the robot applying the "
                      "object force, or the class-C edge pair). ellipse_area is the area of the "
                      "piece's full ellipse (paper policies under the l2 norm only)."),
            Table(rt, "Region pieces", files["regions"], 60)]


def _provenance_section(ds: LoadedDataset, notes: list[str], *, elapsed: float) -> list[Block]:
    """Where the data comes from, the notes on skipped figures and the config; ``elapsed``
    (s) is the time the report took to build."""
    prov = provenance(ds)
    libs = ", ".join(f"{k} {v}" for k, v in sorted(prov["library_versions"].items())) or "unknown"
    blocks: list[Block] = [
        Heading(2, "Provenance"),
        BulletList([(f"dataset: `{prov['dataset']}` (name `{prov['name']}`, schema "
                     f"{prov['schema_version']}, complete: {prov['complete']})"),
                    f"config hash: `{prov['config_hash']}`",
                    f"pipeline version: {prov['package_version']}",
                    f"git commit: `{prov['git_commit']}` (dirty: {prov['git_dirty']})",
                    f"libraries: {libs}",
                    f"report built in {elapsed:.1f} s"])]
    if notes:
        blocks += [Heading(3, "Notes"), BulletList(notes)]
    if prov["config"]:
        blocks += [Heading(3, "Config"), Preformatted(prov["config"])]
    return blocks


def _sweep_section(ds: LoadedDataset, fig_dir: Path) -> list[Block]:
    """Figures of area/volume against each numeric sweep axis, and friction-grid heat maps."""
    blocks: list[Block] = []
    c = ds.cases
    axes = ds.numeric_axes()
    for axis in axes:
        others = [a for a in axes if a != axis]
        for system, g in c.groupby("system", sort=False):
            x = pd.to_numeric(g[axis], errors="coerce")
            if x.nunique() < 2:
                continue
            # the other numeric axes at their base value (or their most common one)
            m = pd.Series(True, index=g.index)
            fixed = []
            for o in others:
                bv = ds.base_value(str(system), o)
                col = pd.to_numeric(g[o], errors="coerce")
                if col.nunique() > 1:
                    hit = np.isclose(col, float(bv)) if bv is not None else None
                    if hit is None or not hit.any():
                        hit = col == col.mode().iloc[0]
                    m &= hit
                    fixed.append(f"{o} = {col[hit].iloc[0]:g}")
            g = g[m].copy()
            if g["friction"].nunique() > 3:
                keep = g["friction"].value_counts().index[0]
                g = g[g["friction"] == keep]
                fixed.append(f"mu = {keep}")
            nbad = int((~g["status"].isin(RESULT_STATUSES)).sum())
            nempty = int(g["status"].isin(EMPTY_STATUSES).sum())
            spatial = bool((g["space"] == "spatial").all())
            columns = tuple(k for k in F.SPATIAL_SWEEP if g[k].notna().any()) if spatial else None
            fig = F.sweep_figure(g, axis, system=str(system), fixed=fixed, columns=columns)
            paths = F.save(fig, fig_dir, f"sweep-{_slug(system)}-{_slug(axis)}")
            has_vol = bool(g["volume"].notna().any())
            what = (f"{system}: area of the alpha = 0 section"
                    + (" (left) and volume of the 3-D set (right)" if has_vol else ""))
            if spatial:
                what = (f"{system} (spatial): from left, "
                        + ", ".join(SPATIAL_SWEEP_TEXT[k] for k in columns))
            cap = (what + f" against {axis}; colour: policy, "
                   + ("line style and marker: friction pair" if g["friction"].nunique() > 1
                      else f"mu = {g['friction'].iloc[0]}") + ". "
                   + (f"Held fixed: {', '.join(fixed)}." if fixed
                      else "No other axis varies.")
                   + ("" if has_vol or spatial
                      else " No volume: the dataset has no spatial samples."))
            if nbad:
                cap += f" {nbad} failed case(s) are marked x at zero and leave gaps."
            if nempty:
                cap += (f" {nempty} case(s) with an empty set (cannot_hold, infeasible) are "
                        "drawn at 0.")
            blocks.append(Figure(paths["png"], cap, {"pdf": paths["pdf"]}))
    # friction grids: one per system (and torque norm, where it varies: a grid's cells
    # compare policies under one norm)
    ok = c[ds.base_mask() & (c["status"] == "ok")]
    by_norm = "torque_norm" in T.option_cols(ds)
    for key, g in ok.groupby(["system"] + (["torque_norm"] if by_norm else []), sort=False):
        key = key if isinstance(key, tuple) else (key,)
        system, norm = key[0], (key[1] if by_norm else None)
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
        under = f" (torque_norm {norm})" if norm is not None else ""
        fig = F.friction_heatmaps(grid, ratios, f"{system}{under}: area over the friction grid")
        paths = F.save(fig, fig_dir, f"friction-grid-{_slug(system)}"
                       + (f"-{_slug(str(norm))}" if norm is not None else ""))
        blocks.append(Figure(paths["png"], f"{system}{under}: area of the alpha = 0 section over "
                             "(mu_1, mu_2) per policy, and the ratios class_C / optimal_force "
                             "and optimal_wrench / optimal_force.", {"pdf": paths["pdf"]}))
    return blocks
