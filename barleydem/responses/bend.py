"""Responses of a three-point bend from its load-displacement curve.

Input: the indenter travel ``disp_mm`` (increasing) and the load on the indenter ``load_N``,
one row per sample (each sample is already a time average over its window in the engine).

Smoothing
    A centred moving average over ``smooth_mm`` of travel (the window shrinks at the ends;
    ``smooth_mm = 0`` keeps the raw curve).  All responses below use the smoothed load,
    except the energy, which integrates the raw load.
``peak_load_N``, ``disp_at_peak_mm``
    The maximum of the smoothed load and the travel at which it occurs (the first maximum
    if there are ties).  Over a brittle (cusp) peak of rising slope k the average is low by
    about ``k * smooth_mm / 2`` and found half a window early (quick-flexible: ~15 mN, 0.6 %);
    ``raw_peak_load_N`` is the unsmoothed maximum of the sample averages.
``stiffness_N_per_m`` (initial stiffness)
    Slope of a least-squares line through the smoothed rising branch between
    ``fit_lo x peak`` and ``fit_hi x peak`` (first crossing of each level before the peak):
    the first part of the curve, after contact seating and before the non-linear approach
    to the peak.  ``beam_stiffness_N_per_m`` is the same fit with the stem's own mid-span
    deflection (relative to its sections over the supports) instead of the indenter
    travel: it excludes the Hertz indentation at the tools and is what beam theory predicts.
``load_drop_fraction``
    ``1 - min(smoothed load after the peak) / peak``, clipped to [0, 1]: 0 = no drop, 1 = the
    load fell to zero (the damped Hertz contact can pull briefly when the broken stem springs
    back, so the raw minimum may be slightly negative).
``energy_to_peak_mJ``
    Trapezoidal integral of the raw load over the travel from the start to the peak.
``quasi_static_error``
    ``max |load - support reaction| / peak`` over the rising branch: the inertial part of
    the indenter force (0 for a truly quasi-static test).
"""
from __future__ import annotations

import math

import numpy as np

def smooth(x_mm: np.ndarray, y: np.ndarray, window_mm: float) -> np.ndarray:
    """Centred moving average of ``y`` over a travel window ``window_mm`` (shrinking at the ends).

    pandas ``rolling(2 h + 1, center=True, min_periods=1).mean()`` with ``h`` the half window
    in samples (the median sample spacing sets it): at the ends the window holds only the
    samples that exist, so the end values are the mean of ``h + 1`` .. ``2 h`` samples.
    """
    y = np.asarray(y, dtype=float)
    x = np.asarray(x_mm, dtype=float)
    if window_mm <= 0 or len(y) < 3:
        return y.copy()
    step = np.median(np.diff(x)) if len(x) > 1 else 0.0
    half = int(round(0.5 * window_mm / step)) if step > 0 else 0
    if half < 1:
        return y.copy()
    import pandas as pd  # here, not at the top: the CLI imports this module and starts without pandas

    return pd.Series(y).rolling(2 * half + 1, center=True, min_periods=1).mean().to_numpy()


def _rising_window(ys: np.ndarray, ipk: int, lo: float, hi: float) -> tuple[int, int]:
    """Indices [a, b] of the rising branch between lo*peak and hi*peak (first crossings)."""
    peak = ys[ipk]
    rising = ys[: ipk + 1]
    a = int(np.argmax(rising >= lo * peak))
    b = int(np.argmax(rising >= hi * peak))
    return a, max(b, a + 1)


def fit_slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y over x (nan with fewer than 2 distinct x)."""
    if len(x) < 2 or np.ptp(x) == 0:
        return math.nan
    return float(np.polyfit(x, y, 1)[0])


def analyse(disp_mm: np.ndarray, load_N: np.ndarray, deflection_mm: np.ndarray | None = None,
            support_N: np.ndarray | None = None, smooth_mm: float = 0.1, fit_lo: float = 0.1,
            fit_hi: float = 0.4) -> dict[str, float]:
    """Reduce a load-displacement curve to the bend responses (see the module docstring).

    Returns
    -------
    dict
        ``peak_load_N``, ``disp_at_peak_mm``, ``stiffness_N_per_m``, ``beam_stiffness_N_per_m``
        (nan without a deflection), ``load_drop_fraction``, ``energy_to_peak_mJ``,
        ``raw_peak_load_N``, ``quasi_static_error`` (nan without support reactions),
        ``fit_window_mm`` (travel range of the stiffness fit).
    """
    from scipy.integrate import trapezoid

    x = np.asarray(disp_mm, dtype=float)
    y = np.asarray(load_N, dtype=float)
    if len(x) != len(y) or len(x) < 3:
        raise ValueError("need at least 3 samples of equal-length travel and load")
    ys = smooth(x, y, smooth_mm)
    ipk = int(np.argmax(ys))
    peak = float(ys[ipk])
    a, b = _rising_window(ys, ipk, fit_lo, fit_hi)
    k = fit_slope(x[a:b + 1] * 1e-3, ys[a:b + 1])
    out = {
        "peak_load_N": peak,
        "raw_peak_load_N": float(y.max()),
        "disp_at_peak_mm": float(x[ipk]),
        "stiffness_N_per_m": k,
        "fit_window_mm": [float(x[a]), float(x[b])],
        "load_drop_fraction": float(np.clip(1.0 - ys[ipk:].min() / peak, 0.0, 1.0)) if peak > 0 else 0.0,
        "energy_to_peak_mJ": float(trapezoid(y[: ipk + 1], x[: ipk + 1] * 1e-3) * 1e3) if ipk > 0 else 0.0,
    }
    if deflection_mm is not None:
        w = smooth(x, np.asarray(deflection_mm, dtype=float), smooth_mm)
        out["beam_stiffness_N_per_m"] = fit_slope(w[a:b + 1] * 1e-3, ys[a:b + 1])
        out["deflection_at_peak_mm"] = float(w[ipk])
    else:
        out["beam_stiffness_N_per_m"] = math.nan
    if support_N is not None and peak > 0:
        s = smooth(x, np.asarray(support_N, dtype=float), smooth_mm)
        out["quasi_static_error"] = float(np.max(np.abs(ys[: ipk + 1] - s[: ipk + 1])) / peak)
    else:
        out["quasi_static_error"] = math.nan
    return out
