"""The study's calibration sequence, automated: pilot -> PB -> steepest path -> BBD -> optimise -> verify.

Replicates come from a pilot (:mod:`barleydem.calibration.plan`): the screening design's centre runs run
first and their seed sd plans the seeds per design point for power 0.8 at the relevant effect
(capped by ``max_replicates``); the plan (runs, CPU-hours) is announced before the screening
design runs, and a plan over ``machine.budget_cpu_h`` needs ``confirm`` (``--yes``).  Every
analysis uses all seed rows, so pure error is the seed-to-seed scatter (pooled over the design
points); a deterministic response (identical centre runs) runs each point once.  No stage moves
on an effect it cannot tell from that noise (rules and references: ``docs/statistics.md``):

* screening (Plackett-Burman plus centre runs, first-order model): significant factors under
  the multiplicity rule (Holm by default), the curvature test from the centre runs, the
  effect found with power 0.8; with no significant factor, the campaign stops and says so;
* the steepest path holds a factor that reaches its allowed bound and goes on with the
  others (:func:`barleydem.calibration.decide.steepest_path`); it stops after screening only when the
  first-order model needs more than ``path_max_steps`` steps, and claims the target cannot
  be reached with allowed values only when every factor moving toward it is at its bound
  and the measured path has not passed it;
* the path walks (others fixed at their mid level) until the replicate mean passes the target;
* Box-Behnken on the significant factors around the best path point (neighbours as
  -1 / +1; for 2 factors the 3x3 face-centred design, for 1 factor three levels), full
  quadratic fit, ANOVA with lack of fit, the equal-variance check (HC3 errors when it fails),
  hierarchical reduced model refitted (its p-values are after selection); if the reduced
  model has no term left, it stops; if it cannot reach the target inside the box it says so
  and moves the box toward the nearest extreme (at most :data:`MAX_BOX_MOVES` times; after the
  last, ``outside_box`` only when the fit's interval at that extreme excludes the target);
* the answer's uncertainty: response interval and inverse-prediction region of the full model (the
  reduced model's terms were selected on the same data), with the shared packings' variance,
  and a bootstrap that redoes the selection;
* verification: ``verify_runs`` new seeds (raised toward the count equivalence needs) at the
  chosen and at the rounded point - for a deterministic response as many nearby parameter sets,
  its measured roughness the noise (:mod:`barleydem.calibration.roughness`) - tested for consistency with
  and equivalence to the physical target within the relevance margin
  (:func:`barleydem.calibration.decide.verify_responses`, Bonferroni over the points and refinement steps);
  the status says which holds (``calibrated_equivalent``, ``calibrated_consistent``,
  ``not_equivalent``).

The decisions are pure functions of the fits (:mod:`barleydem.calibration.decide`, :mod:`barleydem.calibration.plan`,
:mod:`barleydem.inference`; and :func:`barleydem.doe.optimize.solve_target`'s reachability);
:func:`run_calibration` is the thin driver that runs the stages and fills the typed
:class:`barleydem.calibration.record.CalibrationRecord` (its ``write`` is the one writer of
``calibration.json``); :mod:`barleydem.calibration.report` turns the record into ``report.md``.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from barleydem import inference
from barleydem.box import Box
from barleydem.calibration import roughness
from barleydem.calibration.decide import (answer_uncertainty, box_reach, detectable_effect, lack_of_fit,
                                          physical_band, screen, steepest_path, verification_stats, widen_flat)
from barleydem.calibration.determinism import Determinism
from barleydem.calibration.path import Stop as _Stop, check_path, fixed_values as _fixed_values, run_path
from barleydem.calibration.plan import (MAX_BOX_MOVES, BudgetExceeded, plan_campaign, pooled_point_sd,
                                        screening_extra, seeds_needed, topup)
from barleydem.calibration.record import (ANSWER_STATUSES, CALIBRATED_STATUSES, CalibrationRecord, Screening,
                                          SurfaceStage, Totals)
from barleydem.calibration.refine import refine
from barleydem.calibration.verify import answer_status, calibrated_message, verify
from barleydem.campaign.campaign import Campaign, param_limits
from barleydem.doe import design, optimize, surface
from barleydem.scenario import calibration_dict

log = logging.getLogger(__name__)

__all__ = ["MAX_BOX_MOVES", "STOP_STATUSES", "CALIBRATED_STATUSES", "ANSWER_STATUSES", "answer_status", "Outcome",
           "run_calibration", "physical_band",
           "verification_stats", "detectable_effect", "screen", "box_reach", "lack_of_fit", "write_json"]

#: statuses of a campaign that ended without a calibrated parameter set
STOP_STATUSES = ("no_significant_effect", "outside_box", "path_limit", "path_not_reached", "analysis_failed")
#: what :func:`run_calibration` returns (the typed record; ``calibration.json`` is its ``to_dict``)
Outcome = CalibrationRecord


# ------------------------------------------------------------------ pure helpers and decisions
# ------------------------------------------------------------------ the driver
def run_calibration(camp: Campaign, contacts: dict[str, Any] | None = None,
                    notify: Callable[[str], None] | None = None, confirm: bool = False) -> CalibrationRecord:
    """Run (or resume) the whole calibration of ``camp.sc`` in campaign ``camp``.

    Parameters
    ----------
    camp : Campaign
        The opened campaign (its scenario needs a ``[target]`` and factors).
    contacts : dict, optional
        Where contact parameters came from (recorded in ``calibration.json``).
    notify : callable, optional
        Called with every decision as it is taken (the CLI prints them on stderr).
    confirm : bool
        Go on although the plan's CPU-hours exceed ``machine.budget_cpu_h`` (``--yes``).

    Returns
    -------
    CalibrationRecord
        ``status`` is one of :data:`ANSWER_STATUSES` or :data:`STOP_STATUSES`, with a plain
        ``message``; ``write(path)`` writes ``calibration.json``.

    Raises
    ------
    CampaignAborted, EngineNotFound
        From the campaign (failure policy ``abort``; engine missing).
    ValueError
        The scenario has no target or no factors.
    BudgetExceeded
        The plan exceeds ``machine.budget_cpu_h`` and ``confirm`` is False (after the pilot ran).
    """
    sc = camp.sc
    if sc.target is None:
        raise ValueError(f"{sc.source}: the scenario has no [target]; nothing to calibrate against")
    if not sc.factors:
        raise ValueError(f"{sc.source}: the scenario has no [factors.*]")
    t_start = time.monotonic()
    record, det, note = _begin(camp, contacts, notify)
    try:
        sig, fit, bpath = _screening(camp, record, note, det, confirm)
        if _curved_inside(record):
            note("screening: the curvature is significant and the target lies inside the box's first-order range: "
                 "a first-order path is not trusted here, so it is not walked; the response surface is fitted on "
                 "the screening box")
            sol = _surfaces(camp, record, sig, None, None, note, det)
        else:
            path_nat, path_resp = run_path(camp, record, sig, fit, bpath, note)
            sol = _surfaces(camp, record, sig, path_nat, path_resp, note, det)
        _uncertainty(record, sol, sc.target, sc.calibration.alpha)
        verify(camp, record, sig, sol, note, det)
        record.refinement = _refine(camp, record, sig, det, note)
        record.status = answer_status(record)
        record.message = calibrated_message(record, sc.target.value)
    except _Stop as stop:
        record.status, record.message = stop.status, stop.message
        log.info("calibration stopped (%s): %s", stop.status, stop.message)
    except ValueError as exc:  # a fit that the remaining runs cannot support (e.g. after drops)
        log.exception("analysis failed")
        record.status, record.message = "analysis_failed", f"the analysis failed: {exc}"
    record.determinism = det.to_dict()
    record.totals = _totals(camp, t_start)
    return record


def _curved_inside(record: CalibrationRecord) -> bool:
    """The screening's curvature test is significant and its first-order model reaches the target inside the box."""
    sc = record.screening
    return bool((sc.extra.get("curvature") or {}).get("significant")) and sc.steps_needed is None


def _refine(camp: Campaign, record: CalibrationRecord, sig, det: Determinism, note):
    """Refine the chosen point on the last reduced surface when its verification missed (:mod:`barleydem.calibration.refine`)."""
    s = record.surfaces[-1]
    return refine(camp, det, s.box, _fixed_values(camp.sc, sig), lambda history: s.reduced.predict,
                  record.verification["chosen"].stats, s.box.to_coded([record.choice.chosen[f] for f in s.box.names]),
                  note)


def _begin(camp: Campaign, contacts, notify) -> tuple[CalibrationRecord, Determinism, Callable[[str], None]]:
    """A new record, the scenario's determinism, and ``note(m)``: record, log and show a message."""
    record = _new_record(camp, contacts)

    def note(m: str) -> None:
        record.messages.append(m)
        log.info(m)
        if notify is not None:
            notify(m)

    return record, Determinism(camp.sc.calibration.deterministic), note


def _new_record(camp: Campaign, contacts) -> CalibrationRecord:
    sc, tgt = camp.sc, camp.sc.target
    lo, hi, how = physical_band(tgt)
    return CalibrationRecord(
        scenario={"name": sc.name, "test": sc.test, "hash": camp.hash, "source": sc.source},
        target={"response": tgt.response, "value": tgt.value, "cv_percent": tgt.cv_percent,
                "values": list(tgt.values), "band": [lo, hi], "band_from": how},
        factors={f.id: {"param": f.param, "low": f.low, "high": f.high, "label": f.label} for f in sc.factors},
        settings=calibration_dict(sc.calibration),
        failure_policy=camp.failure_policy(),
        contacts=contacts or None)


def _totals(camp: Campaign, t_start: float) -> Totals:
    ok_runs = [run for stage in camp.stages for run in stage.records if run.status == "ok"]
    fails = camp.failures()
    return Totals(
        run_counts={stage.name: stage.n_runs for stage in camp.stages},
        stage_summaries={stage.name: stage.summary() for stage in camp.stages},
        failures={"count": len(fails), "dropped": sum(stage.n_dropped for stage in camp.stages), "attempts": fails},
        wall_s=round(time.monotonic() - t_start, 3),
        engine_wall_s_total=round(sum(run.wall_s for run in ok_runs), 3),
        engine_cpu_s_total=round(sum(run.engine_cpu_s for run in ok_runs), 3),
        engine_runs_this_invocation=int(sum(stage.n_engine_runs for stage in camp.stages)),
        active_wall_s=round(camp.active_wall_s(), 1))


# ------------------------------------------------------------------ screening
def _pilot_and_plan(camp: Campaign, record: CalibrationRecord, note, det: Determinism, confirm: bool):
    """Run the centre runs first (the pilot), plan the seeds per point from their sd; the stage and plan."""
    sc, cal = camp.sc, camp.sc.calibration
    box = sc.box
    centre = np.zeros((1, box.k))
    stage = camp.run_stage("pb", [box.point(centre[0])] if cal.pb_centers else [],
                           centre if cal.pb_centers else None, list(box.names), box.low, box.high,
                           replicates=det.replicates(max(cal.pb_centers, 1), "pilot (box centre)"))
    det.observe(stage)
    ok = stage.ok()
    plan = plan_campaign(sc, [r.response for r in ok], [r.engine_cpu_s for r in ok],
                         deterministic=det.deterministic if det.declared != "auto" else None)
    record.plan = plan.to_dict()
    for line in plan.lines():
        note(line)
    if plan.over_budget and not confirm:
        raise BudgetExceeded(
            f"the plan needs about {plan.cpu_h:.3g} engine CPU-hours ({plan.runs} runs at {plan.run_cost_s:.3g} "
            f"CPU-s), more than machine.budget_cpu_h = {plan.budget_cpu_h:g} in {sc.source}. Rerun with --yes to "
            f"go on (the pilot's runs are kept), or lower calibration.max_replicates, raise "
            f"calibration.relevant_effect (now {plan.effect:.4g}) or machine.budget_cpu_h.")
    if plan.deterministic:
        note("the pilot's centre runs were identical: the response is deterministic here; repeats are not run "
             "(one seed per point, one BBD centre); its roughness between nearby parameter sets is measured "
             "and taken as its noise (verification over nearby parameter sets)")
        roughness.measure(camp, det, box, {}, [r.response for r in ok], note)
    return stage, plan


def _screening(camp: Campaign, record: CalibrationRecord, note, det: Determinism, confirm: bool = False):
    sc, cal, tgt = camp.sc, camp.sc.calibration, camp.sc.target
    box = sc.box
    fids = list(box.names)
    stage, plan = _pilot_and_plan(camp, record, note, det, confirm)
    record.deterministic = plan.deterministic
    D = design.plackett_burman(len(fids), cal.pb_runs)
    # the centre runs above are the design's centre rows (design.screening_design); the two-level
    # rows run with the planned seeds, then with more if their pooled sd asks for more
    n_centre = len(stage.point_means())
    stage.replicates = plan.replicates
    camp.add_points(stage, [box.point(row) for row in D], D)
    if not plan.deterministic:
        sd_p, df = pooled_point_sd(stage.point_means())
        r, rule = topup(sc, sd_p, df, stage.replicates)
        r = max(r, plan.replicates)
        note(f"screening: {plan.replicates} seeds per point planned; {rule}: "
             + (f"{r - plan.replicates} more seeds per point" if r > plan.replicates else "no more seeds"))
        record.plan["topup"] = {"planned": plan.replicates, "pooled_sd": sd_p, "df": df, "replicates": r,
                                "rule": rule}
        camp.add_replicates(stage, r, range(n_centre, n_centre + D.shape[0]))
    record.replicates = stage.replicates
    z, y = stage.long()
    fit = surface.fit_coded(z, y, fids, model="linear", response=tgt.response, box=box)
    # a shared packing is a block: the effects are tested within packings (inference.blocks)
    blocked = (inference.blocked_first_order(z, y, stage.seeds(), fids)
               if camp.shared_specimens and not plan.deterministic else None)
    d = screen(fit, fids, cal.alpha, cal.multiplicity, blocked=blocked)
    record.screening = Screening(
        stage.name, f"Plackett-Burman, {D.shape[0]} runs x {len(fids)} factors, {stage.replicates} seeds per run, "
                    f"{cal.pb_centers} centre runs", {f: d.effects[f] for f in fids}, d.p, d.seed_sd,
        ("seed-to-seed scatter within a shared packing: the packings are blocks" if blocked is not None else
         "pure error (seed-to-seed scatter)") if d.pure_error else
        "residual sd: no seed replicates, so this is model misfit plus any seed noise",
        d.threshold, cal.alpha, d.significant, stage.n_runs, fit)
    record.screening.extra = screening_extra(d, plan, z, y, cal.alpha, note)
    if plan.deterministic:
        _roughness_power(record, det, plan, fit, d, z, note)
    if blocked is not None:
        record.screening.extra["blocks"] = blocked.to_dict()
        note(f"screening: the {blocked.n_blocks} shared packings are blocks: seed sd within a packing "
             f"{blocked.sd_within:.4g} ({blocked.df_within} df) against {blocked.sd_unblocked:.4g} "
             f"({blocked.df_unblocked} df) unblocked; packing-to-packing sd {blocked.sd_between:.4g}")
    if "topup" in record.plan:
        record.screening.extra["replicate_plan"].update(replicates=stage.replicates, topup=record.plan["topup"])
    record.significant, record.fixed = d.significant, _fixed_values(sc, d.significant)
    noise = "seed" if d.pure_error else "residual"
    if not d.significant:
        big = max(fids, key=lambda f: abs(d.effects[f]))
        cost = [r.engine_cpu_s for r in stage.ok() if r.engine_cpu_s > 0]
        need, cost_text = seeds_needed(sc, d.seed_sd, float(np.median(cost)) if cost else math.nan)
        if need is not None and need <= stage.replicates:
            way = (f"{stage.replicates} seeds per point had power 0.8 at the relevant effect ({cost_text}), so no "
                   f"factor moves {tgt.response} that much inside this box: wider factor ranges or other factors "
                   "are needed.")
        else:
            way = ("more seeds per point (calibration.max_replicates), a smaller calibration.relevant_effect or "
                   "wider factor ranges are needed" + (f"; {cost_text}." if cost_text else "."))
        raise _Stop("no_significant_effect",
                    f"no factor has an effect that can be told from the seed-to-seed noise at alpha = "
                    f"{cal.alpha:g} ({d.method}): the largest effect is {big} = {d.effects[big]:+.4g} "
                    f"(p = {d.p[big]:.3g}, adjusted {d.p_adjusted.get(big, math.nan):.3g}), the effect found with "
                    f"power 0.8 is {d.threshold:.4g} and the {noise} sd is {d.seed_sd:.4g} ({len(y)} runs). No "
                    f"direction is taken; " + way)
    note(f"screening: significant at alpha = {cal.alpha:g} ({d.method}): {', '.join(d.significant)} "
         f"({noise} sd {d.seed_sd:.4g}, effect found with power 0.8: {d.threshold:.4g})")
    reach = box_reach(fit, d.significant, tgt.value, cal.path_step, box)
    record.screening.predicted_box_range = [reach.low, reach.high]
    record.screening.steps_needed = reach.steps_needed
    limits = [param_limits(sc, sc.factor(f).param) for f in d.significant]
    bpath = steepest_path(fit, d.significant, tgt.value, cal.path_step, cal.path_max_steps + 1, box, limits)
    check_path(record, reach, bpath, cal, tgt, note, fit, d.significant,
               stage.seeds() if camp.shared_specimens and not plan.deterministic else None)
    return d.significant, fit, bpath


def _roughness_power(record: CalibrationRecord, det: Determinism, plan, fit, d, z, note) -> None:
    """A deterministic screening's power at the relevant effect, with the measured roughness as its noise."""
    rough, _ = det.noise()
    rp = record.screening.extra["replicate_plan"]
    n_two = int(np.sum(~np.all(z == 0, axis=1)))
    df = int(fit.anova.loc["residual", "df"])
    rp["power"] = inference.effect_power(plan.effect, rough, n_two, df, d.alpha_per_test) if rough else math.nan
    rp["sd"], rp["sd_from"] = rough, "the measured roughness between nearby parameter sets (deterministic response)"
    note(f"screening: with the roughness sd {rough if rough is not None else math.nan:.4g} as the noise, a main effect of "
         f"{plan.effect:.4g} is found with power {rp['power']:.2f} ({n_two} two-level runs, {df} residual df)")


# ------------------------------------------------------------------ response surfaces
def _surfaces(camp: Campaign, record: CalibrationRecord, sig, path_nat, path_resp, note, det: Determinism):
    """Box-Behnken (or its stand-in) around the best path point (on the screening box when no path was
    walked: ``path_nat`` None); move the box until the target is reachable."""
    sc, cal, tgt = camp.sc, camp.sc.calibration, camp.sc.target
    if path_nat is None:   # no path walked (_curved_inside): the screening box itself
        pbox, box = None, sc.box.subset(sig)
    else:
        pbox = design.bbd_box_from_path(path_nat, path_resp, tgt.value)
        box = Box(tuple(sig), *widen_flat(pbox.low, pbox.high, sc.box.subset(sig).half * cal.path_step))
    record.surfaces = []
    dec = None
    if cal.round_decimals:
        dec = [cal.round_decimals[i] for i, f in enumerate(sc.factors) if f.id in sig]
    for move in range(MAX_BOX_MOVES + 1):
        box = _clip_box(sc, box, note)
        s = _surface_stage(camp, record, box, note, pbox if move == 0 else None, det)
        if not s.reduced.terms:
            empty = (f"no term of the quadratic model on the {s.stage} box is significant at alpha = "
                     f"{cal.alpha:g} (seed sd {s.full.pure_error_sd:.4g})")
            if move == MAX_BOX_MOVES:
                raise _Stop("no_significant_effect",
                            f"{empty}: the response cannot be told from noise over this box, so no optimum is "
                            f"offered (after {move} box change(s)). More seeds per point "
                            f"(calibration.max_replicates) or a larger path_step are needed.")
            # over a box one path step wide the response may change less than the seeds resolve: the
            # same centre, twice the width (the change across it doubles, the curvature's fourfold)
            wide = box.moved(box.centre - 2 * box.half, box.centre + 2 * box.half)
            note(f"{s.stage}: {empty}; widening the box to twice its width around the same centre")
            box = wide
            continue
        sol = optimize.solve_target(s.reduced.predict, tgt.value, box=box, decimals=dec,
                                    sig_figs=None if dec else 2, seed=0)
        s.solved(sol)
        if sol.reachable:
            return sol
        if move == MAX_BOX_MOVES:
            return _edge_answer(s, sol, tgt, cal, dec, note)
        centre = box.to_natural(sol.nearest_extreme_coded)
        note(f"{s.stage}: the box cannot reach the target ({sol.status}: predicted "
             f"{sol.box_min:.4g} .. {sol.box_max:.4g}); moving the box to its extreme nearest the target, "
             f"{', '.join(f'{f} = {c:.4g}' for f, c in zip(sig, centre))}")
        box = box.moved(centre - box.half, centre + box.half)
    raise AssertionError("unreachable")  # pragma: no cover


def _edge_answer(s: SurfaceStage, sol, tgt, cal, dec, note):
    """The last box cannot reach the target by its fit's point estimate: stop ``outside_box`` only when
    the target lies outside the full model's ``1 - alpha`` interval at the box's extreme nearest it;
    otherwise that extreme is the answer (the verification decides)."""
    z = np.asarray(sol.nearest_extreme_coded, float)
    lo, hi, pred, _ = inference.response_interval(s.full, z, cal.alpha, groups=s.packings)
    if not lo <= tgt.value <= hi:
        raise _Stop("outside_box",
                    f"{sol.message}. After {MAX_BOX_MOVES} moves of the box toward the target the model still cannot "
                    f"reach it: at the box's extreme nearest the target the {100 * (1 - cal.alpha):.0f} % interval "
                    f"of the mean response is {lo:.4g} .. {hi:.4g}, which excludes the target {tgt.value:g}; no "
                    f"corner of the box is offered as an answer.")
    # the reduced surface shifted so that it meets the target just inside the extreme: its solution is
    # the extreme's neighbourhood, with the usual rounding and solution set
    shift = tgt.value - s.reduced.predict(z) + (1e-6 if tgt.value > pred else -1e-6) * max(1.0, abs(tgt.value))
    edge = optimize.solve_target(lambda x: s.reduced.predict(x) + shift, tgt.value, box=s.box, decimals=dec,
                                 sig_figs=None if dec else 2, seed=0)
    if not edge.reachable:  # pragma: no cover - the shifted surface meets the target at the extreme
        raise _Stop("outside_box", f"{sol.message}; no point of the box reaches the target")
    note(f"{s.stage}: the fit's point estimate misses the target over the box ({sol.status}: predicted "
         f"{sol.box_min:.4g} .. {sol.box_max:.4g}), but its {100 * (1 - cal.alpha):.0f} % interval at the extreme "
         f"nearest the target, {lo:.4g} .. {hi:.4g}, holds it: the target is not shown outside the box, so that "
         f"extreme is the answer and the verification decides")
    s.extra["edge_answer"] = {"interval": [lo, hi], "predicted": pred, "alpha": cal.alpha}
    unshift = (lambda v: None if v is None else float(v) - shift)
    return dataclasses.replace(edge, predicted=unshift(edge.predicted), rounded_predicted=unshift(edge.rounded_predicted),
                               message=f"{sol.message}; the box's extreme nearest the target is offered: the fit's "
                                       f"interval there holds the target")


def _surface_stage(camp: Campaign, record: CalibrationRecord, box: Box, note, from_path=None,
                   det: Determinism | None = None) -> SurfaceStage:
    """Run one second-order design on ``box``, fit the full and the reduced model, record them.

    ``from_path`` is the :class:`barleydem.doe.design.PathBox` the first box came from.  The tests use
    the pooled seed sd over all design points (OLS on every replicate row); when Levene's test
    rejects equal variance, the reduction uses HC3 errors (:func:`barleydem.inference.variance_check`).
    """
    cal, tgt = camp.sc.calibration, camp.sc.target
    fixed = _fixed_values(camp.sc, list(box.names))
    det = det or Determinism(cal.deterministic)
    D, dname = design.rsm_design(box.k, det.replicates(cal.bbd_centers, "box centre points"))
    stage = camp.run_stage("bbd", [{**fixed, **box.point(row)} for row in D], D, box.names, box.low, box.high,
                           replicates=record.replicates)
    det.observe(stage)
    z, y = stage.long()
    full = surface.fit_coded(z, y, box.names, model="quadratic", response=tgt.response, box=box)
    vc = inference.variance_check(surface.term_matrix(z, box.names, full.terms), y, z,
                                  ["Intercept", *full.terms], cal.alpha)
    robust = "hc3" if vc.equal_variance is False else None
    red = surface.reduce_model(full, alpha=cal.alpha, robust=robust)
    s = SurfaceStage(stage.name, f"{dname}, {D.shape[0]} points x {stage.replicates} seeds", box, full, red,
                     stage.n_runs, robust=robust,
                     packings=stage.seeds() if camp.shared_specimens and not det.deterministic else None)
    s.extra = {"variance_check": {"statistic": vc.statistic, "p": vc.p, "equal_variance": vc.equal_variance,
                                  "errors": vc.errors, "statement": vc.statement},
               "selection": inference.selection_statement(red)["statement"]}
    if robust:
        note(f"{stage.name}: {vc.statement}; the reduced model's tests use them")
    if from_path is not None:  # 0 = the path's start
        s.centre_from_path_step, s.extrapolated_neighbour = int(from_path.best_index) - 1, bool(from_path.extrapolated)
    record.surfaces.append(s)
    if not red.terms:
        return s  # the caller widens the box or stops (_surfaces)
    state, p = lack_of_fit(full, cal.alpha)
    if state == "significant":
        note(f"{stage.name}: significant lack of fit of the quadratic model (p = {p:.3g})")
    elif state == "untestable":
        s.lack_of_fit_note = (
            f"the replicated points gave identical responses (the model has no seeded randomness), so pure "
            f"error is 0 and lack of fit cannot be tested; the residual sd {full.std_dev:.4g} is model misfit")
        note(f"{stage.name}: {s.lack_of_fit_note}")
    return s


def _clip_box(sc, box: Box, note) -> Box:
    low, high = np.array(box.low, float), np.array(box.high, float)
    for i, f in enumerate(box.names):
        lo, hi = param_limits(sc, sc.factor(f).param)
        if low[i] < lo or high[i] > hi:
            note(f"box of {f} [{low[i]:.4g}, {high[i]:.4g}] clipped to the allowed range [{lo:g}, {hi:g}]")
            low[i], high[i] = max(low[i], lo), min(high[i], hi)
    return box.moved(low, high)


def _uncertainty(record: CalibrationRecord, sol, target, alpha: float) -> None:
    """The answer's interval, inverse-prediction region and bootstrap (record.uncertainty)."""
    s = record.surfaces[-1]
    chosen = {f: float(v) for f, v in zip(s.box.names, sol.point_natural)}
    record.uncertainty = answer_uncertainty(s.reduced, np.asarray(sol.point_coded, float), chosen, target, alpha,
                                            full=s.full, groups=s.packings, robust=s.robust)


def write_json(path: Path, record: CalibrationRecord) -> None:
    """Write ``calibration.json`` (kept for older callers: ``record.write(path)``)."""
    record.write(path)
