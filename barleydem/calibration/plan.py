"""The campaign's plan: seeds per point from a pilot and a power rule, runs and CPU-hours per stage.

Replicates come from a pilot, not a guess.  The screening design's centre runs
(``calibration.pb_centers`` seeds at the box centre) run first; their sd (or the scenario's
``seed_sd`` prior, when planning before any run) plans the seeds per design point so that a
main effect of ``relevant_effect`` (default 10 % of ``|target value|``: an effect smaller than a
tenth of the target over a factor's whole range is not worth steering with) is found with power
0.8 at the multiplicity rule's planning level (:func:`barleydem.inference.replicates_for_power`).
The count is capped by ``max_replicates`` (default the scenario's ``replicates``, which is also
the fallback without any sd); when the cap binds the plan states the power reached.

A deterministic pilot (all centre runs identical) plans 1 seed and marks the campaign
deterministic: identical repeats are then not run (one BBD centre, one verification run).

After the screening points ran, the seed sd pooled over them (many more degrees of freedom than
the pilot's) replans (:func:`topup`), and the points get more seeds if it asks for more (never
fewer than planned: fewer seeds, although enough for the screening's power, made the steepest
path's direction unreliable; docs/measurements.md).  Later stages run the screening's count;
their tests use the pooled sd over all design points (what OLS on all replicate rows does).

:func:`plan_campaign` is pure; :func:`barleydem.calibration.study.run_calibration` prints the plan and
refuses to go on (:class:`BudgetExceeded`, exit 3 from the CLI) when the planned CPU-hours exceed
``machine.budget_cpu_h`` without ``--yes``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy import stats

from barleydem import inference
from barleydem.doe.design import rsm_design

__all__ = ["CampaignPlan", "BudgetExceeded", "plan_campaign", "relevant_effect_of", "screening_extra",
           "replicate_plan_entry", "topup", "pooled_point_sd", "sd_upper_bound"]

#: box moves of the second-order stage after the first box (an optimum outside it moves the box)
MAX_BOX_MOVES = 2
POWER = inference.PLANNED_POWER
PILOT_SD_LEVEL = 0.8  # the seeds are planned for the pilot sd's 80 % upper confidence bound


class BudgetExceeded(RuntimeError):
    """The planned engine CPU-hours exceed ``budget_cpu_h`` and the user did not confirm."""


@dataclass
class CampaignPlan:
    """What the campaign will run (see the module docstring for the rules).

    Attributes
    ----------
    replicates : int
        Seeds per design point of the screening, path and response-surface stages.
    deterministic : bool
        The pilot's centre runs were identical.
    sd, sd_from : float, str
        The seed sd the plan used and where it came from.
    effect, effect_from : float, str
        The relevant effect and where it came from.
    power : dict or None
        :class:`barleydem.inference.ReplicatePlan` as a dict (None without an sd).
    stages : list of dict
        ``stage``, ``runs`` (expected; ``at_most`` for stages whose length is not known yet).
    run_cost_s, cost_from : float, str
        Engine CPU seconds per run (NaN when unknown).
    budget_cpu_h : float
        0: no limit.
    rule : str
    """

    replicates: int
    deterministic: bool
    sd: float
    sd_from: str
    effect: float
    effect_from: str
    power: dict[str, Any] | None
    stages: list[dict[str, Any]] = field(default_factory=list)
    run_cost_s: float = math.nan
    cost_from: str = "unknown"
    budget_cpu_h: float = 0.0
    rule: str = ""

    @property
    def runs(self) -> int:
        """Planned runs in all (stages of unknown length at their maximum)."""
        return int(sum(s.get("at_most", s["runs"]) for s in self.stages))

    @property
    def cpu_h(self) -> float:
        """Planned engine CPU-hours (NaN when the cost of a run is unknown)."""
        return self.runs * self.run_cost_s / 3600.0

    @property
    def over_budget(self) -> bool:
        """The planned CPU-hours exceed a set budget."""
        return self.budget_cpu_h > 0 and math.isfinite(self.cpu_h) and self.cpu_h > self.budget_cpu_h

    def lines(self) -> list[str]:
        """The plan in words, one line per stage (printed before the screening stage runs)."""
        cost = (f"{self.run_cost_s:.3g} CPU-s per run ({self.cost_from})" if math.isfinite(self.run_cost_s)
                else "CPU cost per run unknown (give machine.run_cost_s)")
        out = [f"plan: {self.replicates} seed(s) per design point; {self.rule}", f"plan: {cost}"]
        for s in self.stages:
            n = s.get("at_most", s["runs"])
            h = f", {n * self.run_cost_s / 3600.0:.3g} CPU-h" if math.isfinite(self.run_cost_s) else ""
            out.append(f"plan:   {s['stage']}: {'up to ' if 'at_most' in s else ''}{n} runs{h} ({s['what']})")
        total = f"{self.cpu_h:.3g} CPU-h" if math.isfinite(self.cpu_h) else "CPU-hours unknown"
        budget = f" (budget {self.budget_cpu_h:g} CPU-h)" if self.budget_cpu_h > 0 else ""
        out.append(f"plan: in all up to {self.runs} runs, {total}{budget}")
        return out

    def to_dict(self) -> dict[str, Any]:
        """The record's ``plan`` entry."""
        return {"replicates": self.replicates, "deterministic": self.deterministic, "sd": self.sd,
                "sd_from": self.sd_from, "relevant_effect": self.effect, "effect_from": self.effect_from,
                "power_plan": self.power, "stages": list(self.stages), "runs": self.runs,
                "run_cost_s": self.run_cost_s, "cost_from": self.cost_from, "cpu_h": self.cpu_h,
                "budget_cpu_h": self.budget_cpu_h, "rule": self.rule}


def relevant_effect_of(cal, target) -> tuple[float, str]:
    """The effect that matters: ``calibration.relevant_effect``, else 10 % of ``|target value|``."""
    if cal.relevant_effect > 0:
        return float(cal.relevant_effect), "calibration.relevant_effect"
    if target.value != 0:
        return 0.1 * abs(float(target.value)), "10 % of |target value| (default)"
    s = abs(target.value) * target.cv_percent / 100.0
    if s > 0:
        return s, "the target's sd (target value 0)"
    raise ValueError("the target value is 0 and has no cv: set calibration.relevant_effect")


def _pilot_sd(values: Sequence[float]) -> tuple[float | None, bool]:
    y = np.asarray(values, float)
    if y.size < 2:
        return None, False
    if np.ptp(y) == 0.0:
        return 0.0, True
    return float(y.std(ddof=1)), False


def sd_upper_bound(sd: float, n: int, level: float = PILOT_SD_LEVEL, df: int | None = None) -> float:
    """One-sided ``level`` upper confidence bound of a normal sd estimated from ``n`` runs (chi-square, n-1 df).

    Planning from the point estimate of a 4-run pilot under-plans about half the time (its sd is
    uncertain by a factor of ~2 either way); the bound under-plans with probability ``1 - level``.
    ``df`` overrides the degrees of freedom (a pooled sd over several points has ``sum(n_i - 1)``).
    """
    df = n - 1 if df is None else int(df)
    return float(sd * math.sqrt(df / stats.chi2.ppf(1.0 - level, df)))


def _cap(cal) -> int:
    """The most seeds a point gets: ``max_replicates``, else ``replicates``."""
    return cal.max_replicates or cal.replicates


def _power_plan(sc, effect: float, sd: float, max_replicates: int | None = None):
    """:func:`barleydem.inference.replicates_for_power` for the scenario's screening design and cap
    (``max_replicates``, default the scenario's)."""
    cal = sc.calibration
    cap = max(_cap(cal), 2) if max_replicates is None else max_replicates
    return inference.replicates_for_power(effect, sd, cal.pb_runs, len(sc.factors), cal.alpha, POWER,
                                          cal.multiplicity, max_replicates=cap)


def pooled_point_sd(point_means: Sequence[tuple[float, float, int]]) -> tuple[float, int]:
    """(sd, df) pooled over design points from their (mean, sd, n): ``sum((n_i - 1) s_i^2) / sum(n_i - 1)``."""
    rows = [(sd, n) for _, sd, n in point_means if n > 1 and math.isfinite(sd)]
    df = int(sum(n - 1 for _, n in rows))
    if df == 0:
        return math.nan, 0
    return float(math.sqrt(sum((n - 1) * sd * sd for sd, n in rows) / df)), df


def topup(sc, pooled_sd: float, df: int, current: int) -> tuple[int, str]:
    """Seeds per screening point after its planned seeds ran, from the pooled sd of its replicates.

    Parameters
    ----------
    sc : barleydem.scenario.Scenario
    pooled_sd : float
        The seed sd pooled over the stage's points (pilot centre runs included).
    df : int
        Its degrees of freedom, ``sum(n_i - 1)``.
    current : int
        Seeds per point already run.

    Returns
    -------
    (int, str)
        The seeds per point the pooled sd asks for (at least 2, at most ``max_replicates``; the
        screening tops its points up to it when that is more than they have) and the rule in words.
    """
    cap = _cap(sc.calibration)
    if not (df >= 2 and math.isfinite(pooled_sd) and pooled_sd > 0):
        return current, f"no pooled seed sd (df {df}): the {current} seeds per point stand"
    effect, _ = relevant_effect_of(sc.calibration, sc.target)
    bound = sd_upper_bound(pooled_sd, 0, df=df)
    rp = _power_plan(sc, effect, bound)
    r = max(2, min(int(rp.replicates), int(cap)))
    rule = (f"pooled seed sd {pooled_sd:.4g} ({df} df, {100 * PILOT_SD_LEVEL:.0f} % upper bound {bound:.4g}) "
            f"asks for {rp.replicates} seeds per point for power {POWER:g} at {effect:.4g}"
            + (f" (capped by max_replicates = {cap}: power {rp.power:.2f})" if rp.capped else ""))
    return r, rule


#: the most seeds per point :func:`seeds_needed` looks for before it says "more than"
SEEDS_NEEDED_MAX = 5000


def seeds_needed(sc, sd: float, run_cost_s: float) -> tuple[int | None, str]:
    """What screening the relevant effect would take at seed sd ``sd``: seeds per point for power
    0.8 (no cap; None when more than :data:`SEEDS_NEEDED_MAX` or no sd) and, in words, with the
    screening's runs and their engine CPU-hours at ``run_cost_s`` a run.

    For a campaign that stopped because no effect could be told from its noise: a user sees whether
    more seeds are the way out, or a less noisy response (or scenario) is.
    """
    cal = sc.calibration
    effect, effect_from = relevant_effect_of(cal, sc.target)
    if not (math.isfinite(sd) and sd > 0 and effect > 0):
        return None, ""
    rp = _power_plan(sc, effect, sd, max_replicates=SEEDS_NEEDED_MAX)
    if rp.capped:
        return None, (f"at this sd, an effect of {effect:.4g} ({effect_from}) needs more than {SEEDS_NEEDED_MAX} "
                      f"seeds per point for power {POWER:g}")
    runs = rp.replicates * cal.pb_runs + max(cal.pb_centers, 1)        # the centre runs are the pilot
    cost = (f", about {runs * run_cost_s / 3600.0:.3g} CPU-h of engine time at {run_cost_s:.3g} CPU-s a run"
            if math.isfinite(run_cost_s) and run_cost_s > 0 else "")
    return rp.replicates, (f"at this sd, an effect of {effect:.4g} ({effect_from}) needs {rp.replicates} seeds per "
                           f"point for power {POWER:g}: {runs} screening runs{cost}")


def plan_campaign(sc, pilot_values: Sequence[float] = (), pilot_cpu_s: Sequence[float] = (),
                  bbd_points: int | None = None, deterministic: bool | None = None) -> CampaignPlan:
    """Seeds per point and runs per stage for scenario ``sc``.

    Parameters
    ----------
    sc : barleydem.scenario.Scenario
    pilot_values : sequence of float
        Responses of the pilot's centre runs (empty before they ran).
    pilot_cpu_s : sequence of float
        Their engine CPU seconds (the cost of a run when ``machine.run_cost_s`` is 0).
    bbd_points : int, optional
        Points of one response-surface design (default: the design for all factors).
    deterministic : bool, optional
        What the scenario declares (``calibration.deterministic`` yes / no); None: decided from
        the pilot (identical centre runs mean deterministic).

    Returns
    -------
    CampaignPlan
    """
    cal, tgt = sc.calibration, sc.target
    cap = _cap(cal)
    effect, effect_from = relevant_effect_of(cal, tgt)
    sd, det = _pilot_sd(pilot_values)
    if deterministic is not None:
        det = deterministic
        if det:
            sd = 0.0
    sd_from = f"the pilot: {len(pilot_values)} centre runs"
    if sd is not None and sd > 0 and not det:
        sd_point, sd = sd, sd_upper_bound(sd, len(pilot_values))
        sd_from = (f"the pilot's {100 * PILOT_SD_LEVEL:.0f} % upper confidence bound ({len(pilot_values)} centre "
                   f"runs, sd {sd_point:.4g})")
    if sd is None and cal.seed_sd > 0:
        sd, sd_from = float(cal.seed_sd), "calibration.seed_sd (a prior; no pilot yet)"
    power = None
    if det:
        r, rule = 1, ("the pilot's centre runs were identical: the response is deterministic here, so one run "
                      "per point (repeats would be copies)")
    elif sd is None:
        r, rule, sd_from = cap, (f"no seed sd known (no pilot runs and no seed_sd): calibration.replicates "
                                 f"= {cap} seeds per point, power not planned"), "none"
        sd = math.nan
    else:
        rp = _power_plan(sc, effect, sd)
        r, power = rp.replicates, _plan_dict(rp)
        rule = rp.rule + (f" (capped by max_replicates = {cap}: the power reached is {rp.power:.2f})"
                          if rp.capped else "")
    stages = _stages(sc, r, det, bbd_points)
    cost, cost_from = math.nan, "unknown"
    if sc.machine.run_cost_s > 0:
        cost, cost_from = float(sc.machine.run_cost_s), "machine.run_cost_s"
    elif len(pilot_cpu_s) and np.all(np.isfinite(pilot_cpu_s)):
        cost, cost_from = float(np.mean(pilot_cpu_s)), f"the pilot's mean engine CPU over {len(pilot_cpu_s)} runs"
    return CampaignPlan(int(r), bool(det), float(sd), sd_from, float(effect), effect_from, power, stages,
                        cost, cost_from, float(sc.machine.budget_cpu_h), rule)


def _plan_dict(rp) -> dict[str, Any]:
    return {"replicates": rp.replicates, "power": rp.power, "effect": rp.effect, "sd": rp.sd,
            "alpha_per_test": rp.alpha_per_test, "target_power": rp.target_power, "n_runs": rp.n_runs,
            "df_resid": rp.df_resid, "capped": bool(rp.capped), "rule": rp.rule}


def _stages(sc, r: int, det: bool, bbd_points: int | None) -> list[dict[str, Any]]:
    cal = sc.calibration
    k = len(sc.factors)
    centres = 1 if det else cal.bbd_centers
    if bbd_points is None:
        D, _ = rsm_design(k, centres)
        bbd_points = D.shape[0]
    verify = (cal.verify_runs | 1) if det else cal.verify_runs   # nearby parameter sets, an odd count (roughness)
    return [
        {"stage": "pilot", "runs": cal.pb_centers, "what": f"{cal.pb_centers} seeds at the screening box centre"},
        {"stage": "pb", "runs": cal.pb_runs * r, "what": f"{cal.pb_runs} Plackett-Burman points x {r}"},
        {"stage": "path", "runs": r, "at_most": cal.path_max_steps * r,
         "what": f"1 .. {cal.path_max_steps} steps x {r}"},
        {"stage": "bbd", "runs": bbd_points * r, "at_most": (MAX_BOX_MOVES + 1) * bbd_points * r,
         "what": f"{bbd_points} points x {r} per box (all factors significant), up to {MAX_BOX_MOVES + 1} boxes"},
        {"stage": "verify", "runs": 2 * verify, "what": f"{verify} at the chosen and at the rounded point"
                                                     + (" (nearby parameter sets)" if det else "")},
    ]


def screening_extra(d, plan: CampaignPlan, z, y, alpha: float, note=None) -> dict[str, Any]:
    """Multiplicity, replicate plan, pilot and curvature of the screening stage (the record's entries).

    Parameters
    ----------
    d : barleydem.calibration.decide.ScreenDecision
    plan : CampaignPlan
    z, y : ndarray
        The screening rows (coded; centre rows all 0) and responses.
    alpha : float
    note : callable, optional
        Told the curvature statement.
    """
    extra: dict[str, Any] = {"multiplicity": d.multiplicity(alpha), "replicate_plan": replicate_plan_entry(plan),
                             "pilot": {"sd": plan.sd, "sd_from": plan.sd_from, "deterministic": plan.deterministic}}
    if np.any(np.all(z == 0, axis=1)) and not np.all(np.all(z == 0, axis=1)):
        c = inference.curvature_test(z, y, alpha)
        extra["curvature"] = {"curvature": c.curvature, "f": c.f, "p": c.p, "df_pure_error": c.df_pure_error,
                              "significant": c.significant, "statement": c.statement}
        if note is not None:
            note(f"screening: {c.statement}" + ("; the first-order path is not trusted far beyond the box: the "
                                                 "response-surface stage decides" if c.significant else ""))
    return extra


def replicate_plan_entry(plan: CampaignPlan) -> dict[str, Any]:
    """The seeds per point and the power they give at the relevant effect in this screening fit."""
    pp = plan.power or {}
    achieved = pp.get("power", math.nan)   # a deterministic response's: from its roughness (calibrate)
    return {"replicates": plan.replicates, "relevant_effect": plan.effect, "effect_from": plan.effect_from,
            "sd": plan.sd, "sd_from": plan.sd_from, "power": achieved, "target_power": 0.8,
            "capped": bool(pp.get("capped", False)) or not (plan.deterministic or plan.power),
            "rule": plan.rule}
