"""Campaign defects of issue 13 (each test failed before its fix), against the fake engine."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

import fake_engine
import goldens
from fake_engine import invocations
from barleydem import scenario
from barleydem.campaign.campaign import Campaign, CampaignAborted, CampaignError
from barleydem.cli import main
from barleydem.scenario import ScenarioError

TESTS = Path(__file__).parent
FAKE = TESTS / "data" / "scenarios" / "fake-plane.toml"


def calibrate(*args):
    return CliRunner().invoke(main, ["calibrate", "rigid", *map(str, args)], catch_exceptions=False)


def pb(sc):
    from barleydem.doe import design
    D = design.plackett_burman(len(sc.factors), sc.calibration.pb_runs)
    pts = [{f.id: f.natural(z) for f, z in zip(sc.factors, row)} for row in D]
    return "pb", pts, D, [f.id for f in sc.factors], [f.low for f in sc.factors], [f.high for f in sc.factors]


# ------------------------------------------------------------------ defect 1
def test_all_failed_first_batch_does_not_brick_the_campaign(counter, tmp_path, monkeypatch):
    camp = tmp_path / "c"
    far = goldens.fake_variant(tmp_path, "fake-far", target=500.0)    # stops after screening: 4 pilot + 24 runs
    monkeypatch.setenv("FAKE_DEM_BROKEN", "1")
    r = calibrate("--scenario", far, "--campaign", camp, "--jobs", 2, "--on-failure", "abort")
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output and "every run of stage 01_pb failed" in r.output
    header = (camp / "results.csv").read_text().splitlines()[0]
    assert header.startswith("stage,point,replicate,attempt,seed,run_id")
    # the cause is fixed: the same folder calibrates (failed runs are retried with new seeds)
    monkeypatch.delenv("FAKE_DEM_BROKEN")
    r = calibrate("--scenario", far, "--campaign", camp, "--jobs", 2, "--on-failure", "retry")
    assert r.exit_code == 3 and "Traceback" not in r.output, r.output
    cal = json.loads((camp / "calibration.json").read_text())
    # the first batch is the pilot's 4 centre runs (issue 9): those failed; analysed, not analysis_failed
    assert cal["status"] == "outside_box" and cal["failures"]["count"] == 4
    assert len(pd.read_csv(camp / "results.csv")) == 4 + 24


def test_a_stage_where_every_run_failed_is_a_clear_message(counter, tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_DEM_BROKEN", "1")
    r = calibrate("--scenario", FAKE, "--campaign", tmp_path / "c", "--jobs", 2, "--on-failure", "drop")
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert "every run of stage 01_pb failed" in r.output and "engine_failed" in r.output


# ------------------------------------------------------------------ defect 2
def test_an_overflow_in_a_reducer_is_a_failed_run(counter, tmp_path, monkeypatch):
    real_read = fake_engine.FakeTest.read

    def overflowing(self, run_dir, params, seed):
        if seed % 3 == 0:
            return {"y": int(float("inf"))}      # what repose's silhouette does with an inf coordinate
        return real_read(self, run_dir, params, seed)

    monkeypatch.setattr(fake_engine.FakeTest, "read", overflowing)
    sc = scenario.load(str(FAKE))
    st = Campaign(tmp_path / "c", sc, jobs=2, policy="drop").run_stage(*pb(sc))
    bad = [r for r in st.records if r.seed % 3 == 0]
    assert bad and all(r.status == "dropped" and r.error_kind == "bad_output" for r in bad)
    for r in bad:
        info = json.loads((tmp_path / "c" / "runs" / f"fake-{r.run_id}" / "FAILED.json").read_text())
        assert info["kind"] == "bad_output" and "OverflowError" in info["message"]
    n = len(invocations(counter))
    # rerun under retry: no crash; the failures come from disk and new seeds are run
    st2 = Campaign(tmp_path / "c", sc, jobs=2, policy="retry", max_retries=8).run_stage(*pb(sc))
    assert all(r.status == "ok" and r.failed_attempts[0]["kind"] == "bad_output" for r in st2.records if r.point
               in {b.point for b in bad} and r.replicate in {b.replicate for b in bad} and r.failed_attempts)
    assert all(r.status == "ok" for r in st2.records)
    assert len(invocations(counter)) == n + sum(len(r.failed_attempts) for r in st2.records)


# ------------------------------------------------------------------ defect 3
def _hold_lock(root: Path, sc_path: Path) -> subprocess.Popen:
    code = ("import sys, time; sys.path.insert(0, %r); import fake_engine; fake_engine.install(); "
            "from barleydem import scenario; from barleydem.campaign.campaign import Campaign; "
            "c = Campaign(%r, scenario.load(%r)); print('ready', flush=True); time.sleep(120)"
            % (str(TESTS), str(root), str(sc_path)))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def test_a_second_process_on_the_same_campaign_is_refused_and_a_stale_lock_taken_over(counter, tmp_path):
    root = tmp_path / "c"
    proc = _hold_lock(root, FAKE)
    try:
        with pytest.raises(CampaignError, match=rf"in use by process {proc.pid} on "):
            Campaign(root, scenario.load(str(FAKE)))
        r = calibrate("--scenario", FAKE, "--campaign", root)
        assert r.exit_code == 2 and f"in use by process {proc.pid}" in r.output
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (root / ".lock").is_file()           # left behind by the kill -9
    camp = Campaign(root, scenario.load(str(FAKE)))   # a dead process's lock is taken over
    assert json.loads((root / ".lock").read_text())["pid"] == os.getpid()
    camp.close()
    assert not (root / ".lock").exists()


# ------------------------------------------------------------------ defect 4
@pytest.mark.parametrize("name", ["/tmp/abs-name", "../outside", "a/b", "two\nlines", ".", "a b", ""])
def test_scenario_name_must_be_a_plain_folder_name(tmp_path, monkeypatch, name):
    f = tmp_path / "bad.toml"
    f.write_text(FAKE.read_text().replace('name = "fake-plane"', f"name = {json.dumps(name)}"))
    with pytest.raises(ScenarioError, match=r"bad\.toml: scenario\.name: "):
        scenario.load(str(f))
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(f)])
    assert r.exit_code == 2 and "scenario.name" in r.output
    assert not (tmp_path / "campaigns").exists() and not Path("/tmp/abs-name").exists()


# ------------------------------------------------------------------ defect 5
def _with_factors(tmp_path, extra: str, drop: str = "") -> Path:
    text = FAKE.read_text()
    if drop:
        text = text.replace(f'[factors.{drop}]\nparam = "{drop}"\nlow = 0.2\nhigh = 0.4\n', "")
    f = tmp_path / "f.toml"
    f.write_text(text.replace("[target]", extra + "\n[target]"))
    return f


def test_two_factors_on_one_parameter_are_refused(tmp_path):
    f = _with_factors(tmp_path, '[factors.a2]\nparam = "a"\nlow = 0.1\nhigh = 0.5\n')
    with pytest.raises(ScenarioError, match=r"factors\.a2\.param: .*'a' is already varied by factor a"):
        scenario.load(str(f))


@pytest.mark.parametrize("fid", ["run_id", "y", "seed", "stage", "status", "a_coded", "c0", "Intercept"])
def test_factor_ids_cannot_shadow_bookkeeping_or_other_names(tmp_path, fid):
    # factor d renamed to fid (b is taken: another factor's id and another parameter's name)
    f = _with_factors(tmp_path, f'[factors."{fid}"]\nparam = "d"\nlow = 0.2\nhigh = 0.4\n', drop="d")
    with pytest.raises(ScenarioError, match=rf"factors\.{fid}: "):
        scenario.load(str(f))


@pytest.mark.parametrize("fid", ["1x", "a-b", "a b", "é"])
def test_factor_ids_are_identifiers(tmp_path, fid):
    f = _with_factors(tmp_path, f'[factors."{fid}"]\nparam = "d"\nlow = 0.2\nhigh = 0.4\n', drop="d")
    with pytest.raises(ScenarioError, match="identifier"):
        scenario.load(str(f))


# ------------------------------------------------------------------ defect 6
def test_nonfinite_responses_go_through_the_failure_policy(counter, tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_DEM_NONFINITE", "0.3")
    sc = scenario.load(str(FAKE))
    camp = Campaign(tmp_path / "c", sc, jobs=2, policy="drop")
    st = camp.run_stage(*pb(sc))
    dropped = [r for r in st.records if r.status == "dropped"]
    assert dropped and all(r.error_kind == "nonfinite_response" for r in dropped)
    assert len(camp.failures()) == len(dropped) == st.n_dropped
    for r in dropped:
        info = json.loads((tmp_path / "c" / "runs" / f"fake-{r.run_id}" / "FAILED.json").read_text())
        assert info["kind"] == "nonfinite_response"
    assert len(pd.read_csv(tmp_path / "c" / "results.csv")) == len(st.records) - len(dropped)
    # retry: the same failures come from disk, new seeds are run, every replicate ends with a result
    st = Campaign(tmp_path / "c", sc, jobs=2, policy="retry", max_retries=6).run_stage(*pb(sc))
    assert all(r.status == "ok" for r in st.records)


def test_abort_on_a_nonfinite_response_names_an_existing_failed_json(counter, tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_DEM_NONFINITE", "0.3")
    sc = scenario.load(str(FAKE))
    with pytest.raises(CampaignAborted) as exc:
        Campaign(tmp_path / "c", sc, jobs=2, policy="abort").run_stage(*pb(sc))
    for r in exc.value.failures:
        assert (tmp_path / "c" / "runs" / f"fake-{r.run_id}" / "FAILED.json").is_file()
        assert r.error_kind == "nonfinite_response"


# ------------------------------------------------------------------ defect 7
def test_a_timed_out_run_is_rerun_with_the_same_seed_when_the_time_limit_is_raised(counter, tmp_path):
    slow = FAKE.read_text().replace("[params]\n", "[params]\nsleep_s = 1.6\n")
    f = tmp_path / "slow.toml"
    f.write_text(slow.replace("timeout_s = 60", "timeout_s = 1"))
    sc = scenario.load(str(f))
    pts = [{fid.id: fid.natural(0.0) for fid in sc.factors}] * 2
    with pytest.raises(CampaignAborted, match="every run of stage 01_path failed.*timeout"):  # StageFailed
        Campaign(tmp_path / "c", sc, jobs=2, policy="drop").run_stage("path", pts, None, [], [], [], replicates=1)
    info = json.loads(next((tmp_path / "c" / "runs").glob("*/FAILED.json")).read_text())
    assert info["kind"] == "timeout" and info["timeout_s"] == 1.0
    f.write_text(slow.replace("timeout_s = 60", "timeout_s = 30"))     # the machine section is not in the hash
    st = Campaign(tmp_path / "c", scenario.load(str(f)), jobs=2, policy="drop").run_stage(
        "path", pts, None, [], [], [], replicates=1)
    assert [r.status for r in st.records] == ["ok", "ok"]
    assert all(r.attempt == 0 and not r.failed_attempts for r in st.records)   # the same seeds, not new ones
    assert not list((tmp_path / "c" / "runs").glob("*/FAILED.json"))


def test_a_corrupt_result_json_is_rerun_with_its_seed(counter, tmp_path):
    sc = scenario.load(str(FAKE))
    st = Campaign(tmp_path / "c", sc, jobs=2).run_stage(*pb(sc))
    victim = st.records[5]
    (tmp_path / "c" / "runs" / f"fake-{victim.run_id}" / "result.json").write_text('{"y": 1')
    n = len(invocations(counter))
    st2 = Campaign(tmp_path / "c", sc, jobs=2).run_stage(*pb(sc))
    again = st2.records[5]
    assert again.status == "ok" and again.attempt == 0 and again.seed == victim.seed and not again.failed_attempts
    assert again.response == victim.response and len(invocations(counter)) == n + 1
    assert not list((tmp_path / "c" / "runs").glob("*/FAILED.json"))


# ------------------------------------------------------------------ defect 8
def test_results_csv_has_one_row_per_replicate_after_a_policy_switch_and_counts_runs_once(counter, tmp_path):
    sc = goldens.fake_variant(tmp_path, "fake-faulty", params="fail_rate = 0.15\n")
    camp = tmp_path / "c"
    r = calibrate("--scenario", sc, "--campaign", camp, "--jobs", 2, "--on-failure", "drop")
    assert r.exit_code in (0, 3), r.output
    cal = json.loads((camp / "calibration.json").read_text())
    assert cal["failures"]["dropped"] > 0
    assert cal["runs_total"] == len(invocations(counter))          # a dropped run is one engine run
    header = (camp / "results.csv").read_text().splitlines()[0]
    r = calibrate("--scenario", sc, "--campaign", camp, "--jobs", 2, "--on-failure", "retry", "--max-retries", 6)
    assert r.exit_code == 0, r.output
    res = pd.read_csv(camp / "results.csv", dtype={"run_id": str})
    assert not res.duplicated(["stage", "point", "replicate"]).any()
    ok = pd.concat([pd.read_csv(p, dtype={"run_id": str}) for p in sorted((camp / "designs").glob("*.csv"))])
    ok = ok[ok["status"] == "ok"]
    assert sorted(res["run_id"]) == sorted(ok["run_id"])
    assert (camp / "results.csv").read_text().splitlines()[0] == header    # same columns, same order
    cal = json.loads((camp / "calibration.json").read_text())
    assert [h["policy"] for h in cal["failure_policy"]["history"]] == ["drop", "retry"]
    assert cal["failures"]["dropped"] == 0


# ------------------------------------------------------------------ defect 11
def test_a_factor_on_an_integer_parameter_says_factors_are_real_valued(tmp_path):
    tiny = TESTS / "data" / "scenarios" / "tiny-rigid.toml"
    f = tmp_path / "int.toml"
    factor = '[factors.n]\nparam = "n_stems"\nlow = 10\nhigh = 20\n\n'
    f.write_text(tiny.read_text().replace("[target]", factor + "[target]"))
    with pytest.raises(ScenarioError, match=r"factors\.n\.param: 'n_stems' is an integer parameter; factors must be "
                                            r"real-valued"):
        scenario.load(str(f))


def test_a_missing_scenario_toml_is_recreated(counter, tmp_path):
    sc = scenario.load(str(FAKE))
    Campaign(tmp_path / "c", sc)
    text = (tmp_path / "c" / "scenario.toml").read_text()
    (tmp_path / "c" / "scenario.toml").unlink()
    Campaign(tmp_path / "c", sc)           # the same process may reopen its folder
    assert (tmp_path / "c" / "scenario.toml").read_text() == text
    assert not list((tmp_path / "c").glob(".*.tmp"))


# ------------------------------------------------------------------ standing columns (issue 10 item 3)
def test_a_standing_column_is_an_outcome_counted_and_left_out_of_the_fit(counter, tmp_path, monkeypatch):
    """A run whose column stood has no angle: the stage keeps and counts it, never retries it
    (a new seed would select heaps), and fits the collapsed runs only.  Before, its angle went
    into every fit like a heap's."""
    monkeypatch.setenv("FAKE_STANDING", "0.25")
    sc = scenario.load(str(FAKE))
    camp = Campaign(tmp_path / "c", sc, jobs=2, policy="retry")
    st = camp.run_stage(*pb(sc))
    stood = st.standing()
    assert 0 < len(stood) < len(st.records) and st.n_failed == 0
    assert len(invocations(counter)) == len(st.records)          # no retry: one run per replicate
    z, y = st.long()
    assert len(y) == len(st.records) - len(stood) == len(pd.read_csv(tmp_path / "c" / "results.csv"))
    assert set(y) == {r.response for r in st.ok()} and not ({r.response for r in stood} & set(y))
    design = pd.read_csv(next((tmp_path / "c" / "designs").glob("*pb.csv")))
    assert (design["status"] == "standing").sum() == len(stood)
    s = st.summary()
    assert s["standing"] == len(stood) and s["runs"] == len(st.records)
    frac = st.collapse_fractions()
    for p in range(len(frac)):
        runs = [r for r in st.records if r.point == p]
        assert frac[p] == pytest.approx(sum(r.status == "ok" for r in runs) / len(runs))
    # resume: the same outcome from disk, no engine run
    again = Campaign(tmp_path / "c", sc, jobs=2, policy="retry").run_stage(*pb(sc))
    assert [r.status for r in again.records] == [r.status for r in st.records]
    assert len(invocations(counter)) == len(st.records)


def test_standing_columns_include_analyses_every_run(counter, tmp_path, monkeypatch):
    """calibration.standing_columns = "include" (a heap below the collapse rule's scale): every run is a result."""
    import dataclasses

    monkeypatch.setenv("FAKE_STANDING", "0.25")
    sc = scenario.load(str(FAKE))
    sc = dataclasses.replace(sc, calibration=dataclasses.replace(sc.calibration, standing_columns="include"))
    st = Campaign(tmp_path / "c", sc, jobs=2).run_stage(*pb(sc))
    assert not st.standing() and len(st.ok()) == len(st.records)
    assert any(r.responses.get("collapsed") is False for r in st.records)


def test_a_stage_where_every_column_stood_says_so(counter, tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_STANDING", "1.0")
    r = calibrate("--scenario", FAKE, "--campaign", tmp_path / "c", "--jobs", 2)
    assert r.exit_code == 1 and "Traceback" not in r.output, r.output
    assert "stood as a column in the lifted tube" in r.output and "no heap to measure" in r.output


def test_the_report_counts_the_standing_columns(counter, tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_STANDING", "0.1")
    r = calibrate("--scenario", FAKE, "--campaign", tmp_path / "c", "--jobs", 2)
    assert "Traceback" not in r.output, r.output
    cal = json.loads((tmp_path / "c" / "calibration.json").read_text())
    stood = {k: v["standing"] for k, v in cal["stage_summaries"].items() if v.get("standing")}
    assert stood and sum(stood.values()) == sum((pd.read_csv(f)["status"] == "standing").sum()
                                                for f in (tmp_path / "c" / "designs").glob("*.csv"))
    report = (tmp_path / "c" / "report.md").read_text()
    assert "Standing columns" in report and all(f"{k} {n} of" in report for k, n in stood.items())
