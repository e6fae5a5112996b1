"""Statistics of the gap diagnosis on synthetic residuals with known answers (no engine)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from barleydem.diagnosis import gap


def test_standardised_and_implausibility():
    z = gap.standardised([1.0, 2.0, 3.0], [1.0, 1.0, 0.0], [0.5, 0.5, 1.0])
    assert np.allclose(z, [0.0, 2.0, 3.0])
    assert np.allclose(gap.implausibility([-4.0, 2.0]), [4.0, 2.0])
    assert np.isnan(gap.standardised([1.0], [0.0], [0.0])[0])
    assert np.allclose(gap.total_sigma([9.0], [0.0], [16.0]), [5.0])


def test_identifiability_ratio_known_geometry():
    J = np.array([[1.0], [0.0], [0.0]])
    assert gap.identifiability_ratio(J, np.array([2.0, 0.0, 0.0])) == pytest.approx(0.0, abs=1e-12)
    assert gap.identifiability_ratio(J, np.array([0.0, 3.0, 0.0])) == pytest.approx(1.0)
    assert gap.identifiability_ratio(J, np.array([1.0, 1.0, 0.0])) == pytest.approx(1 / math.sqrt(2))
    # scaling by the uncertainties changes the geometry: a precise second row dominates
    r = gap.identifiability_ratio(J, np.array([1.0, 1.0, 0.0]), sigma=np.array([1.0, 0.1, 1.0]))
    assert r == pytest.approx(10 / math.sqrt(101))
    # two parameters spanning the fingerprint absorb it; no parameters absorb nothing
    J2 = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    assert gap.identifiability_ratio(J2, np.array([0.3, -0.7, 0.0])) == pytest.approx(0.0, abs=1e-12)
    assert gap.identifiability_ratio(np.zeros((3, 0)), np.array([1.0, 0, 0])) == 1.0
    assert math.isnan(gap.identifiability_ratio(J, np.zeros(3)))


def test_effect_model_through_two_probes_is_the_quadratic():
    a, b, m0 = np.array([1.0, -2.0]), np.array([0.5, 0.0]), 0.6
    truth = lambda m: a * (m - m0) + b * (m - m0) ** 2  # noqa: E731
    em = gap.EffectModel.from_probes(m0, [0.2, 1.0], [truth(0.2), truth(1.0)])
    assert np.allclose(em.a, a) and np.allclose(em.b, b)
    assert np.allclose(em.delta(1.7), truth(1.7))
    lin = gap.EffectModel.from_probes(0.0, [1.0], [np.array([3.0])], binary=True)
    assert lin.delta(1.0)[0] == 3.0 and lin.binary
    with pytest.raises(ValueError):
        gap.EffectModel.from_probes(0.0, [1.0, 1.0], [np.zeros(1), np.zeros(1)])


def _linear_world(rng, n=7, p=2):
    J = rng.normal(size=(n, p))
    y0 = rng.normal(size=n)
    a = rng.normal(size=n)
    b = 0.3 * rng.normal(size=n)
    sur = gap.Surrogate(y0, np.zeros(p), J, {"e": gap.EffectModel(a, b, 0.0)})
    return sur


def test_fit_recovers_parameters_and_magnitude_without_noise():
    rng = np.random.default_rng(3)
    sur = _linear_world(rng)
    u_true, m_true = np.array([0.4, -0.2]), 0.8
    y = sur.predict(u_true, "e", m_true)
    s = np.full(len(y), 0.01)
    f = gap.fit(sur, y, s, effect="e", m_bounds=(-2, 2), prior_sd=100.0)
    assert np.allclose(f.u, u_true, atol=1e-5) and f.m == pytest.approx(m_true, abs=1e-5)
    assert f.chi2 < 1e-6 and f.k == 3 and f.n == 7
    f0 = gap.fit(sur, y, s, prior_sd=100.0)
    assert f0.chi2 > 100 and f0.k == 2


def test_prior_decides_only_the_undetermined_direction():
    # one observation, two parameters: the data fix u0 + u1; the prior splits it evenly
    sur = gap.Surrogate(np.zeros(1), np.zeros(2), np.array([[1.0, 1.0]]))
    f = gap.fit(sur, np.array([1.0]), np.array([1e-3]), prior_sd=1.0)
    assert f.u.sum() == pytest.approx(1.0, abs=1e-5) and f.u[0] == pytest.approx(f.u[1], abs=1e-6)


def test_bic_and_likelihood_ratio_known_values():
    assert gap.bic(10.0, 2, 7) == pytest.approx(10 + 2 * math.log(7))
    assert gap.lr_pvalue(5.0, 5.0 - 3.841458820694124, 1) == pytest.approx(0.05, rel=1e-6)
    assert math.isnan(gap.lr_pvalue(5.0, 1.0, 0))
    base = gap.Fit(np.zeros(2), None, 20.0, np.zeros(7), 2, 7, True)
    cand = gap.Fit(np.zeros(2), 1.0, 2.0, np.zeros(7), 3, 7, True)
    cmp = gap.compare(base, cand)
    assert cmp["delta_bic"] == pytest.approx(-18 + math.log(7))
    assert cmp["lr_p"] == pytest.approx(2.2090496998585482e-05, rel=1e-6) and gap.beats_baseline(cmp)
    weak = gap.compare(base, gap.Fit(np.zeros(2), 1.0, 17.0, np.zeros(7), 3, 7, True))
    assert not gap.beats_baseline(weak)


def test_null_data_rarely_beat_the_baseline_and_a_real_effect_does():
    rng = np.random.default_rng(11)
    sur = _linear_world(rng)
    s = np.full(7, 1.0)
    u_true = np.array([0.3, 0.1])
    false_pos, hits = 0, 0
    n = 100
    for _ in range(n):
        y = sur.predict(u_true) + rng.standard_normal(7)
        f0 = gap.fit(sur, y, s, prior_sd=100.0)
        f1 = gap.fit(sur, y, s, effect="e", m_bounds=(-3, 3), prior_sd=100.0)
        false_pos += gap.beats_baseline(gap.compare(f0, f1))
        y = sur.predict(u_true, "e", 2.0) + rng.standard_normal(7)
        f0 = gap.fit(sur, y, s, prior_sd=100.0)
        f1 = gap.fit(sur, y, s, effect="e", m_bounds=(-3, 3), prior_sd=100.0)
        hits += gap.beats_baseline(gap.compare(f0, f1))
    # chi2(1) above 6 + ln 7 = 7.95 has probability 0.005; quadratic fits leave some slack
    assert false_pos / n < 0.03
    assert hits / n > 0.8


def test_gap_and_shrinkage():
    assert gap.rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))
    assert gap.gap([3.0, -4.0]) == pytest.approx(math.sqrt(11.5))      # beyond noise: mean z^2 - 1
    # within noise the excess is negative and kept (not clipped at 0): -sqrt(1 - 0.625)
    assert gap.gap([0.5, -1.0]) == pytest.approx(-math.sqrt(0.375)) and math.isnan(gap.gap([]))
    # a correct model's z are N(0, 1): its gap beyond noise is near 0, its RMS near 1
    z = np.random.default_rng(2).standard_normal(4000)
    assert gap.rms(z) == pytest.approx(1.0, abs=0.03) and gap.gap(z) < 0.25
    assert gap.shrinkage(4.0, 1.0) == pytest.approx(0.75)
    assert math.isnan(gap.shrinkage(0.0, 1.0))


def test_held_gap_test_known_values_and_its_false_alarm_rate():
    # chi-square of 5 unit z's is 5 on 5 degrees of freedom: p = 0.4159 (tables); z = 0 gives p = 1
    t = gap.held_gap_test(np.ones(5))
    assert t["chi2"] == pytest.approx(5.0) and t["n"] == 5 and t["p"] == pytest.approx(0.4159, abs=1e-4)
    assert gap.held_gap_test(np.zeros(3))["p"] == pytest.approx(1.0)
    assert gap.held_gap_test(np.array([4.0, 0.0, np.nan]))["n"] == 2  # nan rows (failed runs) left out
    assert math.isnan(gap.held_gap_test(np.array([np.nan]))["p"])
    # without a discrepancy the test claims a held-out gap in ~HELD_GAP_P of draws; with a 3-sigma one, nearly always
    rng = np.random.default_rng(7)
    alarms = np.mean([gap.held_gap_test(rng.standard_normal(5))["p"] <= gap.HELD_GAP_P for _ in range(4000)])
    assert alarms == pytest.approx(gap.HELD_GAP_P, abs=0.015)
    hits = np.mean([gap.held_gap_test(3.0 + rng.standard_normal(5))["p"] <= gap.HELD_GAP_P for _ in range(500)])
    assert hits > 0.99


def test_remaining_gap_says_whether_what_is_left_is_noise():
    labels = [f"o{i}@c" for i in range(5)]
    # one row at 3.13: chi2 9.80 on 5, p = 0.081 (tables: chi2(5) upper 10 % point 9.24, 5 % point 11.07)
    r = gap.remaining_gap(np.array([0.0, 0.0, 0.0, 0.0, 3.13]), labels)
    assert r["gap_after_chi2"] == pytest.approx(9.7969) and r["gap_after_p"] == pytest.approx(0.0814, abs=5e-4)
    assert r["remaining_within_noise"] and r["remaining_rows"] == ["o4@c"]
    # every row 3 sds off: chi2 45, far beyond noise, every row left
    r = gap.remaining_gap(np.full(5, -3.0), labels)
    assert not r["remaining_within_noise"] and r["gap_after_p"] < 1e-7 and r["remaining_rows"] == labels
    # a failed run (nan) is left out of both the test and the rows
    r = gap.remaining_gap(np.array([np.nan, 2.5, 0.0, 0.0, 0.0]), labels)
    assert r["remaining_rows"] == ["o1@c"] and r["gap_after_chi2"] == pytest.approx(6.25)
    words = gap.remaining_words({**gap.remaining_gap(np.array([0.0, 0.0, 0.0, 0.0, 3.13]), labels),
                                 "held_out_rows_compared": 5, "held_out_gap": True})
    assert "within noise" in words and "chi2 9.8 on 5" in words and "p = 0.081" in words and "o4@c" in words
    assert "beyond noise" in gap.remaining_words({**gap.remaining_gap(np.full(5, 3.0), labels),
                                                  "held_out_rows_compared": 5, "held_out_gap": True})
    # no held-out gap before: nothing to say about what remains
    assert gap.remaining_words({**gap.remaining_gap(np.zeros(5), labels), "held_out_rows_compared": 5,
                                "held_out_gap": False}) == ""
    assert gap.remaining_words({}) == ""


def test_a_model_without_discrepancy_falls_short_of_a_70_percent_shrinkage_one_time_in_four():
    # the twin bar's own noise: before-gap 2 on 5 held-out rows, a candidate with no discrepancy left
    rng = np.random.default_rng(11)
    short = np.mean([gap.shrinkage(2.0, gap.gap(rng.standard_normal(5))) < 0.7 for _ in range(20000)])
    assert short == pytest.approx(0.236, abs=0.01)  # P(chi2(5) > 5 (1 + 0.6^2)) = 0.236


def test_bootstrap_interval_brackets_the_true_shrinkage():
    rng = np.random.default_rng(5)
    sur = _linear_world(rng, n=14)
    cal, held = sur.rows(np.arange(7)), sur.rows(np.arange(7, 14))
    y = sur.predict(np.zeros(2), "e", 3.0)
    s = np.full(14, 0.05)
    f0 = gap.fit(cal, y[:7], s[:7], prior_sd=100.0)
    f1 = gap.fit(cal, y[:7], s[:7], effect="e", m_bounds=(-5, 5), prior_sd=100.0)
    g0 = gap.gap(gap.standardised(y[7:], held.predict(f0.u), s[7:]))
    g1 = gap.gap(gap.standardised(y[7:], held.predict(f1.u, "e", f1.m), s[7:]))
    point = gap.shrinkage(g0, g1)
    assert point > 0.99  # noise-free data of the true model: the effect removes the whole gap
    lo, hi = gap.bootstrap_shrinkage(cal, held, y[:7], s[:7], y[7:], s[7:], "e", (-5, 5), n_boot=100,
                                     prior_sd=100.0, rng=np.random.default_rng(1))
    # unclipped, a draw whose after-gap falls below the noise shrinks by more than 1: the true 1 is inside
    assert lo > 0.7 and lo < 1.0 < hi


def test_bootstrap_judges_the_candidate_on_its_own_held_out_slopes():
    """The true model (with the effect) moves at the held-out rows with slopes J_true; the baseline's
    held-out surrogate has other slopes (J_b), and the data sit at u_true away from the anchor, so
    the slopes matter.  Judged on its own held-out slopes the candidate removes the whole gap in
    every draw; judged on the baseline's (the interval before each model had its own) it does not."""
    rng = np.random.default_rng(11)
    sur = _linear_world(rng, n=14)
    u_true = np.array([0.6, -0.5])
    y = sur.predict(u_true, "e", 3.0)
    s = np.full(14, 0.05)
    cal = sur.rows(np.arange(7))
    held_true = sur.rows(np.arange(7, 14))
    held_b = gap.Surrogate(held_true.y0, held_true.u0, held_true.J * np.array([1.8, 0.3]), held_true.effects)
    kw = dict(n_boot=100, prior_sd=100.0)
    lo, hi = gap.bootstrap_shrinkage(cal, held_b, y[:7], s[:7], y[7:], s[7:], "e", (-5, 5),
                                     rng=np.random.default_rng(1), sur_held_effect=held_true, **kw)
    assert lo > 0.9 and lo < 1.0 < hi
    lo_b, hi_b = gap.bootstrap_shrinkage(cal, held_b, y[:7], s[:7], y[7:], s[7:], "e", (-5, 5),
                                         rng=np.random.default_rng(1), **kw)
    assert hi_b < lo
