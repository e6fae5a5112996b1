"""The calibration sequence against the fake engine: known optimum, stops, resume, CLI."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

import fake_engine
import goldens
from fake_engine import invocations
from barleydem import scenario
from barleydem.calibration.study import run_calibration
from barleydem.campaign.campaign import Campaign
from barleydem.cli import main
from barleydem.cli.calibrate import contacts_from

TESTS = Path(__file__).parent
FAKE = TESTS / "data" / "scenarios" / "fake-plane.toml"
KEYS = {"scenario", "status", "message", "target", "significant", "chosen", "rounded", "solution_set",
        "predicted", "verification", "anova", "run_counts", "wall_s", "stages", "failures",
        "params_chosen", "params_rounded"}


def variant(tmp_path, name, params="", target=None, calibration=""):
    return goldens.fake_variant(tmp_path, name, params, target, calibration)


def calibrate(args):
    return CliRunner().invoke(main, ["calibrate", *args], catch_exceptions=False)


def test_recovers_known_optimum_and_resumes_without_rerunning(counter, tmp_path):
    camp = tmp_path / "camp"
    r = calibrate(["rigid", "--scenario", str(FAKE), "--campaign", str(camp), "--jobs", "2"])
    assert r.exit_code == 0, r.output
    cal = json.loads((camp / "calibration.json").read_text())
    assert KEYS <= set(cal)
    assert cal["status"] in ("calibrated_equivalent", "calibrated_consistent")
    # the status is the answer's verification: equivalent within the stated margin, or only consistent
    v = cal["verification"]["chosen"]
    assert cal["status"] == "calibrated_" + v["status"] and v["margin"] == pytest.approx(1.0)   # 5 % of 20
    assert v["family"]["alpha_each"] == pytest.approx(0.05 / 4)     # chosen, rounded, 2 refinement steps
    assert cal["plan"]["verification"]["seeds_for_equivalence"] >= 2 and 0 < v["power"] < 1
    assert cal["significant"] == ["a", "b", "c"]                  # d has no effect
    assert cal["fixed"] == {"d": pytest.approx(0.3)}
    # the true (noise-free) response at the chosen and the rounded point hits the target
    truth = fake_engine.true_response
    assert truth(cal["params_chosen"]) == pytest.approx(20.0, abs=0.4)
    assert truth(cal["params_rounded"]) == pytest.approx(20.0, abs=0.8)
    v = cal["verification"]["chosen"]
    assert v["n"] >= 4 and abs(v["mean"] - 20.0) < 0.6 and v["rel_error"] == pytest.approx((v["mean"] - 20) / 20)
    assert cal["verification"]["rounded"]["n"] == v["n"]
    assert cal["stages"]["pb"]["seed_sd"] == pytest.approx(0.3, rel=0.5)
    # ANOVA of every stage, run counts per stage
    assert "pb" in cal["anova"] and any(k.endswith("_reduced") for k in cal["anova"])
    assert set(cal["run_counts"]) == {"01_pb", "02_path", "03_bbd", "04_verify_chosen", "05_verify_rounded"}
    assert cal["run_counts"]["01_pb"] == 4 + 12 * 2 and cal["run_counts"]["03_bbd"] == 15 * 2   # pilot + PB
    assert cal["plan"]["replicates"] == 2 and cal["plan"]["sd_from"].startswith("the pilot")
    assert len(invocations(counter)) == cal["runs_total"]
    # the report and its figures
    md = (camp / "report.md").read_text()
    assert "Error sd" in md and "pure error (seed-to-seed scatter)" in md and "pareto.png" in md and "contour_a_b.png" in md
    assert "## Plan" in md and "inverse-prediction region" in md and "after selection" in md and "equivalence within the relevance margin" in md
    for fig in ("pareto.png", "path.png", "contour_a_b.png", "contour_a_c.png", "contour_b_c.png",
                "verification.png", "inverse_region.png"):
        assert (camp / "report" / fig).stat().st_size > 1000
    # results.csv: one row per finished run, all stages
    res = pd.read_csv(camp / "results.csv")
    assert len(res) == cal["runs_total"] and res["run_id"].is_unique
    # rerunning the same command repeats nothing and gives the same answer
    n = len(invocations(counter))
    r2 = calibrate(["rigid", "--scenario", str(FAKE), "--campaign", str(camp), "--jobs", "2"])
    assert r2.exit_code == 0, r2.output
    assert len(invocations(counter)) == n
    cal2 = json.loads((camp / "calibration.json").read_text())
    assert cal2["chosen"] == cal["chosen"] and cal2["engine_runs_this_invocation"] == 0


def test_interrupted_campaign_resumes_without_repeating(counter, tmp_path):
    from barleydem import runner
    sc = scenario.load(str(FAKE))
    calls = {"n": 0}

    class Interrupt(Exception):
        pass

    def flaky_execute(*a, **k):
        calls["n"] += 1
        if calls["n"] > 34:          # inside the steepest path (PB has 4 centre + 24 runs)
            raise Interrupt("simulated interruption")
        return runner.execute(*a, **k)

    with pytest.raises(Interrupt):
        run_calibration(Campaign(tmp_path / "c", sc, jobs=2, execute=flaky_execute))
    done_before = {p.parent.name for p in (tmp_path / "c" / "runs").glob("*/result.json")}
    assert len(done_before) >= 30
    out = run_calibration(Campaign(tmp_path / "c", sc, jobs=2))
    assert out.status in ("calibrated_equivalent", "calibrated_consistent")
    inv = invocations(counter)
    assert len(inv) == len(set(inv)), "a run was executed twice"
    assert done_before <= set(inv)


def test_no_significant_effect_stops_and_says_so(counter, tmp_path):
    sc = variant(tmp_path, "fake-flat", params="ca = 0.0\ncb = 0.0\ncc = 0.0\ncaa = 0.0\nnoise_sd = 1.0\n")
    camp = tmp_path / "camp"
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(camp), "--jobs", "2"])
    assert r.exit_code == 3, r.output
    cal = json.loads((camp / "calibration.json").read_text())
    assert cal["status"] == "no_significant_effect" and cal["significant"] == []
    assert "seed sd" in cal["message"] and "effect found with power 0.8" in cal["message"]
    assert "No direction is taken" in cal["message"]
    # the noise is small here (sd ~1 against the relevant effect 2): the seeds run had the power, so the
    # way out is the box, not more seeds
    assert re.search(r"needs \d+ seeds per point for power 0.8: \d+ screening runs", cal["message"]), cal["message"]
    assert "so no factor moves" in cal["message"] and "more seeds per point" not in cal["message"]
    assert list(cal["run_counts"]) == ["01_pb"]
    assert "chosen" not in cal
    assert "no_significant_effect" in (camp / "report.md").read_text()


def test_no_significant_effect_under_large_noise_says_what_more_seeds_would_cost(counter, tmp_path):
    sc = variant(tmp_path, "fake-flat", params="ca = 0.0\ncb = 0.0\ncc = 0.0\ncaa = 0.0\nnoise_sd = 8.0\n")
    camp = tmp_path / "camp"
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(camp), "--jobs", "2"])
    assert r.exit_code == 3, r.output
    msg = json.loads((camp / "calibration.json").read_text())["message"]
    assert "more seeds per point (calibration.max_replicates)" in msg
    need = int(re.search(r"needs (\d+) seeds per point for power 0.8", msg).group(1))
    assert need > 4, msg                    # more than the scenario's seeds: that is why nothing was found


def test_target_outside_the_box_stops_after_screening(counter, tmp_path):
    sc = variant(tmp_path, "fake-far", target=500.0)
    camp = tmp_path / "camp"
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(camp), "--jobs", "2"])
    assert r.exit_code == 3, r.output
    cal = json.loads((camp / "calibration.json").read_text())
    assert cal["status"] == "outside_box"
    assert "cannot reach the target" in cal["message"] and "no corner" in cal["message"]
    assert "x the box's predicted maximum" in cal["message"]
    assert list(cal["run_counts"]) == ["01_pb"] and "chosen" not in cal
    assert "cannot reach the target" in r.output


def test_path_that_cannot_pass_the_target_says_so(counter, tmp_path):
    # the response saturates (a^2 term) so the first-order model promises more than the path gives
    # y = 10 + 12 a - 6 a^2 peaks at 16 (a = 1); the first-order model expects 16.5 after ~4 steps
    sc = variant(tmp_path, "fake-saturating", params="caa = -6.0\nca = 12.0\ncb = 0.0\ncc = 0.0\n",
                 target=16.5, calibration="path_max_steps = 8\n")
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(tmp_path / "camp"), "--jobs", "2"])
    cal = json.loads((tmp_path / "camp" / "calibration.json").read_text())
    assert r.exit_code == 3, r.output
    assert cal["status"] == "path_not_reached"
    assert "has not passed the target" in cal["message"] and "chosen" not in cal
    assert cal["run_counts"]["02_path"] == 8 * 2


def test_abort_policy_exit_code(counter, tmp_path):
    sc = variant(tmp_path, "fake-faulty", params="fail_rate = 0.3\n")
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(tmp_path / "c"), "--jobs", "2",
                   "--on-failure", "abort"])
    assert r.exit_code == 1 and "failure policy is 'abort'" in r.output
    assert list((tmp_path / "c" / "runs").glob("*/FAILED.json"))


def test_retry_policy_calibrates_and_counts_failures(counter, tmp_path):
    sc = variant(tmp_path, "fake-faulty", params="fail_rate = 0.15\n")
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(tmp_path / "c"), "--jobs", "2",
                   "--max-retries", "6"])
    assert r.exit_code == 0, r.output
    cal = json.loads((tmp_path / "c" / "calibration.json").read_text())
    n_failed = len(list((tmp_path / "c" / "runs").glob("*/FAILED.json")))
    assert n_failed > 0 and cal["failures"]["count"] == n_failed and cal["failures"]["dropped"] == 0


def test_cli_usage_errors(counter, tmp_path):
    # a scenario of the wrong test
    r = CliRunner().invoke(main, ["calibrate", "flexible", "--scenario", str(FAKE), "--campaign", str(tmp_path / "x")])
    assert r.exit_code == 2 and "needs test 'bend'" in r.output
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", "no-such-scenario"])
    assert r.exit_code == 2 and "no such scenario" in r.output
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(FAKE), "--contacts", str(tmp_path)])
    assert r.exit_code == 2 and "--contacts is for `calibrate flexible`" in r.output
    # a campaign folder of another scenario
    Campaign(tmp_path / "c", scenario.load(str(FAKE)))
    other = variant(tmp_path, "fake-other", params="noise_sd = 0.5\n")
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(other), "--campaign", str(tmp_path / "c")])
    assert r.exit_code == 2 and "another scenario" in r.output


def test_contacts_from_a_rigid_campaign(tmp_path):
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class WithContacts:
        restitution_sw: float = 0.35
        friction_sw: float = 0.6

    @dataclass(frozen=True)
    class Without:
        span_mm: float = 40.0

    cal = {"scenario": {"name": "quick-rigid", "test": "repose"}, "status": "calibrated",
           "params_rounded": {"restitution_sw": 0.35, "friction_sw": 0.5, "rolling_sw": 0.2, "friction_ss": 0.6}}
    (tmp_path / "calibration.json").write_text(json.dumps(cal))
    overrides, info = contacts_from(tmp_path, WithContacts)
    assert overrides == {"restitution_sw": 0.35, "friction_sw": 0.5}
    assert info["no_counterpart_in_bend"] == ["rolling_sw"] and info["which"] == "rounded"
    import click
    with pytest.raises(click.UsageError, match="none of the stem-steel contact fields"):
        contacts_from(tmp_path, Without)
    (tmp_path / "calibration.json").write_text(json.dumps({**cal, "status": "outside_box"}))
    with pytest.raises(click.UsageError, match="not one of calibrated_equivalent"):
        contacts_from(tmp_path, WithContacts)
    with pytest.raises(click.UsageError, match="no calibration.json"):
        contacts_from(tmp_path / "missing", WithContacts)


def test_bend_params_take_the_stem_steel_contacts():
    bend = pytest.importorskip("barleydem.virtual.bend")
    names = {f.name for f in __import__("dataclasses").fields(bend.BendParams)}
    assert {"restitution_sw", "friction_sw"} <= names


def test_contacts_reach_the_bend_campaign(monkeypatch, tmp_path):
    """--contacts sets the bend scenario's stem-steel parameters (engine stubbed out: no LAMMPS run)."""
    pytest.importorskip("barleydem.virtual.bend")
    import barleydem.engines as engines
    from barleydem.engines import EngineNotFound

    def no_engine(name, executable=""):
        raise EngineNotFound(f"{name} stubbed out in this test")

    monkeypatch.setattr(engines, "get_engine", no_engine)
    rigid = tmp_path / "rigid"
    rigid.mkdir()
    (rigid / "calibration.json").write_text(json.dumps({
        "scenario": {"name": "quick-rigid", "test": "repose"}, "status": "calibrated",
        "params_rounded": {"restitution_sw": 0.3, "friction_sw": 0.5, "rolling_sw": 0.2}}))
    camp = tmp_path / "flex"
    r = calibrate(["flexible", "--scenario", "quick-flexible", "--contacts", str(rigid), "--campaign", str(camp)])
    assert r.exit_code == 1 and "stubbed out" in r.output
    assert "no parameter rolling_sw" in r.output
    frozen = json.loads((camp / "scenario.json").read_text())["scenario"]["params"]
    assert (frozen["restitution_sw"], frozen["friction_sw"]) == (0.3, 0.5)


def test_deterministic_pilot_runs_each_point_once(counter, tmp_path):
    """noise_sd = 0, rough_sd 0.4 (2 % of the target): the pilot's centre runs are identical, so the
    campaign plans one seed per point and one BBD centre (repeats would be copies), measures the
    roughness over nearby parameter sets and verifies on such sets, with the roughness as the noise."""
    sc = variant(tmp_path, "fake-exact", params="noise_sd = 0.0\nrough_sd = 0.4\n")
    camp = tmp_path / "camp"
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(camp), "--jobs", "2"])
    cal = json.loads((camp / "calibration.json").read_text())
    assert r.exit_code == (0 if cal["status"].startswith("calibrated_") else 3), r.output
    assert cal["plan"]["deterministic"] and cal["plan"]["replicates"] == 1
    assert cal["run_counts"]["01_pb"] == 4 + 12 and cal["run_counts"]["02_roughness"] == 4
    rough = cal["determinism"]["roughness"]
    assert 0.05 < rough["sd"] < 1.2 and rough["df"] == 2      # two antithetic pairs around the centre
    # power at the relevant effect computed with the roughness, not recorded as 1.0
    rp = cal["stages"]["pb"]["replicate_plan"]
    assert "roughness" in rp["sd_from"] and rp["sd"] == rough["sd"] and math.isfinite(rp["power"])
    # every verification value is its own nearby parameter set: their scatter is the noise
    v = cal["verification"]["chosen"]
    assert cal["run_counts"]["05_verify_chosen"] == v["n"] >= 4 and "roughness" in v["noise"]["from"]
    assert v["sd"] > 0 and 0 < v["power"] < 1
    assert "deterministic" in r.output
    full = next(v for k, v in cal["anova"].items() if k.endswith("_bbd_full"))
    assert "untestable" in full or "lack_of_fit" not in full["anova"]


def test_plan_over_budget_needs_yes(counter, tmp_path):
    sc = variant(tmp_path, "fake-budget", params="")
    text = sc.read_text().replace("[machine]\n", "[machine]\nrun_cost_s = 60.0\nbudget_cpu_h = 0.5\n")
    sc.write_text(text)
    camp = tmp_path / "camp"
    r = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(camp), "--jobs", "2"])
    assert r.exit_code == 3, r.output
    assert "budget_cpu_h = 0.5" in r.output and "--yes" in r.output and "plan:" in r.output
    assert not (camp / "calibration.json").exists()
    assert len(invocations(counter)) == 4                      # only the pilot ran
    r2 = calibrate(["rigid", "--scenario", str(sc), "--campaign", str(camp), "--jobs", "2", "--yes"])
    assert r2.exit_code == 0, r2.output
    assert json.loads((camp / "calibration.json").read_text())["plan"]["cpu_h"] > 0.5


def test_verification_of_a_deterministic_model_says_its_sd_measures_nothing():
    from barleydem.calibration.study import verification_stats

    tgt = scenario.Target(response="peak_load_N", value=2.62, cv_percent=6.0, repeats=5,
                          values=(2.41, 2.52, 2.63, 2.73, 2.81))
    same = verification_stats([2.5, 2.5, 2.5], tgt)
    assert same["sd"] == 0.0 and "by construction" in same["note"]
    assert same["band"] == [2.41, 2.81] and same["within_scatter"]
    # identical values measure no error: no "exact" equivalence (the roughness is needed)
    assert same["verdict"] != "equivalent" and "unknown" in same["statement"]
    varied = verification_stats([2.5, 2.6, 2.4], tgt)
    assert varied["verdict"] in ("equivalent", "inconclusive", "not equivalent") and len(varied["interval"]) == 2
    assert "note" not in varied and varied["sd"] == pytest.approx(0.1)
    assert varied["rel_error_percent"] == pytest.approx(100 * (2.5 - 2.62) / 2.62)


def test_significant_curvature_with_the_target_inside_skips_the_path(counter, tmp_path):
    """fake-inside: -4 a^2 bends the response over the box and 16 lies inside its first-order range; a
    first-order path is not trusted there, so the response surface is fitted on the screening box."""
    camp = tmp_path / "camp"
    out = run_calibration(Campaign(camp, scenario.load(str(TESTS / "data" / "scenarios" / "fake-inside.toml")), jobs=2))
    out.write(camp / "calibration.json")
    rec = json.loads((camp / "calibration.json").read_text())
    assert rec["stages"]["pb"]["curvature"]["significant"]
    assert not any(k.endswith("_path") for k in rec["run_counts"]), rec["run_counts"]
    assert any("not walked" in m for m in rec["messages"])
    box = rec["stages"]["bbd"][0]["box"]
    assert all(box[f] == [0.0, 1.0] for f in rec["significant"])
    assert out.status in ("calibrated_equivalent", "calibrated_consistent", "not_equivalent")
