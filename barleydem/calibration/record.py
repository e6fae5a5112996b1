"""The typed record of a calibration: one dataclass per stage, one writer of ``calibration.json``.

:func:`barleydem.calibration.study.run_calibration` fills a :class:`CalibrationRecord` stage by
stage; :meth:`CalibrationRecord.to_dict` is the content of ``calibration.json`` (written
only by :meth:`CalibrationRecord.write`); :mod:`barleydem.calibration.report` reads the typed record.
:func:`barleydem.calibration.record_load.load_record` reads a finished campaign folder back into the same record (the
fits are refitted from the stage designs and the runs' ``result.json``), which is what
``barleydem report CAMPAIGN`` draws from.

Numbers that are not finite are written as ``null`` (and read back as NaN).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from barleydem.box import Box

#: statuses of a campaign that offered a verified parameter set, by what its verification showed:
#: equivalence to the target within the relevance margin, or only consistency with it
CALIBRATED_STATUSES = ("calibrated_equivalent", "calibrated_consistent")
#: ... and every status with an offered parameter set (``not_equivalent``: its verification differs
#: from the target and is not shown within the margin)
ANSWER_STATUSES = (*CALIBRATED_STATUSES, "not_equivalent")

__all__ = ["Screening", "PathPoint", "SteepestPath", "SurfaceStage", "Choice", "Verification", "RefineStep",
           "Refinement", "Totals", "CalibrationRecord", "RecordError", "num"]


class RecordError(ValueError):
    """A campaign folder does not hold a finished calibration."""


def num(v) -> float | None:
    """A finite float, or None (for JSON)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _nan(v) -> float:
    return math.nan if v is None else float(v)


def _optional(d: dict[str, Any], **items: Any) -> dict[str, Any]:
    """``d`` plus the items whose value is not None."""
    d.update({k: v for k, v in items.items() if v is not None})
    return d


# ------------------------------------------------------------------ stages
#: the screening stage's entries on its multiplicity control, replicate plan, pilot and curvature
SCREENING_EXTRA = ("multiplicity", "replicate_plan", "pilot", "curvature")


@dataclass
class Screening:
    """The Plackett-Burman stage: effects, p-values, noise and what the box can reach."""

    stage: str
    design: str
    effects: dict[str, float]
    p: dict[str, float]
    seed_sd: float
    seed_sd_from: str
    threshold: float
    alpha: float
    significant: list[str]
    runs: int
    fit: Any = None                                   # SurfaceFit (not in the JSON)
    predicted_box_range: list[float] | None = None
    steps_needed: float | None = None
    #: multiplicity, replicate_plan, pilot, curvature (JSON-ready dicts; ``barleydem.calibration.study``)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        d = {**self.extra, "stage": self.stage, "design": self.design, "effects": {f: num(v) for f, v in self.effects.items()},
             "p": {f: num(v) for f, v in self.p.items()}, "seed_sd": num(self.seed_sd),
             "seed_sd_from": self.seed_sd_from, "smallest_detectable_effect": num(self.threshold),
             "alpha": self.alpha, "significant": list(self.significant), "runs": self.runs}
        return _optional(d, predicted_box_range=None if self.predicted_box_range is None
                         else [num(v) for v in self.predicted_box_range],
                         steps_needed=None if self.steps_needed is None else num(self.steps_needed))

    @classmethod
    def from_dict(cls, d: dict[str, Any], fit=None) -> "Screening":
        """Read back the JSON form."""
        return cls(d["stage"], d["design"], {k: _nan(v) for k, v in d["effects"].items()},
                   {k: _nan(v) for k, v in d["p"].items()}, _nan(d["seed_sd"]), d["seed_sd_from"],
                   _nan(d["smallest_detectable_effect"]), d["alpha"], list(d["significant"]), d["runs"], fit,
                   d.get("predicted_box_range"), d.get("steps_needed"),
                   {k: d[k] for k in SCREENING_EXTRA if k in d})


@dataclass
class PathPoint:
    """One point of the steepest path: its coded and natural settings and the replicate mean."""

    step: int
    coded: list[float]
    values: dict[str, float]
    mean: float
    sd: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        return {"step": self.step, "coded": list(self.coded), **self.values, "mean": self.mean,
                "sd": num(self.sd), "n": self.n}

    @classmethod
    def from_dict(cls, d: dict[str, Any], factors: list[str]) -> "PathPoint":
        """Read back the JSON form."""
        return cls(d["step"], d["coded"], {f: d[f] for f in factors}, _nan(d["mean"]), _nan(d["sd"]), d["n"])


@dataclass
class SteepestPath:
    """The steepest ascent / descent stage."""

    stage: str
    direction: str
    step_coded: float
    coef_coded: dict[str, float]
    fixed: dict[str, float]
    points: list[PathPoint] = field(default_factory=list)
    runs: int | None = None
    bounded: dict[str, Any] | None = None             # the bounded path's status, statement, held factors

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        d = {"stage": self.stage, "direction": self.direction, "step_coded": self.step_coded,
             "coef_coded": dict(self.coef_coded), "fixed": dict(self.fixed),
             "points": [p.to_dict() for p in self.points]}
        return _optional(d, runs=self.runs, bounded=self.bounded)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "SteepestPath":
        """Read back the JSON form."""
        sig = list(d["coef_coded"])
        return cls(d["stage"], d["direction"], d["step_coded"], dict(d["coef_coded"]), dict(d["fixed"]),
                   [PathPoint.from_dict(p, sig) for p in d["points"]], d.get("runs"), d.get("bounded"))


@dataclass
class SurfaceStage:
    """One response-surface stage (Box-Behnken or its 1- and 2-factor stand-ins) on one box."""

    stage: str
    design: str
    box: Box
    full: Any                                          # SurfaceFit
    reduced: Any                                       # SurfaceFit
    runs: int
    centre_from_path_step: int | None = None
    extrapolated_neighbour: bool | None = None
    lack_of_fit_note: str | None = None
    solution: Any = None                               # TargetSolution, once solved (not in the JSON)
    optimisation: dict[str, Any] | None = None         # its JSON summary
    point: np.ndarray | None = None                    # the chosen point, coded (when reachable)
    extra: dict[str, Any] = field(default_factory=dict)  # variance_check, selection (JSON-ready)
    packings: Any = None                               # seed of every row when packings are shared (not in the JSON)
    robust: str | None = None                          # "hc3" when the reduction used HC3 errors (not in the JSON)

    def solved(self, sol) -> None:
        """Attach the target solution of the reduced model."""
        self.solution = sol
        self.optimisation = {"status": sol.status, "message": sol.message,
                             "box_min": num(sol.box_min), "box_max": num(sol.box_max)}
        self.point = None if sol.point_coded is None else np.asarray(sol.point_coded, float)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        d = {"stage": self.stage, "design": self.design, "box": self.box.bounds(),
             "centre_from_path_step": self.centre_from_path_step,
             "extrapolated_neighbour": self.extrapolated_neighbour,
             "seed_sd": num(self.full.pure_error_sd), "r2": num(self.full.r2),
             "reduced_terms": list(self.reduced.terms), "dropped": list(self.reduced.dropped), "runs": self.runs,
             **self.extra}
        return _optional(d, lack_of_fit_note=self.lack_of_fit_note, optimisation=self.optimisation)


@dataclass
class Choice:
    """The chosen and the rounded parameter set and the solution set around them."""

    chosen: dict[str, float]
    rounded: dict[str, float]
    rounded_in_box: bool
    predicted: dict[str, float | None]
    solution_set: dict[str, Any]
    message: str
    params_chosen: dict[str, Any]
    params_rounded: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        return {"chosen": self.chosen, "rounded": self.rounded, "rounded_in_box": self.rounded_in_box,
                "predicted": self.predicted, "solution_set": self.solution_set,
                "optimisation_message": self.message, "params_chosen": self.params_chosen,
                "params_rounded": self.params_rounded}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Choice":
        """Read back the JSON form."""
        return cls(d["chosen"], d["rounded"], d["rounded_in_box"], d["predicted"], d["solution_set"],
                   d["optimisation_message"], d["params_chosen"], d["params_rounded"])


@dataclass
class Verification:
    """New seeds at one point: the statistics against the physical scatter."""

    stage: str
    runs: int
    stats: dict[str, Any]                             # :func:`barleydem.calibration.study.verification_stats`

    @property
    def values(self) -> list[float]:
        """The responses of the verification runs."""
        return list(self.stats["values"])

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        return {**self.stats, "stage": self.stage, "runs": self.runs}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Verification":
        """Read back the JSON form."""
        stats = {k: (_nan(v) if k in ("mean", "sd", "rel_error", "rel_error_percent") else v)
                 for k, v in d.items() if k not in ("stage", "runs")}
        return cls(d["stage"], d["runs"], stats)


@dataclass
class RefineStep:
    """One refinement: the corrected point and its new verification (:mod:`barleydem.calibration.refine`)."""

    step: int
    stage: str
    point: dict[str, float]
    predicted: float                                  # corrected surface's prediction at the point
    slope: float                                      # measured / predicted change (secant; 1 = offset only)
    stats: dict[str, Any]                             # verification_stats of the new runs
    met: bool

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        return {"step": self.step, "stage": self.stage, "point": dict(self.point), "predicted": num(self.predicted),
                "slope": num(self.slope), "verification": self.stats, "met": self.met}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RefineStep":
        """Read back the JSON form."""
        return cls(d["step"], d["stage"], dict(d["point"]), _nan(d["predicted"]), _nan(d["slope"]),
                   dict(d["verification"]), bool(d["met"]))


@dataclass
class Refinement:
    """Refinement after a verification that missed the target by more than the tolerance."""

    of: str                                           # the verification refined ("chosen")
    tolerance: float                                  # allowed |mean - target|, response units
    tolerance_from: str
    max_steps: int
    initial: dict[str, Any]                           # point and miss of the first verification
    steps: list[RefineStep] = field(default_factory=list)
    status: str = "running"                           # met | not_met | disabled
    params: dict[str, Any] | None = None              # full parameter set of the final point

    @property
    def final(self) -> RefineStep | None:
        """The last refinement step (None when none ran)."""
        return self.steps[-1] if self.steps else None

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        return _optional({"of": self.of, "tolerance": num(self.tolerance), "tolerance_from": self.tolerance_from,
                          "max_steps": self.max_steps, "initial": self.initial,
                          "steps": [s.to_dict() for s in self.steps], "status": self.status}, params=self.params)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Refinement":
        """Read back the JSON form."""
        return cls(d["of"], _nan(d["tolerance"]), d["tolerance_from"], d["max_steps"], d["initial"],
                   [RefineStep.from_dict(s) for s in d["steps"]], d["status"], d.get("params"))


@dataclass
class Totals:
    """Run counts, failures and times of the campaign."""

    run_counts: dict[str, int]
    stage_summaries: dict[str, dict[str, Any]]
    failures: dict[str, Any]
    wall_s: float
    engine_wall_s_total: float
    engine_cpu_s_total: float
    engine_runs_this_invocation: int
    active_wall_s: float = math.nan                   # :meth:`Campaign.active_wall_s`, every invocation

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as in ``calibration.json``)."""
        return {"run_counts": self.run_counts, "runs_total": int(sum(self.run_counts.values())),
                "stage_summaries": self.stage_summaries, "failures": self.failures, "wall_s": self.wall_s,
                "engine_wall_s_total": self.engine_wall_s_total, "engine_cpu_s_total": self.engine_cpu_s_total,
                "engine_runs_this_invocation": self.engine_runs_this_invocation,
                "active_wall_s": None if math.isnan(self.active_wall_s) else self.active_wall_s}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Totals":
        """Read back the JSON form."""
        aw = d.get("active_wall_s")
        return cls(d["run_counts"], d["stage_summaries"], d["failures"], d["wall_s"], d["engine_wall_s_total"],
                   d["engine_cpu_s_total"], d["engine_runs_this_invocation"], math.nan if aw is None else float(aw))


# ------------------------------------------------------------------ the record
@dataclass
class CalibrationRecord:
    """Everything a calibration decided and measured (the content of ``calibration.json``)."""

    scenario: dict[str, Any]
    target: dict[str, Any]
    factors: dict[str, dict[str, Any]]
    settings: dict[str, Any]
    failure_policy: dict[str, Any]
    contacts: dict[str, Any] | None = None
    status: str = "running"
    message: str = ""
    messages: list[str] = field(default_factory=list)
    significant: list[str] = field(default_factory=list)
    fixed: dict[str, float] = field(default_factory=dict)
    screening: Screening | None = None
    path: SteepestPath | None = None
    surfaces: list[SurfaceStage] | None = None
    choice: Choice | None = None
    verification: dict[str, Verification] | None = None
    totals: Totals | None = None
    refinement: Refinement | None = None
    determinism: dict[str, Any] | None = None
    adaptive: Any = None                              # barleydem.calibration.adaptive_record.AdaptiveStage
    plan: dict[str, Any] | None = None                # barleydem.calibration.plan.CampaignPlan.to_dict
    uncertainty: dict[str, Any] | None = None         # barleydem.calibration.decide.answer_uncertainty
    replicates: int = 1                                # planned seeds per design point
    deterministic: bool = False                        # the pilot's centre runs were identical

    @property
    def run_counts(self) -> dict[str, int]:
        """Runs per stage (empty before the totals are known)."""
        return self.totals.run_counts if self.totals else {}

    def anova(self) -> dict[str, Any]:
        """Every stage's ANOVA (``SurfaceFit.to_dict``), keyed ``pb`` and ``NN_bbd_full|reduced``."""
        out = {}
        if self.screening is not None and self.screening.fit is not None:
            out["pb"] = self.screening.fit.to_dict()
        for s in self.surfaces or []:
            out[f"{s.stage}_full"] = s.full.to_dict()
            out[f"{s.stage}_reduced"] = s.reduced.to_dict()
        return out

    def to_dict(self) -> dict[str, Any]:
        """The content of ``calibration.json``."""
        stages: dict[str, Any] = {}
        if self.screening is not None:
            stages["pb"] = self.screening.to_dict()
        if self.path is not None:
            stages["path"] = self.path.to_dict()
        if self.surfaces is not None:
            stages["bbd"] = [s.to_dict() for s in self.surfaces]
        d = {"scenario": self.scenario, "status": self.status, "message": self.message,
             "messages": list(self.messages), "target": self.target, "factors": self.factors,
             "calibration_settings": self.settings, "failure_policy": self.failure_policy,
             "significant": list(self.significant), "fixed": dict(self.fixed), "stages": stages,
             "anova": self.anova()}
        if self.contacts:
            d["contacts"] = self.contacts
        if self.plan is not None:
            d["plan"] = self.plan
        if self.choice is not None:
            d.update(self.choice.to_dict())
        if self.uncertainty is not None:
            d["uncertainty"] = self.uncertainty
        if self.verification is not None:
            d["verification"] = {k: v.to_dict() for k, v in self.verification.items()}
        if self.adaptive is not None:
            d.update(self.adaptive.to_dict())
        if self.refinement is not None:
            d["refinement"] = self.refinement.to_dict()
        if self.determinism:
            d["determinism"] = self.determinism
        if self.totals is not None:
            d.update(self.totals.to_dict())
        return d

    def write(self, path: Path | str) -> Path:
        """Write ``calibration.json`` atomically (non-finite numbers as null): its one writer."""
        from barleydem.runner import write_json_atomic

        write_json_atomic(Path(path), _clean(self.to_dict()))
        return Path(path)


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return num(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    return o
