"""The sim-to-real gap diagnosis of the flexible (bend) model: where, which, how far.

Design (cost is the constraint: a run costs 15-60 s of engine CPU)

1. **Observations.**  The physical data (:mod:`barleydem.diagnosis.physical`) give, per observable
   and condition, a mean and its variance ``sd^2 / n``; a single value without a sd takes
   the pooled CV of the other observations (stated in ``notes``).  Compared in the
   observables' transformed space (:mod:`barleydem.diagnosis.observables`: log for scale-like ones).
2. **Surrogate, shared.**  One anchor run per condition at the scenario's parameters, one
   run per calibrated parameter per condition (forward step ``opts.step`` in log space)
   for the Jacobian, and one run per probe magnitude of every candidate per condition for
   its fingerprint (:class:`barleydem.diagnosis.gap.EffectModel`), and ``opts.resolution_runs`` runs per
   condition a 2 % step from the anchor for the model's resolution.  These depend on the scenario
   and the conditions only, not on the data, so every diagnosis on the same scenario
   shares them through the run store (:mod:`barleydem.diagnosis.runs`).
3. **Calibration and verification.**  The baseline is fitted to the observations at the
   calibration condition on the surrogate (:func:`barleydem.diagnosis.gap.fit`, with a Gaussian prior
   of sd ``opts.prior_sd`` in log units toward the scenario's values, which decides only what
   the data leave undetermined); a real run at the fitted point checks it, and while the
   surrogate misses a calibration observable by more than ``opts.miss_tol`` sigma the
   surrogate's slopes (parameters and the effect's magnitude) get Broyden's secant update
   from the previous real run, the surrogate is re-anchored at the real run and refitted (at
   most ``opts.max_corrections`` times; re-anchoring alone, with the probes' slopes, stalls
   where the fingerprint at the fitted point differs from that at the anchor).  A failed
   verification run is data: the step is halved toward the last point that ran.  When the
   corrections run out, the result is the verified run nearest the calibration data
   (:func:`best_verified`: a step can overshoot on a rough response).  Then real
   runs at the fitted point at every other
   condition.  The model comparison (chi2, BIC) is on the verified real runs; a judged model's
   z, gap and shrinkage are on the local mean of its verified run and its own resolution runs,
   with its point moved by the least-squares step that mean asks for (:meth:`Diagnosis.local_mean_step`).
4. **Where.**  ``z`` and the implausibility of every observation; ``sigma^2`` =
   physical variance of the mean + simulation variance (for the deterministic model its
   resolution: ``opts.resolution_runs`` runs per condition at the anchor with the calibrated
   parameters moved by 2 %, whose jumps beyond the Jacobian's prediction are
   :func:`resolution_variance`; the fits and the model comparison weigh by physical noise and
   this resolution together, while each judged model, the baseline and a candidate that beats
   it, has its z from its own resolution, measured the same way at its own calibrated point:
   :meth:`Diagnosis.own_resolution`) +
   surrogate variance (the last verification's miss at the calibration condition) +
   the calibrated parameters' uncertainty propagated to the held-out conditions
   (``J_h Cov(u) J_h^T`` with ``Cov(u)`` from the least squares, the magnitude included).
5. **Which.**  Per candidate: identifiability ratio ``r`` at the calibration condition;
   if identifiable, recalibration with the magnitude as an extra parameter (binary
   effects: switched on, parameters refitted), real verification as in 3, and the model
   comparison (BIC, likelihood ratio) on the calibration observations, with the real runs'
   chi-square under the physical noise alone (a candidate whose verification did not
   converge is penalised, never helped, by its surrogate's miss).
6. **How far.**  Held-out gap (:func:`barleydem.diagnosis.gap.gap`, beyond noise, over the other
   conditions) before / after, each model with its own sigma, shrinkage and a bootstrap interval
   (:func:`barleydem.diagnosis.gap.bootstrap_shrinkage`), read only where the baseline's held-out gap is
   real (:func:`barleydem.diagnosis.gap.held_gap_test`); the shrinkage with the baseline's sigma for both
   is kept beside it.
7. **The verdict.**  Open-world (:mod:`barleydem.diagnosis.verdict`, docs/diagnosis.md): "effect
   E", "E or F" (with the condition that would separate them), "none of the candidates" or "no
   gap", on the noise the replicates estimate (:mod:`barleydem.diagnosis.noise`) and a discrepancy
   term over the conditions (:mod:`barleydem.diagnosis.discrepancy`).

The calibration uses only the calibration condition(s) (default: the scenario's own;
``--calibrate-at`` names one or more); the other conditions are held out, so the shrinkage
is an out-of-sample test of the chosen effect.  Identification draws only on the
calibration conditions: an effect whose fingerprint there is a combination of the
parameters' is not identifiable even if the held-out conditions would tell it apart
(calibrating on two conditions is the remedy, at the price of fewer held-out ones).
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from barleydem.diagnosis import effects as fx
from barleydem.diagnosis import gap
from barleydem.diagnosis import noise, verdict
from barleydem.diagnosis.candidate import CandidateMixin
from barleydem.diagnosis.local import LocalMixin
from barleydem.diagnosis.open_world import OpenWorldMixin
from barleydem.diagnosis.options import DEFAULTS, FlexOptions
from barleydem.diagnosis.physical import PhysicalData
from barleydem.diagnosis.record import RecordMixin
from barleydem.diagnosis.resolution import ResolutionMixin, best_verified, jumps, resolution_variance
from barleydem.diagnosis.rows import DiagnosisError, build_rows, calibration_conditions
from barleydem.diagnosis.runs import RunPool
from barleydem.diagnosis.verdict import VERDICT_DEFAULTS, VerdictOptions

log = logging.getLogger(__name__)

#: calibrated parameters by default (bend): x7 sets the elastic slope, x9 the strength; they
#: act on near-orthogonal parts of the curve (x10 duplicates x9 in LAMMPS's summed breaking
#: criterion, x11 mixes both), so two parameters are determined by a curve's observables.
DEFAULT_CALIBRATED = {"bend": ("normal_stiffness_N_m3", "normal_strength_Pa")}


def next_trust_radius(radius: float, length: float, improved: bool, expand: bool = True) -> float:
    """The verification's next trust radius (in Jacobian steps) after a step of ``length``.

    A step that did not improve on the best verified run halves the radius, from the step's own
    length where it was shorter (a radius halved from one the step did not fill would return the
    same point).  A step that improved and reached the edge (``length >= 0.99 radius``) doubles
    it, up to one step, when ``expand`` (``opts.tr_expand``); a step that improved inside the
    region leaves it as it was.
    """
    if not improved:
        return 0.5 * min(radius, length)
    if expand and length >= 0.99 * radius:
        return min(1.0, 2.0 * radius)
    return radius


class Diagnosis(ResolutionMixin, CandidateMixin, LocalMixin, OpenWorldMixin, RecordMixin):
    """One diagnosis (see the module docstring); :meth:`run` returns the ``gap.json`` record."""

    opts: FlexOptions = DEFAULTS
    vopts: VerdictOptions = VERDICT_DEFAULTS

    def __init__(self, sc, data: PhysicalData, pool: RunPool, candidates: Sequence[str] | None = None,
                 calibrated: Sequence[str] | None = None, calibrate_at: Sequence[Mapping[str, float]] | None = None,
                 n_boot: int = 300, opts: FlexOptions = DEFAULTS,
                 vopts: VerdictOptions = VERDICT_DEFAULTS) -> None:
        self.opts, self.vopts = opts, vopts
        self.sc = sc
        self.test = sc.test
        if self.test != "bend":
            raise DiagnosisError(f"{sc.source}: the diagnosis is built for the bend test (flexible); "
                                 f"the rigid one is barleydem.diagnosis.rigid.RigidDiagnosis")
        if getattr(sc.params, "jitter_mm", 0.0) > 0:
            raise DiagnosisError(f"{sc.source}: params.jitter_mm > 0 makes runs seed-dependent; the diagnosis "
                                 f"assumes the deterministic model (jitter_mm = 0)")
        self.data = data
        self.pool = pool
        self.notes: list[str] = []
        self.effects = fx.candidates(self.test, candidates)
        self.params = list(calibrated or DEFAULT_CALIBRATED[self.test])
        by_factor = {f.id: f.param for f in sc.factors}
        self.params = [by_factor.get(p, p) for p in self.params]
        for p in self.params:
            if not hasattr(sc.params, p):
                raise DiagnosisError(f"--calibrate: {p!r} is not a parameter of the {self.test} test")
        self.rows, self.conds = build_rows(sc, data, self.test, self.notes)
        self.cal = self._calibration_conditions(calibrate_at)
        self.n_boot = n_boot
        self.u0 = np.array([math.log(float(getattr(sc.params, p))) for p in self.params])
        self.bounds = self._bounds()

    # ------------------------------------------------------------------ set-up
    def _calibration_conditions(self, at: Sequence[Mapping[str, float]] | None) -> list[int]:
        return calibration_conditions(self.test, self.sc, self.conds, self.rows, at)

    def _bounds(self):
        from barleydem.campaign.campaign import param_limits

        lo, hi = [], []
        for p in self.params:
            a, b = param_limits(self.sc, p)
            lo.append(math.log(a) if a > 0 else -np.inf)
            hi.append(math.log(b) if math.isfinite(b) else np.inf)
        return np.array(lo), np.array(hi)

    def scenario_at(self, u, cond: int, effect: fx.Effect | None = None, m: float | None = None):
        """The scenario with calibrated parameters ``exp(u)``, condition ``cond`` and an effect."""
        ov: dict[str, Any] = {p: float(math.exp(v)) for p, v in zip(self.params, u)}
        ov.update(self.conds[cond])
        sc = self.sc.with_params(ov, source="diagnosis")
        if effect is not None:
            sc = effect.apply(sc, m, source="diagnosis")
        return sc

    # ------------------------------------------------------------------ runs
    def evaluate(self, points: Sequence[tuple], label: str, allow_fail: bool = False) -> list[np.ndarray]:
        """Real runs at ``(u, cond, effect, m, purpose)``; every row's transformed value per point.

        Returns one vector over all rows per point (nan for rows of other conditions).  With
        ``allow_fail`` a failed run (e.g. spheres through a tool at loads the parameters
        imply) gives nan on its condition's rows and is listed in ``self.failures``.
        """
        items = [(self.scenario_at(u, c, e, m), purpose) for (u, c, e, m, purpose) in points]
        results = self.pool.run(items, label, allow_fail=allow_fail)
        out = []
        for (u, c, e, m, purpose), res in zip(points, results):
            v = np.full(len(self.rows), np.nan)
            if "failed" in res:
                self.failures.append({"purpose": purpose, "condition": self.conds[c], "effect": e.name if e else None,
                                      "m": m, "error": res["failed"]})
                out.append(v)
                continue
            for i, r in enumerate(self.rows):
                if r.cond == c:
                    val = res["observables"][r.name]
                    v[i] = math.log(val) if r.log and val > 0 else (val if not r.log else math.nan)
            out.append(v)
            self._raw.append({"u": list(map(float, u)), "cond": c, "effect": e.name if e else None, "m": m,
                              "run_id": res["run_id"], "observables": res["observables"]})
        self._last_dirs = [res.get("run_dir") for res in results]
        return out

    def _combine(self, vecs: Sequence[np.ndarray]) -> np.ndarray:
        """Merge per-condition vectors (each finite on its condition's rows)."""
        out = np.full(len(self.rows), np.nan)
        for v in vecs:
            ok = np.isfinite(v)
            out[ok] = v[ok]
        return out

    def build_surrogate(self) -> gap.Surrogate:
        """Anchor, Jacobian and fingerprint runs at every condition (shared by all diagnoses)."""
        C, p = len(self.conds), len(self.params)
        steps = self._resolution_steps()
        pts = []
        for c in range(C):
            pts.append((self.u0, c, None, None, "anchor"))
            for j in range(p):
                u = self.u0.copy()
                u[j] += self.opts.step
                pts.append((u, c, None, None, "jacobian"))
            for e in self.effects:
                for m in e.probe:
                    pts.append((self.u0, c, e, m, f"fingerprint {e.name}"))
            for d in steps:
                pts.append((self.u0 + d, c, None, None, "resolution"))
        vals = self.evaluate(pts, "surrogate (anchor, Jacobian, fingerprints, resolution)")
        per = 1 + p + sum(len(e.probe) for e in self.effects) + len(steps)
        y0 = self._combine([vals[c * per] for c in range(C)])
        J = np.zeros((len(self.rows), p))
        effects = {}
        for j in range(p):
            J[:, j] = (self._combine([vals[c * per + 1 + j] for c in range(C)]) - y0) / self.opts.step
        k = 1 + p
        for e in self.effects:
            dys = []
            for q in range(len(e.probe)):
                dys.append(self._combine([vals[c * per + k + q] for c in range(C)]) - y0)
            k += len(e.probe)
            effects[e.name] = gap.EffectModel.from_probes(e.baseline(self.sc), e.probe, dys, e.kind == "binary",
                                                          even=e.even)
        bad = ~np.isfinite(y0) | ~np.all(np.isfinite(J), axis=1)
        if bad.any():
            raise DiagnosisError("the model gives no finite value for " + ", ".join(
                self.rows[i].label for i in np.flatnonzero(bad)) + " at the scenario's parameters")
        k_res = per - len(steps)  # the resolution runs come last in each condition's block
        res = jumps([self._combine([vals[c * per + k_res + q] for c in range(C)]) for q in range(len(steps))],
                    y0, J, steps)
        self.var_res = resolution_variance(res, len(self.rows))
        return gap.Surrogate(y0, self.u0.copy(), J, effects)

    def _resolution_steps(self) -> list[np.ndarray]:
        p = len(self.params)
        return [self.opts.resolution_step * np.array([(-1.0) ** ((q >> j) & 1) for j in range(p)])
                for q in range(self.opts.resolution_runs)]

    # ------------------------------------------------------------------ one model
    def calibrate(self, sur: gap.Surrogate, effect: fx.Effect | None, label: str,
                  start: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Fit on the calibration rows, verify with real runs (secant corrections), run the held-out conditions.

        Every verification run that the surrogate missed by more than ``opts.miss_tol`` sigma
        updates the surrogate's parameter and magnitude slopes by Broyden's secant update from
        the previous real run (the first time: the nearest surrogate run, where the surrogate is
        exact), re-anchors it at the run and refits.  A candidate (``start``: the baseline's
        result) starts from the baseline's corrected surrogate, and its first secant pair is the
        baseline's last verified run: a real run near the candidate's fit, with the effect off,
        so the first miss goes mostly into the effect's slope, where the probes' fingerprint
        (measured at the scenario's parameters) is least trustworthy.  A verification run that fails (e.g. spheres
        through a tool) is data: the step is halved toward the last point that ran (at most
        ``opts.max_backtracks`` times), and if none runs, the last point that ran is the result.
        When ``opts.max_corrections`` is used up, the result is the verified run nearest the
        calibration data (``history`` then ends with a ``chosen`` entry); ``history`` records
        each attempt.
        """
        ci = self.cal_idx
        y, s = self.y[ci], self.s_obs[ci]
        S = self.fit_cov(ci)  # the fits weigh by the full covariance; the miss tolerance by s
        name = effect.name if effect else None
        m_bounds = self._m_bounds(effect) if effect else None
        sc0 = sur.rows(ci)
        sc = start["sur_cal"] if (start is not None and self.opts.secant) else sc0
        history: list[dict[str, Any]] = []
        f = gap.fit(sc, y, S, effect=name, m_bounds=m_bounds, prior_sd=self.opts.prior_sd, u_bounds=self.bounds)
        u, m = f.u, (f.m if effect is not None else None)
        if start is not None and self.opts.secant:
            m_off = 0.0 if effect.kind == "binary" else effect.baseline(self.sc)
            prev = (np.asarray(start.get("verified", start)["fit"].u), m_off, np.asarray(start["cal_real"]))
        else:
            prev = self._nearest_build_point(sc0, effect, u, m)
        good = prev
        corrections = backtracks = 0
        miss = np.zeros(len(ci))
        dirs: dict[int, Any] = {}
        real = prev[2]
        tried: list[tuple] = []  # every verified point: (u, m, real values, surrogate miss)
        radius, relinearised = 1.0, set()  # trust region (in Jacobian steps and magnitude scales)
        while True:
            pred = sc.predict(u, name, m) if effect else sc.predict(u)
            got = self._combine(self.evaluate([(u, c, effect, m, f"verify {label}") for c in self.cal],
                                              f"verify {label}", allow_fail=True))[ci]
            if not np.all(np.isfinite(got)):
                history.append({"u": u.tolist(), "m": m, "failed": True})
                if backtracks < self.opts.max_backtracks:
                    backtracks += 1
                    u = 0.5 * (u + good[0])
                    m = None if m is None else (m if effect.kind == "binary" else 0.5 * (m + good[1]))
                    continue
                u, m, real = good
                history.append({"u": u.tolist(), "m": m, "fallback": "the last point that ran"})
                miss = (real - (sc.predict(u, name, m) if effect else sc.predict(u)))
                break
            real = got
            dirs = dict(zip(self.cal, self._last_dirs))
            miss = real - pred
            good = (u, m, real)
            tried.append((u, m, real, miss))
            history.append({"u": u.tolist(), "m": m, "max_miss_sigma": float(np.max(np.abs(miss / s)))})
            if np.all(np.abs(miss) <= self.opts.miss_tol * s):
                break
            if corrections == self.opts.max_corrections:
                # the corrections ran out: the result is the verified run nearest the data (a
                # correction step can overshoot on a rough response; every verified run is real)
                k = best_verified([t[2] for t in tried], y, s)
                u, m, real, miss = tried[k]
                if k != len(tried) - 1:
                    history.append({"u": u.tolist(), "m": m, "chosen": k,
                                    "why": "the verified run nearest the calibration data"})
                break
            corrections += 1
            if self.opts.secant and self.opts.relinearise and corrections > 1:
                # the secant step missed as well: slopes measured at the best verified run so far,
                # and a step from it bounded by a trust region that halves after a step that did
                # not improve on that run and doubles after one that improved at its edge
                # (next_trust_radius)
                k = best_verified([t[2] for t in tried], y, s)
                ub, mb, rb, _ = tried[k]
                free_m = effect is not None and effect.kind != "binary"
                ms = self._m_scale(effect)
                # the last step's length, from the best run before it (if it improved) or to the best
                improved = k == len(tried) - 1
                k0 = best_verified([t[2] for t in tried[:-1]], y, s) if improved else len(tried) - 1
                length = float(np.max(np.abs(np.asarray(tried[k0][0]) - np.asarray(ub)))) / self.opts.step
                if free_m:
                    length = max(length, abs(tried[k0][1] - mb) / ms)
                radius = next_trust_radius(radius, length, improved, self.opts.tr_expand)
                if k not in relinearised:
                    sc = self._relinearised(sc, effect, ub, mb, rb, label)
                    relinearised.add(k)
                lo_u = np.maximum(self.bounds[0], ub - radius * self.opts.step)
                hi_u = np.minimum(self.bounds[1], ub + radius * self.opts.step)
                mb_tr = (max(m_bounds[0], mb - radius * ms), min(m_bounds[1], mb + radius * ms)) if free_m else m_bounds
                history[-1].update({"next": "slopes measured here" if k == len(tried) - 1 else
                                    f"back to verified run {k}", "trust_radius": radius})
                f = gap.fit(sc, y, S, effect=name, m_bounds=mb_tr, prior_sd=self.opts.prior_sd, u_bounds=(lo_u, hi_u),
                            m_start=mb)
                u, m = f.u, (f.m if effect is not None else None)
                continue
            if self.opts.secant:
                sc = sc.secant_updated(prev[0], prev[2], u, real, name, prev[1], m, u_scale=self.opts.step,
                                       m_scale=self._m_scale(effect))
            sc = sc.reanchored(u, real, name, m)
            prev = (u, m, real)
            f = gap.fit(sc, y, S, effect=name, m_bounds=m_bounds, prior_sd=self.opts.prior_sd, u_bounds=self.bounds,
                        m_start=m)
            u, m = f.u, (f.m if effect is not None else None)
        f = dataclasses.replace(f, u=np.asarray(u), m=m)
        others = [c for c in range(len(self.conds)) if c not in self.cal]
        vals = self.evaluate([(u, c, effect, m, f"held-out {label}") for c in others], f"held-out {label}",
                             allow_fail=True)
        dirs.update({c: d for c, d in zip(others, self._last_dirs if others else [])})
        f_all = self._combine(vals)
        f_all[ci] = real
        return {"fit": f, "f": f_all, "miss": miss, "history": history, "m": m,
                "sur_cal": sc, "cal_real": real, "run_dirs": {str(c): d for c, d in dirs.items()}}

    def fit_cov(self, idx, var_sim=None) -> np.ndarray:
        """Covariance of the physical means at rows ``idx`` (:mod:`barleydem.diagnosis.noise`) plus the
        model's resolution (``var_sim``, default the anchor's) on its diagonal: what the fits weigh by."""
        idx = np.asarray(idx, int)
        noise_model = getattr(self, "noise", None)
        if noise_model is None and not hasattr(self, "var_obs"):
            return np.diag(np.asarray(self.s_obs, float)[idx] ** 2)  # a bare fit's own sds (the tests' by hand)
        C = noise_model.cov(idx) if noise_model is not None else np.diag(np.asarray(self.var_obs)[idx])
        v = self.var_res if var_sim is None else var_sim
        return C + np.diag(np.asarray(v, float)[idx])

    def _chi2(self, f) -> float:
        """Chi-square of real-run values ``f`` at the calibration rows with the physical noise (whitened)."""
        ci = self.cal_idx
        return noise.quad(self.y[ci] - np.asarray(f, float)[ci], self.fit_cov(ci))

    def sigmas(self, res: Mapping[str, Any], sur: gap.Surrogate, effect: fx.Effect | None = None
               ) -> dict[str, np.ndarray]:
        """Components of sigma^2 for every row (see the module docstring).

        The simulation variance is the model's own resolution at its calibrated point
        (``res["var_res"]``, :meth:`own_resolution`) when measured, else the anchor's; the
        parameters' covariance is weighted by the same resolution, so a rougher model carries
        both its jumps and the looser parameters they leave, and it is built and propagated with
        the model's own local slopes (``res["J_own"]``, ``opts.own_slopes``) where measured.  A
        continuous ``effect``'s fitted magnitude is one more parameter: its slope (the fingerprint's
        at the fitted magnitude) joins the Jacobian, so its uncertainty reaches the held-out rows,
        and ``m_se`` is its standard error.  ``cov_param`` is the full propagated covariance (zero at
        the calibration rows).
        """
        ci = self.cal_idx
        var_sim = res.get("var_res")
        var_sim = self.var_res if var_sim is None else var_sim
        var_sur = np.zeros(len(self.rows))
        var_sur[ci] = res["miss"] ** 2
        J = np.asarray(res.get("J_own", sur.J) if self.opts.own_slopes else sur.J, float)
        prior = [1.0 / self.opts.prior_sd ** 2] * J.shape[1]
        free_m = effect is not None and effect.kind != "binary" and res.get("m") is not None
        if free_m:
            em = sur.effects[effect.name]
            dm = float(res["m"]) - em.m0
            col = em.a + 2.0 * em.b * dm
            own = res.get("sur_cal")
            if own is not None and effect.name in own.effects:
                ec = own.effects[effect.name]
                col = col.copy()
                col[ci] = ec.a + 2.0 * ec.b * dm
            J = np.hstack([J, col[:, None]])
            prior.append(1.0 / (100.0 * self._m_scale(effect)) ** 2)  # flat, but for a direction no row sees
        L = noise.whiten(self.fit_cov(ci, var_sim))
        Jw = np.linalg.solve(L, J[ci])
        cov = np.linalg.inv(Jw.T @ Jw + np.diag(prior))
        cov_par = J @ cov @ J.T
        cov_par[ci, :] = 0.0
        cov_par[:, ci] = 0.0
        out = {"var_obs": self.var_obs, "var_sim": var_sim, "var_surrogate": var_sur,
               "var_param": np.diag(cov_par).copy(), "cov_param": cov_par}
        if free_m:
            out["m_se"] = float(math.sqrt(cov[-1, -1]))
        return out

    def held_cov(self, comp: Mapping[str, np.ndarray], idx) -> np.ndarray:
        """The full covariance of a model's discrepancy at rows ``idx``: the physical means' (with
        the correlation of one curve), the model's resolution and surrogate miss, its parameters'."""
        idx = np.asarray(idx, int)
        return (self.fit_cov(idx, comp["var_sim"]) + np.diag(np.asarray(comp["var_surrogate"])[idx])
                + np.asarray(comp["cov_param"])[np.ix_(idx, idx)])

    # ------------------------------------------------------------------ the whole diagnosis
    def run(self) -> dict[str, Any]:
        t0 = time.monotonic()
        self._raw: list[dict] = []
        self.failures: list[dict] = []
        self.y = np.array([r.y for r in self.rows])
        if self.opts.noise == "pooled":
            self.noise = noise.estimate(self.rows, self.data.for_test(self.test), self.notes)
        else:
            self.noise = noise.known(np.array([r.var_obs for r in self.rows]))
        self.var_obs = self.noise.var
        self.s_obs = np.sqrt(self.var_obs)
        self.cal_idx = np.array([i for i, r in enumerate(self.rows) if r.cond in self.cal])
        self.held_idx = np.array([i for i, r in enumerate(self.rows) if r.cond not in self.cal], dtype=int)
        sur = self.build_surrogate()
        # the fits, their verification and the model comparison weigh each row by the physical
        # noise and the model's resolution together: a candidate is not judged by jumps of the model
        # that no parameter controls
        self.s_obs = np.sqrt(self.var_obs + self.var_res)
        base = self.calibrate(sur, None, "baseline")
        if self.opts.own_resolution:
            self.own_resolution(base, sur, None, "baseline")
        comp = self.sigmas(base, sur)
        sig = gap.total_sigma(comp["var_obs"], comp["var_sim"], comp["var_surrogate"] + comp["var_param"])
        z0 = gap.standardised(self.y, base["f"], sig)
        # the model comparison uses the physical noise and the resolution only: the real runs are the
        # model's values, and inflating sigma by a surrogate miss would favour a candidate whose
        # verification did not converge
        k0, n_cal = len(self.params), len(self.cal_idx)
        self._scores, self._fitted = {}, {}
        # the screen on the verified run; the comparison on a run decided before it is scored
        chi2_v = self._chi2(base.get("verified", base)["f"])
        base_screen = gap.Fit(base["fit"].u, None, chi2_v, z0[self.cal_idx], k0, n_cal)
        f_cal0 = self.score_run(base, None, "baseline")
        chi2_0 = self._chi2(f_cal0)
        base_fit = gap.Fit(base["fit"].u, None, chi2_0, z0[self.cal_idx], k0, n_cal)
        base_score, base["open_world"] = self.score_model(None, base["f"], f_cal0, comp, k0, chi2_0)
        self._base_gap = verdict.has_gap(base_score, self.vopts)
        cands = [self.candidate(e, sur, base, base_fit, sig, z0, base_screen) for e in self.effects]
        ranked = sorted(cands, key=lambda c: (-(c["score"] if c["score"] is not None else -np.inf)))
        for i, c in enumerate(ranked, 1):
            c["rank"] = i
        flagged = [self.rows[i].label for i in np.flatnonzero(gap.implausibility(z0) > gap.IMPLAUSIBILITY_CUTOFF)]
        v = verdict.decide(base_score, list(self._scores.values()), flagged, self.vopts)
        if v["kind"] == "ambiguous":
            v["separating_condition"] = self.separating_condition(self._fitted, v["effects"])
        winner = next((c for c in ranked if c["effect"] == v["effects"][0]), None) if v["kind"] == "effect" else None
        for c in ranked:
            if c["effect"] in v["reasons"]:
                c["not_admissible_because"] = v["reasons"][c["effect"]]
            if winner is not None:
                c["ambiguous_with"] = []
        if v["kind"] == "ambiguous":
            lead = next(c for c in ranked if c["effect"] == v["effects"][0])
            lead["ambiguous_with"] = v["effects"][1:]
        self._verdict = v
        return self.record(sur, base, sig, comp, z0, chi2_0, ranked, winner, time.monotonic() - t0)

    def _natural(self, u) -> dict[str, float]:
        return {p: float(math.exp(v)) for p, v in zip(self.params, u)}
