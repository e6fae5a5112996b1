"""No run that measures nothing: is the response deterministic, and how many replicates a point needs.

A model without seeded randomness (the bend stem with ``jitter_mm = 0``) gives the same value
for every seed, so a second replicate of a point (a Box-Behnken centre, a verification seed)
repeats the first.  The scenario may say so (``calibration.deterministic = "yes"``) or deny it
(``"no"``); with ``"auto"`` the first point run with several seeds decides: identical values
(exactly) mean deterministic, any difference means noisy.  Until then the configured counts
are used.  :meth:`Determinism.to_dict` is what ``calibration.json`` records (only when the
response is deterministic or the question was asked, so noisy campaigns' records are unchanged).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Determinism"]


@dataclass
class Determinism:
    """What is known about the response's seed-to-seed variability in one campaign."""

    declared: str = "auto"                  # the scenario's calibration.deterministic
    detected: bool | None = None            # None until a point had several seeds
    evidence: str = ""
    saved: list[dict[str, Any]] = field(default_factory=list)
    #: a deterministic response's measured roughness (:func:`barleydem.calibration.roughness.measure`), else None
    roughness: dict[str, Any] | None = None

    def noise(self) -> tuple[float | None, int | None]:
        """(sd, df) of the measured roughness, (None, None) when none was measured."""
        r = self.roughness or {}
        sd = r.get("sd")
        return (float(sd), int(r.get("df") or 0)) if sd is not None and sd == sd else (None, None)

    @property
    def deterministic(self) -> bool:
        """True when the scenario says so, or (auto) the first repeats agreed exactly."""
        if self.declared == "yes":
            return True
        if self.declared == "no":
            return False
        return bool(self.detected)

    def replicates(self, n: int, where: str) -> int:
        """Runs for a point that would get ``n`` seeds: 1 when deterministic (the saving is recorded)."""
        if n > 1 and self.deterministic:
            self.saved.append({"where": where, "configured": int(n), "run": 1})
            return 1
        return int(n)

    def observe(self, stage) -> None:
        """Decide (auto) from a stage's first point with several finished seeds, or several identical points."""
        if self.declared != "auto" or self.detected is not None:
            return
        groups: dict[tuple, list[float]] = {}
        for run in stage.ok():
            groups.setdefault(tuple(np.round(stage.coded[run.point], 12)), []).append(run.response)
        for key, ys in groups.items():
            if len(ys) > 1:
                same = float(np.ptp(ys)) == 0.0
                self.detected = same
                self.evidence = (f"{stage.name}: {len(ys)} runs at one point gave "
                                 + ("identical values" if same else f"values spread over {np.ptp(ys):.4g}"))
                return

    def to_dict(self) -> dict[str, Any] | None:
        """The JSON form, or None when nothing was declared or found deterministic (noisy, auto)."""
        if self.declared == "auto" and not self.detected:
            return None
        out = {"declared": self.declared, "deterministic": self.deterministic,
               "detected": self.detected, "evidence": self.evidence, "replicates_saved": list(self.saved)}
        if self.roughness is not None:
            out["roughness"] = dict(self.roughness)
        return out
