"""Two callers asking for the same run at the same time: the engine runs once."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from fake_engine import invocations
from barleydem import scenario
from barleydem.runner import execute

FAKE = Path(__file__).parent / "data" / "scenarios" / "fake-plane.toml"


def test_concurrent_identical_runs_run_the_engine_once(counter, tmp_path):
    sc = scenario.load(str(FAKE)).with_params({"sleep_s": 1.5})
    with ThreadPoolExecutor(2) as pool:
        res = list(pool.map(lambda _: execute(sc, 3, tmp_path / "runs"), range(2)))
    assert len(invocations(counter)) == 1
    assert sorted(r["cached"] for r in res) == [False, True]
    assert res[0]["run_id"] == res[1]["run_id"] and res[0]["y"] == res[1]["y"]
