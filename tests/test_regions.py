"""Regions of force direction (docs/method.md section 6) at their exact angles, and the region
labels of boundary points against flags computed here from |t.f| <= mu n.f and n.f >= 0."""
from __future__ import annotations

import numpy as np
import pytest
import systems as S
from hypothesis import given, settings

from pipeline.mechanics.case import Case

ATOL = 1e-9


def deg_atan(mu):
    return float(np.rad2deg(np.arctan(mu)))


def arcs_of(spec):
    return [(a.label, a.theta_start_deg, a.theta_end_deg) for a in Case(spec).regions()]


def assert_arcs(got, want):
    """Compare cyclic lists of (label, start, end), starting anywhere; angles mod 360."""
    assert len(got) == len(want), (got, want)
    k = int(np.argmin([abs(((g[1] - want[0][1] + 180) % 360) - 180) for g in got]))
    got = got[k:] + got[:k]
    for (lg, sg, eg), (lw, sw, ew) in zip(got, want):
        assert lg == lw, (got, want)
        assert abs(((sg - sw + 180) % 360) - 180) < ATOL, (got, want)
        assert eg - sg == pytest.approx(ew - sw, abs=ATOL), (got, want)


@pytest.mark.parametrize("mu1,mu2", [(0.5, 0.5), (0.3, 0.7), (0.1, 0.9)])
def test_case_I_six_regions(mu1, mu2):
    a1, a2 = deg_atan(mu1), deg_atan(mu2)
    want = [("C1", -a1, a1), ("P1", a1, 90.0), ("P2", 90.0, 180 - a2), ("C2", 180 - a2, 180 + a2),
            ("P2", 180 + a2, 270.0), ("P1", 270.0, 360 - a1)]
    got = arcs_of(S.case_I_spec(mu1, mu2))
    assert_arcs(got, want)
    # documented form: start in [0, 360), end > start, covering 360 degrees
    assert all(0 <= s < 360 and e > s for _, s, e in got)
    assert sum(e - s for _, s, e in got) == pytest.approx(360.0, abs=1e-9)


def test_case_III_eight_regions():
    a = deg_atan(0.5)
    want = [("C1", 45 - a, 45 + a), ("P1", 45 + a, 90.0), ("P1P2", 90.0, 135.0), ("P2", 135.0, 180 - a),
            ("C2", 180 - a, 180 + a), ("P2", 180 + a, 270.0), ("none", 270.0, 315.0), ("P1", 315.0, 405 - a)]
    assert_arcs(arcs_of(S.case_III_spec()), want)


def test_case_III_eight_regions_frictionless():
    # mu = 0: the cones are rays; a "C" arc has zero width and drops out, leaving P-regions only
    got = arcs_of(S.case_III_spec(0.0, 0.0))
    labels = [g[0] for g in got]
    assert "P1P2" in labels and "none" in labels
    assert sum(e - s for _, s, e in got) == pytest.approx(360.0)


def ref_flags(spec, theta_deg):
    f = np.array([np.cos(np.deg2rad(theta_deg)), np.sin(np.deg2rad(theta_deg))])
    return tuple((abs(S.tangent_vec(r) @ f) <= r.mu * (S.normal_vec(r) @ f), S.normal_vec(r) @ f >= 0)
                 for r in spec.robots)


def ref_label(spec, theta_deg):
    f = np.array([np.cos(np.deg2rad(theta_deg)), np.sin(np.deg2rad(theta_deg))])
    cones = [i + 1 for i, r in enumerate(spec.robots) if abs(S.tangent_vec(r) @ f) <= r.mu * (S.normal_vec(r) @ f)]
    if cones:
        return "".join(f"C{i}" for i in cones)
    push = [i + 1 for i, r in enumerate(spec.robots) if S.normal_vec(r) @ f >= 0]
    return "".join(f"P{i}" for i in push) if push else "none"


@settings(max_examples=30, deadline=None)
@given(S.spec_strategy(m=2, n_links=(2, 3)))
def test_random_region_arcs_match_independent_flags(spec):
    got = arcs_of(spec)
    # every boundary is one of the analytic flag-change angles
    cand = []
    for r in spec.robots:
        a = deg_atan(r.mu)
        cand += [r.normal_deg + a, r.normal_deg - a, r.normal_deg + 90, r.normal_deg - 90]
    cand = np.mod(cand, 360)
    for _, s, e in got:
        for x in (s, e):
            assert np.min(np.abs(((cand - x + 180) % 360) - 180)) < 1e-9
    assert sum(e - s for _, s, e in got) == pytest.approx(360.0, abs=1e-9)
    # label at interior points = label from the definition; neighbours differ
    for lab, s, e in got:
        for frac in (0.1, 0.5, 0.9):
            assert lab == ref_label(spec, s + frac * (e - s))
    # maximal arcs: the flags of neighbouring arcs differ
    flags = [ref_flags(spec, 0.5 * (s + e)) for _, s, e in got]
    for k in range(len(flags)):
        assert flags[k] != flags[k - 1] or len(flags) == 1
    # labels of boundary() at sample directions
    th = np.linspace(0.3, 359.3, 37)
    bd = Case(spec).boundary(S.planar(th, alpha=0.4))
    assert list(bd.region) == [ref_label(spec, t) for t in th]


def test_zero_force_direction_label():
    bd = Case(S.case_I_spec()).boundary(np.array([[0.0, 0.0, 1.0]]))
    assert bd.region[0] == "zero"
    np.testing.assert_allclose(bd.forces, 0.0)
