"""The calibration's decisions as pure functions of fits and targets (no runs, no files).

Which factors act (:func:`screen`), whether the screening box can reach the target and
how far the path must go (:func:`box_reach`), the steepest path that holds a factor at its
allowed bound (:func:`steepest_path`), whether lack of fit is significant or cannot be
tested (:func:`lack_of_fit`), the noise threshold (:func:`detectable_effect`), the
verification's consistency and equivalence (:func:`verify_responses`, :func:`verification_stats`) and the answer's
uncertainty (:func:`answer_uncertainty`).  The statistics are :mod:`barleydem.inference`'s
(rules and references in ``docs/statistics.md``).  Whether a response
surface reaches the target is :func:`barleydem.doe.optimize.solve_target`'s ``reachable``.
:mod:`barleydem.calibration.study` drives the campaign and acts on these answers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from barleydem import inference
from barleydem.doe import design
from barleydem.box import Box

__all__ = ["detectable_effect", "physical_band", "DEFAULT_MARGIN_PERCENT", "equivalence_margin", "verify_responses",
           "verification_alpha", "verification_family",
           "verification_stats", "ScreenDecision", "screen", "Reach",
           "box_reach", "lack_of_fit", "coded_limits", "steepest_path", "target_sd", "answer_uncertainty", "widen_flat"]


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


#: default relevance margin, percent of |target|: the difference from the target that matters
DEFAULT_MARGIN_PERCENT = 5.0


def equivalence_margin(cal, target) -> tuple[float, str]:
    """The relevance margin (response units) and where it comes from: ``calibration.equivalence_margin``,
    else :data:`DEFAULT_MARGIN_PERCENT` of ``|target.value|`` (docs/statistics.md says why)."""
    m = float(getattr(cal, "equivalence_margin", 0.0) or 0.0)
    if m > 0:
        return m, "calibration.equivalence_margin"
    return DEFAULT_MARGIN_PERCENT / 100.0 * abs(target.value), f"{DEFAULT_MARGIN_PERCENT:g} % of the target (default)"


def verify_responses(values, target, margin: float, alpha: float = 0.05, noise_sd: float | None = None,
                     noise_df: int | None = None, noise_from: str = "") -> inference.Verification:
    """Verify simulated ``values`` against the physical ``target`` with the relevance ``margin``.

    ``target`` is a :class:`barleydem.scenario.Target` (its value, cv, repeats and individual
    values carry the target's own error).  Consistency (two-sided test of no difference at
    ``alpha``) and equivalence (TOST against ``+-margin`` at ``alpha``) are tested separately;
    ``noise_sd`` (on ``noise_df`` df) is the values' sd when it is known from elsewhere, e.g.
    a deterministic response's roughness.  :func:`barleydem.inference.verify_against_target`;
    the result's ``status`` is ``equivalent``, ``consistent`` or ``not_equivalent``.
    """
    return inference.verify_against_target(values, target.value, margin, target.cv_percent, target.repeats,
                                           target.values, alpha, noise_sd=noise_sd, noise_df=noise_df,
                                           noise_from=noise_from)


def verification_stats(values, target, alpha: float = 0.05, margin: float | None = None,
                       noise_sd: float | None = None, noise_df: int | None = None,
                       noise_from: str = "") -> dict[str, Any]:
    """The record's entry of one verification: mean, sd, relative error and :func:`verify_responses`.

    ``margin`` defaults to :data:`DEFAULT_MARGIN_PERCENT` of the target.  ``within_scatter``
    (the mean inside the physical band, without sampling error) is kept as a description;
    decisions use ``status``.
    """
    y = np.asarray(values, dtype=float)
    lo, hi, how = physical_band(target)
    if margin is None:
        margin = DEFAULT_MARGIN_PERCENT / 100.0 * abs(target.value)
    mean = float(y.mean()) if y.size else math.nan
    sd = float(y.std(ddof=1)) if y.size > 1 else math.nan
    rel = (mean - target.value) / target.value if target.value else math.nan
    out = {"n": int(y.size), "mean": mean, "sd": sd, "rel_error": rel, "rel_error_percent": 100.0 * rel,
           "within_scatter": bool(lo <= mean <= hi) if y.size else False, "band": [lo, hi], "band_from": how,
           "values": [float(v) for v in y]}
    if y.size and margin > 0:
        v = verify_responses(y, target, margin, alpha, noise_sd, noise_df, noise_from).to_dict()
        v.pop("mean"), v.pop("n")
        v["sd_used"] = v.pop("sd")
        out.update(v)
    if y.size > 1 and np.ptp(y) == 0.0:
        out["note"] = (f"all {y.size} seeds gave the same value: the model has no seeded randomness at these "
                       f"parameters (e.g. the bend stem with jitter_mm = 0), so sd = 0 is by construction "
                       f"and measures no scatter; its roughness between nearby parameter sets is its noise")
    return out


def verification_alpha(cal, points: int = 2) -> float:
    """Level of each verification test: ``alpha`` shared (Bonferroni) by the verified points and the
    refinement steps that may replace the answer, so the chance that any verdict is wrong is at most alpha."""
    return cal.alpha / (points + cal.refine_max)


def verification_family(cal, points: int = 2) -> dict[str, Any]:
    """The record's statement of the verification's multiplicity rule."""
    return {"points": points, "refine_max": cal.refine_max, "alpha": cal.alpha,
            "alpha_each": verification_alpha(cal, points),
            "rule": f"Bonferroni over the {points} verified points and up to {cal.refine_max} refinement steps"}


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


def screen(fit, factors: list[str], alpha: float, method: str = "holm", power: float = 0.8,
           blocked=None) -> ScreenDecision:
    """Significant factors of a first-order fit, with the error rate over the factors controlled.

    :func:`barleydem.inference.screening_decisions` (Holm by default, ``fdr_bh`` or ``none``)
    on the main effects' p-values; the noise threshold is the effect found with ``power``.
    With ``blocked`` (:func:`barleydem.inference.blocked_first_order`: the shared packing as a
    block) the p-values, the sd and the threshold are those within a packing; the effects are
    the fit's (complete blocks leave them unchanged).
    """
    effects = fit.effects or {f: 2.0 * fit.coef_coded[f] for f in factors}
    a_test = inference.planning_alpha(alpha, len(factors), method)
    if blocked is not None:
        p = {f: float(blocked.p[f]) for f in factors}
        has_pe, sd = True, blocked.sd_within
        threshold = inference.detectable_effect_at_power(sd, blocked.n_two_level, blocked.df_within, a_test, power)
    else:
        p = {f: float(fit.anova.loc[f, "p"]) for f in factors}
        has_pe = math.isfinite(fit.pure_error_sd)
        sd = fit.pure_error_sd if has_pe else fit.std_dev
        threshold = detectable_effect(fit, a_test, power)
    finite = {f: v for f, v in p.items() if math.isfinite(v)}
    dec = inference.screening_decisions(finite, alpha, method) if finite else None
    return ScreenDecision([f for f in factors if dec is not None and f in dec.significant], p, effects,
                          threshold, sd, has_pe, method, dict(dec.p_adjusted) if dec else {}, a_test,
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


def coded_limits(box: Box, limits: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """The allowed (physical) range of every factor of ``box`` in its coded units (+-inf when open)."""
    lo = np.array([a for a, _ in limits], float)
    hi = np.array([b for _, b in limits], float)
    with np.errstate(invalid="ignore"):
        return box.to_coded(lo), box.to_coded(hi)


def steepest_path(fit, sig: list[str], target: float, step: float, max_steps: int, box: Box,
                  limits: list[tuple[float, float]]) -> inference.BoundedPath:
    """The steepest path of the screening fit that holds a factor at its allowed bound.

    :func:`barleydem.inference.bounded_steepest_path` over the allowed ranges of the
    significant factors (``limits``, natural units) mapped to the screening box's coded units:
    a factor reaching its bound is held there and the others go on.  ``status`` is
    ``unreachable`` only when every factor moving toward the target is at its bound and the
    first-order prediction still misses the target.
    """
    sub = box.subset(sig)
    lower, upper = coded_limits(sub, limits)
    return inference.bounded_steepest_path([fit.coef_coded[f] for f in sig], fit.coef_coded["Intercept"],
                                           target, lower, upper, step=step, max_steps=max_steps, factors=sig)


def target_sd(target) -> tuple[float, int]:
    """The physical target's sd and repeat count: the physical values' sd, else ``T * cv / 100``."""
    if len(target.values) > 1:
        return float(np.std(target.values, ddof=1)), len(target.values)
    return abs(target.value) * target.cv_percent / 100.0, int(target.repeats)


def answer_uncertainty(fit, point_coded, chosen: dict[str, float], target, alpha: float,
                       n_boot: int = 150, seed: int = 0, full=None, groups=None,
                       robust: str | None = None) -> dict[str, Any]:
    """The record's ``uncertainty`` entry for the chosen point of a (reduced) fit.

    The point was chosen on ``fit`` (the reduced model), whose terms were selected on the same
    data; its own standard errors ignore that selection and under-cover.  With ``full`` (the
    full model on the same rows) the intervals are the full model's, and the bootstrap redoes
    the whole selection (:func:`barleydem.inference.backward_select`) per draw.  With
    ``groups`` (the packing of every row, when packings are shared) every interval carries the
    packing-to-packing variance (:func:`barleydem.inference.coefficient_cov`).

    * ``response_interval``: the ``1 - alpha`` confidence interval of the mean response at the
      point (:func:`barleydem.inference.response_interval`);
    * ``inverse_region``: the share of the box whose prediction is consistent with the target,
      per-factor ranges in natural units and the statement
      (:func:`barleydem.inference.inverse_prediction_region`, with the target's own sd on its
      repeats); the ranges include the chosen point (its prediction is the target, so it is in
      the region even when no Sobol point of a thin region falls next to it);
    * ``bootstrap``: sd of the chosen point per factor and of the response there
      (:func:`barleydem.inference.bootstrap_answer`).
    """
    base = full if full is not None else fit
    lo, hi, pred, se = inference.response_interval(base, point_coded, alpha, groups=groups)
    s_t, n_t = target_sd(target)
    region = inference.inverse_prediction_region(base, target.value, s_t, n_t, alpha=alpha, seed=seed, groups=groups)
    rng = {}
    for i, f in enumerate(fit.factors):
        a, b = region.range_natural[i]
        v = chosen[f]
        rng[f] = [float(np.nanmin([a, v])), float(np.nanmax([b, v]))]
    s_b2 = inference.packing_components(base, groups)[0] if groups is not None else 0.0
    select = inference.backward_select(full, alpha, robust) if full is not None else None
    boot = inference.bootstrap_answer(base, target.value, n_boot=n_boot, seed=seed, select=select, groups=groups,
                                      sd_between=math.sqrt(s_b2))
    how = ("the full quadratic model (the reduced model's terms were selected on these data)" if full is not None
           else "the reduced model")
    cov_how = inference.coefficient_cov(base, groups)[2]
    return {"alpha": alpha,
            "response_interval": [lo, hi], "predicted": pred, "se_fit": se, "model": how,
            "packings": cov_how if groups is not None else None,
            "statement": (f"{100 * (1 - alpha):.0f} % confidence interval of the mean {fit.response} at the "
                          f"chosen point: {lo:.4g} .. {hi:.4g} (predicted {pred:.4g}, se {se:.3g}; {how}; "
                          f"errors {cov_how})"),
            "inverse_region": {"fraction": region.fraction, "range": rng, "s_target": s_t, "n_target": n_t,
                               "n_sampled": region.n_sampled, "statement": region.statement},
            "bootstrap": {"sd": {f: float(v) for f, v in zip(fit.factors, boot.sd_natural)},
                          "response_sd": boot.response_sd, "response_rms_error": boot.response_rms_error,
                          "n_draws": boot.n_draws, "n_reached": boot.n_reached,
                          "selection": "redone per draw" if select is not None else "fixed terms",
                          "statement": boot.statement}}


def widen_flat(low, high, width):
    """A factor held at its bound has the same value at both path neighbours: give it one step of width."""
    low, high = np.array(low, float), np.array(high, float)
    flat = high - low <= 1e-12 * np.maximum(1.0, np.abs(high))
    mid = (low + high) / 2.0
    low[flat], high[flat] = mid[flat] - np.asarray(width)[flat] / 2.0, mid[flat] + np.asarray(width)[flat] / 2.0
    return low, high
