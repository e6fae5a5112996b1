"""A fake virtual test and engine for the campaign tests (never used outside tests/).

``FakeTest`` writes a tiny ``key = value`` input; ``FakeEngine`` runs
``sys.executable tests/fake_dem.py input log`` as a real subprocess through
:class:`barleydem.engines.Engine`, so the runner's and the campaign's paths (run
folders, FAILED.json, resume) are exercised; the response is an analytic function of
the parameters with seeded noise (see ``fake_dem.py``), so the optimum is known.

:func:`install` registers both through barleydem's registries (``register_test``,
``register_engine``); ``calibrate rigid`` accepts the fake test because it says so
(``calibration_mode = "rigid"``).
"""
from __future__ import annotations

import hashlib
import os
import random
import runpy
import sys
import threading
import time
from dataclasses import dataclass, fields
from pathlib import Path

from barleydem.engines import Engine
from barleydem.engines.base import EngineFailed, EngineRun, tail
from barleydem.fields import spec
from barleydem.virtual.base import ResultError, VirtualTest

HERE = Path(__file__).resolve().parent
FAKE_DEM = HERE / "fake_dem.py"


@dataclass(frozen=True)
class FakeParams:
    """Parameters of the fake test: four factors, the response's coefficients, faults."""

    a: float = spec(0.0, 2.0, default=0.3)
    b: float = spec(0.0, 2.0, default=0.3)
    c: float = spec(0.0, 2.0, default=0.3)
    d: float = spec(0.0, 2.0, default=0.3)
    c0: float = spec(-1e6, 1e6, default=10.0)
    ca: float = spec(-1e6, 1e6, default=10.0)
    cb: float = spec(-1e6, 1e6, default=6.0)
    cc: float = spec(-1e6, 1e6, default=-3.0)
    cd: float = spec(-1e6, 1e6, default=0.0)
    caa: float = spec(-1e6, 1e6, default=-4.0)
    cab: float = spec(-1e6, 1e6, default=0.0)
    noise_sd: float = spec(0.0, 1e6, default=0.3)
    # which noise realisation: 0 keeps the campaign-derived seeds' own draws; another value
    # gives an independent set (coverage studies repeat a whole campaign over noise sets)
    noise_set: float = spec(0.0, 1e9, default=0.0)
    # a deterministic roughness: the same offset N(0, rough_sd) for every seed at one parameter
    # set, independent between parameter sets (a bond that breaks one step earlier or later)
    rough_sd: float = spec(0.0, 1e6, default=0.0)
    # a shared packing: replicate r of every design point starts from the same specimen, whose
    # offset N(0, packing_sd) all those runs share (> 0 makes the campaign share seeds)
    packing_sd: float = spec(0.0, 1e6, default=0.0)
    fail_rate: float = spec(0.0, 1.0, default=0.0)
    sleep_s: float = spec(0.0, 60.0, default=0.0)


def true_response(p) -> float:
    """The noise-free response of a FakeParams (or a mapping of its fields)."""
    g = p.__getitem__ if isinstance(p, dict) else (lambda k: getattr(p, k))
    a, b, c, d = g("a"), g("b"), g("c"), g("d")
    return (g("c0") + g("ca") * a + g("cb") * b + g("cc") * c + g("cd") * d + g("caa") * a * a
            + g("cab") * a * b)


class FakeEngine(Engine):
    """``python fake_dem.py`` as an engine."""

    name = "fakedem"

    def executable(self) -> str:
        return sys.executable

    def argv(self, input_name: str, log_name: str) -> list[str]:
        return ["python", str(FAKE_DEM), input_name, log_name]

    def _probe_version(self) -> str:
        return "fake-1.0"


_CWD = threading.Lock()


class InProcessFakeEngine(FakeEngine):
    """``fake_dem.py`` run inside this process (no interpreter start-up per run): for benchmarks that
    run hundreds of fake campaigns.  The same inputs, outputs and failures as :class:`FakeEngine`."""

    def run(self, run_dir, input_name, timeout, log_name="log.engine", progress=None, poll_s=5.0):
        run_dir = Path(run_dir)
        t0, c0 = time.monotonic(), time.process_time()
        code = 0
        with _CWD:
            old, argv = os.getcwd(), sys.argv
            os.chdir(run_dir)
            sys.argv = [str(FAKE_DEM), input_name, log_name]
            try:
                runpy.run_path(str(FAKE_DEM), run_name="__main__")
            except SystemExit as exc:
                code = int(exc.code or 0)
            finally:
                os.chdir(old)
                sys.argv = argv
        log_path = run_dir / log_name
        if code:
            raise EngineFailed(f"{self.name} exited with status {code}", run_dir, tail(log_path))
        return EngineRun(self.name, self.version(), ("in-process", str(FAKE_DEM), input_name), 0,
                         time.monotonic() - t0, time.process_time() - c0, str(log_path), "", "")


class FakeTest(VirtualTest):
    """The analytic stand-in for a DEM test."""

    name = "fake"
    engine = "fakedem"
    calibration_mode = "rigid"      # `barleydem calibrate rigid` accepts fake scenarios
    Params = FakeParams
    RESPONSES = ("y",)

    def seed_shared_across_points(self, params) -> bool:
        return params.packing_sd > 0

    def template_hash(self) -> str:
        return hashlib.sha256(FAKE_DEM.read_bytes()).hexdigest()[:16]

    def write_inputs(self, params, seed, run_dir) -> str:
        lines = [f"{f.name} = {getattr(params, f.name)!r}" for f in fields(params)]
        lines.append(f"seed = {seed}")
        (Path(run_dir) / "in.fake").write_text("\n".join(lines) + "\n")
        return "in.fake"

    def read(self, run_dir, params, seed) -> dict:
        path = Path(run_dir) / "fake_result.txt"
        if not path.is_file():
            raise ResultError(f"{run_dir}: no fake_result.txt")
        out = {"y": float(path.read_text()), "y_true": true_response(params)}
        # $FAKE_STANDING=RATE: the run's "column stood" (a repose outcome, ``collapsed`` false) when a
        # draw from its seed is below RATE; read here, not in fake_dem.py, so run ids stay the goldens'
        rate = os.environ.get("FAKE_STANDING")
        if rate:
            out["collapsed"] = random.Random(int(seed) * 1_000_003 + 17).random() >= float(rate)
        return out


def install(monkeypatch=None, in_process: bool = False) -> None:
    """Register the fake test (``"fake"``) and engine (``"fakedem"``) in barleydem's registries.

    ``monkeypatch`` is accepted for older callers and not needed: the names are the fake's
    own, so registering them for the rest of the process changes nothing else.  ``in_process``
    runs ``fake_dem.py`` inside this process (:class:`InProcessFakeEngine`).
    """
    from barleydem.engines import register_engine
    from barleydem.virtual import register_test

    sys.modules.setdefault("fake_engine", sys.modules[__name__])
    register_test("fake", FakeTest)
    register_engine("fakedem", InProcessFakeEngine if in_process else FakeEngine)


def invocations(path: Path) -> list[str]:
    """The engine invocations logged in ``path`` (one run id per line)."""
    return path.read_text().split() if path.is_file() else []
