"""Response-surface analysis of designed experiments (statsmodels OLS).

Models are fitted on *coded* factors (-1 .. +1).  Terms are named after the
factor (column) names: a main effect ``A``, a two-factor interaction ``A*B``
(factors in the order given) and a square ``A^2``.  The design matrix is built
here with numpy, so factor names may be anything (``mu_ss``, ``x2``, ...), and
fitted with :class:`statsmodels.api.OLS`.

ANOVA conventions (those Design-Expert reports for these designs):

* each term's sum of squares is adjusted for all other terms (Type III,
  "partial" SS: statsmodels' ``anova_lm(typ=3)``); for orthogonal designs
  (two-level factorials, Plackett-Burman) it equals the sequential SS;
* ``model`` is the regression SS (corrected total minus residual), with
  ``df = number of terms``; ``F = MS / MS_residual``;
* ``pure_error`` comes from replicated design points (rows with identical
  factor settings): the SS of the responses about their point means; lack of
  fit is ``residual - pure_error``, tested against pure error (the model against
  the cell-means model);
* ``total`` is the corrected total SS with ``n - 1`` df.

Every number of the table, R2, PRESS and the hat values come from statsmodels
(:func:`barleydem.inference.anova_statsmodels`).

Deterministic responses
    When every replicated point's rows are identical (a model without seeded
    randomness), the copies are one observation each: the fit uses the distinct
    points (:func:`barleydem.inference.collapse_replicates`) and
    ``SurfaceFit.untestable`` says which tests cannot be made (pure error, lack of
    fit) and why.

Seed replicates
    A simulated response that scatters from seed to seed enters as several
    rows with the same factor settings, one per seed (see
    :func:`replicates_to_long`).  The model is then fitted to all seed rows
    (for equal replicate counts this gives the same coefficients as fitting
    the point means) and the pure error is the seed-to-seed scatter;
    ``SurfaceFit.pure_error_sd`` is its pooled standard deviation.

A fit presents itself: :meth:`SurfaceFit.to_dict` (the ``barleydem analyze --json``
shape, also stored in ``calibration.json``) and :meth:`SurfaceFit.table` (the readable
ANOVA).  Term names and the natural-unit expansion are in :mod:`barleydem.doe.terms`.
"""
from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
import statsmodels.api as sm

from barleydem.box import Box
from barleydem.doe.replicates import replicates_to_long, seed_scatter  # noqa: F401 - re-exported
from barleydem.doe.terms import is_parent, model_terms, natural_coefficients, term_matrix
from barleydem.inference.anova import anova_statsmodels
from barleydem.inference.assumptions import collapse_replicates

log = logging.getLogger(__name__)

__all__ = [
    "model_terms",
    "term_matrix",
    "SurfaceFit",
    "fit_surface",
    "fit_coded",
    "reduce_model",
    "two_level_effects",
    "natural_coefficients",
    "replicates_to_long",
    "seed_scatter",
]

# ------------------------------------------------------------------ result
@dataclass(frozen=True, eq=False)
class SurfaceFit:
    """A fitted response-surface model and its ANOVA.

    Attributes
    ----------
    response : str
        Response name.
    factors : tuple of str
        Factor names, in order.
    terms : tuple of str
        Model terms (without the intercept).
    model : str
        Name of the starting model (``linear``, ``quadratic``, ...).
    low, high : ndarray
        Natural values at coded -1 / +1 per factor.
    coded : ndarray, shape (n, k)
        Coded settings of the runs.
    y : ndarray, shape (n,)
        Responses.
    result : statsmodels RegressionResults
        The OLS fit on the coded design matrix.
    anova : pandas.DataFrame
        Rows ``model``, the terms, ``residual``, optionally ``lack_of_fit``
        and ``pure_error``, ``total``; columns ``ss df ms f p``.
    r2, adj_r2, pred_r2, cv_percent, press, std_dev, mean : float
        Fit statistics (``pred_r2`` is NaN when a run has leverage 1).
    pure_error_sd : float
        ``sqrt(MS_pure_error)`` (seed-to-seed sd), NaN without replicates.
    effects : dict or None
        Two-level main effects (mean at +1 minus mean at -1), or None when
        the design is not a two-level design (centre points allowed).
    coef_coded, coef_natural : dict
        ``{"Intercept": b0, term: b}`` in coded and natural units.
    reduced : bool
        True for a model produced by :func:`reduce_model`.
    dropped : tuple of str
        Terms removed by the reduction, in removal order.
    untestable : dict
        Test name -> why this fit cannot make it (``pure_error``, ``lack_of_fit``: no
        replicates, or identical replicates of a deterministic response, whose copies are
        fitted once each; see :func:`barleydem.inference.collapse_replicates`).
    replication : str
        How the rows replicate the design points, in words.
    deterministic : bool
        The replicates were identical (and were collapsed to one row per point).
    """

    response: str
    factors: tuple[str, ...]
    terms: tuple[str, ...]
    model: str
    low: np.ndarray
    high: np.ndarray
    coded: np.ndarray
    y: np.ndarray
    result: object = field(repr=False)
    anova: pd.DataFrame = field(repr=False)
    r2: float = math.nan
    adj_r2: float = math.nan
    pred_r2: float = math.nan
    cv_percent: float = math.nan
    press: float = math.nan
    std_dev: float = math.nan
    mean: float = math.nan
    pure_error_sd: float = math.nan
    effects: dict | None = None
    coef_coded: dict = field(default_factory=dict)
    coef_natural: dict = field(default_factory=dict)
    reduced: bool = False
    dropped: tuple[str, ...] = ()
    untestable: dict = field(default_factory=dict)
    replication: str = ""
    deterministic: bool = False

    @property
    def n(self) -> int:
        """Number of runs."""
        return int(self.y.size)

    def predict(self, coded) -> np.ndarray | float:
        """Predict at coded points (shape ``(k,)`` -> float, ``(m, k)`` -> array)."""
        z = np.asarray(coded, dtype=float)
        X = term_matrix(np.atleast_2d(z), self.factors, self.terms)
        b = np.array([self.coef_coded["Intercept"]] + [self.coef_coded[t] for t in self.terms])
        out = X @ b
        return float(out[0]) if z.ndim == 1 else out

    @property
    def box(self) -> Box:
        """The factors' box (natural values at coded -1 / +1)."""
        return Box(self.factors, self.low, self.high)

    def predict_natural(self, nat) -> np.ndarray | float:
        """Predict at points given in natural units."""
        return self.predict(self.box.to_coded(nat))

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``barleydem analyze --json`` shape).

        Returns
        -------
        dict
            Keys ``response n model anova fit [effects] coefficients`` (plus
            ``reduced``, ``dropped`` and ``post_selection`` for a reduced model, and
            ``untestable`` - test -> why - when a test cannot be made).  Non-finite
            numbers become None.
        """
        anova = {}
        for row in self.anova.index:
            r = self.anova.loc[row]
            entry = {"ss": _finite(r.ss), "df": int(r.df)}
            if row != "total":
                entry["ms"] = _finite(r.ms)
            if row not in ("total", "residual", "pure_error"):
                entry.update(f=_finite(r.f), p=_finite(r.p))
            anova[row] = entry
        out = {"response": self.response, "n": self.n, "model": self.model, "anova": anova,
               "fit": {"r2": _finite(self.r2), "adj_r2": _finite(self.adj_r2),
                       "pred_r2": _finite(self.pred_r2), "cv_percent": _finite(self.cv_percent)}}
        if self.effects is not None:
            out["effects"] = {k: _finite(v) for k, v in self.effects.items()}
        out["coefficients"] = {"coded": {k: _finite(v) for k, v in self.coef_coded.items()},
                               "natural": {k: _finite(v) for k, v in self.coef_natural.items()}}
        if self.reduced:
            out["reduced"] = True
            out["dropped"] = list(self.dropped)
            # its p-values are after selection: a description, not tests (Berk et al. 2013)
            out["post_selection"] = True
        if self.untestable:
            out["untestable"] = dict(self.untestable)
        return out

    def table(self) -> str:
        """Readable ANOVA table with fit statistics, effects and coefficients."""
        title = f"ANOVA for {self.response} ({'reduced ' if self.reduced else ''}{self.model} model, n = {self.n})"
        w = max(12, *(len(str(i)) for i in self.anova.index)) + 2
        lines = [title, f"{'Source':<{w}}{'SS':>14}{'df':>5}{'MS':>14}{'F':>11}{'p':>11}"]
        for row, r in self.anova.iterrows():
            lines.append(f"{row:<{w}}{_fmt(r.ss, '14.6g')}{int(r.df):>5}{_fmt(r.ms, '14.6g'):>14}"
                         f"{_fmt(r.f, '11.4g'):>11}{_fmt(r.p, '11.4g'):>11}")
        lines += ["", f"R2 = {_fmt(self.r2, '.4f')}   adj R2 = {_fmt(self.adj_r2, '.4f')}   "
                      f"pred R2 = {_fmt(self.pred_r2, '.4f') or 'n/a'}   CV % = {_fmt(self.cv_percent, '.3f')}   "
                      f"std dev = {_fmt(self.std_dev, '.4g')}"]
        if math.isfinite(self.pure_error_sd):
            lines.append(f"pure-error (replicate) sd = {self.pure_error_sd:.4g}")
        if self.dropped:
            lines.append(f"dropped (refitted): {', '.join(self.dropped)}; the kept terms' p-values are after "
                         f"selection (smaller than their nominal level)")
        if self.replication:
            lines.append(f"replication: {self.replication}")
        lines.extend(f"not testable - {k.replace('_', ' ')}: {v}" for k, v in self.untestable.items())
        if self.effects is not None:
            lines += ["", "Two-level effects (mean at +1 - mean at -1):"]
            lines.extend(f"  {k:<{w}}{v:14.6g}" for k, v in self.effects.items())
        lines += ["", f"{'Coefficient':<{w}}{'coded':>16}{'natural':>16}"]
        for k in dict.fromkeys([*self.coef_coded, *self.coef_natural]):
            cc, cn = self.coef_coded.get(k, math.nan), self.coef_natural.get(k, math.nan)
            lines.append(f"{k:<{w}}{_fmt(cc, '16.6g'):>16}{_fmt(cn, '16.6g'):>16}")
        return "\n".join(lines)


def _finite(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _fmt(v, fmt: str) -> str:
    return "" if not math.isfinite(float(v)) else format(float(v), fmt)


# ------------------------------------------------------------------ helpers
def _check_rank(X: np.ndarray, terms: Sequence[str]) -> None:
    names = ["Intercept", *terms]
    aliased, rank = [], 0
    for j in range(X.shape[1]):
        r = np.linalg.matrix_rank(X[:, : j + 1])
        if r == rank:
            aliased.append(names[j])
        rank = r
    if aliased:
        raise ValueError(
            "model terms are aliased with earlier terms in this design (cannot be "
            f"estimated): {', '.join(aliased)}")


def _perfect_fit(anova: pd.DataFrame) -> pd.DataFrame:
    """F = inf and p = 0 for a term with SS > 0 when the residual is exactly 0.

    statsmodels divides 0 by 0 there (NaN); an exact fit with a non-zero term is the limit
    F -> inf, which is what this ANOVA has always reported.
    """
    a = anova.copy()
    a["df"] = a["df"].astype(int)
    res = a.loc["residual"]
    if res["df"] > 0 and res["ss"] <= 0.0:
        rows = [r for r in a.index if r not in ("residual", "lack_of_fit", "pure_error", "total")]
        for r in rows:
            if a.loc[r, "df"] > 0:
                a.loc[r, "f"], a.loc[r, "p"] = (math.inf, 0.0) if a.loc[r, "ss"] > 0 else (math.nan, math.nan)
    return a


def _untestable(structure) -> dict:
    """Which tests a fit cannot make, and why (shown by ``barleydem analyze``)."""
    out = dict(structure.untestable)
    if structure.deterministic:
        out["residual_is_scatter"] = ("the residual sd is model misfit at distinct points, not seed scatter "
                                      "(the response has no seeded randomness)")
    return out


def two_level_effects(coded: np.ndarray, y: np.ndarray, factors: Sequence[str]) -> dict | None:
    """Main effects of a two-level design: mean response at +1 minus at -1.

    Parameters
    ----------
    coded : ndarray, shape (n, k)
        Coded settings.  Rows with all factors at 0 (centre points) are
        allowed and ignored; every other value must be -1 or +1.
    y : ndarray, shape (n,)
        Responses.
    factors : sequence of str
        Factor names.

    Returns
    -------
    dict or None
        ``{factor: effect}``, or None if the design is not two-level.
    """
    z = np.asarray(coded, dtype=float)
    y = np.asarray(y, dtype=float)
    centre = np.all(np.isclose(z, 0.0, atol=1e-9), axis=1)
    fz, fy = z[~centre], y[~centre]
    if fz.shape[0] < 2 or not np.all(np.isclose(np.abs(fz), 1.0, atol=1e-9)):
        return None
    out = {}
    for j, name in enumerate(factors):
        hi, lo = fz[:, j] > 0, fz[:, j] < 0
        if not hi.any() or not lo.any():
            return None
        out[name] = float(fy[hi].mean() - fy[lo].mean())
    return out


# ------------------------------------------------------------------ fitting
def fit_coded(coded, y, factors: Sequence[str], model: str = "quadratic",
              terms: Sequence[str] | None = None, low=None, high=None,
              response: str = "y", box: Box | None = None) -> SurfaceFit:
    """Fit a polynomial model on coded factors and compute its ANOVA.

    Parameters
    ----------
    coded : array_like, shape (n, k)
        Coded factor settings.
    y : array_like, shape (n,)
        Responses (one row per run or per seed replicate).
    factors : sequence of str
        Factor names.
    model : str
        ``linear``, ``interaction`` or ``quadratic`` (used when ``terms`` is
        None, and recorded as the model name).
    terms : sequence of str, optional
        Explicit term list (e.g. a reduced model).
    low, high : array_like, optional
        Natural values at coded -1 / +1, for the natural-unit coefficients
        (default -1 / +1: natural = coded).
    response : str
        Response name.
    box : Box, optional
        The factors' box instead of ``low`` / ``high``.

    Returns
    -------
    SurfaceFit

    Raises
    ------
    ValueError
        Too few runs for the model (need more runs than coefficients), aliased
        terms, or non-finite data.
    """
    factors = tuple(factors)
    z, yv = _checked(coded, y, factors)
    # identical replicates (a deterministic response) are copies, not observations: fit the
    # distinct points so that the residual df count observations, not copies
    z, yv, structure = collapse_replicates(z, yv)
    terms = tuple(model_terms(factors, model) if terms is None else terms)
    if box is not None:
        low, high = box.low, box.high
    low = -np.ones(len(factors)) if low is None else np.asarray(low, float)
    high = np.ones(len(factors)) if high is None else np.asarray(high, float)
    n, p = yv.size, len(terms) + 1
    if n <= p:
        what = "distinct points" if structure.deterministic else "runs"
        raise ValueError(f"the {model} model has {p} coefficients and needs at least {p + 1} {what}, got {n}"
                         + (": it would be saturated (no residual df), so no term could be tested" if n == p else ""))
    X = term_matrix(z, factors, terms)
    _check_rank(X, terms)
    st = anova_statsmodels(z, yv, factors, terms)
    # the same least-squares fit on the plain design matrix: predictions at new points
    # (inference.response_interval, the bootstrap) need array exog, not a formula
    res = sm.OLS(yv, X).fit()
    coef = {"Intercept": float(res.params[0])}
    coef.update({t: float(b) for t, b in zip(terms, res.params[1:])})
    log.debug("fitted %s model with %d terms on %d rows: R2=%.4f", model, len(terms), n, st.r2)
    return SurfaceFit(
        response=response, factors=factors, terms=terms, model=model, low=low, high=high,
        coded=z, y=yv, result=res, anova=_perfect_fit(st.anova), r2=st.r2, adj_r2=st.adj_r2,
        pred_r2=st.pred_r2, cv_percent=st.cv_percent, press=st.press,
        std_dev=st.std_dev, mean=st.mean, pure_error_sd=st.pure_error_sd,
        effects=two_level_effects(z, yv, factors), coef_coded=coef,
        coef_natural=natural_coefficients(coef, factors, low, high),
        untestable=_untestable(structure), replication=structure.statement,
        deterministic=structure.deterministic)


def _checked(coded, y, factors) -> tuple[np.ndarray, np.ndarray]:
    z = np.atleast_2d(np.asarray(coded, dtype=float))
    yv = np.asarray(y, dtype=float).ravel()
    if z.shape != (yv.size, len(factors)):
        raise ValueError(f"coded matrix shape {z.shape} does not match {yv.size} runs "
                         f"x {len(factors)} factors")
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(yv))):
        raise ValueError("factor settings and responses must be finite numbers")
    return z, yv


def fit_surface(data: pd.DataFrame, response: str, factors: Sequence[str],
                model: str = "quadratic", terms: Sequence[str] | None = None,
                levels: Mapping[str, tuple[float, float]] | None = None) -> SurfaceFit:
    """Fit a model to a table given in natural units.

    Parameters
    ----------
    data : pandas.DataFrame
        One row per run (or per seed replicate).
    response : str
        Response column.
    factors : sequence of str
        Factor columns, in the order used for term names.
    model : str
        ``linear``, ``interaction`` or ``quadratic``.
    terms : sequence of str, optional
        Explicit term list instead of ``model``.
    levels : mapping, optional
        ``{factor: (low, high)}`` natural values at coded -1 / +1.  Factors
        not listed are coded from the column's min (-1) and max (+1).

    Returns
    -------
    SurfaceFit
    """
    factors = list(factors)
    levels = dict(levels or {})
    nat = data[factors].to_numpy(dtype=float)
    low = np.array([levels[f][0] if f in levels else np.nanmin(nat[:, j])
                    for j, f in enumerate(factors)], dtype=float)
    high = np.array([levels[f][1] if f in levels else np.nanmax(nat[:, j])
                     for j, f in enumerate(factors)], dtype=float)
    same = [f for f, lo, hi in zip(factors, low, high) if lo == hi]
    if same:
        raise ValueError(f"factor(s) {', '.join(same)} do not vary (low == high)")
    box = Box(tuple(factors), low, high)
    return fit_coded(box.to_coded(nat), data[response].to_numpy(dtype=float), factors,
                     model=model, terms=terms, response=response, box=box)


def _robust_p(fit: SurfaceFit, robust: str) -> pd.Series:
    """Term p-values with heteroscedasticity-consistent errors (statsmodels ``cov_type``, t tests)."""
    res = sm.OLS(fit.y, term_matrix(fit.coded, fit.factors, fit.terms)).fit(cov_type=robust.upper(), use_t=True)
    return pd.Series(np.asarray(res.pvalues)[1:], index=list(fit.terms))


def reduce_model(fit: SurfaceFit, alpha: float = 0.05, robust: str | None = None) -> SurfaceFit:
    """Hierarchical backward elimination of non-significant terms, refitted.

    At each step the term with the largest p-value above ``alpha`` that is
    not needed for hierarchy (a main effect stays while it appears in a kept
    interaction or square) is dropped and the model is **refitted**; this
    repeats until every removable term is significant.

    Note: the study's printed reduced equations delete terms from the full
    model *without refitting*.  Except for orthogonal terms, that changes the
    remaining coefficients and the predictions compared with a refitted
    model like this one.

    Parameters
    ----------
    fit : SurfaceFit
        Starting (usually full) model.
    alpha : float
        Significance level.
    robust : {None, "hc3"}
        Decide on p-values with HC3 errors (when the seed sd differs between points,
        :func:`barleydem.inference.variance_check`) instead of the ANOVA's.

    Returns
    -------
    SurfaceFit
        The refitted reduced model, ``reduced=True`` and ``dropped`` listing
        the removed terms.
    """
    terms = list(fit.terms)
    dropped: list[str] = []
    cur = fit
    while True:
        pvals = _robust_p(cur, robust) if robust else cur.anova["p"]
        cand = [t for t in terms
                if pvals[t] > alpha and not any(is_parent(t, o, fit.factors) for o in terms)]
        if not cand:
            break
        worst = max(cand, key=lambda t: pvals[t])
        terms.remove(worst)
        dropped.append(worst)
        log.info("reduced model: dropped %s (p = %.4g)", worst, pvals[worst])
        cur = fit_coded(fit.coded, fit.y, fit.factors, model=fit.model, terms=terms,
                        low=fit.low, high=fit.high, response=fit.response)
    keep = {"untestable": fit.untestable, "replication": fit.replication, "deterministic": True} \
        if fit.deterministic else {}
    return dataclasses.replace(cur, reduced=True, dropped=tuple(dropped), **keep)
