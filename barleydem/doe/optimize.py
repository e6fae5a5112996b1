"""Meet a scalar target with a fitted response surface inside a coded box (scipy).

A single target value is met on a whole iso-surface of parameter sets, so
:func:`solve_target` reports, besides one chosen point,

1. whether the box can reach the target at all: the predicted minimum and
   maximum over the box (multi-start L-BFGS-B) must bracket it; if they do
   not, the result says so plainly (``status = "above_box"`` when the target
   is above the box maximum, ``"below_box"`` when below the minimum) and
   gives the box extreme nearest the target so the caller can extend the
   path beyond the box - it never silently returns a corner as an optimum;
2. the point of the iso-surface closest to the design centre (or to a
   preferred point), found with SLSQP under the equality constraint
   ``f(x) = target`` from several starts;
3. a sample of the solution set (random points of the box pushed onto the
   iso-surface by root finding along the segment to the box extreme on the
   other side of the target) and the per-factor range it covers;
4. the chosen point rounded to practical precision in natural units, with
   the prediction there.
"""
from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy import optimize

from barleydem.box import Box

log = logging.getLogger(__name__)

__all__ = ["TargetSolution", "box_extremes", "solve_target", "round_point"]


@dataclass(frozen=True)
class TargetSolution:
    """Result of :func:`solve_target` (coded and natural units).

    Attributes
    ----------
    status : str
        ``"ok"``, ``"above_box"`` (target above the predicted maximum over the
        box) or ``"below_box"`` (target below the predicted minimum).
    reachable : bool
        ``status == "ok"``.
    message : str
        Plain statement of the outcome.
    target : float
    box_min, box_max : float
        Predicted minimum / maximum over the box.
    argmin_coded, argmax_coded : ndarray
        Where they occur.
    point_coded, point_natural : ndarray or None
        Chosen point (closest on the iso-surface to the preferred point);
        None when unreachable.
    predicted : float or None
        Prediction at the chosen point.
    distance : float or None
        Coded Euclidean distance from the preferred point.
    sample_coded, sample_natural : ndarray, shape (m, k)
        Points of the solution set inside the box (empty when unreachable).
    range_coded, range_natural : ndarray, shape (k, 2)
        Per-factor min / max covered by the sample (NaN when unreachable).
    rounded_natural, rounded_coded : ndarray or None
        Chosen point rounded to practical precision.
    rounded_predicted : float or None
        Prediction at the rounded point.
    rounded_in_box : bool or None
        Whether the rounded point is still inside the box.
    nearest_extreme_coded : ndarray
        The box extreme closest to the target (argmax when ``above_box``,
        argmin when ``below_box``; the chosen point when ``ok``).
    """

    status: str
    reachable: bool
    message: str
    target: float
    box_min: float
    box_max: float
    argmin_coded: np.ndarray
    argmax_coded: np.ndarray
    point_coded: np.ndarray | None
    point_natural: np.ndarray | None
    predicted: float | None
    distance: float | None
    sample_coded: np.ndarray
    sample_natural: np.ndarray
    range_coded: np.ndarray
    range_natural: np.ndarray
    rounded_natural: np.ndarray | None
    rounded_coded: np.ndarray | None
    rounded_predicted: float | None
    rounded_in_box: bool | None
    nearest_extreme_coded: np.ndarray


def _scalar(f: Callable) -> Callable[[np.ndarray], float]:
    return lambda x: float(np.asarray(f(np.asarray(x, dtype=float))).ravel()[0])


def box_extremes(f: Callable, lower: np.ndarray, upper: np.ndarray, n_starts: int = 20,
                 rng: np.random.Generator | None = None) -> tuple[float, np.ndarray, float, np.ndarray]:
    """Predicted minimum and maximum of ``f`` over a box (multi-start L-BFGS-B).

    Parameters
    ----------
    f : callable
        ``f(x) -> float`` on a coded point ``x`` of shape ``(k,)``.
    lower, upper : ndarray
        Box bounds per factor.
    n_starts : int
        Random starts, in addition to the centre and (for k <= 8) all corners.
    rng : numpy.random.Generator, optional

    Returns
    -------
    fmin, xmin, fmax, xmax
    """
    rng = np.random.default_rng(0) if rng is None else rng
    k = lower.size
    starts = [(lower + upper) / 2.0]
    if k <= 8:
        starts += [np.array(c, dtype=float) for c in itertools.product(*zip(lower, upper))]
    starts += list(rng.uniform(lower, upper, size=(n_starts, k)))
    bounds = list(zip(lower, upper))
    best = {1: (np.inf, None), -1: (np.inf, None)}
    for sign in (1, -1):
        for x0 in starts:
            r = optimize.minimize(lambda x: sign * f(x), x0, method="L-BFGS-B", bounds=bounds)
            x = np.clip(r.x, lower, upper)
            v = sign * f(x)
            if v < best[sign][0]:
                best[sign] = (v, x)
    (vmin, xmin), (vmax, xmax) = best[1], best[-1]
    return float(vmin), xmin, float(-vmax), xmax


def round_point(nat: np.ndarray, decimals=None, sig_figs=None) -> np.ndarray:
    """Round a natural-unit point to practical precision, per factor.

    Parameters
    ----------
    nat : ndarray, shape (k,)
    decimals : int or sequence of int, optional
        Decimal places per factor (``numpy.round`` semantics, negative allowed).
    sig_figs : int or sequence of int, optional
        Significant figures per factor (used when ``decimals`` is None;
        default 2 significant figures).

    Returns
    -------
    ndarray
        E.g. ``(3.12e10, 6.66e9, 0.354)`` with 2 significant figures gives
        ``(3.1e10, 6.7e9, 0.35)``.
    """
    x = np.asarray(nat, dtype=float)
    k = x.size
    if decimals is not None:
        d = np.broadcast_to(np.asarray(decimals, dtype=int), (k,))
        return np.array([round(float(v), int(di)) for v, di in zip(x, d)])
    s = np.broadcast_to(np.asarray(2 if sig_figs is None else sig_figs, dtype=int), (k,))
    out = []
    for v, si in zip(x, s):
        if v == 0 or not np.isfinite(v):
            out.append(float(v))
            continue
        mag = int(np.floor(np.log10(abs(v))))
        out.append(round(float(v), int(si) - 1 - mag))
    return np.array(out)


def _closest_on_surface(f, target, pref, lower, upper, starts, tol):
    bounds = list(zip(lower, upper))
    cons = {"type": "eq", "fun": lambda x: f(x) - target}
    best_x, best_d = None, np.inf
    for x0 in starts:
        r = optimize.minimize(lambda x: float(np.sum((x - pref) ** 2)), x0, method="SLSQP",
                              bounds=bounds, constraints=[cons],
                              options={"ftol": 1e-12, "maxiter": 300})
        x = np.clip(r.x, lower, upper)
        if abs(f(x) - target) > tol:
            continue
        d = float(np.linalg.norm(x - pref))
        if d < best_d:
            best_x, best_d = x, d
    return best_x, best_d


def _root_on_segment(f, target, a, b):
    """Point between a and b where f crosses target (f(a), f(b) on opposite sides)."""
    g = lambda t: f(a + t * (b - a)) - target  # noqa: E731
    ga, gb = g(0.0), g(1.0)
    if ga == 0:
        return a
    if gb == 0:
        return b
    if np.sign(ga) == np.sign(gb):
        return None
    t = optimize.brentq(g, 0.0, 1.0, xtol=1e-12)
    return a + t * (b - a)


def solve_target(
    predict: Callable,
    target: float,
    k: int | None = None,
    lower: Sequence[float] | None = None,
    upper: Sequence[float] | None = None,
    low: Sequence[float] | None = None,
    high: Sequence[float] | None = None,
    preferred: Sequence[float] | None = None,
    decimals=None,
    sig_figs=None,
    n_starts: int = 20,
    n_samples: int = 300,
    seed: int = 0,
    box: Box | None = None,
) -> TargetSolution:
    """Find parameter sets whose predicted response equals a target.

    Parameters
    ----------
    predict : callable
        Fitted model on a coded point, ``predict(x) -> float`` for ``x`` of
        shape ``(k,)`` (e.g. :meth:`barleydem.doe.surface.SurfaceFit.predict`).
    target : float
        Target response.
    k : int, optional
        Number of factors (needed only when ``lower``/``upper``/``low`` are
        not given).
    lower, upper : sequence of float, optional
        Coded box (default -1 .. +1 per factor).
    low, high : sequence of float, optional
        Natural values at coded -1 / +1 for the natural-unit outputs and the
        rounding (default: natural = coded).
    preferred : sequence of float, optional
        Coded point the chosen solution should be closest to (default: the
        design centre, all zeros).
    decimals, sig_figs : int or sequence of int, optional
        Rounding precision per factor in natural units (see
        :func:`round_point`; default 2 significant figures).
    n_starts : int
        Random starts for the box extremes and the SLSQP search.
    n_samples : int
        Random box points pushed onto the iso-surface for the solution set.
    seed : int
        Seed of the random starts and samples (results are reproducible).
    box : Box, optional
        The factors' box, instead of ``low`` / ``high``.

    Returns
    -------
    TargetSolution
    """
    lo, up, nat_box = _boxes(k, lower, upper, low, high, box)
    k = lo.size
    pref = np.zeros(k) if preferred is None else np.asarray(preferred, dtype=float)
    f = _scalar(predict)
    rng = np.random.default_rng(seed)
    target = float(target)

    fmin, xmin, fmax, xmax = box_extremes(f, lo, up, n_starts=n_starts, rng=rng)
    tol = 1e-7 * max(1.0, abs(target), fmax - fmin)
    if not (fmin - tol <= target <= fmax + tol):
        return _unreachable(target, fmin, xmin, fmax, xmax, k)
    sample = _solution_sample(f, target, lo, up, xmin, xmax, rng, n_samples, k)
    x, dist = _chosen_point(f, target, pref, lo, up, sample, rng, n_starts, max(tol, 1e-6 * (fmax - fmin)))
    allpts = np.vstack([sample, x[None, :]])
    rng_c = np.column_stack([allpts.min(axis=0), allpts.max(axis=0)])
    nat_all = nat_box.to_natural(allpts)
    rng_n = np.column_stack([nat_all.min(axis=0), nat_all.max(axis=0)])

    # 4. practical rounding
    xn = nat_box.to_natural(x)
    rn = round_point(xn, decimals=decimals, sig_figs=sig_figs)
    rc = nat_box.to_coded(rn)
    in_box = bool(np.all(rc >= lo - 1e-12) and np.all(rc <= up + 1e-12))
    pred = f(x)
    msg = (f"target {target:g} reached at coded {np.round(x, 4).tolist()} (prediction "
           f"{pred:.6g}, distance {dist:.4g} from the preferred point); the target is met on a "
           f"whole surface: {sample.shape[0]} sampled solutions inside the box")
    log.info(msg)
    return TargetSolution("ok", True, msg, target, fmin, fmax, xmin, xmax, x, xn, pred, dist,
                          sample, nat_box.to_natural(sample) if sample.size else np.empty((0, k)), rng_c, rng_n,
                          rn, rc, f(rc), in_box, x)


def _boxes(k, lower, upper, low, high, box) -> tuple[np.ndarray, np.ndarray, Box]:
    """The coded search box (lower, upper) and the natural coding (default natural = coded)."""
    if box is not None:
        low, high = box.low, box.high
    if lower is not None:
        k = len(lower)
    elif low is not None:
        k = len(low)
    if k is None:
        raise ValueError("give k, lower/upper or low/high to fix the number of factors")
    lo = -np.ones(k) if lower is None else np.asarray(lower, dtype=float)
    up = np.ones(k) if upper is None else np.asarray(upper, dtype=float)
    if (low is None) != (high is None):
        raise ValueError("give both low and high, or neither")
    names = box.names if box is not None else tuple(f"x{i + 1}" for i in range(k))
    return lo, up, (Box.unit(names) if low is None else Box(names, low, high))


def _unreachable(target, fmin, xmin, fmax, xmax, k) -> TargetSolution:
    """The target lies outside the box's predicted range: say so, with the nearest extreme."""
    above = target > fmax
    status = "above_box" if above else "below_box"
    ext = xmax if above else xmin
    msg = (f"target {target:g} is outside what the box can reach: the predicted "
           f"response over the box spans {fmin:g} .. {fmax:g}, so the target lies "
           f"{'above the maximum' if above else 'below the minimum'}; the nearest box "
           f"extreme is at coded {np.round(ext, 4).tolist()} - extend the path beyond "
           f"the box instead of using a corner")
    log.warning(msg)
    empty, nan_range = np.empty((0, k)), np.full((k, 2), np.nan)
    return TargetSolution(status, False, msg, target, fmin, fmax, xmin, xmax, None, None,
                          None, None, empty, empty, nan_range, nan_range, None, None, None,
                          None, ext)


def _solution_sample(f, target, lo, up, xmin, xmax, rng, n_samples, k) -> np.ndarray:
    """Random box points pushed onto the iso-surface (they are also feasible SLSQP starts)."""
    pts = rng.uniform(lo, up, size=(n_samples, k))
    sample = []
    for p in pts:
        other = xmin if f(p) > target else xmax
        r = _root_on_segment(f, target, p, other)
        if r is not None:
            sample.append(r)
    seg = _root_on_segment(f, target, xmin, xmax)
    if seg is not None:
        sample.append(seg)
    return np.array(sample) if sample else np.empty((0, k))


def _chosen_point(f, target, pref, lo, up, sample, rng, n_starts, tol) -> tuple[np.ndarray, float]:
    """The iso-surface point closest to the preferred point (SLSQP from several starts)."""
    k = lo.size
    starts = [np.clip(pref, lo, up)]
    if sample.shape[0]:
        d = np.linalg.norm(sample - pref, axis=1)
        starts += list(sample[np.argsort(d)[: max(1, n_starts // 2)]])
    starts += list(rng.uniform(lo, up, size=(n_starts, k)))
    x, dist = _closest_on_surface(f, target, pref, lo, up, starts, tol=tol)
    if x is None:  # fall back on the nearest sampled point
        d = np.linalg.norm(sample - pref, axis=1)
        x, dist = sample[int(np.argmin(d))], float(d.min())
        log.warning("SLSQP found no feasible point; using the nearest sampled solution")
    return x, dist
