"""The adaptive method's part of the typed calibration record (beside :mod:`barleydem.calibration.record`).

:class:`AdaptiveStage` holds what :func:`barleydem.calibration.adaptive.run_adaptive` decided: the factors,
the start design, every surrogate step (where, why, how sure), the noise model, why it stopped,
the chosen point and the solution set.  Its :meth:`AdaptiveStage.to_dict` adds the top-level keys
``method``, ``chosen``, ``predicted``, ``params_chosen``, ``solution_set`` and ``adaptive`` to
``calibration.json`` (through :meth:`barleydem.calibration.record.CalibrationRecord.to_dict`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["AdaptiveStep", "AdaptiveStage"]


@dataclass
class AdaptiveStep:
    """One surrogate-chosen run: the point, what the surrogate expected there, and what came out."""

    step: int
    point: dict[str, float]
    coded: list[float]
    p_in: float
    predicted: float
    predicted_sd: float
    rule: str
    mean: float | None = None
    n: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return {"step": self.step, "point": dict(self.point), "coded": list(self.coded), "p_in": self.p_in,
                "predicted": self.predicted, "predicted_sd": self.predicted_sd, "rule": self.rule,
                "mean": self.mean, "n": self.n}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "AdaptiveStep":
        """Read back the JSON form."""
        return cls(d["step"], dict(d["point"]), list(d["coded"]), d["p_in"], d["predicted"], d["predicted_sd"],
                   d["rule"], d.get("mean"), d.get("n", 0))


@dataclass
class AdaptiveStage:
    """The adaptive (Gaussian-process) calibration of a record."""

    factors: list[str]
    factors_from: str
    box: dict[str, list[float]]
    fixed: dict[str, float]
    start: dict[str, Any]
    band_tolerance: float
    tolerance_from: str
    noise: dict[str, Any] = field(default_factory=dict)
    steps: list[AdaptiveStep] = field(default_factory=list)
    stop: dict[str, Any] = field(default_factory=dict)
    kernel: str = ""
    chosen: dict[str, float] | None = None
    predicted: dict[str, float] | None = None
    params_chosen: dict[str, Any] | None = None
    solution_set: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The top-level keys this stage adds to ``calibration.json``."""
        d: dict[str, Any] = {"method": "adaptive", "adaptive": {
            "factors": list(self.factors), "factors_from": self.factors_from, "box": self.box,
            "fixed": dict(self.fixed), "start": self.start, "band_tolerance": self.band_tolerance,
            "tolerance_from": self.tolerance_from, "noise": self.noise,
            "steps": [s.to_dict() for s in self.steps], "stop": self.stop, "kernel": self.kernel}}
        if self.chosen is not None:
            d.update(chosen=self.chosen, predicted=self.predicted, params_chosen=self.params_chosen)
        if self.solution_set is not None:
            d["solution_set"] = self.solution_set
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "AdaptiveStage":
        """Read back from the whole ``calibration.json`` dict."""
        a = d["adaptive"]
        return cls(list(a["factors"]), a["factors_from"], a["box"], dict(a["fixed"]), a["start"],
                   a["band_tolerance"], a["tolerance_from"], a.get("noise", {}),
                   [AdaptiveStep.from_dict(s) for s in a.get("steps", [])], a.get("stop", {}), a.get("kernel", ""),
                   d.get("chosen"), d.get("predicted"), d.get("params_chosen"), d.get("solution_set"))
