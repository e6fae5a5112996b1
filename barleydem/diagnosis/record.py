"""The ``gap.json`` record of a flexible gap diagnosis, its notes and verdict (a mixin of
:class:`barleydem.diagnosis.flexible.Diagnosis`, split off to keep that module to the computation)."""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from barleydem.diagnosis import gap


def cond_label(c: Mapping[str, float]) -> str:
    """``key=value,...`` of a condition (``scenario`` for the scenario's own)."""
    return ",".join(f"{k}={v:g}" for k, v in sorted(c.items())) or "scenario"


def scope_limit_notes(n_held: int, n_cal: int, params, consequence: str) -> list[str]:
    """Notes on what the data's layout cannot test: no held-out condition, too few calibration rows."""
    out = []
    if not n_held:
        out.append("no held-out condition: every observation is at the calibration condition, so the "
                   "shrinkage of the gap cannot be measured")
    if n_cal <= len(params):
        out.append(f"{n_cal} calibration observation(s) for {len(params)} calibrated parameter(s): {consequence}")
    return out


#: what the flexible and the rigid record both say of the winning candidate
WINNER_KEYS = ("fitted_value", "shrinkage", "shrinkage_interval", "held_out_gap", "gap_after_p",
               "remaining_within_noise", "shrinkage_note")


def winner_fields(winner: Mapping[str, Any] | None, extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """The record's fields of the winning candidate: ``ambiguous_with``, :data:`WINNER_KEYS` and ``extra``.

    Without a winner (``None``) they are ``[]`` and ``None``.
    """
    return {"ambiguous_with": winner["ambiguous_with"] if winner else [],
            **{k: winner.get(k) if winner else None for k in (*WINNER_KEYS, *extra)}}


class RecordMixin:
    """Builds the record from a finished diagnosis (attributes of :class:`~barleydem.diagnosis.flexible.Diagnosis`)."""

    def record(self, sur, base, sig, comp, z0, chi2_0, ranked, winner, wall) -> dict[str, Any]:
        """The ``gap.json`` record (see :mod:`barleydem.diagnosis.flexible`)."""
        opt = self.opts
        imp = gap.implausibility(z0)
        obs = []
        for i, r in enumerate(self.rows):
            sim_nat = math.exp(base["f"][i]) if r.log else base["f"][i]
            obs.append({"name": r.name, "condition": self.conds[r.cond] or {"scenario": True},
                        "label": r.label, "segment": r.segment,
                        "calibration": bool(r.cond in self.cal), "physical_mean": r.mean, "physical_sd": r.sd,
                        "n": r.n, "sim_mean": sim_nat, "sim_sd": 0.0, "z": float(z0[i]),
                        "sigma": float(sig[i]), "sigma_components": {k: float(v[i]) for k, v in comp.items() if np.ndim(v) == 1},
                        "implausibility": float(imp[i]),
                        "model_failed": not bool(np.isfinite(base["f"][i])),
                        "flagged": bool(imp[i] > gap.IMPLAUSIBILITY_CUTOFF or not np.isfinite(base["f"][i]))})
        where = [o["label"] for o in obs if o["flagged"]]
        segs = sorted({o["segment"] for o in obs if o["flagged"]})
        notes = list(self.notes)
        res = getattr(self, "var_res", None)
        rough = ([f"{self.rows[i].label} {100 * math.sqrt(v):.1f} %" for i, v in enumerate(res) if v > 0]
                 if res is not None else [])
        notes.append("the bend model is deterministic (no jitter; the seed changes nothing); its simulation "
                     "variance is its resolution, measured by runs at the anchor with every calibrated parameter "
                     f"moved by 2 %: the jumps beyond the Jacobian's prediction (sd, log units ~ %) are "
                     + (", ".join(rough[:6]) + (" ..." if len(rough) > 6 else "") if rough else "0 on every row")
                     + "; these weigh the fits and the model comparison, while each judged model (the baseline, a "
                       "candidate that beats it) has its z from its own resolution, measured the same way at its own "
                       "calibrated point (sigma_components.var_sim; candidates' resolution_sd_own)")
        if "local_mean" in base:
            lm = base["local_mean"]
            notes.append(f"each judged model's values are the local mean of its verified run and its resolution runs "
                         f"({max(lm['runs'])} runs at each condition), and its parameters took one more least-squares "
                         f"step on that mean, predicted by the slopes (baseline: log step "
                         + ", ".join(f"{p} {d:+.4f}" for p, d in zip(self.params, lm["step_log"]))
                         + ("; at the step's bound" if lm["at_step_bound"] else "")
                         + "): the verified run is the one nearest the data, and its jumps lean toward them "
                           "(baseline.params_verified, candidates' params_verified)")
        for o in self.data.for_test(self.test):
            if o.n > 1 and o.sd is not None and o.mean:
                notes.append(f"variance gap: {o.label()} scatters {100 * o.sd / abs(o.mean):.1f} % (CV) over "
                             f"{o.n} physical replicates; the model has no specimen-to-specimen variation")
                break
        for fl in self.failures:
            if fl["purpose"].startswith("verify"):
                notes.append(f"a {fl['purpose']} run at {cond_label(fl['condition'])} failed (the model cannot run the "
                             f"test at those parameters); the step was halved toward the last point that ran "
                             f"(see the verification history): {fl['error'][-160:]}")
                continue
            notes.append(f"a {fl['purpose']} run at {cond_label(fl['condition'])} failed, so its observables there "
                         f"have no model value (a model that cannot run the test at these parameters): "
                         f"{fl['error'][-160:]}")
        notes += scope_limit_notes(len(self.held_idx), len(self.cal_idx), self.params,
                                   f"the prior (sd {opt.prior_sd} in log units) decides the rest, and any effect that "
                                   f"moves only these observables is absorbed (not identifiable)")
        notes += self.scope_notes(ranked, z0)
        sep = self._verdict.get("separating_condition")
        if sep:
            notes.append(f"{' and '.join(sep['between'])} would differ at {sep['label']} by chi2 {sep['chi2']:.0f} "
                         f"({sep['observables']} observables, {sep['replicates']} replicates, the pooled noise of one "
                         f"curve): test there too and diagnose again with it among the conditions (twin data: "
                         f"barleydem synth flexible ... --condition {sep['label']})")
        cause = winner["effect"] if winner else None
        undetermined = [c["effect"] for c in ranked if not c["identifiable"]]
        base_params = self._natural(base["fit"].u)
        log_runs = self.pool.log.as_dict()
        return {
            "test": self.test, "scenario": self.sc.name, "physical": str(self.data.path),
            "calibrated_params": self.params, "calibration_condition": self.conds[self.cal[0]] or {"scenario": True},
            "calibration_conditions": [self.conds[c] or {"scenario": True} for c in self.cal],
            "conditions": [c or {"scenario": True} for c in self.conds],
            "baseline": {"params": base_params, "chi2": chi2_0, "n_cal": len(self.cal_idx),
                         "bic": gap.bic(chi2_0, len(self.params), len(self.cal_idx)),
                         "verification": base["history"], "run_dirs": base["run_dirs"],
                         "params_verified": self._natural(base["verified"]["u"]) if "verified" in base else base_params,
                         "local_mean": base.get("local_mean"), "own_slope_rows": base.get("own_slope_rows", []),
                         "open_world": base.get("open_world")},
            "observables": obs, "where": where, "where_segments": segs,
            "candidates": ranked, "cause": cause,
            "not_identifiable": undetermined,
            **winner_fields(winner, ("shrinkage_interval_note", "fitted_interval")),
            "verdict": self.verdict(cause, ranked, where),
            "verdict_kind": self._verdict["kind"], "verdict_effects": self._verdict["effects"],
            "verdict_where": self._verdict["where"], "gap_tests": self._verdict["gap_tests"],
            "separating_condition": self._verdict.get("separating_condition"),
            # the candidates' quadratic forms over every row, pairwise: within the verdict's
            # distinguish margin they cannot be told apart
            "pairwise_delta_T": {f"{a}|{b}": float(sa.T_all - sb.T_all) for a, sa in self._scores.items()
                                 for b, sb in self._scores.items() if a < b},
            "noise": {"pooled": self.noise.pooled, "dof": [float(d) for d in self.noise.dof],
                      "correlated": bool(np.any(np.abs(self.noise.corr - np.eye(len(self.rows))) > 0))},
            "thresholds": {"implausibility": gap.IMPLAUSIBILITY_CUTOFF, "r_min": gap.R_MIN,
                           "delta_bic": gap.DELTA_BIC_MIN, "lr_p": gap.P_MAX, "prior_sd_log": opt.prior_sd,
                           "jacobian_step_log": opt.step, "miss_tol_sigma": opt.miss_tol,
                           "max_corrections": opt.max_corrections, "secant_update": opt.secant,
                           "relinearise": opt.relinearise},
            "failed_runs": self.failures,
            "notes": notes, "runs": log_runs, "wall_s": round(wall, 1), "run_points": self._raw,
        }

    def scope_notes(self, ranked, z0) -> list[str]:
        """What these data can and cannot tell, in words (for data with few observables or conditions)."""
        names = sorted({r.name for r in self.rows})
        out = []
        if len(names) == 1 and len(self.conds) == 1:
            r = self.rows[0]
            out.append(f"these data can tell whether the calibrated model matches the mean {r.name} at "
                       f"{cond_label(self.conds[0])} (z = {z0[0]:.2f}) and how far the physical replicates scatter; "
                       f"they cannot tell where else the model is wrong (no other observable, no other condition) "
                       f"nor which effect is missing: recalibrating {', '.join(self.params)} matches any change of "
                       f"one number, so every candidate is absorbed")
            for c in ranked:
                ch = c.get("change_at_probe", {}).get(r.label)
                if ch is not None:
                    out.append(f"{c['effect']} at {c['probe']:g}{' ' + c['unit'] if c['unit'] else ''} would move {r.name} by {ch:+.1f}"
                               f"{' %' if r.log else ''} at the scenario's parameters; recalibration absorbs it")
        return out

    def verdict(self, cause, ranked, where) -> str:
        """The verdict in words (:func:`barleydem.diagnosis.verdict.words`), with what could not be tried."""
        from barleydem.diagnosis.verdict import words

        s = words(self._verdict, {c["effect"]: c for c in ranked})
        ni = [c["effect"] for c in ranked if not c["identifiable"]]
        if ni:
            s += f"; not identifiable from these data: {', '.join(ni)}"
        return s
