"""Fault injection on the real engine: one kind per test, its record, and the failure policy.

Every run is a real LAMMPS bend of ``tests/data/scenarios/tiny-flexible.toml`` (a few seconds).
A stage of two design points runs; the fault is provoked in point 1's first attempt only:

* non-zero exit: an input line LAMMPS refuses (``ERROR: Unknown command``);
* lost atoms: the box made fixed and one sphere pushed out of it (``displace_atoms``);
* timeout: ``machine.timeout_s`` shorter than the run;
* NaN / inf output: the finished run's load curve given ``inf`` / ``nan`` loads;
* missing / truncated output: the finished run's load curve (``curve.txt``, the bend test's
  primary output) removed or cut inside a row.  (The bend test reads its ``broken.txt`` dump
  as an optional diagnostic and tolerates it missing; the repose test's dumps are primary:
  an inf, a truncated and a missing real LIGGGHTS dump are in tests/test_clear_errors.py.)

The record is checked where a user reads it: the run's ``FAILED.json`` kind, the rows of
``results.csv``, and the ``failures`` totals that ``calibration.json`` carries.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import pandas as pd
import pytest

from barleydem import scenario
from barleydem.calibration.study import _totals
from barleydem.campaign.campaign import Campaign, CampaignAborted, derive_seed
from barleydem.virtual.bend import BendTest

pytestmark = pytest.mark.engine

TINY_BEND = Path(__file__).parent / "data" / "scenarios" / "tiny-flexible.toml"
START_LINE = 'print           "BARLEYDEM_START'
FAULTY_SEED = derive_seed("01_pb", 1, 0, 0)

INPUT_FAULTS = {
    "engine_failed": "this_is_not_a_lammps_command 1 2 3\n",
    "lost_atoms": "change_box all boundary f f f\ngroup kick id 1\ndisplace_atoms kick move 0.05 0 0 units box\n",
}


def _inject_input(monkeypatch, lines: str) -> None:
    real = BendTest.write_inputs

    def write_inputs(self, params, seed, run_dir):
        name = real(self, params, seed, run_dir)
        if seed == FAULTY_SEED:
            path = Path(run_dir) / name
            text = path.read_text()
            at = text.index("\n", text.index(START_LINE)) + 1      # after the start marker
            path.write_text(text[:at] + lines + text[at:])
        return name

    monkeypatch.setattr(BendTest, "write_inputs", write_inputs)


def _inject_output(monkeypatch, spoil) -> None:
    real = BendTest.read

    def read(self, run_dir, params, seed):
        if seed == FAULTY_SEED:
            spoil(Path(run_dir))
        return real(self, run_dir, params, seed)

    monkeypatch.setattr(BendTest, "read", read)


def _nonfinite_curve(run_dir: Path) -> None:
    lines = (run_dir / "curve.txt").read_text().splitlines()
    out = [ln if ln.startswith("#") else " ".join(v if j != 3 else ("inf" if i % 2 else "nan")
                                                  for j, v in enumerate(ln.split()))
           for i, ln in enumerate(lines)]
    (run_dir / "curve.txt").write_text("\n".join(out) + "\n")


def _truncate(run_dir: Path) -> None:
    """Cut the load curve (the test's primary output) inside its fourth row, as a write cut short."""
    text = (run_dir / "curve.txt").read_text()
    rows = [i for i, ln in enumerate(text.splitlines(keepends=True)) if not ln.startswith("#")]
    keep = "".join(text.splitlines(keepends=True)[: rows[3]])
    (run_dir / "curve.txt").write_text(keep + text.splitlines()[rows[3]][:15])


OUTPUT_FAULTS = {
    "nonfinite_response": _nonfinite_curve,
    "result_error": _truncate,
    "result_error_missing": lambda d: (d / "curve.txt").unlink(),
}


def _stage(camp: Campaign):
    f = camp.sc.factor("x7")
    return camp.run_stage("pb", [{"x7": f.low}, {"x7": f.high}], [[-1.0], [1.0]], ["x7"], [f.low], [f.high])


def _record(root: Path, camp: Campaign, st) -> tuple[dict, pd.DataFrame, dict]:
    bad = st.records[1]
    failed = json.loads((root / "runs" / f"bend-{bad.failed_attempts[0]['run_id']}" / "FAILED.json").read_text())
    return failed, pd.read_csv(root / "results.csv"), _totals(camp, time.monotonic()).failures


@pytest.mark.parametrize("kind", [*INPUT_FAULTS, *OUTPUT_FAULTS])
def test_fault_kind_is_recorded_and_dropped(monkeypatch, tmp_path, kind):
    if kind in INPUT_FAULTS:
        _inject_input(monkeypatch, INPUT_FAULTS[kind])
    else:
        _inject_output(monkeypatch, OUTPUT_FAULTS[kind])
    want = kind.replace("_missing", "")
    camp = Campaign(tmp_path / "c", scenario.load(str(TINY_BEND)), jobs=2, policy="drop")
    st = _stage(camp)
    assert [r.status for r in st.records] == ["ok", "dropped"]
    failed, res, failures = _record(tmp_path / "c", camp, st)
    assert failed["kind"] == want and failed["seed"] == FAULTY_SEED, failed
    assert not (tmp_path / "c" / "runs" / f"bend-{st.records[1].run_id}" / "result.json").exists()
    assert len(res) == 1 and res["point"].tolist() == [0] and res["peak_load_N"].notna().all()
    assert failures["count"] == 1 and failures["dropped"] == 1 and failures["attempts"][0]["kind"] == want
    if kind == "engine_failed":
        assert "Unknown command" in failed["log_tail"] + failed["message"]
    if kind == "lost_atoms":
        assert "lost" in failed["message"].lower()
    if kind.startswith("result_error"):
        assert "curve.txt" in failed["message"] or "samples" in failed["message"]


def test_engine_failure_under_retry_and_abort(monkeypatch, tmp_path):
    _inject_input(monkeypatch, INPUT_FAULTS["engine_failed"])
    sc = scenario.load(str(TINY_BEND))
    with pytest.raises(CampaignAborted, match="failure policy is 'abort'.*engine_failed"):
        _stage(Campaign(tmp_path / "c", sc, jobs=2, policy="abort"))
    # the same folder under retry: the failure is taken from disk, a new seed runs (without the fault)
    camp = Campaign(tmp_path / "c", sc, jobs=2, policy="retry")
    st = _stage(camp)
    assert [r.status for r in st.records] == ["ok", "ok"] and st.records[1].attempt == 1
    assert st.records[1].seed == derive_seed("01_pb", 1, 0, 1) and st.n_engine_runs == 1 and st.n_cached == 1
    failed, res, failures = _record(tmp_path / "c", camp, st)
    assert failed["kind"] == "engine_failed" and len(res) == 2
    assert failures["count"] == 1 and failures["dropped"] == 0
    assert camp.failure_policy()["history"][0]["policy"] == "abort"


def test_timeout_is_recorded_and_rerun_with_the_same_seed_once_the_limit_is_raised(tmp_path):
    text = TINY_BEND.read_text()
    f = tmp_path / "tiny-flexible.toml"
    f.write_text(text.replace("timeout_s = 120", "timeout_s = 1"))
    with pytest.raises(CampaignAborted, match="every run of stage 01_pb failed.*timeout 2"):
        _stage(Campaign(tmp_path / "c", scenario.load(str(f)), jobs=2, policy="drop"))
    infos = [json.loads(p.read_text()) for p in (tmp_path / "c" / "runs").glob("*/FAILED.json")]
    assert [i["kind"] for i in infos] == ["timeout", "timeout"] and all(i["timeout_s"] == 1 for i in infos)
    assert pd.read_csv(tmp_path / "c" / "results.csv").empty       # header only, and it reads back
    f.write_text(text)
    st = _stage(Campaign(tmp_path / "c", scenario.load(str(f)), jobs=2, policy="drop"))
    assert [r.status for r in st.records] == ["ok", "ok"] and all(r.attempt == 0 for r in st.records)
    assert len(pd.read_csv(tmp_path / "c" / "results.csv")) == 2
