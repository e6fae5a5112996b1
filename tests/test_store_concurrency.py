"""Run stores under concurrency: ``store unpack`` beside a running campaign and beside another unpack.

The stress test runs a fake-engine campaign in a subprocess while this process unpacks, packs and
reads its run store 20 times at random moments; the campaign must end as an undisturbed one did.
"""
from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

import fake_engine
import goldens
from barleydem.cli import main
from barleydem.locks import run_lock
from barleydem.store import LIMITS, pack, unpack

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
TIMINGS = ["wall_s", "engine_cpu_s"]


def _synthetic_store(store: Path, n: int) -> list[str]:
    names = []
    for i in range(n):
        d = store / f"fake-{i:016x}"
        d.mkdir(parents=True)
        (d / "spec.json").write_text(json.dumps({"i": i}))
        (d / "result.json").write_text(json.dumps({"run_id": f"{i:016x}", "y": i, "run_dir": str(d)}))
        names.append(d.name)
    return names


def _unpack_at(barrier, archive, store, out):
    barrier.wait()
    s = unpack(archive, store)
    out.put((s.runs, sorted(s.skipped), sorted(getattr(s, "in_use", []))))


def test_concurrent_unpacks_of_one_archive_write_each_folder_once(tmp_path):
    names = _synthetic_store(tmp_path / "a", 100)
    pack(tmp_path / "a", tmp_path / "p.tar.gz")
    ctx = multiprocessing.get_context("fork")
    barrier, out = ctx.Barrier(3), ctx.Queue()
    procs = [ctx.Process(target=_unpack_at, args=(barrier, tmp_path / "p.tar.gz", tmp_path / "b", out))
             for _ in range(3)]
    for p in procs:
        p.start()
    got = [out.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(10)
        assert p.exitcode == 0
    assert sum(runs for runs, _, _ in got) == len(names)          # every folder written by one of them
    assert all(runs + len(skipped) == len(names) and not in_use for runs, skipped, in_use in got)
    for n in names:
        res = json.loads((tmp_path / "b" / n / "result.json").read_text())
        assert res["y"] == int(n[5:], 16) and res["run_dir"] == str((tmp_path / "b" / n).resolve())
    assert not [p for p in (tmp_path / "b").iterdir() if p.name.startswith(".unpack-")]


def test_unpack_leaves_a_folder_whose_run_is_in_progress_alone(tmp_path):
    names = _synthetic_store(tmp_path / "a", 2)
    pack(tmp_path / "a", tmp_path / "p.tar.gz")
    busy = tmp_path / "b" / names[0]
    busy.mkdir(parents=True)
    (busy / "spec.json").write_text(json.dumps({"i": 0}))
    (busy / "in.fake").write_text("a = 1\n")                     # the run's input: it is running
    with run_lock(busy):
        s = unpack(tmp_path / "p.tar.gz", tmp_path / "b", limits=dataclasses.replace(LIMITS, unpack_wait_s=0.2))
    assert s.in_use == [names[0]] and s.runs == 1
    assert (busy / "in.fake").is_file() and not (busy / "result.json").exists()
    r = CliRunner().invoke(main, ["store", "unpack", str(tmp_path / "p.tar.gz"), str(tmp_path / "b")])
    assert r.exit_code == 0 and "unpacked 1 run folders" in r.output and "1 already in the store" in r.output


def _tables(camp: Path) -> tuple[pd.DataFrame, dict]:
    df = pd.read_csv(camp / "results.csv", dtype={"run_id": str}).drop(columns=TIMINGS)
    cal = json.loads((camp / "calibration.json").read_text())
    return df, {k: cal[k] for k in ("status", "params_chosen", "params_rounded", "run_counts", "failures")}


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory):
    """fake-quick (fake-plane with one seed per point: ~45 runs through all five stages) run alone,
    and three archives of a third of its runs each."""
    fake_engine.install()
    folder = tmp_path_factory.mktemp("undisturbed")
    sc = goldens.fake_variant(folder, "fake-quick", calibration="replicates = 1\n")
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(sc), "--campaign", str(folder / "camp"),
                                  "--jobs", "2"])
    assert r.exit_code == 0, r.output
    assert len(json.loads((folder / "camp" / "calibration.json").read_text())["run_counts"]) >= 4
    runs = sorted(p for p in (folder / "camp" / "runs").iterdir() if p.is_dir())
    archives = []
    for k in range(3):
        part = folder / f"part{k}"
        part.mkdir()
        for d in runs[k::3]:
            shutil.copytree(d, part / d.name, symlinks=True)
        archives.append(folder / f"part{k}.tar.gz")
        pack(part, archives[-1])
    return sc, folder / "camp", archives


def _finished(runs: Path) -> tuple[set[str], set[str]]:
    res = {p.parent.name for p in runs.glob("*/result.json")}
    return res, {p.parent.name for p in runs.glob("*/FAILED.json")}


def test_a_campaign_beside_20_unpacks_packs_and_reads_of_its_store_loses_nothing(undisturbed, tmp_path):
    sc, ref, archives = undisturbed
    camp = tmp_path / "camp"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "FAKE_DEM_SLEEP": "0.15"}
    env.pop("FAKE_DEM_COUNTER", None)
    cmd = [sys.executable, str(TESTS / "fake_cli.py"), "calibrate", "rigid", "--scenario", str(sc),
           "--campaign", str(camp), "--jobs", "2"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rng = random.Random(20261222)
    ops = ["unpack"] * 8 + ["pack"] * 6 + ["read"] * 6
    rng.shuffle(ops)
    try:
        deadline = time.monotonic() + 60
        while not (camp / "runs").is_dir() and time.monotonic() < deadline:
            time.sleep(0.05)
        during = 0
        for i, op in enumerate(ops):
            time.sleep(rng.uniform(0.0, 0.4))
            during += proc.poll() is None
            if op == "unpack":
                unpack(rng.choice(archives), camp / "runs")
            elif op == "pack":
                pack(camp / "runs", tmp_path / f"own{i}.tar.gz")
                unpack(tmp_path / f"own{i}.tar.gz", camp / "runs")      # its own runs back: all kept
            else:
                for p in list((camp / "runs").glob("*/*.json")):
                    try:
                        json.loads(p.read_text())                          # never half-written
                    except FileNotFoundError:
                        pass                                               # a rerun starting in it
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    assert during >= 10, f"only {during} of the 20 operations met the campaign running"
    assert "Traceback" not in err
    done, failed = _finished(camp / "runs")
    ref_done, _ = _finished(ref / "runs")
    assert not failed and not (done & failed)                     # no failure, none with both
    assert ref_done <= done                                       # 0 runs lost
    got, want = _tables(camp), _tables(ref)
    pd.testing.assert_frame_equal(got[0], want[0])                # the same rows, responses and run ids
    assert got[1] == want[1]
    assert not [p for p in (camp / "runs").iterdir() if p.name.startswith(".unpack-")]
