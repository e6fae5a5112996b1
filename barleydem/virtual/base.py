"""The virtual-test protocol (what to run), separate from the engines (where to run it)."""
from __future__ import annotations

import hashlib
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..failures import ResultError
from ..paths import TEMPLATE_DIR


@dataclass(frozen=True)
class Prerequisite:
    """A run another run starts from: same seed, same engine, same run root.

    The runner runs it first (once, under a lock, reusing a finished one), records its
    run id in the dependent run's spec (so the dependent's id changes with it), and links
    ``files`` from its folder into the dependent run's folder.
    """

    test: str
    params: Any
    files: tuple[str, ...] = ()


class VirtualTest(ABC):
    """A virtual test: parameters -> engine input files; run folder -> responses."""

    name: str = ""
    engine: str = ""
    templates: tuple[str, ...] = ()
    Params: type = object
    RESPONSES: tuple[str, ...] = ()
    #: files of a run folder that later runs start from (linked into theirs as a prerequisite's
    #: files); ``barleydem store pack`` packs them whether or not a link to them is left
    shared_outputs: tuple[str, ...] = ()
    #: ``barleydem calibrate`` mode ("rigid" / "flexible") that accepts this test besides the
    #: mode's own test (repose / bend); empty for none
    calibration_mode: str = ""

    def template_hash(self) -> str:
        """Hash of every template this test renders (part of each run id)."""
        h = hashlib.sha256()
        for t in self.templates:
            h.update(t.encode())
            h.update((TEMPLATE_DIR / t).read_bytes())
        return h.hexdigest()[:16]

    def prerequisites(self, params: Any) -> tuple[Prerequisite, ...]:
        """Runs this one starts from (none by default)."""
        return ()

    def seed_shared_across_points(self, params: Any) -> bool:
        """Whether a seed stands for a prepared specimen every design point can start from.

        True: a campaign gives replicate ``r`` of every distinct design point of a stage the
        same seed, so the preparation (a prerequisite run) is paid once per replicate and the
        points are compared on common specimens (common random numbers).  False by default.
        """
        return False

    @abstractmethod
    def write_inputs(self, params: Any, seed: int, run_dir: Path) -> str:
        """Write every input file into ``run_dir``; return the main input's file name."""

    @abstractmethod
    def read(self, run_dir: Path, params: Any, seed: int) -> dict[str, Any]:
        """Reduce a finished run folder to a dict of responses (and diagnostics)."""


def check_echo(echo: Mapping[str, float], expected: Mapping[str, float], run_dir: Path, rel: float = 1e-9) -> None:
    """Check the parameters an engine echoed into its log against the run's spec.

    Raises
    ------
    ResultError
        A parameter is missing from the echo or differs from the spec.
    """
    bad = []
    for key, want in expected.items():
        if key not in echo:
            bad.append(f"{key}: not echoed")
            continue
        got = echo[key]
        if not math.isclose(got, float(want), rel_tol=rel, abs_tol=1e-300):
            bad.append(f"{key}: log says {got!r}, spec says {want!r}")
    if bad:
        raise ResultError(f"{run_dir}: engine echo does not match the run spec: " + "; ".join(bad))
