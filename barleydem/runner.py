"""Run one virtual test in its own, self-describing run folder.

A run folder holds ``spec.json`` (checked against the folder's id when reopened), the
rendered inputs, the engine's log and outputs, and exactly one of ``result.json``
(written atomically: the run is done) or ``FAILED.json`` (the error, kind and log tail).
A run folder is locked (``flock``) while its run is checked, run and recorded, so two
executors handed the same run run it once.  An unreadable ``result.json`` (or
``spec.json``) is moved aside and the run is run again with the same seed.
"""
from __future__ import annotations

import dataclasses
import errno
import json
import logging
import math
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from barleydem.campaign.files import atomic_write
from barleydem.engines.dumps import DumpError
from .engines import EngineError, get_engine
from .failures import BadDump, BadOutput, NonFiniteResponse, ResultError
from .locks import run_lock
from .runspec import RunSpec
from .virtual import get_test

log = logging.getLogger(__name__)


#: errors of the file system, not of a run: a full disk, a quota, a read-only mount (a run that
#: met one is not recorded as failed; the campaign stops and a rerun resumes)
DISK_ERRORS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS})


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` via a temporary file and a rename (never half-written)."""
    def write(fh) -> None:
        json.dump(data, fh, indent=2, sort_keys=True, default=_json_default)
        fh.write("\n")

    atomic_write(path, write)


def _json_default(o: Any) -> Any:
    if hasattr(o, "item"):
        return o.item()
    if isinstance(o, (set, tuple)):
        return list(o)
    raise TypeError(f"not JSON serialisable: {o!r}")


def run_folder(root: Path, run_spec: RunSpec) -> Path:
    """The folder of ``run_spec`` under ``root`` (``<test>-<run_id>``)."""
    return Path(root) / f"{run_spec.test}-{run_spec.run_id}"


#: keys of a result.json the runner writes as numbers (a record with another type there is damaged)
_NUMBER_KEYS = ("wall_s", "engine_cpu_s")


def _check_record(done: Any, run_spec: RunSpec) -> None:
    """ValueError when a parsed result.json is not the record of ``run_spec`` the runner writes."""
    if not isinstance(done, dict):
        raise ValueError("result.json is not a JSON object")
    if done.get("run_id") != run_spec.run_id:
        raise ValueError(f"result.json names run {done.get('run_id')!r}, not this folder's {run_spec.run_id}")
    for key in _NUMBER_KEYS:
        if key in done and (isinstance(done[key], bool) or not isinstance(done[key], (int, float))):
            raise ValueError(f"result.json key {key!r} is {done[key]!r}, not a number")
    if "seed" in done and (isinstance(done["seed"], bool) or not isinstance(done["seed"], int)):
        raise ValueError(f"result.json key 'seed' is {done['seed']!r}, not an integer")


def load_result(run_dir: Path, run_spec: RunSpec) -> dict | None:
    """The stored result of a finished run, or None.

    A result that cannot be read (damaged bytes, cut short), that is not the record the runner
    writes (wrong types, another run's id), or whose folder's ``spec.json`` is damaged or does not
    match the run's spec, is moved aside (``result.json.unreadable-<time>``) with a warning, and
    the run is run again with the same seed.  ``run_dir`` in the returned result is the folder it
    was read from (never a path read from the record).
    """
    res = run_dir / "result.json"
    if not res.is_file():
        return None
    try:
        done = json.loads(res.read_text())
        _check_record(done, run_spec)
        stored = json.loads((run_dir / "spec.json").read_text())
        if stored != json.loads(run_spec.canonical()):
            raise ValueError("spec.json does not match this run's spec (the folder's name is its hash)")
    except (OSError, ValueError) as exc:   # damaged (disk full, copied half, edited): run it again
        aside = res.with_name(f"result.json.unreadable-{int(time.time())}")
        log.warning("%s: unreadable result (%s); moved to %s, the run is run again with its seed",
                    run_dir, exc, aside.name)
        res.replace(aside)
        return None
    done["run_dir"] = str(run_dir)
    return done


def read_outputs(test, run_dir: Path, params, seed: int) -> dict[str, Any]:
    """``test.read``, with any error of the outputs' content as a :class:`ResultError`.

    Raises
    ------
    ResultError
        Its own kind, :class:`BadDump` (a dump missing or truncated) or :class:`BadOutput`
        (an arithmetic or value error while reducing, e.g. an inf coordinate).
    """
    try:
        return test.read(run_dir, params, seed)
    except ResultError:
        raise
    except DumpError as exc:
        raise BadDump(str(exc)) from exc
    except (ArithmeticError, ValueError, KeyError, IndexError) as exc:
        raise BadOutput(f"{run_dir}: reading the {test.name} outputs failed: {type(exc).__name__}: {exc}") from exc


def check_response(scenario, responses: dict[str, Any], run_dir: Path, test=None) -> None:
    """Raise :class:`NonFiniteResponse` when the scenario's target response is not a finite number.

    A run of a test that does not produce the target response (a prerequisite such as the
    repose packing, run with its parent's scenario) is not checked.
    """
    if scenario.target is None:
        return
    name = scenario.target.response
    if test is not None and name not in getattr(test, "RESPONSES", (name,)):
        return
    val = responses.get(name)
    try:
        ok = math.isfinite(float(val))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise NonFiniteResponse(f"{run_dir}: response {name!r} is {val!r}, not a finite number")


def _prerequisites(test, scenario, seed: int, root: Path, run_spec: RunSpec, run_dir: Path) -> dict[str, dict]:
    """Run (or reuse) the runs this one starts from; link their files into ``run_dir``."""
    done = {}
    for pre in test.prerequisites(scenario.params):
        res = execute(dataclasses.replace(scenario, test=pre.test, params=pre.params), seed, root, needs=pre.files)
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
            progress: Callable[[Path], None] | None = None, needs: Sequence[str] = ()) -> dict[str, Any]:
    """Run the scenario's virtual test once with ``seed`` (or return the stored result).

    ``needs``: files of the run folder the caller reads besides the result (a prerequisite's
    shared files, the bend's load curve for the diagnosis).  A finished run without one of them (a
    store carried in records only, or packed again from an unpacked one) is run again, under its
    lock: the run is deterministic given its seed, so the result is the one it had.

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
    run_dir.mkdir(parents=True, exist_ok=True)
    with run_lock(run_dir):
        return _execute_locked(scenario, seed, root, test, engine, run_spec, run_dir, force, progress, needs)


def _record_failure(exc: Exception, scenario, seed: int, run_spec: RunSpec, run_dir: Path, t0: float) -> None:
    """Write the run's FAILED.json (the error, kind, seed, times)."""
    failure = exc.to_dict() if isinstance(exc, EngineError) else {
        "kind": getattr(exc, "kind", type(exc).__name__), "message": str(exc), "run_dir": str(run_dir)}
    failure.update({"run_id": run_spec.run_id, "seed": seed, "wall_s": time.monotonic() - t0,
                    "timeout_s": scenario.machine.timeout_s})
    write_json_atomic(run_dir / "FAILED.json", failure)


def _execute_locked(scenario, seed, root, test, engine, run_spec, run_dir, force, progress, needs) -> dict[str, Any]:
    if not force:
        done = load_result(run_dir, run_spec)
        if done is not None and all((run_dir / name).is_file() for name in needs):
            done["cached"] = True
            return done
    (run_dir / "FAILED.json").unlink(missing_ok=True)
    (run_dir / "result.json").unlink(missing_ok=True)
    write_json_atomic(run_dir / "spec.json", json.loads(run_spec.canonical()))
    t0 = time.monotonic()
    requires: dict[str, dict] = {}
    try:
        requires = _prerequisites(test, scenario, seed, root, run_spec, run_dir)
        input_name = test.write_inputs(scenario.params, seed, run_dir)
        er = engine.run(run_dir, input_name, scenario.machine.timeout_s, progress=progress)
        responses = read_outputs(test, run_dir, scenario.params, seed)
        check_response(scenario, responses, run_dir, test)
    except OSError as exc:
        if exc.errno in DISK_ERRORS:     # not the run's fault: nothing recorded, the campaign stops
            raise
        _record_failure(exc, scenario, seed, run_spec, run_dir, t0)
        raise
    except (EngineError, ResultError, ValueError) as exc:
        _record_failure(exc, scenario, seed, run_spec, run_dir, t0)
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
