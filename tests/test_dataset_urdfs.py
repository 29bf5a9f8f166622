"""A dataset holds the text of every URDF its spatial cases give by path (schema 4,
provenance ``pipeline.urdfs``), so a case rebuilds from the dataset alone: after the dataset
is moved and the config's folder is gone, the report draws its scene and refines its
section, and :func:`pipeline.case_from_dataset` gives the radii the sweep stored."""
from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest
import spatial_config_systems as SS
from spatial_systems import chain_urdf

import pipeline
from pipeline.cli import main
from pipeline.errors import ConfigError, DatasetError, InputError
from pipeline.report.curves import Curves
from pipeline.report.load import load_dataset
from pipeline.storage.schema import DIRECTION_COLUMNS, META_URDFS, PROVENANCE

#: a tiny three-joint arm (z, y, y; efforts 40 N m; tip frame ``tool``), written into the
#: config's folder and given by a path relative to it
TINY = chain_urdf("tiny", [("revolute", "z", 0.3, 2.0), ("revolute", "y", 0.35, 1.5),
                           ("revolute", "y", 0.3, 1.0)])


def _config(root, *, rel: str = "arms/tiny.urdf") -> str:
    d = SS.two_arm3_dict()
    for r in d["robots"]:
        r["urdf"], r["q_deg"] = rel, [0.0, -30.0, 100.0]
    return SS.sweep_yaml({"box": d}, sweep={"object.mass": [1.0, 2.0]},
                         samples={"planar": 12, "spatial": 8, "sections": 0})


@pytest.fixture(scope="module")
def moved(tmp_path_factory):
    """Swept by the command line with the URDF relative to the config file, swept again
    (a resume: nothing to compute), then moved to another folder; the config's folder is
    deleted. Returns (dataset dir, URDF file bytes, provenance text before the resume)."""
    tmp = tmp_path_factory.mktemp("urdfs")
    cfg_dir = tmp / "project"
    (cfg_dir / "arms").mkdir(parents=True)
    (cfg_dir / "arms" / "tiny.urdf").write_text(TINY)
    (cfg_dir / "s.yaml").write_text(_config(cfg_dir))
    out = cfg_dir / "data"
    assert main(["sweep", str(cfg_dir / "s.yaml"), "--out", str(out), "--quiet"]) == 0
    first = (out / PROVENANCE).read_text()
    assert main(["sweep", str(cfg_dir / "s.yaml"), "--out", str(out), "--quiet"]) == 0
    urdf_bytes = (cfg_dir / "arms" / "tiny.urdf").read_bytes()
    dest = tmp / "elsewhere" / "moved"
    dest.parent.mkdir()
    shutil.move(out, dest)
    shutil.rmtree(cfg_dir)
    return dest, urdf_bytes, first


def test_the_dataset_holds_each_path_urdf_once_keyed_by_its_sha256(moved):
    data, urdf_bytes, first = moved
    ds = pipeline.load(data)
    sha = hashlib.sha256(urdf_bytes).hexdigest()
    assert ds.manifest["schema_version"] == "4"
    assert ds.urdfs == {sha: urdf_bytes.decode()}         # two robots, one file, once
    spec = json.loads(ds.cases["case"].iloc[0])
    assert [r["urdf"] for r in spec["robots"]] == ["arms/tiny.urdf"] * 2    # as written
    assert {r["urdf_sha256"] for r in spec["robots"]} == {sha}
    assert (data / PROVENANCE).read_text() == first       # the resume wrote the same texts


def test_the_moved_dataset_rebuilds_its_cases_with_the_stored_radii(moved):
    data, _, _ = moved
    ds = pipeline.load(data)
    assert set(ds.cases["status"]) == {"ok"} and len(ds.cases) == 2
    for cid in ds.cases["case_id"]:
        case = pipeline.case_from_dataset(ds, cid)
        b = ds.boundary[ds.boundary["case_id"] == cid]
        assert set(b["kind"]) == {"planar", "linear", "angular"} and len(b) == 28
        r = case.radius(b[list(DIRECTION_COLUMNS)].to_numpy(float))
        np.testing.assert_allclose(r, b["radius"].to_numpy(), rtol=1e-9, atol=0)
        row = ds.cases.set_index("case_id").loc[cid]
        assert case.hold_torque == pytest.approx(row["hold_torque"], rel=1e-12)
        assert case.spec.object_mass == row["object.mass"]


def test_the_report_of_the_moved_dataset_draws_the_scene_and_refines(moved, tmp_path):
    data, _, _ = moved
    assert main(["report", str(data), "--out", str(tmp_path / "report")]) == 0
    figs = {p.name for p in (tmp_path / "report" / "figures").glob("*.png")}
    assert {"case-1.png", "case-1-scene.png"} <= figs
    md = (tmp_path / "report" / "index.md").read_text()
    assert "the scene: not drawn" not in md and "the case could not be rebuilt (" not in md
    assert "The section's boundary is refined between the stored samples." in md
    ds = load_dataset(data)
    curves = Curves(ds)
    assert all(curves.note(cid) == "" for cid in ds.cases["case_id"])


def _edit_provenance(src, dst, edit) -> None:
    shutil.copytree(src, dst)
    prov = json.loads((dst / PROVENANCE).read_text())
    edit(prov)
    (dst / PROVENANCE).write_text(json.dumps(prov))


def test_a_damaged_stored_text_is_refused(moved, tmp_path):
    data, _, _ = moved

    def damage(prov):
        texts = json.loads(prov[META_URDFS])
        prov[META_URDFS] = json.dumps({k: v.replace("0.35", "0.36") for k, v in texts.items()})

    _edit_provenance(data, tmp_path / "d", damage)
    ds = pipeline.load(tmp_path / "d")
    with pytest.raises(ConfigError, match="stored text of 'arms/tiny.urdf'.*the dataset is "
                                          "damaged"):
        pipeline.case_from_dataset(ds, ds.cases["case_id"].iloc[0])
    curves = Curves(load_dataset(tmp_path / "d"))
    assert "damaged" in curves.note(ds.cases["case_id"].iloc[0])


def test_a_dataset_without_texts_says_so_and_rebuilds_with_base_dir(moved, tmp_path):
    """A dataset of schema < 4 holds no URDF texts: case_from_dataset names the missing
    text; case_from_dict with the config's folder rebuilds the case as before."""
    data, urdf_bytes, _ = moved
    _edit_provenance(data, tmp_path / "d", lambda prov: prov.pop(META_URDFS))
    ds = pipeline.load(tmp_path / "d")
    assert ds.urdfs == {}
    cid = ds.cases["case_id"].iloc[0]
    with pytest.raises(ConfigError, match="arms/tiny.urdf: no such file.*the dataset holds no "
                                          "text of sha256"):
        pipeline.case_from_dataset(ds, cid)
    assert "the dataset holds no text" in Curves(load_dataset(tmp_path / "d")).note(cid)
    (tmp_path / "cfg" / "arms").mkdir(parents=True)
    (tmp_path / "cfg" / "arms" / "tiny.urdf").write_bytes(urdf_bytes)
    row = ds.cases.set_index("case_id").loc[cid]
    case = pipeline.case_from_dict(json.loads(row["case"]), base_dir=tmp_path / "cfg")
    b = ds.boundary[(ds.boundary["case_id"] == cid) & (ds.boundary["kind"] == "linear")]
    np.testing.assert_allclose(case.radius(b[list(DIRECTION_COLUMNS)].to_numpy(float)),
                               b["radius"].to_numpy(), rtol=1e-9, atol=0)


def test_stored_texts_that_are_not_an_object_of_strings_are_refused(moved, tmp_path):
    data, _, _ = moved

    def damage(prov):
        prov[META_URDFS] = "[1, 2]"

    _edit_provenance(data, tmp_path / "d", damage)
    ds = pipeline.load(tmp_path / "d")                    # the tables still read
    with pytest.raises(DatasetError, match="damaged pipeline.urdfs"):
        pipeline.case_from_dataset(ds, ds.cases["case_id"].iloc[0])


def test_an_unknown_case_id_is_an_input_error(moved):
    ds = pipeline.load(moved[0])
    with pytest.raises(InputError, match="no case 'nope'"):
        pipeline.case_from_dataset(ds, "nope")
