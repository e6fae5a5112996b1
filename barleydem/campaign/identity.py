"""What identifies a campaign and its runs: the scenario's hash, derived seeds, parameter limits.

Imported by :mod:`barleydem.campaign.campaign` (and re-exported there for older callers).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from typing import Any

from barleydem.scenario import calibration_dict

__all__ = ["scenario_dict", "scenario_hash", "derive_seed", "param_limits"]


def scenario_dict(sc) -> dict[str, Any]:
    """The parts of a scenario that determine the campaign's runs and decisions.

    The machine section (time limit, executable) and the file name are left out: they
    do not change a result (the engine version is part of every run id anyway).
    """
    def plain(v):
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v

    return {
        "name": sc.name, "test": sc.test,
        "params": {k: plain(v) for k, v in dataclasses.asdict(sc.params).items()},
        "factors": [dataclasses.asdict(f) for f in sc.factors],
        "target": None if sc.target is None else {k: plain(v) for k, v in dataclasses.asdict(sc.target).items()},
        "calibration": {k: plain(v) for k, v in calibration_dict(sc.calibration).items()},
    }


def scenario_hash(sc) -> str:
    """SHA-256 (16 hex digits) of the canonical JSON of :func:`scenario_dict`."""
    text = json.dumps(scenario_dict(sc), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def derive_seed(stage: str, point: int, replicate: int, attempt: int = 0) -> int:
    """Deterministic engine seed of one replicate run, in ``[1, 2**31 - 2]``.

    Parameters
    ----------
    stage : str
        Stage name (e.g. ``"01_pb"``); different stages never share seeds.
    point, replicate, attempt : int
        0-based design point, seed replicate and retry attempt.
    """
    h = hashlib.sha256(f"barleydem:{stage}:{point}:{replicate}:{attempt}".encode()).digest()
    return 1 + int.from_bytes(h[:8], "big") % (2**31 - 2)


def param_limits(sc, name: str) -> tuple[float, float]:
    """Allowed range ``(lo, hi)`` of parameter ``name`` (field metadata; +-inf when open)."""
    for f in dataclasses.fields(type(sc.params)):
        if f.name == name:
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            return (-math.inf if lo is None else float(lo), math.inf if hi is None else float(hi))
    raise KeyError(name)
