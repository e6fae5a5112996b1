"""Why a run failed: the typed errors of the engines and of the virtual tests' results.

Each error class names the ``kind`` of failure a run's ``FAILED.json`` records and a
campaign's failure policy reads (:mod:`barleydem.campaign.batch`).  The kinds are declared
here, once, as a class keyword (``class LostAtoms(EngineError, kind="lost_atoms")``); the
engines (:mod:`barleydem.engines.base`), the virtual tests (:mod:`barleydem.virtual.base`) and
the runner (:mod:`barleydem.runner`) raise these classes and re-export the ones they raise,
under the names they always had.  Imports nothing of barleydem, so every one of them can
import it without a cycle.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["RunFailure", "EngineError", "EngineNotFound", "EngineTimeout", "EngineFailed", "LostAtoms",
           "ResultError", "BadOutput", "BadDump", "NonFiniteResponse"]


class RunFailure(RuntimeError):
    """A run failed in a way its ``FAILED.json`` records; ``kind`` names the way.

    A subclass states its kind as a class keyword; one without inherits its parent's.
    """

    kind = "run_failure"

    def __init_subclass__(cls, kind: str | None = None, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if kind is not None:
            cls.kind = kind


class EngineError(RunFailure, kind="engine_error"):
    """An engine run failed; carries the run folder and the tail of its log."""

    def __init__(self, message: str, run_dir: Path | str | None = None, log_tail: str = "") -> None:
        self.run_dir = str(run_dir) if run_dir is not None else None
        self.log_tail = log_tail
        self.message = message
        where = f" (run folder {self.run_dir})" if self.run_dir else ""
        super().__init__(f"{message}{where}")

    def to_dict(self) -> dict:
        """A JSON-able record of the failure (for ``FAILED.json``)."""
        return {"kind": self.kind, "message": self.message, "run_dir": self.run_dir, "log_tail": self.log_tail}


class EngineNotFound(EngineError, kind="engine_not_found"):
    """The engine executable is not installed or not on PATH."""


class EngineTimeout(EngineError, kind="timeout"):
    """The run exceeded its wall-time limit and was killed."""


class EngineFailed(EngineError, kind="engine_failed"):
    """Non-zero exit or an ``ERROR`` line in the log."""


class LostAtoms(EngineError, kind="lost_atoms"):
    """Particles (or bonds) were lost from the simulation box."""


class ResultError(RunFailure, kind="result_error"):
    """A finished engine run did not produce a readable, consistent result."""


class BadOutput(ResultError, kind="bad_output"):
    """Reading a run's outputs failed on their content (an inf or NaN where a number belongs...)."""


class BadDump(ResultError, kind="bad_dump"):
    """A dump the test reads is missing, empty or truncated."""


class NonFiniteResponse(ResultError, kind="nonfinite_response"):
    """The scenario's target response of a run is NaN or infinite."""
