"""The emulator method of ``calibrate rigid`` (``--method emulator``): history matching over every heap.

Sequence (settings ``calibration.emulator_*``; statistics in :mod:`.emulator` and :mod:`.history`):

1. **Factors**: ``--factors`` / ``emulator_factors``; else x2, x3, x5 where the scenario has
   them (the study's significant box); ``--all-factors`` every factor.  The others stay at mid level.
2. **Plan**, printed before any run: runs per wave, verification, CPU-hours (from
   ``machine.run_cost_s``, else from the first packing's runs; over ``machine.budget_cpu_h`` it
   stops unless ``--yes``).
3. **Waves**: single runs in packing blocks (:mod:`.design`; one stage ``NN_emulator`` per packing:
   with ``packing = "shared"`` all its points start from one packing).  After each wave, an emulator
   per target response on every heap so far, the implausibility over the box and the region left;
   the next wave's runs lie inside it.  An empty region stops the campaign (``empty_region``, exit 3)
   with the closest approach and the response that rules it out.
4. **Answer**: the region's range per factor, its point nearest the box centre among those where
   every emulator's mean lies in its target's band (else among all its points), the emulators'
   prediction there with its interval, and ``verify_runs`` heaps at it (new packings) judged by the
   equivalence test against each physical band (:func:`equivalence`).

Resume: every point follows from the seed and the finished runs (rounded coded points), so a rerun
meets the same stages and reads their runs from the store.
"""
from __future__ import annotations

import logging
import math
import time
from typing import Any, Callable, Sequence

import numpy as np

from barleydem.calibration.emulator_record import EmulatorRecord
from barleydem.calibration.path import fixed_values
from barleydem.calibration.plan import BudgetExceeded
from barleydem.campaign.campaign import Campaign
from . import design, emulator, history
from .history import Target

log = logging.getLogger(__name__)

__all__ = ["run_emulator", "choose_factors", "targets_from", "equivalence", "STUDY_BOX"]

#: the study's significant factors (its Plackett-Burman screening): the default box
STUDY_BOX = ("x2", "x3", "x5")
#: the packed column's height, the emulator's per-packing covariate
PACKED_HEIGHT = "packed_height_mm"
#: the source of the target taken from the scenario's [target] (its equivalence test uses that target as it is)
_SCENARIO_TARGET = "{} [target]"


def choose_factors(sc, factors: str | None = None, all_factors: bool = False) -> list[str]:
    """The factor ids the emulator varies (module docstring, step 1).

    Raises
    ------
    ValueError
        An unknown id, or ``all_factors`` with ``factors``.
    """
    known = [f.id for f in sc.factors]
    text = factors or sc.calibration.emulator_factors
    if all_factors:
        if factors:
            raise ValueError("--all-factors and --factors exclude each other")
        return known
    if text:
        ids = [f.strip() for f in text.split(",") if f.strip()]
        bad = [f for f in ids if f not in known]
        if bad or not ids:
            raise ValueError(f"{sc.source}: factors {', '.join(bad) or repr(text)} unknown; the scenario's factors "
                             f"are {', '.join(known)}")
        return [f for f in known if f in ids]
    study = [f for f in known if f in STUDY_BOX]
    return study or known


def targets_from(sc, extra: Sequence[Target] = ()) -> list[Target]:
    """The scenario's ``[target]`` and ``extra`` ones (from physical data; these win on a shared response).

    Raises
    ------
    ValueError
        A response the test does not report, or a target without scatter and repeats.
    """
    from ..virtual import get_test

    out: dict[str, Target] = {}
    tg = sc.target
    if tg is not None:
        sd = float(np.std(tg.values, ddof=1)) if len(tg.values) > 1 else abs(tg.value) * tg.cv_percent / 100.0
        out[tg.response] = Target(tg.response, float(tg.value), sd, int(len(tg.values) or tg.repeats),
                                  _SCENARIO_TARGET.format(sc.source))
    for t in extra:
        out[t.response] = t
    known = get_test(sc.test).RESPONSES
    bad = [r for r in out if r not in known]
    if bad:
        raise ValueError(f"target response(s) {', '.join(bad)} are not reported by the {sc.test} test; it reports "
                         f"{', '.join(known)}")
    if not out:
        raise ValueError(f"{sc.source}: no target (a [target] or physical data)")
    return list(out.values())


def equivalence(values: Sequence[float], target: Target, sc) -> dict[str, Any]:
    """The verification verdict of ``values`` against ``target``'s physical band.

    The one place the method calls the equivalence test (:func:`barleydem.calibration.decide.verification_stats`,
    TOST against the band); the scenario's own target is used as it is, another target as a target of
    its mean, cv and repeats.
    """
    from barleydem.calibration.decide import verification_stats
    from ..scenario import Target as ScenarioTarget

    tg = sc.target
    if tg is None or target.source != _SCENARIO_TARGET.format(sc.source):     # a target from physical data
        cv = 100.0 * target.sd / abs(target.value) if target.value else 0.0
        tg = ScenarioTarget(target.response, target.value, min(cv, 100.0), max(target.n, 1))
    return verification_stats(list(values), tg)


def run_emulator(camp: Campaign, contacts: dict[str, Any] | None = None, notify: Callable[[str], None] | None = None,
                 confirm: bool = False, targets: Sequence[Target] = (), factors: str | None = None,
                 all_factors: bool = False) -> EmulatorRecord:
    """Run (or resume) the emulator method on ``camp``; the record (``status`` calibrated_equivalent /
    calibrated_consistent / not_equivalent / empty_region / analysis_failed).

    Raises
    ------
    BudgetExceeded
        The plan's CPU-hours exceed ``machine.budget_cpu_h`` and ``confirm`` is False.
    ValueError
        Unknown factors or target responses (before any run).
    CampaignAborted, EngineNotFound
        From the campaign.
    """
    sc, cal = camp.sc, camp.sc.calibration
    t_start = time.monotonic()
    fids = choose_factors(sc, factors, all_factors)
    tg = targets_from(sc, targets)
    box, fixed = sc.box.subset(fids), fixed_values(sc, fids)
    rec = EmulatorRecord.new(camp, contacts, tg, fids, box, fixed)

    def note(m: str) -> None:
        rec.messages.append(m)
        log.info(m)
        if notify is not None:
            notify(m)

    region = None
    try:
        region = _waves(camp, rec, box, fixed, tg, note, confirm)
        if region.empty:
            c = rec.region["closest"]
            rec.status = "empty_region"
            rec.message = (f"no parameter set is left: every point of the box has implausibility >= {cal.emulator_cutoff:g}; "
                           f"closest approach I = {c['implausibility']:.3g} at "
                           f"{_fmt(box.point(np.asarray(c['coded'])))}, ruled out by {c['ruled_out_by']} "
                           f"({', '.join(f'{r} {v:.3g}' for r, v in c['per_response'].items())})")
        else:
            _answer(camp, rec, box, fixed, tg, region, note)
    except ValueError as exc:
        log.exception("analysis failed")
        rec.status, rec.message = "analysis_failed", f"the analysis failed: {exc}"
    from barleydem.calibration.study import _totals

    rec.heaps = _heap_table(camp, box, tg)
    rec.estimator_spread = _estimator_spread(camp, box)
    if rec.estimator_spread.get("sd_of_means") is not None:
        note(f"the angle estimators' means over the design heaps ({', '.join(f'{k} {v:.3g}' for k, v in rec.estimator_spread['means'].items())}) "
             f"spread by sd {rec.estimator_spread['sd_of_means']:.3g} deg: a target whose estimator is not the one the "
             f"physical test used should state at least that as its model discrepancy")
    rec.totals = _totals(camp, t_start).to_dict()
    rec.region_obj = region
    return rec


def _fmt(point: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:.4g}" for k, v in point.items())


def _plan(camp, rec: EmulatorRecord, box, note, confirm: bool, cost_s: float | None, how: str) -> None:
    cal, m = camp.sc.calibration, camp.sc.machine
    w1 = cal.emulator_packings * cal.emulator_per_packing
    later = (cal.emulator_waves - 1) * cal.emulator_wave_packings * cal.emulator_per_packing
    runs = w1 + later + cal.verify_runs
    packings = cal.emulator_packings + (cal.emulator_waves - 1) * cal.emulator_wave_packings + cal.verify_runs
    cpu_h = None if cost_s is None else runs * cost_s / 3600.0
    rec.plan = {"factors": list(box.names), "wave_1_runs": w1, "later_waves_runs_at_most": later,
                "verification_runs": cal.verify_runs, "runs_at_most": runs, "packings_at_most": packings,
                "run_cost_s": cost_s, "run_cost_from": how, "cpu_h": cpu_h}
    note(f"plan (emulator): factors {', '.join(box.names)}; wave 1: {cal.emulator_packings} packings x "
         f"{cal.emulator_per_packing} points = {w1} runs; waves 2-{cal.emulator_waves}: at most {later} runs "
         f"({cal.emulator_wave_packings} packings a wave); verification {cal.verify_runs} runs; at most {runs} runs "
         f"on {packings} packings" + (f", ~{cpu_h:.3g} engine CPU-hours at {cost_s:.3g} CPU-s a run ({how}; the "
                                        f"packings' own cost not included)" if cpu_h is not None else
                                        ", CPU-hours once the first packing's runs are measured"))
    if cpu_h is not None and m.budget_cpu_h and cpu_h > m.budget_cpu_h and not confirm:
        raise BudgetExceeded(f"the emulator plan needs about {cpu_h:.3g} engine CPU-hours ({runs} runs at "
                             f"{cost_s:.3g} CPU-s), more than machine.budget_cpu_h = {m.budget_cpu_h:g} in "
                             f"{camp.sc.source}; rerun with --yes (finished runs are kept)")


def _run_block(camp, box, fixed, z: np.ndarray):
    return camp.run_stage("emulator", [{**fixed, **box.point(p)} for p in z], z, box.names, box.low, box.high,
                          replicates=1)


def _waves(camp, rec: EmulatorRecord, box, fixed, tg: list[Target], note, confirm: bool) -> history.Region:
    cal = camp.sc.calibration
    run_cost = camp.sc.machine.run_cost_s or None
    _plan(camp, rec, box, note, confirm, run_cost, "machine.run_cost_s")
    if not camp.shared_specimens:
        note("every run pours its own packing (packing = per_run): the emulator cannot separate the packing "
             "effect and fits it as residual scatter")
    cand = history.candidates(box.k, cal.start_seed)
    blocks = design.first_wave(box.k, cal.emulator_packings, cal.emulator_per_packing, cal.start_seed)
    region = None
    for wave in range(1, cal.emulator_waves + 1):
        if wave > 1:
            run_z = _heaps(camp, box, tg[0].response).z
            blocks = design.next_wave(region.z[region.inside], run_z, cal.emulator_wave_packings,
                                      cal.emulator_per_packing)
        stages = []
        for b, z in enumerate(blocks):
            st = _run_block(camp, box, fixed, z)
            stages.append(st.name)
            if run_cost is None and st.ok():
                run_cost = float(np.mean([r.engine_cpu_s for r in st.ok()]))
                _plan(camp, rec, box, note, confirm, run_cost, "mean of the first packing's runs")
        ems = {t.response: emulator.choose_fit(t.response, _heaps(camp, box, t.response)) for t in tg}
        region = history.match(ems, tg, np.vstack([cand, _heaps(camp, box, tg[0].response).z]),
                               cal.emulator_discrepancy_percent, cal.emulator_cutoff)
        summ = region.summary(box)
        rec.waves.append({"wave": wave, "stages": stages, "runs": int(sum(len(z) for z in blocks)),
                          "heaps_total": int(ems[tg[0].response].n_heaps), "region": summ,
                          "emulators": {r: emulator.summary_line(e) for r, e in ems.items()}})
        rec.emulators = {r: e.to_dict() for r, e in ems.items()}
        rec.region = summ
        for e in ems.values():
            note(f"wave {wave}: {emulator.summary_line(e)}")
        note(f"wave {wave}: {100 * summ['fraction']:.1f} % of the box not ruled out (I < {cal.emulator_cutoff:g})"
             + ("" if region.empty else f"; ranges {', '.join(f'{k} {a:.4g}..{b:.4g}' for k, (a, b) in summ['ranges'].items())}"))
        if region.empty:
            break
    return region


def _answer(camp, rec: EmulatorRecord, box, fixed, tg: list[Target], region: history.Region, note) -> None:
    cal = camp.sc.calibration
    ems = {r: emulator.Emulator.from_dict(d) for r, d in rec.emulators.items()}
    # the heaps are verified against the band: take a point the emulators expect inside every band
    banded = history.in_bands(ems, tg, region.z)
    if np.any(banded & region.inside):
        z = region.nearest_centre(banded)
        rec.chosen_rule = "the region's point nearest the box centre where every emulator's mean lies in its band"
    else:
        z = region.nearest_centre()
        rec.chosen_rule = ("the region's point nearest the box centre (no point of the region has every emulator's "
                           "mean in its band)")
    z = np.round(z, design.ROUND_CODED)
    rec.chosen_coded = [float(v) for v in z]
    rec.chosen = box.point(z)
    for t in tg:
        em = ems[t.response]
        lo, hi = em.interval(z[None, :])
        hv = math.sqrt(float(em.heap_var(z[None, :])[0]))
        m = float(em.mean(z[None, :])[0])
        i_t = history.implausibility(ems, [t], z[None, :], cal.emulator_discrepancy_percent)[0, 0]
        rec.predicted[t.response] = {"mean": m, "interval": [float(lo[0]), float(hi[0])], "level": emulator.LEVEL,
                                     "heap_sd": hv, "implausibility": float(i_t)}
    note(f"answer: {_fmt(rec.chosen)} ({rec.chosen_rule}); predicted "
         + "; ".join(f"{r} {p['mean']:.4g} [{p['interval'][0]:.4g}, {p['interval'][1]:.4g}]"
                     for r, p in rec.predicted.items()))
    stage = camp.run_stage("verify_chosen", [{**fixed, **rec.chosen}], z[None, :], box.names, box.low, box.high,
                           replicates=cal.verify_runs)
    ok = stage.ok()
    per = {}
    for t in tg:
        vals = [r.responses.get(t.response) for r in ok]
        per[t.response] = equivalence([v for v in vals if _finite(v)], t, camp.sc)
    main = per[tg[0].response]
    rec.verification = {"chosen": {"stage": stage.name, "runs": stage.n_runs, **main, "per_response": per}}
    verdicts = {r: v.get("status", "n/a") for r, v in per.items()}
    rec.status = answer_status(verdicts.values())
    rec.message = (f"{rec.status} (emulator): region {', '.join(f'{k} {a:.4g}..{b:.4g}' for k, (a, b) in rec.region['ranges'].items())}"
                   f" ({100 * rec.region['fraction']:.1f} % of the box); point {_fmt(rec.chosen)}; verification "
                   f"({stage.n_runs} heaps): " + "; ".join(
                       f"{r} mean {per[r]['mean']:.4g} ({verdicts[r]} to the band {per[r]['band'][0]:.4g}..{per[r]['band'][1]:.4g})"
                       for r in per))


def answer_status(verdicts) -> str:
    """The record's status from the verification verdicts of every target response: equivalent only
    when every one is, consistent when every one is at least consistent, else not equivalent."""
    v = set(verdicts)
    if v and v <= {"equivalent"}:
        return "calibrated_equivalent"
    if v and v <= {"equivalent", "consistent"}:
        return "calibrated_consistent"
    return "not_equivalent"


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _emulator_runs(camp, box):
    for stage in camp.stages:
        if stage.name.endswith("_emulator"):
            for run in stage.ok():
                yield stage, run


def _packing_label(camp, run) -> str:
    """Runs of one seed share a packing when the test shares specimens; otherwise each run is its own."""
    return f"seed {run.seed}" if camp.shared_specimens else run.run_id


def _heaps(camp, box, response: str) -> emulator.Heaps:
    """Every emulator-stage heap with a finite ``response`` (the packed height where every one has it)."""
    z, y, pk, h = [], [], [], []
    for _, run in _emulator_runs(camp, box):
        v = run.responses.get(response)
        if not _finite(v):
            continue
        z.append(box.to_coded([run.values[f] for f in box.names]))
        y.append(float(v))
        pk.append(_packing_label(camp, run))
        h.append(run.responses.get(PACKED_HEIGHT))
    height = np.asarray(h, float) if h and all(_finite(v) for v in h) else None
    return emulator.Heaps(np.asarray(z, float).reshape(-1, box.k), np.asarray(y, float), pk, height)


#: the repose angle estimators compared for the model-discrepancy note
ANGLE_ESTIMATORS = ("angle_image_deg", "angle_profile_deg", "angle_hr_deg", "angle_deg")


def _estimator_spread(camp, box) -> dict[str, Any]:
    """Means of the angle estimators over the design heaps and their sd (empty for a test without them)."""
    means = {}
    for name in ANGLE_ESTIMATORS:
        v = [float(run.responses[name]) for _, run in _emulator_runs(camp, box) if _finite(run.responses.get(name))]
        if v:
            means[name] = float(np.mean(v))
    if len(means) < 2:
        return {}
    return {"means": means, "sd_of_means": float(np.std(list(means.values()), ddof=1))}


def _heap_table(camp, box, tg: list[Target]) -> list[dict[str, Any]]:
    """Every heap of the campaign (design and verification) for the record."""
    out = []
    for stage in camp.stages:
        for run in stage.records:
            out.append({"stage": stage.name, "run_id": run.run_id, "status": run.status,
                        "packing": _packing_label(camp, run),
                        "coded": [float(v) for v in box.to_coded([run.values[f] for f in box.names])],
                        "packed_height_mm": run.responses.get(PACKED_HEIGHT),
                        "responses": {t.response: run.responses.get(t.response) for t in tg}})
    return out
