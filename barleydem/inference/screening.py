"""Screening decisions: multiplicity control, post-selection flags, curvature from centre runs.

* :func:`screening_decisions` applies Holm (family-wise error) or Benjamini-Hochberg (false
  discovery rate) to the PB term p-values with
  :func:`statsmodels.stats.multitest.multipletests` and says what was controlled;
* :func:`selection_statement` says whether a fit's p-values were computed after model
  selection (a reduced model's are: their nominal level does not hold);
* :func:`curvature_test` is Design-Expert's single-df curvature test of a two-level design
  with centre runs, against pure error; :func:`with_centre_runs` adds the runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import stats
from statsmodels.stats.multitest import multipletests

__all__ = ["MULTIPLICITY", "ScreeningDecision", "screening_decisions", "selection_statement",
           "CurvatureTest", "curvature_test", "with_centre_runs", "pure_error"]

#: what each method controls, in words (for the report)
MULTIPLICITY = {
    "holm": "family-wise error rate (Holm step-down): the probability that any factor without an "
            "effect is called significant is at most {alpha:g}",
    "fdr_bh": "false discovery rate (Benjamini-Hochberg): the expected share of factors without an "
              "effect among those called significant is at most {alpha:g} (valid for independent or "
              "positively dependent tests; PB contrasts are orthogonal)",
    "none": "nothing: each factor is tested at {alpha:g} on its own, so with m factors without an "
            "effect the chance of at least one false call is up to 1 - (1 - {alpha:g})^m",
}


@dataclass(frozen=True)
class ScreeningDecision:
    """Result of :func:`screening_decisions`.

    Attributes
    ----------
    method : str
    alpha : float
    p_raw, p_adjusted : dict
        Factor -> p-value before / after the correction.
    significant : list of str
        Factors whose adjusted p-value is below ``alpha``, in the input order.
    controlled : str
        What the procedure controls, in words.
    post_selection : bool
        Always False here: PB p-values come from the full first-order model, before any selection.
    """

    method: str
    alpha: float
    p_raw: dict
    p_adjusted: dict
    significant: list
    controlled: str
    post_selection: bool = False


def screening_decisions(pvalues: Mapping[str, float], alpha: float = 0.05,
                        method: str = "holm") -> ScreeningDecision:
    """Which screened factors are significant, with the error rate controlled and stated.

    Parameters
    ----------
    pvalues : mapping
        Factor -> p-value of its main effect in the full first-order screening model.
    alpha : float
        Family level (FWER for ``holm``, FDR for ``fdr_bh``, per test for ``none``).
    method : {"holm", "fdr_bh", "none"}

    Returns
    -------
    ScreeningDecision
    """
    if method not in MULTIPLICITY:
        raise ValueError(f"unknown multiplicity method {method!r}; use {', '.join(MULTIPLICITY)}")
    names = list(pvalues)
    p = np.array([float(pvalues[n]) for n in names])
    if not np.all((p >= 0) & (p <= 1)):
        raise ValueError(f"p-values must lie in [0, 1], got {dict(zip(names, p))}")
    if method == "none":
        rej, adj = p < alpha, p
    else:
        rej, adj, _, _ = multipletests(p, alpha=alpha, method=method)
    return ScreeningDecision(method, float(alpha), dict(zip(names, map(float, p))),
                             dict(zip(names, map(float, adj))), [n for n, r in zip(names, rej) if r],
                             MULTIPLICITY[method].format(alpha=alpha))


def selection_statement(fit) -> dict:
    """Whether a fit's term p-values are after model selection, in words.

    Parameters
    ----------
    fit : barleydem.doe.surface.SurfaceFit
        Uses ``reduced``, ``dropped`` and ``terms``.

    Returns
    -------
    dict
        ``post_selection`` (bool), ``terms`` (kept terms), ``dropped`` and ``statement``.
    """
    if getattr(fit, "reduced", False):
        text = (f"the p-values of the reduced model are after selection: {len(fit.dropped)} term(s) "
                f"({', '.join(fit.dropped) or 'none'}) were dropped because their p-values were large, "
                f"so the kept terms' p-values are smaller than their nominal level would make them; "
                f"read them as a description, not as tests")
        return {"post_selection": True, "terms": list(fit.terms), "dropped": list(fit.dropped), "statement": text}
    return {"post_selection": False, "terms": list(fit.terms), "dropped": [],
            "statement": "the p-values are of the full model, fitted before any selection"}


# ------------------------------------------------------------------ pure error, curvature
def pure_error(coded, y) -> tuple[float, int]:
    """Pure-error SS and df: the residual of the cell-means model (one mean per design point).

    Parameters
    ----------
    coded : array_like, shape (n, k)
    y : array_like, shape (n,)

    Returns
    -------
    ss, df : float, int
        ``df = n - number of distinct points`` (0 without replicates, then ``ss`` is 0).
    """
    z = np.round(np.atleast_2d(np.asarray(coded, float)), 8) + 0.0
    g = pd.Series([tuple(r) for r in z]).astype("category").cat.codes.to_numpy()
    yv = np.asarray(y, float).ravel()
    n_pts = int(g.max()) + 1
    if n_pts == yv.size:
        return 0.0, 0
    res = sm.OLS(yv, np.eye(n_pts)[g]).fit()
    return float(res.ssr), int(yv.size - n_pts)


@dataclass(frozen=True)
class CurvatureTest:
    """Single-df curvature test (:func:`curvature_test`).

    Attributes
    ----------
    curvature : float
        Mean of the two-level rows minus mean of the centre rows (``sum of the pure
        quadratic coefficients`` when the model is second order).
    ss, f, p : float
        Curvature SS (1 df), F against pure error and its p-value (NaN when untestable).
    df_pure_error : int
    ms_pure_error : float
    n_factorial, n_centre : int
    significant : bool or None
        ``p < alpha``; None when untestable.
    statement : str
    """

    curvature: float
    ss: float
    f: float
    p: float
    df_pure_error: int
    ms_pure_error: float
    n_factorial: int
    n_centre: int
    significant: bool | None
    statement: str


def curvature_test(coded, y, alpha: float = 0.05) -> CurvatureTest:
    """Design-Expert's curvature test of a two-level design with centre runs.

    ``SS_curv = n_F n_C (ybar_F - ybar_C)^2 / (n_F + n_C)`` on 1 df, tested with
    ``F = SS_curv / MS_pure_error`` (Montgomery, *Design and Analysis of Experiments*, 8th ed.,
    section 6.8).  Here the SS is the extra sum of squares of a centre-indicator column added to
    the first-order model (statsmodels OLS, equal to the formula for a two-level design) and pure
    error is the residual of the cell-means model (:func:`pure_error`: centre replicates and any
    seed replicates of the two-level points).

    Parameters
    ----------
    coded : array_like, shape (n, k)
        Two-level rows (all +-1) and centre rows (all 0); other rows are refused.
    y : array_like, shape (n,)
    alpha : float

    Returns
    -------
    CurvatureTest
        A significant curvature says the first-order model the steepest path follows is not
        adequate inside the box: the path should not be trusted far from the centre.
    """
    z = np.atleast_2d(np.asarray(coded, float))
    yv = np.asarray(y, float).ravel()
    centre = np.all(np.isclose(z, 0.0, atol=1e-9), axis=1)
    if not np.all(np.isclose(np.abs(z[~centre]), 1.0, atol=1e-9)):
        raise ValueError("curvature_test needs a two-level design (all +-1) plus centre rows (all 0)")
    n_f, n_c = int((~centre).sum()), int(centre.sum())
    if n_c == 0 or n_f == 0:
        raise ValueError(f"curvature needs both two-level and centre runs (got {n_f} and {n_c})")
    X1 = sm.add_constant(z, has_constant="add")
    X2 = np.column_stack([X1, centre.astype(float)])
    r1, r2 = sm.OLS(yv, X1).fit(), sm.OLS(yv, X2).fit()
    ss = max(float(r1.ssr - r2.ssr), 0.0)
    curv = float(yv[~centre].mean() - yv[centre].mean())
    ss_pe, df_pe = pure_error(z, yv)
    ms_pe = ss_pe / df_pe if df_pe > 0 else math.nan
    if df_pe == 0 or not ms_pe > 1e-12 * max(float(np.var(yv)), np.finfo(float).tiny):
        why = "no replicated points" if df_pe == 0 else "the replicates are identical (pure error 0)"
        return CurvatureTest(curv, ss, math.nan, math.nan, df_pe, ms_pe, n_f, n_c, None,
                             f"curvature cannot be tested: {why}; the curvature estimate is {curv:.4g}")
    f = ss / ms_pe
    p = float(stats.f.sf(f, 1, df_pe))
    sig = bool(p < alpha)
    st = (f"curvature (two-level mean - centre mean) = {curv:.4g}, F = {f:.3g} on 1 and {df_pe} df, "
          f"p = {p:.3g}: " + ("significant - the first-order model is not adequate over the box"
                             if sig else "not significant at {:g}".format(alpha)))
    return CurvatureTest(curv, ss, f, p, df_pe, ms_pe, n_f, n_c, sig, st)


def with_centre_runs(design: np.ndarray, n_centre: int) -> np.ndarray:
    """A coded two-level design with ``n_centre`` centre rows appended (all factors at 0).

    Centre rows leave every main-effect estimate of an orthogonal two-level design unchanged
    (``two_level_effects`` ignores them) and give pure error and the curvature test even without
    seed replicates.
    """
    D = np.atleast_2d(np.asarray(design, float))
    if int(n_centre) < 0:
        raise ValueError(f"n_centre must be >= 0, got {n_centre}")
    return np.vstack([D, np.zeros((int(n_centre), D.shape[1]))])


