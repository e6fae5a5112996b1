"""``barleydem params``: the listing is the field specs that validate scenario files."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem import scenario
from barleydem.cli import main
from barleydem.scenario import ScenarioError
from barleydem.virtual import get_test


def run(*args):
    return CliRunner().invoke(main, ["params", *args])


def listing(*args):
    res = run(*args, "--json")
    assert res.exit_code == 0, res.output
    return json.loads(res.output)["tests"]


def test_scenario_listing_has_every_field_with_value_unit_range_and_doc():
    sc = scenario.load("quick-rigid")
    (d,) = listing("--scenario", "quick-rigid")
    assert d["test"] == "repose" and d["scenario"]["name"] == "quick-rigid"
    assert [Path(b).stem for b in d["scenario"]["bases"]] == ["paper-rigid"]
    rows = {r["name"]: r for r in d["sections"]["params"]}
    fields = dataclasses.fields(type(sc.params))
    assert list(rows) == [f.name for f in fields]
    for f in fields:
        r, meta = rows[f.name], f.metadata
        value = getattr(sc.params, f.name)
        assert r["value"] == (list(value) if isinstance(value, tuple) else value), f.name
        assert (r["unit"], r["lo"], r["hi"], r["doc"]) == (meta["unit"], meta["lo"], meta["hi"], meta["doc"])
    assert rows["n_stems"]["value"] == 180 and rows["n_stems"]["default"] == 450
    assert rows["friction_ss"]["factor"] == "x2" and rows["n_stems"]["factor"] is None
    assert d["factors"] == [{"id": f.id, "param": f.param, "low": f.low, "high": f.high, "label": f.label,
                             "unit": ""} for f in sc.factors]
    cal = {r["name"]: r["value"] for r in d["sections"]["calibration"]}
    assert cal == {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(sc.calibration).items()}
    assert {r["name"] for r in d["sections"]["target"]} == {"response", "value", "cv_percent", "repeats", "values"}


def test_listed_ranges_are_the_ranges_the_validator_enforces():
    sc = scenario.load("quick-rigid")
    (d,) = listing("--test", "repose")
    checked = 0
    for r in d["sections"]["params"]:
        if r["type"] not in ("int", "float") or r["hi"] is None:
            continue
        too_big = r["hi"] * 2 + 1
        with pytest.raises(ScenarioError) as exc:
            sc.with_params({r["name"]: too_big})
        assert r["allowed"] in str(exc.value), (r["name"], r["allowed"], str(exc.value))
        checked += 1
    assert checked > 30


def test_factor_units_come_from_the_parameter_spec():
    (d,) = listing("--scenario", "quick-flexible")
    units = {f["id"]: f["unit"] for f in d["factors"]}
    assert units == {"x7": "N/m3", "x8": "N/m3", "x9": "Pa", "x10": "Pa", "x11": "mm"}
    lows = {f["id"]: f["low"] for f in d["factors"]}
    assert lows["x7"] == 1.0e12 and lows["x11"] == 0.28       # x11 inherited from paper-flexible


def test_test_listing_shows_defaults_and_no_values():
    (d,) = listing("--test", "bend")
    bend = get_test("bend")
    rows = {r["name"]: r for r in d["sections"]["params"]}
    assert set(rows) == {f.name for f in dataclasses.fields(bend.Params)}
    assert rows["stem_length_mm"]["default"] == 100.0 and rows["stem_length_mm"]["value"] is None
    assert rows["section"]["choices"] == ["hollow", "solid"] and d["factors"] == [] and d["scenario"] is None
    target = {r["name"]: r for r in d["sections"]["target"]}
    assert target["response"]["required"] and target["cv_percent"]["default"] == 0.0


def test_without_options_every_test_is_listed():
    assert [d["test"] for d in listing()] == ["repose", "bend"]


def test_text_output_lists_parameters_and_factors():
    res = run("--scenario", "paper-rigid-300")
    assert res.exit_code == 0, res.output
    out = res.output
    assert "scenario paper-rigid-300" in out and "base " in out
    line = next(x for x in out.splitlines() if x.startswith("n_stems "))
    assert line.split()[:3] == ["n_stems", "300", "450"] and "[3, 5000]" in line
    fac = next(x for x in out.splitlines() if x.startswith("x2 "))
    assert fac.split()[:4] == ["x2", "friction_ss", "0.5", "0.9"] and "static friction stem-stem" in fac
    assert "[calibration]" in out and "[machine]" in out and "[factors]" in out
    assert "nan" not in out.lower().split()


def test_bad_scenario_name_exits_2_listing_known_names():
    res = run("--scenario", "no-such-scenario")
    assert res.exit_code == 2
    assert "no-such-scenario: scenario: no such scenario; known names:" in res.output and "quick-rigid" in res.output
    assert "Traceback" not in res.output


def test_scenario_of_another_test_exits_2():
    res = run("--scenario", "quick-rigid", "--test", "bend")
    assert res.exit_code == 2 and "is a 'repose' scenario, not 'bend'" in res.output


def test_unknown_test_exits_2():
    res = run("--test", "shear")
    assert res.exit_code == 2 and "repose" in res.output and "bend" in res.output


def test_params_is_a_registered_command():
    res = CliRunner().invoke(main, ["--help"])
    assert res.exit_code == 0 and "params" in res.output
