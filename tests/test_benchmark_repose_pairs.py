"""benchmarks/repose_pairs.py: the order of the runs (no engine)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_repose_pairs", ROOT / "benchmarks" / "repose_pairs.py")
rp = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rp)


def test_two_jobs_run_the_first_points_of_two_seeds_side_by_side():
    order = rp.job_order([1, 2, 3], [0.5, 0.9], 2)
    assert order == [(1, 0.5), (2, 0.5), (1, 0.9), (2, 0.9), (3, 0.5), (3, 0.9)]
    # the two runs that start together are two seeds' first points: each makes its own packing


def test_one_job_is_seed_order():
    assert rp.job_order([7, 8], [0.5, 0.9], 1) == [(7, 0.5), (7, 0.9), (8, 0.5), (8, 0.9)]
