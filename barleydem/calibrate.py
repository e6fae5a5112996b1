"""The study's calibration sequence, automated: PB -> steepest path -> BBD -> optimise -> verify.

Every design point runs ``calibration.replicates`` seeds and every analysis uses all
seed rows, so pure error is the seed-to-seed scatter.  No stage moves on an effect it
cannot tell from that noise:

* screening (Plackett-Burman, first-order model): a factor is significant when its
  p-value is below ``alpha``; with none, the campaign stops and says so, with the seed
  sd and the smallest detectable effect;
* when the first-order model says the screening box cannot reach the target, it says
  so and the steepest path goes on beyond the box; when reaching the target would take
  more than ``path_max_steps`` steps, or leave a parameter's allowed range, it stops
  after screening with that message (the study's bond values on this geometry peak
  far below the 2.62 N target, and this is how that is found out);
* the path walks (others fixed at their mid level) until the replicate mean passes
  the target, checking each point against the parameters' allowed ranges;
* Box-Behnken on the significant factors around the best path point (neighbours as
  -1 / +1; for 2 factors the 3x3 face-centred design, for 1 factor three levels), full
  quadratic fit, ANOVA with lack of fit, hierarchical reduced model refitted; if the
  reduced model has no term left, it stops; if it cannot reach the target inside the
  box it says so and moves the box toward the nearest extreme (at most
  :data:`MAX_BOX_MOVES` times) instead of returning a corner;
* verification: ``verify_runs`` new seeds at the chosen and at the rounded point.

:func:`run_calibration` returns an :class:`Outcome` whose ``record`` is the content of
``calibration.json``; :mod:`barleydem.report` turns it into ``report.md``.
"""
from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy import stats

from . import design, optimize, surface
from .campaign import Campaign, param_limits

log = logging.getLogger(__name__)

__all__ = ["MAX_BOX_MOVES", "STOP_STATUSES", "Outcome", "run_calibration", "rsm_design", "physical_band",
           "verification_stats", "detectable_effect"]

MAX_BOX_MOVES = 2
#: statuses of a campaign that ended without a calibrated parameter set
STOP_STATUSES = ("no_significant_effect", "outside_box", "path_limit", "path_not_reached", "analysis_failed")


@dataclass
class Outcome:
    """A calibration's result: the JSON record plus the objects the report draws.

    Attributes
    ----------
    record : dict
        Content of ``calibration.json``.
    pb_fit : SurfaceFit or None
    pb_threshold : float
        Smallest effect distinguishable from noise at ``alpha``.
    path : list of dict
        Per path point: step, natural values, mean, sd, n.
    bbd : list of dict
        Per Box-Behnken stage: ``full``, ``reduced`` (SurfaceFit), ``box`` (low, high),
        ``solution`` (TargetSolution), ``stage`` name.
    verification : dict
        ``{"chosen": [values], "rounded": [values]}``.
    """

    record: dict[str, Any]
    pb_fit: Any = None
    pb_threshold: float = math.nan
    path: list[dict[str, Any]] = field(default_factory=list)
    bbd: list[dict[str, Any]] = field(default_factory=list)
    verification: dict[str, list[float]] = field(default_factory=dict)

    @property
    def status(self) -> str:
        """``calibrated`` or one of :data:`STOP_STATUSES`."""
        return self.record["status"]


# ------------------------------------------------------------------ helpers
def rsm_design(k: int, centers: int) -> tuple[np.ndarray, str]:
    """Second-order design in coded units for ``k`` factors plus ``centers`` centre points.

    Returns
    -------
    design : ndarray
    name : str
        ``Box-Behnken`` for k >= 3; for k = 2 the face-centred 3x3 design (Box-Behnken
        needs 3 factors); for k = 1 the levels -1, +1 and the centre.
    """
    if k >= 3:
        return design.box_behnken(k, centers), "Box-Behnken"
    if k == 2:
        pts = [p for p in itertools.product((-1.0, 0.0, 1.0), repeat=2) if p != (0.0, 0.0)]
        return np.vstack([np.array(pts), np.zeros((centers, 2))]), "3x3 face-centred (2 factors)"
    return np.vstack([[[-1.0], [1.0]], np.zeros((max(centers, 1), 1))]), "three-level (1 factor)"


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


def _num(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _limits_violation(sc, values: dict[str, float]) -> list[str]:
    bad = []
    for fid, v in values.items():
        f = sc.factor(fid)
        lo, hi = param_limits(sc, f.param)
        if not lo <= v <= hi:
            bad.append(f"{fid} ({f.param}) = {v:.6g} is outside its allowed range [{lo:g}, {hi:g}]")
    return bad


class _Stop(Exception):
    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status, self.message = status, message


# ------------------------------------------------------------------ the sequence
def run_calibration(camp: Campaign, contacts: dict[str, Any] | None = None,
                    notify: Callable[[str], None] | None = None) -> Outcome:
    """Run (or resume) the whole calibration of ``camp.sc`` in campaign ``camp``.

    Parameters
    ----------
    camp : Campaign
        The opened campaign (its scenario needs a ``[target]`` and factors).
    contacts : dict, optional
        Where contact parameters came from (recorded in ``calibration.json``).
    notify : callable, optional
        Called with every decision as it is taken (the CLI prints them on stderr).

    Returns
    -------
    Outcome
        ``status`` is ``calibrated`` or one of :data:`STOP_STATUSES`, with a plain
        ``message``.

    Raises
    ------
    CampaignAborted, EngineNotFound
        From the campaign (failure policy ``abort``; engine missing).
    ValueError
        The scenario has no target or no factors.
    """
    sc = camp.sc
    if sc.target is None:
        raise ValueError(f"{sc.source}: the scenario has no [target]; nothing to calibrate against")
    if not sc.factors:
        raise ValueError(f"{sc.source}: the scenario has no [factors.*]")
    t_start = time.monotonic()
    tgt, cal = sc.target, sc.calibration
    rec: dict[str, Any] = {
        "scenario": {"name": sc.name, "test": sc.test, "hash": camp.hash, "source": sc.source},
        "status": "running", "message": "", "messages": [],
        "target": {"response": tgt.response, "value": tgt.value, "cv_percent": tgt.cv_percent,
                   "values": list(tgt.values), "band": list(physical_band(tgt)[:2]),
                   "band_from": physical_band(tgt)[2]},
        "factors": {f.id: {"param": f.param, "low": f.low, "high": f.high, "label": f.label} for f in sc.factors},
        "calibration_settings": dataclasses.asdict(cal),
        "failure_policy": {"policy": camp.policy, "max_retries": camp.max_retries},
        "significant": [], "fixed": {}, "stages": {}, "anova": {},
    }
    if contacts:
        rec["contacts"] = contacts
    out = Outcome(rec)
    def note(m: str) -> None:
        rec["messages"].append(m)
        log.info(m)
        if notify is not None:
            notify(m)

    try:
        sig, fit = _screening(camp, out, note)
        path_nat, path_resp = _path(camp, out, sig, fit, note)
        sol, box, sig_vals = _bbd(camp, out, sig, path_nat, path_resp, fit, note)
        _verify(camp, out, sig, sol, note)
        rec["status"] = "calibrated"
        v = rec["verification"]
        rec["message"] = (f"calibrated: {', '.join(f'{k} = {x:.4g}' for k, x in rec['chosen'].items())} "
                          f"(predicted {rec['predicted']['chosen']:.4g}); verification mean "
                          f"{v['chosen']['mean']:.4g} ({v['chosen']['rel_error_percent']:+.2f} % from "
                          f"{tgt.value:g}, {'within' if v['chosen']['within_scatter'] else 'outside'} the "
                          f"physical scatter)")
    except _Stop as stop:
        rec["status"], rec["message"] = stop.status, stop.message
        log.info("calibration stopped (%s): %s", stop.status, stop.message)
    except ValueError as exc:  # a fit that the remaining runs cannot support (e.g. after drops)
        log.exception("analysis failed")
        rec["status"], rec["message"] = "analysis_failed", f"the analysis failed: {exc}"
    _finish(camp, rec, t_start)
    return out


def _finish(camp: Campaign, rec: dict, t_start: float) -> None:
    counts = {st.name: st.n_runs for st in camp.stages}
    rec["run_counts"] = counts
    rec["runs_total"] = int(sum(counts.values()))
    rec["stage_summaries"] = {st.name: st.summary() for st in camp.stages}
    allrecs = [r for st in camp.stages for r in st.records if r.status == "ok"]
    fails = camp.failures()
    rec["failures"] = {"count": len(fails), "dropped": sum(st.n_dropped for st in camp.stages),
                       "attempts": fails}
    rec["wall_s"] = round(time.monotonic() - t_start, 3)
    rec["engine_wall_s_total"] = round(sum(r.wall_s for r in allrecs), 3)
    rec["engine_cpu_s_total"] = round(sum(r.engine_cpu_s for r in allrecs), 3)
    rec["engine_runs_this_invocation"] = int(sum(st.n_engine_runs for st in camp.stages))


def _fixed_values(sc, sig: list[str]) -> dict[str, float]:
    return {f.id: f.natural(0.0) for f in sc.factors if f.id not in sig}


def _screening(camp: Campaign, out: Outcome, note):
    sc, cal, tgt, rec = camp.sc, camp.sc.calibration, camp.sc.target, out.record
    fids = [f.id for f in sc.factors]
    low = np.array([f.low for f in sc.factors])
    high = np.array([f.high for f in sc.factors])
    D = design.plackett_burman(len(fids), cal.pb_runs)
    pts = [{f.id: float(f.natural(z)) for f, z in zip(sc.factors, row)} for row in D]
    st = camp.run_stage("pb", pts, D, fids, low, high)
    z, y = st.long()
    fit = surface.fit_coded(z, y, fids, model="linear", low=low, high=high, response=tgt.response)
    thr = detectable_effect(fit, cal.alpha)
    pvals = {f: float(fit.anova.loc[f, "p"]) for f in fids}
    effects = fit.effects or {f: 2.0 * fit.coef_coded[f] for f in fids}
    sig = [f for f in fids if pvals[f] < cal.alpha]
    has_pe = math.isfinite(fit.pure_error_sd)
    seed_sd = fit.pure_error_sd if has_pe else fit.std_dev
    out.pb_fit, out.pb_threshold = fit, thr
    rec["anova"]["pb"] = fit.to_dict()
    rec["stages"]["pb"] = {
        "stage": st.name, "design": f"Plackett-Burman, {D.shape[0]} runs x {len(fids)} factors, "
                                    f"{st.replicates} seeds per run",
        "effects": {f: _num(effects[f]) for f in fids}, "p": {f: _num(pvals[f]) for f in fids},
        "seed_sd": _num(seed_sd),
        "seed_sd_from": ("pure error (seed-to-seed scatter)" if has_pe else
                         "residual sd: no seed replicates, so this is model misfit plus any seed noise"),
        "smallest_detectable_effect": _num(thr), "alpha": cal.alpha, "significant": sig,
        "runs": st.n_runs,
    }
    rec["significant"] = sig
    rec["fixed"] = _fixed_values(sc, sig)
    if not sig:
        big = max(fids, key=lambda f: abs(effects[f]))
        raise _Stop("no_significant_effect",
                    f"no factor has an effect that can be told from the seed-to-seed noise at alpha = "
                    f"{cal.alpha:g}: the largest effect is {big} = {effects[big]:+.4g} (p = {pvals[big]:.3g}), "
                    f"the smallest detectable effect is {thr:.4g} and the {'seed' if has_pe else 'residual'} "
                    f"sd is {seed_sd:.4g} "
                    f"({len(y)} runs). No direction is taken; more seeds per point "
                    f"(calibration.replicates) or wider factor ranges are needed.")
    note(f"screening: significant at alpha = {cal.alpha:g}: {', '.join(sig)} "
         f"({'seed sd' if has_pe else 'residual sd'} {seed_sd:.4g}, smallest detectable effect {thr:.4g})")

    # can the first-order model reach the target, and how far out?
    b0 = fit.coef_coded["Intercept"]
    b = np.array([fit.coef_coded[f] for f in sig])
    lo_box, hi_box = b0 - np.abs(b).sum(), b0 + np.abs(b).sum()
    rec["stages"]["pb"]["predicted_box_range"] = [_num(lo_box), _num(hi_box)]
    if not lo_box <= tgt.value <= hi_box:
        direction = design.path_direction(b0, tgt.value)
        per_step = cal.path_step * float(np.sum(b ** 2) / np.max(np.abs(b)))
        need = abs(tgt.value - b0) / per_step
        side = "above the maximum" if tgt.value > hi_box else "below the minimum"
        extreme = hi_box if tgt.value > hi_box else lo_box
        ratio = (f"; the target is {tgt.value / extreme:.3g} x the box's predicted "
                 f"{'maximum' if tgt.value > hi_box else 'minimum'}") if extreme > 0 and tgt.value > 0 else ""
        delta = design.steepest_path(b, cal.path_step, direction, 1)[0]  # one step, coded
        far = {f: float(sc.factor(f).natural(need * delta[j])) for j, f in enumerate(sig)}
        msg = (f"the screening box cannot reach the target: the first-order model predicts "
               f"{tgt.response} {lo_box:.4g} .. {hi_box:.4g} over the box and the target {tgt.value:g} "
               f"lies {side}{ratio}")
        bad = _limits_violation(sc, far)
        rec["stages"]["pb"]["steps_needed"] = _num(need)
        if need > cal.path_max_steps or bad:
            reason = (f"Reaching it along the steepest path would take about {need:.3g} steps of "
                      f"{cal.path_step:g} coded units (path_max_steps = {cal.path_max_steps})")
            if bad:
                reason += "; and it would leave the allowed ranges: " + "; ".join(bad)
            raise _Stop("outside_box", f"{msg}. {reason}. Stopping after screening: the model (or the "
                                       f"factor ranges) cannot produce the target; no corner of the box is "
                                       f"offered as an answer.")
        note(f"{msg}; the steepest path is extended beyond the box (about {need:.2g} steps needed)")
    return sig, fit


def _path(camp: Campaign, out: Outcome, sig, fit, note):
    sc, cal, tgt, rec = camp.sc, camp.sc.calibration, camp.sc.target, out.record
    b0 = fit.coef_coded["Intercept"]
    coefs = [fit.coef_coded[f] for f in sig]
    direction = design.path_direction(b0, tgt.value)
    coded_path = design.steepest_path(coefs, cal.path_step, direction, cal.path_max_steps)
    fixed = _fixed_values(sc, sig)
    centre = np.array([sc.factor(f).natural(0.0) for f in sig])
    low = np.array([sc.factor(f).low for f in sig])
    high = np.array([sc.factor(f).high for f in sig])
    st = camp.run_stage("path", [], None, sig, low, high)
    nat_pts, means = [], []
    left_box = False
    info = {"stage": st.name, "direction": "ascent" if direction > 0 else "descent",
            "step_coded": cal.path_step, "coef_coded": dict(zip(sig, map(float, coefs))),
            "fixed": fixed, "points": []}
    rec["stages"]["path"] = info
    passed = None
    for j, zc in enumerate(coded_path):
        nat = {f: float(sc.factor(f).natural(zc[i])) for i, f in enumerate(sig)}
        bad = _limits_violation(sc, nat)
        if bad:
            info["runs"] = st.n_runs
            raise _Stop("path_limit",
                        f"the steepest path reached the edge of the allowed parameter range at step {j + 1} "
                        f"before {tgt.response} passed the target {tgt.value:g}: " + "; ".join(bad)
                        + (f"; best so far {means[-1]:.4g}" if means else "")
                        + ". The target cannot be reached with physically allowed values of these factors.")
        if not left_box and np.any(np.abs(zc) > 1.0 + 1e-9):
            left_box = True
            note(f"the path leaves the screening box at step {j + 1}: the target lies outside the screened "
                 f"ranges; the path is extended beyond the box")
        camp.add_points(st, [{**fixed, **nat}], np.array([zc]), label=f"{st.name} step {j + 1}")
        m, sd, n = st.point_means()[j]
        if n == 0:
            raise _Stop("path_not_reached", f"every run of path step {j + 1} failed; the path cannot go on")
        nat_pts.append([nat[f] for f in sig])
        means.append(m)
        row = {"step": j + 1, "coded": [float(v) for v in zc], **nat, "mean": m, "sd": _num(sd), "n": n}
        info["points"].append(row)
        out.path.append(row)
        passed = design.first_pass_index(means, tgt.value, direction)
        if passed is not None:
            break
    info["runs"] = st.n_runs
    if passed is None:
        raise _Stop("path_not_reached",
                    f"after {len(means)} steps (path_max_steps) the path's {tgt.response} "
                    f"{means[-1]:.4g} has not passed the target {tgt.value:g}; the box cannot reach it within "
                    f"the allowed steps. Raise calibration.path_max_steps or path_step (a new campaign).")
    note(f"path: the mean passed the target at step {passed + 1} ({means[passed]:.4g} vs {tgt.value:g})")
    # The start (PB centre, first-order prediction) is a path point.  The next, unrun step is
    # appended as "beyond the target" so that, when the passing point is the best, the
    # +1 level is that next path step (the study's rule) rather than a flagged extrapolation.
    # Likewise the step before the start, so a best start gets its -1 level from the path.
    one = design.steepest_path(coefs, cal.path_step, direction, len(means) + 1)
    nxt_nat = [sc.factor(f).natural(one[-1][i]) for i, f in enumerate(sig)]
    prv_nat = [sc.factor(f).natural(-one[0][i]) for i, f in enumerate(sig)]
    path_nat = np.vstack([np.array(prv_nat)[None, :], centre[None, :], np.array(nat_pts),
                          np.array(nxt_nat)[None, :]])
    path_resp = np.array([-direction * math.inf, b0, *means, direction * math.inf])
    return path_nat, path_resp


def _bbd(camp: Campaign, out: Outcome, sig, path_nat, path_resp, pb_fit, note):
    sc, cal, tgt, rec = camp.sc, camp.sc.calibration, camp.sc.target, out.record
    box = design.bbd_box_from_path(path_nat, path_resp, tgt.value)
    low, high = box.low.copy(), box.high.copy()
    rec["stages"]["bbd"] = []
    fixed = _fixed_values(sc, sig)
    dec = None
    if cal.round_decimals:
        idx = [i for i, f in enumerate(sc.factors) if f.id in sig]
        dec = [cal.round_decimals[i] for i in idx]
    for move in range(MAX_BOX_MOVES + 1):
        low, high = _clip_box(sc, sig, low, high, note)
        D, dname = rsm_design(len(sig), cal.bbd_centers)
        nat = design.coded_to_natural(D, low, high)
        pts = [{**fixed, **{f: float(v) for f, v in zip(sig, row)}} for row in nat]
        st = camp.run_stage("bbd", pts, D, sig, low, high)
        z, y = st.long()
        full = surface.fit_coded(z, y, sig, model="quadratic", low=low, high=high, response=tgt.response)
        red = surface.reduce_model(full, alpha=cal.alpha)
        entry = {"stage": st.name, "design": f"{dname}, {D.shape[0]} points x {st.replicates} seeds",
                 "box": {f: [float(a), float(b)] for f, a, b in zip(sig, low, high)},
                 "centre_from_path_step": int(box.best_index) - 1 if move == 0 else None,  # 0 = start
                 "extrapolated_neighbour": bool(box.extrapolated) if move == 0 else None,
                 "seed_sd": _num(full.pure_error_sd), "r2": _num(full.r2), "reduced_terms": list(red.terms),
                 "dropped": list(red.dropped), "runs": st.n_runs}
        rec["stages"]["bbd"].append(entry)
        rec["anova"][f"{st.name}_full"] = full.to_dict()
        rec["anova"][f"{st.name}_reduced"] = red.to_dict()
        bentry = {"stage": st.name, "full": full, "reduced": red, "box": (low.copy(), high.copy())}
        out.bbd.append(bentry)
        if not red.terms:
            raise _Stop("no_significant_effect",
                        f"no term of the quadratic model on the {dname} box is significant at alpha = "
                        f"{cal.alpha:g} (seed sd {full.pure_error_sd:.4g}): the response cannot be told from "
                        f"noise over this box, so no optimum is offered. More seeds per point are needed.")
        lof = full.anova["p"].get("lack_of_fit", math.nan) if "lack_of_fit" in full.anova.index else math.nan
        if math.isfinite(lof) and lof < cal.alpha:
            note(f"{st.name}: significant lack of fit of the quadratic model (p = {lof:.3g})")
        elif "lack_of_fit" in full.anova.index and not math.isfinite(lof) \
                and full.anova.loc["lack_of_fit", "df"] > 0:
            # a lack-of-fit row with df but no p: surface.fit_coded found the replicates identical
            entry["lack_of_fit_note"] = (
                f"the replicated points gave identical responses (the model has no seeded randomness), so pure "
                f"error is 0 and lack of fit cannot be tested; the residual sd {full.std_dev:.4g} is model misfit")
            note(f"{st.name}: {entry['lack_of_fit_note']}")
        sol = optimize.solve_target(red.predict, tgt.value, low=low, high=high, decimals=dec,
                                    sig_figs=None if dec else 2, seed=0)
        bentry["solution"] = sol
        entry["optimisation"] = {"status": sol.status, "message": sol.message,
                                 "box_min": _num(sol.box_min), "box_max": _num(sol.box_max)}
        if sol.reachable:
            return sol, (low, high), sig
        if move == MAX_BOX_MOVES:
            raise _Stop("outside_box",
                        f"{sol.message}. After {MAX_BOX_MOVES} moves of the box toward the target the model "
                        f"still cannot reach it; no corner of the box is offered as an answer.")
        centre = design.coded_to_natural(sol.nearest_extreme_coded, low, high)
        half = (high - low) / 2.0
        note(f"{st.name}: the box cannot reach the target ({sol.status}: predicted "
             f"{sol.box_min:.4g} .. {sol.box_max:.4g}); moving the box to its extreme nearest the target, "
             f"{', '.join(f'{f} = {c:.4g}' for f, c in zip(sig, centre))}")
        low, high = centre - half, centre + half
    raise AssertionError("unreachable")  # pragma: no cover


def _clip_box(sc, sig, low, high, note):
    low, high = np.array(low, float), np.array(high, float)
    for i, f in enumerate(sig):
        lo, hi = param_limits(sc, sc.factor(f).param)
        if low[i] < lo or high[i] > hi:
            note(f"box of {f} [{low[i]:.4g}, {high[i]:.4g}] clipped to the allowed range [{lo:g}, {hi:g}]")
            low[i], high[i] = max(low[i], lo), min(high[i], hi)
    return low, high


def _verify(camp: Campaign, out: Outcome, sig, sol, note):
    sc, cal, tgt, rec = camp.sc, camp.sc.calibration, camp.sc.target, out.record
    fixed = _fixed_values(sc, sig)
    chosen = {f: float(v) for f, v in zip(sig, sol.point_natural)}
    rounded = {f: float(v) for f, v in zip(sig, sol.rounded_natural)}
    rec["chosen"] = chosen
    rec["rounded"] = rounded
    rec["rounded_in_box"] = bool(sol.rounded_in_box)
    rec["predicted"] = {"chosen": _num(sol.predicted), "rounded": _num(sol.rounded_predicted)}
    rec["solution_set"] = {
        "n": int(sol.sample_natural.shape[0]),
        "range": {f: [float(a), float(b)] for f, (a, b) in zip(sig, sol.range_natural)},
        "sample": [[float(v) for v in row] for row in sol.sample_natural[:50]],
        "factors": list(sig),
        "note": "the target is met on a whole surface of parameter sets; the chosen point is the one "
                "closest to the box centre",
    }
    rec["optimisation_message"] = sol.message
    for key, vals in (("chosen", chosen), ("rounded", rounded)):
        full = {**fixed, **vals}
        rec[f"params_{key}"] = {k: (list(v) if isinstance(v, tuple) else v)
                                for k, v in dataclasses.asdict(camp.scenario_at(full).params).items()}
    rec["verification"] = {}
    for key, vals in (("chosen", chosen), ("rounded", rounded)):
        st = camp.run_stage(f"verify_{key}", [{**fixed, **vals}], None, replicates=cal.verify_runs)
        y = [r.response for r in st.ok()]
        v = verification_stats(y, tgt)
        v["stage"], v["runs"] = st.name, st.n_runs
        rec["verification"][key] = v
        out.verification[key] = y
        note(f"verification at the {key} point: mean {v['mean']:.4g}, sd {v['sd']:.3g} "
             f"({v['rel_error_percent']:+.2f} % from {tgt.value:g})")


def write_json(path: Path, data: Any) -> None:
    """Write ``calibration.json`` atomically (NaN -> null)."""
    from .runner import write_json_atomic

    write_json_atomic(Path(path), _clean(data))


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return _num(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    return o
