"""A fake repose heap for the emulator method's tests (never used outside tests/ and benchmarks/).

``FakeHeapTest`` ("fakeheap") has the repose factors' parameter names and reports the heap
responses the emulator matches; ``fake_heap_dem.py`` (run as a real subprocess through
:class:`barleydem.engines.Engine`, like ``fake_dem.py``) computes them from :func:`truth` plus a
packing effect drawn from the run seed (with ``packing = "shared"`` every design point of a seed
starts from one packing, as the real test's) and a within-packing scatter drawn from the seed and
the parameters.  The packed height follows the packing effect (a taller column, a lower heap).
"""
from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass, fields
from pathlib import Path

from barleydem.engines import Engine
from barleydem.fields import spec
from barleydem.virtual.base import ResultError, VirtualTest

HERE = Path(__file__).resolve().parent
SCRIPT = HERE / "fake_heap_dem.py"
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from fake_heap_model import RESPONSES, truth  # noqa: E402  (the model the script runs)

__all__ = ["FakeHeapParams", "FakeHeapTest", "install", "truth", "RESPONSES"]


@dataclass(frozen=True)
class FakeHeapParams:
    restitution_ss: float = spec(0.0, 1.0, default=0.35)
    friction_ss: float = spec(0.0, 2.0, default=0.63)
    rolling_ss: float = spec(0.0, 1.0, default=0.12)
    restitution_sw: float = spec(0.0, 1.0, default=0.35)
    friction_sw: float = spec(0.0, 2.0, default=0.53)
    rolling_sw: float = spec(0.0, 1.0, default=0.2)
    packing: str = spec(default="shared", choices=("shared", "per_run"))
    packing_sd: float = spec(0.0, 100.0, default=1.5, doc="sd of the packing effect on the angle, deg")
    noise_sd: float = spec(0.0, 100.0, default=1.0, doc="within-packing sd of the angle, deg")
    noise_set: float = spec(0.0, 1e9, default=0.0, doc="independent noise realisation (0: the seeds' own)")


class FakeHeapEngine(Engine):
    name = "fakeheap"

    def executable(self) -> str:
        return sys.executable

    def argv(self, input_name: str, log_name: str) -> list[str]:
        return ["python", str(SCRIPT), input_name, log_name]

    def _probe_version(self) -> str:
        return "fakeheap-1.0"


class FakeHeapTest(VirtualTest):
    name = "fakeheap"
    engine = "fakeheap"
    calibration_mode = "rigid"
    Params = FakeHeapParams
    RESPONSES = RESPONSES

    def template_hash(self) -> str:
        h = hashlib.sha256(SCRIPT.read_bytes() + (HERE / "fake_heap_model.py").read_bytes())
        return h.hexdigest()[:16]

    def seed_shared_across_points(self, params) -> bool:
        return params.packing == "shared"

    def write_inputs(self, params, seed, run_dir) -> str:
        lines = [f"{f.name} = {getattr(params, f.name)!r}" for f in fields(params) if f.name != "packing"]
        lines += [f"shared = {1.0 if params.packing == 'shared' else 0.0}", f"seed = {seed}"]
        (Path(run_dir) / "in.heap").write_text("\n".join(lines) + "\n")
        return "in.heap"

    def read(self, run_dir, params, seed) -> dict:
        import json

        path = Path(run_dir) / "heap.json"
        if not path.is_file():
            raise ResultError(f"{run_dir}: no heap.json")
        return json.loads(path.read_text())


def install() -> None:
    """Register the fake heap test and engine in barleydem's registries."""
    from barleydem.engines import register_engine
    from barleydem.virtual import register_test

    sys.modules.setdefault("fake_heap", sys.modules[__name__])
    register_test("fakeheap", FakeHeapTest)
    register_engine("fakeheap", FakeHeapEngine)
