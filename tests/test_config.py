"""Config layer: resolve_case, merge_defaults, sweep files, expansion, case ids."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import systems as S
import yaml

import pipeline
from pipeline.config import (
    case_id,
    config_hash,
    expand_cases,
    load_sweep,
    merge_defaults,
    parse_sweep,
    resolve_case,
)
from pipeline.config.plan import Samples
from pipeline.errors import ConfigError, InputError

ROOT = Path(__file__).resolve().parents[1]


def sweep_doc(**extra) -> dict:
    return {"name": "t", "samples": {"planar": 8}, "systems": {"s": S.case_I_dict()}, **extra}


# ---------------------------------------------------------------------------------- resolve

def test_resolve_fills_documented_defaults():
    spec = resolve_case(S.case_I_dict())
    assert (spec.object_mass, spec.object_inertia) == (1.0, 1.0 / 6.0)
    assert (spec.policy, spec.torque_norm, spec.class_b_pusher, spec.class_b_squeeze) == \
        ("class_B", "l2", "best", "contact_line")
    r = spec.robots[0]
    assert r.com == (0.5, 0.5) and r.inertia == (1 / 12, 1 / 12) and r.torque_limit == (1.0, 1.0)
    assert r.point == (-0.5, 0.0) and r.q_deg == (90.0, -90.0) and r.mu == 0.5


def test_partial_object_takes_the_default_for_the_rest():
    spec = resolve_case(S.case_I_dict(object={"mass": 3.0}))
    assert (spec.object_mass, spec.object_inertia) == (3.0, 1.0 / 6.0)


def test_resolve_uses_given_optional_lists_and_three_links():
    d = S.case_I_dict()
    d["robots"][0] = S.robot_dict(-0.5, 0, q=(90, -45, -45), com=[0.1, 0.2, 0.3],
                           inertia=[1, 2, 3], torque_limit=[3, 2, 1])
    r = resolve_case(d).robots[0]
    assert r.n_links == 3 and r.com == (0.1, 0.2, 0.3) and r.inertia == (1.0, 2.0, 3.0)
    assert r.torque_limit == (3.0, 2.0, 1.0)


def test_resolve_stores_floats_so_int_and_float_spellings_agree():
    a = resolve_case(S.case_I_dict(object={"mass": 1, "inertia": 0.5}))
    b = resolve_case(S.case_I_dict(object={"mass": 1.0, "inertia": 0.5}))
    assert a == b and isinstance(a.object_mass, float)
    assert case_id(a, Samples()) == case_id(b, Samples())


@pytest.mark.parametrize("given, stored", [(1, "1"), (2, "2"), ("2", "2"), ("best", "best")])
def test_class_b_pusher_accepts_ints(given, stored):
    assert resolve_case(S.case_I_dict(class_b_pusher=given)).class_b_pusher == stored


def test_system_level_mu_overrides_contact_mu_and_makes_it_optional():
    d = S.case_I_dict(mu=[0.1, 0.9])
    del d["robots"][1]["contact"]["mu"]
    spec = resolve_case(d)
    assert [r.mu for r in spec.robots] == [0.1, 0.9]


def _set(d: dict, path: str, value) -> dict:
    node = d
    parts = path.split(".")
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node[p]
    last = parts[-1]
    if value is KeyError:
        del node[last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return d


BAD = [
    # (path to set, value, key named in the error, text in the error)
    ("robots.0.links.length", [1.0], "robots.0.links.length", "fewer than two links"),
    ("robots.0.links.mass", [1.0, 1.0, 1.0], "robots.0.links.mass", "has 3 entries"),
    ("robots.0.q_deg", [90, -45, 0], "robots.0.q_deg", "has 3 joint angles"),
    ("robots.0.links.torque_limit", [1, 0], "robots.0.links.torque_limit.1", "> 0"),
    ("robots.0.links.inertia", [1, -1], "robots.0.links.inertia.1", "> 0"),
    ("robots.0.links.com", [-0.1, 0.5], "robots.0.links.com.0", ">= 0"),
    ("robots.0.links.length", [1.0, 0.0], "robots.0.links.length.1", "> 0"),
    ("robots.1.contact.mu", -0.5, "robots.1.contact.mu", ">= 0"),
    ("robots.1.contact.mu", True, "robots.1.contact.mu", "boolean"),
    ("robots.1.contact.mu", "0.5", "robots.1.contact.mu", "a string"),
    ("robots.1.contact.normal_deg", float("inf"), "robots.1.contact.normal_deg", "not finite"),
    ("robots.1.contact.point", [0.5], "robots.1.contact.point", "list of 2 numbers"),
    ("robots.1.contact.point", "here", "robots.1.contact.point", "list of 2 numbers"),
    ("robots.1.contact.point", [-0.5, 1e-13], "robots.1.contact.point", "coincides"),
    ("robots.1.contact.muu", 1, "robots.1.contact.muu", "did you mean 'mu'"),
    ("robots.1.q_deg", KeyError, "robots.1.q_deg", "missing required key"),
    ("object", {"mass": 1.0, "volume": 1.0}, "object.volume", "valid choices: mass, inertia"),
    ("object", {"mass": -1.0, "inertia": 1.0}, "object.mass", "> 0"),
    ("object", {"mass": 1.0, "inertia": 0}, "object.inertia", "> 0"),
    ("object", [1.0, 1.0], "object", "a mapping"),
    ("policy", "class_b", "policy", "did you mean 'class_B'"),
    ("torque_norm", "l1", "torque_norm", "l2_per_robot"),
    ("class_b_pusher", 3, "class_b_pusher", "best"),
    ("class_b_pusher", True, "class_b_pusher", "best"),
    ("class_b_squeeze", "line", "class_b_squeeze", "contact_line"),
    ("mu", [0.5], "mu", "list of 2 numbers"),
    ("mu", [0.5, float("nan")], "mu.1", "not finite"),
    ("robots", [S.robot_dict(-0.5, 0)], "robots", "fewer than two robots"),
    ("robots", "two", "robots", "a list of robots"),
    ("name", "", "name", "non-empty string"),
    ("polcy", "class_B", "polcy", "did you mean 'policy'"),
]


@pytest.mark.parametrize("path, value, key, text", BAD, ids=[f"{b[0]}={b[1]!r}" for b in BAD])
def test_resolve_rejects_with_key_and_expectation(path, value, key, text):
    d = _set(S.case_I_dict(), path, value)
    with pytest.raises(ConfigError) as err:
        resolve_case(d, source="f.yaml", key="systems.s")
    msg = str(err.value)
    assert err.value.key == f"systems.s.{key}", msg
    assert msg.startswith("f.yaml: systems.s.") and text in msg, msg


def test_class_b_and_c_need_exactly_two_robots_but_optimal_policies_take_three():
    three = S.case_I_dict()
    three["robots"].append(S.robot_dict(0.0, 90, q=(0, 90)))
    three["robots"][2]["contact"]["point"] = [0.0, -0.5]
    for policy in ("class_B", "class_C"):
        with pytest.raises(ConfigError, match="exactly 2 robots"):
            resolve_case({**three, "policy": policy})
    assert resolve_case({**three, "policy": "optimal_wrench"}).m == 3


def test_coincident_contacts_are_refused_for_every_pair_and_in_swept_cases():
    # the config layer is the only check: three robots, the third on the first's point
    three = S.case_I_dict(policy="optimal_wrench")
    three["robots"].append(S.robot_dict(-0.5, 90, q=(0, 90)))
    with pytest.raises(ConfigError) as err:
        resolve_case(three, key="systems.s")
    assert err.value.key == "systems.s.robots.2.contact.point"
    assert "coincides with robots.0.contact.point" in str(err.value)
    # an axis that moves robot 2 onto robot 1 in one case only: the case is named
    doc = sweep_doc(sweep={"robots.1.contact.point": [[0.5, 0.0], [-0.5, 0.0]]})
    with pytest.raises(ConfigError) as err:
        parse_sweep(doc)
    assert err.value.key == "systems.s.robots.1.contact.point"
    assert "robots.1.contact.point=[-0.5, 0.0]" in str(err.value)


def test_resolve_does_not_modify_its_input():
    d = S.case_I_dict(policy="class_C")
    before = copy.deepcopy(d)
    resolve_case(d)
    assert d == before


def test_to_dict_round_trip_through_resolve_and_case_from_dict():
    spec = resolve_case(S.case_I_dict(policy="class_C", class_b_pusher=2, mu=[0.1, 0.9]))
    again = resolve_case(json.loads(json.dumps(spec.to_dict())))
    assert again == spec
    case = pipeline.case_from_dict(json.loads(json.dumps(spec.to_dict())))
    assert case.spec == spec


# ---------------------------------------------------------------------------------- merge

def test_merge_defaults_is_deep_system_wins_and_lists_replace():
    defaults = {"object": {"mass": 2.0, "inertia": 0.3}, "policy": "class_C",
                "robots": [1, 2, 3]}
    sys_ = {"object": {"mass": 5.0}, "robots": [9]}
    before = copy.deepcopy((defaults, sys_))
    out = merge_defaults(defaults, sys_)
    assert out == {"object": {"mass": 5.0, "inertia": 0.3}, "policy": "class_C", "robots": [9]}
    assert (defaults, sys_) == before
    out["object"]["inertia"] = 0.0
    assert defaults["object"]["inertia"] == 0.3


def test_merge_defaults_unshares_yaml_aliases():
    doc = yaml.safe_load("l: &l {length: [1, 1]}\nrobots: [{links: *l}, {links: *l}]")
    assert doc["robots"][0]["links"] is doc["robots"][1]["links"]
    out = merge_defaults({}, doc)
    out["robots"][0]["links"]["length"][0] = 7
    assert out["robots"][1]["links"]["length"] == [1, 1]


# ---------------------------------------------------------------------------------- sweep

def test_expand_order_is_systems_then_product_last_axis_fastest():
    doc = sweep_doc(sweep={"policy": ["class_B", "class_C"],
                           "robots.0.q_deg.1": {"linspace": [-150, -30, 3]}})
    doc["systems"]["t"] = S.case_I_dict()
    cfg = parse_sweep(doc)
    got = [(c["name"], v["policy"], v["robots.0.q_deg.1"]) for c, v in expand_cases(cfg)]
    want = [(s, p, q) for s in ("s", "t") for p in ("class_B", "class_C")
            for q in (-150.0, -90.0, -30.0)]
    assert got == want
    assert [c.index for c in cfg.cases] == list(range(12))
    assert cfg.cases[4].spec.robots[0].q_deg == (90.0, -90.0)
    assert cfg.cases[4].spec.policy == "class_C"


def test_linspace_axis_values():
    cfg = parse_sweep(sweep_doc(sweep={"object.mass": {"linspace": [0.5, 2.0, 4]}}))
    assert cfg.sweep["object.mass"].values == (0.5, 1.0, 1.5, 2.0)
    assert [c.spec.object_mass for c in cfg.cases] == [0.5, 1.0, 1.5, 2.0]
    single = parse_sweep(sweep_doc(sweep={"object.mass": {"linspace": [3, 9, 1]}}))
    assert single.sweep["object.mass"].values == (3.0,)


def test_mu_axis_sets_each_robot_and_system_mu_is_overridden_by_axis():
    doc = sweep_doc(sweep={"mu": [[0.1, 0.9], [0.3, 0.7]]})
    doc["systems"]["s"]["mu"] = [0.2, 0.2]
    cfg = parse_sweep(doc)
    assert [[r.mu for r in c.spec.robots] for c in cfg.cases] == [[0.1, 0.9], [0.3, 0.7]]


def test_per_system_sweep_overrides_removes_and_adds_axes():
    doc = sweep_doc(sweep={"mu": [[0.5, 0.5], [0.1, 0.9]], "policy": ["class_B", "class_C"]})
    doc["systems"]["one"] = {**S.case_I_dict(), "sweep": {"mu": [[0.5, 0.5]]}}
    doc["systems"]["none"] = {**S.case_I_dict(policy="optimal_wrench"),
                              "sweep": {"policy": None, "object.mass": [1.0, 2.0]}}
    cfg = parse_sweep(doc)
    count = {n: sum(c.system == n for c in cfg.cases) for n in cfg.systems}
    assert count == {"s": 4, "one": 2, "none": 4}
    none = [c for c in cfg.cases if c.system == "none"]
    assert {c.spec.policy for c in none} == {"optimal_wrench"}
    assert list(none[0].axis_values) == ["mu", "object.mass"]
    assert cfg.axis_kinds == {"mu": "list", "policy": "string", "object.mass": "double"}


def test_axis_on_aliased_robots_changes_only_the_named_robot(tmp_path):
    text = """
name: alias
x-links: {two: &two {length: [1, 1], mass: [1, 1]}}
sweep: {robots.0.links.length.0: [1.0, 1.5]}
systems:
  s:
    robots:
      - {links: *two, q_deg: [90, -90], contact: {point: [-0.5, 0], normal_deg: 0, mu: 0.5}}
      - {links: *two, q_deg: [90, 90], contact: {point: [0.5, 0], normal_deg: 180, mu: 0.5}}
"""
    path = tmp_path / "alias.yaml"
    path.write_text(text)
    cfg = load_sweep(path)
    assert [c.spec.robots[0].length for c in cfg.cases] == [(1.0, 1.0), (1.5, 1.0)]
    assert [c.spec.robots[1].length for c in cfg.cases] == [(1.0, 1.0), (1.0, 1.0)]
    assert cfg.text == text


def test_class_b_pusher_axis_is_a_string_column():
    cfg = parse_sweep(sweep_doc(sweep={"class_b_pusher": ["best", 1, 2]}))
    assert cfg.sweep["class_b_pusher"].values == ("best", "1", "2")
    assert [c.spec.class_b_pusher for c in cfg.cases] == ["best", "1", "2"]


@pytest.mark.parametrize("axes, key", [
    ({"robots.0.q_deg.2": [1, 2]}, "sweep.robots.0.q_deg.2"),
    ({"robots.0.contact.friction": [0.1]}, "sweep.robots.0.contact.friction"),
    ({"object.mass.0": [1.0]}, "sweep.object.mass.0"),
    ({"name": ["a", "b"]}, "sweep.name"),
    ({"object.mass": [1.0, [1.0]]}, "sweep.object.mass"),
    ({"object.mass": [True, False]}, "sweep.object.mass"),
    ({"object.mass": {"range": [1, 2]}}, "sweep.object.mass.range"),
    ({"object.mass": 1.0}, "sweep.object.mass"),
])
def test_bad_axes_name_the_axis(axes, key):
    with pytest.raises(ConfigError) as err:
        parse_sweep(sweep_doc(sweep=axes), source="x.yaml")
    assert err.value.key == key and str(err.value).startswith("x.yaml: "), str(err.value)


def test_a_bad_value_from_an_axis_names_the_case():
    with pytest.raises(ConfigError) as err:
        parse_sweep(sweep_doc(sweep={"robots.1.links.mass.0": [1.0, -2.0]}))
    assert err.value.key == "systems.s.robots.1.links.mass.0"
    assert "robots.1.links.mass.0=-2.0" in str(err.value)


def test_identical_cases_are_rejected():
    doc = sweep_doc(sweep={"robots.0.contact.mu": [0.2, 0.3], "mu": [[0.5, 0.5]]})
    with pytest.raises(ConfigError, match="identical"):
        parse_sweep(doc)


def test_singular_posture_is_not_a_config_error():
    doc = sweep_doc(sweep={"robots.0.q_deg.1": [0.0, -90.0]})
    assert len(parse_sweep(doc).cases) == 2


@pytest.mark.parametrize("section, key", [
    ({"parallel": {"workers": 0}}, "parallel.workers"),
    ({"parallel": {"batch_size": 2.5}}, "parallel.batch_size"),
    ({"parallel": {"address": 8786}}, "parallel.address"),
    ({"samples": {"planar": -1}}, "samples.planar"),
    ({"samples": {"spatial": True}}, "samples.spatial"),
    ({"samples": {"cuts": 3}}, "samples.cuts"),
    ({"name": "a/b"}, "name"),
    ({"name": "a b"}, "name"),
    ({"systems": {}}, "systems"),
    ({"systems": {"a.b": S.case_I_dict()}}, "systems.a.b"),
    ({"report": {"figures": [{"id": "F", "system": "nope"}]}}, "report.figures.0.system"),
    ({"report": {"figures": [{"id": "F"}, {"id": "F"}]}}, "report.figures.1.id"),
    ({"report": {"figures": [{"id": "F", "policy": "class_Z"}]}}, "report.figures.0.policy"),
])
def test_bad_sections(section, key):
    with pytest.raises(ConfigError) as err:
        parse_sweep({**sweep_doc(), **section}, source="x.yaml")
    assert err.value.key == key, str(err.value)


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="no such config file"):
        load_sweep(tmp_path / "nope.yaml")


def test_parallel_defaults_and_x_keys_are_ignored():
    cfg = parse_sweep({**sweep_doc(), "x-anchors": {"a": 1}})
    assert (cfg.parallel.workers, cfg.parallel.backend, cfg.parallel.address,
            cfg.parallel.batch_size) == (2, "loky", None, 25)
    assert cfg.samples == Samples(planar=8, spatial=0, sections=0)


# ---------------------------------------------------------------------------------- ids, hash

def test_case_id_depends_on_case_and_samples_only():
    spec = resolve_case(S.case_I_dict())
    cid = case_id(spec, Samples(planar=8))
    assert len(cid) == 16 and int(cid, 16) >= 0
    assert case_id(resolve_case(S.case_I_dict()), Samples(planar=8)) == cid
    assert case_id(spec, Samples(planar=9)) != cid
    assert case_id(resolve_case(S.case_I_dict(policy="class_C")), Samples(planar=8)) != cid


def test_config_hash_ignores_how_to_run_but_not_what_to_compute():
    base = config_hash(parse_sweep(sweep_doc()))
    same = [{"parallel": {"workers": 7, "backend": "dask"}},
            {"report": {"figures": [{"id": "x"}]}}]
    for extra in same:
        assert config_hash(parse_sweep({**sweep_doc(), **extra})) == base
    different = [{"samples": {"planar": 9}}, {"parallel": {"batch_size": 3}},
                 {"sweep": {"object.mass": [1.0]}}]
    for extra in different:
        assert config_hash(parse_sweep({**sweep_doc(), **extra})) != base


# ---------------------------------------------------------------------------------- shipped

def test_paper_config_has_the_three_case_studies():
    cfg = load_sweep(ROOT / "configs" / "paper.yaml")
    assert cfg.name == "paper"
    assert cfg.samples == Samples(planar=720, spatial=642, sections=360)
    per = {n: [c for c in cfg.cases if c.system == n] for n in ("case-I", "case-II", "case-III")}
    assert [len(v) for v in per.values()] == [15, 15, 5]
    mus = {n: {tuple(r.mu for r in c.spec.robots) for c in v} for n, v in per.items()}
    assert mus["case-I"] == mus["case-II"] == {(0.5, 0.5), (0.3, 0.7), (0.1, 0.9)}
    assert mus["case-III"] == {(0.5, 0.5)}
    assert {c.spec.policy for c in per["case-III"]} == {
        "class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze"}
    iii = per["case-III"][0].spec
    assert iii.robots[0].q_deg == (90.0, -90.0, 45.0) and iii.robots[0].normal_deg == 45.0
    assert per["case-II"][0].spec.robots[1].q_deg == (90.0, 45.0, 45.0)
    assert per["case-I"][0].spec.object_inertia == pytest.approx(1 / 6, rel=1e-15)
    ids = [f["id"] for f in cfg.report["figures"]]
    assert ids == ["Fig. 11a", "Fig. 11b", "Fig. 12a", "Fig. 12b", "Fig. 14a", "Fig. 14b",
                   "Fig. 15a", "Fig. 15b", "Fig. 17", "Fig. 18", "Fig. 17 (normal squeeze)"]
    normal = [c for c in cfg.cases if c.system == "case-III-normal-squeeze"]
    assert {(c.spec.class_b_squeeze, c.spec.class_b_pusher, c.spec.policy) for c in normal} == {
        ("normal", p, "class_B") for p in ("best", "1", "2")}
    assert all(c.spec.robots == iii.robots for c in normal)


def test_example_config_validates_with_linspace_and_mass_axes():
    cfg = load_sweep(ROOT / "configs" / "example-sweep.yaml")
    assert set(cfg.sweep) >= {"robots.0.q_deg.1", "object.mass", "mu", "policy"}
    assert np.allclose(cfg.sweep["robots.0.q_deg.1"].values, np.linspace(-180, 0, 7))
    assert len(cfg.cases) == 7 * 2 * 2 * 3


def test_typos_in_system_and_defaults_keys_are_caught_where_they_are():
    doc = sweep_doc()
    doc["systems"]["s"]["swep"] = {"mu": [[0.5, 0.5]]}
    with pytest.raises(ConfigError, match="did you mean 'sweep'") as err:
        parse_sweep(doc)
    assert err.value.key == "systems.s.swep"
    with pytest.raises(ConfigError) as err:
        parse_sweep({**sweep_doc(), "defaults": {"torque_nrom": "l2"}})
    assert err.value.key == "defaults.torque_nrom"


def test_report_figures_select_cases_by_options_and_axes():
    doc = sweep_doc(sweep={"mu": [[1, 1], [0.5, 0.5]], "object.mass": [1, 2]})
    ok = [{"id": "a", "system": "s", "mu": [1.0, 1.0]},
          {"id": "b", "system": "s", "object.mass": 2.0, "policy": "class_B"},
          {"id": "c", "policy": "class_C"}]           # no system: not checked against cases
    cfg = parse_sweep({**doc, "report": {"figures": ok}})
    assert cfg.report["figures"][1] == ok[1]            # kept as given
    # a key that is neither an option nor an axis of the sweep (a misspelt one would select
    # more cases than meant), and a report key other than figures
    for fig, key in (({"id": "x", "system": "s", "colour": "red"}, "report.figures.0.colour"),
                     ({"id": "x", "object.mas": 2.0}, "report.figures.0.object.mas")):
        with pytest.raises(ConfigError, match="unknown key") as err:
            parse_sweep({**doc, "report": {"figures": [fig]}})
        assert err.value.key == key and "object.mass" in str(err.value)
    with pytest.raises(ConfigError, match="valid choices: figures") as err:
        parse_sweep({**doc, "report": {"figures": ok, "title": "x"}})
    assert err.value.key == "report.title"
    for bad in ({"id": "x", "system": "s", "object.mass": 3.0},
                {"id": "x", "system": "s", "policy": "class_C"},
                {"id": "x", "system": "s", "mu": [0.5, 1.0]}):
        with pytest.raises(ConfigError, match="matches no case"):
            parse_sweep({**doc, "report": {"figures": [bad]}})


def test_planned_cases_by_index_equal_the_expansion_order():
    """Mixed-radix indexing (used by the lazy plan) gives the same cases as expanding the
    cartesian products in order; slices and negative indices agree too."""
    cfg = load_sweep(ROOT / "configs" / "example-sweep.yaml")
    expanded = [(c.index, c.system, c.case_id, c.axis_values) for c in iter(cfg.cases)]
    by_index = [(c.index, c.system, c.case_id, c.axis_values)
                for c in (cfg.cases[i] for i in range(len(cfg.cases)))]
    assert by_index == expanded and len(expanded) == len(cfg.cases)
    assert [c.case_id for c in cfg.cases[3:11]] == [e[2] for e in expanded[3:11]]
    assert cfg.cases[-1].case_id == expanded[-1][2]
    with pytest.raises(IndexError):
        cfg.cases[len(cfg.cases)]
