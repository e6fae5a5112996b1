"""Run one virtual test in its own, self-describing run folder.

A run folder holds ``spec.json`` (checked against the folder's id when reopened), the
rendered inputs, the engine's log and outputs, and exactly one of ``result.json``
(written atomically: the run is done) or ``FAILED.json`` (the error, kind and log tail).
"""
from __future__ import annotations

import json
import logging
import os
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from .engines import EngineError, get_engine
from .runspec import RunSpec
from .virtual import get_test
from .virtual.base import ResultError

log = logging.getLogger(__name__)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` via a temporary file and a rename (never half-written)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=2, sort_keys=True, default=_json_default)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_default(o: Any) -> Any:
    if hasattr(o, "item"):
        return o.item()
    if isinstance(o, (set, tuple)):
        return list(o)
    raise TypeError(f"not JSON serialisable: {o!r}")


def run_folder(root: Path, run_spec: RunSpec) -> Path:
    """The folder of ``run_spec`` under ``root`` (``<test>-<run_id>``)."""
    return Path(root) / f"{run_spec.test}-{run_spec.run_id}"


def load_result(run_dir: Path, run_spec: RunSpec) -> dict | None:
    """The stored result of a finished run, or None; checks ``spec.json`` matches."""
    res = run_dir / "result.json"
    if not res.is_file():
        return None
    stored = json.loads((run_dir / "spec.json").read_text())
    if stored != json.loads(run_spec.canonical()):
        raise ResultError(f"{run_dir}: spec.json does not match this run's spec (folder reused?)")
    return json.loads(res.read_text())


def execute(scenario, seed: int, root: Path, force: bool = False,
            progress: Callable[[Path], None] | None = None) -> dict[str, Any]:
    """Run the scenario's virtual test once with ``seed`` (or return the stored result).

    Returns
    -------
    dict
        The responses plus ``run_id``, ``run_dir``, ``wall_s``, ``engine_version`` and
        ``cached`` (True when the run had finished before).

    Raises
    ------
    EngineError, ResultError
        After writing ``FAILED.json`` into the run folder.
    """
    test = get_test(scenario.test)
    engine = get_engine(test.engine, scenario.machine.executable)
    run_spec = RunSpec.create(test, scenario.params, seed, engine.version())
    run_dir = run_folder(root, run_spec)
    if not force:
        done = load_result(run_dir, run_spec)
        if done is not None:
            done["cached"] = True
            return done
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "FAILED.json").unlink(missing_ok=True)
    (run_dir / "result.json").unlink(missing_ok=True)
    write_json_atomic(run_dir / "spec.json", json.loads(run_spec.canonical()))
    t0 = time.monotonic()
    try:
        input_name = test.write_inputs(scenario.params, seed, run_dir)
        er = engine.run(run_dir, input_name, scenario.machine.timeout_s, progress=progress)
        responses = test.read(run_dir, scenario.params, seed)
    except (EngineError, ResultError, OSError, ValueError) as exc:
        failure = exc.to_dict() if isinstance(exc, EngineError) else {
            "kind": getattr(exc, "kind", type(exc).__name__), "message": str(exc), "run_dir": str(run_dir)}
        failure.update({"run_id": run_spec.run_id, "seed": seed, "wall_s": time.monotonic() - t0})
        write_json_atomic(run_dir / "FAILED.json", failure)
        raise
    result = dict(responses)
    result.update({"run_id": run_spec.run_id, "run_dir": str(run_dir), "seed": seed, "test": test.name,
                   "scenario": scenario.name, "wall_s": round(er.wall_s, 3),
                   "engine_cpu_s": round(er.cpu_s, 3),
                   "engine": er.engine, "engine_version": er.version})
    write_json_atomic(run_dir / "result.json", result)
    result["cached"] = False
    return result
