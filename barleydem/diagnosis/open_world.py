"""The open-world scoring of the flexible diagnosis's models (a mixin of
:class:`barleydem.diagnosis.flexible.Diagnosis`; it reads the diagnosis's rows, noise model and runs, and
imports nothing back from it).

For every judged model (the baseline, each identifiable candidate) it measures what
:func:`barleydem.diagnosis.verdict.decide` needs: the fit at the calibration conditions on a
run chosen before it is scored (:meth:`OpenWorldMixin.score_run`), the held-out test with the
full covariance (the physical means with the correlation of one curve, the model's resolution,
its parameters' and magnitude's uncertainty), the discrepancy term over the conditions, and
the magnitude's t interval.  When two candidates cannot be told apart it runs both fitted models
at a few conditions the data do not have and names the one where they differ most
(:meth:`OpenWorldMixin.separating_condition`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import discrepancy, noise
from .verdict import Score

#: span factors (of the scenario's span) and indenter-speed factors tried for a separating condition
SPAN_FACTORS = (0.6, 0.75, 0.9, 1.1, 1.25, 1.4)
SPEED_FACTORS = (2.0,)


class OpenWorldMixin:
    """Scores of one model for the open-world verdict (attributes of :class:`~barleydem.diagnosis.flexible.Diagnosis`)."""

    def score_run(self, res: Mapping[str, Any], effect, label: str) -> np.ndarray:
        """The model's values at the calibration rows from a run decided before it is scored.

        After the local-mean step (``res["verified"]`` holds the verified run) that is a fresh run at
        the stepped point: its place was fixed by the slopes before it ran, so its jumps are not
        the ones the verification picked for being near the data.  Without that step it is the
        verified run itself (with ``max_corrections`` used up, the one nearest the data of several:
        ``history`` says so).
        """
        f = np.asarray(res["f"], float)
        if "verified" not in res:
            return f
        u, m = np.asarray(res["fit"].u, float), res["m"]
        got = self._combine(self.evaluate([(u, c, effect, m, f"score {label}") for c in self.cal],
                                          f"score {label}", allow_fail=True))
        out = f.copy()
        ci = self.cal_idx
        out[ci] = np.where(np.isfinite(got[ci]), got[ci], np.asarray(res["verified"]["f"], float)[ci])
        return out

    def _design(self) -> np.ndarray:
        defaults = {k: float(getattr(self.sc.params, k)) for c in self.conds for k in c}
        return discrepancy.design(self.rows, self.conds, defaults)

    def score_model(self, name, f: np.ndarray, f_cal: np.ndarray, comp: Mapping[str, np.ndarray], k: int,
                    chi2: float) -> tuple[Score, dict[str, Any]]:
        """The verdict's :class:`~barleydem.diagnosis.verdict.Score` of one model and the record's numbers.

        ``f`` are the model's values at every row, ``f_cal`` the scored run at the calibration rows,
        ``comp`` its sigma components (:meth:`sigmas`), ``k`` its fitted parameters, ``chi2`` its
        quadratic form at the calibration rows.
        """
        ci, hi = self.cal_idx, self.held_idx
        f = np.asarray(f, float).copy()
        f[ci] = np.asarray(f_cal, float)[ci]
        r = self.y - f
        n_cal = len(ci)
        fit_p = noise.chi2_p(chi2, n_cal - k, self.noise.nu(ci), self.noise.block) if n_cal > k else math.nan
        held = hi[np.isfinite(r[hi])] if len(hi) else hi
        if len(held):
            T_h = noise.quad(r[held], self.held_cov(comp, held))
            held_p = noise.chi2_p(T_h, len(held), self.noise.nu(held), self.noise.block)
        else:
            T_h, held_p = math.nan, math.nan
        every = np.arange(len(self.rows))
        C_all = self.held_cov(comp, every)
        T_all = noise.quad(r, C_all)
        d = discrepancy.test(r, C_all, self._design(), self.noise.nu(), [row.label for row in self.rows],
                             block=self.noise.block)
        score = Score(name, k, fit_p, held_p, d["p"], T_all, d["where"])
        rec = {"calibration_fit_p": fit_p, "held_out_T": T_h, "held_out_p_full": held_p, "T_all": T_all,
               "discrepancy": {k_: d[k_] for k_ in ("T", "T_after", "q", "p", "where")},
               "nu": self.noise.nu()}
        return score, rec

    def magnitude_interval(self, m: float, m_se: float | None) -> list[float] | None:
        """The magnitude's central t interval (the verdict's level, the calibration rows' degrees of freedom)."""
        if m_se is None or not math.isfinite(m_se):
            return None
        q = noise.t_quantile(self.vopts.level, self.noise.nu(self.cal_idx))
        return [float(m - q * m_se), float(m + q * m_se)]

    def separating_condition(self, fitted: Mapping[str, tuple], names: Sequence[str]) -> dict[str, Any] | None:
        """The condition, among a few the data do not have, where the first two ``names`` differ most.

        ``fitted[name] = (res, effect)``.  Both fitted models run at every condition of
        :data:`SPAN_FACTORS` x the scenario's span and :data:`SPEED_FACTORS` x its indenter speed
        that the scenario accepts; their difference is weighed by the pooled noise of one curve's
        observables at the calibration condition with as many replicates as there (the CV is one
        in the compared log space), ``chi2 = d' C^-1 d``.
        """
        if len(names) < 2:
            return None
        (ra, ea), (rb, eb) = fitted[names[0]], fitted[names[1]]
        ci0 = [i for i in self.cal_idx if self.rows[i].cond == self.cal[0]]
        obs = [self.rows[i].name for i in ci0]
        C = self.noise.cov(ci0)
        reps = int(min(self.rows[i].n for i in ci0))
        span, speed = float(self.sc.params.span_mm), float(self.sc.params.indenter_speed_m_s)
        tried = [{"span_mm": round(fct * span, 1)} for fct in SPAN_FACTORS] + \
                [{"indenter_speed_m_s": fct * speed} for fct in SPEED_FACTORS]
        have = [dict(c) for c in self.conds]
        cands, items = [], []
        for c in tried:
            if c in have:
                continue
            try:  # both fitted models must be possible there (a bow is at most a quarter of the span)
                pair = [self._scenario_cond(np.asarray(res["fit"].u, float), c, e, res["m"]) for res, e in
                        ((ra, ea), (rb, eb))]
            except ValueError:
                continue
            cands.append(c)
            items += [(s, "design") for s in pair]
        if not cands:
            return None
        runs = self.pool.run(items, "separating condition", allow_fail=True)
        best = None
        logs = {o.name: o.log for o in self.rows}
        for j, c in enumerate(cands):
            a, b = runs[2 * j], runs[2 * j + 1]
            if "failed" in a or "failed" in b:
                continue
            d = np.array([(math.log(a["observables"][n]) - math.log(b["observables"][n])) if logs[n]
                          else a["observables"][n] - b["observables"][n] for n in obs])
            chi2 = noise.quad(d, C)
            lab = ",".join(f"{k}={v:g}" for k, v in c.items())
            one = {"condition": c, "label": lab, "chi2": float(chi2), "observables": len(obs), "replicates": reps,
                   "between": list(names[:2])}
            if best is None or chi2 > best["chi2"]:
                best = one
        return best

    def _scenario_cond(self, u, cond: Mapping[str, float], effect, m):
        """The scenario with calibrated parameters ``exp(u)`` at a condition the data do not have."""
        ov: dict[str, Any] = {p: float(math.exp(v)) for p, v in zip(self.params, u)}
        ov.update(cond)
        sc = self.sc.with_params(ov, source="separating condition")
        return effect.apply(sc, m, source="separating condition") if effect is not None else sc
