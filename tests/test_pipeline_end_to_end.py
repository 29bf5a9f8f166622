"""Config -> sweep -> dataset -> report on a real (small) sweep, checked against the core."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import systems as S

import pipeline
from pipeline.config import load_sweep
from pipeline.report import build_report
from pipeline.sweep.runner import run_sweep

CONFIG = """\
name: e2e
samples: {planar: 48, spatial: 24, sections: 24}
parallel: {workers: 1, batch_size: 4}
sweep:
  mu: [[0.5, 0.5], [0.1, 0.9]]
  policy: [class_B, class_C, optimal_force, optimal_wrench]
systems:
  case-I:
""" + S.case_I_yaml() + """\
report:
  figures:
    - {id: "Fig. 11a", system: case-I, policy: class_B, mu: [0.5, 0.5]}
"""


def test_sweep_then_report_on_real_cases(tmp_path: Path):
    path = tmp_path / "e2e.yaml"
    path.write_text(CONFIG)
    data = tmp_path / "data"
    run_sweep(load_sweep(path), out_dir=data, workers=1, progress=False)
    cases = pd.read_parquet(data / "cases.parquet")
    bnd = pd.read_parquet(data / "boundary.parquet")
    assert len(cases) == 8 and set(cases["status"]) == {"ok"}
    # containment promised by docs/method.md 5, read from the stored areas and volumes
    for _, g in cases.groupby(cases["mu"].map(tuple)):
        a = g.set_index("policy")["area"]
        v = g.set_index("policy")["volume"]
        assert a["class_B"] <= a["optimal_force"] * (1 + 1e-9)
        assert a["class_C"] <= a["optimal_force"] * (1 + 1e-9)
        assert a["optimal_wrench"] <= a["optimal_force"] * (1 + 1e-9)
        assert v["optimal_wrench"] <= v["optimal_force"] * (1 + 1e-3)
    # a stored boundary row, rebuilt from the row's case JSON
    row = cases.iloc[5]
    case = pipeline.case_from_dict(json.loads(row["case"]))
    b = bnd[(bnd["case_id"] == row["case_id"]) & (bnd["kind"] == "planar")]
    d = b[["dx", "dy", "dalpha"]].to_numpy()
    np.testing.assert_allclose(case.radius(d), b["radius"].to_numpy(), rtol=1e-12)
    # boundary points satisfy point = radius * direction
    np.testing.assert_allclose(b["ax"], b["radius"] * b["dx"], rtol=1e-12, atol=1e-15)
    out = build_report(data, tmp_path / "report")
    html = (Path(out) / "index.html").read_text()
    assert "Fig. 11a" in html and "data:image/png;base64," in html
