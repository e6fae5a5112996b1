"""scripts/check_campaign.py: a campaign's outcome, not only its exit status, decides CI."""
from __future__ import annotations

import copy
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "check_campaign.py"
FAKE = ROOT / "tests" / "data" / "scenarios" / "fake-plane.toml"

_spec = importlib.util.spec_from_file_location("check_campaign", SCRIPT)
check_campaign = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check_campaign)


def script(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """A real calibration.json from a whole (fake-engine) campaign."""
    import fake_engine

    mp = pytest.MonkeyPatch()
    tmp = tmp_path_factory.mktemp("cal")
    mp.setenv("FAKE_DEM_COUNTER", str(tmp / "inv.txt"))
    fake_engine.install(mp)
    try:
        res = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(FAKE), "--campaign",
                                        str(tmp / "camp"), "--jobs", "2"], catch_exceptions=False)
    finally:
        mp.undo()
    assert res.exit_code == 0, res.output
    return tmp / "camp"


def status_of(camp) -> str:
    """The campaign's status (calibrated_equivalent or calibrated_consistent: what its verification showed)."""
    return json.loads((camp / "calibration.json").read_text())["status"]


def test_a_calibrated_campaign_passes(calibrated):
    r = script(calibrated, "--expect", status_of(calibrated), "--exit-code", 0, "--min-runs", 20, "--engine", "fakedem")
    assert r.returncode == 0, r.stderr
    assert f"status {status_of(calibrated)}" in r.stdout and "runs per stage" in r.stdout and r.stderr == ""
    assert status_of(calibrated) in ("calibrated_equivalent", "calibrated_consistent")


def test_unexpected_status_fails_with_the_status_and_message(calibrated):
    r = script(calibrated, "--expect", "no_significant_effect", "--expect", "outside_box")
    assert r.returncode == 1
    assert (f"status '{status_of(calibrated)}' is not one of the expected no_significant_effect, outside_box"
            in r.stderr)
    assert "(message: 'calibrated: " in r.stderr


def test_exit_code_must_match_the_status(calibrated):
    r = script(calibrated, "--expect", status_of(calibrated), "--exit-code", 3)
    assert r.returncode == 1 and f"exited with 3, but status '{status_of(calibrated)}' means 0" in r.stderr


def test_runs_of_another_engine_fail(calibrated):
    r = script(calibrated, "--expect", status_of(calibrated), "--engine", "lammps")
    assert r.returncode == 1 and "runs were made by fakedem, expected only lammps" in r.stderr


def test_too_few_runs_fail(calibrated):
    r = script(calibrated, "--expect", status_of(calibrated), "--min-runs", 10_000)
    assert r.returncode == 1 and "runs in total, expected at least 10000" in r.stderr


def test_missing_or_broken_record_fails(tmp_path):
    r = script(tmp_path, "--expect", "calibrated_equivalent")
    assert r.returncode == 1 and "calibration.json: no such file (did the calibration run?)" in r.stderr
    (tmp_path / "calibration.json").write_text("{not json")
    r = script(tmp_path, "--expect", "calibrated_equivalent")
    assert r.returncode == 1 and "not valid JSON" in r.stderr


def test_no_finished_run_fails_the_engine_check(tmp_path):
    assert check_campaign.check_engine(tmp_path, "liggghts") == [f"{tmp_path / 'runs'} holds no finished run "
                                                                 f"(result.json)"]


@pytest.mark.parametrize("edit,problem", [
    (lambda r: r.update(message=""), "no message saying how the campaign ended"),
    (lambda r: r["run_counts"].update({"03_bbd": 0}), "stage 03_bbd was reached but has 0 runs"),
    (lambda r: r.update(run_counts={}), "run_counts is missing or empty"),
    (lambda r: r.update(runs_total=r["runs_total"] + 1), "is not the sum of the stage counts"),
    (lambda r: r.pop("verification"), "but the record has no verification"),
    (lambda r: r["verification"]["chosen"].pop("status"), "no consistency / equivalence status"),
    (lambda r: r["verification"].pop("rounded"), "no verification at the rounded point"),
    (lambda r: r["verification"]["chosen"].update(n=0), "verification at the chosen point has 0 runs"),
    (lambda r: r["verification"]["chosen"].update(mean=None), "no finite mean"),
    (lambda r: r.update(chosen={}), "no chosen parameter set"),
    (lambda r: [r["run_counts"].pop(k) for k in list(r["run_counts"]) if "verify" in k],
     "no verification stage ran"),
])
def test_inconsistent_records_are_refused(calibrated, edit, problem):
    rec = json.loads((calibrated / "calibration.json").read_text())
    assert check_campaign.check_record(rec, {rec["status"]}) == []
    bad = copy.deepcopy(rec)
    edit(bad)
    if "runs_total" in bad and problem != "is not the sum of the stage counts":
        bad["runs_total"] = sum(bad["run_counts"].values())
    problems = check_campaign.check_record(bad, {rec["status"]})
    assert any(problem in p for p in problems), problems


def test_a_stop_is_accepted_when_expected():
    rec = {"status": "no_significant_effect", "message": "no term is significant", "run_counts": {"01_pb": 16},
           "runs_total": 16}
    assert check_campaign.check_record(rec, {"no_significant_effect", "calibrated"}, 16, exit_code=3) == []
    assert check_campaign.check_record(rec, {"no_significant_effect"}, 16, exit_code=0) == [
        "barleydem calibrate exited with 0, but status 'no_significant_effect' means 3"]


def test_blocks_are_required_when_asked(calibrated):
    rec = json.loads((calibrated / "calibration.json").read_text())
    # the fake campaign does not share packings: its screening has no block term
    assert check_campaign.check_blocks(rec) and "block term" in check_campaign.check_blocks(rec)[0]
    ok = copy.deepcopy(rec)
    ok["stages"]["pb"]["blocks"] = {"n_blocks": 4, "df_within": 33, "sd_within": 2.1}
    assert check_campaign.check_blocks(ok) == []
    ok["stages"]["pb"]["blocks"]["sd_within"] = float("nan")
    assert "not usable" in check_campaign.check_blocks(ok)[0]
    r = script(calibrated, "--expect", status_of(calibrated), "--blocks")
    assert r.returncode == 1 and "block term" in r.stdout + r.stderr


def _emulator_record(status="calibrated_consistent", fraction=0.4, ranges=True):
    rec = {"method": "emulator", "status": status, "message": "m", "run_counts": {"01_emulator": 4, "02_verify_chosen": 2},
           "runs_total": 6, "waves": [{"wave": 1}], "emulators": {"y": {}},
           "region": {"fraction": fraction, "closest": {"implausibility": 0.5}},
           "heaps": [{}] * 6, "chosen": {"x2": 0.6}, "verification": {"chosen": {"n": 2, "mean": 15.0, "status": "consistent"}}}
    if ranges:
        rec["region"]["ranges"] = {"x2": [0.5, 0.7]}
    return rec


def test_emulator_record_needs_its_region_and_one_verification():
    assert check_campaign.check_record(_emulator_record(), {"calibrated_consistent"}, 6, 0) == []
    bad = check_campaign.check_record(_emulator_record(ranges=False), {"calibrated_consistent"}, 6, 0)
    assert any("region is empty or has no ranges" in p for p in bad)
    empty = _emulator_record("empty_region", fraction=0.2, ranges=False)
    del empty["verification"], empty["chosen"]
    assert any("but 0.2 of the box" in p for p in check_campaign.check_record(empty, {"empty_region"}, 1, 3))
    nowave = _emulator_record()
    nowave["waves"] = []
    assert check_campaign.check_record(nowave, {"calibrated_consistent"}, 6, 0) == ["the emulator record has no wave"]


def test_a_not_equivalent_answer_exits_as_a_stop(calibrated):
    """not_equivalent offers a parameter set whose verification differs from the target: checked like a
    calibrated record, but the CLI's exit status is 3."""
    rec = {**json.loads((calibrated / "calibration.json").read_text()), "status": "not_equivalent"}
    assert check_campaign.check_record(rec, {"not_equivalent"}, exit_code=3) == []
    assert check_campaign.check_record(rec, {"not_equivalent"}, exit_code=0) == [
        "barleydem calibrate exited with 0, but status 'not_equivalent' means 3"]
