"""Emulator of one heap response over the design box, fitted on every heap.

A full quadratic surface in the coded factors (intercept, linear, squares, two-factor
interactions) with a random intercept per packing (statsmodels ``MixedLM``): the packing effect is
the between-packing scatter that all design points run on one packing share, the residual is the
within-packing scatter (the nugget).  The packed column's height (one number per packing) enters
as a centred covariate when it lowers the leave-one-packing-out error (:func:`choose_fit`).

``E[f](z)`` is the model's mean response over packings at coded point ``z`` (at the mean packed
height); ``var_mean(z)`` is the variance of that estimate from the fixed effects' covariance.  A new
heap at ``z`` on a new packing scatters further by ``var_packing + var_within``.

With fewer than three packings, or one heap per packing (``packing = "per_run"``), the packing
effect cannot be told from the residual: the fit is ordinary least squares and its residual holds
both (``kind = "ols"``).
"""
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

__all__ = ["Heaps", "Emulator", "quadratic_terms", "fit", "choose_fit", "leave_one_packing_out"]

#: the interval level of the emulator's mean (two-sided)
LEVEL = 0.95
#: MixedLM optimisers tried in turn (L-BFGS meets singular matrices at a zero packing variance)
OPTIMISERS = ("bfgs", "powell", "nm")


@dataclass
class Heaps:
    """Every heap of a campaign for one response: coded points, values, packing labels, packed heights."""

    z: np.ndarray                      # (n, k) coded points
    y: np.ndarray                      # (n,) response values
    packing: list[str]                 # packing label per heap (heaps with one label share a packing)
    height: np.ndarray | None = None   # (n,) packed height, mm (None when the test has none)

    def subset(self, keep: np.ndarray) -> "Heaps":
        return Heaps(self.z[keep], self.y[keep], [p for p, k in zip(self.packing, keep) if k],
                     None if self.height is None else self.height[keep])

    @property
    def n_packings(self) -> int:
        return len(set(self.packing))


def quadratic_terms(k: int) -> list[str]:
    """Names of the full quadratic's columns for ``k`` coded factors (z0 .. z{k-1})."""
    names = ["1"] + [f"z{i}" for i in range(k)] + [f"z{i}^2" for i in range(k)]
    return names + [f"z{i}*z{j}" for i, j in itertools.combinations(range(k), 2)]


def _design(z: np.ndarray, height_c: np.ndarray | None) -> np.ndarray:
    z = np.atleast_2d(np.asarray(z, float))
    cols = [np.ones(len(z))] + [z[:, i] for i in range(z.shape[1])] + [z[:, i] ** 2 for i in range(z.shape[1])]
    cols += [z[:, i] * z[:, j] for i, j in itertools.combinations(range(z.shape[1]), 2)]
    if height_c is not None:
        cols.append(np.asarray(height_c, float))
    return np.column_stack(cols)


@dataclass
class Emulator:
    """A fitted emulator of one response (see the module docstring)."""

    response: str
    k: int
    beta: np.ndarray
    cov: np.ndarray
    var_packing: float
    var_within: float
    df: int
    kind: str                          # "mixedlm" | "ols"
    uses_height: bool = False
    height_mean: float = math.nan
    height_scale: float = 1.0
    n_heaps: int = 0
    n_packings: int = 0
    note: str = ""
    check: dict[str, Any] = field(default_factory=dict)   # leave-one-packing-out summary

    def _x(self, z, height=None) -> np.ndarray:
        z = np.atleast_2d(np.asarray(z, float))
        hc = None
        if self.uses_height:
            hc = np.zeros(len(z)) if height is None else (np.asarray(height, float) - self.height_mean) / self.height_scale
        return _design(z, hc)

    def mean(self, z, height=None) -> np.ndarray:
        """E[f] at coded points ``z`` (at the mean packed height unless ``height`` is given)."""
        return self._x(z, height) @ self.beta

    def var_mean(self, z, height=None) -> np.ndarray:
        """Variance of the estimate of E[f] at ``z`` (from the fixed effects' covariance)."""
        x = self._x(z, height)
        v = np.maximum(np.einsum("ij,jk,ik->i", x, self.cov, x), 0.0)
        if self.uses_height and height is None and self.n_packings > 1:
            # the mean packed height is itself estimated from the packings run (scaled units: sd 1)
            v = v + self.beta[-1] ** 2 / self.n_packings
        return v

    def interval(self, z, level: float = LEVEL) -> tuple[np.ndarray, np.ndarray]:
        """``level`` interval of E[f] at ``z`` (t quantile on the fit's residual df)."""
        from scipy import stats

        q = stats.t.ppf(0.5 + level / 2, max(self.df, 1))
        m, s = self.mean(z), np.sqrt(self.var_mean(z))
        return m - q * s, m + q * s

    def heap_var(self, z) -> np.ndarray:
        """Variance of one new heap at ``z`` on a new packing (estimate + packing + within)."""
        return self.var_mean(z) + self.var_packing + self.var_within

    def to_dict(self) -> dict[str, Any]:
        terms = quadratic_terms(self.k) + (["packed_height"] if self.uses_height else [])
        return {"response": self.response, "kind": self.kind, "terms": terms,
                "coef": [float(b) for b in self.beta], "cov": [[float(c) for c in row] for row in self.cov],
                "sd_packing": math.sqrt(self.var_packing), "sd_within": math.sqrt(self.var_within),
                "df": int(self.df), "uses_packed_height": self.uses_height,
                "packed_height_mean_mm": self.height_mean if self.uses_height else None,
                "packed_height_scale_mm": self.height_scale if self.uses_height else None,
                "n_heaps": self.n_heaps, "n_packings": self.n_packings, "note": self.note, "check": self.check}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Emulator":
        """The emulator of a record's ``to_dict`` (for scoring a finished campaign)."""
        k = int(round((-3 + math.sqrt(9 + 8 * (len(d["coef"]) - (1 if d["uses_packed_height"] else 0) - 1))) / 2))
        return cls(d["response"], k, np.asarray(d["coef"], float), np.asarray(d["cov"], float),
                   d["sd_packing"] ** 2, d["sd_within"] ** 2, d["df"], d["kind"], d["uses_packed_height"],
                   d.get("packed_height_mean_mm") or math.nan, d.get("packed_height_scale_mm") or 1.0,
                   d["n_heaps"], d["n_packings"], d.get("note", ""), d.get("check", {}))


def fit(response: str, heaps: Heaps, use_height: bool = False) -> Emulator:
    """Fit the emulator of ``response`` on ``heaps`` (see the module docstring).

    Raises
    ------
    ValueError
        Fewer heaps than the quadratic has terms plus one.
    """
    import statsmodels.api as sm

    z, y = np.asarray(heaps.z, float), np.asarray(heaps.y, float)
    n, k = z.shape
    use_height = bool(use_height and heaps.height is not None and np.ptp(heaps.height) > 0)
    h_mean = float(np.mean(heaps.height)) if use_height else math.nan
    h_scale = float(np.std(heaps.height)) if use_height else 1.0
    x = _design(z, (heaps.height - h_mean) / h_scale if use_height else None)
    p = x.shape[1]
    if n < p + 1:
        raise ValueError(f"{response}: {n} heaps cannot fit a {p}-term quadratic emulator (need {p + 1} or more)")
    groups = np.asarray(heaps.packing)
    n_pack = len(set(heaps.packing))
    common = dict(response=response, k=k, uses_height=use_height, height_mean=h_mean, height_scale=h_scale,
                  n_heaps=n, n_packings=n_pack)
    if n_pack >= 3 and n_pack < n:
        ok = False
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for method in OPTIMISERS:
                try:
                    res = sm.MixedLM(y, x, groups=groups).fit(reml=True, method=method)
                    cov = np.asarray(res.cov_params())[:p, :p]
                    var_pack = float(np.asarray(res.cov_re).ravel()[0])
                except (np.linalg.LinAlgError, ValueError):
                    continue
                ok = (bool(res.converged) and np.all(np.isfinite(res.fe_params)) and np.all(np.isfinite(cov))
                      and math.isfinite(var_pack))
                if ok:
                    break
        if ok:
            return Emulator(beta=np.asarray(res.fe_params, float), cov=cov, var_packing=max(var_pack, 0.0),
                            var_within=float(res.scale), df=max(n - p - 1, 1), kind="mixedlm",
                            note="quadratic surface with a random intercept per packing (statsmodels MixedLM, REML)",
                            **common)
        why = "the mixed model did not converge"
    else:
        why = (f"{n_pack} packing(s) for {n} heaps: the packing effect cannot be told from the within-packing "
               f"scatter")
    res = sm.OLS(y, x).fit()
    return Emulator(beta=np.asarray(res.params, float), cov=np.asarray(res.cov_params()), var_packing=0.0,
                    var_within=float(res.scale), df=int(res.df_resid), kind="ols",
                    note=f"ordinary least squares quadratic ({why}; its residual holds both)", **common)


def leave_one_packing_out(response: str, heaps: Heaps, use_height: bool) -> dict[str, Any]:
    """Refit without each packing in turn and predict its heaps.

    Returns ``rmse`` (of the held-out heaps), ``coverage`` (fraction inside their 95 % heap
    interval: estimate + packing + within variance), ``n`` held-out heaps, ``folds`` and the
    held-out heaps' ``observed`` and ``predicted`` values; empty
    values (None) when fewer than four packings allow no refit.
    """
    from scipy import stats

    labels = list(dict.fromkeys(heaps.packing))
    resid, inside, observed, predicted = [], [], [], []
    if len(labels) >= 4:
        for lab in labels:
            out = np.array([p == lab for p in heaps.packing])
            try:
                em = fit(response, heaps.subset(~out), use_height)
            except ValueError:
                continue
            hz = heaps.height[out] if em.uses_height else None
            pred = em.mean(heaps.z[out], hz)
            sd = np.sqrt(em.var_mean(heaps.z[out], hz) + em.var_packing + em.var_within)
            r = heaps.y[out] - pred
            q = stats.t.ppf(0.5 + LEVEL / 2, max(em.df, 1))
            resid += list(r)
            inside += list(np.abs(r) <= q * sd)
            observed += [float(v) for v in heaps.y[out]]
            predicted += [float(v) for v in pred]
    if not resid:
        return {"rmse": None, "coverage": None, "n": 0, "folds": 0}
    return {"rmse": float(np.sqrt(np.mean(np.square(resid)))), "coverage": float(np.mean(inside)),
            "n": len(resid), "folds": len(labels), "observed": observed, "predicted": predicted}


def choose_fit(response: str, heaps: Heaps, check: bool = True) -> Emulator:
    """The emulator of ``response``, with the packed height as covariate when it lowers the
    leave-one-packing-out RMSE (without ``check``: without it); its check in ``.check``."""
    base_check = leave_one_packing_out(response, heaps, False) if check else {}
    best, best_check = False, base_check
    if check and heaps.height is not None and np.ptp(heaps.height) > 0 and base_check.get("rmse") is not None:
        hc = leave_one_packing_out(response, heaps, True)
        if hc.get("rmse") is not None and hc["rmse"] < base_check["rmse"]:
            best, best_check = True, hc
        best_check = {**best_check, "rmse_without_height": base_check["rmse"], "rmse_with_height": hc.get("rmse")}
    em = fit(response, heaps, best)
    em.check = best_check
    return em


def summary_line(em: Emulator) -> str:
    """One line: kind, the scatter terms, the packed height, the held-out check."""
    c = em.check or {}
    lopo = (f"; leave-one-packing-out RMSE {c['rmse']:.3g}, {100 * c['coverage']:.0f} % of {c['n']} held-out heaps "
            f"inside their 95 % interval" if c.get("rmse") is not None else "")
    return (f"{em.response}: {em.kind} on {em.n_heaps} heaps / {em.n_packings} packings, sd between packings "
            f"{math.sqrt(em.var_packing):.3g}, within {math.sqrt(em.var_within):.3g}"
            f"{', packed height as covariate' if em.uses_height else ''}{lopo}")


def spread_points(candidates: np.ndarray, existing: Sequence, n: int) -> np.ndarray:
    """``n`` of ``candidates`` chosen greedily, each the farthest from those chosen and ``existing``."""
    cand = np.asarray(candidates, float)
    have = np.asarray(existing, float).reshape(-1, cand.shape[1])
    out = []
    dmin = (np.min(np.linalg.norm(cand[:, None, :] - have[None, :, :], axis=2), axis=1) if len(have)
            else np.full(len(cand), np.inf))
    if not len(have):
        dmin = -np.linalg.norm(cand, axis=1)     # start nearest the centre of what is left
        first = int(np.argmax(dmin))
        out.append(first)
        dmin = np.linalg.norm(cand - cand[first], axis=1)
    while len(out) < min(n, len(cand)):
        i = int(np.argmax(dmin))
        out.append(i)
        dmin = np.minimum(dmin, np.linalg.norm(cand - cand[i], axis=1))
    return cand[out]
