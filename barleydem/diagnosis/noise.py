"""The physical data's noise as few replicates estimate it, and the tests that allow for it.

A diagnosis compares means of n = 3-10 replicate curves.  Three things follow that a
"known variance" treatment gets wrong (:class:`NoiseModel`):

* **Estimated variances.**  With the variance of a mean estimated from n replicates, ``z`` is
  Student-t with n - 1 degrees of freedom: at n = 5, ``E[z^2] = 2`` and ``P(|z| > 3) = 4 %``.
  Each observable's variance (in the compared space: log for scale-like ones, where a
  constant CV is one variance) is pooled over the conditions where Bartlett's test does not
  reject equal variances (:data:`BARTLETT_P`; scipy's ``bartlett``), which gives it
  ``sum(n_c - 1)`` degrees of freedom; elsewhere each row keeps its own, ``n - 1``.
* **One curve, several observables.**  The stiffness, the 20-60 % slope, the peak, its travel
  and the energy of one curve share a specimen: their replicate deviations are correlated
  (the two slopes almost fully).  Their correlation is estimated from the replicate
  deviations of all conditions together, standardised: their pooled sample covariance when the
  curves give at least :data:`SAMPLE_COV_MIN` degrees of freedom per observable, else the
  Ledoit-Wolf shrinkage estimator (scikit-learn's ``LedoitWolf``: well conditioned when there are
  fewer curves than observables), so the covariance of one condition's means is ``D R D / n``.  Rows of
  different conditions are independent (other specimens).
* **Tests.**  A quadratic form ``T = r' C^-1 r`` of q rows with ``C`` estimated on ``nu``
  degrees of freedom is referred to Hotelling's reference for a covariance of ``p`` observables
  estimated on ``nu`` degrees of freedom, per degree of freedom (:func:`chi2_p`; ``p = 1`` is
  Student's t); a likelihood-ratio difference of ``dk`` parameters likewise (:func:`lr_p`).  ``nu`` is the smallest degrees of freedom
  among the rows involved.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, stats

#: an observable's variance is pooled over the conditions unless Bartlett's test rejects equal
#: variances at this level (a specimen population whose CV changes with the span keeps its own)
BARTLETT_P = 0.01
#: the pooled sample correlation is used when the replicate curves give at least this many degrees of
#: freedom per observable; below, Ledoit-Wolf's shrinkage (chosen on the blind twins' seed set 1:
#: shrinking at 12 degrees of freedom for 5 observables made the calibration fit test conservative,
#: 4.5 % of null twins below p = 0.2)
SAMPLE_COV_MIN = 2


@dataclass(frozen=True)
class NoiseModel:
    """Variances, their degrees of freedom and the correlation of the rows' physical means.

    Attributes
    ----------
    var : (n,) array
        Variance of each row's mean, in the compared space.
    dof : (n,) array
        Degrees of freedom of each variance estimate (``inf``: known).
    corr : (n, n) array
        Correlation of the rows' means (block-diagonal by condition).
    pooled : list of str
        Observables whose variance is pooled over the conditions.
    notes : list of str
    block : int
        Dimension of the estimated correlation (1: none), for the tests' reference (:func:`chi2_p`).
    """

    var: np.ndarray
    dof: np.ndarray
    corr: np.ndarray
    pooled: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    block: int = 1

    def cov(self, idx=None) -> np.ndarray:
        """Covariance of the rows' means (restricted to ``idx``)."""
        sd = np.sqrt(self.var)
        c = self.corr * np.outer(sd, sd)
        if idx is None:
            return c
        idx = np.asarray(idx, int)
        return c[np.ix_(idx, idx)]

    def nu(self, idx=None) -> float:
        """Degrees of freedom of a test on rows ``idx``: the smallest among them."""
        d = self.dof if idx is None else self.dof[np.asarray(idx, int)]
        return float(np.min(d)) if len(d) else math.inf


def known(var: np.ndarray) -> NoiseModel:
    """The variances taken as known and independent (no correlation, infinite degrees of freedom)."""
    var = np.asarray(var, float)
    return NoiseModel(var, np.full(len(var), math.inf), np.eye(len(var)))


def _transformed(rows, observations):
    """Per row, the replicate values in the compared space by replicate id (None for a summary row)."""
    by_key = {(o.observable, tuple(o.condition)): o for o in observations}
    out = []
    for r, key in zip(rows, [(r.name, r.key) for r in rows]):
        o = by_key.get(key)
        if o is None or not o.values or len(o.values) < 2:
            out.append(None)
            continue
        vals = np.log(np.asarray(o.values, float)) if r.log else np.asarray(o.values, float)
        out.append(dict(zip(o.replicates or [str(i) for i in range(len(vals))], vals)))
    return out


def estimate(rows, observations, notes: list[str] | None = None) -> NoiseModel:
    """The noise model of ``rows`` (:class:`barleydem.diagnosis.rows.Row`) from their observations' replicates.

    A row without replicate values (a published mean and sd) keeps its variance, with ``n - 1``
    degrees of freedom, and no correlation with the others.
    """
    notes = notes if notes is not None else []
    n_rows = len(rows)
    reps = _transformed(rows, observations)
    var = np.array([r.var_obs for r in rows], float)
    dof = np.array([max(r.n - 1, 1) for r in rows], float)
    pooled: list[str] = []
    for name in sorted({r.name for r in rows}):
        idx = [i for i, r in enumerate(rows) if r.name == name and reps[i] is not None]
        if len(idx) < 2:
            continue
        groups = [np.array(list(reps[i].values())) for i in idx]
        p = float(stats.bartlett(*groups).pvalue) if all(np.ptp(g) > 0 for g in groups) else 0.0
        if p <= BARTLETT_P:
            notes.append(f"{name}: replicate variances differ between the conditions (Bartlett p = {p:.2g}); "
                         f"each condition keeps its own (n - 1 degrees of freedom)")
            continue
        nu = sum(len(g) - 1 for g in groups)
        s2 = sum((len(g) - 1) * float(np.var(g, ddof=1)) for g in groups) / nu
        for i in idx:
            var[i], dof[i] = s2 / rows[i].n, nu
        pooled.append(name)
    corr = np.eye(n_rows)
    names = sorted({r.name for i, r in enumerate(rows) if reps[i] is not None})
    z_rows = []
    conds = sorted({r.cond for r in rows})
    for c in conds:
        idx = {r.name: i for i, r in enumerate(rows) if r.cond == c and reps[i] is not None}
        if set(idx) != set(names):
            continue
        ids = set.intersection(*(set(reps[i]) for i in idx.values()))
        if len(ids) < 2:
            continue
        ids = sorted(ids)
        X = np.array([[reps[idx[n]][k] for n in names] for k in ids])
        sd = np.sqrt(np.array([var[idx[n]] * rows[idx[n]].n for n in names]))
        # deviations from the condition's mean, standardised, scaled so that their sum of squares
        # over the kept curves estimates the variance on n - 1 degrees of freedom
        z_rows.append((X - X.mean(axis=0)) / sd * math.sqrt(len(ids) / (len(ids) - 1)))
    if z_rows and len(names) > 1:
        Z = np.vstack(z_rows)
        nu_c = sum(len(z) - 1 for z in z_rows)
        if nu_c >= SAMPLE_COV_MIN * len(names):
            # enough curves: the pooled sample covariance (shrinking it toward the identity would blur
            # the near-singular direction a specimen's stiffness shares between the two slopes)
            S = Z.T @ Z / len(Z)
            how = "pooled sample covariance"
        else:
            from sklearn.covariance import LedoitWolf

            S = LedoitWolf(assume_centered=True).fit(Z).covariance_
            how = "Ledoit-Wolf"
        d = np.sqrt(np.diag(S))
        R = S / np.outer(d, d)
        pos = {n: k for k, n in enumerate(names)}
        for i, ri in enumerate(rows):
            for j, rj in enumerate(rows):
                if i != j and ri.cond == rj.cond and reps[i] is not None and reps[j] is not None:
                    corr[i, j] = R[pos[ri.name], pos[rj.name]]
        notes.append("the observables of one curve share a specimen: their correlation, pooled over "
                     f"{len(Z)} replicate curves ({how}), enters the fits and tests "
                     f"(largest |r| {np.max(np.abs(R - np.eye(len(R)))):.2f})")
    return NoiseModel(var, dof, corr, pooled, notes, len(names) if z_rows and len(names) > 1 else 1)


def whiten(cov: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor ``L`` of ``cov`` (``L^-1 r`` has unit covariance); a tiny ridge if needed."""
    cov = np.asarray(cov, float)
    try:
        return linalg.cholesky(cov, lower=True)
    except linalg.LinAlgError:
        return linalg.cholesky(cov + 1e-12 * np.trace(cov) / max(len(cov), 1) * np.eye(len(cov)), lower=True)


def quad(r: np.ndarray, cov: np.ndarray) -> float:
    """``r' C^-1 r`` over the finite entries of ``r``."""
    r = np.asarray(r, float)
    ok = np.isfinite(r)
    if not ok.any():
        return math.nan
    w = linalg.solve_triangular(whiten(np.asarray(cov)[np.ix_(ok, ok)]), r[ok], lower=True)
    return float(w @ w)


def chi2_p(T: float, q: int, nu: float, block: int = 1) -> float:
    """Upper-tail p of a quadratic form ``T`` on ``q`` degrees of freedom, covariance estimated on ``nu``.

    ``block`` is the dimension of the estimated correlation (the observables of one curve): Hotelling's
    ``T^2 = p nu / (nu - p + 1) F(p, nu - p + 1)`` for one block of ``p``, applied per degree of freedom
    (``T / c ~ q F(q, nu - p + 1)``, ``c = nu / (nu - p + 1)``); ``block = 1`` is Student's t (F(q, nu)).
    """
    if q < 1 or not math.isfinite(T):
        return math.nan
    if not math.isfinite(nu):
        return float(stats.chi2.sf(T, q))
    nu2 = max(nu - block + 1, 1.0)
    return float(stats.f.sf(T * nu2 / nu / q, q, nu2))


def lr_p(delta: float, dk: int, nu: float, block: int = 1) -> float:
    """P-value of a drop ``delta`` of the quadratic form by ``dk`` extra parameters."""
    return chi2_p(max(delta, 0.0), dk, nu, block)


def t_quantile(level: float, nu: float) -> float:
    """Two-sided ``level`` quantile of Student's t on ``nu`` degrees of freedom (normal for inf)."""
    a = 0.5 + 0.5 * level
    return float(stats.norm.ppf(a) if not math.isfinite(nu) else stats.t.ppf(a, nu))

