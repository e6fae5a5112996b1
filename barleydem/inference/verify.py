"""Verification under sampling error: consistency and equivalence with the physical target.

The verification runs estimate the simulated mean at the chosen parameters with sampling
error (the seeds' scatter, or a deterministic response's roughness between nearby parameter
sets), and the physical target is itself a mean of a few repeats.  :func:`verify_against_target`
answers two different questions about the difference ``d = mu_sim - mu_phys``, both with the
Welch standard error ``se = sqrt(s_sim^2 / n + s_T^2 / n_T)`` (Welch-Satterthwaite df):

* **consistency**: is ``d = 0`` compatible with the data?  The two-sided t-test at ``alpha``
  (its ``1 - alpha`` interval holds 0).  A consistent answer is one the runs cannot tell from
  the target; with few runs that says little.
* **equivalence**: is ``|d| < margin`` shown?  Two one-sided tests (TOST; Schuirmann 1987) at
  ``alpha`` each, i.e. the ``1 - 2 alpha`` interval lies inside ``(-margin, margin)``.  The
  chance of calling an answer equivalent whose true difference is at (or beyond) the margin is
  at most ``alpha``.  ``margin`` is the difference that matters to the user (a stated
  relevance margin), not the physical scatter.

``status`` is ``equivalent`` (TOST rejects), else ``consistent`` (the two-sided test does not
reject), else ``not_equivalent``.  ``power`` is the TOST's chance of calling a perfect answer
(``d = 0``) equivalent with these sds and counts, and ``seeds_for_equivalence`` the smallest
number of verification values that gives power 0.8 (None when the target's own error alone
forbids it: more physical repeats are needed).  Power by the usual approximation
``2 F_t(margin / se - t_{1-alpha}) - 1`` (Chow, Shao & Wang, *Sample Size Calculations in
Clinical Research*, 2008, sec. 3.2.3).

The simulated values' sd is their sample sd, or ``noise_sd`` (on ``noise_df`` df) when it is
known from elsewhere; with identical values and no ``noise_sd`` the simulated error is unknown,
so equivalence cannot be shown and that is said.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np
from scipy import stats

from .power import PLANNED_POWER

__all__ = ["Verification", "verify_against_target", "tost_power", "seeds_for_equivalence"]


@dataclass(frozen=True)
class Verification:
    """Result of :func:`verify_against_target`.

    Attributes
    ----------
    status : {"equivalent", "consistent", "not_equivalent"}
        Which of the two holds (equivalence first).
    verdict : {"equivalent", "not equivalent", "inconclusive"}
        The equivalence test alone: interval inside the margins, entirely outside, overlapping.
    equivalent, consistent : bool
    method : str
    mean, sd : float
        Of the verification values (``sd`` the one used: sample sd or ``noise_sd``).
    n : int
    difference : float
        Verification mean minus target (physical mean).
    interval : (float, float)
        ``1 - 2 alpha`` confidence interval of the difference (the TOST's).
    consistency_interval : (float, float)
        ``1 - alpha`` confidence interval of the difference (the two-sided test's).
    margin : float
    margins : (float, float)
        ``(-margin, +margin)``.
    p_tost, p_difference : float
        TOST p-value (max of the two one-sided p) and the two-sided p of ``d = 0``.
    power : float
        TOST power at ``d = 0`` with these sds and counts.
    seeds_for_equivalence : int or None
    s_target, n_target : float, int
    noise_from : str
        Where the simulated sd comes from.
    deterministic : bool
        The values were identical (no scatter among them).
    alpha : float
    statement : str
    """

    status: str
    verdict: str
    equivalent: bool
    consistent: bool
    method: str
    mean: float
    sd: float
    n: int
    difference: float
    interval: tuple
    consistency_interval: tuple
    margin: float
    margins: tuple
    p_tost: float
    p_difference: float
    power: float
    seeds_for_equivalence: int | None
    s_target: float
    n_target: int
    noise_from: str
    deterministic: bool
    alpha: float
    statement: str

    def to_dict(self) -> dict:
        """Plain JSON types."""
        out = asdict(self)
        for k in ("interval", "consistency_interval", "margins"):
            out[k] = [float(v) for v in out[k]]
        return out


def _welch(s1, n1, df1, s2, n2):
    """Welch se and Satterthwaite df of a difference of means (target df n2 - 1)."""
    v1 = s1 ** 2 / n1 if s1 > 0 else 0.0
    v2 = s2 ** 2 / n2 if s2 > 0 and n2 > 1 else 0.0
    den = (v1 ** 2 / df1 if v1 > 0 and df1 > 0 else 0.0) + (v2 ** 2 / (n2 - 1) if v2 > 0 else 0.0)
    se = math.sqrt(v1 + v2)
    dof = (v1 + v2) ** 2 / den if den > 0 else math.inf
    return se, dof


def tost_power(margin: float, se: float, dof: float, alpha: float = 0.05, difference: float = 0.0) -> float:
    """Chance that TOST at ``alpha`` calls a true ``difference`` equivalent (standard error ``se``)."""
    if not se > 0:
        return 1.0 if abs(difference) < margin else 0.0
    q = stats.t.ppf(1.0 - alpha, dof)
    p = stats.t.cdf((margin - difference) / se - q, dof) + stats.t.cdf((margin + difference) / se - q, dof) - 1.0
    return float(max(0.0, p))


def seeds_for_equivalence(sd: float, margin: float, s_target: float = 0.0, n_target: int = 1,
                          alpha: float = 0.05, power: float = PLANNED_POWER, max_seeds: int = 10_000) -> int | None:
    """Fewest verification values (sd ``sd`` each) for which TOST calls a perfect answer equivalent
    with ``power``; None when even infinitely many would not (the target's error is too large), or
    when more than ``max_seeds`` would be needed (the most it looks at)."""
    if not (math.isfinite(sd) and margin > 0):
        return None
    _, dof_t = _welch(0.0, 1, 0, s_target, n_target)
    if tost_power(margin, s_target / math.sqrt(max(n_target, 1)) if s_target > 0 else 0.0, dof_t, alpha) < power:
        return None
    for n in range(2, max_seeds + 1):
        se, dof = _welch(sd, n, n - 1, s_target, n_target)
        if tost_power(margin, se, dof, alpha) >= power:
            return n
    return None


def _status(equivalent: bool, consistent: bool) -> str:
    return "equivalent" if equivalent else "consistent" if consistent else "not_equivalent"


def verify_against_target(values: Sequence[float], target: float, margin, cv_percent: float = 0.0,
                          repeats: int = 1, physical_values: Sequence[float] = (), alpha: float = 0.05,
                          noise_sd: float | None = None, noise_df: int | None = None,
                          noise_from: str = "") -> Verification:
    """Is the simulated mean at the answer consistent with, and equivalent to, the physical target?

    Parameters
    ----------
    values : sequence of float
        Verification responses (one per seed, or per nearby parameter set).
    target : float
        Physical mean (the mean of ``physical_values`` when those are given).
    margin : float or (float, float)
        The relevance margin: ``|d| < margin`` is equivalent.  A pair is read as an absolute
        band around the target and its nearer edge is the margin.
    cv_percent, repeats : float, int
        The target's coefficient of variation and number of repeats (used when
        ``physical_values`` is empty).
    physical_values : sequence of float
        The individual physical results, when known.
    alpha : float
        Level of the two-sided test and of each one-sided test.
    noise_sd, noise_df : float, int, optional
        The simulated values' sd when known from elsewhere (e.g. a deterministic response's
        measured roughness) and its df; default the values' sample sd on ``n - 1`` df.
    noise_from : str
        Where ``noise_sd`` comes from (for the statement).

    Returns
    -------
    Verification
    """
    y = np.asarray(values, float)
    if y.size < 1:
        raise ValueError("no verification values")
    if isinstance(margin, (tuple, list, np.ndarray)):
        lo, hi = float(margin[0]) - target, float(margin[1]) - target
        if not lo < 0 < hi:
            raise ValueError(f"the band {tuple(margin)} must contain the target {target:g}")
        margin = min(-lo, hi)
    margin = float(margin)
    if not margin > 0:
        raise ValueError(f"the equivalence margin must be > 0, got {margin:g}")
    phys = np.asarray(physical_values, float)
    if phys.size > 1:
        s_t, n_t, m_t = float(phys.std(ddof=1)), int(phys.size), float(phys.mean())
        t_how = f"the {n_t} physical repeats"
    else:
        s_t, n_t, m_t = abs(target) * cv_percent / 100.0, max(int(repeats), 1), float(target)
        t_how = f"s_T = {s_t:.4g} (cv {cv_percent:g} %) on {n_t} repeats" if s_t > 0 else "no stated uncertainty"
    mean = float(y.mean())
    det = bool(y.size > 1 and np.ptp(y) == 0.0)
    if noise_sd is not None and math.isfinite(noise_sd):
        s1, df1 = float(noise_sd), int(noise_df) if noise_df else max(y.size - 1, 1)
        how = noise_from or f"given sd {s1:.3g}"
    elif y.size > 1 and not det:
        s1, df1, how = float(y.std(ddof=1)), y.size - 1, f"the {y.size} values' scatter"
    else:
        s1, df1 = math.nan, 0
        how = ("all values identical and no roughness measured: the simulated error is unknown" if det else
               "a single run: its sampling error is unknown")
    d = mean - m_t
    known = math.isfinite(s1)
    se, dof = _welch(s1 if known else 0.0, y.size, df1, s_t, n_t)
    if se > 0:
        q1, q2 = stats.t.ppf(1.0 - alpha, dof), stats.t.ppf(1.0 - alpha / 2.0, dof)
        ci, cci = (d - q1 * se, d + q1 * se), (d - q2 * se, d + q2 * se)
        p_lo, p_up = stats.t.sf((d + margin) / se, dof), stats.t.cdf((d - margin) / se, dof)
        p_tost, p_diff = float(max(p_lo, p_up)), float(2.0 * stats.t.sf(abs(d) / se, dof))
    else:
        ci = cci = (d, d)
        p_tost = 0.0 if abs(d) < margin else 1.0
        p_diff = 1.0 if d == 0 else 0.0
    equivalent = bool(known and p_tost < alpha)
    consistent = bool(p_diff >= alpha)
    if equivalent:
        verdict = "equivalent"
    elif ci[0] >= margin or ci[1] <= -margin:
        verdict = "not equivalent"
    else:
        verdict = "inconclusive"
    power = tost_power(margin, se, dof, alpha) if known else 0.0
    need = seeds_for_equivalence(s1, margin, s_t, n_t, alpha) if known else None
    status = _status(equivalent, consistent)
    method = f"Welch t against the target ({t_how}); simulated sd from {how}"
    st = (f"{status.replace('_', ' ')}: verification mean {mean:.4g} ({y.size} values, sd {s1:.3g}) minus target "
          f"{m_t:.4g} = {d:+.4g}; {100 * (1 - alpha):.0f} % interval [{cci[0]:+.4g}, {cci[1]:+.4g}] "
          f"({'holds' if consistent else 'excludes'} 0, p = {p_diff:.3g}); {100 * (1 - 2 * alpha):.0f} % interval "
          f"[{ci[0]:+.4g}, {ci[1]:+.4g}] against the margin +-{margin:.4g} (TOST p = {p_tost:.3g}, power at a perfect "
          f"answer {power:.2f}); {method}")
    if not equivalent:
        st += ((f"; equivalence would need about {need} verification values" if need else
                "; equivalence would need more physical repeats (the target's own error alone is too large for "
                "this margin)") if known else "; equivalence cannot be shown without an estimate of the simulated error")
    return Verification(status, verdict, equivalent, consistent, method, mean, s1 if known else math.nan,
                        int(y.size), d, (float(ci[0]), float(ci[1])), (float(cci[0]), float(cci[1])), margin,
                        (-margin, margin), p_tost, p_diff, power, need, s_t, n_t, how, det, float(alpha), st)
