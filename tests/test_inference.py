"""Known-answer tests of barleydem.inference (no engines; each test well under a second or two)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from barleydem import inference as inf
from barleydem.calibration.study import detectable_effect, verification_stats
from barleydem.doe import design, surface
from barleydem.doe.design import rsm_design
from barleydem.scenario import Target

DOE = Path(__file__).parent / "data" / "doe"
TABLES = [("bbd3_5centres.csv", "angle", ["x2", "x3", "x5"], "quadratic"),
          ("pb12_6factors.csv", "angle", ["x1", "x2", "x3", "x4", "x5", "x6"], "linear"),
          ("pb12_5factors_3seeds.csv", "max_load", ["x7", "x8", "x9", "x10", "x11"], "linear"),
          ("montgomery_2x2_5centres.csv", "yield", ["time", "temp"], "interaction")]


def _pb_pvalues(Y, X):
    """Two-sided t-test p-values of X's columns 1.. for many response columns Y (n, m)."""
    beta, *_ = np.linalg.lstsq(X, Y, rcond=None)
    resid = Y - X @ beta
    df = X.shape[0] - X.shape[1]
    s2 = (resid ** 2).sum(axis=0) / df
    se = np.sqrt(np.outer(np.diag(np.linalg.inv(X.T @ X)), s2))
    return 2 * stats.t.sf(np.abs(beta / se), df)[1:]


# ------------------------------------------------------------------ power
def test_detectable_effect_at_80_percent_is_the_normal_rule_for_large_samples():
    n = 40000
    se = 2.0 / math.sqrt(n)
    e = inf.detectable_effect_at_power(1.0, n, n - 5, alpha=0.05, power=0.8)
    assert e / se == pytest.approx(stats.norm.ppf(0.975) + stats.norm.ppf(0.8), rel=1e-3)
    assert inf.effect_power(e, 1.0, n, n - 5, 0.05) == pytest.approx(0.8, abs=1e-9)


def test_detectable_effect_at_50_percent_is_about_the_old_threshold_and_80_needs_more():
    rng = np.random.default_rng(3)
    D = design.plackett_burman(6, 12)
    z = np.repeat(D, 2, axis=0)
    fit = surface.fit_coded(z, rng.normal(20, 1.0, 24), list("abcdef"), model="linear")
    res = fit.anova.loc["residual"]                 # the old rule, 2 t sqrt(MS / n)
    old = 2.0 * stats.t.ppf(0.975, res["df"]) * math.sqrt(res["ms"] / fit.n)
    half = inf.detectable_effect_from_fit(fit, 0.05, power=0.5)
    eighty = inf.detectable_effect_from_fit(fit, 0.05, power=0.8)
    assert half == pytest.approx(old, rel=0.03)
    assert 1.3 < eighty / old < 1.6                 # the issue: quick-rigid 1.68 -> 2.40 (x 1.43)
    assert detectable_effect(fit, 0.05) == pytest.approx(eighty, rel=1e-12)   # what the campaign uses


def test_replicates_for_power_is_the_smallest_count_and_matches_simulation():
    plan = inf.replicates_for_power(0.6, 1.0, 12, 4, alpha=0.05, power=0.8, method="none")
    assert plan.replicates == 8 and plan.power >= 0.8 and not plan.capped
    r = plan.replicates - 1
    assert inf.effect_power(0.6, 1.0, 12 * r, 12 * r - 5, 0.05) < 0.8
    # independent check: simulate the 12-run PB at 8 seeds with one real effect of 0.6
    D = design.plackett_burman(4, 12)
    X = sm.add_constant(np.repeat(D, 8, axis=0))
    rng = np.random.default_rng(11)
    Y = 20 + 0.3 * X[:, [1]] + rng.normal(0, 1.0, (X.shape[0], 4000))   # effect = 2 * coef
    hit = (_pb_pvalues(Y, X)[0] < 0.05).mean()
    assert hit == pytest.approx(plan.power, abs=0.025)


def test_power_of_a_large_effect_is_one_where_scipys_noncentral_t_gives_nan():
    from statsmodels.stats.power import TTestIndPower

    raw = TTestIndPower().power(4.0, nobs1=12, alpha=0.0125, df=19)          # NaN in scipy 1.17
    pw = inf.effect_power(1.2, 0.3, 24, 19, 0.0125)
    assert (math.isnan(raw) or raw == pytest.approx(pw, abs=1e-6)) and pw == pytest.approx(1.0, abs=1e-6)
    assert inf.effect_power(0.6, 1.0, 96, 91, 0.05) == pytest.approx(
        TTestIndPower().power(0.6, nobs1=48, alpha=0.05, df=91))              # the library where it works
    assert inf.replicates_for_power(1.2, 0.3, 12, 4).replicates == 2


def test_replicate_plan_holm_plans_at_alpha_over_m_and_reports_a_cap():
    plan = inf.replicates_for_power(0.6, 1.0, 12, 4, method="holm")
    assert plan.alpha_per_test == pytest.approx(0.0125) and plan.replicates > 8
    capped = inf.replicates_for_power(0.01, 1.0, 12, 4, max_replicates=5)
    assert capped.capped and capped.replicates == 5 and "NOT reached" in capped.rule
    assert inf.relevant_effect((19.6, 20.4)) == pytest.approx(0.4)
    with pytest.raises(ValueError):
        inf.relevant_effect((1.0, 1.0))


# ------------------------------------------------------------------ multiplicity
def test_holm_and_bh_known_adjustments():
    p = {"a": 0.01, "b": 0.02, "c": 0.04, "d": 0.5}
    h = inf.screening_decisions(p, 0.05, "holm")
    assert h.p_adjusted == pytest.approx({"a": 0.04, "b": 0.06, "c": 0.08, "d": 0.5})
    assert h.significant == ["a"] and "family-wise" in h.controlled and not h.post_selection
    bh = inf.screening_decisions(p, 0.05, "fdr_bh")
    assert bh.p_adjusted == pytest.approx({"a": 0.04, "b": 0.04, "c": 0.04 * 4 / 3, "d": 0.5})
    assert bh.significant == ["a", "b"] and "false discovery" in bh.controlled
    assert inf.screening_decisions(p, 0.05, "none").significant == ["a", "b", "c"]
    with pytest.raises(ValueError):
        inf.screening_decisions({"a": 1.5})


def test_holm_controls_the_family_wise_rate_on_pure_noise_pb(monkeypatch):
    # the issue: 6 null factors in a 12-run PB at 2 seeds -> P(at least one "significant") ~ 0.23
    import gc

    # statsmodels' Holm branch calls gc.collect() on every call (0.1-0.5 s with a large heap);
    # this simulation calls it thousands of times
    monkeypatch.setattr(gc, "collect", lambda *a: 0)
    X = sm.add_constant(np.repeat(design.plackett_burman(6, 12), 2, axis=0))
    Y = np.random.default_rng(5).normal(0, 1, (24, 3000))
    P = _pb_pvalues(Y, X)
    raw = (P < 0.05).any(axis=0).mean()
    holm = np.mean([bool(inf.screening_decisions(dict(zip("abcdef", P[:, j])), 0.05, "holm").significant)
                    for j in range(P.shape[1])])
    assert 0.19 < raw < 0.29
    assert holm <= 0.05 + 0.012


def test_reduced_model_p_values_are_flagged_post_selection():
    d = pd.read_csv(DOE / "bbd3_5centres.csv")
    full = surface.fit_surface(d, "angle", ["x2", "x3", "x5"])
    red = surface.reduce_model(full)
    assert not inf.selection_statement(full)["post_selection"]
    s = inf.selection_statement(red)
    assert s["post_selection"] and s["dropped"] == list(red.dropped) and "after selection" in s["statement"]


# ------------------------------------------------------------------ curvature
def test_curvature_test_reproduces_montgomery():
    d = pd.read_csv(DOE / "montgomery_2x2_5centres.csv")
    fit = surface.fit_surface(d, "yield", ["time", "temp"], model="interaction")
    c = inf.curvature_test(fit.coded, fit.y)
    yf, yc = d["yield"][:4].mean(), d["yield"][4:].mean()
    assert c.ss == pytest.approx(4 * 5 * (yf - yc) ** 2 / 9, rel=1e-9)
    assert c.ss == pytest.approx(0.0027, abs=5e-5) and c.ms_pure_error == pytest.approx(0.0430, abs=1e-9)
    assert c.df_pure_error == 4 and c.f == pytest.approx(c.ss / 0.043, rel=1e-9)
    assert c.p == pytest.approx(stats.f.sf(c.f, 1, 4)) and c.significant is False
    with pytest.raises(ValueError, match="two-level"):
        inf.curvature_test(rsm_design(3, 3)[0], np.zeros(15))


def test_centre_runs_detect_curvature_and_leave_effects_unchanged():
    D = inf.with_centre_runs(design.plackett_burman(4, 12), 4)
    assert D.shape == (16, 4) and np.all(D[12:] == 0)
    rng = np.random.default_rng(2)
    y = 10 + 2 * D[:, 0] - 3 * D[:, 0] ** 2 + rng.normal(0, 0.3, 16)      # strong curvature
    c = inf.curvature_test(D, y)
    assert c.significant and c.curvature == pytest.approx(-3, abs=0.5)
    pb_only = surface.two_level_effects(D[:12], y[:12], list("abcd"))
    assert surface.two_level_effects(D, y, list("abcd")) == pytest.approx(pb_only)
    flat = inf.curvature_test(D, 10 + 2 * D[:, 0] + rng.normal(0, 0.3, 16))
    assert not flat.significant


# ------------------------------------------------------------------ deterministic responses
def _deterministic_bbd():
    D, _ = rsm_design(3, 5)
    y = np.exp(0.8 * D[:, 0]) + np.sin(1.3 * D[:, 1]) + 0.3 * D[:, 2] ** 3 + 0.2 * D[:, 0] * D[:, 2]
    return D, y


def test_identical_replicates_are_detected_and_collapsed():
    D, y = _deterministic_bbd()
    s = inf.replicate_structure(D, y)
    assert s.deterministic and s.n_points == 13 and s.n_rows == 17
    assert set(s.untestable) == {"pure_error", "lack_of_fit"} and "by construction" in s.untestable["pure_error"]
    z, yc, _ = inf.collapse_replicates(D, y)
    assert z.shape == (13, 3) and len(np.unique(z, axis=0)) == 13
    # pseudo-replication inflates the residual df: 17 rows would give 7, the 13 distinct points 3;
    # surface.fit_coded collapses the copies itself (phase 2)
    assert inf.anova_statsmodels(D, y, list("abc"), surface.model_terms(list("abc"))).anova.loc["residual", "df"] == 7
    assert surface.fit_coded(D, y, list("abc")).anova.loc["residual", "df"] == 3
    assert surface.fit_coded(z, yc, list("abc")).anova.loc["residual", "df"] == 3
    seeded = y + np.random.default_rng(0).normal(0, 0.1, y.size)
    s2 = inf.replicate_structure(D, seeded)
    assert not s2.deterministic and s2.untestable == {}
    assert inf.collapse_replicates(D, seeded)[0].shape == (17, 3)
    none = inf.replicate_structure(D[:13], y[:13])
    assert not none.deterministic and "no design point is replicated" in none.untestable["pure_error"]


# ------------------------------------------------------------------ equal variance
def _two_sd_design(sd_lo, sd_hi, seed=4, reps=6):
    D = np.repeat(design.plackett_burman(3, 8), reps, axis=0)
    sd = np.where(D[:, 0] > 0, sd_hi, sd_lo)
    y = 5 + D[:, 0] + 0.5 * D[:, 1] + np.random.default_rng(seed).normal(0, 1, len(D)) * sd
    return D, y, sm.add_constant(D), ["Intercept", "a", "b", "c"]


def test_variance_check_keeps_ols_when_sds_agree():
    def check(seed):
        D, y, X, names = _two_sd_design(1.0, 1.0, seed=seed)
        return inf.variance_check(X, y, D, names)

    checks = [check(s) for s in range(200)]
    assert 0.015 < np.mean([c.equal_variance is False for c in checks]) < 0.09      # Levene's level ~ 0.05
    seed = next(s for s, c in enumerate(checks) if c.equal_variance)
    D, y, X, names = _two_sd_design(1.0, 1.0, seed=seed)
    v = inf.variance_check(X, y, D, names)
    assert v.equal_variance is True and v.errors == "ols"
    assert v.table["se"].to_numpy() == pytest.approx(sm.OLS(y, X).fit().bse)
    assert v.p == pytest.approx(stats.levene(*[y[np.all(D == r, axis=1)] for r in np.unique(D, axis=0)],
                                             center="median").pvalue)


def test_variance_check_uses_hc3_or_wls_when_sds_differ():
    D, y, X, names = _two_sd_design(0.1, 3.0)
    v = inf.variance_check(X, y, D, names)
    assert v.equal_variance is False and v.errors == "hc3"
    hc3 = sm.OLS(y, X).fit(cov_type="HC3")
    assert v.table["se"].to_numpy() == pytest.approx(hc3.bse)
    assert v.table["coef"].to_numpy() == pytest.approx(sm.OLS(y, X).fit().params)
    w = inf.variance_check(X, y, D, names, robust="wls")
    assert w.errors == "wls"
    g_var = np.array([y[np.all(D == D[i], axis=1)].var(ddof=1) for i in range(len(y))])
    assert w.table["coef"].to_numpy() == pytest.approx(sm.WLS(y, X, weights=1 / g_var).fit().params)
    Dd, yd = _deterministic_bbd()
    Dd, yd = np.repeat(Dd, 2, axis=0), np.repeat(yd, 2)          # every point twice, identical values
    det = inf.variance_check(surface.term_matrix(Dd, list("abc"), ["a", "b", "c"]), yd, Dd,
                             ["Intercept", "a", "b", "c"])
    assert det.equal_variance is None and "deterministic" in det.statement


# ------------------------------------------------------------------ ANOVA from statsmodels
@pytest.mark.parametrize("table,resp,factors,model", TABLES)
def test_statsmodels_anova_equals_fit_coded(table, resp, factors, model):
    full = surface.fit_surface(pd.read_csv(DOE / table), resp, factors, model=model)
    for fit in (full, surface.reduce_model(full)):
        a = inf.anova_statsmodels(fit.coded, fit.y, fit.factors, fit.terms)
        assert list(a.anova.index) == list(fit.anova.index)
        assert (a.anova["df"].to_numpy() == fit.anova["df"].to_numpy()).all()
        for col in ("ss", "ms", "f", "p"):
            np.testing.assert_allclose(a.anova[col].to_numpy(float), fit.anova[col].to_numpy(float),
                                       rtol=1e-9, atol=1e-11, equal_nan=True, err_msg=f"{table} {col}")
        for k in ("r2", "adj_r2", "pred_r2", "press", "std_dev", "mean", "cv_percent", "pure_error_sd"):
            assert getattr(a, k) == pytest.approx(getattr(fit, k), rel=1e-9, abs=1e-12, nan_ok=True), k


def test_statsmodels_anova_marks_lack_of_fit_untestable_for_identical_replicates():
    D, y = _deterministic_bbd()
    fit = surface.fit_coded(D, y, list("abc"))                   # fits the 13 distinct points
    a = inf.anova_statsmodels(D, y, fit.factors, fit.terms)      # on the 17 rows, copies counted
    assert math.isnan(a.anova.loc["lack_of_fit", "f"]) and "lack_of_fit" in fit.untestable
    assert "lack_of_fit" not in fit.anova.index
    a13 = inf.anova_statsmodels(fit.coded, fit.y, fit.factors, fit.terms)
    np.testing.assert_allclose(a13.anova["ss"].to_numpy(float), fit.anova["ss"].to_numpy(float), atol=1e-10)


# ------------------------------------------------------------------ verification
BAND = (19.6, 20.4)


def test_verification_of_a_perfect_answer_is_not_called_outside():
    rng = np.random.default_rng(9)
    tgt = Target(response="y", value=20.0, cv_percent=2.0, repeats=5)
    draws = [20 + rng.normal(0, 1.0, 4) for _ in range(600)]
    old_outside = np.mean([not verification_stats(v, tgt)["within_scatter"] for v in draws])
    new = [inf.verify_against_target(v, 20.0, BAND, cv_percent=2.0, repeats=5) for v in draws]
    assert 0.35 < old_outside < 0.5                               # the issue's 42 %
    assert np.mean([v.status == "not_equivalent" for v in new]) <= 0.05 + 0.02   # the consistency test's alpha
    assert np.mean([v.verdict == "inconclusive" for v in new]) > 0.9     # 4 seeds at sd 1 cannot decide +-0.4


def test_consistency_and_equivalence_keep_their_error_rates():
    """A perfect answer is called inconsistent at rate alpha; one whose true difference is the margin
    is called equivalent at most alpha (TOST's bound), whatever the seeds."""
    rng = np.random.default_rng(5)

    def verify(true_sim, sd, n):
        phys = 20 + rng.normal(0, 0.4, 5)                  # the physical mean is itself a sample
        return inf.verify_against_target(true_sim + rng.normal(0, sd, n), 20.0, 1.0, physical_values=phys)

    perfect = [verify(20.0, 1.0, 6) for _ in range(2000)]
    assert np.mean([not v.consistent for v in perfect]) == pytest.approx(0.05, abs=0.015)
    edge = [verify(21.0, 0.3, 30) for _ in range(2000)]
    assert np.mean([v.equivalent for v in edge]) <= 0.05 + 0.015


def test_seeds_for_equivalence_give_a_perfect_answer_its_power():
    """The issue's case: sd 1, target 20 +- 2 % on 5 repeats.  With the old margin (one physical sd,
    +-0.4) a perfect answer with 4 seeds is practically never equivalent; with the relevance margin
    (5 % = 1.0) the seeds the verification reports give it power 0.8."""
    rng = np.random.default_rng(11)
    old = [inf.verify_against_target(20 + rng.normal(0, 1.0, 4), 20.0, 0.4, cv_percent=2.0, repeats=5).equivalent
           for _ in range(1000)]
    assert np.mean(old) < 0.01
    n = inf.seeds_for_equivalence(1.0, 1.0, 0.4, 5)
    assert 8 <= n <= 30
    calls = [inf.verify_against_target(20 + rng.normal(0, 1.0, n), 20.0, 1.0, cv_percent=2.0, repeats=5)
             for _ in range(2000)]
    assert np.mean([v.equivalent for v in calls]) >= 0.77
    assert np.mean([v.power for v in calls]) == pytest.approx(0.8, abs=0.1)   # computed, not assumed
    # the target's own error alone forbids a margin of one of its sds: more physical repeats are needed
    assert inf.seeds_for_equivalence(1.0, 0.302, 0.302, 5) is None
    assert "physical repeats" in inf.verify_against_target(20 + rng.normal(0, 1, 5), 20.0, 0.302, cv_percent=1.51,
                                                           repeats=5).statement


def test_verification_decides_when_the_data_can():
    rng = np.random.default_rng(1)
    good = inf.verify_against_target(20 + rng.normal(0, 0.05, 40), 20.0, BAND, cv_percent=0.5, repeats=30)
    assert good.verdict == "equivalent" and good.interval[0] < good.difference < good.interval[1]
    bad = inf.verify_against_target(25 + rng.normal(0, 0.05, 10), 20.0, BAND, cv_percent=2.0, repeats=5)
    assert bad.verdict == "not equivalent" and bad.interval[0] > 0.4


def test_verification_interval_against_physical_repeats_is_welch():
    phys = np.array([2.41, 2.52, 2.63, 2.73, 2.81])
    sim = np.array([2.5, 2.6, 2.55, 2.58])
    v = inf.verify_against_target(sim, phys.mean(), (2.41, 2.81), physical_values=phys)
    v1, v2 = sim.var(ddof=1) / 4, phys.var(ddof=1) / 5
    dof = (v1 + v2) ** 2 / (v1 ** 2 / 3 + v2 ** 2 / 4)
    half = stats.t.ppf(0.95, dof) * math.sqrt(v1 + v2)
    d = sim.mean() - phys.mean()
    assert v.interval == pytest.approx((d - half, d + half), rel=1e-9)
    from statsmodels.stats.weightstats import ttost_ind

    m = inf.verify_against_target(sim, phys.mean(), 0.2, physical_values=phys)
    assert m.p_tost == pytest.approx(ttost_ind(sim, phys, -0.2, 0.2, usevar="unequal")[0], rel=1e-9)


def test_verification_interval_covers_with_both_errors():
    rng = np.random.default_rng(21)
    cover = 0
    for _ in range(1500):
        phys = 20 + rng.normal(0, 0.4, 5)                       # the physical mean is itself a sample
        t_obs, s_obs = phys.mean(), phys.std(ddof=1)
        v = inf.verify_against_target(20 + rng.normal(0, 0.5, 6), t_obs, (t_obs - 0.4, t_obs + 0.4),
                                      cv_percent=100 * s_obs / t_obs, repeats=5)
        cover += v.interval[0] <= 0.0 <= v.interval[1]
    assert cover / 1500 == pytest.approx(0.90, abs=0.025)


def test_verification_of_identical_values_gives_no_exact_verdict():
    """Identical values (a deterministic model at one parameter set) measure no scatter: without the
    roughness equivalence cannot be shown; with it, the roughness is the values' noise."""
    phys = (2.41, 2.52, 2.63, 2.73, 2.81)
    v = inf.verify_against_target([2.6, 2.6, 2.6], 2.62, 0.3, physical_values=phys)
    assert v.deterministic and not v.equivalent and "unknown" in v.statement
    r = inf.verify_against_target([2.6, 2.6, 2.6], 2.62, 0.3, physical_values=phys, noise_sd=0.058, noise_df=4,
                                  noise_from="roughness")
    assert r.sd == 0.058 and 0.0 < r.power < 1.0 and "roughness" in r.method
    wide = inf.verify_against_target([2.6, 2.6, 2.6], 2.62, 0.3, physical_values=phys, noise_sd=0.3, noise_df=4)
    assert wide.interval[1] - wide.interval[0] > r.interval[1] - r.interval[0]


# ------------------------------------------------------------------ answer uncertainty
def _line_fit(seed=0, n=20, sd=0.5):
    x = np.linspace(-1, 1, n)[:, None]
    y = 2 + 3 * x[:, 0] + np.random.default_rng(seed).normal(0, sd, n)
    return surface.fit_coded(x, y, ["a"], model="linear")


def test_response_interval_is_the_mean_confidence_interval():
    fit = _line_fit()
    X = sm.add_constant(fit.coded)
    b = np.linalg.lstsq(X, fit.y, rcond=None)[0]
    s2 = np.sum((fit.y - X @ b) ** 2) / 18
    x0 = np.array([1.0, 0.3])
    se = math.sqrt(s2 * x0 @ np.linalg.inv(X.T @ X) @ x0)
    lo, hi, pred, se_fit = inf.response_interval(fit, [0.3])
    assert se_fit == pytest.approx(se, rel=1e-9) and pred == pytest.approx(x0 @ b)
    assert (lo, hi) == pytest.approx((pred - stats.t.ppf(0.975, 18) * se, pred + stats.t.ppf(0.975, 18) * se))


def test_inverse_prediction_region_of_a_line_matches_the_hand_formula(tmp_path):
    fit = _line_fit()
    X = sm.add_constant(fit.coded)
    XtXi = np.linalg.inv(X.T @ X)
    s2 = fit.anova.loc["residual", "ms"]
    b = np.array([fit.coef_coded["Intercept"], fit.coef_coded["a"]])
    xs = np.linspace(-1, 1, 200001)
    G = np.column_stack([np.ones_like(xs), xs])
    se2 = s2 * np.einsum("ij,jk,ik->i", G, XtXi, G)
    v2 = 0.3 ** 2 / 4
    dof = (se2 + v2) ** 2 / (se2 ** 2 / 18 + v2 ** 2 / 3)
    inside = np.abs(G @ b - 2.5) <= stats.t.ppf(0.975, dof) * np.sqrt(se2 + v2)
    reg = inf.inverse_prediction_region(fit, 2.5, s_target=0.3, n_target=4, m=14)
    assert reg.range_coded[0] == pytest.approx([xs[inside].min(), xs[inside].max()], abs=2e-4)
    assert reg.fraction == pytest.approx(inside.mean(), abs=2e-3)
    png = inf.plot_region(reg, tmp_path / "r.png", chosen_natural=[0.1])
    assert png.stat().st_size > 1000


def test_inverse_prediction_region_covers_the_true_solution():
    rng = np.random.default_rng(8)
    hits = 0
    for i in range(300):
        fit = _line_fit(seed=int(rng.integers(1 << 30)), sd=0.5)
        reg = inf.inverse_prediction_region(fit, 2.6, m=9, seed=i)
        hits += reg.range_coded[0, 0] <= 0.2 <= reg.range_coded[0, 1]   # true solution: 2 + 3 x = 2.6
    assert hits / 300 == pytest.approx(0.95, abs=0.03)


def test_bootstrap_of_the_chosen_point_matches_the_delta_method():
    fit = _line_fit(seed=3, sd=0.5)
    b0, b1 = fit.coef_coded["Intercept"], fit.coef_coded["a"]
    x_star = (2.6 - b0) / b1
    assert inf.closest_solution(lambda Z: b0 + b1 * np.atleast_2d(Z)[:, 0], 2.6, [-1], [1])[0] == \
        pytest.approx(x_star, abs=1e-6)
    bs = inf.bootstrap_answer(fit, 2.6, n_boot=150, seed=1)
    cov = np.asarray(fit.result.cov_params())
    g = np.array([-1.0, -x_star]) / b1                          # d x* / d (b0, b1)
    assert bs.n_reached == 150
    assert bs.sd_natural[0] == pytest.approx(math.sqrt(g @ cov @ g), rel=0.15)
    assert bs.response_sd == pytest.approx(inf.response_interval(fit, [x_star])[3], rel=0.15)


def test_bootstrap_of_a_quadratic_answer_in_three_factors():
    D, _ = rsm_design(3, 3)
    D = np.repeat(D, 2, axis=0)
    a, b, c = 0.8 + 0.1 * D[:, 0], 0.7 + 0.1 * D[:, 1], 0.05 + 0.05 * D[:, 2]
    y = 10 + 10 * a + 6 * b - 3 * c - 4 * a * a + np.random.default_rng(1).normal(0, 0.3, len(a))
    fit = surface.fit_coded(D, y, list("abc"), low=[0.7, 0.6, 0.0], high=[0.9, 0.8, 0.1])
    bs = inf.bootstrap_answer(fit, 20.0, n_boot=25, seed=0)
    assert bs.n_reached == 25 and np.all(bs.sd_natural > 0) and np.all(bs.sd_natural < 0.05)
    assert abs(np.mean(bs.response_at_points) - 20.0) < 3 * bs.response_sd


# ------------------------------------------------------------------ the bounded path
# The PB fit of fake-plane at noise sd 1.0, noise set 1 (benchmarks/calibration_coverage.py):
# the current path stops at step 6 because c (the weak factor) would go below 0.
ISSUE_B0, ISSUE_COEFS = 13.446086674043446, [0.8095178717631462, 0.6190637985057112, -0.44409196424841335]


def test_bounded_path_holds_the_weak_factor_and_reaches_the_target():
    import fake_engine

    centre, half = 0.3, 0.1
    lo, hi = (0.0 - centre) / half, (2.0 - centre) / half          # fake params' allowed range [0, 2]
    old = design.steepest_path(ISSUE_COEFS, 1.0, 1, 10)
    assert centre + half * old[5, 2] < 0                           # the old path leaves the range at step 6
    bp = inf.bounded_steepest_path(ISSUE_COEFS, ISSUE_B0, 20.0, [lo] * 3, [hi] * 3, step=1.0, max_steps=10,
                                   factors="abc")
    nat = centre + half * bp.points
    assert np.all(nat >= -1e-12) and np.all(nat <= 2.0)
    assert bp.status == "reaches" and bp.held[5] == ["c"] and nat[5, 2] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(nat[:, 0]) == pytest.approx(0.1))         # a (the largest) still moves a full step
    truth = [fake_engine.true_response({**dict(zip("abc", p)), "d": 0.3, "c0": 10, "ca": 10, "cb": 6,
                                        "cc": -3, "cd": 0, "caa": -4, "cab": 0}) for p in nat]
    assert truth[4] < 20.0 <= truth[5]                               # the true surface passes 20 there


def test_bounded_path_claims_unreachable_only_when_every_factor_is_held():
    bp = inf.bounded_steepest_path([1.0, 0.5], 10.0, 20.0, [-2, -2], [2, 2], max_steps=10, factors="ab")
    assert bp.status == "unreachable" and bp.points[-1] == pytest.approx([2, 2]) and "cannot be reached" in bp.statement
    ok = inf.bounded_steepest_path([1.0, 0.5], 10.0, 12.5, [-2, -2], [2, 2], max_steps=10)
    assert ok.status == "reaches" and ok.pass_index == 1 and ok.predicted[1] == pytest.approx(12.5)
    far = inf.bounded_steepest_path([1.0, 0.5], 10.0, 20.0, [-50, -50], [50, 50], step=0.1, max_steps=3)
    assert far.status == "max_steps"
    down = inf.bounded_steepest_path([1.0, -2.0, 0.0], 10.0, 5.0, [-1, -1, -1], [1, 1, 1], max_steps=5)
    assert np.all(down.points[:, 2] == 0) and down.points[0] == pytest.approx([-0.5, 1.0, 0.0])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5, 5).filter(lambda v: abs(v) > 1e-3), min_size=1, max_size=5),
       st.floats(0.1, 3), st.floats(-30, 30))
def test_bounded_path_never_leaves_the_allowed_range(coefs, bound, target):
    k = len(coefs)
    bp = inf.bounded_steepest_path(coefs, 0.0, target, [-bound] * k, [bound] * k, step=0.7, max_steps=12)
    assert np.all(np.abs(bp.points) <= bound + 1e-12)
    if bp.status == "unreachable":
        sign = 1.0 if target >= 0 else -1.0
        assert np.all(np.abs(bp.points[-1]) == pytest.approx(bound))
        assert sign * (np.dot(coefs, bp.points[-1]) - target) < 0


def test_levene_is_not_fooled_by_pairs_of_seeds():
    """With 2 seeds per point both median-centred deviations of a point are equal, so Levene's test
    rejected equal variance in about 70 % of equal-variance Box-Behnken designs at 2 seeds (every
    fake-plane campaign's BBD then used HC3); pairs are left out of the test."""
    D, _ = rsm_design(3, 3)
    z = np.repeat(D, 2, axis=0)                    # 12 edge points x 2 seeds, the centre 3 x 2 = 6 rows
    X = surface.term_matrix(z, list("abc"), surface.model_terms(list("abc")))
    names = ["Intercept", *surface.model_terms(list("abc"))]
    rng = np.random.default_rng(21)
    rejected = 0
    for _ in range(100):
        chk = inf.variance_check(X, 5 + z[:, 0] + rng.normal(0, 1, len(z)), z, names)
        rejected += chk.equal_variance is False
    assert rejected == 0                           # one group of 6: untestable, ordinary errors
    assert chk.errors == "ols" and "3 or more seeds" in chk.statement
    z3 = np.repeat(D, 3, axis=0)
    X3 = surface.term_matrix(z3, list("abc"), surface.model_terms(list("abc")))
    rej3 = sum(inf.variance_check(X3, 5 + rng.normal(0, 1, len(z3)), z3, names).equal_variance is False
               for _ in range(100))
    assert rej3 <= 10
