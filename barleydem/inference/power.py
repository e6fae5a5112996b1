"""Replicate planning and detectable effects at a stated power (statsmodels.stats.power).

A two-level screening design (Plackett-Burman or factorial) with ``N`` runs and ``r`` seed
replicates per run estimates every main effect as ``mean(+1) - mean(-1)`` over ``N r / 2``
rows each, so ``se(effect) = 2 sigma / sqrt(N r)``.  Testing that effect with the residual
t test (``df = N r - p``, ``p`` coefficients) is a two-sample t test with ``nobs1 = nobs2 =
N r / 2`` and Cohen's ``d = effect / sigma``, whose power statsmodels'
:class:`~statsmodels.stats.power.TTestIndPower` gives for any ``df``.  Both functions here use
it; neither writes the noncentral t by hand.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from scipy import optimize, stats
from statsmodels.stats.power import TTestIndPower

__all__ = ["ReplicatePlan", "effect_power", "detectable_effect_at_power", "detectable_effect_from_fit",
           "relevant_effect", "planning_alpha", "replicates_for_power", "PLANNED_POWER"]

#: the power every seed plan of a calibration aims at: the screening's, that a relevant effect is
#: found (:func:`replicates_for_power`), and the verification's, that a perfect answer is called
#: equivalent (:func:`barleydem.inference.verify.seeds_for_equivalence`)
PLANNED_POWER = 0.8

_POWER = TTestIndPower()


def effect_power(effect: float, sd: float, n_rows: int, df_resid: int, alpha: float = 0.05) -> float:
    """Power of the two-sided t test of one two-level main effect.

    Parameters
    ----------
    effect : float
        True effect (mean at +1 minus mean at -1), response units.
    sd : float
        Seed-to-seed (error) standard deviation.
    n_rows : int
        Two-level rows (runs x replicates; centre rows excluded: they do not enter the effect).
    df_resid : int
        Residual degrees of freedom of the test.
    alpha : float
        Per-test significance level.

    Returns
    -------
    float
        Probability of calling the effect significant; NaN when ``df_resid < 1`` or ``sd <= 0``.
    """
    if df_resid < 1 or not sd > 0:
        return math.nan
    pw = float(_POWER.power(abs(effect) / sd, nobs1=n_rows / 2.0, alpha=alpha, ratio=1.0, df=df_resid))
    if math.isnan(pw):
        # scipy's noncentral t returns NaN far in its tail (large noncentrality); there the
        # normal approximation of the noncentral t (Abramowitz & Stegun 26.7.10) is accurate
        nc = abs(effect) / (2.0 * sd / math.sqrt(n_rows))
        t = float(stats.t.ppf(1.0 - alpha / 2.0, df_resid))
        pw = float(stats.norm.sf((t * (1.0 - 1.0 / (4.0 * df_resid)) - nc)
                                 / math.sqrt(1.0 + t * t / (2.0 * df_resid))))
    return pw


def detectable_effect_at_power(sd: float, n_rows: int, df_resid: int, alpha: float = 0.05,
                               power: float = 0.8) -> float:
    """Smallest two-level effect detected with probability ``power`` at level ``alpha``.

    The rule: the effect ``E`` solving ``effect_power(E, sd, n_rows, df_resid, alpha) = power``.
    At ``power = 0.5`` this is close to the old threshold ``2 t sqrt(MS / n)`` (an effect of
    that size is significant only half the time); at 0.8 it is about 1.4 x larger.

    Parameters
    ----------
    sd, n_rows, df_resid, alpha
        As :func:`effect_power`.
    power : float
        Required power, in (alpha, 1).

    Returns
    -------
    float
        The effect in response units; NaN when ``df_resid < 1``; 0 when ``sd == 0``
        (a deterministic response: every non-zero effect is seen).
    """
    if df_resid < 1:
        return math.nan
    if sd == 0:
        return 0.0
    if not alpha < power < 1.0:
        raise ValueError(f"power must lie in (alpha, 1) = ({alpha:g}, 1), got {power!r}")
    se = 2.0 * sd / math.sqrt(n_rows)
    f = lambda e: effect_power(e, sd, n_rows, df_resid, alpha) - power  # noqa: E731
    hi = se
    while f(hi) < 0:
        hi *= 2.0
    return float(optimize.brentq(f, 0.0, hi, xtol=1e-12 * se))


def detectable_effect_from_fit(fit, alpha: float = 0.05, power: float = 0.8) -> float:
    """:func:`detectable_effect_at_power` with the error sd and df of a fitted two-level model.

    Parameters
    ----------
    fit : barleydem.doe.surface.SurfaceFit
        The screening fit (its ``anova`` residual row and ``coded`` settings are used; the
        error sd is ``sqrt(MS_residual)``, as the t tests of the effects use).
    alpha, power : float

    Returns
    -------
    float
    """
    import numpy as np

    res = fit.anova.loc["residual"]
    centre = np.all(np.isclose(np.asarray(fit.coded, float), 0.0), axis=1)
    return detectable_effect_at_power(math.sqrt(float(res["ms"])), int((~centre).sum()), int(res["df"]),
                                      alpha, power)


def relevant_effect(band: tuple[float, float]) -> float:
    """The effect that matters for a target: the half-width of its physical band.

    A factor whose whole-box effect is smaller than the physical scatter of the target moves
    the response by less than the measurement can tell, so missing it costs nothing that the
    verification could see; a larger one must be found.

    Parameters
    ----------
    band : (float, float)
        ``(low, high)`` of :func:`barleydem.calibration.study.physical_band`.

    Returns
    -------
    float
    """
    lo, hi = map(float, band)
    if not hi > lo:
        raise ValueError(f"the physical band ({lo:g}, {hi:g}) has no width: no effect size follows from it")
    return (hi - lo) / 2.0


def planning_alpha(alpha: float, n_tests: int, method: str) -> float:
    """Per-test level used for planning under a multiplicity correction.

    Holm and Benjamini-Hochberg both start by comparing the smallest p-value with
    ``alpha / m``; planning at that level guarantees the power even when only one factor is
    active (with several active factors both procedures are less strict, so the power is higher).

    Parameters
    ----------
    alpha : float
    n_tests : int
        Number of screened factors ``m``.
    method : {"holm", "fdr_bh", "none"}
    """
    if method == "none":
        return float(alpha)
    if method in ("holm", "fdr_bh"):
        return float(alpha) / max(1, int(n_tests))
    raise ValueError(f"unknown multiplicity method {method!r}; use holm, fdr_bh or none")


@dataclass(frozen=True)
class ReplicatePlan:
    """Seeds per run for a screening design (:func:`replicates_for_power`).

    Attributes
    ----------
    replicates : int
        Seeds per design point.
    power : float
        Power reached at ``effect`` with that many.
    effect, sd, alpha_per_test, target_power : float
    n_runs, n_coefficients, df_resid : int
    capped : bool
        True when ``max_replicates`` was reached before ``target_power``.
    rule : str
        The planning rule in words (for the report).
    """

    replicates: int
    power: float
    effect: float
    sd: float
    alpha_per_test: float
    target_power: float
    n_runs: int
    n_coefficients: int
    df_resid: int
    capped: bool
    rule: str


def replicates_for_power(effect: float, sd: float, n_runs: int, n_factors: int, alpha: float = 0.05,
                         power: float = 0.8, method: str = "holm", max_replicates: int = 200,
                         centre_runs: int = 0) -> ReplicatePlan:
    """Smallest number of seed replicates giving ``power`` at ``effect`` in a two-level screen.

    Rule: with ``N = n_runs`` two-level runs (plus ``centre_runs``), ``k = n_factors`` main
    effects and ``r`` seeds per run, the residual df is ``(N + centre_runs) r - (k + 1)`` and a
    main effect of size ``effect`` is detected with probability :func:`effect_power` at the
    per-test level :func:`planning_alpha`; ``r`` is the smallest value (>= 1, and >= 2 when
    ``sd > 0`` so that pure error exists) reaching ``power``.

    Parameters
    ----------
    effect : float
        Effect that matters (e.g. :func:`relevant_effect`), response units.
    sd : float
        Expected seed-to-seed sd (from a precision study or a pilot).
    n_runs : int
        Two-level runs of the design (e.g. 12 for PB12).
    n_factors : int
        Screened factors (= the number of tests).
    alpha, power : float
        Family level and required power.
    method : {"holm", "fdr_bh", "none"}
        Multiplicity correction the screening will use.
    max_replicates : int
        Upper limit (the cost cap); ``capped`` says when it bound.
    centre_runs : int
        Centre runs added for the curvature check (they add df, not effect precision).

    Returns
    -------
    ReplicatePlan
    """
    if not effect > 0:
        raise ValueError(f"the effect to detect must be > 0, got {effect!r}")
    a = planning_alpha(alpha, n_factors, method)
    p = n_factors + 1
    first = 1 if sd == 0 else 2
    r, pw = first, math.nan
    for r in range(first, int(max_replicates) + 1):
        df = (n_runs + centre_runs) * r - p
        pw = 1.0 if sd == 0 and df >= 0 else effect_power(effect, sd, n_runs * r, df, a)
        if math.isfinite(pw) and pw >= power:
            break
    df = (n_runs + centre_runs) * r - p
    rule = (f"{r} seeds per run: a main effect of {effect:.4g} (seed sd {sd:.4g}) is found with power "
            f"{pw:.2f} in a {n_runs}-run two-level design at a per-test level {a:.3g} "
            f"({method} over {n_factors} factors at family level {alpha:g}); required power {power:g}")
    capped = not (math.isfinite(pw) and pw >= power)
    if capped:
        rule += f"; NOT reached within max_replicates = {max_replicates}"
    return ReplicatePlan(r, pw, float(effect), float(sd), a, float(power), int(n_runs), p, int(df), capped, rule)
