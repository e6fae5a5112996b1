"""Run one virtual test in its own, self-describing run folder.

A run folder holds ``spec.json`` (checked against the folder's id when reopened), the
rendered inputs, the engine's log and outputs, and exactly one of ``result.json``
(written atomically: the run is done) or ``FAILED.json`` (the error, kind and log tail).
"""
from __future__ import annotations

import contextlib
import dataclasses
import fcntl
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


@contextlib.contextmanager
def _locked(run_dir: Path):
    """Hold an exclusive lock on ``run_dir`` (two processes asking for one run run it once)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / ".lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _prerequisites(test, scenario, seed: int, root: Path, run_spec: RunSpec, run_dir: Path) -> dict[str, dict]:
    """Run (or reuse) the runs this one starts from; link their files into ``run_dir``."""
    done = {}
    for pre in test.prerequisites(scenario.params):
        res = execute(dataclasses.replace(scenario, test=pre.test, params=pre.params), seed, root)
        if res["run_id"] != run_spec.requires[pre.test]:
            raise ResultError(f"{run_dir}: prerequisite {pre.test} ran as {res['run_id']}, "
                              f"the spec expects {run_spec.requires[pre.test]}")
        for name in pre.files:
            link = run_dir / name
            link.unlink(missing_ok=True)
            link.symlink_to(Path("..") / Path(res["run_dir"]).name / name)
        done[pre.test] = {"run_id": res["run_id"], "engine_cpu_s": res.get("engine_cpu_s"),
                          "cached": res.get("cached", False)}
    return done


def execute(scenario, seed: int, root: Path, force: bool = False,
            progress: Callable[[Path], None] | None = None) -> dict[str, Any]:
    """Run the scenario's virtual test once with ``seed`` (or return the stored result).

    Returns
    -------
    dict
        The responses plus ``run_id``, ``run_dir``, ``wall_s``, ``engine_version`` and
        ``cached`` (True when the run had finished before).

    A run whose test declares prerequisites (:meth:`VirtualTest.prerequisites`) first
    runs them into the same ``root`` (each once, under a lock) and records them under
    ``requires`` in its result.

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
    with _locked(run_dir):
        if not force:
            done = load_result(run_dir, run_spec)  # finished by another process while we waited
            if done is not None:
                done["cached"] = True
                return done
        return _run(test, engine, run_spec, scenario, seed, root, run_dir, progress)


def _run(test, engine, run_spec: RunSpec, scenario, seed: int, root: Path, run_dir: Path, progress) -> dict[str, Any]:
    (run_dir / "FAILED.json").unlink(missing_ok=True)
    (run_dir / "result.json").unlink(missing_ok=True)
    write_json_atomic(run_dir / "spec.json", json.loads(run_spec.canonical()))
    t0 = time.monotonic()
    requires: dict[str, dict] = {}
    try:
        requires = _prerequisites(test, scenario, seed, root, run_spec, run_dir)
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
    if requires:
        result["requires"] = requires
    write_json_atomic(run_dir / "result.json", result)
    result["cached"] = False
    return result
