"""The steepest path of the study's sequence (:mod:`barleydem.calibration.study`): the check that the
screening's first-order model reaches the target within ``path_max_steps``, and the walk along the
bounded path until the replicate mean passes the target.  Also the driver's stop (:class:`Stop`)
and the mid levels of the factors a stage does not vary."""
from __future__ import annotations

import math

import numpy as np

from barleydem.box import Box
from barleydem.calibration.decide import Reach
from barleydem.calibration.record import CalibrationRecord, PathPoint, SteepestPath
from barleydem.campaign.campaign import Campaign, param_limits
from barleydem.doe import design

__all__ = ["Stop", "fixed_values", "check_path", "run_path", "walk", "coded_limits"]


def fixed_values(sc, sig: list[str]) -> dict[str, float]:
    return {f.id: f.natural(0.0) for f in sc.factors if f.id not in sig}


class Stop(Exception):
    """A calibration ends without a calibrated set: ``status`` (one of ``STOP_STATUSES``) and the
    message a user can act on."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status, self.message = status, message


def path_bound(fit, sig: list[str], bpath, max_steps: int, alpha: float,
               groups=None) -> tuple[float, float, np.ndarray]:
    """The ``1 - alpha`` interval of the screening fit's mean at the last path point within ``max_steps``
    (the other factors at their centre), and that point (coded, the significant factors)."""
    from barleydem.inference import response_interval

    pts = np.asarray(bpath.points, float)
    last = pts[min(max_steps, len(pts)) - 1]
    z = np.zeros(len(fit.factors))
    for f, v in zip(sig, last):
        z[list(fit.factors).index(f)] = v
    lo, hi, _, _ = response_interval(fit, z, alpha, groups=groups)
    return lo, hi, last


def check_path(record: CalibrationRecord, reach: Reach, bpath, cal, tgt, note, fit=None, sig=None,
               groups=None) -> None:
    """Stop when the path cannot reach the target within path_max_steps; say how far the path goes.

    The claim is decided with the screening fit's uncertainty: the stop needs the target outside
    the ``1 - alpha`` interval of the first-order mean at the last allowed path point (when
    ``fit`` is given); while the interval holds it, the path is walked and the runs decide.
    """
    if reach.inside:
        return
    above = tgt.value > reach.high
    extreme = reach.high if above else reach.low
    ratio = (f"; the target is {tgt.value / extreme:.3g} x the box's predicted "
             f"{'maximum' if above else 'minimum'}") if extreme > 0 and tgt.value > 0 else ""
    msg = (f"the screening box cannot reach the target: the first-order model predicts {tgt.response} "
           f"{reach.low:.4g} .. {reach.high:.4g} over the box and the target {tgt.value:g} lies "
           f"{'above the maximum' if above else 'below the minimum'}{ratio}")
    short = bpath.status == "max_steps" or (bpath.pass_index is not None and bpath.pass_index >= cal.path_max_steps)
    if short and fit is not None and len(bpath.points):
        lo, hi, _ = path_bound(fit, sig, bpath, cal.path_max_steps, cal.alpha, groups)
        if lo <= tgt.value <= hi or (above and tgt.value <= hi) or (not above and tgt.value >= lo):
            record.screening.extra["path_bound"] = {"interval": [lo, hi], "steps": cal.path_max_steps,
                                                    "alpha": cal.alpha}
            note(f"{msg}; the first-order prediction does not reach it within path_max_steps = {cal.path_max_steps}, "
                 f"but its {100 * (1 - cal.alpha):.0f} % interval at the last allowed step, {lo:.4g} .. {hi:.4g}, "
                 f"holds the target: the claim that the path cannot reach it is not supported, so the path is walked "
                 f"and its runs decide")
            return
    if short:
        raise Stop("outside_box", f"{msg}. Along the steepest path (factors held at their allowed bounds) the "
                                   f"first-order prediction does not reach it within path_max_steps = "
                                   f"{cal.path_max_steps} steps of {cal.path_step:g} coded units: {bpath.statement}. "
                                   f"Stopping after screening; no corner of the box is offered as an answer.")
    note(f"{msg}; the steepest path is extended beyond the box ({bpath.statement})")


def run_path(camp: Campaign, record: CalibrationRecord, sig, fit, bpath, note):
    sc, cal, tgt = camp.sc, camp.sc.calibration, camp.sc.target
    box = sc.box.subset(sig)
    b0 = fit.coef_coded["Intercept"]
    coefs = [fit.coef_coded[f] for f in sig]
    direction = design.path_direction(b0, tgt.value)
    stage = camp.run_stage("path", [], None, sig, box.low, box.high, replicates=record.replicates)
    record.path = SteepestPath(stage.name, "ascent" if direction > 0 else "descent", cal.path_step,
                               dict(zip(sig, map(float, coefs))), fixed_values(sc, sig))
    record.path.bounded = {"status": bpath.status, "statement": bpath.statement, "held": bpath.held}
    steps = bpath.points[:cal.path_max_steps]
    means = walk(camp, stage, record.path, box, steps, direction, bpath, note)
    passed = len(means) - 1
    note(f"path: the mean passed the target at step {passed + 1} ({means[passed]:.4g} vs {tgt.value:g})")
    # The start (PB centre, first-order prediction) is a path point.  The next, unrun point of the
    # bounded path is appended as "beyond the target" so that, when the passing point is the best, the
    # +1 level is that next path step (the study's rule); likewise the step before the start.
    lower, upper = coded_limits(sc, box)
    first = steps[0]
    after = bpath.points[len(means)] if len(bpath.points) > len(means) else np.clip(
        2 * steps[len(means) - 1] - (steps[len(means) - 2] if len(means) > 1 else 0.0), lower, upper)
    path_nat = np.vstack([box.to_natural(np.clip(-first, lower, upper))[None, :], box.centre[None, :],
                          np.array([[p.values[f] for f in sig] for p in record.path.points]),
                          box.to_natural(after)[None, :]])
    path_resp = np.array([-direction * math.inf, b0, *means, direction * math.inf])
    return path_nat, path_resp


def coded_limits(sc, box: Box):
    from barleydem.calibration.decide import coded_limits

    return coded_limits(box, [param_limits(sc, sc.factor(f).param) for f in box.names])


def walk(camp: Campaign, stage, path: SteepestPath, box: Box, coded_path, direction, bpath, note) -> list[float]:
    """Run the path step by step until the replicate mean passes the target; the means."""
    tgt = camp.sc.target
    means: list[float] = []
    left_box = False
    for j, zc in enumerate(coded_path):
        nat = box.point(zc)
        if not left_box and np.any(np.abs(zc) > 1.0 + 1e-9):
            left_box = True
            note(f"the path leaves the screening box at step {j + 1}: the target lies outside the screened "
                 f"ranges; the path is extended beyond the box")
        held = bpath.held[j] if j < len(bpath.held) else []
        if held and (j == 0 or held != bpath.held[j - 1]):
            note(f"path step {j + 1}: {', '.join(held)} at the allowed bound, held there; the others go on")
        camp.add_points(stage, [{**path.fixed, **nat}], np.array([zc]), label=f"{stage.name} step {j + 1}")
        m, sd, n = stage.point_means()[j]
        if n == 0:
            raise Stop("path_not_reached", f"every run of path step {j + 1} failed; the path cannot go on")
        means.append(m)
        path.points.append(PathPoint(j + 1, [float(v) for v in zc], nat, m, sd, n))
        if design.first_pass_index(means, tgt.value, direction) is not None:
            path.runs = stage.n_runs
            return means
    path.runs = stage.n_runs
    best = f"; best so far {max(means) if direction > 0 else min(means):.4g}" if means else ""
    if bpath.status == "unreachable" and len(bpath.points) <= len(coded_path):
        raise Stop("path_limit",
                    f"the steepest path walked to the allowed bounds ({bpath.statement}) and the measured "
                    f"{tgt.response} did not pass the target {tgt.value:g}{best}. The target cannot be reached "
                    f"with physically allowed values of these factors along the path.")
    left_out = [f.id for f in camp.sc.factors if f.id not in path.coef_coded]
    if bpath.pass_index is not None and bpath.pass_index < len(coded_path):
        # the first-order model said the path passes the target within the steps walked: more steps
        # are not the remedy; the model that chose the direction is wrong
        raise Stop("path_not_reached",
                    f"after {len(means)} steps the path's {tgt.response} {means[-1] if means else math.nan:.4g} has "
                    f"not passed the target {tgt.value:g}{best}, although the screening's first-order model predicted "
                    f"it would at step {bpath.pass_index + 1}: the measured response moves less along the path than "
                    f"that model says, so its direction is wrong - a factor the screening left out "
                    f"({', '.join(left_out) or 'none'}) or curvature is steering {tgt.response}. More path steps will "
                    f"not fix that: screen again with more seeds per point (calibration.max_replicates) or wider factor "
                    f"ranges (a new campaign).")
    raise Stop("path_not_reached",
                f"after {len(means)} steps (path_max_steps) the path's {tgt.response} "
                f"{means[-1] if means else math.nan:.4g} has not passed the target {tgt.value:g}{best}; the box "
                f"cannot reach it within the allowed steps. Raise calibration.path_max_steps or path_step "
                f"(a new campaign).")
