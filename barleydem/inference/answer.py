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
  sequence (:class:`scipy.stats.qmc.Sobol`), with per-factor ranges and a figure
  (:func:`plot_region`);
* :func:`bootstrap_answer`: a parametric bootstrap (Efron & Tibshirani 1993, ch. 6) of the
  chosen point: responses redrawn from the fitted model plus its residual noise, refitted,
  re-solved with the same rule (:func:`closest_solution`: the point of the iso-surface
  closest to the box centre, as :func:`barleydem.optimize.solve_target` chooses).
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

__all__ = ["response_interval", "InverseRegion", "inverse_prediction_region", "plot_region",
           "closest_solution", "BootstrapAnswer", "bootstrap_answer"]


def _X(fit, z) -> np.ndarray:
    from ..surface import term_matrix

    return term_matrix(np.atleast_2d(np.asarray(z, float)), fit.factors, fit.terms)


def _exponents(fit) -> np.ndarray:
    """Exponent matrix (p, k) of the model's columns, read off ``term_matrix`` at 2 and 3.

    ``term_matrix`` evaluated at a point whose coordinates are distinct primes gives, per column,
    the product of the primes raised to the exponents; factoring that back is exact for the
    polynomial degrees used here (<= 2 per factor).  It keeps the term naming in one place
    (barleydem.surface) while the bootstrap evaluates the polynomial without rebuilding names.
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


def _box(fit, lower, upper):
    k = len(fit.factors)
    lo = -np.ones(k) if lower is None else np.asarray(lower, float)
    up = np.ones(k) if upper is None else np.asarray(upper, float)
    return lo, up


def _to_nat(fit, z):
    low, high = np.asarray(fit.low, float), np.asarray(fit.high, float)
    return (low + high) / 2.0 + np.asarray(z, float) * (high - low) / 2.0


def response_interval(fit, point_coded, alpha: float = 0.05) -> tuple[float, float, float, float]:
    """Confidence interval of the mean response at a coded point (statsmodels ``get_prediction``).

    Parameters
    ----------
    fit : barleydem.surface.SurfaceFit
        Any object with ``result`` (statsmodels OLS results on the coded term matrix),
        ``factors`` and ``terms``.
    point_coded : array_like, shape (k,)
    alpha : float

    Returns
    -------
    low, high, predicted, se_fit : float
    """
    pr = fit.result.get_prediction(_X(fit, point_coded))
    lo, hi = np.asarray(pr.conf_int(alpha=alpha))[0]
    return float(lo), float(hi), float(np.asarray(pr.predicted_mean)[0]), float(np.asarray(pr.se_mean)[0])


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


def inverse_prediction_region(fit, target: float, s_target: float = 0.0, n_target: int = 1,
                              lower=None, upper=None, alpha: float = 0.05, m: int = 14,
                              seed: int = 0) -> InverseRegion:
    """Points of the box whose prediction is consistent with the target.

    Parameters
    ----------
    fit : barleydem.surface.SurfaceFit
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

    Returns
    -------
    InverseRegion
    """
    lo, up = _box(fit, lower, upper)
    k = lo.size
    u = qmc.Sobol(d=k, scramble=True, seed=seed).random_base2(m)
    z = qmc.scale(u, lo, up) if k else u
    pr = fit.result.get_prediction(_X(fit, z))
    yhat, se = np.asarray(pr.predicted_mean), np.asarray(pr.se_mean)
    hw = _half_width(se, float(fit.result.df_resid), float(s_target), int(n_target), alpha)
    inside = np.abs(yhat - target) <= hw
    zc = z[inside]
    nat = _to_nat(fit, zc) if zc.size else np.empty((0, k))
    if zc.shape[0]:
        rc = np.column_stack([zc.min(axis=0), zc.max(axis=0)])
        rn = np.column_stack([nat.min(axis=0), nat.max(axis=0)])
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
                     preferred=None, starts: np.ndarray | None = None, tol: float = 1e-6) -> np.ndarray | None:
    """The point of ``{predict(x) = target}`` inside the box closest to ``preferred`` (SLSQP).

    The same rule as :func:`barleydem.optimize.solve_target` (closest to the design centre by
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
    best, best_d = None, np.inf
    for x0 in [np.clip(pref, lo, up), *cand[:2]]:
        r = optimize.minimize(lambda x: float(np.sum((x - pref) ** 2)), x0, method="SLSQP",
                              bounds=list(zip(lo, up)), constraints=[{"type": "eq", "fun": f}],
                              options={"ftol": 1e-12, "maxiter": 200})
        x = np.clip(r.x, lo, up)
        if abs(f(x)) <= tol * max(1.0, abs(target)):
            d = float(np.linalg.norm(x - pref))
            if d < best_d:
                best, best_d = x, d
    return best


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
                     sigma: float | None = None) -> BootstrapAnswer:
    """Parametric bootstrap of the chosen point.

    Each draw replaces the responses by ``fitted + N(0, sigma^2)`` (``sigma`` the model's
    residual sd by default), refits the same terms by OLS (statsmodels), and re-solves with
    :func:`closest_solution` in the same box.

    Parameters
    ----------
    fit : barleydem.surface.SurfaceFit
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
    fx = _fast_X(_exponents(fit))
    if not np.allclose(fx(starts[:8]), _X(fit, starts[:8])):  # pragma: no cover - guards _exponents
        raise AssertionError("fast term evaluation disagrees with surface.term_matrix")
    pts = []
    for _ in range(int(n_boot)):
        b = np.asarray(sm.OLS(mu + rng.normal(0.0, s, mu.size), X).fit().params)
        pred = lambda Z, b=b: fx(Z) @ b  # noqa: E731
        x = closest_solution(pred, target, lo, up, starts=starts)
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
