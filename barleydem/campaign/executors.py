"""Where a campaign's engine runs go: a local pool of threads, or a Dask cluster.

Both run one engine run per task through :func:`attempt`, which returns data only
(``(result, None)`` or ``(None, failure)``), so the campaign collects the outcomes the same
way from either.  Each thread of the local pool waits on one engine subprocess; a Dask task
runs :func:`barleydem.runner.execute` on a worker, whose run folders must be on a file
system shared with the campaign process (the campaign passes absolute paths).

A cluster on SLURM / PBS: start a scheduler and workers with dask-jobqueue (docs/cluster.md)
and pass its address: ``barleydem calibrate rigid --executor dask --scheduler tcp://HOST:8786``
(or ``[machine] executor = "dask"``, ``scheduler = "..."`` in the scenario).
"""
from __future__ import annotations

import json
import logging
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from barleydem import engines
from barleydem.engines import EngineError, EngineNotFound
from barleydem.runner import DISK_ERRORS
from barleydem.virtual.base import ResultError
from barleydem.virtual.templates import TemplateError

log = logging.getLogger(__name__)

__all__ = ["EXECUTORS", "ExecutorError", "attempt", "LocalExecutor", "DaskExecutor", "DaskOptions", "DASK_DEFAULTS",
           "make_executor"]

EXECUTORS = ("local", "dask")
#: errors of one run: recorded in its FAILED.json, handled by the failure policy
RUN_ERRORS = (EngineError, ResultError, TemplateError, OSError, ValueError, ArithmeticError)


@dataclass(frozen=True)
class DaskOptions:
    """How a Dask executor connects (a test passes ``dataclasses.replace(DASK_DEFAULTS, ...)``).

    Attributes
    ----------
    connect_timeout_s : float
        How long a new Dask client waits for its scheduler (and for a scheduler file to appear).
    """

    connect_timeout_s: float = 20.0


DASK_DEFAULTS = DaskOptions()


class ExecutorError(RuntimeError):
    """The executor cannot be used (no scheduler there, dask not installed)."""


def failure_info(exc: BaseException) -> dict[str, Any]:
    """The JSON-able failure record of a run error (kind, message, ...)."""
    if isinstance(exc, EngineError):
        return exc.to_dict()
    return {"kind": getattr(exc, "kind", type(exc).__name__), "message": str(exc)}


def attempt(execute: Callable, scenario, seed: int, root: str) -> tuple[dict | None, dict | None]:
    """Run ``execute(scenario, seed, root)`` once; errors of the run come back as data.

    Returns
    -------
    (result, None) or (None, failure)
        ``failure`` holds ``kind`` and ``message`` (``engine_not_found`` included: the
        campaign raises it on its side, where it stops everything).
    """
    try:
        return execute(scenario, seed, Path(root)), None
    except EngineNotFound as exc:
        return None, failure_info(exc)
    except OSError as exc:
        if exc.errno in DISK_ERRORS:  # the file system's, not the run's: stops the campaign
            raise
        return None, failure_info(exc)
    except RUN_ERRORS as exc:
        return None, failure_info(exc)


def _engine_version(engine: str, executable: str) -> str:
    return engines.get_engine(engine, executable).version()


class LocalExecutor:
    """``jobs`` engine runs side by side on this machine (threads, each waits on a subprocess)."""

    name = "local"

    def __init__(self, jobs: int = 1) -> None:
        self.jobs = max(1, int(jobs))
        self._pool: ThreadPoolExecutor | None = None

    def engine_version(self, engine: str, executable: str) -> str:
        """The engine's version string where the runs will run (here)."""
        return _engine_version(engine, executable)

    def open(self) -> None:
        """Start the pool (before a batch)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=self.jobs, thread_name_prefix="barleydem-run")

    def submit(self, fn: Callable, *args: Any):
        """Start ``fn(*args)``; a future with ``add_done_callback``, ``result``, ``cancel``."""
        self.open()
        return self._pool.submit(fn, *args)

    def lost(self, exc: BaseException) -> bool:
        """True when ``exc`` from a future means the worker was lost (never for threads)."""
        return False

    def close(self) -> None:
        """Wait for running tasks to end and stop the pool (after a batch)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def describe(self) -> str:
        """One line for the CLI."""
        return f"{self.jobs} local job{'s' if self.jobs > 1 else ''}"


class DaskExecutor:
    """Engine runs as tasks of a dask.distributed cluster.

    Parameters
    ----------
    scheduler : str, optional
        The scheduler's address (``tcp://host:8786``) or the path of a scheduler file
        (``*.json``, as written by ``dask scheduler --scheduler-file``).
    client : distributed.Client, optional
        An existing client (tests, notebooks) instead of ``scheduler``.
    opts : DaskOptions, optional
        How to connect (how long to wait for the scheduler).
    """

    name = "dask"

    def __init__(self, scheduler: str = "", client=None, opts: DaskOptions = DASK_DEFAULTS) -> None:
        try:
            import distributed
        except ImportError as exc:  # pragma: no cover - a dependency of barleydem
            raise ExecutorError("the dask executor needs dask.distributed: pip install 'dask[distributed]'") from exc
        self._distributed = distributed
        self._own = client is None
        timeout_s = opts.connect_timeout_s
        if client is None:
            if not scheduler:
                raise ExecutorError("the dask executor needs a scheduler: --scheduler ADDRESS "
                                    "(or [machine] scheduler = \"tcp://HOST:PORT\")")
            address = _scheduler_address(scheduler, timeout_s) if scheduler.endswith(".json") else scheduler
            try:
                client = distributed.Client(address, timeout=timeout_s)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from None
        self.client = client
        self.scheduler = scheduler or str(getattr(client.scheduler, "address", ""))
        if self._own and logging.getLogger().getEffectiveLevel() > logging.INFO:
            # a connection that drops is reported by the campaign; distributed's own log of it carries
            # tracebacks of its internals (shown with barleydem -v)
            _quiet_distributed(logging.ERROR)

    @property
    def jobs(self) -> int:
        """Worker threads in the cluster now (for messages; the scheduler does the queueing)."""
        return max(1, sum(self.client.nthreads().values()))

    def engine_version(self, engine: str, executable: str) -> str:
        """The engine's version string as a worker sees it (the run ids are the workers')."""
        fut = self.client.submit(_engine_version, engine, executable, pure=False)
        try:
            return fut.result()
        except EngineNotFound:
            raise
        except Exception as exc:
            raise ExecutorError(f"cannot ask a Dask worker for the {engine} version: {exc}") from None

    def open(self) -> None:
        """Nothing to start: the cluster runs already."""

    def submit(self, fn: Callable, *args: Any):
        """Submit ``fn(*args)`` as one task (never merged with another: ``pure=False``).

        Raises
        ------
        ExecutorError
            The scheduler is gone (killed, its job ended): rerun to resume.
        """
        try:
            return self.client.submit(fn, *args, pure=False)
        except Exception as exc:
            raise self._gone(exc) from None

    def _gone(self, exc: BaseException) -> ExecutorError:
        # from here on distributed only logs its reconnection attempts (with tracebacks); the
        # campaign reports the loss itself
        _quiet_distributed(logging.CRITICAL)
        return ExecutorError(f"the Dask scheduler {self.scheduler} is gone ({type(exc).__name__}: {exc}); finished "
                             f"runs are kept: start a scheduler and rerun the same command to resume")

    def _scheduler_lost(self, exc: BaseException) -> bool:
        return (self.client.status in ("closing", "closed", "failed") or "scheduler-connection-lost" in str(exc)
                or isinstance(exc, self._distributed.client.ClosedClientError))

    def lost(self, exc: BaseException) -> bool:
        """True when a task ended because its worker died or the task was cancelled.

        Raises
        ------
        ExecutorError
            The scheduler itself is gone (no resubmission can help), or the task failed outside
            its run (e.g. a worker with other software: barleydem's run errors come back as data).
        """
        d = self._distributed
        if self._scheduler_lost(exc):
            raise self._gone(exc)
        lost = (d.KilledWorker, d.comm.CommClosedError)
        if isinstance(exc, lost) or type(exc).__name__ in ("CancelledError", "FutureCancelledError"):
            return True
        raise ExecutorError(f"a Dask task failed outside its run ({type(exc).__name__}: {exc}); do the workers run "
                            f"the same barleydem and Python packages as this process? (distributed's "
                            f"Client.get_versions(check=True) compares them)")

    def close(self) -> None:
        """Nothing to stop between batches (the client lives as long as the executor)."""

    def shutdown(self) -> None:
        """Close the client if this executor opened it."""
        if self._own:
            try:
                self.client.close(timeout=5)
            except Exception as exc:  # the scheduler gone: nothing left to close
                log.debug("closing the Dask client: %s", exc)

    def describe(self) -> str:
        """One line for the CLI."""
        return f"Dask scheduler {self.scheduler} ({self.jobs} worker threads)"


def _quiet_distributed(level: int) -> None:
    """Raise the level of distributed's loggers (each has its own, from dask's logging config)."""
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name == "distributed" or name.startswith("distributed."):
            logger = logging.getLogger(name)
            logger.setLevel(max(level, logger.level))


def _scheduler_address(path: str, timeout_s: float) -> str:
    """The address in a scheduler file (``dask scheduler --scheduler-file``), waiting up to
    ``timeout_s`` for the file to appear (a scheduler starting in a batch job writes it).

    Raises
    ------
    ExecutorError
        No file within ``timeout_s``, or a file that is not a scheduler file.
    """
    file = Path(path)
    deadline = time.monotonic() + timeout_s
    while not file.is_file():
        if time.monotonic() >= deadline:
            raise ExecutorError(f"{file}: no Dask scheduler file appeared within {timeout_s:g} s (is the scheduler "
                                f"started with --scheduler-file {file}?)")
        time.sleep(0.2)
    try:
        info = json.loads(file.read_text())
    except (OSError, ValueError) as exc:
        raise ExecutorError(f"{file}: not a Dask scheduler file (JSON with the scheduler's address): {exc}") from None
    address = info.get("address") if isinstance(info, dict) else None
    if not isinstance(address, str) or "://" not in address:
        raise ExecutorError(f"{file}: not a Dask scheduler file (no \"address\": \"tcp://HOST:PORT\" in it)")
    return address


def make_executor(kind: str, jobs: int = 1, scheduler: str = "", dask: DaskOptions = DASK_DEFAULTS):
    """The executor named ``kind`` (``local`` or ``dask``; ``dask`` connects as ``dask`` says).

    Raises
    ------
    ExecutorError
        Unknown kind, no scheduler, scheduler unreachable.
    """
    if kind == "local":
        return LocalExecutor(jobs)
    if kind == "dask":
        return DaskExecutor(scheduler, opts=dask)
    raise ExecutorError(f"unknown executor {kind!r}; use one of {', '.join(EXECUTORS)}")
