"""A Gaussian-process surrogate of one response over a coded box (scikit-learn), and what it says
about a target: the probability of landing inside the target band, the next point to run and the
solution set.

The surrogate is fitted to per-point means in coded units.  For a noisy response the
observation noise is not learnt from the means: it is the replicate scatter (pooled
within-point variance ``s^2``), entered as a white-noise term ``s^2 / n_i`` per point
(scikit-learn's ``alpha``).  A deterministic response has no seed noise, but it need not be
smooth: the bend stem's peak load moves by a few percent between parameter sets 0.04 coded
units apart, against the trend (docs/measurements.md), because which bond breaks first
changes.  So its surrogate gets a white-noise kernel term whose level is fitted by maximum
likelihood (a "nugget", bounded from 1e-6 to 0.5 of the standardised variance): a smooth
response fits it to ~0 and is interpolated, a rough one gets a smooth trend and an honest
predictive sd.  The kernel is a constant times an anisotropic Matern 5/2 (one length scale per
factor, so a factor with no effect gets a long one).

Everything here is pure (no runs, no files): :mod:`barleydem.calibration.adaptive` drives the campaign.
"""
from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats
from scipy.stats import qmc

log = logging.getLogger(__name__)

__all__ = ["Surrogate", "fit_surrogate", "band_probability", "NextPoint", "next_point", "solution_set",
           "start_design", "pooled_variance", "iso_points"]

#: numerical jitter of a deterministic response (relative to the standardised variance 1)
JITTER = 1e-8


def start_design(k: int, n: int, seed: int) -> np.ndarray:
    """A space-filling start of ``n`` coded points in [-1, 1]^k (scipy's optimised Latin hypercube).

    The first point is the box centre (the study's preferred point, and where replicate
    scatter is measured); the other ``n - 1`` are a Latin hypercube, optimised for its
    centred discrepancy, drawn with ``seed``.
    """
    if n < 1:
        raise ValueError("a start design needs at least one point")
    rest = np.empty((0, k))
    if n > 1:
        lhs = qmc.LatinHypercube(d=k, optimization="random-cd", rng=np.random.default_rng(seed))
        rest = 2.0 * lhs.random(n - 1) - 1.0
    return np.vstack([np.zeros((1, k)), rest])


def pooled_variance(groups: list[np.ndarray]) -> tuple[float, int]:
    """Pooled within-group variance of the replicate groups and its degrees of freedom."""
    ss, df = 0.0, 0
    for y in groups:
        y = np.asarray(y, float)
        if y.size > 1:
            ss += float(np.sum((y - y.mean()) ** 2))
            df += y.size - 1
    return (ss / df if df else math.nan), df


@dataclass
class Surrogate:
    """A fitted GP over coded points (its predictions in the response's units)."""

    model: Any
    k: int
    y_mean: float
    y_sd: float
    noise_var: float            # per-run variance used (0 for a deterministic response)
    z: np.ndarray               # the fitted points (coded) and their means
    y: np.ndarray
    n: np.ndarray               # runs per point

    def predict(self, z, return_std: bool = False):
        """Posterior mean (and sd) of the response's mean at coded points ``z``."""
        z = np.atleast_2d(np.asarray(z, float)).reshape(-1, self.k)
        if return_std:
            m, s = self.model.predict(z, return_std=True)
            return self.y_mean + self.y_sd * m, self.y_sd * s
        return self.y_mean + self.y_sd * self.model.predict(z)

    def mean(self, z) -> float:
        """Posterior mean at one coded point (a scalar, for the optimisers).

        Computed as ``k(z, X) @ alpha`` from the fitted model: the optimisers call it tens of
        thousands of times, and scikit-learn's ``predict`` validates its input every time.
        """
        kz = self.model.kernel_(np.asarray(z, float).reshape(1, self.k), self.model.X_train_)
        return self.y_mean + self.y_sd * float((kz @ self.model.alpha_).ravel()[0])

    def kernel_text(self) -> str:
        """The fitted kernel (for the record)."""
        return str(self.model.kernel_)

    @property
    def roughness_sd(self) -> float:
        """The fitted white-noise sd (response units) of a deterministic response; 0 without that term."""
        k = self.model.kernel_
        level = getattr(getattr(k, "k2", None), "noise_level", None)
        return 0.0 if level is None else float(np.sqrt(level)) * self.y_sd


def fit_surrogate(z: np.ndarray, y: np.ndarray, n: np.ndarray | None = None, noise_var: float = 0.0,
                  seed: int = 0) -> Surrogate:
    """Fit the GP to per-point means ``y`` at coded points ``z``.

    Parameters
    ----------
    z : ndarray, shape (m, k)
    y : ndarray, shape (m,)
        Mean response per point.
    n : ndarray, optional
        Runs averaged per point (default 1).
    noise_var : float
        Per-run variance from the replicate scatter; 0 for a deterministic response (its
        roughness is then fitted as a white-noise kernel term).
    seed : int
        Seed of the hyper-parameter optimiser's restarts.
    """
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    z = np.asarray(z, float)
    y = np.asarray(y, float)
    k = z.shape[1]
    n = np.ones(len(y)) if n is None else np.asarray(n, float)
    y_mean = float(y.mean())
    y_sd = float(y.std()) or 1.0
    ys = (y - y_mean) / y_sd
    alpha = (noise_var / n) / y_sd ** 2 if noise_var > 0 else np.full(len(y), JITTER)
    kernel = ConstantKernel(1.0, (1e-2, 1e2)) * Matern(np.ones(k), (5e-2, 2e1), nu=2.5)
    if noise_var <= 0:
        kernel = kernel + WhiteKernel(1e-3, (1e-6, 0.5))
    gp = GaussianProcessRegressor(kernel, alpha=np.maximum(alpha, JITTER), normalize_y=False,
                                  n_restarts_optimizer=4, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # a length scale at its bound is an answer too
        gp.fit(z, ys)
    return Surrogate(gp, k, y_mean, y_sd, float(noise_var), z, y, n)


def band_probability(mu, sd, target: float, tol: float) -> np.ndarray:
    """P(target - tol <= f <= target + tol) under the normal posterior N(mu, sd^2)."""
    mu, sd = np.asarray(mu, float), np.maximum(np.asarray(sd, float), 1e-12)
    return stats.norm.cdf((target + tol - mu) / sd) - stats.norm.cdf((target - tol - mu) / sd)


@dataclass(frozen=True)
class NextPoint:
    """The acquisition's answer: where to run next (coded) and how sure the surrogate is there."""

    z: np.ndarray
    p_in: float                 # posterior probability of landing inside the band
    mean: float
    sd: float
    n_candidates: int
    rule: str


def iso_points(sur: Surrogate, target: float, seed: int = 0, n: int = 1024, polish: int = 4):
    """Points where the posterior mean meets ``target``, and the one nearest the box centre.

    Sobol points of the box on the other side of the target from the centre are joined to the
    centre and the crossing found on each segment (Brent); the ``polish`` crossings nearest
    the centre start an SLSQP search for the iso-surface point nearest the centre.  Cheaper
    than :func:`barleydem.doe.optimize.solve_target` (no multi-start box extremes), which the
    surrogate loop would call at every step.

    Returns
    -------
    best : ndarray or None
        The iso-surface point nearest the centre (None when no Sobol point lies across the
        target from the centre, i.e. the mean does not reach it over the box).
    sample : ndarray, shape (m, k)
        The crossings found.
    span : (float, float)
        Least and greatest mean over the Sobol points and the centre.
    """
    from scipy import optimize as sopt

    k = sur.k
    pts = 2.0 * qmc.Sobol(d=k, scramble=True, rng=np.random.default_rng(seed)).random(n) - 1.0
    mu = sur.predict(pts)
    c = sur.mean(np.zeros(k))
    span = (float(min(mu.min(), c)), float(max(mu.max(), c)))
    if c == target:
        return np.zeros(k), np.zeros((1, k)), span
    across = pts[np.sign(mu - target) != np.sign(c - target)]
    sample = []
    for q in across[:200]:
        g = lambda t: sur.mean(t * q) - target  # noqa: E731
        sample.append(sopt.brentq(g, 0.0, 1.0, xtol=1e-10) * q)
    if not sample:
        return None, np.empty((0, k)), span
    sample = np.array(sample)
    order = np.argsort(np.linalg.norm(sample, axis=1))
    best = sample[order[0]]
    cons = {"type": "eq", "fun": lambda z: sur.mean(z) - target}
    for z0 in sample[order[:polish]]:
        r = sopt.minimize(lambda z: float(z @ z), z0, method="SLSQP", bounds=[(-1.0, 1.0)] * k,
                          constraints=[cons], options={"ftol": 1e-12, "maxiter": 200})
        z = np.clip(r.x, -1.0, 1.0)
        if abs(sur.mean(z) - target) <= 1e-6 * max(1.0, abs(target)) and z @ z < best @ best:
            best = z
    return best, sample, span


def _candidates(sur: Surrogate, target: float, n: int, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Sobol points of the box plus points of the posterior mean's iso-surface; and the
    iso-surface point nearest the centre (None when the mean does not reach the target)."""
    k = sur.k
    sob = 2.0 * qmc.Sobol(d=k, scramble=True, rng=np.random.default_rng(seed + 1)).random(n) - 1.0
    best, sample, _ = iso_points(sur, target, seed)
    pts = [np.zeros((1, k)), sob, sample]
    if best is not None:
        pts += [best[None, :], np.outer(np.linspace(0.0, 1.0, 11), best)]
    return np.vstack(pts), best


def next_point(sur: Surrogate, target: float, tol: float, p_stop: float, seed: int = 0,
               n_candidates: int = 1024, min_distance: float = 0.0) -> NextPoint:
    """The next point: where the posterior mean meets the target nearest the box centre, when it is likely.

    The study's rule picks the point of the target's iso-surface nearest the centre; here
    that point ``x*`` of the posterior mean is the answer when the surrogate is at least
    ``p_stop`` sure that the response there lies within ``target +- tol`` (the caller then
    verifies it), and the next run while its probability is at least half the best of the
    candidates (a secant-like step).  Otherwise (the surrogate knows little there) the run
    goes to the candidate nearest the centre among those within half the best probability.
    ``min_distance`` (coded) keeps the next run away from the points already run: a
    deterministic response's run there would repeat a value already known.
    """
    cand, best = _candidates(sur, target, n_candidates, seed)
    if min_distance > 0:
        far = np.min(np.linalg.norm(cand[:, None, :] - sur.z[None, :, :], axis=2), axis=1) >= min_distance
        cand = cand[far] if far.any() else cand
        if best is not None and np.min(np.linalg.norm(sur.z - best, axis=1)) < min_distance:
            best = None
    mu, sd = sur.predict(cand, return_std=True)
    p = band_probability(mu, sd, target, tol)
    if best is not None:
        mb, sb = sur.predict(best, return_std=True)
        pb = float(band_probability(mb, sb, target, tol)[0])
        if pb >= p_stop:
            return NextPoint(best, pb, float(mb[0]), float(sb[0]), len(cand),
                             f"iso-surface point nearest the centre, P(in band) >= {p_stop:g}")
        if pb >= 0.5 * p.max():
            return NextPoint(best, pb, float(mb[0]), float(sb[0]), len(cand),
                             "iso-surface point nearest the centre")
    pool = np.flatnonzero(p >= 0.5 * p.max())
    i = pool[np.argmin(np.linalg.norm(cand[pool], axis=1) + 1e-9 * (1.0 - p[pool]))]
    return NextPoint(cand[i].copy(), float(p[i]), float(mu[i]), float(sd[i]), len(cand),
                     "nearest the centre with P(in band) >= half the best")


def solution_set(sur: Surrogate, target: float, box, s_target: float = 0.0, n_target: int = 1, n: int = 4096,
                 seed: int = 0, keep: int = 50, z_crit: float = 1.96) -> dict[str, Any]:
    """The parameter sets where the target is consistent with the surrogate: its inverse-prediction region.

    A point belongs when ``|mean(x) - target| <= z_crit * sqrt(sd(x)^2 + s_T^2 / n_T)``: the
    posterior mean misses the target by less than its own uncertainty there (``sd``, the
    posterior sd of the mean response) and the target's (``s_target`` on ``n_target``
    repeats), as the study's inverse-prediction region does with its fit's standard error.
    With few runs the surrogate cannot exclude much of the box, and the set says so.  Returns
    the JSON form shared with the study's region: ``{"factors": {f: [lo, hi]}, "points": [...],
    "rule": str}`` (natural units; ``points`` are up to ``keep`` members, nearest the centre
    first), plus ``n`` (members found of the candidates tried) and ``fraction``.
    """
    k = sur.k
    _, sample, _ = iso_points(sur, target, seed + 2, polish=0)
    cand = np.vstack([2.0 * qmc.Sobol(d=k, scramble=True, rng=np.random.default_rng(seed)).random(n) - 1.0, sample])
    mu, sd = sur.predict(cand, return_std=True)
    half = z_crit * np.sqrt(sd ** 2 + (s_target ** 2 / n_target if s_target > 0 else 0.0))
    inside = np.abs(mu - target) <= half
    member = cand[inside]
    member = member[np.argsort(np.linalg.norm(member, axis=1))]
    nat = box.to_natural(member) if len(member) else np.empty((0, k))
    ranges = {f: ([float(nat[:, i].min()), float(nat[:, i].max())] if len(nat) else [math.nan, math.nan])
              for i, f in enumerate(box.names)}
    return {"factors": ranges, "points": [{f: float(v) for f, v in zip(box.names, row)} for row in nat[:keep]],
            "rule": (f"Gaussian-process posterior mean within {z_crit:g} x sqrt(posterior sd^2 + target sd^2 / n) "
                     f"(target sd {s_target:.3g} on {n_target}) of {target:g}; {len(member)} of {len(cand)} box "
                     f"points (Sobol and iso-surface samples)"),
            "n": int(len(member)), "fraction": float(inside[:n].mean())}
