"""A discrepancy term over the test conditions: what no candidate explains (Kennedy & O'Hagan 2001).

A model's residuals ``r = y - f`` over every (observable, condition) row are fitted by a
low-order polynomial in the conditions, one per observable (Dakota's ``model_discrepancy``
with a polynomial basis):

    delta_o(x) = b_o0 + b_o1 x_1 + ...   (degree at most ``degree``, and below the number of
                                          distinct conditions)

with ``x`` the conditions in log units about their centre (``log(span / span_c)``, ...), by
generalised least squares with the residuals' covariance (statsmodels ``GLS``).  The drop of
the quadratic form ``T = r' C^-1 r`` it buys is referred to ``q F(q, nu)`` (``q`` its
coefficients, :func:`barleydem.diagnosis.noise.chi2_p`): a small p says the model leaves a
structured discrepancy over the conditions, i.e. an effect it does not contain.  ``where``
names the rows whose fitted discrepancy is beyond two of its standard errors.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import noise


def design(rows: Sequence, conds: Sequence[Mapping[str, float]], defaults: Mapping[str, float],
           degree: int = 1) -> np.ndarray:
    """The discrepancy's design matrix: per observable an intercept and the centred log conditions."""
    keys = sorted({k for c in conds for k in c})
    xs = np.array([[math.log(float(c.get(k, defaults[k]))) for k in keys] for c in conds]) if keys else \
        np.zeros((len(conds), 0))
    varying = [j for j in range(xs.shape[1]) if np.ptp(xs[:, j]) > 0]
    xs = xs[:, varying] - xs[:, varying].mean(axis=0) if varying else np.zeros((len(conds), 0))
    n_distinct = len({tuple(np.round(x, 12)) for x in xs}) if len(xs) else 0
    deg = max(0, min(degree, n_distinct - 1))
    cols_per = 1 + deg * xs.shape[1]
    names = sorted({r.name for r in rows})
    X = np.zeros((len(rows), len(names) * cols_per))
    for i, r in enumerate(rows):
        k = names.index(r.name) * cols_per
        X[i, k] = 1.0
        for d in range(1, deg + 1):
            X[i, k + 1 + (d - 1) * xs.shape[1]:k + 1 + d * xs.shape[1]] = xs[r.cond] ** d
    return X


def test(resid: np.ndarray, cov: np.ndarray, X: np.ndarray, nu: float, labels: Sequence[str],
         z_where: float = 2.0, block: int = 1) -> dict[str, Any]:
    """Fit the discrepancy to ``resid`` (GLS with ``cov``) and test it against none.

    Returns ``T`` (the residuals' quadratic form), ``T_after`` (with the discrepancy), ``q``,
    ``p`` and ``where`` (labels of the rows whose fitted discrepancy exceeds ``z_where`` of its
    standard errors).  Rows with a non-finite residual are left out.
    """
    import statsmodels.api as sm

    r = np.asarray(resid, float)
    ok = np.isfinite(r)
    X = X[ok]
    keep = np.any(X != 0.0, axis=0)
    X = X[:, keep]
    C = np.asarray(cov, float)[np.ix_(ok, ok)]
    T = noise.quad(r[ok], C)
    q = int(np.linalg.matrix_rank(X)) if X.size else 0
    if q == 0 or q >= int(ok.sum()):
        return {"T": T, "T_after": T, "q": q, "p": math.nan, "where": []}
    res = sm.GLS(r[ok], X, sigma=C).fit()
    fitted = X @ res.params
    T_after = noise.quad(r[ok] - fitted, C)
    # the coefficients' covariance with the known noise scale (GLS's bse rescales by the residuals')
    W = np.linalg.inv(noise.whiten(C))
    Xw = W @ X
    cov_b = np.linalg.pinv(Xw.T @ Xw)
    se = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", X, cov_b, X), 0.0))
    lab = [lb for lb, k in zip(labels, ok) if k]
    where = [lb for lb, d, s in zip(lab, fitted, se) if s > 0 and abs(d) > z_where * s]
    return {"T": T, "T_after": T_after, "q": q, "p": noise.lr_p(T - T_after, q, nu, block), "where": where,
            "delta": {lb: float(d) for lb, d in zip(lab, fitted)}}
