"""The deterministic bend model's resolution: how far its own jumps (which bond breaks first
changes with a 2 % parameter step) blur what it can tell, measured from runs around a point, and
the local mean and slopes of those runs (a mixin of :class:`barleydem.diagnosis.flexible.Diagnosis`; the
switches it reads, e.g. ``OWN_SLOPES``, are :mod:`barleydem.diagnosis.flexible`'s, documented there)."""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from barleydem.diagnosis import effects as fx
from barleydem.diagnosis import gap


def resolution_variance(residuals: Sequence[np.ndarray], n_rows: int) -> np.ndarray:
    """Per row, the variance of the model's own jumps: ``mean(r^2) / 2`` over the resolution runs.

    ``residuals`` are the resolution runs' values minus the anchor's minus the Jacobian's
    prediction of the small step; each is the difference of two runs' jumps, hence the half.
    Rows without a finite residual get 0.
    """
    if not len(residuals):
        return np.zeros(n_rows)
    r = np.asarray(residuals, float)
    ok = np.isfinite(r)
    n = ok.sum(axis=0)
    ss = np.where(ok, r * r, 0.0).sum(axis=0)
    return np.where(n > 0, ss / np.maximum(n, 1) / 2.0, 0.0)


def jumps(values: Sequence[np.ndarray], centre: np.ndarray, J: np.ndarray, steps: Sequence[np.ndarray]) -> list:
    """Per resolution run, its values minus the centre run's minus the slopes' share of its step."""
    return [np.asarray(v, float) - centre - J @ d for v, d in zip(values, steps)]


def local_fit(centre: np.ndarray, values: Sequence[np.ndarray], steps: Sequence[np.ndarray],
              sd_floor: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row, the least-squares plane through a centre run and runs at small ``steps`` from it.

    Returns the plane's value at the centre (the local mean: with a centred pattern, the mean of
    the runs), its slopes (rows x parameters) and their standard errors, from the runs' scatter
    about the plane but at least ``sd_floor`` (per row: a scatter on two degrees of freedom
    looks small by chance one time in ten).  A row whose centre is not finite, or with fewer than
    ``p + 2`` finite runs (no degree of freedom left for the scatter), gets NaN in all three.
    """
    X = np.vstack([np.zeros(len(steps[0]))] + [np.asarray(d, float) for d in steps])
    A = np.hstack([np.ones((len(X), 1)), X])
    V = np.vstack([np.asarray(centre, float)] + [np.asarray(v, float) for v in values])
    n_rows, p = V.shape[1], X.shape[1]
    mean = np.full(n_rows, np.nan)
    slopes, se = np.full((n_rows, p), np.nan), np.full((n_rows, p), np.nan)
    for i in range(n_rows):
        ok = np.isfinite(V[:, i])
        dof = int(ok.sum()) - (p + 1)
        if not ok[0] or dof < 1 or np.linalg.matrix_rank(A[ok]) < p + 1:
            continue
        coef, *_ = np.linalg.lstsq(A[ok], V[ok, i], rcond=None)
        r = V[ok, i] - A[ok] @ coef
        var = float(r @ r) / dof
        if sd_floor is not None and np.isfinite(sd_floor[i]):
            var = max(var, float(sd_floor[i]) ** 2)
        cov = var * np.linalg.inv(A[ok].T @ A[ok])
        mean[i], slopes[i], se[i] = coef[0], coef[1:], np.sqrt(np.diag(cov)[1:])
    return mean, slopes, se


def best_verified(reals, y, s) -> int:
    """Index of the real run (values on the calibration rows) with the least chi-square against ``y``, ``s``."""
    chi2 = [float(np.sum(((np.asarray(r, float) - y) / s) ** 2)) for r in reals]
    return int(np.argmin(chi2))


class ResolutionMixin:
    """A judged model's own resolution and local mean (attributes of :class:`~barleydem.diagnosis.flexible.Diagnosis`)."""

    def own_resolution(self, res: dict[str, Any], sur: gap.Surrogate, effect: fx.Effect | None,
                       label: str) -> np.ndarray:
        """The resolution of one model at its own calibrated point, at every condition.

        ``opts.resolution_runs`` runs per condition with the calibrated parameters moved by
        ``opts.resolution_step`` around the model's result (the effect at its fitted magnitude),
        the jumps beyond the anchor's Jacobian as in :func:`resolution_variance` (conservative:
        where the model's slopes differ from the anchor's, the difference counts as jumps), and
        the slopes of the runs' least-squares plane (:func:`local_fit`) in ``res["J_own"]`` where
        their standard errors are at most ``opts.slope_se_max`` (the anchor's elsewhere).  The
        anchor's resolution is the hollow stem's at the scenario's parameters; another section,
        a bow or parameters far from the anchor break bonds in another order, and move with the
        parameters in other proportions (the solid stem's 30 mm runs do not move with x9 at all).
        Stored in ``res["var_res"]``; a row whose runs failed keeps the anchor's value and slopes.
        """

        u, m = np.asarray(res["fit"].u, float), res["m"]
        steps = self._resolution_steps()
        C = len(self.conds)
        pts = [(u + d, c, effect, m, f"resolution {label}") for d in steps for c in range(C)]
        vals = self.evaluate(pts, f"resolution {label}", allow_fail=True)
        per_step = [self._combine(vals[q * C:(q + 1) * C]) for q in range(len(steps))]
        f = np.asarray(res["f"], float)
        r = np.asarray(jumps(per_step, f, sur.J, steps), float)
        ok = np.isfinite(r).any(axis=0)
        v = resolution_variance(list(r), len(self.rows))
        # the anchor's resolution (four runs at the scenario's point) as the least scatter: the
        # stem's jumps do not vanish at another point because two degrees of freedom missed them
        mean, J_own, se = local_fit(f, per_step, steps, sd_floor=np.sqrt(self.var_res))
        planed = np.isfinite(mean)
        if self.opts.own_slopes:
            trusted = planed & np.all(se <= self.opts.slope_se_max, axis=1)
            res["J_own"] = np.where(trusted[:, None], J_own, sur.J)
            res["own_slope_rows"] = [self.rows[i].label for i in np.flatnonzero(trusted)]
        v = np.where(ok, v, self.var_res)
        res["var_res"] = v
        if self.opts.resolution_mean:
            runs = (1 + np.isfinite(np.asarray(per_step, float)).sum(axis=0)).astype(int).tolist()
            self.local_mean_step(res, sur, effect, np.where(planed, mean, f), runs)
        return v

    def local_mean_step(self, res: dict[str, Any], sur: gap.Surrogate, effect: fx.Effect | None,
                        fbar: np.ndarray, runs: Sequence[int]) -> None:
        """Replace a model's verified run by the local mean of its runs, and step its point on that mean.

        ``fbar`` is the local mean at the verified point (:func:`local_fit`: the plane through the
        verified run and the resolution runs, at its centre), ``runs`` the number of finite runs
        behind it per row (recorded).  The slopes (the model's own,
        ``res["J_own"]``, with ``opts.own_slopes``; else the calibration surrogate's at the
        calibration rows and the anchor's elsewhere), with the effect's magnitude slope of the
        calibration surrogate, are anchored at that mean and at the verified run and fitted to
        the calibration data from each; the step is the difference of the two solutions (so it is
        0 where the runs agree: a smooth model, or one whose verification ran out of corrections,
        gets no unverified correction), bounded by one Jacobian step (``opts.step``; for a
        continuous effect one magnitude scale).  The model's values at the new point are the mean
        plus the slopes' prediction of the step (with the effect's fingerprint away from the
        calibration rows).  ``res["fit"]``, ``res["m"]`` and ``res["f"]`` become the stepped point
        and values; the verified run's are kept in ``res["verified"]`` (the model comparison uses
        those: every model, judged or not, is compared on its verified run).  A calibration row
        without a finite mean leaves everything as it was.
        """

        ci = self.cal_idx
        f = np.asarray(res["f"], float)
        fbar = np.asarray(fbar, float)
        if not np.all(np.isfinite(fbar[ci])):
            return
        name = effect.name if effect is not None else None
        u, m = np.asarray(res["fit"].u, float), res["m"]
        free_m = effect is not None and effect.kind != "binary"
        m_b = self._m_bounds(effect) if effect is not None else None
        if self.opts.own_slopes and "J_own" in res:
            J_all = np.asarray(res["J_own"], float)
        else:
            J_all = sur.J.copy()
            J_all[ci] = res["sur_cal"].J
        slopes_cal = gap.Surrogate(f[ci], self.u0.copy(), J_all[ci], res["sur_cal"].effects)
        slopes_all = gap.Surrogate(f, self.u0.copy(), J_all, sur.effects)

        def solve(values):
            s_ = slopes_cal.reanchored(u, values[ci], name, m)
            return s_, gap.fit(s_, self.y[ci], self.fit_cov(ci), effect=name, m_bounds=m_b, prior_sd=self.opts.prior_sd,
                               u_bounds=self.bounds, m_start=m if free_m else None)

        # the step is the difference of the two solutions on the same slopes: 0 where the runs
        # agree (a smooth model gets no unverified correction), the jumps' lean where they do not
        _, fit_run = solve(f)
        sc, fit_mean = solve(fbar)
        lo = np.maximum(self.bounds[0], u - self.opts.step)
        hi = np.minimum(self.bounds[1], u + self.opts.step)
        u1 = np.clip(u + (np.asarray(fit_mean.u) - np.asarray(fit_run.u)), lo, hi)
        m1 = m
        if free_m:
            ms = self._m_scale(effect)
            m1 = float(np.clip(m + (fit_mean.m - fit_run.m), max(m_b[0], m - ms), min(m_b[1], m + ms)))

        def moved(s_: gap.Surrogate) -> np.ndarray:
            if effect is None:
                return s_.predict(u1) - s_.predict(u)
            return s_.predict(u1, name, m1) - s_.predict(u, name, m)

        f1 = fbar + moved(slopes_all)
        f1[ci] = fbar[ci] + moved(slopes_cal)
        res["verified"] = {"u": u.tolist(), "m": m, "f": f, "fit": res["fit"]}
        res["local_mean"] = {"runs": list(runs),
                             "step_log": (u1 - u).tolist(), "m_step": None if m is None else float(m1 - m),
                             "at_step_bound": bool(np.any(np.isclose(u1, lo) & (lo > self.bounds[0]))
                                                   or np.any(np.isclose(u1, hi) & (hi < self.bounds[1])))}
        res["fit"] = dataclasses.replace(res["fit"], u=u1, m=m1)
        res["m"] = m1
        res["f"] = f1
        res["sur_cal_mean"] = sc
