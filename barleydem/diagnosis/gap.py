"""Statistics of the sim-to-real gap diagnosis (no engines here; :mod:`barleydem.diagnosis.flexible` runs them).

Notation: ``y`` physical observation means (transformed, :mod:`barleydem.diagnosis.observables`),
``f`` model values, ``sigma`` the standard uncertainty of each comparison, all vectors
over (observable, condition) pairs.

Where (history matching, Craig et al. 1997; Vernon et al. 2010)
    standardised discrepancy ``z = (y - f) / sigma`` with
    ``sigma^2 = Var_obs + Var_sim + Var_surrogate`` (``Var_obs`` the variance of the
    physical mean, ``Var_sim`` 0 for the deterministic bend model), implausibility
    ``I = |z|``, flagged when ``I > 3`` (Pukelsheim's three-sigma rule).
Which: identifiability of an unmodelled effect
    ``r = ||(I - J J^+) s|| / ||s||`` with ``J`` the sensitivities of the calibration
    observables to the calibrated parameters and ``s`` the effect's fingerprint, both
    scaled by ``sigma`` (:func:`identifiability_ratio`).  ``r = 0``: recalibration absorbs
    the effect completely.  The threshold ``R_MIN = 0.05`` is the single-column version
    of FME's collinearity index limit of 20 (Brun et al. 2001: ``1/r`` for one column
    against an orthonormal span).
Recalibration and comparison
    weighted least squares on a linearised surrogate (:class:`Surrogate`, solved by
    :func:`scipy.optimize.least_squares`) with a Gaussian prior toward the baseline
    parameters (``prior_sd`` in log units) that decides only what the data leave
    undetermined; ``chi2`` is the data part.  With Gaussian errors of known variance
    ``-2 ln L = chi2 + const``, so ``BIC = chi2 + k ln n`` (Schwarz 1978) and the
    likelihood ratio of nested models is ``chi2_0 - chi2_1 ~ chi^2(dk)`` under the
    baseline (Wilks 1938).
How far it shrinks
    ``gap = sign(e) sqrt(|e|)``, ``e = mean z^2 - 1``, over held-out observations (the
    discrepancy beyond noise, unclipped, :func:`gap`; the raw RMS is :func:`rms`), ``shrinkage = 1 - after/before``,
    interval by a parametric bootstrap of the physical means with refits
    (:func:`bootstrap_shrinkage`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize, stats

IMPLAUSIBILITY_CUTOFF = 3.0
R_MIN = 0.05
#: an effect "beats the baseline by more than noise" when its BIC is lower by at least this
#: (Kass & Raftery 1995: a difference of 6-10 is strong evidence) and the likelihood-ratio
#: test rejects the baseline at P_MAX
DELTA_BIC_MIN = 6.0
P_MAX = 0.01
#: sd (log units) of the Gaussian prior toward the scenario's parameter values: a factor of e
#: either way is one sd, so the prior decides only what the data leave undetermined (the
#: default of the fits here and of both diagnoses' options)
PRIOR_SD = 1.0


def standardised(y: np.ndarray, f: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``(y - f) / sigma`` (nan where sigma is not positive)."""
    y, f, sigma = (np.asarray(a, float) for a in (y, f, sigma))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sigma > 0, (y - f) / sigma, np.nan)


def implausibility(z: np.ndarray) -> np.ndarray:
    """History-matching implausibility ``|z|``."""
    return np.abs(np.asarray(z, float))


def total_sigma(var_obs, var_sim=0.0, var_surrogate=0.0) -> np.ndarray:
    """``sqrt(Var_obs + Var_sim + Var_surrogate)``."""
    return np.sqrt(np.asarray(var_obs, float) + np.asarray(var_sim, float) + np.asarray(var_surrogate, float))


def identifiability_ratio(J: np.ndarray, s: np.ndarray, sigma: np.ndarray | None = None) -> float:
    """Part of a fingerprint that recalibration cannot absorb, ``||(I - J J^+) s|| / ||s||``.

    Parameters
    ----------
    J : (m, p) array
        Sensitivities of the m observables to the p calibrated parameters.
    s : (m,) array
        The effect's fingerprint (change of the observables).
    sigma : (m,) array, optional
        Uncertainties; rows of J and s are divided by them first.

    Returns
    -------
    float
        In [0, 1]; nan for a zero fingerprint.
    """
    J = np.atleast_2d(np.asarray(J, float))
    s = np.asarray(s, float)
    if J.shape[0] != s.shape[0]:
        J = J.T if J.shape[1] == s.shape[0] else J
    if sigma is not None:
        w = 1.0 / np.asarray(sigma, float)
        J, s = J * w[:, None], s * w
    ns = float(np.linalg.norm(s))
    if ns == 0.0:
        return math.nan
    if J.size == 0:
        return 1.0
    resid = s - J @ (np.linalg.pinv(J) @ s)
    return float(np.linalg.norm(resid) / ns)


def param_cov(J_cal: np.ndarray, sigma: np.ndarray, prior_sd: float) -> np.ndarray:
    """Covariance of calibrated log-parameters: weighted least squares with a Gaussian prior.

    ``J_cal`` is the surrogate's Jacobian at the calibration rows, ``sigma`` their noise, and
    ``prior_sd`` the prior's sd (log units) toward the scenario's values.
    """
    J = J_cal / sigma[:, None]
    return np.linalg.inv(J.T @ J + np.eye(J.shape[1]) / prior_sd ** 2)


def bic(chi2: float, k: int, n: int) -> float:
    """Schwarz's criterion for Gaussian errors of known variance, ``chi2 + k ln n``."""
    return float(chi2 + k * math.log(max(n, 1)))


def lr_pvalue(chi2_0: float, chi2_1: float, dk: int) -> float:
    """P-value of the likelihood ratio ``chi2_0 - chi2_1`` against ``chi^2(dk)`` (nan for dk < 1)."""
    if dk < 1:
        return math.nan
    return float(stats.chi2.sf(max(chi2_0 - chi2_1, 0.0), dk))


def rms(z: np.ndarray) -> float:
    """Root mean square standardised discrepancy (nan for no observations)."""
    z = np.asarray(z, float)
    z = z[np.isfinite(z)]
    return float(np.sqrt(np.mean(z ** 2))) if len(z) else math.nan


def gap(z: np.ndarray) -> float:
    """The gap beyond noise, the signed root of the excess ``mean z^2 - 1`` (nan for no observations).

    With sigma holding every uncertainty, a model without discrepancy has ``E[z^2] = 1``;
    the RMS z of such a model is ~1, not 0, so a shrinkage of the raw RMS could never
    reach 1 and would mostly measure the noise.  The excess ``mean z^2 - 1`` is the part
    of the squared discrepancy the noise does not explain.  It is not clipped at 0: a model
    without discrepancy scatters on both sides of 0 (negative: closer than the noise), so
    its shrinkage scatters about 1 instead of piling up at exactly 1.
    """
    m = rms(z)
    if not math.isfinite(m):
        return math.nan
    e = m * m - 1.0
    return float(math.copysign(math.sqrt(abs(e)), e))


#: the baseline's held-out discrepancy is a gap to shrink only when its chi-square rejects "no
#: discrepancy" at this level; otherwise a shrinkage measures noise, not the chosen effect
HELD_GAP_P = 0.05


def held_gap_test(z: np.ndarray) -> dict[str, float]:
    """Is there a held-out gap at all?  ``chi2 = sum z^2`` against ``chi^2(n)`` (no discrepancy).

    Returns ``chi2``, ``n`` and the upper-tail ``p``; ``p > HELD_GAP_P`` means the baseline already
    predicts these observations within their uncertainty, so a shrinkage there is not a test.
    """
    z = np.asarray(z, float)
    z = z[np.isfinite(z)]
    if not len(z):
        return {"chi2": math.nan, "n": 0, "p": math.nan}
    c = float(np.sum(z * z))
    return {"chi2": c, "n": int(len(z)), "p": float(stats.chi2.sf(c, len(z)))}


def remaining_gap(z_after: np.ndarray, labels: Sequence[str], z_row: float = 2.0) -> dict[str, Any]:
    """What is left of the held-out gap once the chosen effect is in: is it still beyond noise?

    The same chi-square as :func:`held_gap_test`, on the candidate's held-out z: ``p`` above
    :data:`HELD_GAP_P` means that what remains is what a model without discrepancy would show
    at these uncertainties (with 5 rows and a gap before of 2, a model without discrepancy
    leaves a gap of 0.6 or more, a shrinkage under 70 %, one time in four).  ``remaining_rows``
    are the held-out observations still beyond ``z_row`` sds.
    """
    z = np.asarray(z_after, float)
    t = held_gap_test(z)
    rows = [lab for lab, v in zip(labels, z) if np.isfinite(v) and abs(v) > z_row]
    return {"gap_after_chi2": t["chi2"], "gap_after_p": t["p"],
            "remaining_within_noise": bool(np.isfinite(t["p"]) and t["p"] > HELD_GAP_P),
            "remaining_rows": rows}


def remaining_words(c: Mapping[str, Any]) -> str:
    """The verdict's words on what remains of the held-out gap (empty when not measured)."""
    p = c.get("gap_after_p")
    if p is None or not np.isfinite(p) or c.get("held_out_gap") is False:
        return ""
    rows = c.get("remaining_rows") or []
    at = f", left at {', '.join(rows)}" if rows else ""
    how = "within noise" if p > HELD_GAP_P else "beyond noise"
    return f" (what remains is {how}: chi2 {c['gap_after_chi2']:.1f} on {c['held_out_rows_compared']}, p = {p:.2g}{at})"


def shrinkage(before: float, after: float) -> float:
    """``1 - after / before`` (nan when there was no gap)."""
    return 1.0 - after / before if before > 0 else math.nan


@dataclass
class EffectModel:
    """An effect's fingerprint: ``df = a dm + b dm^2`` with ``dm`` the magnitude minus its baseline."""

    a: np.ndarray
    b: np.ndarray
    m0: float
    binary: bool = False

    @classmethod
    def from_probes(cls, m0: float, mags, dys, binary: bool = False, even: bool = False) -> EffectModel:
        """Fit through the baseline and one (linear) or two (quadratic) probe runs.

        ``dys[i]`` is the observables' change at magnitude ``mags[i]``.  ``even``: an effect whose
        sign does not matter (a stem bent either way), fitted as ``b dm^2`` from its first probe.
        """
        mags = [float(m) - m0 for m in mags]
        dys = [np.asarray(d, float) for d in dys]
        if even and not binary:
            return cls(np.zeros_like(dys[0]), dys[0] / mags[0] ** 2, m0, binary)
        if len(mags) == 1 or binary:
            return cls(dys[0] / mags[0], np.zeros_like(dys[0]), m0, binary)
        (h1, h2), (d1, d2) = mags[:2], dys[:2]
        if h1 == h2 or h1 == 0 or h2 == 0:
            raise ValueError("probe magnitudes must differ from each other and from the baseline")
        det = h1 * h2 * (h2 - h1)
        a = (d1 * h2 ** 2 - d2 * h1 ** 2) / det
        b = (d2 * h1 - d1 * h2) / det
        return cls(a, b, m0, binary)

    def delta(self, m: float) -> np.ndarray:
        dm = float(m) - self.m0
        return self.a * dm + self.b * dm * dm

    def fingerprint(self, m: float) -> np.ndarray:
        """Change of the observables from the baseline to magnitude ``m`` (the vector ``s``)."""
        return self.delta(m)


@dataclass
class Surrogate:
    """Linearised model around an anchor: ``f(u, m) = y0 + J (u - u0) + effect.delta(m)``.

    ``u`` are the calibrated parameters in log space; rows are (observable, condition) pairs.
    """

    y0: np.ndarray
    u0: np.ndarray
    J: np.ndarray
    effects: dict[str, EffectModel] = field(default_factory=dict)

    def predict(self, u, effect: str | None = None, m: float | None = None) -> np.ndarray:
        f = self.y0 + self.J @ (np.asarray(u, float) - self.u0)
        if effect is not None:
            f = f + self.effects[effect].delta(m)
        return f

    def reanchored(self, u_new, y_new, effect: str | None = None, m: float | None = None) -> Surrogate:
        """The same slopes through a real run ``y_new`` at ``(u_new, m)`` (a simplified-Newton step)."""
        y0 = np.asarray(y_new, float) - self.J @ (np.asarray(u_new, float) - self.u0)
        if effect is not None:
            y0 = y0 - self.effects[effect].delta(m)
        return Surrogate(y0, self.u0.copy(), self.J, self.effects)

    def secant_updated(self, u_prev, f_prev, u_new, f_new, effect: str | None = None, m_prev: float | None = None,
                       m_new: float | None = None, u_scale: float = 1.0, m_scale: float = 1.0) -> Surrogate:
        """Broyden's rank-one update of the slopes from two real runs (Broyden 1965, "good" update).

        The slopes ``B = [J, d delta/dm]`` change by ``r (D dx)^T / (dx^T D dx)`` with
        ``dx = x_new - x_prev`` (``x = (u, m)`` with an ``effect``; a binary one is 0 or 1),
        ``D = diag(1/u_scale^2, 1/m_scale^2)`` and ``r`` the part of the real change
        ``f_new - f_prev`` the surrogate did not predict.  Afterwards the surrogate's change
        between the two points equals the real one (the secant condition), and the slopes are
        unchanged in every direction D-orthogonal to ``dx``.  The magnitude's slope changes
        through the effect's linear coefficient ``a`` (its curvature ``b`` is kept), so the
        update is exact for the quadratic fingerprint too.  ``y0`` is kept: re-anchor at the
        new run afterwards (:meth:`reanchored`).

        Parameters
        ----------
        u_prev, u_new : arrays
            Calibrated parameters (log space) of the two runs.
        f_prev, f_new : arrays
            Their real values on this surrogate's rows.
        effect : str, optional
            The effect switched on in both runs.
        m_prev, m_new : float, optional
            Its magnitudes (a binary effect: 1 on, 0 off; default on).
        u_scale, m_scale : float
            Typical step of a parameter (log units) and of the magnitude: the metric of the update.

        Returns
        -------
        Surrogate
            Updated copy (this one unchanged when the two points coincide).
        """
        u_prev, u_new = np.asarray(u_prev, float), np.asarray(u_new, float)
        eff = self.effects.get(effect) if effect else None
        du = u_new - u_prev
        if eff is not None:
            # a binary effect is on (1) unless a magnitude says otherwise (0: a run with it off)
            mp = (1.0 if eff.binary else eff.m0) if m_prev is None else float(m_prev)
            mn = (1.0 if eff.binary else eff.m0) if m_new is None else float(m_new)
            pred = self.predict(u_new, effect, mn) - self.predict(u_prev, effect, mp)
            dm = mn - mp
        else:
            pred = self.predict(u_new) - self.predict(u_prev)
            dm = 0.0
        denom = float(du @ du) / u_scale ** 2 + dm * dm / m_scale ** 2
        if denom <= 0.0:
            return self
        r = (np.asarray(f_new, float) - np.asarray(f_prev, float)) - pred
        J = self.J + np.outer(r, du / u_scale ** 2) / denom
        effects = dict(self.effects)
        if eff is not None and dm != 0.0:
            effects[effect] = EffectModel(eff.a + r * (dm / m_scale ** 2) / denom, eff.b, eff.m0, eff.binary)
        return Surrogate(self.y0.copy(), self.u0.copy(), J, effects)

    def rows(self, idx) -> Surrogate:
        """The surrogate restricted to rows ``idx``."""
        idx = np.asarray(idx)
        eff = {k: EffectModel(e.a[idx], e.b[idx], e.m0, e.binary) for k, e in self.effects.items()}
        return Surrogate(self.y0[idx], self.u0, self.J[idx], eff)


@dataclass
class Fit:
    """Result of :func:`fit`, or a fit assembled from verified runs (the diagnoses' baseline and candidates).

    Attributes
    ----------
    u : ndarray
        Calibrated parameters (log units).
    m : float or None
        The effect's magnitude (None: no effect).
    chi2 : float
        The data part of the objective.
    z : ndarray
        Standardised residuals (NaN where a fit from runs has none).
    k, n : int
        Parameters (the magnitude included) and observations, for :attr:`bic`.
    success, message : bool, str
        The optimiser's outcome; a fit assembled from runs had no optimiser to fail.
    """

    u: np.ndarray
    m: float | None
    chi2: float
    z: np.ndarray
    k: int
    n: int
    success: bool = True
    message: str = ""

    @property
    def bic(self) -> float:
        return bic(self.chi2, self.k, self.n)


def fit(sur: Surrogate, y: np.ndarray, sigma: np.ndarray, effect: str | None = None,
        m_bounds: tuple[float, float] | None = None, prior_sd: float = PRIOR_SD,
        u_bounds: tuple[np.ndarray, np.ndarray] | None = None, m_start: float | None = None) -> Fit:
    """Weighted least squares of the surrogate to ``y`` over the parameters (and a magnitude).

    Parameters
    ----------
    sur : Surrogate
        Restricted to the rows fitted.
    y : (n,) array
    sigma : (n,) or (n, n) array
        The rows' standard deviations, or their covariance (the residuals are then whitened).
    effect : str, optional
        Fit this effect's magnitude as well (fixed at 1 for a binary effect).
    m_bounds : (lo, hi)
        Allowed magnitudes.
    prior_sd : float
        Standard deviation (log units) of the Gaussian prior of every parameter around the
        surrogate's anchor; it only decides directions the data do not determine.
    u_bounds : (lo, hi) arrays, optional
        Parameter bounds in log space.

    Returns
    -------
    Fit
        ``chi2`` of the data (the prior excluded), ``k`` the number of fitted parameters
        (calibrated parameters + 1 for a continuous effect).
    """
    y, sigma = np.asarray(y, float), np.asarray(sigma, float)
    if sigma.ndim == 2:
        # a covariance: residuals whitened by its Cholesky factor
        W = np.linalg.inv(np.linalg.cholesky(sigma))

        def scaled(r):
            return W @ r
    else:
        def scaled(r):
            return r / sigma
    p = len(sur.u0)
    eff = sur.effects.get(effect) if effect else None
    free_m = eff is not None and not eff.binary
    m_fixed = 1.0 if eff is not None and eff.binary else None

    def unpack(x):
        return x[:p], (x[p] if free_m else m_fixed)

    def resid(x):
        u, m = unpack(x)
        f = sur.predict(u, effect, m) if eff is not None else sur.predict(u)
        return np.concatenate([scaled(y - f), (u - sur.u0) / prior_sd])

    lo = np.full(p, -np.inf) if u_bounds is None else np.asarray(u_bounds[0], float)
    hi = np.full(p, np.inf) if u_bounds is None else np.asarray(u_bounds[1], float)
    x0 = np.clip(sur.u0.copy(), lo + 1e-12, hi - 1e-12) if u_bounds is not None else sur.u0.copy()
    if free_m:
        mlo, mhi = m_bounds if m_bounds else (-np.inf, np.inf)
        lo, hi = np.append(lo, mlo), np.append(hi, mhi)
        starts = [m_start] if m_start is not None else _m_starts(eff, mlo, mhi)
    else:
        starts = [None]
    if p == 0 and not free_m:
        # nothing to fit (no calibrated parameter, no magnitude): the model as it stands
        u, m = x0, m_fixed
        success, message = True, "nothing fitted"
    else:
        best = None
        for ms in starts:
            xs = x0 if ms is None else np.append(x0, ms)
            # several starts: the magnitude enters quadratically, so chi2 may have two minima
            r = optimize.least_squares(resid, xs, bounds=(lo, hi), method="trf", x_scale="jac")
            if best is None or r.cost < best.cost:
                best = r
        u, m = unpack(best.x)
        success, message = bool(best.success), str(best.message)
    f = sur.predict(u, effect, m) if eff is not None else sur.predict(u)
    z = scaled(y - f)
    return Fit(u, None if m is None else float(m), float(np.sum(z ** 2)), z, p + (1 if free_m else 0), len(y),
               success, message)


def _m_starts(eff: EffectModel, lo: float, hi: float) -> list[float]:
    m0 = eff.m0
    pts = [m0]
    for frac in (0.25, 0.75):
        if math.isfinite(lo) and math.isfinite(hi):
            pts.append(lo + frac * (hi - lo))
    return [float(np.clip(p, lo, hi)) for p in pts]


def compare(base: Fit, cand: Fit) -> dict[str, float]:
    """Model comparison of a candidate fit against the baseline fit on the same data."""
    d_bic = cand.bic - base.bic
    dk = cand.k - base.k
    p = lr_pvalue(base.chi2, cand.chi2, dk)
    return {"delta_bic": float(d_bic), "delta_chi2": float(base.chi2 - cand.chi2), "lr_p": p, "dk": dk}


def beats_baseline(cmp: dict[str, float]) -> bool:
    """True when the candidate is better than the baseline by more than noise.

    BIC lower by :data:`DELTA_BIC_MIN` or more, and (for a fitted magnitude) the likelihood
    ratio significant at :data:`P_MAX`.
    """
    ok = cmp["delta_bic"] <= -DELTA_BIC_MIN
    if cmp["dk"] >= 1:
        ok = ok and cmp["lr_p"] < P_MAX
    return bool(ok)


def bootstrap_shrinkage(sur_cal: Surrogate, sur_held: Surrogate, y_cal, s_cal, y_held, s_held,
                        effect: str, m_bounds, n_boot: int = 400, prior_sd: float = PRIOR_SD,
                        u_bounds=None, rng: np.random.Generator | None = None, level: float = 0.9,
                        scale_held=None, sur_cal_effect: Surrogate | None = None,
                        scale_held_after=None, sur_held_effect: Surrogate | None = None) -> tuple[float, float]:
    """Interval of the held-out shrinkage by a parametric bootstrap of the physical means.

    Every draw replaces the physical means by ``y + sigma * N(0, 1)`` (calibration and
    held-out rows), refits the baseline and the candidate on the calibration rows, predicts
    the held-out rows with the surrogates (re-anchored at the real runs by the caller), and
    computes the shrinkage.  ``s_cal``, ``s_held`` are the noise of the physical means (sds, or
    covariances: the draws are then correlated and the fits whitened);
    ``scale_held`` (default ``s_held``) the sigma of the held-out gap.  Returns the central
    ``level`` interval.  ``sur_cal_effect`` (default ``sur_cal``) is the candidate's own
    calibration surrogate when its slopes differ from the baseline's (secant-updated), and
    ``scale_held_after`` (default ``scale_held``) the sigma of the candidate's held-out gap
    when each model is judged with its own uncertainty, and ``sur_held_effect`` (default
    ``sur_held``) the candidate's held-out surrogate when its slopes there are its own.
    """
    rng = rng or np.random.default_rng(0)
    s_cal, s_held = np.asarray(s_cal, float), np.asarray(s_held, float)
    # a covariance (2-D) draws correlated noise through its Cholesky factor
    L_cal = np.linalg.cholesky(s_cal) if s_cal.ndim == 2 else np.diag(s_cal)
    L_held = np.linalg.cholesky(s_held) if s_held.ndim == 2 else np.diag(s_held)
    sh = np.sqrt(np.diag(L_held @ L_held.T)) if scale_held is None else np.asarray(scale_held, float)
    sa = sh if scale_held_after is None else np.asarray(scale_held_after, float)
    held1 = sur_held_effect or sur_held
    vals = []
    for _ in range(n_boot):
        yc = y_cal + L_cal @ rng.standard_normal(len(y_cal))
        yh = y_held + L_held @ rng.standard_normal(len(y_held))
        f0 = fit(sur_cal, yc, s_cal, prior_sd=prior_sd, u_bounds=u_bounds)
        f1 = fit(sur_cal_effect or sur_cal, yc, s_cal, effect=effect, m_bounds=m_bounds, prior_sd=prior_sd, u_bounds=u_bounds)
        g0 = gap(standardised(yh, sur_held.predict(f0.u), sh))
        g1 = gap(standardised(yh, held1.predict(f1.u, effect, f1.m if f1.m is not None else 1.0), sa))
        vals.append(shrinkage(g0, g1))
    vals = np.asarray(vals)
    vals = vals[np.isfinite(vals)]
    if not len(vals):
        return math.nan, math.nan
    a = 0.5 * (1.0 - level)
    return float(np.quantile(vals, a)), float(np.quantile(vals, 1.0 - a))


def pooled_variance(groups: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the within-group variance pooled over groups, and its degrees of freedom.

    ``groups[k]`` is an (n_k, rows) array of one point's runs (NaN = no value).  A row with no
    degree of freedom gets NaN.
    """
    ss, dof = None, None
    for g in groups:
        g = np.atleast_2d(np.asarray(g, float))
        ok = np.isfinite(g)
        n = ok.sum(axis=0)
        mean = np.where(n > 0, np.nansum(np.where(ok, g, 0.0), axis=0) / np.maximum(n, 1), 0.0)
        dev = np.where(ok, (g - mean) ** 2, 0.0).sum(axis=0)
        d = np.maximum(n - 1, 0)
        ss = dev if ss is None else ss + dev
        dof = d if dof is None else dof + d
    if ss is None:
        return np.array([]), np.array([])
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.where(dof > 0, ss / np.maximum(dof, 1), np.nan)
    return var, dof


def variance_test(sd_phys: float, n_phys: int, sd_model: float, dof_model: int) -> float:
    """Two-sided p of the F test that the physical and the model's seed variances are equal."""
    if not (n_phys > 1 and dof_model > 0 and sd_phys > 0 and sd_model > 0):
        return math.nan
    f = (sd_model / sd_phys) ** 2
    p = stats.f.cdf(f, dof_model, n_phys - 1)
    return float(min(1.0, 2.0 * min(p, 1.0 - p)))
