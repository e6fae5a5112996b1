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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import design, inference
from .box import Box

__all__ = ["detectable_effect", "physical_band", "verification_stats", "ScreenDecision", "screen", "Reach",
           "box_reach", "lack_of_fit"]


def detectable_effect(fit, alpha: float, power: float = 0.8) -> float:
    """Smallest two-level effect found with probability ``power`` by a test at level ``alpha``.

    :func:`barleydem.inference.detectable_effect_from_fit` (statsmodels' t-test power): the
    residual sd and df of the fit, its two-level rows.  The older ``2 t sqrt(MS_res / n)`` is
    the effect found only half the time (power 0.5).
    """
    if int(fit.anova.loc["residual", "df"]) <= 0:
        return math.nan
    return inference.detectable_effect_from_fit(fit, alpha, power)


def physical_band(target) -> tuple[float, float, str]:
    """The physical scatter: the range of ``target.values``, else mean +- cv."""
    if target.values:
        return float(min(target.values)), float(max(target.values)), "range of the physical repeats"
    s = target.value * target.cv_percent / 100.0
    return target.value - s, target.value + s, f"physical mean +- cv ({target.cv_percent:g} %)"


def verification_stats(values, target, alpha: float = 0.05) -> dict[str, Any]:
    """Mean, sd, relative error and the equivalence verdict against the physical target.

    ``verdict`` (``equivalent`` / ``not equivalent`` / ``inconclusive``), ``interval`` (the
    ``1 - 2 alpha`` interval of verification mean minus target, with the target's own error),
    ``margins`` and ``statement`` come from :func:`barleydem.inference.verify_against_target`
    (TOST against the physical band).  ``within_scatter`` (the mean inside the band, without
    sampling error) is kept as a description; decisions use the verdict.
    """
    y = np.asarray(values, dtype=float)
    lo, hi, how = physical_band(target)
    mean = float(y.mean()) if y.size else math.nan
    sd = float(y.std(ddof=1)) if y.size > 1 else math.nan
    rel = (mean - target.value) / target.value if target.value else math.nan
    out = {"n": int(y.size), "mean": mean, "sd": sd, "rel_error": rel, "rel_error_percent": 100.0 * rel,
           "within_scatter": bool(lo <= mean <= hi) if y.size else False, "band": [lo, hi], "band_from": how,
           "values": [float(v) for v in y]}
    if y.size and lo < target.value < hi:
        v = inference.verify_against_target(y, target.value, (lo, hi), target.cv_percent, target.repeats,
                                            target.values, alpha)
        out.update(verdict=v.verdict, interval=[float(v.interval[0]), float(v.interval[1])],
                   margins=[float(v.margins[0]), float(v.margins[1])], p_tost=v.p_tost, method=v.method,
                   statement=v.statement)
    elif y.size:
        out.update(verdict="equivalent" if out["within_scatter"] else "not equivalent", interval=[mean - target.value, mean - target.value],
                   statement="the target has no physical band (cv 0, no repeats): only the mean is compared")
    if y.size > 1 and np.ptp(y) == 0.0:
        out["note"] = (f"all {y.size} seeds gave the same value: the model has no seeded randomness at these "
                       f"parameters (e.g. the bend stem with jitter_mm = 0), so sd = 0 is by construction "
                       f"and measures no scatter")
    return out


@dataclass(frozen=True)
class ScreenDecision:
    """What the screening fit says: which factors act, and how much noise there is.

    ``p`` are the raw p-values of the full first-order model; ``p_adjusted`` and
    ``significant`` follow the multiplicity rule ``method``; ``threshold`` is the effect found
    with power 0.8 at ``alpha_per_test`` (the level Holm / BH compare the smallest p with).
    """

    significant: list[str]
    p: dict[str, float]
    effects: dict[str, float]
    threshold: float
    seed_sd: float
    pure_error: bool
    method: str = "none"
    p_adjusted: dict[str, float] = field(default_factory=dict)
    alpha_per_test: float = math.nan
    controlled: str = ""

    def multiplicity(self, alpha: float) -> dict[str, Any]:
        """The record's ``multiplicity`` entry."""
        return {"method": self.method, "alpha": alpha, "alpha_per_test": self.alpha_per_test,
                "p_adjusted": dict(self.p_adjusted), "controlled": self.controlled}


def screen(fit, factors: list[str], alpha: float, method: str = "holm", power: float = 0.8) -> ScreenDecision:
    """Significant factors of a first-order fit, with the error rate over the factors controlled.

    :func:`barleydem.inference.screening_decisions` (Holm by default, ``fdr_bh`` or ``none``)
    on the main effects' p-values; the noise threshold is the effect found with ``power``.
    """
    p = {f: float(fit.anova.loc[f, "p"]) for f in factors}
    effects = fit.effects or {f: 2.0 * fit.coef_coded[f] for f in factors}
    has_pe = math.isfinite(fit.pure_error_sd)
    finite = {f: v for f, v in p.items() if math.isfinite(v)}
    dec = inference.screening_decisions(finite, alpha, method) if finite else None
    a_test = inference.planning_alpha(alpha, len(factors), method)
    return ScreenDecision([f for f in factors if dec is not None and f in dec.significant], p, effects,
                          detectable_effect(fit, a_test, power), fit.pure_error_sd if has_pe else fit.std_dev,
                          has_pe, method, dict(dec.p_adjusted) if dec else {}, a_test,
                          dec.controlled if dec else "no p-values: the screening fit has no residual")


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
    """``("significant", p)``, ``("untestable", nan)`` (no pure error) or ``("", p)``.

    Untestable when the fit's replicates were identical copies of a deterministic response
    (``SurfaceFit.deterministic``; ``untestable`` says why) or its lack-of-fit row has df but no p.
    """
    if getattr(full, "deterministic", False):
        return "untestable", math.nan
    if "lack_of_fit" not in full.anova.index:
        return "", math.nan
    p = full.anova["p"].get("lack_of_fit", math.nan)
    if math.isfinite(p) and p < alpha:
        return "significant", p
    if not math.isfinite(p) and full.anova.loc["lack_of_fit", "df"] > 0:
        return "untestable", p
    return "", p
