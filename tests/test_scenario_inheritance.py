"""Scenario inheritance (``[scenario] base``): merge rules, refusals, and unchanged shipped scenarios."""
from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem import scenario, scenario_toml
from barleydem.campaign.campaign import Campaign, scenario_dict, scenario_hash
from barleydem.cli import main
from barleydem.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = json.loads((Path(__file__).parent / "golden" / "scenarios_resolved.json").read_text())
TINY = ROOT / "tests" / "data" / "scenarios" / "tiny-rigid.toml"


@pytest.mark.parametrize("path", sorted(GOLDEN))
def test_rewritten_scenarios_resolve_exactly_as_before(path):
    """Golden values: first from the flat files of 412b1c6 (before ``base``); regenerated only for deliberate
    value changes (``regenerate.py scenarios``), so run ids never change silently."""
    sc = scenario.load(str(ROOT / path))
    old = GOLDEN[path]
    assert scenario_dict(sc) == old["scenario"]
    assert scenario_hash(sc) == old["hash"]  # so run ids and campaign folders do not change
    assert dataclasses.asdict(sc.machine) == old["machine"] and sc.description == old["description"]


def test_the_repose_and_bend_scenarios_share_via_base():
    for name, base in (("quick-rigid", "paper-rigid"), ("paper-rigid-300", "paper-rigid"),
                       ("quick-flexible", "paper-flexible")):
        sc = scenario.load(name)
        assert [Path(b).stem for b in sc.bases] == [base]
        text = (scenario.SCENARIO_DIR / f"{name}.toml").read_text()
        assert len(text.splitlines()) < 0.7 * len((scenario.SCENARIO_DIR / f"{base}.toml").read_text().splitlines())


def _child(tmp_path, name, text, base=None):
    head = f'[scenario]\nname = "{name}"\n' + (f'base = "{base}"\n' if base else "")
    f = tmp_path / f"{name}.toml"
    f.write_text(head + text)
    return f


def test_child_states_only_what_differs(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(TINY.read_text())
    f = _child(tmp_path, "child", "[params]\nn_stems = 15\nstem_lengths_mm = [20.0, 30.0, 40.0]\n"
                                  "[factors.x2]\nhigh = 0.8\n[factors.x9]\nparam = \"poisson_stem\"\n"
                                  "low = 0.3\nhigh = 0.4\n[calibration]\nreplicates = 3\n", base="base.toml")
    sc, b = scenario.load(str(f)), scenario.load(str(base))
    assert sc.name == "child" and sc.test == "repose" and sc.description == b.description
    assert sc.source == str(f) and sc.bases == (str(base),)
    assert sc.params.n_stems == 15
    assert dataclasses.replace(sc.params, n_stems=12) == b.params           # the rest is inherited
    x2 = sc.factor("x2")
    assert (x2.param, x2.low, x2.high, x2.label) == ("friction_ss", 0.5, 0.8, "static friction stem-stem")
    assert [f.id for f in sc.factors] == ["x1", "x2", "x3", "x4", "x5", "x6", "x9"]  # base order, then new
    assert sc.calibration.replicates == 3 and sc.calibration.pb_runs == b.calibration.pb_runs
    assert sc.target == b.target and sc.machine == b.machine


def test_lists_replace_the_base_list_whole(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(TINY.read_text())
    f = _child(tmp_path, "two", "[params]\nstem_lengths_mm = [20.0, 40.0]\nn_stems = 12\n", base="base.toml")
    assert scenario.load(str(f)).params.stem_lengths_mm == (20.0, 40.0)


def test_chain_of_three_by_relative_path_and_by_name(tmp_path):
    (tmp_path / "sub").mkdir()
    mid = _child(tmp_path / "sub", "mid", "[params]\nn_stems = 150\n", base="paper-rigid")
    top = _child(tmp_path, "top", "[params]\nlift_speed_m_s = 0.05\n", base="sub/mid.toml")
    sc = scenario.load(str(top))
    assert (sc.params.n_stems, sc.params.lift_speed_m_s) == (150, 0.05)
    assert sc.params.tube_diameter_mm == 50.0 and sc.calibration.replicates == 54   # from paper-rigid
    assert sc.bases == (str(mid), str(scenario.SCENARIO_DIR / "paper-rigid.toml"))


def test_cycle_is_refused_naming_file_key_and_loop(tmp_path):
    a = _child(tmp_path, "a", "", base="b.toml")
    _child(tmp_path, "b", "", base="a.toml")
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(a))
    assert str(exc.value) == (f"{tmp_path / 'b.toml'}: scenario.base: inheritance cycle: "
                              f"{a} -> {tmp_path / 'b.toml'} -> {a}")


def test_self_base_is_a_cycle(tmp_path):
    a = _child(tmp_path, "a", "", base="a.toml")
    with pytest.raises(ScenarioError, match=r"a\.toml: scenario\.base: inheritance cycle: .*a\.toml -> .*a\.toml$"):
        scenario.load(str(a))


def test_missing_base_name_lists_known_scenarios(tmp_path):
    f = _child(tmp_path, "c", "", base="paper-rigid-3000")
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(f))
    msg = str(exc.value)
    assert msg.startswith(f"{f}: scenario.base: no such scenario 'paper-rigid-3000'; known names: ")
    assert "paper-rigid-300" in msg and "quick-flexible" in msg


def test_missing_base_file_says_where_it_looked(tmp_path):
    f = _child(tmp_path, "c", "", base="nope.toml")
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(f))
    assert str(exc.value) == (f"{f}: scenario.base: no such file 'nope.toml' (looked for {tmp_path / 'nope.toml'}, "
                              f"relative to this file's folder)")


@pytest.mark.parametrize("value", ["3", '""', "[\"paper-rigid\"]"])
def test_base_must_be_a_name_or_a_file(tmp_path, value):
    f = tmp_path / "c.toml"
    f.write_text(f'[scenario]\nname = "c"\nbase = {value}\n')
    with pytest.raises(ScenarioError, match=r"c\.toml: scenario\.base: expected a scenario name or a path to a "
                                            r"\.toml file \(relative to this file\), got "):
        scenario.load(str(f))


def test_based_file_must_state_its_own_name(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[scenario]\nbase = "paper-rigid"\n[params]\nn_stems = 300\n')
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(f))
    assert str(exc.value) == f"{f}: scenario.name: missing; a scenario with a base states its own name"


def test_bad_value_is_reported_in_the_file_that_holds_it(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(TINY.read_text().replace("lift_speed_m_s = 0.1", "lift_speed_m_s = -1.0"))
    child = _child(tmp_path, "child", "[params]\nn_stems = 15\n", base="base.toml")
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(child))
    assert str(exc.value).startswith(f"{base} (base of {child}): params.lift_speed_m_s: -1.0 is out of range")
    # the same value set in the child is the child's error
    child.write_text(child.read_text() + "lift_speed_m_s = 20.0\n")
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(child))
    assert str(exc.value).startswith(f"{child}: params.lift_speed_m_s: 20.0 is out of range")


def test_bad_factor_key_in_child_and_list_element_in_base(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(TINY.read_text().replace("stem_lengths_mm = [20.0, 30.0, 40.0]",
                                             "stem_lengths_mm = [20.0, 30.0, -4.0]"))
    child = _child(tmp_path, "child", "[factors.x2]\nhigh = 0.1\n", base="base.toml")
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(child))
    assert str(exc.value).startswith(f"{base} (base of {child}): params.stem_lengths_mm[2]: -4.0 is out of range")
    base.write_text(TINY.read_text())
    with pytest.raises(ScenarioError) as exc:  # inherited low 0.5 > the child's high 0.1
        scenario.load(str(child))
    assert str(exc.value) == (f"{child} (with values from {base}): factors.x2: need numeric low < high, "
                              f"got low=0.5 high=0.1")


def test_syntax_error_in_base_names_the_base(tmp_path):
    (tmp_path / "base.toml").write_text("[scenario\n")
    child = _child(tmp_path, "child", "", base="base.toml")
    with pytest.raises(ScenarioError, match=rf"^{tmp_path / 'base.toml'}: syntax: "):
        scenario.load(str(child))


def test_from_dict_takes_resolved_tables_only():
    data = {"scenario": {"name": "x", "test": "repose", "base": "paper-rigid"}}
    with pytest.raises(ScenarioError, match=r"^t\.toml: scenario\.base: a base is merged by scenario\.load\(\)"):
        scenario.from_dict(data, "t.toml")


def test_cli_missing_base_exits_2_naming_file_and_key(tmp_path):
    f = _child(tmp_path, "c", "", base="no-such")
    res = CliRunner().invoke(main, ["run", "repose", "--scenario", str(f), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2, res.output
    assert f"{f}: scenario.base: no such scenario 'no-such'" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "r").exists()


def test_campaign_freezes_a_based_scenario_fully_resolved(tmp_path):
    sc = scenario.load("quick-rigid")
    camp = Campaign(tmp_path / "c", sc)
    frozen = (tmp_path / "c" / "scenario.toml").read_text()
    data = tomllib.loads(frozen)
    assert "base" not in data["scenario"] and data["params"]["n_stems"] == 180
    assert data["params"]["tube_diameter_mm"] == 50.0  # from paper-rigid, written out
    assert "paper-rigid.toml" in frozen.splitlines()[3]   # the header names the chain
    again = scenario.load(str(tmp_path / "c" / "scenario.toml"))
    assert scenario_hash(again) == camp.hash == scenario_hash(sc)
    assert again.machine == sc.machine and again.description == sc.description


def test_campaign_copies_a_file_without_base_as_written(tmp_path):
    Campaign(tmp_path / "c", scenario.load(str(TINY)))
    assert (tmp_path / "c" / "scenario.toml").read_text().endswith(TINY.read_text())


def test_to_toml_round_trips_every_shipped_scenario(tmp_path):
    for f in sorted(scenario.SCENARIO_DIR.glob("*.toml")):
        sc = scenario.load(str(f))
        out = tmp_path / f.name
        out.write_text(scenario_toml.to_toml(sc))
        again = scenario.load(str(out))
        assert scenario_hash(again) == scenario_hash(sc) and again.machine == sc.machine, f.name


def test_cli_cycle_exits_2_naming_file_and_key(tmp_path):
    a = _child(tmp_path, "a", "", base="b.toml")
    _child(tmp_path, "b", "", base="a.toml")
    for args in (["params", "--scenario", str(a)], ["calibrate", "rigid", "--scenario", str(a),
                                                    "--campaign", str(tmp_path / "camp")]):
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2, res.output
        assert f"{tmp_path / 'b.toml'}: scenario.base: inheritance cycle:" in res.output, res.output
        assert "Traceback" not in res.output
    assert not (tmp_path / "camp").exists()
