"""Damaged bookkeeping files of a finished fake-engine campaign, one at a time.

Each rerun either rebuilds what was damaged from ``runs/`` and gives the same verdict and the
same tables, or stops with exit 2 naming the file; never a traceback, never another verdict.
The campaign is fake-far (stops after screening, ~1 s a rerun) with non-finite responses, so
its store holds failed runs (FAILED.json) as well as results.
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

import fake_engine
import goldens
from barleydem.cli import main

TIMINGS = ["wall_s", "engine_cpu_s"]


def _calibrate(sc: Path, camp: Path):
    return CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(sc), "--campaign", str(camp),
                                     "--jobs", "2"])


def _state(camp: Path) -> tuple[str, pd.DataFrame]:
    cal = json.loads((camp / "calibration.json").read_text())
    df = pd.read_csv(camp / "results.csv", dtype={"run_id": str}).drop(columns=TIMINGS)
    return cal["status"], df


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    fake_engine.install()
    folder = tmp_path_factory.mktemp("finished")
    sc = goldens.fake_variant(folder, "fake-far", target=500.0)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FAKE_DEM_NONFINITE", "0.15")
        r = _calibrate(sc, folder / "camp")
    assert r.exit_code == 3, r.output
    camp = folder / "camp"
    assert list(camp.glob("runs/*/FAILED.json")) and (camp / "result_hashes.json").is_file()
    return sc, camp, r.exit_code, _state(camp)


def _one(camp: Path, pattern: str) -> Path:
    return sorted(camp.glob(pattern))[0]


def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif how == "bad_bytes":
        path.write_bytes(data[:40] + b"\xff\xfe" + data[42:])
    elif how == "deleted":
        path.unlink()
    elif path.suffix == ".csv":   # wrong type: a bookkeeping column that is text
        df = pd.read_csv(path, dtype=str)
        df.loc[0, "seed"] = "abc"
        df.to_csv(path, index=False)
    elif path.name == "result.json":
        rec = json.loads(data)
        rec["wall_s"] = "abc"
        path.write_text(json.dumps(rec))
    elif path.name == "FAILED.json":   # a timeout whose limit is text (compared with machine.timeout_s)
        rec = json.loads(data)
        rec.update(kind="timeout", timeout_s="abc")
        path.write_text(json.dumps(rec))
    elif path.name == "policy.json":
        path.write_text('{"history": "abc"}')
    else:         # any other JSON file: a list where an object belongs
        path.write_text("[1, 2]")


ALL = ("truncate", "bad_bytes", "wrong_type", "deleted")
#: file -> (where, the damages tried); files the campaign only writes get the damages that differ
FILES = {
    "results.csv": ("results.csv", ALL), "scenario.json": ("scenario.json", ALL),
    "result_hashes.json": ("result_hashes.json", ALL), "result.json": ("runs/*/result.json", ALL),
    "FAILED.json": ("runs/*/FAILED.json", ALL), "spec.json": ("runs/*/spec.json", ("truncate", "wrong_type", "deleted")),
    "policy.json": ("policy.json", ("bad_bytes", "wrong_type")), "design": ("designs/01_pb.csv", ("wrong_type", "deleted")),
    "scenario.toml": ("scenario.toml", ("bad_bytes", "deleted")), "calibration.json": ("calibration.json", ("bad_bytes",)),
}


@pytest.mark.parametrize("name", FILES)
def test_each_damaged_bookkeeping_file_is_rebuilt_or_named(finished, tmp_path, monkeypatch, name):
    sc, ref, ref_code, (ref_status, ref_df) = finished
    monkeypatch.setenv("FAKE_DEM_NONFINITE", "0.15")
    monkeypatch.setattr("barleydem.calibration.report.write_report", lambda record, root: root / "report.md")  # not under test
    where, damages = FILES[name]
    for how in damages:
        camp = tmp_path / how
        shutil.copytree(ref, camp, symlinks=True)
        target = _one(camp, where)
        shown = target.relative_to(camp)
        _damage(target, how)
        r = _calibrate(sc, camp)
        assert r.exception is None or isinstance(r.exception, SystemExit), (name, how, r.output)
        assert "Traceback" not in r.output, (name, how)
        if r.exit_code == 2:
            assert str(shown) in r.output, (name, how, r.output)
            continue
        assert r.exit_code == ref_code, (name, how, r.output)
        status, df = _state(camp)
        assert status == ref_status, (name, how, r.output)
        pd.testing.assert_frame_equal(df, ref_df)
        assert not any((d / "result.json").is_file() and (d / "FAILED.json").is_file()
                       for d in (camp / "runs").iterdir())


def test_an_edited_result_is_refused_naming_its_file(finished, tmp_path, monkeypatch):
    sc, ref, _, _ = finished
    monkeypatch.setenv("FAKE_DEM_NONFINITE", "0.15")
    camp = tmp_path / "c"
    shutil.copytree(ref, camp, symlinks=True)
    path = _one(camp, "runs/*/result.json")
    rec = json.loads(path.read_text())
    rec["y"] = 1000.0
    path.write_text(json.dumps(rec))
    before = (camp / "calibration.json").read_text()
    r = _calibrate(sc, camp)
    assert r.exit_code == 2 and str(path) in r.output and "edited or replaced" in r.output, r.output
    assert (camp / "calibration.json").read_text() == before


def test_stages_a_rerun_no_longer_has_are_moved_to_superseded(finished, tmp_path, monkeypatch):
    sc, ref, ref_code, (ref_status, ref_df) = finished
    monkeypatch.setenv("FAKE_DEM_NONFINITE", "0.15")
    camp = tmp_path / "c"
    shutil.copytree(ref, camp, symlinks=True)
    # what an earlier invocation on another path left: a later stage's design and its rows
    shutil.copy(camp / "designs" / "01_pb.csv", camp / "designs" / "02_path.csv")
    df = pd.read_csv(camp / "results.csv", dtype={"run_id": str})
    extra = df.head(3).assign(stage="02_path")
    pd.concat([df, extra]).to_csv(camp / "results.csv", index=False)
    r = _calibrate(sc, camp)
    assert r.exit_code == ref_code and "02_path.csv" in r.output and "superseded" in r.output, r.output
    assert not (camp / "designs" / "02_path.csv").exists()
    assert _state(camp)[0] == ref_status
    pd.testing.assert_frame_equal(_state(camp)[1], ref_df)
    moved = list(camp.glob("superseded/*/results.csv"))
    assert len(moved) == 1 and set(pd.read_csv(moved[0])["stage"]) == {"02_path"}
    assert list(camp.glob("superseded/*/designs/02_path.csv"))


def test_a_nonfinite_result_is_demoted_in_its_own_folder_not_in_run_dir(finished, tmp_path, monkeypatch):
    sc, ref, _, _ = finished
    monkeypatch.setenv("FAKE_DEM_NONFINITE", "0.15")
    camp = tmp_path / "c"
    shutil.copytree(ref, camp, symlinks=True)
    (camp / "result_hashes.json").unlink()        # results read afresh (as in an older campaign)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "result.json").write_text('{"keep": true}')
    path = _one(camp, "runs/*/result.json")
    rec = json.loads(path.read_text())
    rec.update(y=math.nan, run_dir=str(elsewhere))
    path.write_text(json.dumps(rec))
    r = _calibrate(sc, camp)
    assert "Traceback" not in r.output and r.exit_code in (0, 3), r.output
    assert (elsewhere / "result.json").read_text() == '{"keep": true}'
    assert not (elsewhere / "FAILED.json").exists() and not (elsewhere / "result.nonfinite.json").exists()
    assert (path.parent / "result.nonfinite.json").is_file()
    assert json.loads((path.parent / "FAILED.json").read_text())["kind"] == "nonfinite_response"
