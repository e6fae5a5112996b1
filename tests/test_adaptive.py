"""The adaptive method and refinement against the fake engine: known optima, run budgets, resume, kill -9.

The fake response is y = 10 + 10 a + 6 b - 3 c - 4 a^2 (+ seeded noise); with every factor on
0..1 the target 16 is met on a surface through the box near its centre (y = 15.5 there).
"""
from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from conftest import kill_midway_and_resume
import fake_engine
from fake_engine import invocations
from barleydem.calibration.record import ANSWER_STATUSES
from barleydem.cli import main

TESTS = Path(__file__).parent
INSIDE = TESTS / "data" / "scenarios" / "fake-inside.toml"
DETERMINISTIC = ("noise_sd = 0.0\n", 'replicates = 1\ndeterministic = "yes"\n')


def inside_variant(folder: Path, name: str, params: str = "", calibration: str = "") -> Path:
    """fake-inside named ``name``: given [params] / [calibration] lines replace the file's own."""
    text = INSIDE.read_text().replace('name = "fake-inside"', f'name = "{name}"')
    for line in (params + calibration).splitlines():
        text = re.sub(rf"(?m)^{line.split('=')[0].strip()} = .*\n", "", text)
    text = text.replace("[params]\n", "[params]\n" + params).replace("[calibration]\n", "[calibration]\n" + calibration)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def calibrate(args):
    return CliRunner().invoke(main, ["calibrate", "rigid", *args], catch_exceptions=False)


def final_params(cal: dict) -> dict:
    """The parameters the calibration ends on (the refined point when refinement met the target)."""
    ref = cal.get("refinement")
    return ref["params"] if ref and ref["status"] == "met" else cal["params_chosen"]


def test_adaptive_finds_the_known_target_of_a_deterministic_response_in_few_runs(counter, tmp_path):
    sc = inside_variant(tmp_path, "fake-det", *DETERMINISTIC)
    camp = tmp_path / "camp"
    r = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--method", "adaptive", "--jobs", "2"])
    cal = json.loads((camp / "calibration.json").read_text())
    assert r.exit_code == (0 if cal["status"].startswith("calibrated_") else 3), r.output
    assert cal["status"] in ("calibrated_equivalent", "calibrated_consistent") and cal["method"] == "adaptive"
    assert fake_engine.true_response(final_params(cal)) == pytest.approx(16.0, rel=0.01)
    assert cal["runs_total"] <= 20                        # the study needs 28 on this response
    assert len(invocations(counter)) == cal["runs_total"]
    assert cal["determinism"]["deterministic"]
    # one run landing in the band is not the answer, nor its verification: the roughness (measured
    # around the centre) is the surrogate's noise, and the verification runs nearby parameter sets
    assert cal["adaptive"]["stop"]["reason"] != "run_in_band"
    rough = cal["determinism"]["roughness"]
    assert cal["adaptive"]["noise"]["noise_sd"] == pytest.approx(rough["sd"]) and "roughness" in \
        cal["adaptive"]["noise"]["from"]
    v = cal["verification"]["chosen"]
    assert v["n"] == 5 and len(set(v["values"])) > 1 and "roughness" in v["noise"]["from"]
    # the solution set: per-factor ranges and sampled points, all consistent with the target
    ss = cal["solution_set"]
    assert set(ss) >= {"factors", "points", "rule"} and set(ss["factors"]) == {"a", "b", "c", "d"}
    assert ss["points"] and all(lo < hi for lo, hi in ss["factors"].values())
    truth = [fake_engine.true_response({**cal["params_chosen"], **p}) for p in ss["points"]]
    assert max(abs(t - 16.0) for t in truth) < 0.5
    md = (camp / "report.md").read_text()
    assert "Adaptive calibration" in md and "solution_set.png" in md and "## Determinism" in md
    assert (camp / "report" / "solution_set.png").stat().st_size > 1000
    # rerunning repeats nothing and gives the same answer
    n = len(invocations(counter))
    r2 = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--method", "adaptive", "--jobs", "2"])
    assert r2.exit_code == 0, r2.output
    cal2 = json.loads((camp / "calibration.json").read_text())
    assert len(invocations(counter)) == n and cal2["engine_runs_this_invocation"] == 0
    assert cal2["chosen"] == cal["chosen"]
    # the time runs were in progress is the first invocation's (the rerun ran none)
    assert 0 < cal["active_wall_s"] <= cal["wall_s"] + 0.1 and cal2["active_wall_s"] == cal["active_wall_s"]
    # barleydem report reads the adaptive record back (the report of the rerun, which read every run from disk)
    md2 = (camp / "report.md").read_text()
    (camp / "report.md").unlink()
    r3 = CliRunner().invoke(main, ["report", str(camp)])
    assert r3.exit_code == 0, r3.output
    assert (camp / "report.md").read_text() == md2


def test_study_finds_the_same_known_target_within_its_run_count(counter, tmp_path):
    sc = inside_variant(tmp_path, "fake-det-study", *DETERMINISTIC)
    camp = tmp_path / "camp"
    r = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--jobs", "2"])
    cal = json.loads((camp / "calibration.json").read_text())
    assert r.exit_code == (0 if cal["status"].startswith("calibrated_") else 3), r.output
    assert cal["status"] in ("calibrated_equivalent", "calibrated_consistent")
    assert fake_engine.true_response(final_params(cal)) == pytest.approx(16.0, rel=0.01)
    assert cal["runs_total"] <= 45
    # deterministic: one centre point in the Box-Behnken design; the verification on nearby parameter sets
    assert [n for k, n in cal["run_counts"].items() if k.endswith("verify_chosen")] == [5]   # 4, made odd
    assert {"where": "box centre points", "configured": 3, "run": 1} in cal["determinism"]["replicates_saved"]


def test_adaptive_on_a_noisy_response_uses_the_replicate_scatter(counter, tmp_path):
    camp = tmp_path / "camp"
    r = calibrate(["--scenario", str(INSIDE), "--campaign", str(camp), "--method", "adaptive", "--jobs", "2"])
    cal = json.loads((camp / "calibration.json").read_text())
    assert r.exit_code == (0 if cal["status"].startswith("calibrated_") else 3), r.output
    assert cal["status"] in ("calibrated_equivalent", "calibrated_consistent")
    assert fake_engine.true_response(final_params(cal)) == pytest.approx(16.0, abs=0.5)
    assert cal["runs_total"] <= 30
    noise = cal["adaptive"]["noise"]
    assert not noise["deterministic"] and noise["noise_sd"] == pytest.approx(0.3, rel=0.8)
    assert "determinism" not in cal                        # noisy, auto: nothing to record
    # the band the verification is held to: t standard errors of a 4-seed mean, above 1 % of 16
    assert cal["adaptive"]["band_tolerance"] > 0.16


def short_adaptive(tmp_path: Path, name: str, calibration: str, camp: Path) -> dict:
    """The deterministic fake-inside calibrated adaptively with only its start design and a 1e-4 %
    tolerance (the start and the roughness runs put the first guess within ~0.01 %, so only so small a
    tolerance makes it miss); its ``calibration.json``."""
    sc = inside_variant(tmp_path, name, DETERMINISTIC[0],
                        DETERMINISTIC[1] + "adaptive_max_runs = 5\ntolerance_percent = 0.0001\n" + calibration)
    r = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--method", "adaptive", "--jobs", "2"])
    cal = json.loads((camp / "calibration.json").read_text())
    assert r.exit_code == (0 if cal["status"].startswith("calibrated_") else 3), r.output
    return cal


def test_first_verification_misses_and_refinement_runs(counter, tmp_path):
    camp = tmp_path / "camp"
    cal = short_adaptive(tmp_path, "fake-refine", "", camp)
    first = cal["verification"]["chosen"]
    assert abs(first["rel_error_percent"]) > 0.0001                 # the first verification missed
    assert abs(first["rel_error_percent"]) < 0.2                    # ... by little
    ref = cal["refinement"]
    # the tolerance: 1e-4 % of the target, or the mean's half-width from the (tiny) measured roughness
    assert ref["tolerance"] >= 1.6e-5 * (1 - 1e-9) and ("0.0001 %" in ref["tolerance_from"])
    assert ref["status"] in ("met", "not_met") and 1 <= len(ref["steps"]) <= 2
    # every step is verified like the first: nearby parameter sets, the roughness their noise
    assert all(s["verification"]["n"] == 5 and "roughness" in s["verification"]["noise"]["from"] for s in ref["steps"])
    assert fake_engine.true_response(final_params(cal) if ref["status"] == "met" else cal["params_chosen"]) == \
        pytest.approx(16.0, rel=0.002)
    assert [k for k in cal["run_counts"] if "refine" in k] == [s["stage"] for s in ref["steps"]]
    assert "refined in" in cal["message"] and "## Refinement" in (camp / "report.md").read_text()


def test_refinement_off_says_so(counter, tmp_path):
    cal = short_adaptive(tmp_path, "fake-norefine", "refine_max = 0\n", tmp_path / "camp")
    assert cal["refinement"]["status"] == "disabled" and cal["refinement"]["steps"] == []
    assert "refinement is off" in cal["message"]
    assert not [k for k in cal["run_counts"] if "refine" in k]


def test_adaptive_sigkill_midway_then_rerun_repeats_no_finished_run(tmp_path):
    sc = inside_variant(tmp_path, "fake-slow", "sleep_s = 0.05\n")
    camp = tmp_path / "camp"
    counter = tmp_path / "invocations.txt"
    env = dict(os.environ, FAKE_DEM_COUNTER=str(counter))
    cmd = [sys.executable, str(TESTS / "fake_cli.py"), "calibrate", "rigid", "--scenario", str(sc),
           "--campaign", str(camp), "--jobs", "2", "--method", "adaptive"]
    # the start design is 10 runs: kill inside the surrogate stage
    done_before = kill_midway_and_resume(cmd, env, camp, 12, timeout=400, pause_s=0.5)
    inv = invocations(counter)
    for name in done_before:
        assert inv.count(name) == 1, f"{name} finished before the kill and ran again"
    cal = json.loads((camp / "calibration.json").read_text())
    assert cal["status"] in ANSWER_STATUSES and cal["runs_total"] == len(set(inv))


def test_cli_method_usage_errors(counter, tmp_path):
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(INSIDE), "--factors", "a,b",
                                  "--campaign", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--factors is for --method adaptive" in r.output
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(INSIDE), "--method", "adaptive",
                                  "--factors", "a,zz", "--campaign", str(tmp_path / "x")])
    assert r.exit_code == 2 and "zz unknown" in r.output and "a, b, c, d" in r.output
    assert not (tmp_path / "x").exists()
    # a study folder is not resumed as an adaptive campaign (the method is part of the hash)
    from barleydem import scenario
    from barleydem.campaign.campaign import Campaign
    Campaign(tmp_path / "c", scenario.load(str(INSIDE)))
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(INSIDE), "--method", "adaptive",
                                  "--campaign", str(tmp_path / "c")])
    assert r.exit_code == 2 and "another scenario" in r.output


def test_adaptive_on_given_factors_fixes_the_others(counter, tmp_path):
    sc = inside_variant(tmp_path, "fake-ab", *DETERMINISTIC)
    camp = tmp_path / "camp"
    r = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--method", "adaptive", "--factors", "b,a"])
    assert r.exit_code == 0, r.output
    cal = json.loads((camp / "calibration.json").read_text())
    assert cal["adaptive"]["factors"] == ["a", "b"] and cal["fixed"] == {"c": 0.5, "d": 0.5}
    assert set(cal["chosen"]) == {"a", "b"} and cal["adaptive"]["start"]["points"] == 3
    assert fake_engine.true_response(final_params(cal)) == pytest.approx(16.0, rel=0.01)
