"""The campaign plan (barleydem.calibration.plan): seeds per point from the pilot, runs and CPU-hours per stage."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from barleydem import inference, scenario
from barleydem.calibration import plan as plan_mod
from barleydem.calibration.plan import plan_campaign, relevant_effect_of

FAKE = Path(__file__).parent / "data" / "scenarios" / "fake-plane.toml"


@pytest.fixture(autouse=True)
def _fake(counter):
    """fake-plane's test is the fake one (registered by the counter fixture); nothing runs here."""


def _sc(**cal):
    sc = scenario.load(str(FAKE))
    machine = {k: cal.pop(k) for k in ("run_cost_s", "budget_cpu_h") if k in cal}
    return dataclasses.replace(sc, calibration=dataclasses.replace(sc.calibration, **cal),
                               machine=dataclasses.replace(sc.machine, **machine))


def test_relevant_effect_defaults_to_a_tenth_of_the_target():
    sc = _sc()
    assert relevant_effect_of(sc.calibration, sc.target) == (pytest.approx(2.0), "10 % of |target value| (default)")
    sc = _sc(relevant_effect=0.7)
    assert relevant_effect_of(sc.calibration, sc.target)[0] == 0.7


def test_pilot_sd_plans_the_power_rule_and_the_cap_says_so():
    pilot = [20.0, 21.0, 19.0, 20.5]
    sd = float(np.std(pilot, ddof=1))
    p = plan_campaign(_sc(max_replicates=50), pilot)
    # planned for the 80 % upper bound: sqrt(3 / chi2_0.2(3)) = sqrt(3 / 1.00517) = 1.72760 x the pilot sd
    ucb = 1.72760 * sd
    ref = inference.replicates_for_power(2.0, ucb, 12, 4, 0.05, 0.8, "holm", max_replicates=50)
    assert p.replicates == ref.replicates and p.power["power"] == pytest.approx(ref.power, rel=1e-4)
    assert not p.power["capped"] and p.sd == pytest.approx(ucb, rel=1e-5) and p.sd_from.startswith("the pilot's 80 % upper confidence bound")
    capped = plan_campaign(_sc(), [20.0, 24.0, 16.0, 21.0])          # sd 3.3: needs > 2 seeds, cap 2
    assert capped.replicates == 2 and capped.power["capped"] and "capped by max_replicates = 2" in capped.rule
    assert capped.power["power"] < 0.8


def test_deterministic_pilot_plans_one_run_per_point():
    p = plan_campaign(_sc(), [13.5, 13.5, 13.5, 13.5])
    assert p.deterministic and p.replicates == 1 and "deterministic" in p.rule
    st = {s["stage"]: s for s in p.stages}
    assert st["pb"]["runs"] == 12 and st["verify"]["runs"] == 2 * (_sc().calibration.verify_runs | 1)   # nearby sets, odd
    assert st["bbd"]["runs"] == 25                                   # 4-factor Box-Behnken, 1 centre


def test_without_pilot_or_prior_the_scenario_replicates_are_used_and_said():
    p = plan_campaign(_sc())
    assert p.replicates == 2 and p.power is None and "power not planned" in p.rule
    prior = plan_campaign(_sc(seed_sd=0.3, max_replicates=9))
    assert prior.sd_from.startswith("calibration.seed_sd") and prior.replicates == 2


def test_cpu_hours_and_budget():
    p = plan_campaign(_sc(run_cost_s=36.0, budget_cpu_h=1.0), [20.0, 20.3, 19.8, 20.1])
    runs = 4 + 12 * 2 + 10 * 2 + 3 * 27 * 2 + 2 * 4
    assert p.runs == runs and p.cpu_h == pytest.approx(runs * 36.0 / 3600) and p.over_budget
    assert any("CPU-h" in line for line in p.lines())
    measured = plan_campaign(_sc(), [20.0, 20.3], [2.0, 4.0])
    assert measured.run_cost_s == 3.0 and "pilot" in measured.cost_from and not measured.over_budget
    assert math.isnan(plan_campaign(_sc()).cpu_h)


def test_the_pilot_sd_bound_covers_the_true_sd_at_its_level():
    # 4-run pilots of unit-sd noise: the bound is at or above 1 in 80 % of them (binomial sd 0.4 %)
    rng = np.random.default_rng(7)
    sds = rng.standard_normal((10000, 4)).std(axis=1, ddof=1)
    covered = np.mean([plan_mod.sd_upper_bound(s, 4) >= 1.0 for s in sds])
    assert covered == pytest.approx(0.8, abs=0.015)
    # the point estimate alone is below the true sd more often than not (why the plan uses the bound)
    assert np.mean(sds < 1.0) > 0.55


def test_pooled_point_sd_by_hand():
    # points with (sd, n): (1, 3), (2, 2), one single run (no df), one without any result
    sd, df = plan_mod.pooled_point_sd([(0.0, 1.0, 3), (0.0, 2.0, 2), (5.0, math.nan, 1), (math.nan, math.nan, 0)])
    assert df == 3 and sd == pytest.approx(math.sqrt((2 * 1.0 + 1 * 4.0) / 3))
    assert plan_mod.pooled_point_sd([(1.0, math.nan, 1)]) == (pytest.approx(math.nan, nan_ok=True), 0)


def test_topup_plans_from_the_pooled_sd_bound_with_its_df():
    sc = _sc(max_replicates=10, relevant_effect=2.0)
    r, rule = plan_mod.topup(sc, 1.0, 27, 3)
    bound = plan_mod.sd_upper_bound(1.0, 0, df=27)
    # the bound with 27 df: sqrt(27 / chi2.ppf(0.2, 27)), by hand 1.1403
    assert bound == pytest.approx(math.sqrt(27 / 20.703), rel=1e-3)
    want = inference.replicates_for_power(2.0, bound, sc.calibration.pb_runs, len(sc.factors), sc.calibration.alpha,
                                          0.8, sc.calibration.multiplicity, max_replicates=10).replicates
    assert r == max(2, want) and "27 df" in rule
    big, rule = plan_mod.topup(sc, 3.0, 27, 3)          # a large sd asks for more, up to the cap
    assert big == 10 and "capped by max_replicates = 10" in rule
    same, rule = plan_mod.topup(sc, math.nan, 0, 3)     # no df: the seeds run stand
    assert same == 3 and "no pooled seed sd" in rule


def test_seeds_needed_for_the_relevant_effect_by_hand():
    """A stop for want of a significant effect says what the relevant effect would cost.  By hand
    (normal approximation): a two-level effect from N r rows has SE 2 sd / sqrt(N r); power 0.8 at
    the per-test level alpha / k needs E / SE = z(1 - alpha / 2k) + z(0.8)."""
    from scipy.stats import norm

    sc = _sc(relevant_effect=2.0)
    cal, k = sc.calibration, len(sc.factors)
    r, text = plan_mod.seeds_needed(sc, 12.0, 220.0)
    assert f"needs {r} seeds per point for power 0.8" in text
    z = norm.ppf(1 - cal.alpha / (2 * k)) + norm.ppf(0.8)
    by_hand = (z * 2 * 12.0 / 2.0) ** 2 / cal.pb_runs
    assert by_hand <= r <= 1.1 * by_hand + 2                       # the t test needs a little more
    runs = r * cal.pb_runs + max(cal.pb_centers, 1)                  # the pilot: the centre runs once
    assert f"{runs} screening runs" in text and f"{runs * 220.0 / 3600:.3g} CPU-h of engine time" in text
    none, text = plan_mod.seeds_needed(sc, 1e4, 220.0)              # beyond the search: said so
    assert none is None and "more than 5000 seeds" in text
    assert plan_mod.seeds_needed(sc, 0.0, 220.0) == (None, "")      # no sd: nothing to say
