"""One candidate effect of the flexible diagnosis: identifiability, recalibration with its
magnitude, the model comparison against the baseline, and the held-out gap's shrinkage with its
bootstrap interval (a mixin of :class:`barleydem.diagnosis.flexible.Diagnosis`; the switches it reads,
e.g. ``OWN_RESOLUTION``, are :mod:`barleydem.diagnosis.flexible`'s, documented there)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from barleydem.diagnosis import effects as fx
from barleydem.diagnosis import gap
from barleydem.diagnosis import noise


class CandidateMixin:
    """Judges one candidate (attributes of :class:`~barleydem.diagnosis.flexible.Diagnosis`)."""

    def compare_f(self, base_fit: gap.Fit, cf: gap.Fit) -> dict[str, float]:
        """The model comparison with the likelihood ratio referred to F on the noise's degrees of freedom."""
        cmp = gap.compare(base_fit, cf)
        if cmp["dk"] >= 1:
            cmp["lr_p"] = noise.lr_p(cmp["delta_chi2"], cmp["dk"], self.noise.nu(self.cal_idx), self.noise.block)
        return cmp

    def candidate(self, e: fx.Effect, sur, base, base_fit, sig0, z0, base_screen=None) -> dict[str, Any]:
        """One candidate judged against the baseline (``base_fit``: scored on its score run; ``base_screen``:
        on its verified run, for the screen that decides whether the candidate is worth its own
        resolution runs and a score run)."""

        ci, hi = self.cal_idx, self.held_idx
        em = sur.effects[e.name]
        probe = e.probe[-1] if e.kind == "binary" else max(e.probe, key=lambda m: abs(m - em.m0))
        s_cal = em.fingerprint(probe)[ci]
        r = gap.identifiability_ratio(sur.J[ci], s_cal, sig0[ci])
        r_all = gap.identifiability_ratio(sur.J, em.fingerprint(probe), sig0)
        fp = em.fingerprint(probe)
        moved = [self.rows[i].label for i in np.flatnonzero(np.abs(fp / sig0) > 1.0)]
        # the change in the observable's own terms: percent for log-compared ones
        change = {r.label: (100.0 * math.expm1(fp[i]) if r.log else float(fp[i])) for i, r in enumerate(self.rows)}
        out: dict[str, Any] = {"effect": e.name, "kind": e.kind, "param": e.param, "unit": e.unit,
                               "baseline_value": em.m0, "probe": probe,
                               "r": r, "r_all_conditions": r_all, "identifiable": bool(np.isfinite(r) and r >= gap.R_MIN),
                               "fingerprint_z": {self.rows[i].label: float(em.fingerprint(probe)[i] / sig0[i])
                                                 for i in range(len(self.rows))},
                               "moves": moved, "change_at_probe": change, "score": None, "delta_bic": None, "lr_p": None, "fitted_value": None,
                               "gap_before": None, "gap_after": None, "shrinkage": None,
                               "shrinkage_interval": None, "beats_baseline": False}
        if not out["identifiable"]:
            out["note"] = (f"not identifiable from these data: recalibrating {', '.join(self.params)} absorbs "
                           f"{100 * (1 - (r if np.isfinite(r) else 0)):.0f} % of its fingerprint at the calibration "
                           f"condition (r = {r:.3g} < {gap.R_MIN})")
            return out
        res = self.calibrate(sur, e, e.name, start=base)
        k = len(self.params) + (0 if e.kind == "binary" else 1)

        def compared(chi2_, against):
            cf = gap.Fit(res["fit"].u, res["m"], chi2_, np.full(len(ci), np.nan), k, len(ci))
            return self.compare_f(against, cf)

        # the screen, on the verified run (the one nearest the data: optimistic for the candidate,
        # so a candidate that fails it fails on a run scored honestly too)
        # (or: the baseline has a gap, and the candidate may explain it out of sample)
        screen = gap.beats_baseline(compared(self._chi2(res["f"]), base_screen or base_fit)) or self._base_gap
        if self.opts.own_resolution and screen:
            # a candidate that beats the baseline is judged, like the baseline, with its own resolution
            # at its own calibrated point (its gap is the one reported); the candidates that do not
            # keep the anchor's (not worth RESOLUTION_RUNS runs per condition each)
            self.own_resolution(res, sur, e, e.name)
            out["resolution_sd_own"] = {self.rows[i].label: float(math.sqrt(v)) for i, v in enumerate(res["var_res"])}
            if "verified" in res:
                out["params_verified"] = self._natural(res["verified"]["u"])
                out["fitted_value_verified"] = res["verified"]["m"]
                out["local_mean"] = res["local_mean"]
            out["own_slope_rows"] = res.get("own_slope_rows", [])
        f_cal = self.score_run(res, e, e.name) if screen else np.asarray(res["f"], float)
        chi2 = self._chi2(f_cal)
        cmp = compared(chi2, base_fit)
        beats = screen and gap.beats_baseline(cmp)
        comp = self.sigmas(res, sur, e)
        sig = gap.total_sigma(comp["var_obs"], comp["var_sim"], comp["var_surrogate"] + comp["var_param"])
        z = gap.standardised(self.y, res["f"], sig)
        out.update({"delta_bic": cmp["delta_bic"], "delta_chi2": cmp["delta_chi2"], "lr_p": cmp["lr_p"],
                    "score": -cmp["delta_bic"], "fitted_value": res["m"], "beats_baseline": beats,
                    "chi2": chi2, "params_fitted": self._natural(res["fit"].u), "verification": res["history"],
                    "run_dirs": res["run_dirs"],
                    "sim": res["f"].tolist(), "z": z.tolist()})
        if len(hi):
            # each model judged with its own full uncertainty (sigma of the baseline for z0, the
            # candidate's for za); the baseline's sigma for both is kept beside it (*_same_sigma)
            za0 = gap.standardised(self.y, res["f"], sig0)
            za = z if self.opts.own_resolution else za0
            # rows where either model's run failed are left out of both gaps (like with like)
            both = hi[np.isfinite(z0[hi]) & np.isfinite(za[hi])]
            gb, ga, ga0 = gap.gap(z0[both]), gap.gap(za[both]), gap.gap(za0[both])
            t = gap.held_gap_test(z0[both])
            out.update({"gap_before": gb, "gap_after": ga, "shrinkage": gap.shrinkage(gb, ga),
                        "gap_after_same_sigma": ga0, "shrinkage_same_sigma": gap.shrinkage(gb, ga0),
                        "rms_z_before": gap.rms(z0[both]), "rms_z_after": gap.rms(za[both]),
                        "held_out_rows_compared": len(both), "gap_before_chi2": t["chi2"],
                        "gap_before_p": t["p"], "held_out_gap": bool(t["p"] <= gap.HELD_GAP_P)})
            out.update(gap.remaining_gap(za[both], [self.rows[i].label for i in both]))
            if not out["held_out_gap"]:
                out["shrinkage_note"] = (
                    f"no held-out gap to shrink: the baseline already predicts the {t['n']} held-out "
                    f"observations within their uncertainty (chi2 {t['chi2']:.1f} on {t['n']}, p = {t['p']:.2f} > "
                    f"{gap.HELD_GAP_P:g}), so the shrinkage there measures noise, not {e.name}")
            # a calibration held back by failed runs gets no interval: refitting its surrogate to
            # resampled data would move it where the model does not run, and the interval would not
            # hold the shrinkage measured on the real runs (the solid twin: 0.27 with [-4.25, -0.04])
            held_back = [who for who, r in (("baseline", base), (e.name, res))
                         if any(h.get("failed") for h in r["history"])]
            if held_back:
                out["shrinkage_interval_note"] = (
                    f"no interval: a verification run of the {held_back[0]} failed at a calibration "
                    f"condition, and the bootstrap's linear surrogates cannot know where the model stops running")
            elif self._base_gap and out["shrinkage"] is not None and out["shrinkage"] > 0:
                # the interval is the verdict's out-of-sample test: worth its refits only where the
                # baseline has a gap and the candidate shrinks it at all
                out["shrinkage_interval"] = self._interval(sur, base, res, e, sig0, sig if self.opts.own_resolution else None)
        score, rec = self.score_model(e.name, res["f"], f_cal, comp, k, chi2)
        m_se = comp.get("m_se")
        iv = self.magnitude_interval(res["m"], m_se) if e.kind != "binary" else None
        score.beats, score.lr_p, score.delta_bic = beats, cmp["lr_p"], cmp["delta_bic"]
        score.m, score.m_interval, score.unit = res["m"], (tuple(iv) if iv else None), e.unit
        score.m_off = None if e.kind == "binary" else em.m0
        score.m_bounds = None if e.kind == "binary" else self._m_bounds(e)
        score.shrinkage = out.get("shrinkage")
        score.shrinkage_interval = tuple(out["shrinkage_interval"]) if out.get("shrinkage_interval") else None
        out.update({"open_world": rec, "fitted_se": m_se, "fitted_interval": iv, "scored_on": (
            "a run at the local-mean point, decided before it ran" if "verified" in res else "the verified run")})
        self._scores[e.name] = score
        self._fitted[e.name] = (res, e)
        return out

    def _interval(self, sur, base, res, e, sig0, sig_c=None):
        """Bootstrap interval of the shrinkage; the surrogates are re-anchored at the real runs, each model
        with its own slopes."""

        ci, hi = self.cal_idx, self.held_idx
        hi = hi[np.isfinite(base["f"][hi]) & np.isfinite(res["f"][hi])]
        if not len(hi):
            return None
        m = res["m"] if res["m"] is not None else 1.0
        # each model's own calibration surrogate: re-anchored at its last real run, with its secant-updated slopes
        cal, cal_e = base.get("sur_cal_mean", base["sur_cal"]), res.get("sur_cal_mean", res["sur_cal"])
        # each model's slopes at the held-out rows: its own where its runs measured them (as in
        # its parameter covariance), else the anchor's
        def held_rows(model):
            J = model.get("J_own", sur.J) if self.opts.own_slopes else sur.J
            return gap.Surrogate(sur.y0, sur.u0, np.asarray(J, float), sur.effects).rows(hi)

        sb = held_rows(base).reanchored(base["fit"].u, base["f"][hi])
        se = held_rows(res)
        sa = se.reanchored(res["fit"].u, res["f"][hi], e.name, m)
        sbe = se.reanchored(base["fit"].u, base["f"][hi])
        held_e = gap.Surrogate(sbe.y0, sbe.u0, sbe.J, {e.name: self._effect_through(sbe, sa, e, m)})
        lo, up = gap.bootstrap_shrinkage(cal, sb, self.y[ci], self.fit_cov(ci), self.y[hi], self.fit_cov(hi), e.name,
                                         self._m_bounds(e), n_boot=self.n_boot, prior_sd=self.opts.prior_sd,
                                         u_bounds=self.bounds, rng=np.random.default_rng(20261215),
                                         scale_held=sig0[hi], sur_cal_effect=cal_e,
                                         scale_held_after=None if sig_c is None else sig_c[hi],
                                         sur_held_effect=held_e)
        return [lo, up]

    @staticmethod
    def _effect_through(sb: gap.Surrogate, sa: gap.Surrogate, e: fx.Effect, m: float) -> gap.EffectModel:
        """The effect model shifted so that baseline-anchored surrogate + effect passes the candidate's real run."""
        em = sa.effects[e.name]
        shift = (sa.y0 - sb.y0)
        # sa.y0 = y_real_e - J(u_e - u0) - delta(m): adding shift at m keeps the same slopes
        return gap.EffectModel(em.a + (shift / (m - em.m0) if m != em.m0 else 0.0), em.b, em.m0, em.binary)
