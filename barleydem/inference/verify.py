"""Verification under sampling error: equivalence to the physical target, with an interval.

The verification runs estimate the simulated mean at the chosen parameters with sampling
error, and the physical target is itself a mean of a few repeats.  :func:`verify_against_target`
therefore decides with an equivalence test (two one-sided tests, TOST; Schuirmann 1987) of the
difference ``mu_sim - mu_phys`` against the margins of the physical band, and reports a
confidence interval for that difference which carries both errors:

* with the individual physical values: :func:`statsmodels.stats.weightstats.ttost_ind`
  (Welch, ``usevar="unequal"``) and the Welch interval of
  :class:`statsmodels.stats.weightstats.CompareMeans`;
* with only a cv and a repeat count: the same Welch statistics from summary values
  (:func:`scipy.stats.ttest_ind_from_stats`, ``s_T = value * cv / 100`` on ``repeats``);
* with no target uncertainty (cv 0): a one-sample TOST
  (:meth:`statsmodels.stats.weightstats.DescrStatsW.ttost_mean`).

Verdict (at level ``alpha``, interval level ``1 - 2 alpha`` as TOST implies):

* ``equivalent``: the interval lies inside the margins (TOST p < alpha);
* ``not equivalent``: the interval lies entirely outside the margins;
* ``inconclusive``: it overlaps a margin - more verification runs (or physical repeats) are
  needed to tell.

A deterministic simulation (all verification values identical) has no sampling error: that
is said, and its value is judged against the band directly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import stats
from statsmodels.stats.weightstats import CompareMeans, DescrStatsW, ttost_ind

__all__ = ["Verification", "verify_against_target"]


@dataclass(frozen=True)
class Verification:
    """Result of :func:`verify_against_target`.

    Attributes
    ----------
    verdict : {"equivalent", "not equivalent", "inconclusive"}
    method : str
    mean, sd : float
        Of the verification values.
    n : int
    difference : float
        Verification mean minus target (physical mean).
    interval : (float, float)
        ``1 - 2 alpha`` confidence interval of the difference.
    margins : (float, float)
        Band minus target: the equivalence margins.
    p_tost : float
        TOST p-value (max of the two one-sided p); NaN for a deterministic model.
    s_target, n_target : float, int
        Target sd and repeats used.
    deterministic : bool
    statement : str
    """

    verdict: str
    method: str
    mean: float
    sd: float
    n: int
    difference: float
    interval: tuple
    margins: tuple
    p_tost: float
    s_target: float
    n_target: int
    deterministic: bool
    statement: str


def _verdict(ci, low, upp) -> str:
    if low < ci[0] and ci[1] < upp:
        return "equivalent"
    if ci[0] > upp or ci[1] < low:
        return "not equivalent"
    return "inconclusive"


def _welch_summary(m1, s1, n1, m2, s2, n2, low, upp, alpha):
    """TOST and the (1 - 2 alpha) Welch interval of m1 - m2 from summary statistics."""
    p_lo = stats.ttest_ind_from_stats(m1 - low, s1, n1, m2, s2, n2, equal_var=False, alternative="greater").pvalue
    p_up = stats.ttest_ind_from_stats(m1 - upp, s1, n1, m2, s2, n2, equal_var=False, alternative="less").pvalue
    v1, v2 = s1 ** 2 / n1, s2 ** 2 / n2
    se = math.sqrt(v1 + v2)
    dof = (v1 + v2) ** 2 / ((v1 ** 2 / (n1 - 1) if n1 > 1 else 0.0) + (v2 ** 2 / (n2 - 1) if n2 > 1 else 0.0))
    q = stats.t.ppf(1.0 - alpha, dof)
    d = m1 - m2
    return float(max(p_lo, p_up)), (d - q * se, d + q * se)


def verify_against_target(values: Sequence[float], target: float, band: tuple[float, float],
                          cv_percent: float = 0.0, repeats: int = 1,
                          physical_values: Sequence[float] = (), alpha: float = 0.05) -> Verification:
    """Is the simulated mean at the answer equivalent to the physical target?

    Parameters
    ----------
    values : sequence of float
        Verification responses (one per seed).
    target : float
        Physical mean.
    band : (float, float)
        Physical band (:func:`barleydem.calibrate.physical_band`); ``band - target`` are the
        equivalence margins.
    cv_percent, repeats : float, int
        The target's coefficient of variation and number of repeats (used when
        ``physical_values`` is empty).
    physical_values : sequence of float
        The individual physical results, when known.
    alpha : float
        Level of each one-sided test.

    Returns
    -------
    Verification
    """
    y = np.asarray(values, float)
    if y.size < 1:
        raise ValueError("no verification values")
    low, upp = float(band[0]) - target, float(band[1]) - target
    if not low < 0 < upp:
        raise ValueError(f"the band {band} must contain the target {target:g}")
    phys = np.asarray(physical_values, float)
    if phys.size > 1:
        s_t, n_t, m_t = float(phys.std(ddof=1)), int(phys.size), float(phys.mean())
    else:
        s_t, n_t, m_t = abs(target) * cv_percent / 100.0, max(int(repeats), 1), float(target)
    mean = float(y.mean())
    sd = float(y.std(ddof=1)) if y.size > 1 else math.nan
    det = bool(y.size > 1 and np.ptp(y) == 0.0)
    if det or y.size == 1:
        return _deterministic(y, mean, m_t, s_t, n_t, low, upp, alpha, det)
    if phys.size > 1:
        p, _, _ = ttost_ind(y, phys, low, upp, usevar="unequal")
        ci = CompareMeans(DescrStatsW(y), DescrStatsW(phys)).tconfint_diff(alpha=2 * alpha, usevar="unequal")
        method = f"Welch TOST against the {n_t} physical repeats (statsmodels ttost_ind)"
    elif s_t > 0 and n_t > 1:
        p, ci = _welch_summary(mean, sd, y.size, m_t, s_t, n_t, low, upp, alpha)
        method = (f"Welch TOST against the target's mean with s_T = {s_t:.4g} (cv {cv_percent:g} %) "
                  f"on {n_t} repeats (scipy ttest_ind_from_stats)")
    else:
        ds = DescrStatsW(y)
        p = ds.ttost_mean(m_t + low, m_t + upp)[0]
        ci = tuple(np.asarray(ds.tconfint_mean(alpha=2 * alpha)) - m_t)
        method = "one-sample TOST (the target has no stated uncertainty; statsmodels ttost_mean)"
    ci = (float(ci[0]), float(ci[1]))
    verdict = _verdict(ci, low, upp)
    st = (f"{verdict}: verification mean {mean:.4g} (sd {sd:.3g}, {y.size} seeds) minus target {m_t:.4g} = "
          f"{mean - m_t:+.4g}, {100 * (1 - 2 * alpha):.0f} % interval [{ci[0]:+.4g}, {ci[1]:+.4g}] against the "
          f"margins [{low:+.4g}, {upp:+.4g}] (TOST p = {float(p):.3g}; {method})")
    if verdict == "inconclusive":
        st += "; more verification seeds or physical repeats are needed to decide"
    return Verification(verdict, method, mean, sd, int(y.size), mean - m_t, ci, (low, upp), float(p), s_t, n_t,
                        False, st)


def _deterministic(y, mean, m_t, s_t, n_t, low, upp, alpha, det) -> Verification:
    d = mean - m_t
    if s_t > 0 and n_t > 1:
        q = stats.t.ppf(1.0 - alpha, n_t - 1) * s_t / math.sqrt(n_t)
        ci = (d - q, d + q)
    else:
        ci = (d, d)
    verdict = "equivalent" if low <= d <= upp else "not equivalent"
    why = (f"all {y.size} verification seeds gave {mean:.6g}: the model is deterministic here, so the "
           f"simulated value has no sampling error" if det else
           "a single verification run: its sampling error is unknown")
    st = (f"{verdict}: {why}; it is judged against the band directly: {m_t + low:.4g} .. {m_t + upp:.4g} "
          f"({'inside' if verdict == 'equivalent' else 'outside'}); difference {d:+.4g}, interval from the "
          f"target's own uncertainty [{ci[0]:+.4g}, {ci[1]:+.4g}]")
    return Verification(verdict, "deterministic: band check" if det else "single run: band check", mean,
                        0.0 if det else math.nan, int(y.size), d, ci, (low, upp), math.nan, s_t, n_t, det, st)
