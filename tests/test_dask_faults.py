"""Dask executor faults: scheduler files missing or garbage, a scheduler killed mid-campaign, a task
that fails outside its run; each a message and a non-zero exit, never a traceback or a hang."""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem import scenario
from barleydem.campaign.campaign import Campaign
from barleydem.campaign.executors import DASK_DEFAULTS, DaskExecutor, ExecutorError
from barleydem.cli import main

pytest.importorskip("distributed")

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
FAKE = TESTS / "data" / "scenarios" / "fake-plane.toml"
CLUSTER = """
import sys, time
sys.path.insert(0, {tests!r})
import fake_engine; fake_engine.install()
import distributed
cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                                   host="127.0.0.1", dashboard_address=None)
open({addr!r}, "w").write(cluster.scheduler_address)
time.sleep(300)
"""


@pytest.mark.parametrize("content, words", [
    (None, "no Dask scheduler file appeared within 1 s"),
    ("garbage", "not a Dask scheduler file"),
    ('{"id": 1}', "not a Dask scheduler file"),
])
def test_a_missing_or_garbage_scheduler_file_is_a_message(counter, tmp_path, content, words):
    sched = tmp_path / "scheduler.json"
    if content is not None:
        sched.write_text(content)
    t0 = time.monotonic()
    quick = dataclasses.replace(DASK_DEFAULTS, connect_timeout_s=1.0)
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(FAKE), "--campaign", str(tmp_path / "c"),
                                  "--scheduler", str(sched)], obj=quick)
    assert r.exit_code == 1 and words in r.output and str(sched) in r.output, r.output
    assert isinstance(r.exception, SystemExit) and time.monotonic() - t0 < 15


def test_a_task_failing_outside_its_run_is_an_executor_error(counter, dask_cluster, tmp_path):
    def mismatched(*args):
        raise RuntimeError("a worker with another barleydem")

    sc = scenario.load(str(FAKE))
    camp = Campaign(tmp_path / "c", sc, execute=mismatched, executor=DaskExecutor(client=dask_cluster))
    with pytest.raises(ExecutorError, match="failed outside its run.*another barleydem"):
        camp.run_stage("pb", [{f.id: f.natural(0.0) for f in sc.factors}])
    camp.close()


def test_a_scheduler_killed_midway_ends_with_rerun_to_resume(tmp_path):
    addr = tmp_path / "addr"
    cluster = subprocess.Popen([sys.executable, "-c", CLUSTER.format(tests=str(TESTS), addr=str(addr))],
                               env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    camp = tmp_path / "c"
    try:
        deadline = time.monotonic() + 60
        while not (addr.is_file() and addr.read_text()) and time.monotonic() < deadline:
            time.sleep(0.2)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "FAKE_DEM_SLEEP": "0.3"}
        proc = subprocess.Popen([sys.executable, str(TESTS / "fake_cli.py"), "calibrate", "rigid", "--scenario",
                                 str(FAKE), "--campaign", str(camp), "--scheduler", addr.read_text()],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while len(list(camp.glob("runs/*/result.json"))) < 5 and time.monotonic() < deadline:
            time.sleep(0.1)
        cluster.kill()
        out, err = proc.communicate(timeout=60)
    finally:
        cluster.kill()
        cluster.wait()
    assert proc.returncode == 1, err[-2000:]
    assert "Traceback" not in err and "rerun the same command to resume" in err, err[-3000:]
    assert not (camp / "calibration.json").exists() and len(list(camp.glob("runs/*/result.json"))) >= 5
