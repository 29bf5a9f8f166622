"""Spatial benchmark: the radial function of a three-arm spatial system against Clarabel.

    python bench/spatial.py [--n 4000] [--n-clarabel 200] [--rounds 5] [--out results.json]

System: a Panda, a UR5 and a Kinova (example-robot-data URDFs, found through the installed
package) pushing on three faces of a 1.2 kg box with circular friction cones (mu 0.5),
gravity (0, 0, -9.81) m/s^2; torque limits the URDFs' effort limits. For ``optimal_wrench``
and ``optimal_force`` under ``l2``: SpatialCase is built once and ``radius(D)`` timed on two
direction sets: ``random6d``, N random unit 6-D directions, and ``sphere3d``, the nodes of
the linear-volume quadrature (case.sphere_levels up to level 3, 8066 directions in
(ax, ay, az), the order the volume visits them); each timed call starts without the sources
of earlier calls (``programs.warm`` reset: the first call of a case). Clarabel (the
``clarabel`` package directly, default settings) solves the same homogenised cone program
(spatial/programs.py: min t s.t. G x + s = h(d), s in K; G and the cost built once as sparse
matrices, only h changes) one direction at a time, a new ``DefaultSolver`` each, on
``--n-clarabel`` of the directions. The two are timed alternately in one process
(common.alternated: one untimed call of each, then ``--rounds`` rounds of one call of ours
and one pass of Clarabel's), and each rate is taken from its least CPU time: the machine's
CPU speed moves between levels ~1.6x apart minute to minute, and timed one after the other
(the medians of 3, before 2026-12-24) the same row read 16x in one run and 30x in another.
``ratio_median`` (the medians' ratio) is recorded beside it. ``case-work``: the section's
area and both volumes of a fresh case (built untimed; one call each, so the volumes' nested
levels and the section's refinements use the solutions of earlier calls as starts, as in a
sweep), their directions counted, alternated with Clarabel passes over random directions
the same way (``--rounds`` - 2 fresh cases, at least 1); radii of ``--n-clarabel`` of those
directions checked against Clarabel. Also timed: the interior point alone on every direction
(``programs.exit_t(fast=False)``).
Reported per set: directions/s
of each, the ratio ours / Clarabel (target >= 20x, aim 100x), the largest relative
difference of the radii (target <= 1e-6; also against Clarabel at tolerances 1e-12, untimed,
``max_rel_diff_tight``: Clarabel's defaults leave about 1e-6 on the linear rows), and the fraction of directions the active-set
path certified (programs.SpatialPrograms.stats). The same two direction sets also for the
``pyramid-linf`` variant (the Kinova's contact a four-sided pyramid, torque norm linf: the
programs have linear rows; not part of the target), without case-work.
"""
from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.common import alternated, loadavg, timeit  # noqa: E402
from pipeline.mechanics.spatial.arms import read_chain  # noqa: E402
from pipeline.mechanics.spatial.case import SpatialCase, sphere_levels  # noqa: E402
from pipeline.mechanics.spatial.spec import SpatialCaseSpec, SpatialRobotSpec  # noqa: E402

TARGET_RATIO, AIM_RATIO, TARGET_RDIFF = 20.0, 100.0, 1e-6
ROBOTS = [  # (file under robots/, tip, q_deg, point, normal, base rpy)
    ("panda_description/urdf/panda.urdf", "panda_link8", (0, -20, 0, -130, 0, 110, 45),
     (-0.15, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ("ur_description/urdf/ur5_robot.urdf", "tool0", (0, -60, 90, -120, -90, 0),
     (0.15, 0.03, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 180.0)),
    ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", (0, 200, 60, 30, 40, 50),
     (0.0, 0.15, 0.02), (0.0, -1.0, 0.0), (0.0, 0.0, -90.0)),
]


def bench_spec(policy: str, *, variant: str = "circular") -> SpatialCaseSpec:
    """The bench system: ``variant`` "circular" (circular cones, l2) or "pyramid-linf" (the
    Kinova's contact a four-sided pyramid, torque norm linf: linear rows)."""
    dist = importlib.metadata.distribution("example-robot-data")
    robots = []
    for i, (rel, tip, q, point, normal, rpy) in enumerate(ROBOTS):
        pyramid = variant == "pyramid-linf" and i == 2
        xml = dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{rel}").read_text()
        chain = read_chain(xml, tip=tip)
        robots.append(SpatialRobotSpec(
            urdf=rel.split("/")[-1], urdf_sha256=hashlib.sha256(xml.encode()).hexdigest(),
            urdf_xml=xml, tip=tip, q_deg=tuple(map(float, q)), torque_limit=chain.effort,
            point=point, normal=normal, mu=0.5, base_rpy_deg=rpy,
            cone="pyramid" if pyramid else "circular", pyramid_k=4 if pyramid else 0))
    return SpatialCaseSpec(robots=tuple(robots), object_mass=1.2,
                           object_inertia=((0.012, 0, 0), (0, 0.009, 0), (0, 0, 0.015)),
                           policy=policy, torque_norm="linf" if variant == "pyramid-linf" else "l2",
                           name="panda-ur5-kinova",
                           gravity=(0.0, 0.0, -9.81))


#: Clarabel's tolerances for the untimed accuracy check (its defaults stop at a relative gap
#: of 1e-8, which leaves radii about 1e-6 off on the programs with linear rows)
TIGHT = dict(tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, tol_ktratio=1e-10, max_iter=500)


def clarabel_pass(case: SpatialCase, D: np.ndarray, *, tight: bool = False
                  ) -> Callable[[], np.ndarray]:
    """A function that solves every direction of D by Clarabel, one direction at a time (a
    new ``DefaultSolver`` each; G, the cost and the cones built once as sparse matrices here,
    only h changes), and returns the radii (0 where not solved). Default settings (those
    timed), or with ``tight`` the tolerances :data:`TIGHT`."""
    import clarabel
    from scipy import sparse
    pr = case.programs
    G, cones = pr.exit_G, pr.rows.cones
    n = G.shape[1]
    P, A, c = sparse.csc_matrix((n, n)), sparse.csc_matrix(G), pr.c.copy()
    cl = ([clarabel.NonnegativeConeT(cones.l)] if cones.l else []) + [
        clarabel.SecondOrderConeT(q) for q in cones.q]
    st = clarabel.DefaultSettings()
    st.verbose = False
    for key, value in (TIGHT.items() if tight else ()):
        setattr(st, key, value)
    H = D @ pr.rows.Pd.T

    def solve_all() -> np.ndarray:
        out = np.zeros(len(D))
        for k in range(len(D)):
            sol = clarabel.DefaultSolver(P, c, A, H[k], cl, st).solve()
            out[k] = 1.0 / sol.x[0] if "Solved" in str(sol.status) and sol.x[0] > 0 else 0.0
        return out
    return solve_all


def clarabel_radii(case: SpatialCase, D: np.ndarray, *, tight: bool = False) -> np.ndarray:
    """Radii by Clarabel, one direction at a time (:func:`clarabel_pass`), untimed."""
    return clarabel_pass(case, D, tight=tight)()


def fresh_radius(case: SpatialCase, D: np.ndarray) -> np.ndarray:
    """case.radius(D) without the sources of earlier calls (programs.warm): each timed call
    starts as the first call of a case does."""
    case.programs.warm = None
    return case.radius(D)


def case_work(policy: str, theirs: Callable[[], np.ndarray], n_theirs: int, n_check: int,
              rng, *, rounds: int = 3) -> dict:
    """The directions a case's numbers take: the section's area and both volumes of a fresh
    case (built beforehand, not timed), counted (every exit_t call); ``rounds`` fresh cases,
    each one's work alternated with a pass of ``theirs`` (Clarabel on ``n_theirs``
    directions, :func:`clarabel_pass`), the rate of each from its least CPU time; radii of
    n_check of those directions on another fresh case against Clarabel."""
    cases, seen = [], []

    def fresh() -> SpatialCase:
        case = SpatialCase(bench_spec(policy))
        exit_t = case.programs.exit_t

        def spy(D, **kw):
            if len(cases) == rounds:        # (the last case's directions: one case's work)
                seen.append(np.array(D))
            return exit_t(D, **kw)
        case.programs.exit_t = spy
        return case
    pool = [fresh() for _ in range(rounds + 1)]

    def work() -> None:
        case = pool[len(cases)]
        cases.append(case)
        case.area()
        case.volume_linear()
        case.volume_angular()
    tm = alternated({"ours": work, "clarabel": theirs}, rounds=rounds)
    D = np.vstack(seen)
    sub = rng.choice(len(D), min(n_check, len(D)), replace=False)
    check = SpatialCase(bench_spec(policy))
    rc = clarabel_radii(check, D[sub])
    r = check.radius(D[sub])
    rdiff = float(np.max(np.abs(r - rc) / np.maximum(np.abs(rc), 1e-300)))
    ours = len(D) / tm["ours"]["cpu_min_s"]
    clarabel_rate = n_theirs / tm["clarabel"]["cpu_min_s"]
    return dict(policy=policy, norm="l2", variant="circular", directions="case-work", n=len(D),
                calls=len(seen), wall_s=tm["ours"]["wall_min_s"], cpu_s=tm["ours"]["cpu_min_s"],
                ours_dirs_per_s=ours, clarabel_dirs_per_s=clarabel_rate,
                ratio=ours / clarabel_rate, timing=tm, max_rel_diff=rdiff, load=loadavg())


def sphere_nodes(level: int = 3) -> np.ndarray:
    """The (M, 6) directions a linear volume evaluates up to ``level``, in its order."""
    seen = []

    def f(d):
        seen.append(d)
        return np.zeros(len(d))
    for k, _, _ in sphere_levels(f, max_points=10 ** 7):
        if k == level:
            break
    out = np.zeros((sum(len(d) for d in seen), 6))
    out[:, :3] = np.vstack(seen)
    return out


def run(*, n: int = 4000, n_clarabel: int = 200, seed: int = 5, rounds: int = 5
        ) -> list[dict]:
    rows = []
    rng = np.random.default_rng(seed)
    D = rng.standard_normal((n, 6))
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    sets = {"random6d": D, "sphere3d": sphere_nodes()}
    for policy, variant in (("optimal_wrench", "circular"), ("optimal_force", "circular"),
                            ("optimal_wrench", "pyramid-linf"), ("optimal_force", "pyramid-linf")):
        norm = "linf" if variant == "pyramid-linf" else "l2"
        t0 = time.perf_counter()
        case = SpatialCase(bench_spec(policy, variant=variant))
        build = time.perf_counter() - t0
        for kind, Dk in sets.items():
            nk = len(Dk)
            sub = rng.choice(nk, min(n_clarabel, nk), replace=False)
            theirs_pass = clarabel_pass(case, Dk[sub])
            tm = alternated({"ours": lambda: fresh_radius(case, Dk), "clarabel": theirs_pass},
                            rounds=rounds)
            r = fresh_radius(case, Dk)
            stats = dict(case.programs.stats)
            ti = timeit(lambda: case.programs.exit_t(Dk, fast=False), repeats=1)
            rc = theirs_pass()
            ours = nk / tm["ours"]["cpu_min_s"]
            theirs = len(sub) / tm["clarabel"]["cpu_min_s"]
            ipm = nk / ti["median_s"]
            rdiff = float(np.max(np.abs(r[sub] - rc) / np.maximum(np.abs(rc), 1e-300)))
            rt = clarabel_radii(case, Dk[sub], tight=True)
            rdiff_tight = float(np.max(np.abs(r[sub] - rt) / np.maximum(np.abs(rt), 1e-300)))
            cert = stats["certified"] / stats["n"]
            rows.append(dict(policy=policy, norm=norm, variant=variant, directions=kind, n=nk,
                             n_clarabel=len(sub),
                             build_s=build, ours_dirs_per_s=ours, ipm_dirs_per_s=ipm,
                             clarabel_dirs_per_s=theirs, ratio=ours / theirs,
                             ratio_median=(nk / tm["ours"]["cpu_median_s"])
                             / (len(sub) / tm["clarabel"]["cpu_median_s"]),
                             timing=tm,
                             max_rel_diff=rdiff, max_rel_diff_tight=rdiff_tight,
                             certified=cert, stats=stats, load=loadavg()))
            print(f"{policy} {variant} {kind} (n {nk}): SpatialCase.radius {ours:,.0f} dirs/s (interior "
                  f"point alone {ipm:,.0f}), Clarabel {theirs:,.0f} dirs/s, ratio "
                  f"{ours / theirs:.1f}x, max rel diff {rdiff:.2e} ({rdiff_tight:.1e} against Clarabel "
                  f"at tolerances 1e-12), certified {cert:.1%} "
                  f"(build {build:.2f} s, load {loadavg()})", flush=True)
        if variant != "circular":
            continue
        sub = rng.choice(len(D), min(n_clarabel, len(D)), replace=False)
        w = case_work(policy, clarabel_pass(case, D[sub]), len(sub), n_clarabel, rng,
                      rounds=max(1, rounds - 2))
        rows.append(w)
        print(f"{policy} case-work (area + both volumes of a fresh case: {w['n']} directions in "
              f"{w['calls']} calls): {w['wall_s']:.3f} s wall, {w['cpu_s']:.3f} s CPU, "
              f"{w['ours_dirs_per_s']:,.0f} dirs/s, ratio {w['ratio']:.1f}x Clarabel's "
              f"{w['clarabel_dirs_per_s']:,.0f} dirs/s, max rel diff {w['max_rel_diff']:.2e} (load {loadavg()})",
              flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--n-clarabel", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    rows = run(n=a.n, n_clarabel=a.n_clarabel, rounds=a.rounds)
    if a.out:
        a.out.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
