"""A deterministic response's verification re-planned on the roughness its own values add (issue 33).

The first plan comes from the box centre's roughness on 2 df; the plans that say "the values
suffice" are mostly those whose estimate came out low, so a perfect answer was called equivalent
in only ~0.7 of them at a planned power of 0.8.  The verification now re-plans once on the pooled
roughness and runs the difference (fake engine: white roughness of sd 0.4 between parameter sets).
"""
from __future__ import annotations

import json
import math

import pytest

import goldens
from barleydem import scenario
from barleydem.calibration import roughness
from barleydem.calibration.study import run_calibration
from barleydem.calibration.verify import topup_count
from barleydem.campaign.campaign import Campaign

TARGET = scenario.Target(response="y", value=20.0, cv_percent=2.0, repeats=5)


def test_topup_count_asks_for_the_difference_up_to_the_cap():
    # a roughness far below the margin: the values in hand suffice
    assert topup_count(0.05, 7, 5, 1.0, TARGET, 0.0125, 10)[0] == 0
    extra, need = topup_count(0.5, 7, 5, 1.0, TARGET, 0.0125, 10)
    assert need > 5 and extra == min(need, 10) - 5
    # past the cap the top-up stops at the cap; with the cap reached nothing is added
    extra, need = topup_count(1.5, 7, 5, 1.0, TARGET, 0.0125, 10)
    assert need > 10 and extra == 5
    assert topup_count(1.5, 7, 10, 1.0, TARGET, 0.0125, 10)[0] == 0
    # no roughness measured: nothing to re-plan on
    assert topup_count(None, 0, 5, 1.0, TARGET, 0.0125, 10) == (0, None)
    assert topup_count(math.nan, 3, 5, 1.0, TARGET, 0.0125, 10) == (0, None)


def test_a_low_first_roughness_is_topped_up_on_the_verification_values(tmp_path):
    """noise_set 6: the box centre's roughness came out low (plan: 4 values suffice); the 5 values
    run at the chosen point measure more, ask for 13, and 6 more parameter sets are run, along other
    directions; the verification judges all 11 with the roughness of all of them as the noise."""
    import fake_engine

    fake_engine.install(in_process=True)
    f = goldens.fake_variant(tmp_path, "fake-topup", "noise_sd = 0.0\nrough_sd = 0.4\nnoise_set = 6.0\n",
                             calibration="max_replicates = 10\n")
    camp = tmp_path / "camp"
    run_calibration(Campaign(camp, scenario.load(f), jobs=1)).write(camp / "calibration.json")
    cal = json.loads((camp / "calibration.json").read_text())
    plan = cal["plan"]["verification"]
    assert plan["runs"] == 4 and plan["suffice"] and plan["cap"] == 10
    top = plan["topup"]["chosen"]
    assert top["first"] == 5 and top["added"] == 6 and top["seeds_for_equivalence"] > 5
    counts = cal["run_counts"]
    assert counts["05_verify_chosen"] == 5 and counts[top["stage"]] == 6
    v = cal["verification"]["chosen"]
    assert v["n"] == 11
    # one roughness over the point and the 5 pairs of both stages, pooled with the centre's 2 df
    assert v["noise"]["here"]["df"] == 5 and v["noise"]["df"] == cal["determinism"]["roughness"]["df"] + 5
    # the top-up's parameter sets are new ones: no run of the first stage is repeated
    first = {r["run_id"] for r in cal_runs(camp, "05_verify_chosen")}
    more = {r["run_id"] for r in cal_runs(camp, top["stage"])}
    assert len(more) == 6 and not first & more


def cal_runs(camp, stage):
    import csv

    with open(camp / "results.csv", newline="") as fh:
        return [r for r in csv.DictReader(fh) if r["stage"] == stage]


def test_the_top_up_pairs_share_the_point_but_not_its_directions():
    a = roughness.neighbours([0.1, -0.2, 0.3], 5, seed=0)
    b = roughness.neighbours([0.1, -0.2, 0.3], 7, seed=roughness.TOPUP_SEED)
    assert (a[0] == b[0]).all()
    assert not any((p == q).all() for p in a[1:] for q in b[1:])
