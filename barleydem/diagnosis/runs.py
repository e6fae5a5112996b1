"""Runs of the gap diagnosis and of twin data in one content-addressed run store.

Why not :class:`barleydem.campaign.campaign.Campaign`: a campaign derives every run's seed from its
stage and point, so the same parameters in another diagnosis get another seed and another
run id.  The bend model is deterministic (no jitter: the seed changes nothing), so every
diagnosis and twin here uses one fixed seed (:data:`SEED`) through
:func:`barleydem.runner.execute`: a run is identified by its parameters alone and is shared
by every diagnosis on the same scenario (Jacobian, fingerprints, verification points).

The repose model is not deterministic (the pour is random): its diagnosis (:mod:`barleydem.diagnosis.rigid`)
names each run's seed (``(scenario, purpose, seed)`` items), the same seeds at every point, so the
runs of a seed share one prepared packing and every diagnosis on the scenario shares the runs.

A failed run leaves ``FAILED.json``; like a campaign, a rerun reads it back instead of
running the engine again (a crash is data), except when the engine was missing.
"""
from __future__ import annotations

import json
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from barleydem import runner
from barleydem.diagnosis.observables import bend_from_run, repose_from_run
from barleydem.engines import EngineError, EngineNotFound, get_engine
from barleydem.runspec import RunSpec
from barleydem.virtual import get_test
from barleydem.virtual.base import ResultError
from barleydem.virtual.templates import TemplateError

log = logging.getLogger(__name__)

SEED = 1
_RUN_ERRORS = (EngineError, ResultError, TemplateError, OSError, ValueError)


class RunFailed(RuntimeError):
    """A run the diagnosis needs failed; the message names its folder and the error."""


@dataclass
class RunLog:
    """What the pool ran: counts, engine CPU and wall time, per-purpose tallies.

    Attributes
    ----------
    fresh, cached, failed : int
        Runs the engine ran now, runs read back finished from the store, and runs that failed
        (now, or before: a ``FAILED.json`` read back).
    engine_cpu_s, engine_wall_s : float
        Engine CPU and wall seconds of the fresh runs only (a cached run cost nothing now);
        :meth:`as_dict` names them ``*_fresh``.
    by_purpose, fresh_by_purpose : dict of str to int
        Finished runs (fresh and cached) per purpose, and the fresh ones alone.
    """

    fresh: int = 0
    cached: int = 0
    failed: int = 0
    engine_cpu_s: float = 0.0
    engine_wall_s: float = 0.0
    by_purpose: dict[str, int] = field(default_factory=dict)
    fresh_by_purpose: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"fresh": self.fresh, "cached": self.cached, "failed": self.failed, "total": self.fresh + self.cached,
                "engine_cpu_s_fresh": round(self.engine_cpu_s, 2), "engine_wall_s_fresh": round(self.engine_wall_s, 2),
                "by_purpose": dict(self.by_purpose), "fresh_by_purpose": dict(self.fresh_by_purpose)}


class RunPool:
    """Run scenarios (a fixed seed, or each item's own) in ``store``, ``jobs`` at a time, and reduce them to observables.

    Parameters
    ----------
    store : path
        Run store (folders ``<test>-<run_id>``).
    jobs : int
        Engine runs side by side.
    progress : callable, optional
        ``progress(label, done, total)`` after every finished run.
    """

    def __init__(self, store: Path | str, jobs: int = 1,
                 progress: Callable[[str, int, int], None] | None = None) -> None:
        self.store = Path(store)
        self.store.mkdir(parents=True, exist_ok=True)
        self.jobs = max(1, int(jobs))
        self.progress = progress
        self.log = RunLog()
        self._lock = threading.Lock()
        self._versions: dict[str, str] = {}

    def _version(self, sc) -> str:
        test = get_test(sc.test)
        key = f"{test.engine}:{sc.machine.executable}"
        if key not in self._versions:
            self._versions[key] = get_engine(test.engine, sc.machine.executable).version()
        return self._versions[key]

    def run_dir(self, sc, seed: int = SEED) -> Path:
        """Folder of the run of ``sc`` with ``seed`` (whether or not it exists)."""
        spec = RunSpec.create(get_test(sc.test), sc.params, seed, self._version(sc))
        return runner.run_folder(self.store, spec)

    def _one(self, sc, purpose: str, seed: int = SEED) -> dict[str, Any]:
        rdir = self.run_dir(sc, seed)
        failed = rdir / "FAILED.json"
        if failed.is_file() and not (rdir / "result.json").is_file():
            try:
                info = json.loads(failed.read_text())
            except (OSError, ValueError):
                info = {"kind": "unreadable"}
            if info.get("kind") != EngineNotFound.kind:
                with self._lock:
                    self.log.failed += 1
                raise RunFailed(f"{rdir}: failed before ({info.get('kind')}): {str(info.get('message', ''))[:300]}")
        try:
            # the bend's observables come from its load curve (a store packed records-only before
            # 2026-12-22 has none)
            res = runner.execute(sc, seed, self.store, needs=("load_curve.csv",) if sc.test == "bend" else ())
        except EngineNotFound:
            raise
        except _RUN_ERRORS as exc:
            with self._lock:
                self.log.failed += 1
            raise RunFailed(f"{rdir}: {type(exc).__name__}: {str(exc)[:300]}") from None
        with self._lock:
            self.log.by_purpose[purpose] = self.log.by_purpose.get(purpose, 0) + 1
            if res.get("cached"):
                self.log.cached += 1
            else:
                self.log.fresh += 1
                self.log.fresh_by_purpose[purpose] = self.log.fresh_by_purpose.get(purpose, 0) + 1
                self.log.engine_cpu_s += float(res.get("engine_cpu_s", 0.0) or 0.0)
                self.log.engine_wall_s += float(res.get("wall_s", 0.0) or 0.0)
        # the folder in this store, not the path the run recorded: a store written from another
        # working directory (a relative --store) or moved since is read where it is now
        res = {**res, "run_dir": str(rdir)}
        obs = (bend_from_run(res, sc.params) if sc.test == "bend" else
               repose_from_run(res, include_standing=sc.calibration.standing_columns == "include"))
        return {"observables": obs, "run_id": res["run_id"], "run_dir": res["run_dir"], "seed": seed,
                "engine_cpu_s": res.get("engine_cpu_s"), "cached": bool(res.get("cached"))}

    def run(self, items: Sequence[tuple[Any, str]], label: str = "runs", allow_fail: bool = False
            ) -> list[dict[str, Any]]:
        """Run every ``(scenario, purpose)`` (or ``(scenario, purpose, seed)``); results in order.

        A failed run raises RunFailed after all finished, or with ``allow_fail`` comes back as
        ``{"failed": message}`` in its place.
        """
        out: list[Any] = [None] * len(items)
        errors: list[str] = []
        done = 0
        t0 = time.monotonic()
        with ThreadPoolExecutor(max_workers=self.jobs, thread_name_prefix="barleydem-gap") as pool:
            futs = {pool.submit(self._one, *item): i for i, item in enumerate(items)}
            for fut in list(futs):
                i = futs[fut]
                try:
                    out[i] = fut.result()
                except RunFailed as exc:
                    errors.append(str(exc))
                    out[i] = {"failed": str(exc)}
                done += 1
                if self.progress is not None:
                    self.progress(label, done, len(items))
        log.info("%s: %d runs in %.1f s", label, len(items), time.monotonic() - t0)
        if errors and not allow_fail:
            raise RunFailed(f"{len(errors)} run(s) failed: " + " | ".join(errors[:3]))
        return out
