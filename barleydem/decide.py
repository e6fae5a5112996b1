"""The calibration's decisions as pure functions of fits and targets (no runs, no files).

Which factors act (:func:`screen`), whether the screening box can reach the target and
how far the path must go (:func:`box_reach`), whether lack of fit is significant or
cannot be tested (:func:`lack_of_fit`), the noise threshold (:func:`detectable_effect`)
and the verification statistics against the physical scatter.  Whether a response
surface reaches the target is :func:`barleydem.optimize.solve_target`'s ``reachable``.
:mod:`barleydem.calibrate` drives the campaign and acts on these answers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from . import design
from .box import Box

__all__ = ["detectable_effect", "physical_band", "verification_stats", "ScreenDecision", "screen", "Reach",
           "box_reach", "lack_of_fit"]


def detectable_effect(fit, alpha: float) -> float:
    """Smallest two-level effect significant at ``alpha``: ``2 t sqrt(MS_res / n)``."""
    a = fit.anova
    df = int(a.loc["residual", "df"])
    if df <= 0:
        return math.nan
    return 2.0 * float(stats.t.ppf(1.0 - alpha / 2.0, df)) * math.sqrt(float(a.loc["residual", "ms"]) / fit.n)


def physical_band(target) -> tuple[float, float, str]:
    """The physical scatter: the range of ``target.values``, else mean +- cv."""
    if target.values:
        return float(min(target.values)), float(max(target.values)), "range of the physical repeats"
    s = target.value * target.cv_percent / 100.0
    return target.value - s, target.value + s, f"physical mean +- cv ({target.cv_percent:g} %)"


def verification_stats(values, target) -> dict[str, Any]:
    """Mean, sd, relative error and whether the mean lies within the physical scatter."""
    y = np.asarray(values, dtype=float)
    lo, hi, how = physical_band(target)
    mean = float(y.mean()) if y.size else math.nan
    sd = float(y.std(ddof=1)) if y.size > 1 else math.nan
    rel = (mean - target.value) / target.value if target.value else math.nan
    out = {"n": int(y.size), "mean": mean, "sd": sd, "rel_error": rel, "rel_error_percent": 100.0 * rel,
           "within_scatter": bool(lo <= mean <= hi) if y.size else False, "band": [lo, hi], "band_from": how,
           "values": [float(v) for v in y]}
    if y.size > 1 and np.ptp(y) == 0.0:
        out["note"] = (f"all {y.size} seeds gave the same value: the model has no seeded randomness at these "
                       f"parameters (e.g. the bend stem with jitter_mm = 0), so sd = 0 is by construction "
                       f"and measures no scatter")
    return out


@dataclass(frozen=True)
class ScreenDecision:
    """What the screening fit says: which factors act, and how much noise there is."""

    significant: list[str]
    p: dict[str, float]
    effects: dict[str, float]
    threshold: float
    seed_sd: float
    pure_error: bool


def screen(fit, factors: list[str], alpha: float) -> ScreenDecision:
    """Significant factors of a first-order fit (p < alpha), their effects and the noise level."""
    p = {f: float(fit.anova.loc[f, "p"]) for f in factors}
    effects = fit.effects or {f: 2.0 * fit.coef_coded[f] for f in factors}
    has_pe = math.isfinite(fit.pure_error_sd)
    return ScreenDecision([f for f in factors if p[f] < alpha], p, effects, detectable_effect(fit, alpha),
                          fit.pure_error_sd if has_pe else fit.std_dev, has_pe)


@dataclass(frozen=True)
class Reach:
    """What a first-order model over the screening box predicts about the target."""

    low: float
    high: float
    inside: bool
    steps_needed: float | None     # along the steepest path, when the target is outside
    far: dict[str, float]          # natural values that far along the path


def box_reach(fit, sig: list[str], target: float, step: float, box: Box) -> Reach:
    """Range of the first-order prediction over the box; when it misses the target, how far the path must go."""
    b0 = fit.coef_coded["Intercept"]
    b = np.array([fit.coef_coded[f] for f in sig])
    lo, hi = b0 - np.abs(b).sum(), b0 + np.abs(b).sum()
    if lo <= target <= hi:
        return Reach(lo, hi, True, None, {})
    direction = design.path_direction(b0, target)
    need = abs(target - b0) / (step * float(np.sum(b ** 2) / np.max(np.abs(b))))
    delta = design.steepest_path(b, step, direction, 1)[0]  # one step, coded
    return Reach(lo, hi, False, need, box.subset(sig).point(need * delta))


def lack_of_fit(full, alpha: float) -> tuple[str, float]:
    """``("significant", p)``, ``("untestable", nan)`` (identical replicates) or ``("", p)``."""
    if "lack_of_fit" not in full.anova.index:
        return "", math.nan
    p = full.anova["p"].get("lack_of_fit", math.nan)
    if math.isfinite(p) and p < alpha:
        return "significant", p
    if not math.isfinite(p) and full.anova.loc["lack_of_fit", "df"] > 0:
        # a lack-of-fit row with df but no p: surface.fit_coded found the replicates identical
        return "untestable", p
    return "", p
