"""Scenario files: the shipped ones load; bad input is refused with file, key and range."""
from __future__ import annotations

import pytest
from click.testing import CliRunner

from barleydem import scenario
from barleydem.cli import main
from barleydem.scenario import ScenarioError

PAPER = scenario.SCENARIO_DIR / "paper-rigid.toml"


def test_paper_rigid_holds_the_study_numbers():
    sc = scenario.load("paper-rigid")
    p = sc.params
    assert (sc.test, p.n_stems, p.stem_lengths_mm) == ("repose", 450, (20.0, 30.0, 40.0))
    assert (p.sphere_diameter_mm, p.tube_diameter_mm, p.tube_height_mm) == (1.6, 50.0, 100.0)
    assert (p.lift_speed_m_s, p.dt_rayleigh_fraction) == (0.1, 0.25)
    assert (sc.target.value, sc.target.cv_percent, sc.target.repeats) == (20.42, 1.48, 5)
    levels = {f.id: (f.param, f.low, f.high) for f in sc.factors}
    assert levels == {"x1": ("restitution_ss", 0.2, 0.5), "x2": ("friction_ss", 0.5, 0.9),
                      "x3": ("rolling_ss", 0.05, 0.3), "x4": ("restitution_sw", 0.2, 0.5),
                      "x5": ("friction_sw", 0.4, 0.8), "x6": ("rolling_sw", 0.1, 0.3)}
    assert sc.calibration.replicates >= 2


def test_quick_rigid_keeps_the_physics_and_is_smaller():
    q, p = scenario.load("quick-rigid").params, scenario.load("paper-rigid").params
    assert q.n_stems < p.n_stems
    for key in ("sphere_diameter_mm", "sphere_spacing_mm", "stem_lengths_mm", "tube_diameter_mm",
                "lift_speed_m_s", "dt_rayleigh_fraction", "friction_ss", "rolling_ss", "friction_sw"):
        assert getattr(q, key) == getattr(p, key), key


def test_every_shipped_scenario_loads():
    names = sorted(f.stem for f in scenario.SCENARIO_DIR.glob("*.toml"))
    assert {"paper-rigid", "paper-rigid-300", "quick-rigid", "paper-flexible", "quick-flexible"} <= set(names)
    for name in names:
        assert scenario.load(name).name == name


def test_paper_rigid_300_differs_from_paper_rigid_only_in_the_fill_the_domain_and_the_stiffness():
    """The physical test's stem count, poured with full friction, in quick-rigid's wider domain (a
    stem thrown out of a collapsing 300-stem column can roll past the study's 150 mm, and LIGGGHTS
    stops on the lost atoms: docs/measurements.md), with quick-rigid's softer stems (1 MPa shear: half
    the cost, the heap within its scatter); everything else the study's."""
    a, b = scenario.load("paper-rigid"), scenario.load("paper-rigid-300")
    pa, pb = a.params.__dict__, b.params.__dict__
    assert {k for k in pa if pa[k] != pb[k]} == {"n_stems", "fill_friction_factor", "box_half_width_mm",
                                                 "shear_modulus_Pa"}
    assert (b.params.n_stems, b.params.fill_friction_factor) == (300, 1.0)
    assert a.params.shear_modulus_Pa == 3.87e6  # the study's printed value stays in the study's file
    assert b.params.shear_modulus_Pa == scenario.load("quick-rigid").params.shear_modulus_Pa == 1.0e6
    assert b.params.box_half_width_mm == scenario.load("quick-rigid").params.box_half_width_mm == 250.0
    assert a.factors == b.factors and a.target == b.target


def _write(tmp_path, old, new):
    text = PAPER.read_text()
    assert old in text
    f = tmp_path / "bad.toml"
    f.write_text(text.replace(old, new))
    return f


@pytest.mark.parametrize("old,new,key,words", [
    ("n_stems = 450", "n_stems = 450\nn_stem = 3", "params.n_stem", "unknown key"),
    ("n_stems = 450", 'n_stems = "many"', "params.n_stems", "expected a number in [3, 5000]"),
    ("n_stems = 450", "n_stems = 45.5", "params.n_stems", "integer"),
    ("n_stems = 450", "n_stems = 451", "params.n_stems", "multiple of the 3 length classes"),
    ("lift_speed_m_s = 0.1", "lift_speed_m_s = -1.0", "params.lift_speed_m_s", "allowed is a number in [0.0001, 10]"),
    ('rolling_model = "epsd2"', 'rolling_model = "epsd2 \\n shell rm -rf /"', "params.rolling_model", "one of"),
    ("[calibration]", "[calibration]\nreplicate = 3", "calibration.replicate", "unknown key"),
    ('param = "friction_sw"', 'param = "friction_steel"', "factors.x5.param", "not a parameter"),
    ("low = 0.4", "low = 0.9", "factors.x5", "low < high"),
    ("[machine]", "[machin]", "machin", "unknown section"),
])
def test_bad_values_name_file_key_and_range(tmp_path, old, new, key, words):
    f = _write(tmp_path, old, new)
    with pytest.raises(ScenarioError) as exc:
        scenario.load(str(f))
    msg = str(exc.value)
    assert str(f) in msg and key in msg and words in msg, msg


def test_cli_exit_status_2_without_traceback(tmp_path):
    f = _write(tmp_path, "friction_ss = 0.63", "friction_ss = 7.0")
    res = CliRunner().invoke(main, ["run", "repose", "--scenario", str(f), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2
    assert "params.friction_ss" in res.output and "[0, 2]" in res.output and str(f) in res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / "r").exists()  # nothing half-written


def test_set_overrides_by_name_and_factor_id():
    sc = scenario.load("quick-rigid")
    sc2 = sc.with_params(scenario.parse_overrides(("x2=0.8", "lift_speed_m_s=0.05", "rolling_model=cdt")))
    assert (sc2.params.friction_ss, sc2.params.lift_speed_m_s, sc2.params.rolling_model) == (0.8, 0.05, "cdt")
    assert sc.params.friction_ss == 0.63  # frozen original untouched
    with pytest.raises(ScenarioError, match=r"--set: x9: unknown parameter"):
        sc.with_params({"x9": 1.0})
    with pytest.raises(ScenarioError, match=r"--set: x2 \(friction_ss\): .*out of range"):
        sc.with_params({"x2": 3.0})


def test_cli_set_error_exit_2(tmp_path):
    res = CliRunner().invoke(main, ["run", "repose", "--set", "x2=abc def", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "x2" in res.output and "Traceback" not in res.output


def test_unknown_scenario_name_lists_known():
    with pytest.raises(ScenarioError, match="quick-rigid"):
        scenario.load("no-such-scenario")
