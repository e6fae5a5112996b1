"""The study sequence's verification (:mod:`barleydem.calibration.study`): the verification plan, the runs at
the chosen and the rounded point, the answer's verification after refinement, the campaign's
status from it and the calibrated message.  The statistics are :func:`barleydem.calibration.decide.verify_responses`'s
(``docs/statistics.md``, section 7)."""
from __future__ import annotations

import dataclasses
import math
from typing import Any

from barleydem import inference
from barleydem.calibration import roughness
from barleydem.calibration.record import CALIBRATED_STATUSES, CalibrationRecord, Choice, Verification, num
from barleydem.calibration.path import fixed_values as _fixed_values
from barleydem.campaign.campaign import Campaign
from barleydem.calibration.decide import equivalence_margin, target_sd, verification_alpha, verification_family, verification_stats
from barleydem.calibration.determinism import Determinism
from barleydem.calibration.plan import PILOT_SD_LEVEL, _cap, sd_upper_bound
from barleydem.calibration.roughness import noise_args

__all__ = ["final_verification", "answer_status", "status_sentence", "calibrated_message", "verify", "topup_count"]


def final_verification(record: CalibrationRecord) -> dict[str, Any]:
    """The verification of the answer offered: the best refinement step's when a refinement found a
    better point than the first verification, else the chosen point's."""
    ref, t = record.refinement, record.target["value"]
    best = record.verification["chosen"].stats
    if ref is not None and ref.params:   # refine.refine keeps the parameters of its step nearest the target
        for st in (step.stats for step in ref.steps if step.stats.get("n")):
            if abs(st["mean"] - t) < abs(best["mean"] - t):
                best = st
    return best


def answer_status(record: CalibrationRecord) -> str:
    """``calibrated_equivalent``, ``calibrated_consistent`` or ``not_equivalent``: what the answer's
    verification (:func:`final_verification`) showed."""
    st = final_verification(record).get("status")
    return {"equivalent": "calibrated_equivalent", "consistent": "calibrated_consistent"}.get(st, "not_equivalent")


def status_sentence(status: str, v: dict[str, Any]) -> str:
    """What the answer's verification showed, in words (the message's verdict part)."""
    iv, ci = v.get("interval") or [math.nan] * 2, v.get("consistency_interval") or [math.nan] * 2
    m = v.get("margin", math.nan)
    a = v.get("alpha", math.nan)
    tost = (f"{100 * (1 - 2 * a):.0f} % interval of the difference {iv[0]:+.3g} .. {iv[1]:+.3g} against the margin "
            f"+-{m:.3g}")
    need = v.get("seeds_for_equivalence")
    more = (f"equivalence would need about {need} verification values" if need else
            "equivalence would need more physical repeats (the target's own error is too large for the margin)")
    if status == "calibrated_equivalent":
        return f"equivalent to the physical target within +-{m:.3g} ({tost})"
    if status == "calibrated_consistent":
        return (f"consistent with the physical target ({100 * (1 - a):.0f} % interval {ci[0]:+.3g} .. {ci[1]:+.3g} "
                f"holds 0) but not shown within +-{m:.3g} ({tost}); {more}")
    return (f"NOT shown equivalent: the verification differs from the physical target ({100 * (1 - a):.0f} % "
            f"interval {ci[0]:+.3g} .. {ci[1]:+.3g} excludes 0) and is not shown within +-{m:.3g} ({tost})")


def calibrated_message(record: CalibrationRecord, target: float) -> str:
    v = final_verification(record)
    ri = (record.uncertainty or {}).get("response_interval")
    interval = (f", {100 * (1 - record.settings['alpha']):.0f} % interval of the response there "
                f"{ri[0]:.4g} .. {ri[1]:.4g}" if ri else "")
    head = "calibrated" if record.status in CALIBRATED_STATUSES else "not equivalent"
    msg = (f"{head}: {', '.join(f'{k} = {x:.4g}' for k, x in record.choice.chosen.items())} "
           f"(predicted {record.choice.predicted['chosen']:.4g}{interval}); verification mean "
           f"{v['mean']:.4g} ({v['rel_error_percent']:+.2f} % from {target:g}): "
           + status_sentence(record.status, v))
    from barleydem.calibration.report_refine import refinement_message

    return msg + refinement_message(record.refinement)


def verify(camp: Campaign, record: CalibrationRecord, sig, sol, note, det: Determinism) -> None:
    sc, cal, tgt = camp.sc, camp.sc.calibration, camp.sc.target
    fixed = _fixed_values(sc, sig)
    points = {"chosen": {f: float(v) for f, v in zip(sig, sol.point_natural)},
              "rounded": {f: float(v) for f, v in zip(sig, sol.rounded_natural)}}
    params = {key: {k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in dataclasses.asdict(camp.scenario_at({**fixed, **vals}).params).items()}
              for key, vals in points.items()}
    record.choice = Choice(
        points["chosen"], points["rounded"], bool(sol.rounded_in_box),
        {"chosen": num(sol.predicted), "rounded": num(sol.rounded_predicted)},
        {"n": int(sol.sample_natural.shape[0]),
         "range": {f: [float(a), float(b)] for f, (a, b) in zip(sig, sol.range_natural)},
         "sample": [[float(v) for v in row] for row in sol.sample_natural[:50]],
         "factors": list(sig),
         "note": "the target is met on a whole surface of parameter sets; the chosen point is the one "
                 "closest to the box centre"},
        sol.message, params["chosen"], params["rounded"])
    record.verification = {}
    margin, m_how = equivalence_margin(cal, tgt)
    box = record.surfaces[-1].box if record.surfaces else sc.box.subset(sig)
    a_each = verification_alpha(cal, len(points))
    n = _verify_runs(camp, record, det, margin, a_each, note)
    cap = record.plan["verification"]["cap"]
    for key, vals in points.items():
        stage, noise = roughness.run_neighbourhood(camp, det, f"verify_{key}", fixed, box, vals, n,
                                                   f"verification ({key})")
        ys, n_runs = [r.response for r in stage.ok()], stage.n_runs
        extra, need = (topup_count(noise["sd"], noise["df"], len(ys), margin, tgt, a_each, cap)
                       if det.deterministic else (0, None))
        if extra:
            more, noise = roughness.top_up_neighbourhood(camp, det, f"verify_{key}_topup", fixed, box, vals, stage,
                                                         extra, f"verification ({key}, top-up)")
            ys, n_runs = ys + [r.response for r in more.ok()], n_runs + more.n_runs
            record.plan["verification"].setdefault("topup", {})[key] = {
                "first": len(ys) - len(more.ok()), "added": len(more.ok()), "seeds_for_equivalence": need,
                "stage": more.name}
            note(f"verification at the {key} point: the roughness measured on its values asks for about {need} "
                 f"values; {more.n_runs} more nearby parameter sets run (cap {cap})")
        st = verification_stats(ys, tgt, a_each, margin, **noise_args(det, noise))
        st.update(margin_from=m_how, noise=noise, family=verification_family(cal, len(points)))
        v = Verification(stage.name, n_runs, st)
        record.verification[key] = v
        note(f"verification at the {key} point: mean {v.stats['mean']:.4g}, sd {v.stats['sd']:.3g} "
             f"({v.stats['rel_error_percent']:+.2f} % from {tgt.value:g}); {v.stats.get('statement', '')}")


def topup_count(sd: float | None, df: int | None, n_done: int, margin: float, tgt, alpha: float,
                cap: int) -> tuple[int, int | None]:
    """(values to add, values equivalence needs) for a deterministic verification re-planned once on
    the roughness that includes its own values (``sd`` on ``df``: the pooled estimate after the
    first ``n_done`` values).  The first plan came from the box centre's roughness alone (2 df): a
    plan that suffices is mostly one whose estimate came out low, so its values ask again, on more
    df, at the same 80 % bound; the difference is run, up to ``cap`` values in all.  (0, need) when
    the values already suffice or the cap is reached."""
    if sd is None or not df or not math.isfinite(sd):
        return 0, None
    s_t, n_t = target_sd(tgt)
    need = inference.seeds_for_equivalence(sd_upper_bound(sd, 0, df=df), margin, s_t, n_t, alpha)
    if need is None or need <= n_done:
        return 0, need
    return max(0, min(need, cap) - n_done), need


def _planning_sd(record: CalibrationRecord, det: Determinism, upper) -> float | None:
    """The sd a verification value is planned with: the upper confidence bound (``upper``:
    :func:`barleydem.calibration.plan.sd_upper_bound`) of the measured roughness, or of the screening's seed sd -
    with shared packings of the sd within a packing and of the packing-to-packing sd (every
    verification seed has a packing of its own)."""
    if det.deterministic:
        sd, df = det.noise()
        return upper(sd, 0, df=df) if sd is not None and df else None
    sc = record.screening
    if sc is None or not math.isfinite(sc.seed_sd):
        return None
    blocks = sc.extra.get("blocks") or {}
    if blocks:
        within = upper(blocks["sd_within"], 0, df=blocks["df_within"])
        between = upper(blocks["sd_between"], 0, df=blocks["n_blocks"] - 1) if blocks["n_blocks"] > 1 else math.inf
        return math.hypot(within, between)
    df = (record.plan or {}).get("topup", {}).get("df") or int(sc.fit.anova.loc["residual", "df"])
    return upper(sc.seed_sd, 0, df=df)


def _verify_runs(camp: Campaign, record: CalibrationRecord, det: Determinism, margin: float, alpha: float,
                 note) -> int:
    """Verification values per point: ``verify_runs``, raised toward the count equivalence needs (power 0.8
    for a perfect answer, from the screening's seed sd or the measured roughness), capped by the seeds a
    design point may get (``max_replicates``); the plan is recorded in ``record.plan["verification"]``."""
    cal, tgt = camp.sc.calibration, camp.sc.target
    sd = _planning_sd(record, det, sd_upper_bound)
    blocks = (record.screening.extra.get("blocks") if record.screening else None) or {}
    s_t, n_t = target_sd(tgt)
    need = (inference.seeds_for_equivalence(sd, margin, s_t, n_t, alpha)
            if sd is not None and math.isfinite(sd) else None)
    cap = max(cal.verify_runs, _cap(cal))
    n = cal.verify_runs if need is None else int(min(max(cal.verify_runs, need), cap))
    enough = need is not None and need <= n
    record.plan = record.plan or {}
    record.plan["verification"] = {"runs": n, "seeds_for_equivalence": need, "sd": sd, "margin": margin,
                                   "alpha_each": alpha, "suffice": enough, "cap": cap,
                                   "sd_from": f"{100 * PILOT_SD_LEVEL:.0f} % upper confidence bound of the " + (
                                       "measured roughness" if det.deterministic else "screening seed sd" + (
                                           " and of the packing-to-packing sd" if blocks else ""))}
    note(f"verification plan: {n} values per point; " + (
        f"equivalence within +-{margin:.4g} needs about {need} for power {inference.PLANNED_POWER:g} at sd {sd:.3g}"
        + ("" if enough else f", more than the cap {cap}: the plan does not suffice") if need is not None else
        f"no count gives power {inference.PLANNED_POWER:g} for equivalence within +-{margin:.4g} (sd {sd}, the "
        f"target's own error): the verification can show consistency, not equivalence"))
    return n
