"""Checks of the ANOVA's assumptions: real replication and equal seed-to-seed variance.

* :func:`replicate_structure` finds the design points and tells a deterministic response
  (replicate rows exactly identical: pure error zero, the rows are one observation each)
  from a seeded one; :func:`collapse_replicates` reduces the rows to the distinct points so
  that the residual df count observations, not copies (pseudo-replication), and the result
  lists which tests cannot be done and why.
* :func:`variance_check` tests equal variance over the replicate groups (Levene /
  Brown-Forsythe, :func:`scipy.stats.levene`) and, when it fails, refits with
  heteroscedasticity-consistent (HC3) errors or weighted least squares (statsmodels).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import stats

__all__ = ["ReplicateStructure", "replicate_structure", "collapse_replicates", "VarianceCheck",
           "variance_check", "coefficient_table"]

_ROUND = 8  # decimals of coded settings that identify a design point (as barleydem.doe.surface)


@dataclass(frozen=True)
class ReplicateStructure:
    """How the rows of a designed experiment replicate its points.

    Attributes
    ----------
    groups : ndarray of int, shape (n,)
        Design-point index of every row.
    n_rows, n_points : int
    replicated_points : int
        Points with more than one row.
    deterministic : bool
        Every replicated point's rows are identical (pure error exactly zero although there
        are replicates): the replicates are copies, not observations.
    untestable : dict
        Test name -> why it cannot be done (``pure_error``, ``lack_of_fit``).
    statement : str
    """

    groups: np.ndarray
    n_rows: int
    n_points: int
    replicated_points: int
    deterministic: bool
    untestable: dict = field(default_factory=dict)
    statement: str = ""


def _groups(coded) -> np.ndarray:
    z = np.round(np.atleast_2d(np.asarray(coded, float)), _ROUND) + 0.0
    _, inv = np.unique(z, axis=0, return_inverse=True)
    return np.asarray(inv).ravel()


def replicate_structure(coded, y, rtol: float = 1e-12) -> ReplicateStructure:
    """Design points, replication, and whether the replicates are real observations.

    Parameters
    ----------
    coded : array_like, shape (n, k)
    y : array_like, shape (n,)
    rtol : float
        Replicates whose spread is below ``rtol`` times the response scale count as identical
        (exactly identical in practice: a deterministic model returns the same float).

    Returns
    -------
    ReplicateStructure
    """
    yv = np.asarray(y, float).ravel()
    g = _groups(coded)
    n_pts = int(g.max()) + 1 if g.size else 0
    counts = np.bincount(g, minlength=n_pts)
    rep = int((counts > 1).sum())
    scale = max(float(np.max(np.abs(yv))) if yv.size else 0.0, np.finfo(float).tiny)
    spread = np.array([np.ptp(yv[g == i]) for i in range(n_pts) if counts[i] > 1])
    det = bool(rep > 0 and np.all(spread <= rtol * scale))
    untestable = {}
    if rep == 0:
        untestable["pure_error"] = "no design point is replicated, so there is no pure-error estimate"
        untestable["lack_of_fit"] = "lack of fit is tested against pure error, and there is none"
        st = f"{n_pts} design points, none replicated"
    elif det:
        untestable["pure_error"] = (
            f"the {yv.size - n_pts} replicate rows repeat their point's value exactly (the response has no "
            f"seeded randomness), so pure error is 0 by construction and estimates no scatter")
        untestable["lack_of_fit"] = ("lack of fit needs a pure-error estimate; with identical replicates the "
                                     "residual of the distinct points is all model misfit")
        st = (f"deterministic response: {yv.size} rows are {n_pts} distinct observations; "
              f"the analysis uses the {n_pts} distinct points")
    else:
        st = f"{n_pts} design points, {rep} replicated ({yv.size - n_pts} pure-error df)"
    return ReplicateStructure(g, int(yv.size), n_pts, rep, det, untestable, st)


def collapse_replicates(coded, y) -> tuple[np.ndarray, np.ndarray, ReplicateStructure]:
    """The distinct design points of a deterministic experiment (unchanged otherwise).

    Parameters
    ----------
    coded : array_like, shape (n, k)
        The design's rows, coded; equal rows are one design point.
    y : array_like, shape (n,)
        The response of each row.

    Returns
    -------
    coded, y : ndarray
        One row per distinct point (its value) when the response is deterministic; the input
        rows otherwise (seed replicates are real observations and stay).
    structure : ReplicateStructure
        Of the input rows; ``untestable`` lists what the analysis cannot test.
    """
    z = np.atleast_2d(np.asarray(coded, float))
    yv = np.asarray(y, float).ravel()
    s = replicate_structure(z, yv)
    if not s.deterministic:
        return z, yv, s
    first = np.array([int(np.flatnonzero(s.groups == i)[0]) for i in range(s.n_points)])
    return z[first], yv[first], s


# ------------------------------------------------------------------ equal variance
def coefficient_table(res, names: Sequence[str], alpha: float = 0.05) -> pd.DataFrame:
    """Coefficients of a statsmodels result: ``coef se stat p ci_low ci_high`` by term name."""
    ci = np.asarray(res.conf_int(alpha))
    return pd.DataFrame({"coef": np.asarray(res.params), "se": np.asarray(res.bse),
                         "stat": np.asarray(res.tvalues), "p": np.asarray(res.pvalues),
                         "ci_low": ci[:, 0], "ci_high": ci[:, 1]}, index=list(names))


@dataclass(frozen=True)
class VarianceCheck:
    """Result of :func:`variance_check`.

    Attributes
    ----------
    statistic, p : float
        Levene (Brown-Forsythe, median-centred) W and p; NaN when untestable.
    equal_variance : bool or None
        ``p >= alpha``; None when untestable (fewer than two replicated points, or all
        replicate groups without spread).
    errors : str
        ``"ols"`` (equal variance or untestable), ``"hc3"`` or ``"wls"``.
    table : pandas.DataFrame
        Coefficient table with the chosen errors (:func:`coefficient_table`).
    result : statsmodels results
        The fit behind ``table``.
    group_sd : ndarray
        Seed sd per point with 3 or more rows (the groups Levene's test uses).
    statement : str
    """

    statistic: float
    p: float
    equal_variance: bool | None
    errors: str
    table: pd.DataFrame
    result: object
    group_sd: np.ndarray
    statement: str


def variance_check(X, y, coded, names: Sequence[str], alpha: float = 0.05,
                   robust: str = "hc3") -> VarianceCheck:
    """Levene's test over the replicate groups; HC3 or WLS errors when variances differ.

    Levene's test with ``center="median"`` (Brown-Forsythe) is used because seed values of
    DEM responses are heavy-tailed and the mean-centred test is then too liberal (Brown &
    Forsythe 1974).  When it rejects at ``alpha`` the model is refitted with
    ``statsmodels OLS(...).fit(cov_type="HC3")`` (MacKinnon & White 1985: same coefficients,
    standard errors valid under unequal variance) or, with ``robust="wls"``, by weighted least
    squares with weights ``1 / s_i^2`` from each point's seed variance (needs >= 2 seeds and a
    non-zero sd at every point; otherwise HC3 is used).

    Parameters
    ----------
    X : ndarray, shape (n, p)
        Model matrix with the intercept column (e.g. :func:`barleydem.doe.surface.term_matrix`).
    y : ndarray, shape (n,)
    coded : ndarray, shape (n, k)
        Coded settings (define the replicate groups).
    names : sequence of str
        Names of ``X``'s columns (``"Intercept"``, terms...).
    alpha : float
    robust : {"hc3", "wls"}

    Returns
    -------
    VarianceCheck
    """
    if robust not in ("hc3", "wls"):
        raise ValueError(f"robust must be 'hc3' or 'wls', got {robust!r}")
    yv = np.asarray(y, float).ravel()
    X = np.asarray(X, float)
    g = _groups(coded)
    groups = [yv[g == i] for i in range(int(g.max()) + 1)]
    # Levene's test on a group of 2: both median-centred deviations are |y1 - y2| / 2, so the group
    # has no within-group spread and W grows without bound (2-seed points made it reject equal
    # variance in about 70 % of equal-variance designs); only groups of 3 or more rows enter
    reps = [v for v in groups if v.size > 2]
    sds = np.array([v.std(ddof=1) for v in reps])
    ols = sm.OLS(yv, X).fit()
    replicated = [v for v in groups if v.size > 1]
    spread = any(np.ptp(v) > 0 for v in replicated)
    if len(reps) < 2 or not spread:
        why = ("no replicate group has any spread (deterministic response)" if replicated and not spread
               else "fewer than two points with 3 or more seeds (a pair of seeds gives Levene's test no "
                    "within-point spread)")
        return VarianceCheck(math.nan, math.nan, None, "ols", coefficient_table(ols, names, alpha), ols, sds,
                             f"equal variance cannot be tested: {why}; ordinary errors are used")
    w, p = stats.levene(*reps, center="median")
    w, p = float(w), float(p)
    if p >= alpha:
        return VarianceCheck(w, p, True, "ols", coefficient_table(ols, names, alpha), ols, sds,
                             f"Levene (median) W = {w:.3g}, p = {p:.3g}: no evidence of unequal seed sd "
                             f"over {len(reps)} points (sd {sds.min():.3g} .. {sds.max():.3g}); ordinary errors")
    errors, res = "hc3", None
    if robust == "wls" and all(v.size > 1 for v in groups) and all(v.std() > 0 for v in groups):
        var = np.array([v.var(ddof=1) for v in groups])[g]
        res, errors = sm.WLS(yv, X, weights=1.0 / var).fit(), "wls"
    if res is None:
        res = sm.OLS(yv, X).fit(cov_type="HC3", use_t=True)  # t, not z: few df
    return VarianceCheck(w, p, False, errors, coefficient_table(res, names, alpha), res, sds,
                         f"Levene (median) W = {w:.3g}, p = {p:.3g}: the seed sd differs between points "
                         f"({sds.min():.3g} .. {sds.max():.3g}); coefficients' errors from "
                         + ("weighted least squares (weights 1/s_i^2)" if errors == "wls"
                            else "HC3 heteroscedasticity-consistent covariance"))
