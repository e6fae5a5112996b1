"""Shared fixtures: paths, and the tiny real-engine repose run reused by several tests."""
from __future__ import annotations

import sys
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
