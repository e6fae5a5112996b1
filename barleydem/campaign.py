"""A calibration campaign on disk: frozen scenario, stage designs, runs, results, resume.

Layout::

    <campaign>/
      scenario.toml        frozen copy of the scenario file (header: its hash)
      scenario.json        the effective scenario (after --contacts) and its hash
      designs/NN_stage.csv one row per run (design point x seed replicate) with its run id
      runs/<test>-<id>/    run folders written by :func:`barleydem.runner.execute`
      results.csv          one row per finished run, all stages
      calibration.json     written by :mod:`barleydem.calibrate`
      report.md, report/   written by :mod:`barleydem.report`

Resume: seeds are derived from (stage, point, replicate, attempt) and run ids are
content hashes, so rerunning the same command meets the same run folders; a finished
run (``result.json``) is returned from disk, a failed one (``FAILED.json``) counts as
failed again without rerunning (a crash is data), except when the engine was not found.

Failures: a failed run never stops its batch.  When the batch is done the policy
decides: ``retry`` runs the replicate again with a new seed (up to ``max_retries``
times), ``drop`` leaves it out of the analysis, ``abort`` raises
:class:`CampaignAborted` naming the failed runs.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from . import engines
from . import runner
from .engines import EngineError, EngineNotFound
from .records import RunRecord, StageResult
from .runspec import RunSpec
from .scenario import calibration_dict
from .scenario_toml import frozen_text
from .templates import TemplateError
from .virtual import get_test
from .virtual.base import ResultError

log = logging.getLogger(__name__)

__all__ = ["POLICIES", "CampaignError", "CampaignAborted", "RunRecord", "StageResult", "Campaign",
           "scenario_dict", "scenario_hash", "derive_seed", "param_limits"]

POLICIES = ("retry", "drop", "abort")
#: FAILED.json kinds that are not a property of the run and are tried again on resume
RERUN_KINDS = frozenset({"engine_not_found"})
_RUN_ERRORS = (EngineError, ResultError, TemplateError, OSError, ValueError)


class CampaignError(RuntimeError):
    """The campaign folder cannot be used (e.g. it holds another scenario)."""


class CampaignAborted(RuntimeError):
    """Runs failed and the failure policy is ``abort``.

    Attributes
    ----------
    failures : list of RunRecord
    """

    def __init__(self, message: str, failures: Sequence["RunRecord"]) -> None:
        super().__init__(message)
        self.failures = list(failures)


# ------------------------------------------------------------------ scenario identity
def scenario_dict(sc) -> dict[str, Any]:
    """The parts of a scenario that determine the campaign's runs and decisions.

    The machine section (time limit, executable) and the file name are left out: they
    do not change a result (the engine version is part of every run id anyway).
    """
    def plain(v):
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v

    return {
        "name": sc.name, "test": sc.test,
        "params": {k: plain(v) for k, v in dataclasses.asdict(sc.params).items()},
        "factors": [dataclasses.asdict(f) for f in sc.factors],
        "target": None if sc.target is None else {k: plain(v) for k, v in dataclasses.asdict(sc.target).items()},
        "calibration": {k: plain(v) for k, v in calibration_dict(sc.calibration).items()},
    }


def scenario_hash(sc) -> str:
    """SHA-256 (16 hex digits) of the canonical JSON of :func:`scenario_dict`."""
    text = json.dumps(scenario_dict(sc), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def derive_seed(stage: str, point: int, replicate: int, attempt: int = 0) -> int:
    """Deterministic engine seed of one replicate run, in ``[1, 2**31 - 2]``.

    Parameters
    ----------
    stage : str
        Stage name (e.g. ``"01_pb"``); different stages never share seeds.
    point, replicate, attempt : int
        0-based design point, seed replicate and retry attempt.
    """
    h = hashlib.sha256(f"barleydem:{stage}:{point}:{replicate}:{attempt}".encode()).digest()
    return 1 + int.from_bytes(h[:8], "big") % (2**31 - 2)


def param_limits(sc, name: str) -> tuple[float, float]:
    """Allowed range ``(lo, hi)`` of parameter ``name`` (field metadata; +-inf when open)."""
    for f in dataclasses.fields(type(sc.params)):
        if f.name == name:
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            return (-math.inf if lo is None else float(lo), math.inf if hi is None else float(hi))
    raise KeyError(name)


ProgressFn = Callable[[str, int, int, float | None, Mapping[str, int]], None]


# ------------------------------------------------------------------ campaign
class Campaign:
    """The on-disk store of one calibration campaign.

    Parameters
    ----------
    root : path
        Campaign folder (created if missing).
    scenario : barleydem.scenario.Scenario
        The effective scenario.  A folder started with another scenario (different
        :func:`scenario_hash`) is refused with :class:`CampaignError`.
    jobs : int
        Engine runs side by side (threads; each engine run is a subprocess).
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
    """

    def __init__(self, root: Path | str, scenario, jobs: int = 1, policy: str = "retry", max_retries: int = 2,
                 progress: ProgressFn | None = None, execute: Callable | None = None) -> None:
        if policy not in POLICIES:
            raise ValueError(f"unknown failure policy {policy!r}; use one of {', '.join(POLICIES)}")
        self.root = Path(root)
        self.sc = scenario
        self.jobs = max(1, int(jobs))
        self.policy = policy
        self.max_retries = max(0, int(max_retries))
        self.progress = progress
        self._execute = execute or runner.execute
        self.test = get_test(scenario.test)
        self.hash = scenario_hash(scenario)
        self.runs_dir = self.root / "runs"
        self.designs_dir = self.root / "designs"
        self._engine_version: str | None = None
        self._lock = threading.Lock()
        self.stages: list[StageResult] = []
        self._freeze()

    # -------------------------------------------------------------- set-up
    def _freeze(self) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        self.runs_dir.mkdir(exist_ok=True)
        self.designs_dir.mkdir(exist_ok=True)
        sj = self.root / "scenario.json"
        if sj.is_file():
            old = json.loads(sj.read_text())
            if old.get("hash") != self.hash:
                raise CampaignError(
                    f"{self.root} holds a campaign of another scenario ({old.get('name')!r}, hash "
                    f"{old.get('hash')}); this scenario {self.sc.name!r} has hash {self.hash}. "
                    f"Use another --campaign folder (finished runs are never overwritten).")
            log.info("resuming campaign %s (scenario %s, hash %s)", self.root, self.sc.name, self.hash)
            return
        runner.write_json_atomic(sj, {"name": self.sc.name, "hash": self.hash, "source": self.sc.source,
                                      "scenario": scenario_dict(self.sc)})
        text = frozen_text(self.sc)  # a file with a base is frozen fully resolved
        header = (f"# frozen copy of {self.sc.source}\n# campaign scenario hash {self.hash}\n"
                  f"# scenario.json holds the effective scenario (after any --contacts overrides)\n")
        (self.root / "scenario.toml").write_text(header + text)

    def engine_version(self) -> str:
        """The engine's version string (part of every run id); raises EngineNotFound."""
        if self._engine_version is None:
            eng = engines.get_engine(self.test.engine, self.sc.machine.executable)
            self._engine_version = eng.version()
        return self._engine_version

    def scenario_at(self, values: Mapping[str, float]):
        """The scenario with factor ids set to natural ``values``."""
        return self.sc.with_params(dict(values), source="campaign")

    # -------------------------------------------------------------- one run
    def _run_one(self, run: RunRecord) -> tuple[RunRecord, dict | None, dict | None]:
        sc = self.scenario_at(run.values)
        run_spec = RunSpec.create(self.test, sc.params, run.seed, self.engine_version())
        run.run_id = run_spec.run_id
        rdir = runner.run_folder(self.runs_dir, run_spec)
        failed = rdir / "FAILED.json"
        if failed.is_file() and not (rdir / "result.json").is_file():
            try:
                info = json.loads(failed.read_text())
            except (OSError, ValueError):
                info = {"kind": "unreadable", "message": "FAILED.json unreadable"}
            if info.get("kind") not in RERUN_KINDS:
                info["cached"] = True
                return run, None, info
        try:
            res = self._execute(sc, run.seed, self.runs_dir)
        except EngineNotFound:
            raise
        except _RUN_ERRORS as exc:
            info = exc.to_dict() if isinstance(exc, EngineError) else {
                "kind": getattr(exc, "kind", type(exc).__name__), "message": str(exc)}
            info["cached"] = False
            return run, None, info
        return run, res, None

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
        CampaignAborted
            Policy ``abort`` and at least one run failed (after the whole batch ran).
        EngineNotFound
            The engine is not installed (every run would fail).
        """
        name = f"{len(self.stages) + 1:02d}_{kind}"
        reps = self.sc.calibration.replicates if replicates is None else int(replicates)
        self.engine_version()  # fail early, before any thread starts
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
        CampaignAborted, EngineNotFound
            As :meth:`run_stage`.
        """
        k = len(stage.factors)
        coded = np.zeros((len(points), k)) if coded is None else np.asarray(coded, float).reshape(len(points), k)
        first = stage.coded.shape[0]
        stage.coded = np.vstack([stage.coded, coded])
        reps = stage.replicates
        new = [RunRecord(stage.name, first + p, r, 0, derive_seed(stage.name, first + p, r, 0), "", dict(pt))
               for p, pt in enumerate(points) for r in range(reps)]
        # the design with its run ids, before anything runs (an interrupted stage is documented)
        for run in new:
            run.run_id = RunSpec.create(self.test, self.scenario_at(run.values).params, run.seed,
                                        self.engine_version()).run_id
        stage.records.extend(new)
        self._write_design(stage)
        t0 = time.monotonic()
        try:
            self._run_batch(stage, new, label or stage.name)
        finally:
            stage.wall_s += time.monotonic() - t0
            self._write_design(stage)
            self._write_results(stage)
        failed = [r for r in new if r.status == "failed"]
        if failed:
            raise CampaignAborted(
                f"stage {stage.name}: {len(failed)} run(s) failed and the failure policy is 'abort': "
                + "; ".join(f"point {r.point} seed {r.seed} ({r.run_id}): {r.error_kind}: {r.error[:200]}"
                            for r in failed[:5]), failed)
        log.info("stage %s: %s", stage.name, stage.summary())
        return new

    def _run_batch(self, stage: StageResult, records: Sequence[RunRecord], label: str) -> None:
        total = len(records)
        done = 0
        counts = {"cached": 0, "failed": 0, "retried": 0}
        pending = list(records)
        with ThreadPoolExecutor(max_workers=self.jobs, thread_name_prefix="barleydem-run") as pool:
            futs = {pool.submit(self._run_one, run) for run in pending}
            try:
                while futs:
                    finished, futs = wait(futs, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        run, res, info = fut.result()
                        if res is not None:
                            self._accept(run, res)
                            if run.status == "dropped":
                                stage.n_dropped += 1
                            if run.cached:
                                stage.n_cached += 1
                                counts["cached"] += 1
                            else:
                                stage.n_engine_runs += 1
                            done += 1
                        else:
                            if not info.get("cached"):
                                stage.n_engine_runs += 1
                            stage.n_failed += 1
                            counts["failed"] += 1
                            retry = self._on_failure(run, info)
                            if retry:
                                counts["retried"] += 1
                                futs.add(pool.submit(self._run_one, run))
                            else:
                                if run.status == "dropped":
                                    stage.n_dropped += 1
                                done += 1
                        if self.progress is not None:
                            self.progress(label, done, total, None, dict(counts))
            except BaseException:
                for f in futs:
                    f.cancel()
                raise

    def _accept(self, run: RunRecord, res: Mapping[str, Any]) -> None:
        resp = self.sc.target.response if self.sc.target else None
        run.status = "ok"
        run.cached = bool(res.get("cached", False))
        run.run_id = str(res.get("run_id", run.run_id))
        run.responses = {k: v for k, v in res.items()
                         if isinstance(v, (int, float, str, bool)) and k not in ("run_dir",)}
        run.wall_s = float(res.get("wall_s", 0.0) or 0.0)
        run.engine_cpu_s = float(res.get("engine_cpu_s", 0.0) or 0.0)
        val = res.get(resp) if resp else None
        try:
            run.response = float(val)
        except (TypeError, ValueError):
            run.response = math.nan
        if not math.isfinite(run.response):
            # a run without a usable response is a failed run for the analysis
            run.status = "dropped" if self.policy != "abort" else "failed"
            run.error_kind, run.error = "no_response", f"response {resp!r} is {val!r}"
            log.warning("run %s (seed %d) has no finite %s; %s", run.run_id, run.seed, resp, run.status)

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
            run.seed = derive_seed(run.stage, run.point, run.replicate, run.attempt)
            return True
        run.status = "failed" if self.policy == "abort" else "dropped"
        return False

    # -------------------------------------------------------------- files
    def _design_frame(self, stage: StageResult) -> pd.DataFrame:
        resp = self.sc.target.response if self.sc.target else "response"
        rows = []
        for run in stage.records:
            row = {"stage": stage.name, "point": run.point, "replicate": run.replicate,
                   "attempt": run.attempt, "seed": run.seed, "run_id": run.run_id, "status": run.status}
            for j, fid in enumerate(stage.factors):
                row[f"{fid}_coded"] = float(stage.coded[run.point, j])
            for fid, v in run.values.items():
                row[fid] = v
            row[resp] = run.response
            row["failed_attempts"] = len(run.failed_attempts)
            rows.append(row)
        return pd.DataFrame(rows)

    def _write_design(self, stage: StageResult) -> None:
        _write_csv_atomic(self._design_frame(stage), self.designs_dir / f"{stage.name}.csv")

    def _write_results(self, stage: StageResult) -> None:
        """Upsert the stage's finished runs into results.csv (keyed by run id)."""
        path = self.root / "results.csv"
        with self._lock:
            old = pd.read_csv(path) if path.is_file() and path.stat().st_size else pd.DataFrame()
            rows = []
            for run in stage.ok():
                row = {"stage": stage.name, "point": run.point, "replicate": run.replicate,
                       "attempt": run.attempt, "seed": run.seed, "run_id": run.run_id}
                row.update({fid: v for fid, v in run.values.items()})
                row.update({k: v for k, v in run.responses.items()
                            if k not in row and k not in ("cached", "seed", "run_id")})
                rows.append(row)
            new = pd.DataFrame(rows)
            if not old.empty and not new.empty:
                old = old[~old["run_id"].astype(str).isin(set(new["run_id"].astype(str)))]
            df = pd.concat([old, new], ignore_index=True) if not old.empty else new
            if not df.empty:
                df = df.sort_values(["stage", "point", "replicate"], kind="stable")
            _write_csv_atomic(df, path)

    def failures(self) -> list[dict[str, Any]]:
        """Every failed attempt of every stage run so far (JSON-ready)."""
        out = []
        for stage in self.stages:
            for run in stage.records:
                for fa in run.failed_attempts:
                    out.append({"stage": stage.name, "point": run.point, "replicate": run.replicate, **fa,
                                "outcome": run.status})
        return out


def _write_csv_atomic(df: pd.DataFrame, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    df.to_csv(tmp, index=False, float_format="%.10g")
    tmp.replace(path)
