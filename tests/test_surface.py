"""ANOVA and response-surface fits (barleydem.doe.surface) against independent computations.

The reference statistics here never call barleydem.doe.surface: they use the normal
equations with numpy, single-df Type III SS as ``b_j^2 / (X'X)^-1_jj`` (a
different formula from the module's drop-one-term-and-refit), explicit loops
for pure error, and a hand-derived textbook ANOVA.
"""
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from barleydem.doe import design, surface

DATA = Path(__file__).parent / "data" / "doe"


def code(df, cols):
    x = df[cols].to_numpy(float)
    lo, hi = x.min(axis=0), x.max(axis=0)
    return (x - (lo + hi) / 2) / ((hi - lo) / 2), lo, hi


def quad_columns(z):
    """Hand-built full quadratic matrix, Design-Expert order (3 factors)."""
    A, B, C = z.T
    return np.column_stack([np.ones(len(z)), A, B, C, A * B, A * C, B * C, A**2, B**2, C**2])


def reference_anova(X, y, groups):
    """Independent ANOVA: normal equations + explicit formulas."""
    n, p = X.shape
    XtX_inv = np.linalg.inv(X.T @ X)
    b = XtX_inv @ X.T @ y
    ss_res = float(y @ y - b @ X.T @ y)
    df_res = n - p
    ms_res = ss_res / df_res
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    term_ss = b[1:] ** 2 / np.diag(XtX_inv)[1:]
    f = term_ss / ms_res
    pv = stats.f.sf(f, 1, df_res)
    ss_model = ss_tot - ss_res
    f_model = ss_model / (p - 1) / ms_res
    # pure error: explicit loop over distinct settings
    by = {}
    for g, v in zip(groups, y):
        by.setdefault(g, []).append(v)
    ss_pe = sum(sum((v - np.mean(vs)) ** 2 for v in vs) for vs in by.values())
    df_pe = sum(len(vs) - 1 for vs in by.values())
    H = X @ XtX_inv @ X.T
    e = y - X @ b
    press = float(np.sum((e / (1 - np.diag(H))) ** 2))
    return dict(b=b, ss_res=ss_res, df_res=df_res, ms_res=ms_res, ss_tot=ss_tot,
                term_ss=term_ss, f=f, p=pv, ss_model=ss_model, f_model=f_model,
                p_model=stats.f.sf(f_model, p - 1, df_res), ss_pe=ss_pe, df_pe=df_pe,
                ss_lof=ss_res - ss_pe, df_lof=df_res - df_pe,
                r2=ss_model / ss_tot, adj=1 - ms_res / (ss_tot / (n - 1)),
                pred=1 - press / ss_tot, cv=100 * np.sqrt(ms_res) / y.mean())


def test_bbd17_full_quadratic_matches_independent_anova():
    df = pd.read_csv(DATA / "bbd3_5centres.csv")
    cols = ["x2", "x3", "x5"]
    z, lo, hi = code(df, cols)
    y = df["angle"].to_numpy(float)
    fit = surface.fit_surface(df, "angle", cols, model="quadratic")
    ref = reference_anova(quad_columns(z), y, [tuple(np.round(r, 6)) for r in z])
    a = fit.anova
    terms = ["x2", "x3", "x5", "x2*x3", "x2*x5", "x3*x5", "x2^2", "x3^2", "x5^2"]
    assert list(fit.terms) == terms
    np.testing.assert_allclose([fit.coef_coded["Intercept"]] + [fit.coef_coded[t] for t in terms],
                               ref["b"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.loc[terms, "ss"], ref["term_ss"], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(a.loc[terms, "f"], ref["f"], rtol=1e-8)
    np.testing.assert_allclose(a.loc[terms, "p"], ref["p"], rtol=1e-6, atol=1e-14)
    assert a.loc["model", "ss"] == pytest.approx(ref["ss_model"], rel=1e-10)
    assert a.loc["model", "df"] == 9
    assert a.loc["model", "f"] == pytest.approx(ref["f_model"], rel=1e-8)
    assert a.loc["model", "p"] == pytest.approx(ref["p_model"], rel=1e-6)
    assert a.loc["residual", "ss"] == pytest.approx(ref["ss_res"], rel=1e-9)
    assert a.loc["residual", "df"] == 7
    # 5 centre points -> 4 df pure error, lack of fit 3 df
    assert a.loc["pure_error", "df"] == 4 and ref["df_pe"] == 4
    assert a.loc["pure_error", "ss"] == pytest.approx(ref["ss_pe"], rel=1e-9)
    centres = y[np.all(np.abs(z) < 1e-9, axis=1)]
    assert a.loc["pure_error", "ss"] == pytest.approx(np.var(centres) * 5, rel=1e-9)
    assert a.loc["lack_of_fit", "df"] == 3
    assert a.loc["lack_of_fit", "ss"] == pytest.approx(ref["ss_lof"], rel=1e-8)
    f_lof = (ref["ss_lof"] / 3) / (ref["ss_pe"] / 4)
    assert a.loc["lack_of_fit", "f"] == pytest.approx(f_lof, rel=1e-8)
    assert a.loc["lack_of_fit", "p"] == pytest.approx(stats.f.sf(f_lof, 3, 4), rel=1e-6)
    assert a.loc["total", "ss"] == pytest.approx(ref["ss_tot"], rel=1e-12)
    assert a.loc["total", "df"] == 16
    assert fit.r2 == pytest.approx(ref["r2"], rel=1e-10)
    assert fit.adj_r2 == pytest.approx(ref["adj"], rel=1e-10)
    assert fit.pred_r2 == pytest.approx(ref["pred"], rel=1e-8)
    assert fit.cv_percent == pytest.approx(ref["cv"], rel=1e-10)
    assert fit.effects is None  # a BBD is not a two-level design
    # the squares are not orthogonal in a BBD: Type III SS differ from sequential SS
    X = quad_columns(z)
    ssr = lambda m: np.linalg.lstsq(X[:, :m], y, rcond=None)[1][0]  # noqa: E731
    seq_a2 = ssr(7) - ssr(8)  # x2^2 entered after mains and interactions only
    assert not np.isclose(seq_a2, a.loc["x2^2", "ss"], rtol=1e-3)
    assert ssr(9) - ref["ss_res"] == pytest.approx(a.loc["x5^2", "ss"], rel=1e-8)  # last = Type III
    # the known truth is recovered within the noise
    assert fit.coef_coded["x2"] == pytest.approx(1.2, abs=0.15)
    assert fit.coef_coded["x2^2"] == pytest.approx(-0.6, abs=0.25)


def test_natural_coefficients_reproduce_the_coded_predictions():
    df = pd.read_csv(DATA / "bbd3_5centres.csv")
    cols = ["x2", "x3", "x5"]
    fit = surface.fit_surface(df, "angle", cols)
    c = fit.coef_natural
    x2, x3, x5 = (df[k].to_numpy(float) for k in cols)
    nat_pred = (c["Intercept"] + c["x2"] * x2 + c["x3"] * x3 + c["x5"] * x5
                + c["x2*x3"] * x2 * x3 + c["x2*x5"] * x2 * x5 + c["x3*x5"] * x3 * x5
                + c["x2^2"] * x2**2 + c["x3^2"] * x3**2 + c["x5^2"] * x5**2)
    np.testing.assert_allclose(nat_pred, fit.result.fittedvalues, rtol=1e-10)
    np.testing.assert_allclose(fit.predict_natural(df[cols].to_numpy()), nat_pred, rtol=1e-10)


def test_montgomery_textbook_example_hand_anova():
    """2^2 + 5 centre points (Montgomery, chemical-process yield).

    By hand: contrasts A = 40.9 + 41.5 - 39.3 - 40.0 = 3.1 -> SS_A = 3.1^2/4 = 2.4025;
    B = 40.0 + 41.5 - 39.3 - 40.9 = 1.3 -> SS_B = 0.4225; AB = -0.1 -> 0.0025.
    Centre mean 40.46, pure error SS = 0.0256+0.0016+0.0576+0.0676+0.0196 = 0.1720 (4 df).
    Curvature SS = nF nC (40.425 - 40.46)^2 / 9 = 0.0027222.
    Linear model residual = AB + curvature + pure error = 0.1772222 (6 df);
    lack of fit = 0.0052222 (2 df); total = 3.0022222 (8 df).
    Effects: A 1.55, B 0.65.  Natural: b_time = 0.775/5, b_temp = 0.325/5,
    intercept = 364/9 - 0.155*35 - 0.065*155.
    """
    df = pd.read_csv(DATA / "montgomery_2x2_5centres.csv")
    fit = surface.fit_surface(df, "yield", ["time", "temp"], model="linear")
    a = fit.anova
    assert a.loc["time", "ss"] == pytest.approx(2.4025, abs=1e-10)
    assert a.loc["temp", "ss"] == pytest.approx(0.4225, abs=1e-10)
    assert a.loc["model", "ss"] == pytest.approx(2.8250, abs=1e-10)
    assert a.loc["pure_error", "ss"] == pytest.approx(0.1720, abs=1e-10)
    assert a.loc["pure_error", "df"] == 4
    assert a.loc["residual", "ss"] == pytest.approx(0.0025 + 0.00272222222 + 0.172, abs=1e-9)
    assert a.loc["residual", "df"] == 6
    assert a.loc["lack_of_fit", "ss"] == pytest.approx(0.0025 + 0.00272222222, abs=1e-9)
    assert a.loc["lack_of_fit", "df"] == 2
    f_lof = (0.00522222222 / 2) / (0.172 / 4)
    assert a.loc["lack_of_fit", "f"] == pytest.approx(f_lof, rel=1e-7)
    assert a.loc["total", "ss"] == pytest.approx(3.00222222222, abs=1e-9)
    assert fit.effects == pytest.approx({"time": 1.55, "temp": 0.65}, abs=1e-10)
    assert fit.coef_coded == pytest.approx({"Intercept": 364 / 9, "time": 0.775, "temp": 0.325})
    assert fit.coef_natural == pytest.approx(
        {"Intercept": 364 / 9 - 0.155 * 35 - 0.065 * 155, "time": 0.155, "temp": 0.065})
    # with the interaction the AB SS is the hand value too
    fit2 = surface.fit_surface(df, "yield", ["time", "temp"], model="interaction")
    assert fit2.anova.loc["time*temp", "ss"] == pytest.approx(0.0025, abs=1e-10)
    assert fit2.anova.loc["lack_of_fit", "ss"] == pytest.approx(0.00272222222, abs=1e-9)


def test_pb12_effects_and_ss_from_contrasts():
    df = pd.read_csv(DATA / "pb12_6factors.csv")
    cols = [f"x{i}" for i in range(1, 7)]
    z, _, _ = code(df, cols)
    y = df["angle"].to_numpy(float)
    fit = surface.fit_surface(df, "angle", cols, model="linear")
    contrast = z.T @ y  # sum of y at +1 minus sum at -1
    np.testing.assert_allclose([fit.effects[c] for c in cols], contrast / 6, rtol=1e-10)
    np.testing.assert_allclose(fit.anova.loc[cols, "ss"], contrast**2 / 12, rtol=1e-9)
    np.testing.assert_allclose([fit.coef_coded[c] for c in cols], contrast / 12, rtol=1e-10)
    ss_res = np.sum((y - y.mean()) ** 2) - np.sum(contrast**2 / 12)
    assert fit.anova.loc["residual", "ss"] == pytest.approx(ss_res, rel=1e-9)
    assert fit.anova.loc["residual", "df"] == 5
    assert "pure_error" not in fit.anova.index and "lack_of_fit" not in fit.anova.index
    # the three active factors of the truth are the significant ones
    sig = {c for c in cols if fit.anova.loc[c, "p"] < 0.05}
    assert sig == {"x2", "x3", "x5"}


def test_seed_replicates_give_pure_error_from_the_seeds():
    df = pd.read_csv(DATA / "pb12_5factors_3seeds.csv")
    cols = ["x7", "x8", "x9", "x10", "x11"]
    fit = surface.fit_surface(df, "max_load", cols, model="linear")
    # pure error by hand: within-run scatter of the 3 seeds at each of 12 points
    within = df.groupby("run")["max_load"].apply(lambda s: ((s - s.mean()) ** 2).sum()).sum()
    assert fit.anova.loc["pure_error", "ss"] == pytest.approx(within, rel=1e-9)
    assert fit.anova.loc["pure_error", "df"] == 24
    assert fit.anova.loc["lack_of_fit", "df"] == 36 - 6 - 24
    table, pooled = surface.seed_scatter(df, "max_load", cols)
    assert len(table) == 12 and (table["n"] == 3).all()
    assert pooled == pytest.approx(fit.pure_error_sd, rel=1e-9)
    assert pooled == pytest.approx(0.1, rel=0.4)  # truth sd 0.1
    # coefficients equal those of the per-point means (equal replication)
    means = df.groupby("run")[cols + ["max_load"]].mean()
    fit_m = surface.fit_surface(means, "max_load", cols, model="linear")
    for c in cols:
        assert fit.coef_coded[c] == pytest.approx(fit_m.coef_coded[c], rel=1e-9)
    # replicates_to_long builds the same long table
    pts = df[df.seed == 0][cols].reset_index(drop=True)
    reps = df.pivot(index="run", columns="seed", values="max_load").to_numpy()
    long = surface.replicates_to_long(pts, reps, response="max_load")
    assert len(long) == 36
    fit_l = surface.fit_surface(long, "max_load", cols, model="linear")
    assert fit_l.anova.loc["pure_error", "ss"] == pytest.approx(within, rel=1e-9)


def test_identical_replicates_leave_lack_of_fit_untested():
    """A deterministic model run 5 times at the centre: the 5 identical rows are one observation.

    Counting the copies gave pure error 0 (F infinite, p = 0 for any misfit: the quick-flexible
    campaign reported "significant lack of fit, p = 0") and 4 residual df of copies (issue 9,
    defect 1).  The fit uses the 13 distinct points and says what it cannot test."""
    D = design.box_behnken(3, centers=5)
    z = D
    y = 1.0 + z[:, 0] - 0.5 * z[:, 1] + 0.3 * z[:, 0] * z[:, 1] + 0.5 * z[:, 0] ** 2 * z[:, 1]  # cubic misfit
    fit = surface.fit_coded(z, y, ["a", "b", "c"], model="quadratic")
    assert fit.n == 13 and fit.anova.loc["residual", "df"] == 3
    assert "lack_of_fit" not in fit.anova.index and math.isnan(fit.pure_error_sd)
    assert set(fit.untestable) >= {"pure_error", "lack_of_fit"} and "seeded randomness" in fit.untestable["pure_error"]
    assert fit.anova.loc["residual", "ss"] > 0.1           # the misfit is all residual now
    # with scatter in the centre points the rows are observations and the test is made again
    y2 = y.copy()
    y2[-5:] += np.array([0.01, -0.02, 0.015, 0.0, -0.005])
    fit2 = surface.fit_coded(z, y2, ["a", "b", "c"], model="quadratic")
    assert fit2.n == 17 and not fit2.untestable
    assert np.isfinite(fit2.anova.loc["lack_of_fit", "f"]) and fit2.anova.loc["lack_of_fit", "p"] < 0.05


def test_reduced_model_keeps_hierarchy_and_is_refitted():
    rng = np.random.default_rng(7)
    z = design.box_behnken(3, 5)
    A, B, C = z.T
    y = 10 + 3 * A * B + 2 * C**2 + rng.normal(0, 0.05, len(z))  # no main effect of A or B
    fit = surface.fit_coded(z, y, ["A", "B", "C"], model="quadratic")
    red = surface.reduce_model(fit, alpha=0.05)
    assert red.reduced
    assert "A*B" in red.terms and "C^2" in red.terms
    # hierarchy: A, B (parents of A*B) and C (parent of C^2) are kept although not significant
    assert {"A", "B", "C"} <= set(red.terms)
    assert fit.anova.loc["A", "p"] > 0.05 and fit.anova.loc["B", "p"] > 0.05
    assert set(red.dropped) == {"A*C", "B*C", "A^2", "B^2"}
    # refitted: coefficients are the least-squares fit of the kept columns
    cols = {"A": A, "B": B, "C": C, "A*B": A * B, "C^2": C**2}
    X = np.column_stack([np.ones(len(z))] + [cols[t] for t in red.terms])
    b = np.linalg.lstsq(X, y, rcond=None)[0]
    np.testing.assert_allclose([red.coef_coded["Intercept"]] + [red.coef_coded[t] for t in red.terms],
                               b, rtol=1e-9)
    # ...which differs from deleting terms without refitting (squares are correlated)
    assert red.coef_coded["Intercept"] != pytest.approx(fit.coef_coded["Intercept"], abs=1e-6)
    assert red.anova.loc["residual", "df"] == 17 - 1 - len(red.terms)


def test_errors_and_odd_names():
    z = design.box_behnken(3, 0)
    y = np.arange(12.0)
    with pytest.raises(ValueError, match="needs at least 11 runs"):
        surface.fit_coded(z[:10], y[:10], ["a", "b", "c"], model="quadratic")
    pb = design.plackett_burman(3, 4)
    with pytest.raises(ValueError, match="aliased"):
        surface.fit_coded(np.vstack([pb, pb, pb]), np.arange(12.0), ["a", "b", "c"], model="quadratic")
    # arbitrary column names work (no formula parsing)
    df = pd.DataFrame(design.box_behnken(3, 3), columns=["mu ss", "e-rest", "x(5)"])
    df["y"] = 1 + df["mu ss"] - 2 * df["e-rest"] ** 2 + 0.01 * np.sin(np.arange(len(df)))
    fit = surface.fit_surface(df, "y", ["mu ss", "e-rest", "x(5)"])
    assert fit.coef_coded["e-rest^2"] == pytest.approx(-2, abs=0.05)
    assert "mu ss*e-rest" in fit.anova.index


def test_fit_to_dict_and_format():
    df = pd.read_csv(DATA / "montgomery_2x2_5centres.csv")
    fit = surface.fit_surface(df, "yield", ["time", "temp"], model="linear")
    d = fit.to_dict()
    assert list(d) == ["response", "n", "model", "anova", "fit", "effects", "coefficients"]
    assert list(d["anova"]) == ["model", "time", "temp", "residual", "lack_of_fit",
                                "pure_error", "total"]
    assert set(d["anova"]["total"]) == {"ss", "df"}
    assert set(d["anova"]["time"]) == {"ss", "df", "ms", "f", "p"}
    text = fit.table()
    assert "lack_of_fit" in text and "2.4025" in text
