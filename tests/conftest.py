"""Shared fixtures: paths, and the tiny real-engine repose run reused by several tests."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
DATA = TESTS / "data"
sys.path.insert(0, str(TESTS))  # for tests/synthetic.py


@pytest.fixture(scope="session")
def tiny_repose_run(tmp_path_factory):
    """One real LIGGGHTS run of tests/data/scenarios/tiny-rigid.toml (about 20 s)."""
    from barleydem import scenario
    from barleydem.runner import execute

    sc = scenario.load(str(DATA / "scenarios" / "tiny-rigid.toml"))
    root = tmp_path_factory.mktemp("runs")
    result = execute(sc, seed=3, root=root)
    return sc, root, result


@pytest.fixture
def counter(monkeypatch, tmp_path):
    """Register the fake test/engine; return the file that logs every engine invocation."""
    import fake_engine

    fake_engine.install(monkeypatch)
    path = tmp_path / "invocations.txt"
    monkeypatch.setenv("FAKE_DEM_COUNTER", str(path))
    return path


def assert_engine_dies_with_killed_parent(engine: str, run_dir: Path) -> None:
    """Start ``engine`` on an endless input from a child Python, kill -9 that child, and
    check that no engine process is left running (orphans would write into run folders)."""
    import os
    import signal
    import subprocess
    import time

    (run_dir / "in.orphan_loop").write_text("label top\nvariable a equal 1\njump SELF top\n")
    code = ("from barleydem.engines import get_engine; "
            f"get_engine({engine!r}).run({str(run_dir)!r}, 'in.orphan_loop', timeout=120)")
    parent = subprocess.Popen([sys.executable, "-c", code])

    def engine_pids():
        out = subprocess.run(["pgrep", "-f", "--", "-in in.orphan_loop"], capture_output=True, text=True).stdout
        return {int(p) for p in out.split()} - {parent.pid}

    deadline = time.monotonic() + 30
    while not engine_pids() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)                 # let a launcher script start the real binary
    assert engine_pids(), f"{engine} did not start"
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while engine_pids() and time.monotonic() < deadline:
        time.sleep(0.2)
    left = engine_pids()
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"{engine} survived its killed parent"


@pytest.fixture(scope="module")
def dask_cluster():
    """A Dask LocalCluster on loopback for one test module: 2 single-thread workers in this process.

    Module-scoped so that its threads (which draw from the global ``random``) are gone before later
    modules run: a session-long cluster changed ``random``'s state under the Hypothesis tests
    (HypothesisDeprecationWarning "Do not use the random module inside strategies").

    Workers in this process (``processes=False``) see the fake test and engine registered here;
    the tcp protocol lets a campaign in a subprocess connect as a client.  Yields the client.
    """
    import distributed  # a dependency of barleydem: missing is a failure, not a skip
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                                       host="127.0.0.1", dashboard_address=None)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(params=["local", "dask"])
def executor(request):
    """None (the campaign's own local pool) or a DaskExecutor on the session's LocalCluster."""
    if request.param == "local":
        return None
    from barleydem.campaign.executors import DaskExecutor
    return DaskExecutor(client=request.getfixturevalue("dask_cluster"))


def kill_midway_and_resume(cmd: list[str], env: dict, camp: Path, after_runs: int, timeout: float = 300,
                           pause_s: float = 0.0) -> set[str]:
    """Start the campaign command ``cmd``, kill -9 its process group once ``after_runs`` runs have
    finished, check it left no ``calibration.json`` but its lock file, rerun it to the end.

    Returns the run folders that had finished before the kill (for the 0 lost / 0 repeated checks).
    """
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while len(list(camp.glob("runs/*/result.json"))) < after_runs:
            assert proc.poll() is None and time.monotonic() < deadline, "campaign ended before the kill"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    done_before = {p.parent.name for p in camp.glob("runs/*/result.json")}
    assert not (camp / "calibration.json").exists() and (camp / ".lock").is_file()
    time.sleep(pause_s)
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return done_before


def digits5(text: str) -> str:
    """``text`` with every decimal number rounded to 5 significant digits (reports refitted from the
    design CSVs' 10 significant digits move a small sum of squares in its 6th digit)."""
    import re

    return re.sub(r"-?\d+\.\d+(?:e[-+]?\d+)?", lambda m: f"{float(m.group()):.5g}", text)
