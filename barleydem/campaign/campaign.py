"""A calibration campaign on disk: frozen scenario, stage designs, runs, results, resume.

Layout::

    <campaign>/
      scenario.toml        frozen copy of the scenario file (header: its hash)
      scenario.json        the effective scenario (after --contacts) and its hash
      designs/NN_stage.csv one row per run (design point x seed replicate) with its run id
      runs/<test>-<id>/    run folders written by :func:`barleydem.runner.execute`
      results.csv          one row per replicate with a result, all stages (a stage's rows
                           replaced whole when it is written again; header even when empty)
      policy.json          the failure policies this folder was run with, when they changed
      result_hashes.json   the content hash of each result when first read (barleydem.campaign.hashes):
                           an edited result.json is refused later, naming it
      superseded/<time>/   design CSVs and results.csv rows of stages an earlier invocation ran
                           and this path no longer has (moved there when a calibration ends)
      .lock                the process working here (pid, host); a dead one's is taken over
      calibration.json     written by :mod:`barleydem.calibration.study`
      report.md, report/   written by :mod:`barleydem.calibration.report`

Resume: seeds are derived from (stage, point, replicate, attempt) and run ids are
content hashes, so rerunning the same command meets the same run folders; a finished
run (``result.json``) is returned from disk, a failed one (``FAILED.json``) counts as
failed again without rerunning (a crash is data), except when the engine was not found,
a worker was lost, or the run timed out under a shorter ``machine.timeout_s`` than now
(then the same seed runs again).  A run whose target response is not finite is a failed
run (``FAILED.json`` kind ``nonfinite_response``).  Damaged bookkeeping is rebuilt where it can
be: a ``result.json`` or ``FAILED.json`` that cannot be read or holds wrong types is run again
with its seed, a damaged ``results.csv`` is written again from the stages as they replay; what
cannot be rebuilt (``scenario.json``, ``result_hashes.json``) stops the campaign naming the file.

Where the runs go: :mod:`barleydem.campaign.executors` (a local pool, or a Dask cluster); the
campaign collects the outcomes the same way from either.

Failures: a failed run never stops its batch.  When the batch is done the policy
decides: ``retry`` runs the replicate again with a new seed (up to ``max_retries``
times), ``drop`` leaves it out of the analysis, ``abort`` raises
:class:`CampaignAborted` naming the failed runs.  A stage in which every run failed
raises :class:`StageFailed` whatever the policy (nothing is left to analyse).
"""
from __future__ import annotations

import collections
import logging
import math
import threading
import time
import weakref
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from barleydem import runner
from barleydem.campaign.batch import BatchMixin, _key
from barleydem.campaign.executors import LocalExecutor
from barleydem.campaign.files import (design_frame, merge_results, read_json_object, read_results,
                                      record_policy, retire_stale, write_csv_atomic, write_text_atomic)
from barleydem.campaign.hashes import ResultChanged, ResultHashes
from barleydem.campaign.identity import derive_seed, param_limits, scenario_dict, scenario_hash  # noqa: F401 - re-exported
from barleydem.campaign.records import POLICIES, STANDING, RunRecord, StageResult
from barleydem.locks import CampaignLock, LockHeld
from barleydem.runspec import RunSpec
from barleydem.scenario_toml import frozen_text
from barleydem.virtual import get_test

log = logging.getLogger(__name__)

__all__ = ["POLICIES", "CampaignError", "CampaignLocked", "CampaignAborted", "StageFailed", "RunRecord",
           "StageResult", "Campaign", "merged_length", "scenario_dict", "scenario_hash", "derive_seed", "param_limits"]


def merged_length(spans: Sequence[tuple[float, float]]) -> float:
    """Total length of the union of intervals ``(start, end)`` (overlaps counted once)."""
    total, end = 0.0, -math.inf
    for a, b in sorted((float(a), float(b)) for a, b in spans if b >= a):
        if a > end:
            total += b - a
            end = b
        elif b > end:
            total += b - end
            end = b
    return total


class CampaignError(RuntimeError):
    """The campaign folder cannot be used (e.g. it holds another scenario)."""


class CampaignLocked(CampaignError):
    """Another live process works in the campaign folder."""


class CampaignAborted(RuntimeError):
    """Runs failed and the failure policy is ``abort``.

    Attributes
    ----------
    failures : list of RunRecord
    """

    def __init__(self, message: str, failures: Sequence["RunRecord"]) -> None:
        super().__init__(message)
        self.failures = list(failures)


class StageFailed(CampaignAborted):
    """Every run of a stage failed: there is nothing to analyse, whatever the policy."""


ProgressFn = Callable[[str, int, int, float | None, Mapping[str, int]], None]


# ------------------------------------------------------------------ campaign
class Campaign(BatchMixin):
    """The on-disk store of one calibration campaign.

    Parameters
    ----------
    root : path
        Campaign folder (created if missing).
    scenario : barleydem.scenario.Scenario
        The effective scenario.  A folder started with another scenario (different
        :func:`scenario_hash`) is refused with :class:`CampaignError`.
    jobs : int
        Engine runs side by side with the default local executor.
    policy : {"retry", "drop", "abort"}
        What to do with failed runs once their batch is done.
    max_retries : int
        New seeds tried per failed replicate under ``retry``; after that it is dropped.
    progress : callable, optional
        ``progress(stage, done, total, eta_s, counts)`` after every finished run
        (:class:`barleydem.progress.StageProgress`; ``eta_s`` is None: the display
        estimates the remaining time from the rate).
    execute : callable, optional
        Replacement for :func:`barleydem.runner.execute` (tests).
    executor : LocalExecutor or DaskExecutor, optional
        Where the runs go (default: ``LocalExecutor(jobs)``); see :mod:`barleydem.campaign.executors`.
    seed_salt : str, optional
        Mixed into every run's seed (default none: the seeds follow from stage, point and
        replicate alone).  Campaigns of one scenario that must not share engine seeds, e.g. the
        calibrations of several twin targets whose verification heaps would otherwise start from
        the same packings, get salts of their own.

    Raises
    ------
    CampaignError
        Another scenario's folder, an unreadable ``scenario.json``, a folder that cannot
        be written, or a folder in use by another live process (:class:`CampaignLocked`).
    """

    def __init__(self, root: Path | str, scenario, jobs: int = 1, policy: str = "retry", max_retries: int = 2,
                 progress: ProgressFn | None = None, execute: Callable | None = None,
                 executor=None, seed_salt: str = "") -> None:
        if policy not in POLICIES:
            raise ValueError(f"unknown failure policy {policy!r}; use one of {', '.join(POLICIES)}")
        self.root = Path(root)
        self.sc = scenario
        self.executor = executor or LocalExecutor(jobs)
        self.jobs = self.executor.jobs
        self.policy = policy
        self.seed_salt = str(seed_salt)
        self.max_retries = max(0, int(max_retries))
        self.progress = progress
        self._execute = execute or runner.execute
        self.test = get_test(scenario.test)
        self.shared_specimens = bool(self.test.seed_shared_across_points(scenario.params))
        self.hash = scenario_hash(scenario)
        self.runs_dir = self.root / "runs"
        self.designs_dir = self.root / "designs"
        self._engine_version: str | None = None
        self._lock = threading.Lock()
        self.stages: list[StageResult] = []
        self.policy_history: list[dict[str, Any]] = []
        self._disk_lock = CampaignLock(self.root / ".lock")
        self._freeze()
        try:
            self.hashes = ResultHashes(self.root)
            self.hashes.verify_store(self.runs_dir, self.test.name)
        except (ValueError, ResultChanged) as exc:
            self.close()
            raise CampaignError(str(exc)) from None

    # -------------------------------------------------------------- set-up
    def _freeze(self) -> None:
        sj = self.root / "scenario.json"
        old = None
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            if sj.is_file():
                old = read_json_object(sj, "scenario.json")
        except ValueError as exc:
            raise CampaignError(str(exc)) from None
        except OSError as exc:
            raise CampaignError(f"{self.root}: cannot use this folder as a campaign: {exc.strerror or exc}") from None
        if old is not None and old.get("hash") != self.hash:
            raise CampaignError(
                f"{self.root} holds a campaign of another scenario ({old.get('name')!r}, hash "
                f"{old.get('hash')}); this scenario {self.sc.name!r} has hash {self.hash}. "
                f"Use another --campaign folder (finished runs are never overwritten).")
        try:
            self._disk_lock.acquire()
        except LockHeld as exc:
            raise CampaignLocked(str(exc)) from None
        except OSError as exc:
            raise CampaignError(f"{exc.filename or self._disk_lock.path}: cannot take the campaign lock: "
                                f"{exc.strerror or exc}") from None
        self._finalizer = weakref.finalize(self, self._disk_lock.release)
        try:
            self._write_identity(sj, old)
            self.policy_history = record_policy(self.root, self.policy, self.max_retries)
        except OSError as exc:
            self.close()
            raise CampaignError(f"{self.root}: cannot write the campaign files: {exc.strerror or exc}") from None

    def _write_identity(self, sj: Path, old: dict | None) -> None:
        """scenario.json and scenario.toml (either recreated if missing; both made before writing)."""
        header = (f"# frozen copy of {self.sc.source}\n# campaign scenario hash {self.hash}\n"
                  f"# scenario.json holds the effective scenario (after any --contacts overrides)\n")
        body = frozen_text(self.sc)  # a file with a base is frozen fully resolved
        toml_text = header + body
        ident = {"name": self.sc.name, "hash": self.hash, "source": self.sc.source,
                 "scenario": scenario_dict(self.sc)}
        self.runs_dir.mkdir(exist_ok=True)
        self.designs_dir.mkdir(exist_ok=True)
        if old is None:
            runner.write_json_atomic(sj, ident)
        else:
            log.info("resuming campaign %s (scenario %s, hash %s)", self.root, self.sc.name, self.hash)
        frozen = self.root / "scenario.toml"
        try:
            have = frozen.read_text()   # the header names the source as it was given the first time
            ok = have.endswith(body) and f"# campaign scenario hash {self.hash}\n" in have
        except (OSError, UnicodeDecodeError):
            ok = False
        if not ok:
            if frozen.exists():
                log.warning("%s is not the frozen copy of this campaign's scenario (damaged or edited); "
                            "written again", frozen)
            write_text_atomic(toml_text, frozen)

    def failure_policy(self) -> dict[str, Any]:
        """The policy for the record: policy, max_retries, and the history when it changed."""
        out: dict[str, Any] = {"policy": self.policy, "max_retries": self.max_retries}
        if len(self.policy_history) > 1:
            out["history"] = self.policy_history
        return out

    def close(self) -> None:
        """Release the campaign folder (also done when the object is collected or at exit)."""
        self._disk_lock.release()

    def __enter__(self) -> "Campaign":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def engine_version(self) -> str:
        """The engine's version string where the runs run (part of every run id); raises EngineNotFound."""
        if self._engine_version is None:
            self._engine_version = self.executor.engine_version(self.test.engine, self.sc.machine.executable)
        return self._engine_version

    def scenario_at(self, values: Mapping[str, float]):
        """The scenario with factor ids set to natural ``values``."""
        return self.sc.with_params(dict(values), source="campaign")

    # -------------------------------------------------------------- a stage
    def run_stage(self, kind: str, points: Sequence[Mapping[str, float]], coded: np.ndarray | None = None,
                  factors: Sequence[str] = (), low: Sequence[float] = (), high: Sequence[float] = (),
                  replicates: int | None = None) -> StageResult:
        """Run every design point ``replicates`` times with derived seeds.

        Parameters
        ----------
        kind : str
            Stage kind (``pb``, ``path``, ``bbd``, ``verify_chosen`` ...); the stage is
            named ``NN_kind`` with NN its position in this campaign's sequence.
        points : sequence of mapping
            Natural values of every scenario factor (id -> value) per design point.
        coded, factors, low, high
            The stage's coded design over its own factors (for the CSV and the fits).
        replicates : int, optional
            Seeds per point (default ``calibration.replicates``).

        Returns
        -------
        StageResult

        Raises
        ------
        StageFailed
            Every run of the stage failed (whatever the policy: nothing to analyse).
        CampaignAborted
            Policy ``abort`` and at least one run failed (after the whole batch ran).
        EngineNotFound
            The engine is not installed (every run would fail).
        """
        name = f"{len(self.stages) + 1:02d}_{kind}"
        reps = self.sc.calibration.replicates if replicates is None else int(replicates)
        self.engine_version()  # fail early, before any run starts
        k = len(factors)
        stage = StageResult(name, [], np.zeros((0, k)), list(factors), np.asarray(low, float),
                            np.asarray(high, float), replicates=reps)
        self.stages.append(stage)
        if len(points):
            self.add_points(stage, points, coded)
        return stage

    def add_points(self, stage: StageResult, points: Sequence[Mapping[str, float]],
                   coded: np.ndarray | None = None, label: str | None = None) -> list[RunRecord]:
        """Append design points to ``stage`` and run their replicates (a steepest path grows so).

        ``label`` names the batch in progress reports (default: the stage name).

        Returns
        -------
        list of RunRecord
            The new points' records.

        Raises
        ------
        StageFailed, CampaignAborted, EngineNotFound
            As :meth:`run_stage`.
        """
        k = len(stage.factors)
        coded = np.zeros((len(points), k)) if coded is None else np.asarray(coded, float).reshape(len(points), k)
        first = stage.coded.shape[0]
        stage.coded = np.vstack([stage.coded, coded])
        reps = stage.replicates
        keys = self._seed_keys(stage, first, points)
        new = [RunRecord(stage.name, first + p, r, 0, self.seed(stage.name, keys[p], r, 0), "", dict(pt),
                         seed_key=keys[p])
               for p, pt in enumerate(points) for r in range(reps)]
        return self._run_new(stage, new, label)

    def seed(self, stage: str, point: int, replicate: int, attempt: int = 0) -> int:
        """The engine seed of one replicate run (:func:`derive_seed`, salted by ``seed_salt``)."""
        return derive_seed(f"{stage}@{self.seed_salt}" if self.seed_salt else stage, point, replicate, attempt)

    def _seed_keys(self, stage: StageResult, first: int, points: Sequence[Mapping[str, float]]) -> list[int]:
        """The point index each new point's seeds derive from.

        Its own index, unless the test shares a seed's prepared specimen across design points
        (:meth:`VirtualTest.seed_shared_across_points`): then every distinct point of the stage
        derives from index ``j``, where ``j`` counts the earlier points with the same values (0 for
        the first), so replicate ``r`` of all distinct points shares one specimen while repeated
        points (response-surface centres) still get seeds of their own.
        """
        if not self.shared_specimens:
            return [first + p for p in range(len(points))]
        seen: list[dict] = [dict(r.values) for r in stage.records if r.replicate == 0]
        keys = []
        for pt in points:
            keys.append(sum(v == dict(pt) for v in seen))
            seen.append(dict(pt))
        return keys

    def add_replicates(self, stage: StageResult, upto: int, points: Sequence[int],
                       label: str | None = None) -> list[RunRecord]:
        """Raise the seeds of the given design points of ``stage`` to ``upto`` and run the new ones.

        The new replicates get the seeds they would have had had ``upto`` been planned from the
        start (:func:`derive_seed` of stage, point and replicate index), so a resumed campaign
        finds them in the store.  ``stage.replicates`` becomes ``upto``.

        Returns
        -------
        list of RunRecord
            The added records (none when every point already has ``upto`` seeds).

        Raises
        ------
        StageFailed, CampaignAborted, EngineNotFound
            As :meth:`run_stage`.
        """
        have: dict[int, int] = {}
        first: dict[int, RunRecord] = {}
        for run in stage.records:
            have[run.point] = max(have.get(run.point, 0), run.replicate + 1)
            first.setdefault(run.point, run)
        new = [RunRecord(stage.name, p, r, 0, self.seed(stage.name, _key(first[p]), r, 0), "",
                         dict(first[p].values), seed_key=first[p].seed_key)
               for p in points for r in range(have[p], int(upto))]
        stage.replicates = max(stage.replicates, int(upto))
        return self._run_new(stage, new, label) if new else []

    def _run_new(self, stage: StageResult, new: list[RunRecord], label: str | None) -> list[RunRecord]:
        """Give ``new`` their run ids, add them to ``stage`` in design order, run them, write the CSVs."""
        # the design with its run ids, before anything runs (an interrupted stage is documented)
        for run in new:
            run.run_id = RunSpec.create(self.test, self.scenario_at(run.values).params, run.seed,
                                        self.engine_version()).run_id
        stage.records.extend(new)
        stage.records.sort(key=lambda x: (x.point, x.replicate))
        self._write_design(stage)
        t0 = time.monotonic()
        try:
            self._run_batch(stage, new, label or stage.name)
        except ResultChanged as exc:
            raise CampaignError(str(exc)) from None
        finally:
            stage.wall_s += time.monotonic() - t0
            self._write_design(stage)
            self._write_results(stage)
        self._raise_failures(stage, new)
        log.info("stage %s: %s", stage.name, stage.summary())
        return new

    def _raise_failures(self, stage: StageResult, new: Sequence[RunRecord]) -> None:
        if new and not stage.ok() and all(r.status == STANDING for r in stage.records):
            raise StageFailed(
                f"every run of stage {stage.name} stood as a column in the lifted tube ({len(stage.records)} "
                f"replicate(s); collapsed false: barleydem.responses.repose.classify_collapse), so there is no heap "
                f"to measure: the scenario's stems do not form a heap (more stems, a different tube ratio or "
                f"other contact values)", list(stage.records))
        if new and not stage.ok():
            kinds = collections.Counter(r.error_kind for r in new)
            first = next(r for r in new if r.status != "ok")
            raise StageFailed(
                f"every run of stage {stage.name} failed ({len(new)} replicate(s); "
                + ", ".join(f"{k} {n}" for k, n in kinds.most_common())
                + f"); e.g. point {first.point} seed {first.seed}: {first.error_kind}: {first.error[:300]} "
                f"(see {self.runs_dir / f'{self.test.name}-{first.run_id}' / 'FAILED.json'}). Nothing is left "
                f"to analyse: fix the cause and rerun (finished runs are kept; under --on-failure retry the "
                f"failed replicates get new seeds)", [r for r in new if r.status != "ok"])
        failed = [r for r in new if r.status == "failed"]
        if failed:
            raise CampaignAborted(
                f"stage {stage.name}: {len(failed)} run(s) failed and the failure policy is 'abort': "
                + "; ".join(f"point {r.point} seed {r.seed} ({r.run_id}): {r.error_kind}: {r.error[:200]}"
                            for r in failed[:5]), failed)

    # -------------------------------------------------------------- files
    def _responses(self) -> list[str]:
        resp = self.sc.target.response if self.sc.target else None
        return list(dict.fromkeys([*([resp] if resp else []), *self.test.RESPONSES]))

    def _write_design(self, stage: StageResult) -> None:
        resp = self.sc.target.response if self.sc.target else "response"
        write_csv_atomic(design_frame(stage, resp), self.designs_dir / f"{stage.name}.csv")

    def _write_results(self, stage: StageResult) -> None:
        """Replace the stage's rows of results.csv by its replicates with a result."""
        path = self.root / "results.csv"
        with self._lock:
            df = merge_results(read_results(path), stage, [f.id for f in self.sc.factors], self._responses())
            write_csv_atomic(df, path)
            self.hashes.save()

    def retire_stale(self) -> list[Path]:
        """Move what an earlier invocation wrote for stages this one did not reach or named otherwise
        (design CSVs, their rows of results.csv) to ``superseded/<time>/``; the files moved.

        Called when a calibration ends: the campaign folder then holds the path of its record only.
        """
        with self._lock:
            return retire_stale(self.root, [s.name for s in self.stages])

    def active_wall_s(self) -> float:
        """Wall time during which at least one of the campaign's finished runs was running, over
        every invocation (a campaign stopped and resumed in another session counts its sessions,
        not the time between them).  Each run's interval is from its ``spec.json`` (written when
        it starts, before its prerequisites such as a shared packing) to its ``result.json``;
        overlapping runs count once (:func:`merged_length`).  Python's own time between stages is
        not in it (seconds against the runs' minutes)."""
        spans = []
        for stage in self.stages:
            for run in stage.records:
                d = self.runs_dir / f"{self.test.name}-{run.run_id}"
                try:
                    spans.append(((d / "spec.json").stat().st_mtime, (d / "result.json").stat().st_mtime))
                except OSError:  # not finished, or its folder is gone
                    continue
        return merged_length(spans)

    def failures(self) -> list[dict[str, Any]]:
        """Every failed attempt of every stage run so far (JSON-ready)."""
        out = []
        for stage in self.stages:
            for run in stage.records:
                for fa in run.failed_attempts:
                    out.append({"stage": stage.name, "point": run.point, "replicate": run.replicate, **fa,
                                "outcome": run.status})
        return out

