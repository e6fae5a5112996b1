"""The ANOVA of :func:`barleydem.doe.surface.fit_coded`, from statsmodels' own results.

:func:`anova_statsmodels` computes what ``fit_coded`` computes by hand, with library calls:

* term SS (Type III, partial): :func:`statsmodels.stats.anova.anova_lm` with ``typ=3`` on a
  formula fit whose columns are the model's terms;
* model SS, F and p: ``results.ess``, ``fvalue``, ``f_pvalue``; R2 and adjusted R2:
  ``rsquared``, ``rsquared_adj``;
* PRESS and predicted R2: leave-one-out residuals from
  :class:`statsmodels.stats.outliers_influence.OLSInfluence` (``resid_press``; hat values
  ``hat_matrix_diag``);
* lack of fit: the model against the cell-means model (one mean per design point), both
  fitted with statsmodels and compared with ``anova_lm(model, cell_means)``; pure error is
  the cell-means residual.

The table has the rows and columns of ``SurfaceFit.anova``, so phase 2 can swap it in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from statsmodels.stats.anova import anova_lm
from statsmodels.stats.outliers_influence import OLSInfluence

from barleydem.doe.terms import term_matrix

__all__ = ["AnovaStats", "anova_statsmodels"]


@dataclass(frozen=True)
class AnovaStats:
    """What :func:`anova_statsmodels` returns (names as on ``SurfaceFit``)."""

    anova: pd.DataFrame
    result: object
    r2: float
    adj_r2: float
    pred_r2: float
    press: float
    std_dev: float
    mean: float
    cv_percent: float
    pure_error_sd: float
    hat: np.ndarray


def _row(ss, df, f=math.nan, p=math.nan):
    return {"ss": float(ss), "df": int(df), "ms": float(ss) / df if df > 0 else math.nan, "f": f, "p": p}


def anova_statsmodels(coded, y, factors: Sequence[str], terms: Sequence[str]) -> AnovaStats:
    """ANOVA, fit statistics and lack of fit of a coded polynomial model (statsmodels only).

    Parameters
    ----------
    coded : array_like, shape (n, k)
        Coded settings.
    y : array_like, shape (n,)
        Responses (one row per run or seed).
    factors : sequence of str
        Factor names (columns of ``coded``).
    terms : sequence of str
        Model terms as :func:`barleydem.doe.surface.model_terms` names them.

    Returns
    -------
    AnovaStats
        ``anova`` has rows ``model``, the terms, ``residual``, ``lack_of_fit`` and
        ``pure_error`` (when points are replicated), ``total``; columns ``ss df ms f p``.
        Lack-of-fit F and p are NaN when pure error is zero (identical replicates).
    """
    z = np.atleast_2d(np.asarray(coded, float))
    yv = np.asarray(y, float).ravel()
    terms = list(terms)
    X = term_matrix(z, factors, terms)[:, 1:]
    cols = [f"t{j}" for j in range(len(terms))]
    df = pd.DataFrame(X, columns=cols)
    df["y"] = yv
    df["point"] = pd.Series([tuple(r) for r in np.round(z, 8) + 0.0]).astype(str)
    res = smf.ols("y ~ " + (" + ".join(cols) if cols else "1"), data=df).fit()
    n = yv.size
    rows = {"model": _row(res.ess, res.df_model, float(res.fvalue), float(res.f_pvalue))}
    if cols:
        a3 = anova_lm(res, typ=3)
        for c, t in zip(cols, terms):
            rows[t] = _row(a3.loc[c, "sum_sq"], 1, float(a3.loc[c, "F"]), float(a3.loc[c, "PR(>F)"]))
    rows["residual"] = _row(res.ssr, res.df_resid)
    n_points = df["point"].nunique()
    pe_sd = math.nan
    if n_points < n:
        cm = smf.ols("y ~ C(point)", data=df).fit()
        lof = anova_lm(res, cm)  # row 1: the model's residual minus the cell-means residual
        ss_pe, df_pe = float(cm.ssr), int(cm.df_resid)
        f, p = float(lof.loc[1, "F"]), float(lof.loc[1, "Pr(>F)"])
        if ss_pe <= 1e-12 * max(float(np.sum((yv - yv.mean()) ** 2)), np.finfo(float).tiny):
            f = p = math.nan  # identical replicates: no error estimate to test misfit against
        rows["lack_of_fit"] = _row(max(res.ssr - ss_pe, 0.0), res.df_resid - df_pe, f, p)
        rows["pure_error"] = _row(ss_pe, df_pe)
        pe_sd = math.sqrt(ss_pe / df_pe)
    rows["total"] = {**_row(res.centered_tss, n - 1), "ms": math.nan}  # as SurfaceFit.anova
    anova = pd.DataFrame.from_dict(rows, orient="index")[["ss", "df", "ms", "f", "p"]]
    infl = OLSInfluence(res)
    hat = np.asarray(infl.hat_matrix_diag)
    tss = float(res.centered_tss)
    if np.any(hat > 1.0 - 1e-10):
        press = pred_r2 = math.nan
    else:
        press = float(np.sum(np.asarray(infl.resid_press) ** 2))
        pred_r2 = 1.0 - press / tss if tss > 0 else math.nan
    sd = math.sqrt(float(res.mse_resid))
    mean = float(yv.mean())
    return AnovaStats(anova, res, float(res.rsquared) if tss > 0 else math.nan,
                      float(res.rsquared_adj) if tss > 0 else math.nan, pred_r2, press, sd, mean,
                      100.0 * sd / mean if mean != 0 else math.nan, pe_sd, hat)
