"""Refinement after verification: when the verified mean misses the target, correct the point and verify again.

A fitted surface ``f`` (the study's reduced quadratic, or the adaptive method's Gaussian
process) predicted the target at the verified point ``z1``, and the runs there gave ``y1``.
The correction is a secant update of the surface through the verified points:

    g(z) = y1 + s * (f(z) - f(z1))

with ``s = 1`` after one verification (the surface shifted by its miss) and, after two,
``s = (y1 - y0) / (f(z1) - f(z0))``, the measured change over the predicted one (kept in
[0.2, 5]; outside that the points are too close or the surface's trend is wrong, and ``s = 1``).
The new point is the one of ``g = target`` nearest the box centre inside a trust region (a
coded cube of half-width :data:`TRUST_RADIUS` around ``z1``, clipped to the box): it moves
along the solution set toward the centre as the study's rule does, without leaving the region
where the surface was checked.  When ``g`` cannot reach the target in the region, the region's
point nearest the target is run instead.

A miss counts when ``|mean - target|`` exceeds the tolerance: ``tolerance_percent`` of the
target, or the 95 % half-width ``t * sd / sqrt(n)`` of the verification mean when that is
larger (a smaller miss cannot be told from the scatter).  The scatter is the seeds', or for a
deterministic response its roughness: every step is verified like the first, on seeds or on
nearby parameter sets (:func:`barleydem.calibration.roughness.run_neighbourhood`), each at the Bonferroni
level of :func:`barleydem.calibration.study.verification_alpha`.
"""
from __future__ import annotations

import dataclasses
import logging
import math
from typing import Callable

import numpy as np
from scipy import stats as sstats

from barleydem.box import Box
from barleydem.calibration.decide import (equivalence_margin, verification_alpha, verification_family,
                                          verification_stats)
from barleydem.calibration.record import RefineStep, Refinement
from barleydem.calibration.roughness import noise_args, run_neighbourhood
from barleydem.doe import optimize

log = logging.getLogger(__name__)

__all__ = ["TRUST_RADIUS", "SLOPE_RANGE", "tolerance", "secant_step", "refine"]

TRUST_RADIUS = 0.5
SLOPE_RANGE = (0.2, 5.0)
#: decimals of the coded points run (as the adaptive method's)
ROUND_CODED = 4


def tolerance(target: float, stats: dict, tol_percent: float) -> tuple[float, str]:
    """Allowed ``|mean - target|`` for a verification with statistics ``stats`` (and where it comes from)."""
    base = tol_percent / 100.0 * abs(target)
    # the verification's noise: the seeds' sd, or a deterministic response's roughness (the raw sd of
    # nearby parameter sets also holds the smooth trend across them)
    n, sd = int(stats.get("n", 0)), stats.get("sd_used", stats.get("sd", math.nan))
    if n > 1 and sd is not None and math.isfinite(sd) and sd > 0:
        se_band = float(sstats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
        if se_band > base:
            return se_band, f"95 % half-width of the mean of {n} seeds (t * sd / sqrt(n)), above {tol_percent:g} %"
    return base, f"{tol_percent:g} % of the target"


def secant_step(predict: Callable[[np.ndarray], float], box: Box, history: list[tuple[np.ndarray, float]],
                target: float, radius: float = TRUST_RADIUS) -> tuple[np.ndarray, float, float]:
    """The corrected point: ``(coded point, corrected prediction there, slope s)``.

    Parameters
    ----------
    predict : callable
        The fitted surface on a coded point of ``box``.
    box : Box
        The surface's factors (coded -1 .. +1 is the box).
    history : list of (coded point, mean)
        The verified points so far, oldest first (at least one).
    target : float
    radius : float
        Half-width of the trust region around the last verified point, coded units.
    """
    z1, y1 = np.asarray(history[-1][0], float), float(history[-1][1])
    f1 = float(predict(z1))
    slope = 1.0
    if len(history) >= 2:
        z0, y0 = np.asarray(history[-2][0], float), float(history[-2][1])
        df = f1 - float(predict(z0))
        if abs(df) > 1e-12 * max(1.0, abs(f1)):
            s = (y1 - y0) / df
            if SLOPE_RANGE[0] <= s <= SLOPE_RANGE[1]:
                slope = s

    def g(z):
        return y1 + slope * (float(predict(z)) - f1)

    lower, upper = np.maximum(-1.0, z1 - radius), np.minimum(1.0, z1 + radius)
    sol = optimize.solve_target(g, target, lower=lower, upper=upper, box=box, n_starts=8, n_samples=60, seed=0)
    z = np.asarray(sol.point_coded if sol.reachable else sol.nearest_extreme_coded, float)
    return z, g(z), slope


def refine(camp, det, box: Box, fixed: dict[str, float], surface_for: Callable[[list], Callable],
           first_stats: dict, z_first: np.ndarray, note: Callable[[str], None], of: str = "chosen") -> Refinement | None:
    """Refine a verified point that missed the target; None when it did not miss.

    Parameters
    ----------
    camp : barleydem.campaign.campaign.Campaign
    det : barleydem.calibration.determinism.Determinism
        How many seeds a verification needs.
    box : Box
        The factors that move (coded on this box); the others stay at ``fixed``.
    surface_for : callable
        ``surface_for(history) -> predict``: the fitted surface given the verified points so
        far (the adaptive method refits its surrogate with them; the study's is fixed).
    first_stats : dict
        :func:`barleydem.calibration.decide.verification_stats` of the first verification.
    z_first : ndarray
        The first verified point, coded on ``box``.
    note : callable
        Called with every decision.
    of : str
        Which verification this refines (for the record).
    """
    cal, tgt = camp.sc.calibration, camp.sc.target
    tol, how = tolerance(tgt.value, first_stats, cal.tolerance_percent)
    miss = first_stats["mean"] - tgt.value
    if not math.isfinite(miss) or abs(miss) <= tol:   # no finished run has nothing to correct from
        return None
    ref = Refinement(of, tol, how, cal.refine_max,
                     {"point": box.point(z_first), "mean": first_stats["mean"], "miss": miss})
    if cal.refine_max == 0:
        ref.status = "disabled"
        note(f"verification missed the target by {miss:+.4g} (tolerance {tol:.3g}); refinement is off (refine_max = 0)")
        return ref
    note(f"verification missed the target by {miss:+.4g} (tolerance {tol:.3g}, {how}); refining "
         f"(at most {cal.refine_max} steps)")
    margin, m_how = equivalence_margin(cal, tgt)
    alpha, family = verification_alpha(cal), verification_family(cal)
    n_values = max(int(first_stats.get("n") or 0), cal.verify_runs)   # as many values as the first verification
    history = [(np.asarray(z_first, float), float(first_stats["mean"]))]
    best = (abs(miss), None)
    for step in range(1, cal.refine_max + 1):
        z, pred, slope = secant_step(surface_for(history), box, history, tgt.value)
        z = np.round(z, ROUND_CODED)          # a float's last bits must not change the run id on resume
        values = box.point(z)
        stage, noise = run_neighbourhood(camp, det, "refine", fixed, box, values, n_values, f"refinement {step}")
        st = verification_stats([r.response for r in stage.ok()], tgt, alpha, margin, **noise_args(det, noise))
        st.update(margin_from=m_how, noise=noise, family=family)
        met = st["n"] > 0 and abs(st["mean"] - tgt.value) <= tolerance(tgt.value, st, cal.tolerance_percent)[0]
        ref.steps.append(RefineStep(step, stage.name, values, pred, slope, st, bool(met)))
        note(f"refinement {step}: {', '.join(f'{f} = {v:.4g}' for f, v in values.items())} (corrected prediction "
             f"{pred:.4g}, slope {slope:.3g}): mean {st['mean']:.4g} ({st['rel_error_percent']:+.2f} %)")
        if st["n"] == 0:
            break
        if abs(st["mean"] - tgt.value) < best[0]:
            best = (abs(st["mean"] - tgt.value), values)
        history.append((z, st["mean"]))
        if met:
            break
    ref.status = "met" if ref.steps and ref.steps[-1].met else "not_met"
    if best[1] is not None:
        ref.params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in
                      dataclasses.asdict(camp.scenario_at({**fixed, **best[1]}).params).items()}
    return ref
