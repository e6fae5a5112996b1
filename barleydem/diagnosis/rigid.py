"""The sim-to-real gap diagnosis of the rigid (repose) model: the same questions on a noisy model.

The repose heap is a random pour: each seed is another heap, and its angle scatters by degrees
between seeds (docs/measurements.md), so every model value here is a **mean over seeds** with
its standard error, and every decision carries that error.  The statistics are those of the
flexible diagnosis (:mod:`barleydem.diagnosis.gap`); what differs is how the model is measured.

1. **Observations.**  The physical data's repose rows (:data:`barleydem.diagnosis.observables.REPOSE`),
   per observable and condition (the lift speed), a mean and its variance ``sd^2 / n``.
2. **Seeds.**  Every model point is run with the same ``seeds`` (default: the scenario's
   ``calibration.replicates``): with ``packing = "shared"`` the points of a seed start from one
   packing, so a seed's fill is paid once for the whole diagnosis, and every diagnosis on the
   scenario shares the runs through the run store.  A run whose column stands (``collapsed``
   false) has no heap: it is counted and left out of the point's mean, as in the calibration.
3. **Simulation variance.**  Per row, the seed variance pooled over every point measured
   (within-point scatter about each point's mean, degrees of freedom ``sum(n_i - 1)``); a
   point's mean carries ``s^2 / n_i``.  The seed sd is also compared with the physical
   replicate sd (an F test, ``variance`` in the record): a variance gap is a gap too.
4. **Surrogate.**  An anchor at the scenario's parameters, one point per calibrated parameter at a
   log step ``opts.step`` (wide: a slope from two noisy means needs a change that stands out of
   their scatter; backward at an upper bound), one point per probe magnitude of every candidate;
   all at every condition.  The slopes' and fingerprints' noise is their means' standard error.
5. **Which.**  A candidate is identifiable when recalibration cannot absorb its fingerprint
   (``r >= R_MIN`` at the calibration condition, as for the bend) **and** the fingerprint stands
   out of the seed noise that measured it (largest ``|fingerprint| / its sd`` at the calibration
   rows at least ``opts.fingerprint_z_min``); otherwise the report says which of the two fails and
   what would resolve it (more seeds).  An identifiable candidate is recalibrated (magnitude
   fitted), verified with the same seeds, and compared with the baseline (BIC and the
   likelihood ratio on the verified means, sigma = physical and seed noise of the means).
   A run costs minutes, so a candidate whose fit on the surrogate does not improve on the
   baseline's surrogate fit by at least ``opts.predicted_gain_min`` of the BIC threshold is not
   verified (the record says so, with the predicted delta BIC).
6. **Verification.**  The fitted point is run with every seed at the calibration conditions;
   when a mean misses the surrogate by more than ``opts.miss_sigma`` of the miss's noise, the
   surrogate is re-anchored at that mean and refitted, at most ``opts.max_corrections`` times,
   and the verified point nearest the data is kept.  (The flexible diagnosis's secant updates,
   resolution runs and local-mean step are for a deterministic model's jumps; on means of a few
   seeds they would chase the noise.)  Then the same seeds at the held-out conditions.
7. **How far.**  Held-out gap beyond noise and shrinkage as for the bend, with sigma =
   physical + seed noise of the means + the calibrated parameters' uncertainty propagated, and a
   parametric bootstrap interval that resamples the physical and the simulated means.
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from barleydem.diagnosis import effects as fx
from barleydem.diagnosis import gap
from barleydem.diagnosis.options import RIGID_DEFAULTS, RigidOptions
from barleydem.diagnosis.record_rigid import RigidRecordMixin
from barleydem.diagnosis.rows import DiagnosisError, build_rows, calibration_conditions
from barleydem.diagnosis.runs import RunPool

#: calibrated parameter by default: the stem-stem sliding friction (factor x2), the study's
#: strongest effect on the angle; one target angle determines one parameter
DEFAULT_CALIBRATED = ("friction_ss",)


class Point:
    """One model point measured with several seeds: per row its runs' values, mean and count."""

    def __init__(self, runs: np.ndarray, standing: int, run_ids: list[str]) -> None:
        self.runs = runs  # (seeds, rows), NaN off this point's condition(s)
        self.standing = standing
        self.run_ids = run_ids
        ok = np.isfinite(runs)
        self.n = ok.sum(axis=0)
        with np.errstate(invalid="ignore"):
            self.mean = np.where(self.n > 0, np.nansum(np.where(ok, runs, 0.0), axis=0) / np.maximum(self.n, 1),
                                 np.nan)


class RigidDiagnosis(RigidRecordMixin):
    """One rigid (repose) diagnosis (see the module docstring); :meth:`run` returns the ``gap.json`` record."""

    def __init__(self, sc, data, pool: RunPool, candidates: Sequence[str] | None = None,
                 calibrated: Sequence[str] | None = None, calibrate_at: Sequence[Mapping[str, float]] | None = None,
                 seeds: Sequence[int] | None = None, n_boot: int = 300,
                 opts: RigidOptions = RIGID_DEFAULTS) -> None:
        self.opts = opts
        self.sc = sc
        self.test = sc.test
        if self.test != "repose":
            raise DiagnosisError(f"{sc.source}: the rigid diagnosis is for the repose test, not {self.test}")
        self.data = data
        self.pool = pool
        self.notes: list[str] = []
        self.effects = fx.candidates(self.test, candidates)
        by_factor = {f.id: f.param for f in sc.factors}
        # an empty list calibrates nothing: a sim-to-sim comparison at another model's own parameters
        self.params = [by_factor.get(p, p) for p in (DEFAULT_CALIBRATED if calibrated is None else calibrated)]
        for p in self.params:
            if not hasattr(sc.params, p) or not isinstance(getattr(sc.params, p), (int, float)):
                raise DiagnosisError(f"--calibrate: {p!r} is not a numeric parameter of the repose test")
            if float(getattr(sc.params, p)) <= 0:
                raise DiagnosisError(f"--calibrate: {p} = {getattr(sc.params, p)!r} in {sc.source}; a calibrated "
                                     f"parameter must be positive (it is varied in log space)")
        self.seeds = [int(s) for s in (seeds or range(1, int(sc.calibration.replicates) + 1))]
        if len(self.seeds) < 2:
            raise DiagnosisError("--seeds: the repose model is random; at least 2 seeds per point are needed "
                                 "to measure its scatter")
        self.rows, self.conds = build_rows(sc, data, self.test, self.notes)
        for p in self.params:
            if any(p in c for c in self.conds):
                raise DiagnosisError(f"--calibrate: {p} is set by the conditions of {data.path}, so it cannot be "
                                     f"calibrated; calibrate another parameter, or none (--calibrate none)")
        for e in self.effects:
            same = [m for m in e.probe if e.param_value(m) == getattr(sc.params, e.param)]
            if same:
                raise DiagnosisError(f"--candidates: {e.name}'s probe {same[0]:g} {e.unit} is the value {sc.source} "
                                     f"already has ({e.param} = {getattr(sc.params, e.param)!r}): it has no "
                                     f"fingerprint to measure here")
        self.cal = self._calibration_conditions(calibrate_at)
        self.n_boot = n_boot
        self.u0 = np.array([math.log(float(getattr(sc.params, p))) for p in self.params])
        from barleydem.campaign.campaign import param_limits

        lims = [param_limits(sc, p) for p in self.params]
        self.bounds = (np.array([math.log(a) if a > 0 else -np.inf for a, _ in lims]),
                       np.array([math.log(b) if math.isfinite(b) else np.inf for _, b in lims]))
        self.points: list[Point] = []
        self.failures: list[dict] = []
        self.standing = 0

    def planned_runs(self) -> dict[str, int]:
        """Runs the diagnosis makes at most: the surrogate, and a verification (calibration and held-out
        conditions) of the baseline and of every candidate (fewer when a candidate is not resolved,
        not identifiable or not promising; packings and verification corrections not counted)."""
        per_point = len(self.conds) * len(self.seeds)
        points = 1 + len(self.params) + sum(len(e.probe) for e in self.effects)
        return {"surrogate": points * per_point, "verification": (1 + len(self.effects)) * per_point,
                "total": (points + 1 + len(self.effects)) * per_point}

    def _calibration_conditions(self, at) -> list[int]:
        return calibration_conditions(self.test, self.sc, self.conds, self.rows, at)

    def scenario_at(self, u, cond: int, effect: fx.Effect | None = None, m: float | None = None):
        ov: dict[str, Any] = {p: float(math.exp(v)) for p, v in zip(self.params, u)}
        ov.update(self.conds[cond])
        sc = self.sc.with_params(ov, source="diagnosis")
        return effect.apply(sc, m, source="diagnosis") if effect is not None else sc

    # ------------------------------------------------------------------ runs
    def measure(self, points: Sequence[tuple], label: str) -> list[Point]:
        """Every ``(u, conds, effect, m)`` point with every seed at each of its conditions."""
        items, at = [], {}
        for k, (u, conds, e, m) in enumerate(points):
            for c in conds:
                sc = self.scenario_at(u, c, e, m)
                at[(k, c)] = len(items)
                items += [(sc, label, s) for s in self.seeds]
        res = self.pool.run(items, label, allow_fail=True)
        S = len(self.seeds)
        out = []
        for k, (u, conds, e, m) in enumerate(points):
            runs = np.full((S, len(self.rows)), np.nan)
            standing, ids = 0, []
            for c in conds:
                for q in range(S):
                    r = res[at[(k, c)] + q]
                    if "failed" in r:
                        self.failures.append({"purpose": label, "condition": self.conds[c],
                                              "effect": e.name if e else None, "m": m, "seed": self.seeds[q],
                                              "error": r["failed"]})
                        continue
                    ids.append(r["run_id"])
                    obs = r["observables"]
                    if not obs.get("collapsed", 1.0):
                        standing += 1
                        continue
                    for i, row in enumerate(self.rows):
                        if row.cond == c:
                            v = obs.get(row.name, math.nan)
                            runs[q, i] = (math.log(v) if v > 0 else math.nan) if row.log else v
            p = Point(runs, standing, ids)
            self.standing += standing
            self.points.append(p)
            out.append(p)
        return out

    def var_sim(self) -> tuple[np.ndarray, np.ndarray]:
        """Pooled seed variance per row over every point so far, and its degrees of freedom."""
        return gap.pooled_variance([p.runs for p in self.points])

    def fit_sigma(self) -> np.ndarray:
        """Noise of the calibration rows in a fit: physical mean's plus a mean over ``--seeds`` heaps."""
        ci = self.cal_idx
        s2, _ = self.var_sim()
        return np.sqrt(self.var_obs[ci] + s2[ci] / len(self.seeds))

    # ------------------------------------------------------------------ surrogate
    def build_surrogate(self):
        all_c = list(range(len(self.conds)))
        pts: list[tuple] = [(self.u0, all_c, None, None)]
        steps = []
        for j in range(len(self.params)):
            u = self.u0.copy()
            step = self.opts.step
            h = step if u[j] + step <= self.bounds[1][j] else -step
            u[j] += h
            steps.append(h)
            pts.append((u, all_c, None, None))
        for e in self.effects:
            for m in e.probe:
                pts.append((self.u0, all_c, e, m))
        got = self.measure(pts, "surrogate (anchor, slopes, fingerprints)")
        anchor = got[0]
        bad = [self.rows[i].label for i in range(len(self.rows)) if anchor.n[i] < 2]
        if bad:
            raise DiagnosisError("fewer than 2 heaps at the scenario's parameters for " + ", ".join(bad)
                                 + f" ({anchor.standing} of the anchor's runs stood as columns, "
                                   f"{len(self.failures)} failed): the model gives no mean to compare")
        y0 = anchor.mean
        J = np.zeros((len(self.rows), len(self.params)))
        for j, h in enumerate(steps):
            J[:, j] = (got[1 + j].mean - y0) / h
        J = np.where(np.isfinite(J), J, 0.0)
        effects, probe_pts = {}, {}
        k = 1 + len(self.params)
        for e in self.effects:
            dys = [got[k + q].mean - y0 for q in range(len(e.probe))]
            effects[e.name] = gap.EffectModel.from_probes(e.baseline(self.sc), e.probe,
                                                          [np.where(np.isfinite(d), d, 0.0) for d in dys],
                                                          e.kind == "binary", even=e.even)
            probe_pts[e.name] = [got[k + q] for q in range(len(e.probe))]
            k += len(e.probe)
        self._anchor, self._probe_pts = anchor, probe_pts
        return gap.Surrogate(y0, self.u0.copy(), J, effects)

    # ------------------------------------------------------------------ one model
    def calibrate(self, sur, effect: fx.Effect | None, label: str) -> dict[str, Any]:
        ci = self.cal_idx
        name = effect.name if effect else None
        S = len(self.seeds)
        s_fit = self.fit_sigma()
        m_bounds = (effect.lo, effect.hi) if effect else None
        sc = sur.rows(ci)
        history, tried = [], []
        f = gap.fit(sc, self.y[ci], s_fit, effect=name, m_bounds=m_bounds, prior_sd=self.opts.prior_sd, u_bounds=self.bounds)
        u, m = f.u, (f.m if effect is not None else None)
        for attempt in range(self.opts.max_corrections + 1):
            pred = sc.predict(u, name, m) if effect else sc.predict(u)
            pt = self.measure([(u, self.cal, effect, m)], f"verify {label}")[0]
            real = pt.mean[ci]
            s2, _ = self.var_sim()
            sd_miss = np.sqrt(2.0 * s2[ci] / max(S, 1))
            miss = real - pred
            ok = np.isfinite(real)
            chi2 = float(np.sum(((self.y[ci] - real)[ok] / s_fit[ok]) ** 2)) if ok.any() else math.inf
            tried.append((u, m, pt, chi2))
            worst = float(np.nanmax(np.abs(miss / sd_miss))) if ok.any() else math.inf
            history.append({"u": [float(x) for x in u], "m": m, "max_miss_sd": worst, "heaps": int(pt.n[ci].min()),
                            "standing": pt.standing})
            if worst <= self.opts.miss_sigma or attempt == self.opts.max_corrections or not ok.all():
                break
            sc = sc.reanchored(u, real, name, m)
            f = gap.fit(sc, self.y[ci], s_fit, effect=name, m_bounds=m_bounds, prior_sd=self.opts.prior_sd,
                        u_bounds=self.bounds, m_start=m)
            u, m = f.u, (f.m if effect is not None else None)
        k = int(np.argmin([t[3] for t in tried]))
        u, m, pt, chi2 = tried[k]
        if k != len(tried) - 1:
            history.append({"chosen": k, "why": "the verified mean nearest the calibration data"})
        others = [c for c in range(len(self.conds)) if c not in self.cal]
        held = self.measure([(u, others, effect, m)], f"held-out {label}")[0] if others else None
        f_all = pt.mean.copy()
        n_all = pt.n.copy()
        if held is not None:
            hi = self.held_idx
            f_all[hi] = held.mean[hi]
            n_all[hi] = held.n[hi]
        return {"u": np.asarray(u), "m": m, "f": f_all, "n": n_all, "chi2": chi2, "history": history,
                "sur_cal": sc, "run_ids": pt.run_ids + (held.run_ids if held is not None else [])}

    def sigmas(self, res, sur) -> dict[str, np.ndarray]:
        """sigma^2 components per row: physical mean, the model mean's seed noise, parameters."""
        ci = self.cal_idx
        s2, _ = self.var_sim()
        var_sim = np.where(res["n"] > 0, s2 / np.maximum(res["n"], 1), np.nan)
        cov = gap.param_cov(sur.J[ci], self.fit_sigma(), self.opts.prior_sd)
        var_par = np.einsum("ij,jk,ik->i", sur.J, cov, sur.J)
        var_par[ci] = 0.0
        return {"var_obs": self.var_obs, "var_sim": var_sim, "var_param": var_par}

    @staticmethod
    def _sigma(comp) -> np.ndarray:
        return np.sqrt(comp["var_obs"] + comp["var_sim"] + comp["var_param"])

    # ------------------------------------------------------------------ the diagnosis
    def run(self) -> dict[str, Any]:
        t0 = time.monotonic()
        self.y = np.array([r.y for r in self.rows])
        self.var_obs = np.array([r.var_obs for r in self.rows])
        self.cal_idx = np.array([i for i, r in enumerate(self.rows) if r.cond in self.cal])
        self.held_idx = np.array([i for i, r in enumerate(self.rows) if r.cond not in self.cal], dtype=int)
        sur = self.build_surrogate()
        base = self.calibrate(sur, None, "baseline")
        comp0 = self.sigmas(base, sur)
        sig0 = self._sigma(comp0)
        z0 = gap.standardised(self.y, base["f"], sig0)
        k0, n_cal = len(self.params), len(self.cal_idx)
        base_fit = gap.Fit(base["u"], None, base["chi2"], z0[self.cal_idx], k0, n_cal)
        cands = [self.candidate(e, sur, base, base_fit, sig0, z0) for e in self.effects]
        ranked = sorted(cands, key=lambda c: -(c["score"] if c["score"] is not None else -np.inf))
        for i, c in enumerate(ranked, 1):
            c["rank"] = i
        winner = next((c for c in ranked if c["identifiable"] and c["beats_baseline"]), None)
        if winner:
            winner["ambiguous_with"] = [c["effect"] for c in ranked if c is not winner and c["beats_baseline"]
                                        and winner["score"] - c["score"] < gap.DELTA_BIC_MIN]
        return self.record(sur, base, sig0, comp0, z0, ranked, winner, time.monotonic() - t0)

    def candidate(self, e: fx.Effect, sur, base, base_fit, sig0, z0) -> dict[str, Any]:
        ci, hi = self.cal_idx, self.held_idx
        em = sur.effects[e.name]
        probe = e.probe[-1] if e.kind == "binary" else max(e.probe, key=lambda m: abs(m - em.m0))
        fp = em.fingerprint(probe)
        s2, _ = self.var_sim()
        anchor, probes = self._anchor, self._probe_pts[e.name]
        pp = probes[list(e.probe).index(probe)]
        fp_sd = np.sqrt(s2 / np.maximum(anchor.n, 1) + s2 / np.maximum(pp.n, 1))
        with np.errstate(invalid="ignore", divide="ignore"):
            fz = np.where(fp_sd > 0, fp / fp_sd, np.nan)
        heaps = pp.n[ci] > 0  # a probe point whose runs all stood has no heap to compare there
        resolved = bool(heaps.any() and np.nanmax(np.abs(fz[ci][heaps])) >= self.opts.fingerprint_z_min)
        r = gap.identifiability_ratio(sur.J[ci], fp[ci], sig0[ci])
        out: dict[str, Any] = {
            "effect": e.name, "kind": e.kind, "param": e.param, "unit": e.unit, "baseline_value": em.m0,
            "probe": probe, "r": r, "fingerprint_resolved": resolved, "probe_standing": pp.standing,
            "probe_runs": int(len(self.seeds) * len(self.conds)),
            "fingerprint_z_noise": {self.rows[i].label: float(fz[i]) for i in range(len(self.rows))},
            "fingerprint_z": {self.rows[i].label: float(fp[i] / sig0[i]) for i in range(len(self.rows))},
            "change_at_probe": {row.label: float(100.0 * math.expm1(fp[i]) if row.log else fp[i])
                                for i, row in enumerate(self.rows)},
            "moves": [self.rows[i].label for i in np.flatnonzero(np.abs(fz) >= self.opts.fingerprint_z_min)],
            "identifiable": bool(np.isfinite(r) and r >= gap.R_MIN and resolved),
            "score": None, "delta_bic": None, "lr_p": None, "fitted_value": None, "gap_before": None,
            "gap_after": None, "shrinkage": None, "shrinkage_interval": None, "beats_baseline": False}
        if not resolved and not heaps.any():
            out["note"] = (f"not resolved: at the probe {probe:g} {e.unit} {pp.standing} of {out['probe_runs']} runs "
                           f"stood as columns and none at the calibration condition formed a heap, so its fingerprint "
                           f"on the heap cannot be measured (the effect holds this model's column up: a smaller "
                           f"magnitude, or a scenario whose heaps collapse with it)")
            return out
        if not resolved:
            out["note"] = (f"not resolved by {len(self.seeds)} seeds: {e.name} at {probe:g} {e.unit} moves no "
                           f"calibration observable by {self.opts.fingerprint_z_min:g} sds of the seed noise of the means "
                           f"(largest {np.nanmax(np.abs(fz[ci][heaps])):.1f}"
                           + (f"; {pp.standing} of {out['probe_runs']} probe runs stood" if pp.standing else "")
                           + "); more seeds (--seeds) or a larger probe")
            return out
        if not out["identifiable"]:
            out["note"] = (f"not identifiable from these data: recalibrating {', '.join(self.params)} absorbs "
                           f"{100 * (1 - (r if np.isfinite(r) else 0)):.0f} % of its fingerprint (r = {r:.3g} < "
                           f"{gap.R_MIN})")
            return out
        k = len(self.params) + (0 if e.kind == "binary" else 1)
        pred = self._predicted_delta_bic(sur, e, k)
        out["predicted_delta_bic"] = pred
        if pred > -self.opts.predicted_gain_min * gap.DELTA_BIC_MIN:
            out["note"] = (f"not verified: its fit on the surrogate predicts delta BIC {pred:+.1f} against the "
                           f"baseline's (verification needs {-self.opts.predicted_gain_min * gap.DELTA_BIC_MIN:+.1f} or less), "
                           f"so the calibration data give it no support worth {2 * len(self.seeds) * len(self.conds)} "
                           f"runs")
            return out
        res = self.calibrate(sur, e, e.name)
        cf = gap.Fit(res["u"], res["m"], res["chi2"], np.full(len(ci), np.nan), k, len(ci))
        cmp = gap.compare(base_fit, cf)
        comp = self.sigmas(res, sur)
        sig = self._sigma(comp)
        z = gap.standardised(self.y, res["f"], sig)
        out.update({"delta_bic": cmp["delta_bic"], "delta_chi2": cmp["delta_chi2"], "lr_p": cmp["lr_p"],
                    "score": -cmp["delta_bic"], "fitted_value": res["m"], "beats_baseline": gap.beats_baseline(cmp),
                    "chi2": res["chi2"], "params_fitted": self._natural(res["u"]), "verification": res["history"],
                    "sim": res["f"].tolist(), "z": z.tolist(), "run_ids": res["run_ids"]})
        if len(hi):
            both = hi[np.isfinite(z0[hi]) & np.isfinite(z[hi])]
            gb, ga = gap.gap(z0[both]), gap.gap(z[both])
            t = gap.held_gap_test(z0[both])
            out.update({"gap_before": gb, "gap_after": ga, "shrinkage": gap.shrinkage(gb, ga),
                        "rms_z_before": gap.rms(z0[both]), "rms_z_after": gap.rms(z[both]),
                        "held_out_rows_compared": len(both), "gap_before_chi2": t["chi2"], "gap_before_p": t["p"],
                        "held_out_gap": bool(t["p"] <= gap.HELD_GAP_P)})
            out.update(gap.remaining_gap(z[both], [self.rows[i].label for i in both]))
            if not out["held_out_gap"]:
                out["shrinkage_note"] = (f"no held-out gap to shrink: the baseline already predicts the {t['n']} "
                                         f"held-out observations within their uncertainty (p = {t['p']:.2f})")
            if self.n_boot > 0 and len(both):
                out["shrinkage_interval"] = self._interval(sur, base, res, e, sig0, sig, both)
        return out

    def _predicted_delta_bic(self, sur, e: fx.Effect, k: int) -> float:
        """BIC of the candidate's surrogate fit minus the baseline's, on the calibration rows."""
        ci = self.cal_idx
        s_fit = self.fit_sigma()
        sc = sur.rows(ci)
        f0 = gap.fit(sc, self.y[ci], s_fit, prior_sd=self.opts.prior_sd, u_bounds=self.bounds)
        f1 = gap.fit(sc, self.y[ci], s_fit, effect=e.name, m_bounds=(e.lo, e.hi), prior_sd=self.opts.prior_sd,
                     u_bounds=self.bounds)
        return float(gap.bic(f1.chi2, k, len(ci)) - gap.bic(f0.chi2, len(self.params), len(ci)))

    def _interval(self, sur, base, res, e, sig0, sig, both):
        """Bootstrap of the shrinkage: physical and simulated means resampled, both models refitted."""
        ci = self.cal_idx
        s2, _ = self.var_sim()
        s_cal = self.fit_sigma()
        s_held = np.sqrt(self.var_obs[both] + np.where(np.isfinite(base["n"][both]), s2[both], 0.0)
                         / np.maximum(base["n"][both], 1))
        cal = sur.rows(ci)
        held_b = sur.rows(both).reanchored(base["u"], base["f"][both])
        held_e = sur.rows(both).reanchored(res["u"], res["f"][both], e.name, res["m"] if e.kind != "binary" else 1.0)
        lo, hi = gap.bootstrap_shrinkage(cal.reanchored(base["u"], base["f"][ci]), held_b, self.y[ci], s_cal,
                                         self.y[both], s_held, e.name, (e.lo, e.hi), n_boot=self.n_boot,
                                         prior_sd=self.opts.prior_sd, u_bounds=self.bounds, scale_held=sig0[both],
                                         sur_cal_effect=res["sur_cal"], scale_held_after=sig[both],
                                         sur_held_effect=held_e)
        return [lo, hi] if np.isfinite(lo) else None

    def _natural(self, u) -> dict[str, float]:
        return {p: float(math.exp(v)) for p, v in zip(self.params, u)}
