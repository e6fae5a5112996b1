"""benchmarks/calibration_coverage.py: the perfect answer's simulation of a deterministic verification
(as the campaign runs it, with the top-up; without it; the old sample-sd judgement), no engine."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from barleydem import scenario

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_calibration_coverage", ROOT / "benchmarks" / "calibration_coverage.py")
cc = importlib.util.module_from_spec(spec)
sys.modules.setdefault("bench_calibration_coverage", cc)
spec.loader.exec_module(cc)

TARGET = scenario.Target(response="y", value=20.0, cv_percent=0.5, repeats=5)
CELL = ("rough", 0.0, 0.4, 0.0)


def _rec(suffice=True, rough=(0.05, 2)):
    plan = {"runs": 4, "suffice": suffice, "margin": 0.5, "alpha_each": 0.0125, "cap": 10}
    rec = {"plan": {"verification": plan}}
    if rough is not None:
        rec["determinism"] = {"roughness": {"sd": rough[0], "df": rough[1]}}
    return rec


def test_no_verdict_where_the_plan_does_not_suffice():
    assert cc.perfect_answer(_rec(suffice=False), CELL, TARGET, 1) is None


def test_the_top_up_rescues_a_plan_made_on_a_low_roughness():
    """The box centre's roughness came out at 0.05 against a true 0.4: the plan's 4 values (5 run) are
    too few; the values' own roughness asks for more, and the top-up runs them."""
    rate = {how: sum(cc.perfect_answer(_rec(), CELL, TARGET, k, how) for k in range(300)) / 300
            for how in cc.PERFECT_HOW}
    assert rate["as-run"] > rate["no-topup"] + 0.2, rate
    assert rate["as-run"] >= 0.75, rate


def test_a_noisy_response_is_judged_on_its_draws_alone():
    # no roughness measured: every mode is the same seed draws judged by their sample sd
    got = {how: [cc.perfect_answer(_rec(rough=None), CELL, TARGET, k, how) for k in range(40)] for how in cc.PERFECT_HOW}
    assert got["as-run"] == got["no-topup"] == got["sample-sd"]
