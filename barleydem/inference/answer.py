"""Uncertainty of the calibrated answer: interval, inverse-prediction region, bootstrap.

The target is met on a whole iso-surface of the fitted model, and the model is itself an
estimate.  Three views of the uncertainty, all from statsmodels' prediction errors:

* :func:`response_interval`: confidence interval of the mean response at the chosen point
  (``results.get_prediction(X).conf_int``); the coverage benchmark checks that the true
  response at the answer lies inside it;
* :func:`inverse_prediction_region`: every point of the box where the target is consistent
  with the model, ``{x : |y_hat(x) - T| <= t * sqrt(se_fit(x)^2 + s_T^2 / n_T)}`` (the
  calibration / inverse-prediction interval of Brown, *Measurement, Regression and
  Calibration*, 1993, ch. 2, extended to several factors), sampled with a scrambled Sobol
  sequence (:class:`scipy.stats.qmc.Sobol`), with per-factor ranges (the sample's extremes
  pushed to the region's edge, :func:`_exact_range`, so that a region reaching a face of the
  box has that face as its range's end) and a figure (:func:`plot_region`);
* :func:`bootstrap_answer`: a parametric bootstrap (Efron & Tibshirani 1993, ch. 6) of the
  chosen point: responses redrawn from the fitted model plus its residual noise, refitted,
  re-solved with the same rule (:func:`closest_solution`: the point of the iso-surface
  closest to the box centre, as :func:`barleydem.doe.optimize.solve_target` chooses).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import statsmodels.api as sm
from scipy import optimize, stats
from scipy.stats import qmc

from barleydem.doe.terms import is_parent, term_matrix

__all__ = ["backward_select", "packing_components", "coefficient_cov", "response_interval", "InverseRegion",
           "consistent_with_target", "inverse_prediction_region", "plot_region",
           "closest_solution", "BootstrapAnswer", "bootstrap_answer"]


def _X(fit, z) -> np.ndarray:
    return term_matrix(np.atleast_2d(np.asarray(z, float)), fit.factors, fit.terms)


def _exponents(fit) -> np.ndarray:
    """Exponent matrix (p, k) of the model's columns, read off ``term_matrix`` at 2 and 3.

    ``term_matrix`` evaluated at a point whose coordinates are distinct primes gives, per column,
    the product of the primes raised to the exponents; factoring that back is exact for the
    polynomial degrees used here (<= 2 per factor).  It keeps the term naming in one place
    (barleydem.doe.surface) while the bootstrap evaluates the polynomial without rebuilding names.
    """
    k = len(fit.factors)
    primes = np.array([2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37][:k], float)
    col = _X(fit, primes)[0]
    E = np.zeros((col.size, k))
    for j, v in enumerate(np.rint(col).astype(int)):
        for i, pr in enumerate(primes.astype(int)):
            while v % pr == 0 and v > 1:
                E[j, i] += 1
                v //= pr
    return E


def _fast_X(E: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    return lambda Z: np.prod(np.atleast_2d(Z)[:, None, :] ** E[None, :, :], axis=2)


def _fast_dX(E: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """``dX(z)`` of one point: the (k, p) derivatives of the model's columns along every factor."""
    k = E.shape[1]
    lower = [np.where(E[:, i] > 0, E[:, i] - 1.0, 0.0) for i in range(k)]

    def dX(z):
        z = np.asarray(z, float)
        out = np.empty((k, E.shape[0]))
        for i in range(k):
            Ei = E.copy()
            Ei[:, i] = lower[i]
            out[i] = E[:, i] * np.prod(z[None, :] ** Ei, axis=1)
        return out

    return dX


def _box(fit, lower, upper):
    k = len(fit.factors)
    lo = -np.ones(k) if lower is None else np.asarray(lower, float)
    up = np.ones(k) if upper is None else np.asarray(upper, float)
    return lo, up


def _to_nat(fit, z):
    low, high = np.asarray(fit.low, float), np.asarray(fit.high, float)
    return (low + high) / 2.0 + np.asarray(z, float) * (high - low) / 2.0


def packing_components(fit, groups) -> tuple[float, float, int]:
    """Between- and within-packing variance of a fit whose rows share packings: ``(s_b^2, s_w^2, J)``.

    ``groups`` labels every row of ``fit`` with its packing (the seed of a shared specimen).  The
    model's terms plus one dummy per packing are fitted by OLS; ``s_w^2`` is its residual mean
    square and ``s_b^2 = max(0, (MS_packing - s_w^2) / m0)`` the method-of-moments estimate with
    ``m0 = (N - sum n_j^2 / N) / (J - 1)`` (Searle, Casella & McCulloch, *Variance Components*,
    1992, sec. 3.6); ``J`` is the number of packings.
    """
    g = np.asarray(groups)
    labels, idx = np.unique(g, return_inverse=True)
    J, N = labels.size, g.size
    if J < 2 or J == N:
        return 0.0, float(fit.result.mse_resid), int(J)
    X = _X(fit, fit.coded)
    D = np.eye(J)[idx][:, 1:]
    y = np.asarray(fit.y if hasattr(fit, "y") else fit.result.model.endog, float)
    full = sm.OLS(y, np.column_stack([X, D])).fit()
    base = sm.OLS(y, X).fit()
    df_b = full.df_model - base.df_model
    if full.df_resid < 1 or df_b < 1:
        return 0.0, float(base.mse_resid), int(J)
    ms_b = (base.ssr - full.ssr) / df_b
    n_j = np.bincount(idx)
    m0 = (N - float(np.sum(n_j ** 2)) / N) / (J - 1)
    return float(max(0.0, (ms_b - full.mse_resid) / m0)), float(full.mse_resid), int(J)


def coefficient_cov(fit, groups=None) -> tuple[np.ndarray, float, str]:
    """Covariance of the fit's coefficients and the df of its t quantiles: ``(C, df, how)``.

    Without ``groups`` (or when the packings add no variance) the fit's own (statsmodels
    ``cov_params``: OLS, or HC3 when the fit used it) on its residual df.  With packings shared
    by the rows, the sandwich ``(X'X)^-1 X' S X (X'X)^-1`` with ``S = s_w^2 I + s_b^2 Z Z'``
    (:func:`packing_components`): a packing's offset is common to every point it starts, so it
    does not average out across the design; the df are then ``J - 1`` (the packings).
    """
    C = np.asarray(fit.result.cov_params(), float)
    df = float(fit.result.df_resid)
    if groups is None:
        return C, df, "the fit's own"
    s_b2, s_w2, J = packing_components(fit, groups)
    if s_b2 <= 0:
        return C, df, f"the fit's own (no packing-to-packing variance over {J} packings)"
    X = _X(fit, fit.coded)
    _, idx = np.unique(np.asarray(groups), return_inverse=True)
    Z = np.eye(J)[idx]
    S = s_w2 * np.eye(X.shape[0]) + s_b2 * Z @ Z.T
    B = np.linalg.pinv(X.T @ X) @ X.T
    return B @ S @ B.T, float(max(J - 1, 1)), (f"with the shared packings: packing-to-packing sd {math.sqrt(s_b2):.3g}, "
                                               f"within {math.sqrt(s_w2):.3g}, on {J - 1} df")


def response_interval(fit, point_coded, alpha: float = 0.05, groups=None) -> tuple[float, float, float, float]:
    """Confidence interval of the mean response at a coded point.

    Parameters
    ----------
    fit : barleydem.doe.surface.SurfaceFit
        Any object with ``result`` (statsmodels OLS results on the coded term matrix),
        ``factors`` and ``terms``.  For an interval that holds after term selection, pass the
        full model (the reduced one's standard errors ignore that its terms were chosen on the
        same data).
    point_coded : array_like, shape (k,)
    alpha : float
    groups : array_like, optional
        The packing of every row when packings are shared (:func:`coefficient_cov`).

    Returns
    -------
    low, high, predicted, se_fit : float
    """
    if groups is None:
        pr = fit.result.get_prediction(_X(fit, point_coded))
        lo, hi = np.asarray(pr.conf_int(alpha=alpha))[0]
        return float(lo), float(hi), float(np.asarray(pr.predicted_mean)[0]), float(np.asarray(pr.se_mean)[0])
    x = _X(fit, point_coded)[0]
    C, df, _ = coefficient_cov(fit, groups)
    pred, se = float(x @ np.asarray(fit.result.params)), float(math.sqrt(max(x @ C @ x, 0.0)))
    q = stats.t.ppf(1.0 - alpha / 2.0, df)
    return pred - q * se, pred + q * se, pred, se


@dataclass(frozen=True)
class InverseRegion:
    """The inverse-prediction region of a target (:func:`inverse_prediction_region`).

    Attributes
    ----------
    coded, natural : ndarray, shape (m, k)
        Sampled box points inside the region.
    fraction : float
        Share of the box (by volume) inside the region.
    range_coded, range_natural : ndarray, shape (k, 2)
        Per-factor min / max over the region (NaN when empty).
    n_sampled : int
    alpha, s_target, n_target : float, float, int
    factors : tuple of str
    statement : str
    """

    coded: np.ndarray
    natural: np.ndarray
    fraction: float
    range_coded: np.ndarray
    range_natural: np.ndarray
    n_sampled: int
    alpha: float
    s_target: float
    n_target: int
    factors: tuple
    statement: str


def _half_width(se_fit, df_fit, s_t, n_t, alpha):
    """t * sqrt(se_fit^2 + s_T^2 / n_T) with Welch-Satterthwaite df, per point."""
    v1, v2 = se_fit ** 2, (s_t ** 2 / n_t if s_t > 0 else 0.0)
    num = (v1 + v2) ** 2
    den = v1 ** 2 / df_fit + (v2 ** 2 / (n_t - 1) if v2 > 0 and n_t > 1 else 0.0)
    dof = np.where(den > 0, num / np.where(den > 0, den, 1.0), df_fit)
    return stats.t.ppf(1.0 - alpha / 2.0, dof) * np.sqrt(v1 + v2)


def _exact_range(inside: np.ndarray, lo: np.ndarray, up: np.ndarray, member: Callable[[np.ndarray], bool],
                 steps: int = 40) -> np.ndarray:
    """Per-factor (min, max) of a region, from its sampled points pushed to the region's edge.

    The sampled extremes of a region stop short of its true extremes by about the sample's
    spacing, and where the region reaches a face of the box the true solution can lie on that
    face (the nearest point of a true iso-surface often does): a range ending 1e-4 of the
    half-width inside the face misses it.  From each sampled extreme the coordinate is moved
    toward the box bound, keeping the others: to the bound itself when that point is in the
    region, else by bisection to the last point found inside.  Every returned extreme is
    attained by a point of the region (never an outward guess).
    """
    k = lo.size
    out = np.column_stack([inside.min(axis=0), inside.max(axis=0)])
    for i in range(k):
        for side, bound in ((0, lo[i]), (1, up[i])):
            x = inside[np.argmin(inside[:, i]) if side == 0 else np.argmax(inside[:, i])].copy()
            far = x.copy()
            far[i] = bound
            if member(far):
                out[i, side] = bound
                continue
            a, c = x[i], bound                        # a: inside, c: outside
            for _ in range(steps):
                m = 0.5 * (a + c)
                far[i] = m
                if member(far):
                    a = m
                else:
                    c = m
            out[i, side] = min(out[i, 0], a) if side == 0 else max(out[i, 1], a)
    return out


def consistent_with_target(fit, target: float, s_target: float = 0.0, n_target: int = 1, alpha: float = 0.05,
                           groups=None) -> Callable[[np.ndarray], np.ndarray]:
    """The inverse-prediction region's rule as a test of coded points: ``consistent(Z) -> bool (n,)``.

    ``|y_hat(z) - T| <= t * sqrt(se_fit(z)^2 + s_T^2 / n_T)``, with the coefficients' covariance
    and df of :func:`coefficient_cov` (``groups``: the packing of every row when packings are
    shared); the parameters are those of :func:`inverse_prediction_region`.
    """
    C, df, _ = coefficient_cov(fit, groups)
    b = np.asarray(fit.result.params, float)

    def consistent(Z) -> np.ndarray:
        X = _X(fit, Z)
        se = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", X, C, X), 0.0))
        return np.abs(X @ b - target) <= _half_width(se, df, float(s_target), int(n_target), alpha)

    return consistent


def inverse_prediction_region(fit, target: float, s_target: float = 0.0, n_target: int = 1,
                              lower=None, upper=None, alpha: float = 0.05, m: int = 14,
                              seed: int = 0, groups=None) -> InverseRegion:
    """Points of the box whose prediction is consistent with the target.

    Parameters
    ----------
    fit : barleydem.doe.surface.SurfaceFit
        The model used for the answer (``result``, ``factors``, ``terms``, ``low``, ``high``).
    target : float
    s_target, n_target : float, int
        Sd and number of the physical repeats (``s_T = value * cv / 100``); 0 ignores the
        target's own error.
    lower, upper : array_like, optional
        Coded box (default -1 .. +1).
    alpha : float
        The region is a ``1 - alpha`` confidence set for the points where the true mean
        response equals the target (pointwise).
    m : int
        ``2**m`` Sobol points.
    seed : int
    groups : array_like, optional
        The packing of every row when packings are shared (:func:`coefficient_cov`).

    Returns
    -------
    InverseRegion
    """
    lo, up = _box(fit, lower, upper)
    k = lo.size
    u = qmc.Sobol(d=k, scramble=True, seed=seed).random_base2(m)
    z = qmc.scale(u, lo, up) if k else u
    consistent = consistent_with_target(fit, target, s_target, n_target, alpha, groups)
    inside = consistent(z)
    zc = z[inside]
    nat = _to_nat(fit, zc) if zc.size else np.empty((0, k))
    if zc.shape[0]:
        rc = _exact_range(zc, lo, up, lambda x: bool(consistent(x[None, :])[0]))
        rn = np.clip(_to_nat(fit, rc.T).T, np.asarray(fit.low, float)[:, None], np.asarray(fit.high, float)[:, None])
    else:
        rc = rn = np.full((k, 2), np.nan)
    frac = float(inside.mean())
    st = (f"{100 * frac:.1f} % of the box is consistent with the target {target:g} at "
          f"{100 * (1 - alpha):.0f} % (model error and target sd {s_target:.3g} on {n_target} repeats)")
    if zc.shape[0]:
        st += ": " + "; ".join(f"{f} {a:.4g} .. {b:.4g}" for f, (a, b) in zip(fit.factors, rn))
    else:
        st += ": no point of the box is (the target is not reachable inside it)"
    return InverseRegion(zc, nat, frac, rc, rn, int(z.shape[0]), float(alpha), float(s_target), int(n_target),
                         tuple(fit.factors), st)


def plot_region(region: InverseRegion, path, chosen_natural=None, box_natural=None, max_points: int = 4000):
    """Pairwise projections of an inverse-prediction region (matplotlib, PNG).

    Parameters
    ----------
    region : InverseRegion
    path : path-like
        Output file.
    chosen_natural : array_like, optional
        The chosen point, marked.
    box_natural : (low, high), optional
        Axis limits per factor (the box in natural units).
    max_points : int
        Points drawn per panel (a random subset when more).

    Returns
    -------
    pathlib.Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(region.factors)
    pts = region.natural
    if pts.shape[0] > max_points:
        pts = pts[np.random.default_rng(0).choice(pts.shape[0], max_points, replace=False)]
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)] or [(0, 0)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(3.6 * len(pairs), 3.4), squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs):
        if i == j:
            ax.hist(pts[:, 0], bins=40, color="tab:blue", alpha=0.6)
            ax.set_xlabel(region.factors[0])
        else:
            ax.scatter(pts[:, i], pts[:, j], s=2, alpha=0.3, color="tab:blue", label="consistent with target")
            if chosen_natural is not None:
                c = np.asarray(chosen_natural, float)
                ax.plot(c[i], c[j], "r*", ms=12, label="chosen point")
            ax.set_xlabel(region.factors[i])
            ax.set_ylabel(region.factors[j])
            if box_natural is not None:
                ax.set_xlim(box_natural[0][i], box_natural[1][i])
                ax.set_ylim(box_natural[0][j], box_natural[1][j])
    if axes[0][0].get_legend_handles_labels()[0]:
        axes[0][0].legend(loc="best", fontsize=7)
    fig.suptitle(f"inverse-prediction region ({100 * (1 - region.alpha):.0f} %), "
                 f"{100 * region.fraction:.1f} % of the box", fontsize=9)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# ------------------------------------------------------------------ the chosen point and its bootstrap
def closest_solution(predict: Callable[[np.ndarray], np.ndarray], target: float, lower, upper,
                     preferred=None, starts: np.ndarray | None = None, tol: float = 1e-6,
                     gradient: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray | None:
    """The point of ``{predict(x) = target}`` inside the box closest to ``preferred`` (SLSQP).

    The same rule as :func:`barleydem.doe.optimize.solve_target` (closest to the design centre by
    default), cheap enough to repeat in a bootstrap.

    Parameters
    ----------
    predict : callable
        Vectorised: ``predict(Z) -> y`` for coded points ``Z`` of shape ``(m, k)``.
    target : float
    lower, upper : array_like
        Coded box.
    preferred : array_like, optional
        Default the box centre.
    starts : ndarray, optional
        Candidate points (e.g. a Sobol sample); the ones predicted nearest the target are used
        as SLSQP starts.
    tol : float
        Accepted ``|predict(x) - target|``.
    gradient : callable, optional
        ``gradient(x) -> (k,)`` of ``predict`` at one coded point (analytic derivatives make
        SLSQP cheaper; default finite differences).

    Returns
    -------
    ndarray or None
        None when no point of the box meets the target.
    """
    lo, up = np.asarray(lower, float), np.asarray(upper, float)
    pref = (lo + up) / 2.0 if preferred is None else np.asarray(preferred, float)
    if starts is None:
        starts = qmc.scale(qmc.Sobol(d=lo.size, scramble=True, seed=1).random_base2(8), lo, up)
    ys = predict(starts)
    if not (ys.min() <= target <= ys.max()):
        return None
    gap = np.abs(ys - target)
    cand = starts[np.argsort(gap + 1e-3 * np.linalg.norm(starts - pref, axis=1))[:4]]
    f = lambda x: float(predict(x[None, :])[0]) - target  # noqa: E731
    con = {"type": "eq", "fun": f, **({"jac": gradient} if gradient is not None else {})}
    best, best_d = None, np.inf
    for x0 in [np.clip(pref, lo, up), *cand[:2]]:
        r = optimize.minimize(lambda x: float(np.sum((x - pref) ** 2)), x0, method="SLSQP",
                              jac=lambda x: 2.0 * (x - pref), bounds=list(zip(lo, up)), constraints=[con],
                              options={"ftol": 1e-12, "maxiter": 200})
        x = np.clip(r.x, lo, up)
        if abs(f(x)) <= tol * max(1.0, abs(target)):
            d = float(np.linalg.norm(x - pref))
            if d < best_d:
                best, best_d = x, d
    return best


def backward_select(fit, alpha: float, robust: str | None = None) -> Callable[[np.ndarray], list[str]]:
    """``select(y)``: the terms of ``fit`` that :func:`barleydem.doe.surface.reduce_model`'s rule keeps for
    responses ``y`` at ``fit``'s rows (hierarchical backward elimination on the partial t-tests,
    HC3 with ``robust="hc3"``), without building an ANOVA table per draw (for the bootstrap)."""
    X = _X(fit, fit.coded)
    names = list(fit.terms)

    def select(y):
        terms = list(names)
        while terms:
            cols = [0] + [1 + names.index(t) for t in terms]
            res = sm.OLS(y, X[:, cols]).fit(**({"cov_type": "HC3"} if robust == "hc3" else {}))
            p = dict(zip(terms, np.asarray(res.pvalues)[1:]))
            cand = [t for t in terms if p[t] > alpha and not any(is_parent(t, o, fit.factors) for o in terms)]
            if not cand:
                break
            terms.remove(max(cand, key=lambda t: p[t]))
        return terms

    return select


@dataclass(frozen=True)
class BootstrapAnswer:
    """Result of :func:`bootstrap_answer`.

    Attributes
    ----------
    points_coded, points_natural : ndarray, shape (m, k)
        The re-solved chosen point of every draw that could reach the target.
    sd_natural : ndarray, shape (k,)
        Sd of the chosen point per factor (natural units).
    response_at_points : ndarray, shape (m,)
        The fitted model (the bootstrap's "truth") at every re-solved point.
    response_sd : float
        Sd of ``response_at_points``: how far from the target the answer's true response
        typically is.
    response_rms_error : float
        RMS of ``response_at_points - target``.
    n_draws, n_reached : int
    statement : str
    """

    points_coded: np.ndarray
    points_natural: np.ndarray
    sd_natural: np.ndarray
    response_at_points: np.ndarray
    response_sd: float
    response_rms_error: float
    n_draws: int
    n_reached: int
    statement: str


def bootstrap_answer(fit, target: float, lower=None, upper=None, n_boot: int = 150, seed: int = 0,
                     sigma: float | None = None, select: Callable[[np.ndarray], Sequence[str]] | None = None,
                     groups=None, sd_between: float = 0.0) -> BootstrapAnswer:
    """Parametric bootstrap of the chosen point, with the whole term selection redone per draw.

    Each draw replaces the responses by ``fitted + N(0, sigma^2)`` (``sigma`` the model's
    residual sd by default; plus one ``N(0, sd_between^2)`` offset per packing of ``groups``
    when packings are shared), redoes the term selection (``select(y)`` -> the terms kept, a
    subset of ``fit.terms``; default: keep them all), refits them by OLS and re-solves with
    :func:`closest_solution` in the same box.  ``fit`` is the model the draws come from: pass
    the full model with ``select`` so that the spread includes the selection's own.

    Parameters
    ----------
    fit : barleydem.doe.surface.SurfaceFit
        Uses ``result``, ``coded``, ``factors``, ``terms``, ``low``, ``high``.
    target : float
    lower, upper : array_like, optional
        Coded box (default -1 .. +1).
    n_boot : int
    seed : int
    sigma : float, optional
        Noise sd of the draws (default ``sqrt(MS_residual)``).

    Returns
    -------
    BootstrapAnswer
    """
    lo, up = _box(fit, lower, upper)
    rng = np.random.default_rng(seed)
    X = _X(fit, fit.coded)
    b0 = np.asarray(fit.result.params, float)
    mu = X @ b0
    s = math.sqrt(float(fit.result.mse_resid)) if sigma is None else float(sigma)
    starts = qmc.scale(qmc.Sobol(d=lo.size, scramble=True, seed=seed + 1).random_base2(9), lo, up)
    E = _exponents(fit)
    fx, dfx = _fast_X(E), _fast_dX(E)
    if not np.allclose(fx(starts[:8]), _X(fit, starts[:8])):  # pragma: no cover - guards _exponents
        raise AssertionError("fast term evaluation disagrees with surface.term_matrix")
    if groups is not None and sd_between > 0:
        _, gidx = np.unique(np.asarray(groups), return_inverse=True)
    else:
        gidx = None
    cols = {t: 1 + j for j, t in enumerate(fit.terms)}
    pts = []
    for _ in range(int(n_boot)):
        y = mu + rng.normal(0.0, s, mu.size)
        if gidx is not None:
            y = y + rng.normal(0.0, sd_between, gidx.max() + 1)[gidx]
        keep = [0] + sorted(cols[t] for t in (select(y) if select is not None else fit.terms))
        b = np.zeros(X.shape[1])
        b[keep] = np.linalg.lstsq(X[:, keep], y, rcond=None)[0]
        pred = lambda Z, b=b: fx(Z) @ b  # noqa: E731
        x = closest_solution(pred, target, lo, up, starts=starts, gradient=lambda z, b=b: dfx(z) @ b)
        if x is not None:
            pts.append(x)
    k = lo.size
    P = np.array(pts) if pts else np.empty((0, k))
    nat = _to_nat(fit, P) if pts else P
    resp = _X(fit, P) @ b0 if pts else np.empty(0)
    sd_nat = nat.std(axis=0, ddof=1) if len(pts) > 1 else np.full(k, np.nan)
    rsd = float(resp.std(ddof=1)) if len(pts) > 1 else math.nan
    rms = float(np.sqrt(np.mean((resp - target) ** 2))) if len(pts) else math.nan
    st = (f"parametric bootstrap, {len(pts)} of {n_boot} draws reached the target in the box: sd of the chosen "
          f"point " + ", ".join(f"{f} {v:.3g}" for f, v in zip(fit.factors, sd_nat))
          + f"; sd of the response there {rsd:.3g} (RMS from the target {rms:.3g})")
    return BootstrapAnswer(P, nat, sd_nat, resp, rsd, rms, int(n_boot), len(pts), st)
