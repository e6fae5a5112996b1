"""The load-displacement reducer on synthetic curves with known peak, slope, drop and energy."""
from __future__ import annotations

import math

import numpy as np
import pytest

from barleydem.responses import bend as R


def synthetic(k=300.0, peak=2.6, drop_to=0.2, noise=0.0, seed=0, seat_mm=0.2, dx_mm=0.01):
    """Seating (zero load), linear rise of slope k (N/m) to ``peak``, brittle drop, residual plateau."""
    d_pk = seat_mm + peak / k * 1e3
    x = np.arange(0.0, d_pk + 2.0, dx_mm)
    y = np.where(x < seat_mm, 0.0, k * (x - seat_mm) * 1e-3)
    after = x > d_pk
    y[after] = drop_to * peak
    y = np.minimum(y, peak)
    y = y + np.random.default_rng(seed).normal(0.0, noise, len(x))
    return x, y, d_pk


def test_clean_curve_recovers_every_response():
    x, y, d_pk = synthetic()
    r = R.analyse(x, y, smooth_mm=0.0)
    assert r["peak_load_N"] == pytest.approx(2.6, rel=1e-3)
    assert r["disp_at_peak_mm"] == pytest.approx(d_pk, abs=0.011)
    assert r["stiffness_N_per_m"] == pytest.approx(300.0, rel=1e-6)
    assert r["load_drop_fraction"] == pytest.approx(0.8, rel=1e-3)
    # energy to peak: triangle 1/2 * peak * (peak / k)
    assert r["energy_to_peak_mJ"] == pytest.approx(0.5 * 2.6 * 2.6 / 300.0 * 1e3, rel=0.01)
    assert math.isnan(r["beam_stiffness_N_per_m"]) and math.isnan(r["quasi_static_error"])


def test_noisy_curve_smoothing_keeps_peak_and_slope():
    x, y, d_pk = synthetic(noise=0.05, seed=3)
    raw = R.analyse(x, y, smooth_mm=0.0)
    r = R.analyse(x, y, smooth_mm=0.2)
    assert raw["raw_peak_load_N"] > 2.6 + 0.05          # the raw maximum rides on the noise
    # a moving average of width w over a brittle (cusp) peak is low by k w / 2 (documented):
    # 300 N/m * 0.2 mm / 2 = 30 mN, found half a window early; noise sd/sqrt(21) ~ 11 mN
    assert r["peak_load_N"] == pytest.approx(2.6 - 300.0 * 0.2e-3 / 2, abs=0.025)
    assert r["stiffness_N_per_m"] == pytest.approx(300.0, rel=0.03)
    assert r["disp_at_peak_mm"] == pytest.approx(d_pk - 0.1, abs=0.1)
    assert r["load_drop_fraction"] == pytest.approx(0.8, abs=0.03)


def test_stiffness_window_ignores_seating_and_a_soft_approach_to_the_peak():
    x = np.arange(0.0, 12.0, 0.01)
    # seating, then linear 400 N/m until 60 % of the peak, then a softening branch, then a drop
    y = np.where(x < 0.5, 0.0, 0.4 * (x - 0.5))
    soft = y > 1.8
    y[soft] = 1.8 + 0.6 * np.tanh((y[soft] - 1.8) / 0.6)      # tends to 2.4 N
    y[x > 10.0] = 0.1
    r = R.analyse(x, y, smooth_mm=0.0, fit_lo=0.1, fit_hi=0.4)
    assert r["stiffness_N_per_m"] == pytest.approx(400.0, rel=1e-6)
    assert r["load_drop_fraction"] == pytest.approx(1 - 0.1 / r["peak_load_N"])


def test_beam_stiffness_uses_the_stem_deflection_and_qs_error_the_support_reaction():
    x, y, _ = synthetic(k=300.0)
    defl = 0.5 * x                                     # half of the travel is beam deflection
    sup = y * 0.97                                     # 3 % inertial force at the peak
    r = R.analyse(x, y, deflection_mm=defl, support_N=sup, smooth_mm=0.0)
    assert r["beam_stiffness_N_per_m"] == pytest.approx(600.0, rel=1e-6)
    assert r["quasi_static_error"] == pytest.approx(0.03, rel=1e-3)


def test_negative_post_peak_load_clips_the_drop_at_one_and_short_curves_are_refused():
    x, y, _ = synthetic(drop_to=-0.05)
    assert R.analyse(x, y, smooth_mm=0.0)["load_drop_fraction"] == 1.0
    with pytest.raises(ValueError):
        R.analyse(np.array([0.0, 1.0]), np.array([0.0, 1.0]))


def test_smooth_is_a_centred_moving_average():
    x = np.arange(0, 1.0, 0.1)
    y = np.arange(10, dtype=float)
    s = R.smooth(x, y, 0.2)                            # half-width 1 sample
    assert np.allclose(s[1:-1], y[1:-1]) and s[0] == 0.5 and s[-1] == 8.5
    assert np.array_equal(R.smooth(x, y, 0.0), y)
