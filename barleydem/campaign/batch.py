"""Running a batch of a campaign's runs: submit each attempt (or read its standing failure from
disk), collect the outcomes as they finish, accept results, and apply the failure policy (a
mixin of :class:`barleydem.campaign.campaign.Campaign`; the module docstring there says what resumes and
what is run again)."""
from __future__ import annotations

import json
import logging
import math
import queue
from pathlib import Path
from typing import Any, Mapping, Sequence

from barleydem import runner
from barleydem.campaign.executors import attempt
from barleydem.campaign.files import demote_nonfinite
from barleydem.campaign.records import STANDING, RunRecord, StageResult
from barleydem.engines import EngineNotFound, EngineTimeout
from barleydem.runspec import RunSpec

log = logging.getLogger("barleydem.campaign.campaign")

#: FAILED.json kinds that are not a property of the run and are tried again on resume
RERUN_KINDS = frozenset({EngineNotFound.kind, "worker_lost"})
#: times a run is resubmitted after its worker was lost before that counts as a failed attempt
MAX_LOST = 3


def _key(run: RunRecord) -> int:
    """The point index a run's seeds derive from (see :meth:`Campaign._seed_keys`)."""
    return run.point if run.seed_key < 0 else run.seed_key


def _check_failure(info: Any) -> None:
    """ValueError when a parsed FAILED.json is not the record the runner writes (an object whose
    ``kind`` and ``message`` are text and whose times are numbers)."""
    if not isinstance(info, dict):
        raise ValueError("not a JSON object")
    for key in ("kind", "message"):
        if not isinstance(info.get(key, ""), str):
            raise ValueError(f"key {key!r} is {info[key]!r}, not text")
    for key in ("timeout_s", "wall_s"):
        v = info.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ValueError(f"key {key!r} is {v!r}, not a number")


def _number(v: Any) -> float:
    """A record's number, 0.0 where it has none (a result's timings are checked by the runner)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0.0


class BatchMixin:
    """Runs batches for :class:`~barleydem.campaign.campaign.Campaign` (its attributes: ``sc``, ``test``,
    ``executor``, ``runs_dir``, ``policy``, ``max_retries``, ``progress``, ``_execute``)."""

    def _cached_failure(self, rdir: Path) -> dict | None:
        """The FAILED.json of a run folder when it stands (is not to be run again)."""
        failed = rdir / "FAILED.json"
        if not failed.is_file() or (rdir / "result.json").is_file():
            return None
        try:
            info = json.loads(failed.read_text())
            _check_failure(info)
        except (OSError, ValueError) as exc:
            log.warning("%s is unreadable (%s); the run is run again with its seed", failed, exc)
            return None
        kind = info.get("kind")
        if kind in RERUN_KINDS:
            return None
        if kind == EngineTimeout.kind and float(info.get("timeout_s") or 0) < self.sc.machine.timeout_s:
            log.info("%s timed out after %s s; machine.timeout_s is now %g s: run again with the same seed",
                     rdir.name, info.get("timeout_s"), self.sc.machine.timeout_s)
            return None
        info["cached"] = True
        return info

    def _submit(self, run: RunRecord):
        """Start one attempt of ``run``; None when its failure is on disk already."""
        sc = self.scenario_at(run.values)
        run_spec = RunSpec.create(self.test, sc.params, run.seed, self.engine_version())
        run.run_id = run_spec.run_id
        info = self._cached_failure(runner.run_folder(self.runs_dir, run_spec))
        if info is not None:
            return None, info
        return self.executor.submit(attempt, self._execute, sc, run.seed, str(self.runs_dir.resolve())), None

    def _run_batch(self, stage: StageResult, records: Sequence[RunRecord], label: str) -> None:
        total, done = len(records), 0
        counts = {"cached": 0, "failed": 0, "retried": 0}
        outcomes: queue.Queue = queue.Queue()
        running = []

        def start(run: RunRecord) -> None:
            fut, info = self._submit(run)
            if fut is None:
                outcomes.put((run, None, info))
                return
            running.append(fut)
            fut.add_done_callback(lambda f, run=run: outcomes.put((run, f, None)))

        self.executor.open()
        try:
            for run in records:
                start(run)
            pending = total
            while pending:
                run, fut, info = outcomes.get()
                pending -= 1
                res, info = self._outcome(run, fut, info)
                if res is not None:
                    counts["cached"] += self._take_result(stage, run, res)
                elif info.get("kind") == "worker_lost" and run.lost < MAX_LOST:
                    # not the run's fault: the same seed again, whatever the policy
                    run.lost += 1
                    log.warning("run %s: its worker was lost (%s); submitted again", run.run_id, info.get("message"))
                    pending += 1
                    start(run)
                    continue
                else:
                    counts["failed"] += 1
                    if not info.get("cached"):
                        stage.n_engine_runs += 1
                    stage.n_failed += 1
                    if self._on_failure(run, info):
                        counts["retried"] += 1
                        pending += 1
                        start(run)
                        continue
                    if run.status == "dropped":
                        stage.n_dropped += 1
                done += 1
                if self.progress is not None:
                    self.progress(label, done, total, None, dict(counts))
        except BaseException:
            for f in running:
                try:
                    f.cancel()
                except Exception as exc:  # a Dask scheduler gone: its tasks are gone with it
                    log.debug("cancelling %s: %s", f, exc)
            raise
        finally:
            self.executor.close()

    def _outcome(self, run: RunRecord, fut, info: dict | None) -> tuple[dict | None, dict | None]:
        """(result, failure) of a finished attempt; raises what is not a run's failure."""
        if fut is None:
            return None, info
        try:
            res, info = fut.result()
        except Exception as exc:
            if not self.executor.lost(exc):
                raise
            return None, {"kind": "worker_lost", "message": f"{type(exc).__name__}: {exc}", "cached": False}
        if res is not None:
            bad = demote_nonfinite(res, self.sc.target.response if self.sc.target else None,
                                   self.runs_dir / f"{self.test.name}-{run.run_id}")
            if bad is not None:
                return None, bad
        if info is not None:
            if info.get("kind") == EngineNotFound.kind:
                raise EngineNotFound(info.get("message", "engine not found"))
            info["cached"] = False
        return res, info

    def _take_result(self, stage: StageResult, run: RunRecord, res: Mapping[str, Any]) -> int:
        """Accept a run's result into ``stage``; 1 when it came from disk.

        Raises
        ------
        ResultChanged
            A result read from disk differs from the one the campaign read first.
        """
        self.hashes.check(run.run_id, res, self.runs_dir / f"{self.test.name}-{run.run_id}",
                          cached=bool(res.get("cached")))
        self._accept(run, res)
        if run.cached:
            stage.n_cached += 1
            return 1
        stage.n_engine_runs += 1
        return 0

    def _accept(self, run: RunRecord, res: Mapping[str, Any]) -> None:
        resp = self.sc.target.response if self.sc.target else None
        run.status = "ok"
        run.cached = bool(res.get("cached", False))
        run.responses = {k: v for k, v in res.items()
                         if isinstance(v, (int, float, str, bool)) and k not in ("run_dir",)}
        run.wall_s = _number(res.get("wall_s"))
        run.engine_cpu_s = _number(res.get("engine_cpu_s"))
        val = res.get(resp) if resp else None
        try:
            run.response = float(val)
        except (TypeError, ValueError):
            run.response = math.nan
        if res.get("collapsed") is False and self.sc.calibration.standing_columns == "exclude":
            run.status = STANDING

    def _on_failure(self, run: RunRecord, info: Mapping[str, Any]) -> bool:
        """Apply the policy to a failed attempt; True when a new seed is to be tried."""
        kind, msg = str(info.get("kind", "error")), str(info.get("message", ""))
        run.failed_attempts.append({"attempt": run.attempt, "seed": run.seed, "run_id": run.run_id,
                                    "kind": kind, "message": msg[:500]})
        log.warning("run %s (stage %s point %d replicate %d seed %d) failed: %s: %s",
                    run.run_id, run.stage, run.point, run.replicate, run.seed, kind, msg[:200])
        run.error_kind, run.error = kind, msg
        if self.policy == "retry" and run.attempt < self.max_retries:
            run.attempt += 1
            run.seed = self.seed(run.stage, _key(run), run.replicate, run.attempt)
            return True
        run.status = "failed" if self.policy == "abort" else "dropped"
        return False
