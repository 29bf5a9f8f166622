"""Report tables (CSV, Markdown, LaTeX, HTML) from the dataset.

- :func:`cases_table`: one row per case (system, friction, policy, sweep axes, status, area,
  volume, alpha range, smallest and largest alpha = 0 radius, isotropy r_min / r_max).
- :func:`regions_table`: one row per piece of every case (region, arc, class, pusher, area).
- :func:`comparison_table`: area and volume per system x friction x (other axes) x policy with
  the ratios to optimal_force of the same system, friction, axes and torque norm.

The policy options (``class_b_squeeze``, ``class_b_pusher``, ``torque_norm``) that differ
between a dataset's cases are columns of every table, so that the variants of one policy are
told apart; a ratio to optimal_force is always to optimal_force under the same torque norm (a
set under another norm is bounded by other torque limits, not a larger distribution's set).
"""
from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.report.figures import policy_order
from pipeline.report.load import OPTION_AXES, LoadedDataset
from pipeline.storage.schema import RESULT_STATUSES

UNITS = {
    "area": "m^2/s^4", "volume": "m^2 rad/s^6", "alpha_min": "rad/s^2", "alpha_max": "rad/s^2",
    "r_min": "m/s^2", "r_max": "m/s^2", "ellipse_area": "m^2/s^4",
    "theta_start_deg": "deg", "theta_end_deg": "deg",
    "volume_linear": "m^3/s^6", "volume_angular": "rad^3/s^6",
}
#: the columns a dataset with spatial cases adds to the tables (docs/method.md section 11)
SPATIAL_COLUMNS = ("volume_linear", "volume_angular")



def axis_columns(ds: LoadedDataset) -> list[str]:
    """Other sweep axes that vary somewhere (shown as columns)."""
    out = []
    for a in ds.other_axes():
        col = ds.cases[a].map(lambda v: tuple(v) if isinstance(v, (list, np.ndarray)) else v)
        if col.astype(str).nunique() > 1:
            out.append(a)
    return out


def option_cols(ds: LoadedDataset) -> list[str]:
    """The policy options (:data:`~pipeline.report.load.OPTION_AXES`) whose value differs
    between the dataset's cases, in that order."""
    return [k for k in OPTION_AXES
            if k in ds.cases.columns and ds.cases[k].astype(str).nunique() > 1]


def option_values(c: pd.DataFrame, key: str) -> pd.Series:
    """Column ``key`` (a policy option) of cases ``c`` for a table: the class_B options
    blank on the rows of other policies, which they do not apply to."""
    if key.startswith("class_b_"):
        return c[key].where(c["policy"] == "class_B", "")
    return c[key]


def axis_value(v):
    """A sweep axis value as a table shows it (a list as '(a, b)')."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"
    return v


def cases_table(ds: LoadedDataset) -> pd.DataFrame:
    c = ds.cases
    df = pd.DataFrame({"case_id": c["case_id"], "system": c["system"],
                       "friction": c["friction"], "policy": c["policy"]})
    for a in axis_columns(ds):
        df[a] = c[a].map(axis_value)
    for k in option_cols(ds):
        df[k] = option_values(c, k)
    df["status"] = c["status"]
    if ds.has_spatial:
        df["space"] = c["space"]
    for k in ("area", "volume") + (SPATIAL_COLUMNS + ("hold_torque",) if ds.has_spatial
                                   else ()) + ("alpha_min", "alpha_max", "r_min", "r_max"):
        df[k] = c[k]
    with np.errstate(divide="ignore", invalid="ignore"):
        df["isotropy"] = np.where(c["r_max"] > 0, c["r_min"] / c["r_max"], np.nan)
    df["message"] = c["message"]
    return df.reset_index(drop=True)


def regions_table(ds: LoadedDataset) -> pd.DataFrame:
    c = ds.cases.set_index("case_id")
    r = ds.regions.copy()
    r = r[r["case_id"].isin(c.index)]
    out = pd.DataFrame({
        "case_id": r["case_id"],
        "system": r["case_id"].map(c["system"]),
        "friction": r["case_id"].map(c["friction"]),
        "policy": r["case_id"].map(c["policy"]),
        **{k: r["case_id"].map(option_values(c, k)) for k in option_cols(ds)},
        "piece": r["piece"].astype(int),
        "region": r["region"],
        "theta_start_deg": r["theta_start_deg"].astype(float),
        "theta_end_deg": r["theta_end_deg"].astype(float),
        "klass": r["klass"],
        "pusher": r["pusher"],
        "area": r["area"],
        "ellipse_area": r["ellipse_area"],
    })
    order = {cid: i for i, cid in enumerate(ds.cases["case_id"])}
    out["_o"] = out["case_id"].map(order)
    return out.sort_values(["_o", "piece"]).drop(columns="_o").reset_index(drop=True)


def comparison_table(ds: LoadedDataset) -> pd.DataFrame:
    """One row per case: system, friction, the other varying axes, the torque norm where it
    varies, policy and its other varying options, status, area and volumes, and their ratios
    to the ok optimal_force case of the same system, friction, axes and torque norm (NaN
    without one)."""
    axes = axis_columns(ds)
    opts = option_cols(ds)
    c = ds.cases.copy()
    for a in axes:
        c[a] = c[a].map(axis_value)
    keys = ["system", "friction"] + axes + [k for k in opts if k == "torque_norm"]
    variants = [k for k in opts if k not in keys]
    for k in variants:
        c[k] = option_values(c, k)
    vols = ("volume",) + (SPATIAL_COLUMNS if ds.has_spatial else ())
    rows = []
    sys_order = list(dict.fromkeys(c["system"]))
    # dropna=False: an axis of some systems only is null in the other systems' cases, whose
    # rows groupby would otherwise drop (the table lost those systems)
    for key, g in c.groupby(keys, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        ref = g[(g["policy"] == "optimal_force") & (g["status"] == "ok")]
        ra = float(ref["area"].iloc[0]) if len(ref) else np.nan
        rv = {k: float(ref[k].iloc[0]) if len(ref) and pd.notna(ref[k].iloc[0]) else np.nan
              for k in vols}
        for p in policy_order(g["policy"]):
            for _, row in g[g["policy"] == p].iterrows():
                # an empty set's 0 is a result (cannot_hold, infeasible); a failure has none
                ok = row["status"] in RESULT_STATUSES
                a = row["area"] if ok else np.nan
                out = dict(zip(keys, key)) | {"policy": p} | {k: row[k] for k in variants} | {
                    "status": row["status"], "area": a,
                    **{k: row[k] if ok else np.nan for k in vols},
                    "area_ratio_to_optimal_force": a / ra if ra and np.isfinite(ra) else np.nan}
                for k in vols:
                    v, r = out[k], rv[k]
                    out[f"{k}_ratio_to_optimal_force"] = v / r if r and np.isfinite(r) else np.nan
                rows.append(out)
    df = pd.DataFrame(rows)
    if len(df):
        df["_s"] = df["system"].map({s: i for i, s in enumerate(sys_order)})
        df = df.sort_values("_s", kind="stable").drop(columns="_s").reset_index(drop=True)
    return df


# ------------------------------------------------------------------------------- writers

def fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        if v == 0:
            return "0"
        if abs(v) >= 1e4 or abs(v) < 1e-3:
            return f"{v:.3e}"
        return f"{v:.4g}"
    if isinstance(v, (np.floating,)):
        return fmt(float(v))
    return str(v)


def header(col: str) -> str:
    return f"{col} ({UNITS[col]})" if col in UNITS else col


def to_markdown(df: pd.DataFrame, max_rows: int | None = None) -> str:
    cols = list(df.columns)
    esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
    lines = ["| " + " | ".join(esc(header(c)) for c in cols) + " |",
             "|" + "|".join("---" for _ in cols) + "|"]
    body = df if max_rows is None else df.head(max_rows)
    for _, r in body.iterrows():
        lines.append("| " + " | ".join(esc(fmt(r[c])) for c in cols) + " |")
    if max_rows is not None and len(df) > max_rows:
        lines.append(f"\n({len(df) - max_rows} more rows in the CSV file)")
    return "\n".join(lines) + "\n"


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
        "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\^{}"}


def tex_escape(s: str) -> str:
    return "".join(_TEX.get(ch, ch) for ch in str(s))


def to_latex(df: pd.DataFrame, caption: str = "") -> str:
    cols = list(df.columns)
    numeric = [pd.api.types.is_numeric_dtype(df[c]) for c in cols]
    spec = "".join("r" if n else "l" for n in numeric)
    out = ["% generated by pipeline.report", "\\begin{table}[htbp]", "\\centering", "\\small"]
    if caption:
        out.append(f"\\caption{{{tex_escape(caption)}}}")
    out += [f"\\begin{{tabular}}{{{spec}}}", "\\hline",
            " & ".join(tex_escape(header(c)) for c in cols) + " \\\\", "\\hline"]
    for _, r in df.iterrows():
        out.append(" & ".join(tex_escape(fmt(r[c])) for c in cols) + " \\\\")
    out += ["\\hline", "\\end{tabular}", "\\end{table}"]
    return "\n".join(out) + "\n"


def to_html(df: pd.DataFrame, max_rows: int | None = None) -> str:
    cols = list(df.columns)
    out = ['<table class="data"><thead><tr>'
           + "".join(f"<th>{html.escape(header(c))}</th>" for c in cols) + "</tr></thead><tbody>"]
    body = df if max_rows is None else df.head(max_rows)
    for _, r in body.iterrows():
        cls = ""
        if "status" in cols and r["status"] not in RESULT_STATUSES:
            cls = ' class="failed"'
        out.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(fmt(r[c]))}</td>" for c in cols)
                   + "</tr>")
    out.append("</tbody></table>")
    if max_rows is not None and len(df) > max_rows:
        out.append(f"<p>({len(df) - max_rows} more rows in the CSV file)</p>")
    return "\n".join(out)


def write_table(df: pd.DataFrame, out_dir: Path, stem: str, caption: str = "") -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out_dir / f"{stem}.csv", "md": out_dir / f"{stem}.md",
             "tex": out_dir / f"{stem}.tex"}
    df.to_csv(paths["csv"], index=False)
    paths["md"].write_text(to_markdown(df))
    paths["tex"].write_text(to_latex(df, caption))
    return paths
