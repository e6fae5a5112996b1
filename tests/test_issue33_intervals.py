"""The answer's intervals after selection and with shared packings, the roughness estimate, and the
outside_box claim decided with the fit's uncertainty (synthetic data with known truth)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from barleydem import inference
from barleydem.calibration import roughness
from barleydem.doe import surface
from barleydem.doe.design import rsm_design


def _packed_design(rng, sd_w=0.3, sd_b=0.6, packings=4):
    """A 2-factor face-centred design, every point run on each of ``packings`` shared packings."""
    D, _ = rsm_design(2, 1)
    z = np.vstack([D] * packings)
    groups = np.repeat(np.arange(packings), D.shape[0])
    mu = 20 + 1.5 * z[:, 0] + 1.0 * z[:, 1] - 0.5 * z[:, 0] ** 2
    y = mu + rng.normal(0, sd_b, packings)[groups] + rng.normal(0, sd_w, z.shape[0])
    return z, y, groups


def test_response_interval_with_shared_packings_covers():
    """A packing's offset is common to every point: the OLS interval ignores it and under-covers;
    the interval with the packing variance covers at its nominal level."""
    rng = np.random.default_rng(3)
    x0 = np.array([0.3, -0.2])
    truth = 20 + 1.5 * 0.3 + 1.0 * -0.2 - 0.5 * 0.09
    plain = packed = 0
    n = 300
    for _ in range(n):
        z, y, g = _packed_design(rng)
        fit = surface.fit_coded(z, y, ["a", "b"], model="quadratic")
        lo, hi, _, _ = inference.response_interval(fit, x0, 0.05)
        plain += lo <= truth <= hi
        lo, hi, _, _ = inference.response_interval(fit, x0, 0.05, groups=g)
        packed += lo <= truth <= hi
    assert plain / n < 0.85
    assert packed / n >= 0.93


def test_packing_components_recover_the_variances():
    rng = np.random.default_rng(4)
    est = [inference.packing_components(surface.fit_coded(z, y, ["a", "b"], model="quadratic"), g)[:2]
           for z, y, g in (_packed_design(rng, packings=12) for _ in range(60))]
    sb2, sw2 = np.mean(est, axis=0)
    assert sb2 == pytest.approx(0.36, rel=0.35) and sw2 == pytest.approx(0.09, rel=0.2)


def test_bootstrap_of_the_whole_selection_is_wider_than_with_fixed_terms():
    """Terms near the significance edge are in some draws and out of others: redoing the selection
    spreads the answer more than refitting the terms one selection kept."""
    rng = np.random.default_rng(8)
    D, _ = rsm_design(2, 3)
    z = np.vstack([D, D])
    y = 20 + 1.0 * z[:, 0] + 0.5 * z[:, 1] + 0.25 * z[:, 0] * z[:, 1] + 0.3 * z[:, 1] ** 2 + rng.normal(0, 0.4, len(z))
    full = surface.fit_coded(z, y, ["a", "b"], model="quadratic")
    red = surface.reduce_model(full, 0.05)
    select = inference.backward_select(full, 0.05)
    assert sorted(select(full.y)) == sorted(red.terms)           # the same rule as surface.reduce_model
    fixed = inference.bootstrap_answer(red, 20.2, n_boot=60, seed=1)
    whole = inference.bootstrap_answer(full, 20.2, n_boot=60, seed=1, select=select)
    assert whole.response_sd > fixed.response_sd


def test_roughness_estimate_ignores_the_smooth_trend():
    """Antithetic pairs: a steep linear trend across the neighbourhood adds nothing to the roughness."""
    rng = np.random.default_rng(2)
    Z = roughness.neighbours(np.zeros(3), 9, seed=0)
    assert len({tuple(z) for z in Z}) == 9 and np.allclose(Z[1] + Z[2], 0.0)
    sds = []
    for _ in range(400):
        y = 10 + 50 * Z[:, 0] - 30 * Z[:, 1] + rng.normal(0, 0.2, len(Z))
        sds.append(roughness.local_scatter(y)[0] ** 2)
        assert roughness.local_scatter(y)[1] == 4
    assert math.sqrt(np.mean(sds)) == pytest.approx(0.2, rel=0.1)
    smooth = 10 + 50 * Z[:, 0]
    assert roughness.local_scatter(smooth)[0] < 1e-9 < float(np.std(smooth))


def test_the_roughness_bound_covers_as_its_level_says():
    """The planning bound of the roughness (80 % upper confidence bound on the estimate's df) is above
    the true sd in 80 % of draws: the estimate is chi-square on its df.  Five parameter sets (the
    box-centre measurement, 2 pairs); the pair-against-point estimator it replaces reached 0.74."""
    from barleydem.calibration.plan import sd_upper_bound

    rng = np.random.default_rng(11)
    Z = roughness.neighbours(np.zeros(3), roughness.ROUGH_POINTS, seed=0)
    hits = []
    for _ in range(4000):
        y = 10 + 5 * Z[:, 0] + rng.normal(0, 0.4, len(Z))
        sd, df = roughness.local_scatter(y)
        hits.append(sd_upper_bound(sd, 0, df=df) >= 0.4)
    assert df == 2 and np.mean(hits) == pytest.approx(0.80, abs=0.02)


def test_outside_box_needs_the_target_outside_the_interval():
    """The path's first-order mean at the last allowed step misses the target, but its interval holds
    it: no outside_box stop (the path is walked); with the target far beyond it, the stop stays."""
    from types import SimpleNamespace

    from barleydem.box import Box
    from barleydem.calibration.path import Stop, check_path
    from barleydem.calibration.decide import Reach, steepest_path

    rng = np.random.default_rng(0)
    z = np.vstack([np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]] * 3, float), np.zeros((3, 2))])
    y = 10 + 1.0 * z[:, 0] + 0.8 * z[:, 1] + rng.normal(0, 1.0, len(z))
    fit = surface.fit_coded(z, y, ["a", "b"], model="linear")
    box = Box(("a", "b"), [0.0, 0.0], [1.0, 1.0])
    cal = SimpleNamespace(path_max_steps=2, path_step=1.0, alpha=0.05)
    b0 = fit.coef_coded["Intercept"]
    reach_at = steepest_path(fit, ["a", "b"], 1e3, 1.0, 3, box, [(-100.0, 100.0)] * 2).predicted[1]   # step 2
    for target, stops in ((reach_at + 0.8, False), (reach_at + 40.0, True)):
        tgt = SimpleNamespace(value=target, response="y")
        bpath = steepest_path(fit, ["a", "b"], target, 1.0, 3, box, [(-100.0, 100.0)] * 2)
        assert bpath.status == "max_steps" or bpath.pass_index >= 2
        record = SimpleNamespace(screening=SimpleNamespace(extra={}))
        reach = Reach(b0 - 2, b0 + 2, False, 5.0, {})
        notes = []
        if stops:
            with pytest.raises(Stop, match="path_max_steps"):
                check_path(record, reach, bpath, cal, tgt, notes.append, fit, ["a", "b"])
        else:
            check_path(record, reach, bpath, cal, tgt, notes.append, fit, ["a", "b"])
            assert "holds the target" in notes[-1] and record.screening.extra["path_bound"]["interval"][1] >= target


def _fake_face_fit(rng, sd=0.5):
    """The fake engine's true response over a box, a face-centred design with 3 seeds: the target's
    iso-surface crosses the face b = high (coded +1) at a = centre."""
    import fake_engine

    D, _ = rsm_design(2, 3)
    z = np.vstack([D] * 3)
    a, b = 0.7 + 0.2 * z[:, 0], 0.5 + 0.2 * z[:, 1]
    base = {"c": 0.3, "d": 0.3, "c0": 10.0, "ca": 10.0, "cb": 6.0, "cc": -3.0, "cd": 0.0, "caa": -4.0, "cab": 0.0}
    truth = np.array([fake_engine.true_response({**base, "a": ai, "b": bi}) for ai, bi in zip(a, b)])
    target = fake_engine.true_response({**base, "a": 0.7, "b": 0.7})           # met at coded (0, +1)
    fit = surface.fit_coded(z, truth + rng.normal(0, sd, z.size // 2), ["a", "b"], model="quadratic",
                            low=[0.5, 0.3], high=[0.9, 0.7])
    return fit, target


def test_inverse_region_ranges_reach_the_face_the_true_solution_lies_on():
    """Issue 33: the region's per-factor ranges were the extremes of its Sobol sample, which stop about
    1e-4 of the half-width short of a face the region reaches; the true solution nearest the answer
    often lies on that face, so the ranges missed it (0.85-0.94 coverage).  Pushed to the region's
    edge, the ranges hold a true solution on the face at the region's nominal level, and every end is
    attained by a point of the region."""
    from barleydem.inference.answer import _X, _half_width

    rng = np.random.default_rng(33)
    x_true = np.array([0.0, 1.0])
    n, covered, at_face = 200, 0, 0
    for i in range(n):
        fit, target = _fake_face_fit(rng)
        reg = inference.inverse_prediction_region(fit, target, alpha=0.05, m=10, seed=i)
        if not reg.coded.shape[0]:
            continue
        r = reg.range_coded
        covered += bool(np.all((r[:, 0] <= x_true) & (x_true <= r[:, 1])))
        at_face += r[1, 1] == 1.0
        if i < 5:   # every end is a member of the region: the end replaces its coordinate in a sampled point
            b, C = np.asarray(fit.result.params), np.asarray(fit.result.cov_params())
            for j in range(2):
                for side in range(2):
                    cand = reg.coded.copy()
                    cand[:, j] = r[j, side]
                    X = _X(fit, cand)
                    hw = _half_width(np.sqrt(np.einsum("ij,jk,ik->i", X, C, X)), fit.result.df_resid, 0.0, 1, 0.05)
                    assert np.any(np.abs(X @ b - target) <= hw)
    assert at_face >= 0.9 * n
    assert covered / n >= 0.93


def test_fast_term_derivatives_match_finite_differences():
    """The bootstrap's SLSQP gets analytic derivatives of the model's columns (inference.answer)."""
    from barleydem.inference.answer import _exponents, _fast_dX, _fast_X

    fit, _ = _fake_face_fit(np.random.default_rng(1))
    E = _exponents(fit)
    fx, dfx = _fast_X(E), _fast_dX(E)
    for z in (np.array([0.3, -0.7]), np.array([0.0, 1.0]), np.array([-1.0, 0.0])):
        h = 1e-6
        num = np.array([(fx(z + h * e) - fx(z - h * e))[0] / (2 * h) for e in np.eye(2)])
        assert np.allclose(dfx(z), num, atol=1e-6)
