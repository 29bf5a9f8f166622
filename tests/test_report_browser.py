"""The report's 3-D views in a real browser: headless Chromium loads ``index.html`` from a
local file, and the test reads back what the page's script wrote into the DOM (the number
of drawn pixels of each canvas, script errors) and Chromium's console log; a screenshot of
a page holding one view of a known ellipsoid is checked against its projected outline.

Skipped when Chromium is absent, except in CI (environment variable CI set), where a
missing browser is a failure (``.ci/run`` installs it).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from test_report import make_dataset

from pipeline.mechanics.directions import spatial
from pipeline.report import build_report
from pipeline.report.document import View3D
from pipeline.report.html import render_html
from pipeline.report.view3d import surface_mesh

CANVAS = (640, 440)          # the canvas size html.py gives every view
#: the renderer draws the unit cube at this many pixels per unit (view3d.js)
PX_PER_UNIT = 0.3 * min(CANVAS)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--virtual-time-budget=10000"]


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (CI installs it in .ci/run)")
        pytest.skip("chromium is not installed")
    return exe


def _run(args: list[str]) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([_chromium(), *FLAGS, f"--user-data-dir={profile}", *args],
                              capture_output=True, text=True, timeout=180)


def _console_errors(stderr: str) -> list[str]:
    """Chromium's log lines about the page's console or uncaught exceptions."""
    return [ln for ln in stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("browser")
    return build_report(make_dataset(root / "demo"), root / "rep")


def test_report_views_render_without_errors(report):
    r = _run(["--enable-logging=stderr", "--v=0", "--dump-dom",
              (report / "index.html").as_uri()])
    assert r.returncode == 0, r.stderr[-2000:]
    dom = r.stdout
    html_tag = re.search(r"<html[^>]*>", dom).group(0)
    assert 'data-views-ready="1"' in html_tag, html_tag   # the renderer ran over 1 canvas
    assert "data-js-errors" not in html_tag, html_tag
    assert _console_errors(r.stderr) == []
    pixels = [int(v) for v in re.findall(r'<canvas[^>]*data-drawn-pixels="(\d+)"', dom)]
    assert len(pixels) == 1
    # the view of Fig. A: an ellipsoid scaled to the unit sphere, drawn as a disc of radius
    # PX_PER_UNIT (and the axes); an inscribed 162-vertex polyhedron covers a bit less
    disc = np.pi * PX_PER_UNIT ** 2
    assert 0.85 * disc < pixels[0] < 1.3 * disc


def test_screenshot_shows_the_projected_ellipsoid(tmp_path):
    import matplotlib.image as mpimg

    # an ellipsoid with semi-axes (0.5, 2, 1) sampled uniformly in the scaled view: in the
    # view it is the unit sphere, whose outline is a circle of PX_PER_UNIT pixels at any
    # rotation -- a known picture
    u = spatial(2000)
    semi = np.array([0.5, 2.0, 1.0])
    mesh = surface_mesh(u, u * semi, ["P1"] * len(u), colour_of=lambda lab: "#3366cc")
    page = tmp_path / "view.html"
    page.write_text(render_html([View3D("ellipsoid", mesh, "an ellipsoid")], tmp_path, "view"))
    shot = tmp_path / "shot.png"
    r = _run(["--enable-logging=stderr", "--v=0", "--window-size=800,600",
              f"--screenshot={shot}", page.as_uri()])
    assert r.returncode == 0 and shot.is_file(), r.stderr[-2000:]
    assert _console_errors(r.stderr) == []
    img = mpimg.imread(shot)[..., :3]
    # the surface's pixels: bluish (blue clearly above red), unlike the white page, the
    # grey axes and the black labels
    blue = (img[..., 2] - img[..., 0]) > 0.15
    area = blue.sum()
    assert 0.93 * np.pi * PX_PER_UNIT ** 2 < area < 1.02 * np.pi * PX_PER_UNIT ** 2
    # its outline is a circle: the blue pixels' centroid and spread match a disc
    yy, xx = np.nonzero(blue)
    radius = np.sqrt(area / np.pi)
    spread = np.sqrt(np.mean((xx - xx.mean()) ** 2 + (yy - yy.mean()) ** 2))
    assert abs(spread - radius / np.sqrt(2)) < 0.03 * radius  # a disc's RMS radius is R/sqrt2
    # shaded: lit and shadowed sides differ (a flat fill would be one colour)
    shades = img[blue][:, 2]
    assert shades.max() - shades.min() > 0.15


def test_spatial_views_render_with_one_scale(tmp_path):
    """A spatial case's linear and angular views (report.spatial.section_mesh): a sphere of
    radius 2 m/s^2 and an ellipsoid of semi-axes (1, 2, 4) rad/s^2 with one common scale. The
    sphere is the unit sphere in the view (a disc of PX_PER_UNIT pixels at any rotation); the
    ellipsoid, scaled by its longest semi-axis, covers less than that disc."""
    import pandas as pd

    from pipeline.report.spatial import section_mesh

    u = spatial(800)
    lin = pd.DataFrame({"dx": u[:, 0], "dy": u[:, 1], "dz": u[:, 2], "radius": 2.0})
    r = 1.0 / np.sqrt((u ** 2) @ (1.0 / np.array([1.0, 2.0, 4.0]) ** 2))
    ang = pd.DataFrame({"dalpha_x": u[:, 0], "dalpha_y": u[:, 1], "dalpha": u[:, 2],
                        "radius": r})
    views = [View3D("lin", section_mesh(lin, "linear"), "linear"),
             View3D("ang", section_mesh(ang, "angular"), "angular")]
    page = tmp_path / "views.html"
    page.write_text(render_html(views, tmp_path, "views"))
    res = _run(["--enable-logging=stderr", "--v=0", "--dump-dom", page.as_uri()])
    assert res.returncode == 0, res.stderr[-2000:]
    html_tag = re.search(r"<html[^>]*>", res.stdout).group(0)
    assert "data-js-errors" not in html_tag and _console_errors(res.stderr) == []
    sphere, ellipsoid = [int(v) for v in
                         re.findall(r'<canvas[^>]*data-drawn-pixels="(\d+)"', res.stdout)]
    disc = np.pi * PX_PER_UNIT ** 2
    assert 0.85 * disc < sphere < 1.3 * disc
    assert 0 < ellipsoid < 0.8 * sphere
