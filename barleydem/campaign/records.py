"""Records of a campaign's runs and stages (what :mod:`barleydem.campaign.campaign` stores and returns)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from barleydem.box import Box

__all__ = ["RunRecord", "StageResult"]


#: a repose run whose column stood in the lifted tube (``collapsed`` false in its result,
#: :func:`barleydem.responses.repose.classify_collapse`): an outcome, not an angle.  Its run is
#: counted and kept, never retried (a new seed would select heaps) and never analysed: a design
#: point's response is the mean over its collapsed runs, its collapse fraction a response of its
#: own (:meth:`StageResult.collapse_fractions`), and every stage says how many runs stood.
STANDING = "standing"

#: what a campaign does with a failed run: retry it with a new seed, drop it from the analysis, or
#: abort the stage (here, beside the records, so the CLI's option reads it without the campaign's imports)
POLICIES = ("retry", "drop", "abort")


@dataclass
class RunRecord:
    """One replicate of one design point, after its last attempt."""

    stage: str
    point: int
    replicate: int
    attempt: int
    seed: int
    run_id: str
    values: dict[str, float]            # factor id -> natural value of this run
    status: str = "pending"             # ok | standing | failed | dropped (standing: STANDING)
    cached: bool = False
    response: float = math.nan
    responses: dict[str, Any] = field(default_factory=dict)
    error_kind: str = ""
    error: str = ""
    wall_s: float = 0.0
    engine_cpu_s: float = 0.0
    failed_attempts: list[dict[str, Any]] = field(default_factory=list)
    lost: int = 0                       # resubmissions after a lost worker (not attempts: same seed)
    seed_key: int = -1                  # the point index its seed derives from (-1: its own point)


@dataclass
class StageResult:
    """What a stage ran and got.

    Attributes
    ----------
    name : str
        ``NN_kind`` (e.g. ``01_pb``), also the design CSV's stem.
    records : list of RunRecord
        One per (point, replicate), in design order.
    coded : ndarray, shape (n_points, k)
        Coded design of the stage's own factors (may be empty).
    factors : list of str
        Factor ids of ``coded``'s columns.
    low, high : ndarray
        Natural values at coded -1 / +1 of those factors.
    n_engine_runs : int
        Engine runs started in this invocation (attempts included, cached excluded).
    n_cached, n_failed, n_dropped : int
    wall_s : float
        Wall time of the stage in this invocation.
    replicates : int
        Seeds per design point.
    """

    name: str
    records: list[RunRecord]
    coded: np.ndarray
    factors: list[str]
    low: np.ndarray
    high: np.ndarray
    n_engine_runs: int = 0
    n_cached: int = 0
    n_failed: int = 0
    n_dropped: int = 0
    wall_s: float = 0.0
    replicates: int = 1

    @property
    def box(self) -> Box:
        """The stage's own factors and their natural values at coded -1 / +1."""
        return Box(tuple(self.factors), self.low, self.high)

    @property
    def n_runs(self) -> int:
        """Runs of the stage: every failed attempt plus the one with the result (cached or not).

        A dropped or failed replicate's last attempt is among its failed attempts, so it is
        counted once.
        """
        return sum(len(r.failed_attempts) + (r.status in ("ok", STANDING)) for r in self.records)

    def ok(self) -> list[RunRecord]:
        """Records with a result (a standing column's run is not one: :data:`STANDING`)."""
        return [r for r in self.records if r.status == "ok"]

    def standing(self) -> list[RunRecord]:
        """Records whose repose column stood (an outcome: counted, never analysed)."""
        return [r for r in self.records if r.status == STANDING]

    def collapse_fractions(self) -> list[float]:
        """Per design point, the fraction of its runs with a result whose column collapsed into a heap."""
        n_points = 1 + max((r.point for r in self.records), default=-1)
        out = []
        for p in range(n_points):
            ok = sum(r.point == p and r.status == "ok" for r in self.records)
            st = sum(r.point == p and r.status == STANDING for r in self.records)
            out.append(ok / (ok + st) if ok + st else math.nan)
        return out

    def long(self) -> tuple[np.ndarray, np.ndarray]:
        """(coded settings, response) of every finished replicate (one row per seed)."""
        rows = self.ok()
        z = np.array([self.coded[r.point] for r in rows]) if rows else np.empty((0, len(self.factors)))
        return z, np.array([r.response for r in rows], dtype=float)

    def seeds(self) -> list[int]:
        """The seed of every finished replicate, in the order of :meth:`long` (a shared specimen's block)."""
        return [r.seed for r in self.ok()]

    def point_means(self) -> list[tuple[float, float, int]]:
        """Per design point: (mean, sd, n) of the finished replicates (NaN when none)."""
        out = []
        n_points = 1 + max((r.point for r in self.records), default=-1)
        for p in range(n_points):
            y = np.array([r.response for r in self.records if r.point == p and r.status == "ok"])
            out.append((float(y.mean()) if y.size else math.nan,
                        float(y.std(ddof=1)) if y.size > 1 else math.nan, int(y.size)))
        return out

    def summary(self) -> dict[str, Any]:
        """Run counts (JSON-ready)."""
        out = {"runs": self.n_runs, "points": int(len({r.point for r in self.records})),
               "replicate_runs_ok": len(self.ok()), "engine_runs_this_invocation": self.n_engine_runs,
               "cached": self.n_cached, "failed": self.n_failed, "dropped": self.n_dropped,
               "wall_s": round(self.wall_s, 3)}
        standing = self.standing()
        if standing:  # repose columns that stood (absent when none did, as in every test but repose)
            out["standing"] = len(standing)
            out["collapse_fraction"] = [None if math.isnan(f) else round(f, 4) for f in self.collapse_fractions()]
        return out
