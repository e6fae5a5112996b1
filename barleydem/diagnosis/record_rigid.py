"""The ``gap.json`` record of a rigid (repose) gap diagnosis, its variance gap and verdict (a mixin of
:class:`barleydem.diagnosis.rigid.RigidDiagnosis`, split off to keep that module to the computation)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from barleydem.diagnosis import gap
from barleydem.diagnosis.record import cond_label, scope_limit_notes, winner_fields


class RigidRecordMixin:
    """Builds the record from a finished rigid diagnosis (attributes of :class:`~barleydem.diagnosis.rigid.RigidDiagnosis`)."""

    def variance_rows(self) -> list[dict[str, Any]]:
        """The model's seed scatter against the physical replicates' per row (F test)."""
        s2, dof = self.var_sim()
        out = []
        for i, r in enumerate(self.rows):
            if r.sd is None or r.n < 2 or not np.isfinite(s2[i]):
                continue
            sd_model = math.sqrt(s2[i]) * (abs(r.mean) if r.log else 1.0)  # log sd -> natural, to first order
            p = gap.variance_test(r.sd, r.n, sd_model, int(dof[i]))
            out.append({"label": r.label, "physical_sd": r.sd, "physical_n": r.n, "model_seed_sd": sd_model,
                        "model_dof": int(dof[i]), "ratio": sd_model / r.sd if r.sd else math.nan, "p": p,
                        "flagged": bool(np.isfinite(p) and p < self.opts.variance_p)})
        return out

    def record(self, sur, base, sig, comp, z0, ranked, winner, wall) -> dict[str, Any]:
        """The ``gap.json`` record (see :mod:`barleydem.diagnosis.rigid`)."""
        o = self.opts
        imp = gap.implausibility(z0)
        obs = []
        for i, r in enumerate(self.rows):
            f = base["f"][i]
            sim = (math.exp(f) if r.log else f) if np.isfinite(f) else None
            obs.append({"name": r.name, "condition": self.conds[r.cond] or {"scenario": True}, "label": r.label,
                        "segment": r.segment, "calibration": bool(r.cond in self.cal), "physical_mean": r.mean,
                        "physical_sd": r.sd, "n": r.n, "sim_mean": sim, "sim_heaps": int(base["n"][i]),
                        "sim_sd": float(math.sqrt(comp["var_sim"][i] * base["n"][i])) if np.isfinite(comp["var_sim"][i]) else None,
                        "z": float(z0[i]) if np.isfinite(z0[i]) else None, "sigma": float(sig[i]),
                        "sigma_components": {k: float(v[i]) for k, v in comp.items()},
                        "implausibility": float(imp[i]) if np.isfinite(imp[i]) else None,
                        "model_failed": not bool(np.isfinite(f)),
                        "flagged": bool((np.isfinite(imp[i]) and imp[i] > gap.IMPLAUSIBILITY_CUTOFF)
                                        or not np.isfinite(f))})
        var_rows = self.variance_rows()
        where = [o["label"] for o in obs if o["flagged"]] + [f"seed scatter of {v['label']}" for v in var_rows
                                                              if v["flagged"]]
        notes = list(self.notes)
        notes.append(f"the repose model is a random pour: every model value is the mean of the heaps of "
                     f"{len(self.seeds)} seeds ({', '.join(map(str, self.seeds))}), with the seed variance pooled "
                     f"over every point measured; {self.standing} run(s) stood as columns and are left out")
        for v in var_rows:
            notes.append(f"variance gap: {v['label']} scatters {v['physical_sd']:.3g} (sd) over {v['physical_n']} "
                         f"physical repeats and {v['model_seed_sd']:.3g} between the model's seeds (ratio "
                         f"{v['ratio']:.2g}, F test p = {v['p']:.2g})")
        for fl in self.failures:
            notes.append(f"a {fl['purpose']} run (seed {fl['seed']}) at {cond_label(fl['condition'])} failed: "
                         f"{fl['error'][-160:]}")
        notes += scope_limit_notes(len(self.held_idx), len(self.cal_idx), self.params,
                                   "recalibration matches any change of them, so every candidate is absorbed (not "
                                   "identifiable); other observables (height, spread, outside fraction) or conditions "
                                   "would tell them apart")
        cause = winner["effect"] if winner else None
        verdict = self.verdict(cause, ranked, where)
        return {
            "test": self.test, "scenario": self.sc.name, "physical": str(self.data.path),
            "calibrated_params": self.params, "seeds": self.seeds,
            "calibration_condition": self.conds[self.cal[0]] or {"scenario": True},
            "calibration_conditions": [self.conds[c] or {"scenario": True} for c in self.cal],
            "conditions": [c or {"scenario": True} for c in self.conds],
            "baseline": {"params": self._natural(base["u"]), "chi2": base["chi2"], "n_cal": len(self.cal_idx),
                         "bic": gap.bic(base["chi2"], len(self.params), len(self.cal_idx)),
                         "verification": base["history"], "run_ids": base["run_ids"], "run_dirs": {}},
            "observables": obs, "variance": var_rows, "where": where,
            "where_segments": [], "candidates": ranked, "cause": cause,
            "not_identifiable": [c["effect"] for c in ranked if not c["identifiable"]],
            **winner_fields(winner),
            "verdict": verdict,
            "thresholds": {"implausibility": gap.IMPLAUSIBILITY_CUTOFF, "r_min": gap.R_MIN,
                           "delta_bic": gap.DELTA_BIC_MIN, "lr_p": gap.P_MAX, "prior_sd_log": o.prior_sd,
                           "jacobian_step_log": o.step, "miss_sigma": o.miss_sigma, "max_corrections": o.max_corrections,
                           "fingerprint_z_min": o.fingerprint_z_min, "variance_p": o.variance_p},
            "failed_runs": self.failures, "standing_runs": self.standing,
            "notes": notes, "runs": self.pool.log.as_dict(), "wall_s": round(wall, 1),
        }

    def verdict(self, cause, ranked, where) -> str:
        if cause:
            c = next(c for c in ranked if c["effect"] == cause)
            s = ("" if c["shrinkage"] is None else
                 f"; held-out gap shrinks {100 * c['shrinkage']:.0f} %{gap.remaining_words(c)}")
            if c.get("held_out_gap") is False:
                s = "; no held-out gap to shrink (the baseline predicts the held-out conditions within noise)"
            amb = (f"; the calibration data barely tell it from {', '.join(c['ambiguous_with'])}"
                   if c.get("ambiguous_with") else "")
            return (f"cause: {cause} (fitted {c['fitted_value']:g} {c['unit']}, delta BIC {c['delta_bic']:.1f}{s}{amb})")
        parts = ["cause: none beats the baseline by more than noise"]
        unres = [c["effect"] for c in ranked if not c.get("fingerprint_resolved", True)]
        ni = [c["effect"] for c in ranked if not c["identifiable"] and c["effect"] not in unres]
        if unres:
            parts.append(f"not resolved by {len(self.seeds)} seeds: {', '.join(unres)}")
        if ni:
            parts.append(f"not identifiable from these data: {', '.join(ni)}")
        if where:
            parts.append(f"unexplained gap at {', '.join(where)}")
        return "; ".join(parts)
