"""The correction step of the diagnosis (secant slopes) and failed calibration runs, on analytic stand-ins.

The stand-in here differs from tests/test_diagnose_logic.py's in one way that matters: the bow's
effect grows with the stem's stiffness (``(x7 / x7_0)^3``), so its fingerprint measured by the
probes at the scenario's parameters is 1.7x too small at the twin's (x7 1.2x).  Re-anchoring the
surrogate with the probes' slopes (a chord method) then creeps toward the optimum and stalls
short of it; Broyden's secant update learns the slope from the verification runs.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import test_diagnose_logic as base

from barleydem import scenario
from barleydem.diagnosis import flexible as diagnose, resolution as diagnose_resolution, gap
from barleydem.diagnosis.flexible import Diagnosis
from barleydem.diagnosis.options import DEFAULTS
from barleydem.diagnosis.physical import read as read_physical


def stiff_bow_model(p) -> dict[str, float]:
    s = p.span_mm / 30.0
    bow = p.initial_bow_mm
    kr = (p.normal_stiffness_N_m3 / 2.5e12) ** 3
    k = 600.0 * (p.normal_stiffness_N_m3 / 2.5e12) / s ** 3
    peak = 3.8 * (p.normal_strength_Pa / 1e8) / s * (1 + 0.02 * bow * kr * s + 0.006 * bow ** 2)
    disp = 0.9e3 * peak / k * (1 - 0.04 * bow * kr * s ** 2)
    return {"stiffness_N_per_m": k, "slope_20_60_N_per_m": 1.05 * k, "peak_load_N": peak,
            "disp_at_peak_mm": disp, "load_drop_fraction": 1.0, "energy_to_peak_mJ": 0.5 * peak * disp,
            "bonds_broken": 6.0}


class StiffBowPool(base.FakePool):
    def _one(self, sc, purpose):
        out = super()._one(sc, purpose)
        out["observables"] = stiff_bow_model(sc.params)
        return out


@pytest.fixture(scope="module")
def sc():
    return scenario.load("diagnose-flexible")


def bow_twin(sc, tmp_path, monkeypatch, **opts):
    # the corrections' mechanics, measured with the replicates' variances taken as known (their sigma
    # scale is what the step counts below were set on)
    monkeypatch.setattr(base, "model", stiff_bow_model)
    tmp_path.mkdir(parents=True, exist_ok=True)
    data = read_physical(base.twin_csv(tmp_path / "twin.csv", sc, {"initial_bow_mm": -2.5}, cv=0.01))
    g = Diagnosis(sc, data, StiffBowPool(tmp_path / "store", jobs=1), candidates=["initial_bow"], n_boot=20,
                  opts=replace(DEFAULTS, **{"noise": "known", **opts})).run()
    return g["candidates"][0]


def test_secant_corrections_converge_where_the_probes_slope_stalls(sc, tmp_path, monkeypatch):
    c = bow_twin(sc, tmp_path / "new", monkeypatch)
    steps = [h["max_miss_sigma"] for h in c["verification"]]
    assert steps[-1] <= DEFAULTS.miss_tol, steps
    assert c["fitted_value"] == pytest.approx(-2.5, rel=0.08)
    assert c["shrinkage"] > 0.9
    # the old step on the same data: still several sigma off after the same number of corrections
    old = bow_twin(sc, tmp_path / "old", monkeypatch, secant=False)
    old_steps = [h["max_miss_sigma"] for h in old["verification"]]
    assert len(old_steps) == DEFAULTS.max_corrections + 1 and old_steps[-1] > 3.0, old_steps
    assert abs(old["fitted_value"] + 2.5) > 2 * abs(c["fitted_value"] + 2.5)


def test_secant_update_meets_the_secant_condition_and_keeps_other_directions():
    rng = np.random.default_rng(4)
    J = rng.normal(size=(5, 2))
    em = gap.EffectModel(rng.normal(size=5), rng.normal(size=5), 0.0)
    sur = gap.Surrogate(rng.normal(size=5), np.zeros(2), J, {"e": em})
    u1, m1, u2, m2 = np.array([0.1, -0.2]), 0.5, np.array([0.3, 0.1]), -1.0
    f1, f2 = sur.predict(u1, "e", m1) + 0.3, sur.predict(u2, "e", m2) - 0.7  # the real runs
    new = sur.secant_updated(u1, f1, u2, f2, "e", m1, m2, u_scale=0.2, m_scale=2.0)
    assert np.allclose(new.predict(u2, "e", m2) - new.predict(u1, "e", m1), f2 - f1)
    # a step D-orthogonal to the secant step (D = diag(1/0.2^2, 1/0.2^2, 1/2^2)) sees the old slopes
    d_dx = np.array([0.2, 0.3, -1.5]) / np.array([0.2 ** 2, 0.2 ** 2, 2.0 ** 2])
    v = np.array([d_dx[1], -d_dx[0], 0.0])
    assert v @ d_dx == pytest.approx(0.0)
    du, dm = v[:2], v[2]
    old_step = sur.predict(u1 + du, "e", m1 + dm) - sur.predict(u1, "e", m1)
    new_step = new.predict(u1 + du, "e", m1 + dm) - new.predict(u1, "e", m1)
    assert np.allclose(old_step, new_step)
    # a binary effect's switch is not a slope: only the parameters' slopes change
    sb = gap.Surrogate(sur.y0, sur.u0, J, {"b": gap.EffectModel(em.a, np.zeros(5), 0.0, True)})
    nb = sb.secant_updated(u1, f1, u2, f2, "b", 1.0, 1.0, u_scale=0.2)
    assert np.allclose(nb.effects["b"].a, em.a)
    assert np.allclose(nb.predict(u2, "b", 1.0) - nb.predict(u1, "b", 1.0), f2 - f1)


def test_a_failed_calibration_run_is_data_not_a_crash(sc, tmp_path):
    # calibrated on 30 and 22 mm, the baseline fitted to the solid twin's 1.7x loads cannot run at
    # 22 mm (FailingPool: hollow runs above 7.5 N fail); this stopped the diagnosis before
    data = read_physical(base.twin_csv(tmp_path / "twin.csv", sc, {"section": "solid"}))
    g = Diagnosis(sc, data, base.FailingPool(tmp_path / "store", jobs=2), n_boot=20,
                  calibrate_at=[{"span_mm": 30.0}, {"span_mm": 22.0}]).run()
    hist = g["baseline"]["verification"]
    assert any(h.get("failed") for h in hist)
    assert any(f["purpose"] == "verify baseline" for f in g["failed_runs"])
    assert any("verify baseline" in n and "failed" in n for n in g["notes"])
    # the baseline ends at parameters that ran: every calibration row has a real value
    cal = [o for o in g["observables"] if o["calibration"]]
    assert cal and all(not o["model_failed"] for o in cal)
    assert all(np.isfinite(o["sim_mean"]) for o in cal)
    # the failed point's half-way step ran and is the baseline (the stand-in's surrogate is exact there)
    assert hist[-1]["max_miss_sigma"] < 1e-6
    assert hist[0]["u"] != hist[-1]["u"]
    # a baseline held below the loads it cannot run: the calibration gap is flagged, not hidden
    assert any(w.endswith("@span_mm=22") and w.startswith("peak_load_N") for w in g["where"])
    assert "solid_core" in g["not_identifiable"]  # absorbed in this stand-in
    # an interval whose bootstrap would refit the baseline where the model does not run is not given
    assert any(c["shrinkage"] is not None for c in g["candidates"])
    for c in g["candidates"]:
        if c["shrinkage"] is not None:
            assert c["shrinkage_interval"] is None and "failed" in c["shrinkage_interval_note"]


def test_best_verified_is_the_least_chi_square_run():
    y, s = np.array([1.0, 2.0]), np.array([0.1, 0.2])
    reals = [[1.3, 2.0], [1.05, 2.1], [0.5, 4.0]]       # chi2 9, 0.5, 125
    assert diagnose_resolution.best_verified(reals, y, s) == 1


def sabotage_secant(monkeypatch):
    """Secant updates whose slopes come out 5x too small, so the next correction overshoots."""
    real_update = gap.Surrogate.secant_updated

    def too_flat(self, *a, **k):
        new = real_update(self, *a, **k)
        return gap.Surrogate(new.y0, new.u0, 0.2 * new.J, new.effects)

    monkeypatch.setattr(gap.Surrogate, "secant_updated", too_flat)


def test_a_correction_that_overshoots_does_not_become_the_result(sc, tmp_path, monkeypatch):
    # sabotaged secant update: slopes 5x too small after every correction, so the next step
    # overshoots; the result must be the verified run nearest the data, not the last one
    sabotage_secant(monkeypatch)
    # without the slopes measured anew (they would rescue it), and three corrections (a fourth
    # secant step happens to land)
    c = bow_twin(sc, tmp_path, monkeypatch, relinearise=False, max_corrections=3)
    hist = c["verification"]
    verified = [h for h in hist if h.get("max_miss_sigma") is not None]
    assert len(verified) == 3 + 1
    chosen = [h for h in hist if "chosen" in h]
    assert chosen, hist
    k = chosen[-1]["chosen"]
    assert k < len(verified) - 1 and chosen[-1]["u"] == verified[k]["u"]


def test_slopes_measured_anew_rescue_corrections_whose_secant_slopes_are_wrong(sc, tmp_path, monkeypatch):
    # the same sabotaged secant update (slopes 5x too small): without new slopes the corrections
    # overshoot and run out several sigma off; with the slopes measured at the best verified run
    # and a trust-region step the bow converges to the twin's magnitude
    sabotage_secant(monkeypatch)
    old = bow_twin(sc, tmp_path / "old", monkeypatch, relinearise=False)
    old_best = min(h["max_miss_sigma"] for h in old["verification"] if h.get("max_miss_sigma") is not None)
    assert old_best > DEFAULTS.miss_tol
    c = bow_twin(sc, tmp_path / "new", monkeypatch, relinearise=True)
    hist = [h for h in c["verification"] if h.get("max_miss_sigma") is not None]
    assert hist[-1]["max_miss_sigma"] <= DEFAULTS.miss_tol, hist
    assert any(h.get("next") == "slopes measured here" for h in hist)
    assert all(h["trust_radius"] <= 1.0 for h in hist if "trust_radius" in h)
    # no correction verifies a point twice (a halved radius the rejected step did not fill would)
    pts = [tuple(np.round(h["u"], 12)) + (round(h["m"], 12),) for h in hist]
    assert len(set(pts)) == len(pts), hist
    assert c["fitted_value"] == pytest.approx(-2.5, rel=0.08)


def test_trust_radius_halves_after_a_miss_and_doubles_after_a_gain_at_its_edge():
    r = diagnose.next_trust_radius
    assert r(1.0, 0.4, improved=False) == pytest.approx(0.2)  # halved from the shorter step
    assert r(0.3, 0.8, improved=False) == pytest.approx(0.15)  # halved from the radius
    assert r(0.2, 0.2, improved=True) == pytest.approx(0.4)  # a gain at the edge: doubled
    assert r(0.6, 0.6, improved=True) == pytest.approx(1.0)  # never beyond one Jacobian step
    assert r(0.2, 0.1, improved=True) == pytest.approx(0.2)  # a gain inside: unchanged
    assert r(0.2, 0.2, improved=True, expand=False) == pytest.approx(0.2)  # the old rule: never grows


def test_the_trust_region_grows_again_after_a_gain_at_its_edge(sc, tmp_path, monkeypatch):
    # the sabotaged secant: the first correction overshoots (172 sigma), the radius halves to 0.5,
    # the next step gains at that edge; with tr_expand the region is one step again, without it
    # it stays at half for every later correction (the bow twin on fresh noise crawled so)
    sabotage_secant(monkeypatch)
    radii = {}
    for expand in (False, True):
        c = bow_twin(sc, tmp_path / str(expand), monkeypatch, tr_expand=expand)
        radii[expand] = [h["trust_radius"] for h in c["verification"] if "trust_radius" in h]
        assert c["fitted_value"] == pytest.approx(-2.5, rel=0.08)
    assert radii[False] == [0.5, 0.5, 0.5] and radii[True] == [0.5, 1.0, 1.0], radii
