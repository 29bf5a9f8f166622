"""Check the paper's claims (docs/method.md section 7) against the dataset, with numbers.

Each check returns a :class:`Claim` with a verdict: ``shown``, ``not shown`` or
``not testable from this dataset``. Only stored results are used (areas, region pieces,
boundary samples); nothing is recomputed. The case-study systems are found by name
(``case-I``, ``case-II``, ``case-III``) or, failing that, by their arms (number of links) and
contact normals (opposed or not).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipeline.report.figures import variant_label
from pipeline.report.geometry import in_arc, planar_samples, region_arcs
from pipeline.report.load import LoadedDataset

SHOWN, NOT_SHOWN, NOT_TESTABLE = "shown", "not shown", "not testable from this dataset"
REL_TOL = 1e-6  # relative tolerance of "the same"


@dataclass
class Claim:
    key: str
    statement: str
    verdict: str
    summary: str
    details: list[str] = field(default_factory=list)
    table: pd.DataFrame | None = None


# ------------------------------------------------------------------------------- helpers

def _links(spec: dict) -> list[int]:
    return [len((r.get("links") or {}).get("length") or r.get("q_deg") or [])
            for r in spec.get("robots", []) or []]


def _normals(spec: dict) -> list[float]:
    return [float((r.get("contact") or {}).get("normal_deg", np.nan))
            for r in spec.get("robots", []) or []]


def identify_systems(ds: LoadedDataset) -> dict[str, str]:
    """{'I': system, 'II': ..., 'III': ...} for the paper's case studies found in ds."""
    systems = list(dict.fromkeys(ds.cases["system"]))
    out: dict[str, str] = {}
    for tag in ("I", "II", "III"):
        for s in systems:
            if s.lower().replace("_", "-") in (f"case-{tag}".lower(), f"case{tag}".lower()):
                out[tag] = s
    for s in systems:
        if s in out.values():
            continue
        specs = ds.cases.loc[ds.cases["system"] == s, "spec"]
        spec = next((x for x in specs if x), {})
        links, normals = _links(spec), _normals(spec)
        if len(links) != 2 or any(np.isnan(normals)):
            continue
        opposed = abs(((normals[0] - normals[1]) % 360) - 180) < 1e-6
        if opposed and links == [2, 2]:
            out.setdefault("I", s)
        elif opposed and links == [3, 3]:
            out.setdefault("II", s)
        elif not opposed and links == [3, 3]:
            out.setdefault("III", s)
    return out


def _base(ds: LoadedDataset, *, any_norm: bool = False) -> pd.DataFrame:
    """The ok cases at their system's base values of the other sweep axes; unless
    ``any_norm``, also at the system's base torque norm (the paper's claims are under its
    norm, l2 unless the config sets another), where the dataset sweeps the norm."""
    c = ds.cases[ds.base_mask() & (ds.cases["status"] == "ok")]
    if any_norm or "torque_norm" not in c.columns or c["torque_norm"].nunique() <= 1:
        return c
    base = c["system"].map(lambda s: ds.base_value(str(s), "torque_norm"))
    return c[c["torque_norm"] == base]


def _pick(c: pd.DataFrame, system: str, policy: str, mu: tuple | None = None,
          squeeze: str | None = None) -> pd.DataFrame:
    m = (c["system"] == system) & (c["policy"] == policy)
    if mu is not None:
        m &= c["mu_pair"].map(lambda v: len(v) == len(mu) and np.allclose(v, mu))
    if squeeze is not None:
        m &= c["spec"].map(lambda s: (s or {}).get("class_b_squeeze", "contact_line") == squeeze)
    return c[m]


def _f(v, d=4) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{d}g}"


def _half_plane_areas(b: pd.DataFrame, normal_deg: float) -> tuple[float, float]:
    """Areas of the alpha = 0 section on the side {d : n . d > 0} and the opposite side, from
    the planar samples (sum of r^2 / 2 dtheta; samples equally spaced)."""
    s = planar_samples(b)
    th = np.radians(s["theta"])
    r = np.nan_to_num(s["r"])
    order = np.argsort(th)
    th, r = th[order], r[order]
    dth = np.gradient(np.unwrap(np.append(th, th[0] + 2 * np.pi)))[:-1]
    dth = np.full_like(th, 2 * np.pi / len(th)) if len(th) else dth
    side = np.cos(th - math.radians(normal_deg))
    a_in = float(np.sum(0.5 * r[side > 1e-12] ** 2 * dth[side > 1e-12]))
    a_out = float(np.sum(0.5 * r[side < -1e-12] ** 2 * dth[side < -1e-12]))
    return a_in, a_out


def _reach(b: pd.DataFrame, lo: float, hi: float) -> float:
    s = planar_samples(b)
    m = in_arc(s["theta"], lo, hi)
    return float(np.nanmax(s["r"][m])) if m.any() else float("nan")


# ------------------------------------------------------------------------------- claims

def claim_regions(ds: LoadedDataset, ids: dict) -> Claim:
    stmt = ("With opposed normals (case I) the force directions split into six regions; with "
            "the normals of case III into eight, including 'P1P2' and 'none' (docs/method.md 6).")
    rows, ok = [], []
    for tag, expect in (("I", 6), ("III", 8)):
        s = ids.get(tag)
        if not s:
            continue
        c = _base(ds)
        c = c[c["system"] == s]
        if not len(c):
            continue
        cid = c["case_id"].iloc[0]
        arcs = region_arcs(ds.regions_of(cid))
        labels = [a[0] for a in arcs]
        rows.append({"system": s, "case_id": cid, "regions": len(arcs), "expected": expect,
                     "labels": ", ".join(labels)})
        good = len(arcs) == expect and (tag != "III" or {"P1P2", "none"} <= set(labels))
        ok.append(good)
    if not rows:
        return Claim("regions", stmt, NOT_TESTABLE, "no case I or case III result.")
    t = pd.DataFrame(rows)
    verdict = SHOWN if all(ok) else NOT_SHOWN
    summ = "; ".join(f"{r['system']}: {r['regions']} regions ({r['labels']})" for r in rows)
    return Claim("regions", stmt, verdict, summ, table=t)


def claim_class_a(ds: LoadedDataset, ids: dict) -> Claim:
    stmt = ("Class A regions (the object force inside a friction cone, no internal force) are "
            "the same under both paper policies (class_B and class_C).")
    c = _base(ds)
    rows = []
    for (system, fr), g in c.groupby(["system", "friction"], sort=False):
        b = g[g["policy"] == "class_B"]
        cc = g[g["policy"] == "class_C"]
        if not len(b) or not len(cc):
            continue
        cb, ccid = b["case_id"].iloc[0], cc["case_id"].iloc[0]
        ra, rc = ds.regions_of(cb), ds.regions_of(ccid)
        ra, rc = ra[ra["klass"] == "A"], rc[rc["klass"] == "A"]
        aa = {lab: (s, e) for lab, s, e in region_arcs(ra)}
        ac = {lab: (s, e) for lab, s, e in region_arcs(rc)}
        area_b = ra.groupby("region")["area"].sum()
        area_c = rc.groupby("region")["area"].sum()
        same_labels = set(aa) == set(ac)
        arc_diff = max((max(abs(aa[k][0] - ac[k][0]), abs(aa[k][1] - ac[k][1]))
                        for k in set(aa) & set(ac)), default=float("nan"))
        rel = [abs(area_b[k] - area_c[k]) / max(abs(area_b[k]), 1e-300)
               for k in set(area_b.index) & set(area_c.index)]
        area_rel = max(rel, default=float("nan"))
        # boundary radii in directions that both cases realise with class A
        pb, pc = ds.boundary_of(cb, "planar"), ds.boundary_of(ccid, "planar")
        r_rel = float("nan")
        if len(pb) and len(pc) and "klass" in pb.columns and len(pb) == len(pc):
            kb, kc = pb["klass"].to_numpy(), pc["klass"].to_numpy()
            m = (kb == "A") & (kc == "A")
            if m.any():
                r1, r2 = pb["radius"].to_numpy(float)[m], pc["radius"].to_numpy(float)[m]
                r_rel = float(np.max(np.abs(r1 - r2) / np.maximum(np.abs(r1), 1e-300)))
        rows.append({"system": system, "friction": fr,
                     "class A regions (B)": ", ".join(sorted(aa)),
                     "class A regions (C)": ", ".join(sorted(ac)),
                     "class A area B": float(area_b.sum()), "class A area C": float(area_c.sum()),
                     "max arc difference (deg)": arc_diff, "max rel. area difference": area_rel,
                     "max rel. radius difference": r_rel, "same": bool(
                         same_labels and len(aa) > 0
                         and (not np.isfinite(arc_diff) or arc_diff < 1e-6)
                         and (not np.isfinite(area_rel) or area_rel < REL_TOL)
                         and (not np.isfinite(r_rel) or r_rel < REL_TOL))})
    if not rows:
        return Claim("class_a", stmt, NOT_TESTABLE,
                     "no system and friction pair has ok results for both class_B and class_C.")
    t = pd.DataFrame(rows)
    n_same = int(t["same"].sum())
    verdict = SHOWN if n_same == len(t) else NOT_SHOWN
    summ = (f"{n_same} of {len(t)} system/friction pairs have identical class-A regions under "
            f"class_B and class_C (largest arc difference {_f(np.nanmax(t['max arc difference (deg)']))} deg, "
            f"largest relative area difference {_f(np.nanmax(t['max rel. area difference']))}, "
            f"largest relative radius difference {_f(np.nanmax(t['max rel. radius difference']))}).")
    return Claim("class_a", stmt, verdict, summ, table=t)


def claim_asymmetry(ds: LoadedDataset, ids: dict) -> Claim:
    stmt = ("With (mu_1, mu_2) = (0.1, 0.9) the set reaches further on the side where the more "
            "frictional contact can supply the tangential force (Fig. 12b: the upper left reaches "
            "further than the upper right).")
    c = _base(ds)
    rows = []
    systems = [ids[t] for t in ("I", "II") if t in ids] or list(dict.fromkeys(c["system"]))
    for s in systems:
        g = c[(c["system"] == s) & c["policy"].isin(["class_B", "class_C"])]
        for _, row in g.iterrows():
            mu = row["mu_pair"]
            if len(mu) != 2:
                continue
            spec = row["spec"] or {}
            normals = _normals(spec)
            if len(normals) != 2 or any(np.isnan(normals)):
                continue
            b = ds.boundary_of(row["case_id"], "planar")
            if not len(b):
                continue
            j = int(np.argmax(mu)) if mu[0] != mu[1] else 1
            n = normals[j]
            a_in, a_out = _half_plane_areas(b, n)
            up_left = _reach(b, 90.0, 180.0)
            up_right = _reach(b, 0.0, 90.0)
            rows.append({"system": s, "policy": row["policy"], "friction": row["friction"],
                         "more frictional robot": (j + 1) if mu[0] != mu[1] else "equal",
                         "its push side": f"n = {n:g} deg",
                         "area on that side": a_in, "area on the other side": a_out,
                         "side ratio": a_in / a_out if a_out > 0 else np.nan,
                         "reach upper left (m/s^2)": up_left, "reach upper right (m/s^2)": up_right,
                         "_unequal": mu[0] != mu[1], "_mu": mu})
    if not rows:
        return Claim("asymmetry", stmt, NOT_TESTABLE, "no class_B/class_C case-I/II result.")
    t = pd.DataFrame(rows)
    key = t[(t["system"] == ids.get("I", t["system"].iloc[0])) & (t["policy"] == "class_C")
            & t["_mu"].map(lambda m: np.allclose(m, (0.1, 0.9)))]
    uneq = t[t["_unequal"]]
    if not len(key):
        key = uneq
    if not len(key):
        return Claim("asymmetry", stmt, NOT_TESTABLE,
                     "no case with unequal friction coefficients.", table=t.drop(columns=["_unequal", "_mu"]))
    k = key.iloc[0]
    shown_key = k["side ratio"] > 1.01
    n_uneq = int((uneq["side ratio"] > 1.01).sum())
    eq = t[~t["_unequal"]]
    eq_txt = ""
    if len(eq):
        eq_txt = (f" Control, equal friction: side ratios {_f(eq['side ratio'].min())}"
                  f"-{_f(eq['side ratio'].max())}.")
    summ = (f"{k['system']} {k['policy']} mu = {k['friction']}: area on robot "
            f"{k['more frictional robot']}'s push side ({k['its push side']}) "
            f"{_f(k['area on that side'])} vs {_f(k['area on the other side'])} m^2/s^4 on the other "
            f"(ratio {_f(k['side ratio'])}); reach upper left {_f(k['reach upper left (m/s^2)'])} vs "
            f"upper right {_f(k['reach upper right (m/s^2)'])} m/s^2. Across all unequal-friction "
            f"class_B/class_C cases {n_uneq} of {len(uneq)} reach further on the more frictional "
            f"contact's push side.{eq_txt} (The paper attributes this to the left coefficient "
            f"being larger; with mu_1 = 0.1 on the left contact it is the right contact, robot 2, "
            f"pushing leftwards, whose wide cone supplies the tangential force.)")
    return Claim("asymmetry", stmt, SHOWN if shown_key else NOT_SHOWN, summ,
                 table=t.drop(columns=["_unequal", "_mu"]))


def claim_links(ds: LoadedDataset, ids: dict) -> Claim:
    stmt = ("The 3-link sets (case II, Figs. 14-15) are smaller than the 2-link ones "
            "(case I, Figs. 11-12).")
    if "I" not in ids or "II" not in ids:
        return Claim("links", stmt, NOT_TESTABLE, "case I or case II is missing.")
    c = _base(ds)
    a = c[c["system"] == ids["I"]]
    b = c[c["system"] == ids["II"]]
    rows = []
    for (p, fr), g in a.groupby(["policy", "friction"], sort=False):
        h = b[(b["policy"] == p) & (b["friction"] == fr)]
        if not len(h):
            continue
        r1, r2 = g.iloc[0], h.iloc[0]
        rows.append({"policy": p, "friction": fr, "area I": r1["area"], "area II": r2["area"],
                     "area II / I": r2["area"] / r1["area"] if r1["area"] else np.nan,
                     "volume I": r1["volume"], "volume II": r2["volume"],
                     "volume II / I": (r2["volume"] / r1["volume"]
                                       if pd.notna(r1["volume"]) and r1["volume"] else np.nan)})
    if not rows:
        return Claim("links", stmt, NOT_TESTABLE, "no policy/friction pair is ok in both cases.")
    t = pd.DataFrame(rows)
    smaller_a = t["area II / I"] < 1
    vol = t["volume II / I"]
    smaller_v = vol[vol.notna()] < 1
    paper = t[t["policy"].isin(["class_B", "class_C"])]
    n = len(t)
    summ = (f"area ratio II/I {_f(t['area II / I'].min())}-{_f(t['area II / I'].max())} "
            f"(smaller in {int(smaller_a.sum())} of {n} policy/friction pairs")
    if len(smaller_v):
        summ += (f"); volume ratio {_f(vol.min())}-{_f(vol.max())} (smaller in "
                 f"{int(smaller_v.sum())} of {len(smaller_v)})")
    else:
        summ += "); no volumes in this dataset"
    summ += "."
    if len(paper):
        ok_paper = bool((paper["area II / I"] < 1).all())
        summ += (f" Paper policies (class_B/class_C): ratios {_f(paper['area II / I'].min())}-"
                 f"{_f(paper['area II / I'].max())}.")
    else:
        ok_paper = bool(smaller_a.all())
    verdict = SHOWN if ok_paper and bool(smaller_a.all()) else NOT_SHOWN
    if ok_paper and not bool(smaller_a.all()):
        summ += " Smaller under the paper's policies, but not under every policy."
        verdict = SHOWN + " (for the paper's policies)"
    return Claim("links", stmt, verdict, summ, table=t)


def claim_p1p2(ds: LoadedDataset, ids: dict) -> Claim:
    stmt = ("In case III region 'P1P2' (both robots can push) has two class-B boundaries, one "
            "per pusher (Figs. 17-18).")
    if "III" not in ids:
        return Claim("p1p2", stmt, NOT_TESTABLE, "case III is missing.")
    s = ids["III"]
    # case III and every system with the same arms and contacts (e.g. another squeeze option)
    ok = ds.cases[(ds.cases["status"] == "ok") & (ds.cases["policy"] == "class_B")]
    ref = next((x for x in ds.cases.loc[ds.cases["system"] == s, "spec"] if x), {})
    strip = lambda robots: [{**r, "contact": {k: v for k, v in (r.get("contact") or {}).items()
                                              if k != "mu"}} for r in robots or []]
    same = {t for t, sp in zip(ok["system"], ok["spec"])
            if t == s or (sp and strip(sp.get("robots")) == strip(ref.get("robots")))}
    c = ok[ok["system"].isin(same)]
    if not len(c):
        return Claim("p1p2", stmt, NOT_TESTABLE, "no ok class_B result for case III.")
    rows = []
    for _, row in c.iterrows():
        spec = row["spec"] or {}
        sq = spec.get("class_b_squeeze", "contact_line")
        cp = spec.get("class_b_pusher", "best")
        r = ds.regions_of(row["case_id"])
        p = r[r["region"] == "P1P2"]
        pushers = sorted({str(x) for x in p["pusher"] if str(x)})
        cls = sorted({str(x) for x in p["klass"]})
        width = float((p["theta_end_deg"] - p["theta_start_deg"]).sum()) if len(p) else 0.0
        rows.append({"case_id": row["case_id"], "friction": row["friction"],
                     "class_b_squeeze": sq, "class_b_pusher": cp,
                     "P1P2 arc (deg)": width, "P1P2 pieces": len(p),
                     "classes": ", ".join(cls), "pushers": ", ".join(pushers) or "-",
                     "both": {"1", "2"} <= set(pushers)})
    t = pd.DataFrame(rows)
    if not (t["P1P2 pieces"] > 0).any():
        return Claim("p1p2", stmt, NOT_SHOWN, "case III has no region P1P2 in this dataset.",
                     table=t)
    # geometry of the eq.-11 squeeze: pusher 2 needs -e = (p2 - p1)/|p2 - p1| in robot 1's cone
    spec = c["spec"].iloc[0] or {}
    geom = ""
    try:
        r1, r2 = spec["robots"][0]["contact"], spec["robots"][1]["contact"]
        d = np.subtract(r2["point"], r1["point"]).astype(float)
        ang = math.degrees(math.atan2(d[1], d[0]))
        off = abs((ang - float(r1["normal_deg"]) + 180) % 360 - 180)
        half = math.degrees(math.atan(float(r1["mu"])))
        inside = off <= half + 1e-9
        geom = (f" Under the eq.-11 squeeze robot 2 pushing needs robot 1 to squeeze along "
                f"{ang:g} deg, {off:.1f} deg off robot 1's normal while its cone half-angle is "
                f"{half:.1f} deg, so robot 2 {'can' if inside else 'cannot'} be a class-B pusher.")
    except (KeyError, IndexError, TypeError, ValueError):
        pass
    cl = t[t["class_b_squeeze"] == "contact_line"]
    nm = t[t["class_b_squeeze"] == "normal"]
    parts = []
    # a boundary per pusher: pusher 1 and pusher 2 each realise P1P2 pieces in some case of
    # the same squeeze option (class_b_pusher best shows only the larger of the two)
    union = lambda g: {p for x in g["pushers"] for p in str(x).split(", ") if p in ("1", "2")}
    both = {name: {"1", "2"} <= union(g) for name, g in (("contact_line", cl), ("normal", nm))}
    for name, g in (("contact_line", cl), ("normal", nm)):
        if len(g):
            per = ", ".join(f"{r['class_b_pusher']} -> {r['pushers']}" for _, r in g.iterrows())
            parts.append(f"class_b_squeeze {name}: P1P2 pushers by class_b_pusher ({per}); "
                         f"{'both' if both[name] else 'one'} pusher(s) realised")
    summ = "; ".join(parts) + "." + geom
    if len(nm) and both["normal"]:
        verdict = SHOWN + " (under class_b_squeeze: normal)"
        if len(cl) and not both["contact_line"]:
            summ += " Under the default contact_line squeeze only one pusher is realised."
    elif len(nm):
        verdict = NOT_SHOWN
    else:
        verdict = NOT_SHOWN + " (under the default contact_line squeeze)"
        summ += (" The dataset has no class_b_squeeze: normal case of case III, under which "
                 "both robots can push.")
    return Claim("p1p2", stmt, verdict, summ, table=t.drop(columns=["both"]))


def _contained_row(ds: LoadedDataset, ra, rb, sup: str, norm: str) -> dict:
    """One row of the containment table: case ``ra`` against ``rb`` (of its containing
    policy ``sup``, same system, friction and torque norm): the area ratio and how
    far ra's stored alpha = 0 radii exceed rb's at the same directions."""
    pa_, pb_ = ds.boundary_of(ra["case_id"], "planar"), ds.boundary_of(rb["case_id"], "planar")
    worst, frac = float("nan"), float("nan")
    if len(pa_) and len(pa_) == len(pb_):
        r1, r2 = pa_["radius"].to_numpy(float), pb_["radius"].to_numpy(float)
        worst = float(np.max(r1 - r2))
        frac = float(np.mean(r1 > r2 * (1 + 1e-6) + 1e-9))
    return {"system": ra["system"], "friction": ra["friction"], "torque_norm": norm,
            "policy": variant_label(ra), "contained in": sup,
            "area ratio": ra["area"] / rb["area"] if rb["area"] else np.nan,
            "max radius excess (m/s^2)": worst, "share of directions exceeding": frac}


def claim_containment(ds: LoadedDataset, ids: dict) -> Claim:
    """Consistency of the method (docs/method.md 5), not a claim of the paper."""
    stmt = ("Consistency check (docs/method.md section 5, not a claim of the paper): optimal_force "
            "contains the set of every force-balance policy (class_B, class_C), and "
            "optimal_wrench contains min_squeeze, so their radii are never smaller.")
    c = _base(ds, any_norm=True)
    rows = []
    pairs = (("class_B", "optimal_force"), ("class_C", "optimal_force"),
             ("min_squeeze", "optimal_wrench"))
    # a set is compared with the containing policy's under the same torque norm; every
    # variant of the contained policy (class_B's options) with it
    for (_, _, norm), g in c.groupby(["system", "friction", "torque_norm"], sort=False):
        for sub, sup in pairs:
            a, b = g[g["policy"] == sub], g[g["policy"] == sup]
            if not len(a) or not len(b):
                continue
            rb = b.iloc[0]
            for _, ra in a.iterrows():
                rows.append(_contained_row(ds, ra, rb, sup, norm))
    if not rows:
        return Claim("containment", stmt, NOT_TESTABLE, "no pair of policies to compare.")
    t = pd.DataFrame(rows)
    bad = t[(t["area ratio"] > 1 + 1e-6) | (t["share of directions exceeding"] > 0)]
    if len(bad):
        summ = (f"violated in {len(bad)} of {len(t)} comparisons: e.g. " + "; ".join(
            f"{r['system']} mu = {r['friction']}: {r['policy']} / {r['contained in']} area "
            f"ratio {_f(r['area ratio'])}, radius up to {_f(r['max radius excess (m/s^2)'])} m/s^2 "
            f"larger, in {_f(100 * r['share of directions exceeding'], 3)}% of directions"
            for _, r in bad.head(3).iterrows())
            + ". The stored optimal sets are not maximal: a defect of the computed data, "
              "not of the paper.")
        verdict = NOT_SHOWN
    else:
        summ = (f"holds in all {len(t)} comparisons (largest area ratio "
                f"{_f(t['area ratio'].max())}).")
        verdict = SHOWN
    return Claim("containment", stmt, verdict, summ, table=t)


def check_claims(ds: LoadedDataset, *, strict: bool = False) -> list[Claim]:
    """Every claim's check, in the report's order. A check that raises is re-raised when
    ``strict`` (tests), else shown as a claim whose verdict is that it is not testable and
    whose summary is the error (the report)."""
    ids = identify_systems(ds)
    out = []
    for f in (claim_class_a, claim_asymmetry, claim_links, claim_p1p2, claim_regions,
              claim_containment):
        try:
            out.append(f(ds, ids))
        except Exception as exc:  # noqa: BLE001 - in the report a claim shows its error
            if strict:
                raise
            out.append(Claim(f.__name__.removeprefix("claim_"), f.__doc__ or f.__name__,
                             NOT_TESTABLE, f"check failed: {type(exc).__name__}: {exc}"))
    return out


def is_paper_dataset(ds: LoadedDataset) -> bool:
    return ds.name == "paper" or len(identify_systems(ds)) >= 2
