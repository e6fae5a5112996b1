"""The adaptive calibration (``--method adaptive``): a space-filling start, a Gaussian-process
surrogate, runs where the surrogate expects the target near the box centre, verification and
refinement.  Same campaign store, resume, failure policy, record and report as the study's sequence.

Sequence:

1. **Factors**: ``--factors`` (or ``calibration.adaptive_factors``); else, with
   ``calibration.adaptive_screen``, the study's Plackett-Burman screening picks the significant
   ones; else every factor of the scenario (a factor without effect costs nothing but a long
   length scale of the surrogate).  The others stay at their mid level.
2. **Start** (stage ``start``): the box centre and a Latin hypercube (``scipy.stats.qmc``,
   ``calibration.start_seed``) of ``adaptive_start`` points (default: factors + 1).  Unless the
   scenario says the response is deterministic, the centre is run twice (or ``replicates``
   times): identical values mean deterministic (one seed a point from then on), different ones
   give the replicate scatter that becomes the surrogate's white-noise term.  A deterministic
   response's roughness is measured over nearby parameter sets of the centre
   (:func:`barleydem.calibration.roughness.measure`) and is that noise instead.
3. **Surrogate** (stage ``surrogate``, grown point by point like the steepest path): the next
   point is, among candidates likely to land inside the target band (probability under the
   posterior, :func:`barleydem.calibration.gp.next_point`), the one nearest the box centre.  It stops when the
   surrogate is ``adaptive_p_stop`` sure of such a point (the target set is tight there), or
   after ``adaptive_max_runs`` design points; the same rule for a deterministic response (one
   run landing in the band is one draw of its roughness, not the answer).
4. **Verification** at that point (``verify_runs`` seeds, or for a deterministic response
   ``verify_runs`` parameter sets of its neighbourhood: :func:`barleydem.calibration.roughness.run_neighbourhood`),
   tested for consistency and equivalence (:func:`barleydem.calibration.decide.verify_responses`), and
   **refinement** (:mod:`barleydem.calibration.refine`) with the surrogate refitted on every run so far.
5. **Solution set** from the final posterior, with its uncertainty (:func:`barleydem.calibration.gp.solution_set`).

Resume: every point follows from the finished runs (fixed seeds, coded points rounded to
1e-4), so a rerun meets the same points and reads their runs from disk.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Any, Callable

import numpy as np

from barleydem.box import Box
from barleydem.calibration import gp
from barleydem.calibration import roughness
from barleydem.calibration.adaptive_record import AdaptiveStage, AdaptiveStep
from barleydem.calibration.decide import (equivalence_margin, target_sd, verification_alpha,
                                          verification_family, verification_stats)
from barleydem.calibration.determinism import Determinism
from barleydem.calibration.path import Stop as _Stop, fixed_values as _fixed_values
from barleydem.calibration.record import CalibrationRecord, Verification
from barleydem.calibration.refine import refine, tolerance
from barleydem.calibration.roughness import noise_args
from barleydem.calibration.study import _begin, _screening, _totals
from barleydem.calibration.verify import answer_status, final_verification, status_sentence
from barleydem.campaign.campaign import Campaign

log = logging.getLogger(__name__)

__all__ = ["run_adaptive", "choose_factors", "ROUND_CODED"]

#: decimals of the coded points run (a float's last bits must not change a run id on resume)
ROUND_CODED = 4
#: a deterministic response's next run stays this far (coded) from every point run (same value)
MIN_DISTANCE = 0.01
_KINDS = ("start", "roughness", "surrogate", "verify_chosen", "refine")


def choose_factors(sc, factors: str | None) -> list[str] | None:
    """The factor ids named by ``factors`` (comma-separated) or the scenario; None = decide later.

    Raises
    ------
    ValueError
        An id that is not one of the scenario's factors.
    """
    text = factors if factors else sc.calibration.adaptive_factors
    if not text:
        return None
    ids = [f.strip() for f in text.split(",") if f.strip()]
    known = [f.id for f in sc.factors]
    bad = [f for f in ids if f not in known]
    if bad or not ids:
        raise ValueError(f"{sc.source}: factors {', '.join(bad) or repr(text)} unknown; the scenario's factors "
                         f"are {', '.join(known)}")
    return [f for f in known if f in ids]


def run_adaptive(camp: Campaign, contacts: dict[str, Any] | None = None,
                 notify: Callable[[str], None] | None = None, factors: str | None = None) -> CalibrationRecord:
    """Run (or resume) the adaptive calibration of ``camp.sc``; the typed record.

    Parameters
    ----------
    camp : Campaign
    contacts : dict, optional
        Where contact parameters came from (recorded).
    notify : callable, optional
        Called with every decision.
    factors : str, optional
        Comma-separated factor ids (overrides ``calibration.adaptive_factors``).

    Returns
    -------
    CalibrationRecord
        ``status`` ``calibrated_equivalent`` / ``calibrated_consistent`` / ``not_equivalent`` (what the
        verification showed), or ``outside_box`` / ``no_significant_effect`` /
        ``analysis_failed`` with a message.

    Raises
    ------
    CampaignAborted, EngineNotFound
        From the campaign.
    ValueError
        No target, no factors, or unknown factor ids.
    """
    sc = camp.sc
    if sc.target is None or not sc.factors:
        raise ValueError(f"{sc.source}: a calibration needs [target] and [factors.*]")
    fids = choose_factors(sc, factors)
    t_start = time.monotonic()
    record, det, note = _begin(camp, contacts, notify)
    try:
        how = "given (--factors or calibration.adaptive_factors)" if fids else ""
        if fids is None and sc.calibration.adaptive_screen:
            fids, _ = _screening(camp, record, note, det)
            how = "significant in the Plackett-Burman screening"
        elif fids is None:
            fids, how = [f.id for f in sc.factors], "every factor of the scenario"
        _adaptive(camp, record, det, fids, how, note)
    except _Stop as stop:
        record.status, record.message = stop.status, stop.message
    except ValueError as exc:
        log.exception("analysis failed")
        record.status, record.message = "analysis_failed", f"the analysis failed: {exc}"
    record.determinism = det.to_dict()
    record.totals = _totals(camp, t_start)
    return record


def _adaptive(camp: Campaign, record: CalibrationRecord, det: Determinism, fids: list[str], how: str, note) -> None:
    sc, cal, tgt = camp.sc, camp.sc.calibration, camp.sc.target
    box = sc.box.subset(fids)
    fixed = _fixed_values(sc, fids)
    record.significant, record.fixed = list(fids), fixed
    n0 = cal.adaptive_start or len(fids) + 1
    ast = AdaptiveStage(list(fids), how, box.bounds(), fixed, {"points": n0, "seed": cal.start_seed,
                        "design": "box centre + optimised Latin hypercube (scipy.stats.qmc)"}, math.nan, "")
    record.adaptive = ast
    note(f"adaptive: factors {', '.join(fids)} ({how}); start of {n0} points")
    _start(camp, det, box, fixed, n0, ast, note)
    tol, tol_how = _band(camp, box, det)
    ast.band_tolerance, ast.tolerance_from = tol, tol_how
    nxt = _surrogate_loop(camp, det, box, fixed, n0, ast, tol, note)
    _check_reachable(camp, box, fixed, det, ast)
    z = np.round(nxt.z, ROUND_CODED)
    ast.chosen = box.point(z)
    ast.predicted = {"mean": nxt.mean, "sd": nxt.sd, "p_in": nxt.p_in}
    ast.params_chosen = _params(camp, {**fixed, **ast.chosen})
    margin, m_how = equivalence_margin(cal, tgt)
    stage, noise = roughness.run_neighbourhood(camp, det, "verify_chosen", fixed, box, ast.chosen, cal.verify_runs,
                                               "verification")
    st = verification_stats([r.response for r in stage.ok()], tgt, verification_alpha(cal, 1), margin,
                            **noise_args(det, noise))
    st.update(margin_from=m_how, noise=noise, family=verification_family(cal, 1))
    v = Verification(stage.name, stage.n_runs, st)
    record.verification = {"chosen": v}
    note(f"verification: mean {v.stats['mean']:.4g} ({v.stats['rel_error_percent']:+.2f} % from {tgt.value:g}); "
         f"{v.stats.get('statement', '')}")

    def surface_for(history):
        return _fit(camp, box, fixed, det).mean

    record.refinement = refine(camp, det, box, fixed, surface_for, v.stats, z, note)
    final = _fit(camp, box, fixed, det)
    ast.kernel = final.kernel_text()
    s_t, n_t = target_sd(tgt)
    ast.solution_set = gp.solution_set(final, tgt.value, box, s_target=s_t, n_target=n_t, seed=cal.start_seed)
    record.status = answer_status(record)
    record.message = _message(record, tgt.value)


def _start(camp, det: Determinism, box: Box, fixed, n0: int, ast: AdaptiveStage, note) -> None:
    cal = camp.sc.calibration
    Z = np.round(gp.start_design(box.k, n0, cal.start_seed), ROUND_CODED)
    reps = det.replicates(cal.replicates, "start design")
    if reps == 1 and cal.deterministic != "yes":
        Z = np.vstack([Z, Z[:1]])            # the centre twice: is there any seed-to-seed scatter?
        ast.start["centre_repeated"] = True
    stage = camp.run_stage("start", [{**fixed, **box.point(z)} for z in Z], Z, box.names, box.low, box.high,
                           replicates=reps)
    det.observe(stage)
    if not stage.ok():
        raise _Stop("analysis_failed", "every run of the start design failed; no surrogate can be fitted")
    if det.evidence:
        note(f"determinism: {det.evidence}")
    if det.deterministic:
        roughness.measure(camp, det, box, fixed, [stage.ok()[0].response], note)


def _band(camp, box: Box, det: Determinism) -> tuple[float, str]:
    """The acquisition's band: the tolerance the verification will be held to."""
    cal, tgt = camp.sc.calibration, camp.sc.target
    noise_var = _observations(camp, box, det)[3]
    sd = math.sqrt(noise_var) if noise_var > 0 else math.nan
    return tolerance(tgt.value, {"n": cal.verify_runs, "sd": sd}, cal.tolerance_percent)


def _surrogate_loop(camp, det: Determinism, box: Box, fixed, n0: int, ast: AdaptiveStage, tol: float, note):
    cal, tgt = camp.sc.calibration, camp.sc.target
    reps = det.replicates(cal.replicates, "surrogate steps")
    stage = camp.run_stage("surrogate", [], None, box.names, box.low, box.high, replicates=reps)
    allowed = max(0, cal.adaptive_max_runs - n0)
    for step in range(1, allowed + 2):
        sur = _fit(camp, box, fixed, det)
        nxt = gp.next_point(sur, tgt.value, tol, cal.adaptive_p_stop, seed=cal.start_seed + step,
                            min_distance=MIN_DISTANCE if det.deterministic else 0.0)
        # a deterministic response's roughness is its noise (the surrogate's white-noise term is the measured
        # roughness): one run landing in the band is one draw of it, so the same certainty rule holds
        sure = nxt.p_in >= cal.adaptive_p_stop
        if sure or step > allowed:
            ast.stop = {"reason": "sure" if sure else "budget", "p_in": nxt.p_in,
                        "after_steps": step - 1}
            note(f"surrogate: {'sure of' if ast.stop['reason'] == 'sure' else 'run budget spent; best guess'} "
                 f"a point in the band {tgt.value:g} +- {tol:.3g} (P = {nxt.p_in:.3f}) after {step - 1} steps")
            return nxt
        z = np.round(nxt.z, ROUND_CODED)
        s = AdaptiveStep(step, box.point(z), [float(v) for v in z], nxt.p_in, nxt.mean, nxt.sd, nxt.rule)
        camp.add_points(stage, [{**fixed, **s.point}], z[None, :], label=f"{stage.name} step {step}")
        m, _, n = stage.point_means()[-1]
        s.mean, s.n = (None if n == 0 else m), n
        ast.steps.append(s)
        note(f"surrogate step {step}: {', '.join(f'{f} = {v:.4g}' for f, v in s.point.items())} (expected "
             f"{nxt.mean:.4g} +- {nxt.sd:.2g}, P(in band) {nxt.p_in:.2f}): got "
             + ("nothing (every run failed)" if n == 0 else f"{m:.4g}"))
    raise AssertionError("unreachable")  # pragma: no cover


def _coded_runs(camp, box: Box):
    """Every finished run of the adaptive stages, with its coded point (rounded to 1e-9) as a key."""
    for stage in camp.stages:
        if stage.name[3:] not in _KINDS:
            continue
        for run in stage.ok():
            yield tuple(np.round(box.to_coded([run.values[f] for f in box.names]), 9)), run


def _observations(camp, box: Box, det: Determinism):
    """Per-point means of every adaptive run so far: (coded points, means, counts, per-run noise variance)."""
    groups: dict[tuple, list[float]] = {}
    for z, run in _coded_runs(camp, box):
        groups.setdefault(z, []).append(run.response)
    z = np.array(list(groups), float).reshape(-1, box.k)
    ys = [np.asarray(v, float) for v in groups.values()]
    var, df = gp.pooled_variance(ys)
    rough = det.noise()[0] if det.deterministic else None
    noise = (rough ** 2 if rough else 0.0) if det.deterministic else (var if df else 0.0)
    return z, np.array([y.mean() for y in ys]), np.array([y.size for y in ys]), noise


def _fit(camp, box: Box, fixed, det: Determinism) -> gp.Surrogate:
    z, y, n, noise = _observations(camp, box, det)
    return gp.fit_surrogate(z, y, n, noise, seed=camp.sc.calibration.start_seed)


def _check_reachable(camp, box: Box, fixed, det, ast: AdaptiveStage) -> None:
    """Stop when the surrogate says the box cannot reach the target (no corner offered)."""
    tgt = camp.sc.target
    sur = _fit(camp, box, fixed, det)
    ast.noise = {"deterministic": det.deterministic, "noise_sd": math.sqrt(sur.noise_var) if sur.noise_var > 0
                 else sur.roughness_sd,
                 "from": ("no seed noise (deterministic); the roughness measured over nearby parameter sets is the "
                          "surrogate's noise" if det.deterministic and sur.noise_var > 0 else
                          "no seed noise (deterministic); roughness fitted as a white-noise kernel term"
                          if det.deterministic else "pooled replicate scatter")}
    best, _, (lo, hi) = gp.iso_points(sur, tgt.value, polish=0)
    if best is None:
        raise _Stop("outside_box", f"the surrogate cannot reach the target over the box: its mean spans "
                                   f"{lo:.4g} .. {hi:.4g} and the target {tgt.value:g} lies "
                                   f"{'above' if tgt.value > hi else 'below'}; no corner of the box is "
                                   f"offered as an answer (widen the factor ranges)")


def _params(camp, values) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v)
            for k, v in dataclasses.asdict(camp.scenario_at(values).params).items()}


def _message(record: CalibrationRecord, target: float) -> str:
    from barleydem.calibration.report_refine import refinement_message

    v = record.verification["chosen"].stats
    ast = record.adaptive
    return (f"calibrated (adaptive): {', '.join(f'{k} = {x:.4g}' for k, x in ast.chosen.items())} (predicted "
            f"{ast.predicted['mean']:.4g}); verification mean {v['mean']:.4g} ({v['rel_error_percent']:+.2f} % "
            f"from {target:g}): {status_sentence(record.status, final_verification(record))}"
            + refinement_message(record.refinement))
