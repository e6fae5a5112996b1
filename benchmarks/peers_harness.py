"""The bookkeeping of ``benchmarks/peers.py``: one shared run store, a ledger per repeat, budgets,
first hits, verification, and the registry of methods.

Every method reaches the engine only through :class:`Ledger` (black-box methods) or through
:meth:`Ledger.campaign_execute` (campaign methods, handed to :class:`barleydem.campaign.campaign.Campaign`
as its ``execute``).  Both call :func:`barleydem.runner.execute` into ONE run root shared by all
methods and repeats, so a run asked for twice (by two methods, two repeats, or a resumed
benchmark) is run once: the second request reads its ``result.json``.  Such a cached run still
counts as a run of the method that asked for it (it would have cost that method a run on its
own); its engine CPU is counted once overall (:func:`distinct_cpu`).

Resume: every method is deterministic given its seed (fixed engine seed for black-box runs,
seeded generators, coded points rounded to :data:`ROUND_CODED` decimals so a float's last bit
cannot change a run id), so rerunning a stopped benchmark replays each unfinished repeat from
the store without running anything it finished before; a finished repeat's outcome is read back
from ``results/<method>/r<k>.json`` (written atomically, with the settings it was run with).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from barleydem import runner
from barleydem.campaign.batch import RERUN_KINDS
from barleydem.campaign.campaign import derive_seed, scenario_hash
from barleydem.engines import EngineError, EngineNotFound
from barleydem.runspec import RunSpec
from barleydem.virtual import get_test
from barleydem.virtual.base import ResultError
from barleydem.virtual.templates import TemplateError

log = logging.getLogger("peers")

#: decimals of the coded points a black-box method runs (run ids must not depend on a float's last bits)
ROUND_CODED = 6
_RUN_ERRORS = (EngineError, ResultError, TemplateError, OSError, ValueError)


class BudgetExhausted(Exception):
    """The repeat asked for a run beyond its budget (deliberately not a ValueError or
    RuntimeError: neither the calibration driver nor the campaign may swallow it)."""


@dataclass
class Settings:
    """What a benchmark compares: one scenario, one budget and tolerance for every method."""

    scenario: Any                      # barleydem.scenario.Scenario
    out: Path
    budget: int = 80
    tolerance: float = 0.01            # relative: a run within 1 % of the target is a hit
    engine_seed: int = 1               # seed of every black-box run (`barleydem run`'s default)
    verify_runs: int = 5               # new seeds at a black-box method's answer (fewer when deterministic)
    jobs: int = 1
    cma_popsize: int = 8
    cma_sigma0: float = 0.5
    gl_samples: int = 27
    execute: Callable = runner.execute  # replaced in tests (interruptions)
    store_dir: Path | None = None       # default <out>/runs
    targets: tuple = ()                 # a physical data file's targets (history.Target), for methods that use several
    seed_salt: str = ""                 # the campaign methods' seed salt (a twin's, to reuse its calibration's runs)

    @property
    def store(self) -> Path:
        """The run root every method shares."""
        return Path(self.store_dir) if self.store_dir else Path(self.out) / "runs"

    @property
    def target(self) -> float:
        return float(self.scenario.target.value)

    @property
    def response(self) -> str:
        return self.scenario.target.response

    def fingerprint(self, method: str) -> dict[str, Any]:
        """The settings a method's repeat depends on (a stored outcome with others is not reused)."""
        d = {"scenario": scenario_hash(self.scenario), "budget": self.budget, "tolerance": self.tolerance,
             "engine_seed": self.engine_seed, "verify_runs": self.verify_runs}
        if self.targets:
            d["targets"] = [dataclasses.asdict(t) for t in self.targets]
        if self.seed_salt:
            d["seed_salt"] = self.seed_salt
        if method == "cma-es":
            d.update(popsize=self.cma_popsize, sigma0=self.cma_sigma0)
        if method == "grainlearning":
            d.update(samples=self.gl_samples)
        return d


@dataclass
class Evaluation:
    """One run a repeat asked for, in the order it asked."""

    index: int                          # 1-based position among the repeat's budgeted runs (0: verification)
    kind: str                           # "run" (within the budget) or "verify" (the harness's check of the answer)
    values: dict[str, float]            # natural factor values
    seed: int
    run_id: str = ""
    response: float | None = None
    engine_cpu_s: float = 0.0
    cached: bool = False
    error: str | None = None
    coded: list[float] | None = None

    def rel_error(self, target: float) -> float:
        """|response - target| / |target| (inf for a failed run)."""
        if self.response is None or not math.isfinite(self.response):
            return math.inf
        return abs(self.response - target) / abs(target)


@dataclass
class Outcome:
    """What one repeat of one method did and returned."""

    method: str
    repeat: int
    seed: int | None
    evaluations: list[Evaluation] = field(default_factory=list)
    answer: dict[str, float] | None = None          # the one set the method returns (natural values)
    status: str = ""                                 # the method's own word on how it ended
    verified: dict[str, Any] | None = None          # mean, rel_error_percent, n, values, how
    uncertainty: str = "none"                        # what the method reports beyond one set
    settings: dict[str, Any] = field(default_factory=dict)
    from_results: bool = False                       # read back from results/ (nothing ran now)

    def runs(self) -> list[Evaluation]:
        """The budgeted runs (verification excluded)."""
        return [e for e in self.evaluations if e.kind == "run"]

    def first_hit(self, target: float, tolerance: float) -> int | None:
        """1-based index of the first budgeted run within ``tolerance`` of ``target``, or None."""
        for e in self.runs():
            if e.rel_error(target) <= tolerance:
                return e.index
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON form (``results/<method>/r<k>.json``)."""
        return {**{k: v for k, v in dataclasses.asdict(self).items() if k not in ("evaluations", "from_results")},
                "evaluations": [dataclasses.asdict(e) for e in self.evaluations]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Outcome":
        """Read back :meth:`to_dict`."""
        evs = [Evaluation(**e) for e in d["evaluations"]]
        return cls(**{**{k: v for k, v in d.items() if k != "evaluations"}, "evaluations": evs, "from_results": True})


class Ledger:
    """The runs of one repeat, through the shared store, under its budget.

    Parameters
    ----------
    settings : Settings
    outcome : Outcome
        Receives every evaluation as it is asked for.
    """

    def __init__(self, settings: Settings, outcome: Outcome) -> None:
        self.s = settings
        self.out = outcome
        self.sc = settings.scenario
        self.box = self.sc.box
        self._lock = threading.Lock()
        self._test = get_test(self.sc.test)
        self._pending: dict[str, list[Evaluation]] = {}
        self.s.store.mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------ slots under the budget
    def _claim(self, values: Mapping[str, float], seed: int, kind: str, coded=None) -> Evaluation:
        with self._lock:
            n = len(self.out.runs())
            if kind == "run" and n >= self.s.budget:
                raise BudgetExhausted(f"{self.out.method} repeat {self.out.repeat}: budget of {self.s.budget} runs used")
            ev = Evaluation(n + 1 if kind == "run" else 0, kind, {k: float(v) for k, v in values.items()}, int(seed),
                            coded=None if coded is None else [float(c) for c in coded])
            self.out.evaluations.append(ev)
            return ev

    def _run(self, sc, ev: Evaluation) -> dict | None:
        """Run (or read) one run into ``ev``; a finished failure is read, not run again."""
        spec = RunSpec.create(self._test, sc.params, ev.seed, _engine_version(sc, self._test))
        ev.run_id = spec.run_id
        rdir = runner.run_folder(self.s.store, spec)
        failed = rdir / "FAILED.json"
        if failed.is_file() and not (rdir / "result.json").is_file():
            info = _read_json(failed)
            if info.get("kind") not in RERUN_KINDS:
                ev.cached, ev.error = True, f"{info.get('kind')}: {str(info.get('message', ''))[:200]}"
                return None
        try:
            res = self.s.execute(sc, ev.seed, self.s.store)
        except EngineNotFound:
            raise
        except _RUN_ERRORS as exc:
            ev.error = f"{getattr(exc, 'kind', type(exc).__name__)}: {str(exc)[:200]}"
            log.warning("%s repeat %d: run %s failed: %s", self.out.method, self.out.repeat, ev.run_id, ev.error)
            return None
        ev.cached = bool(res.get("cached", False))
        ev.engine_cpu_s = float(res.get("engine_cpu_s", 0.0) or 0.0)
        try:
            ev.response = float(res[self.s.response])
        except (KeyError, TypeError, ValueError):
            ev.response = None
        if ev.response is not None and not math.isfinite(ev.response):
            ev.response = None
        if ev.kind == "run":
            err = None if ev.response is None else 100.0 * (ev.response - self.s.target) / self.s.target
            log.info("%s repeat %s: run %d of at most %d%s: %s", self.out.method, self.out.repeat, ev.index,
                     self.s.budget, " (from the store)" if ev.cached else "",
                     "no response" if err is None else f"{self.s.response} {ev.response:.4g} ({err:+.2f} %)")
        return res

    # ------------------------------------------------------------ black-box methods
    def evaluate(self, coded_rows) -> list[float]:
        """Run coded points (rows in the box's -1..+1 coding) with the engine seed; their responses.

        A failed run gives NaN.  When the budget ends inside the batch, the points that fit
        are run and then :class:`BudgetExhausted` is raised.
        """
        rows = np.clip(np.round(np.atleast_2d(np.asarray(coded_rows, float)), ROUND_CODED), -1.0, 1.0)
        claimed, exhausted = [], None
        for row in rows:
            try:
                claimed.append(self._claim(self.box.point(row), self.s.engine_seed, "run", row))
            except BudgetExhausted as exc:
                exhausted = exc
                break
        self._run_all(claimed)
        if exhausted is not None:
            raise exhausted
        return [math.nan if e.response is None else e.response for e in claimed]

    def _run_all(self, evs: Sequence[Evaluation]) -> None:
        def one(ev):
            self._run(self.sc.with_params(ev.values, source="peers"), ev)

        if self.s.jobs > 1 and len(evs) > 1:
            with ThreadPoolExecutor(max_workers=self.s.jobs, thread_name_prefix="peers-run") as pool:
                for f in [pool.submit(one, ev) for ev in evs]:
                    f.result()
        else:
            for ev in evs:
                one(ev)

    def best(self) -> Evaluation | None:
        """The budgeted run closest to the target (the answer of random search and CMA-ES)."""
        runs = [e for e in self.out.runs() if e.response is not None]
        return min(runs, key=lambda e: e.rel_error(self.s.target)) if runs else None

    # ------------------------------------------------------------ campaign methods
    def claim_records(self, records) -> int:
        """Budget slots for a campaign batch, in the design's order; how many of ``records`` fit.

        Claimed before the batch runs (threads would otherwise decide the order, and at the
        budget's end which run got the last slot); :meth:`campaign_execute` fills them in.
        """
        with self._lock:
            m = max(0, min(len(records), self.s.budget - len(self.out.runs())))
            for r in records[:m]:
                ev = Evaluation(len(self.out.runs()) + 1, "run", {k: float(v) for k, v in r.values.items()},
                                int(r.seed), run_id=r.run_id)
                self.out.evaluations.append(ev)
                self._pending.setdefault(r.run_id, []).append(ev)
        return m

    def campaign_execute(self, sc, seed: int, root: Path, **kw) -> dict:
        """:func:`barleydem.runner.execute` for a campaign: into the shared store, into its claimed slot.

        The campaign's ``runs_dir`` is pointed at the store too (its FAILED.json check looks
        where the runs are).  A run without a claimed slot (a retried seed) claims one now.
        """
        run_id = RunSpec.create(self._test, sc.params, seed, _engine_version(sc, self._test)).run_id
        with self._lock:
            queue = self._pending.get(run_id)
            ev = queue.pop(0) if queue else None
        if ev is None:
            ev = self._claim({f.id: float(getattr(sc.params, f.param)) for f in self.sc.factors}, seed, "run")
            ev.run_id = run_id
        try:
            res = self.s.execute(sc, seed, self.s.store, **kw)
        except _RUN_ERRORS as exc:
            ev.error = f"{getattr(exc, 'kind', type(exc).__name__)}: {str(exc)[:200]}"
            raise
        ev.cached = bool(res.get("cached", False))
        ev.engine_cpu_s = float(res.get("engine_cpu_s", 0.0) or 0.0)
        v = res.get(self.s.response)
        ev.response = float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None
        return res

    # ------------------------------------------------------------ verification
    def verify(self, values: Mapping[str, float], searched: float | None) -> dict[str, Any]:
        """New seeds at ``values`` (the answer of a black-box method): the verified error.

        Up to ``verify_runs`` seeds (the campaign's derivation, stage ``peers-verify``); when
        the first new seed reproduces the searched value exactly, the response has no seeded
        randomness and further seeds would measure nothing, so it stops there.
        """
        got: list[float] = []
        how = f"{self.s.verify_runs} new seeds"
        for r in range(max(1, self.s.verify_runs)):
            ev = self._claim(values, derive_seed("peers-verify", 0, r), "verify")
            self._run(self.sc.with_params(dict(values), source="peers"), ev)
            if ev.response is not None:
                got.append(ev.response)
            if r == 0 and searched is not None and got and got[0] == searched:
                how = "1 new seed (it reproduced the searched value exactly: the response is deterministic)"
                break
        return verification(got, self.s.target, how)


def verification(values: Sequence[float], target: float, how: str) -> dict[str, Any]:
    """Mean and relative error (percent) of verification values."""
    if not values:
        return {"n": 0, "mean": None, "rel_error_percent": None, "values": [], "how": how}
    m = float(np.mean(values))
    return {"n": len(values), "mean": m, "rel_error_percent": 100.0 * (m - target) / target,
            "values": [float(v) for v in values], "how": how}


_VERSIONS: dict[tuple[str, str], str] = {}


def _engine_version(sc, test) -> str:
    from barleydem import engines

    key = (test.engine, sc.machine.executable)
    if key not in _VERSIONS:
        _VERSIONS[key] = engines.get_engine(test.engine, sc.machine.executable).version()
    return _VERSIONS[key]


def _read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {"kind": "unreadable", "message": f"{path} unreadable"}


# ------------------------------------------------------------------ the registry of methods
@dataclass(frozen=True)
class Method:
    """A method the benchmark can run.

    Attributes
    ----------
    name : str
        Its name on the command line and in the table.
    run : callable
        ``run(ledger, seed) -> None``: fills ``ledger.out`` (answer, status, verified,
        uncertainty); raises nothing for a spent budget (it catches BudgetExhausted).
    requires : tuple of str
        Modules it imports; missing ones skip the method with a printed note.
    stochastic : bool
        Repeats use seeds 1..R; a deterministic method runs once.
    repeats_option : str
        The setting that says how many repeats a stochastic method gets (``repeats``; GrainLearning,
        at a whole budget a repeat, has its own ``gl_repeats``).
    install_hint : str
        What to do when a required module is missing.
    """

    name: str
    run: Callable[[Ledger, int | None], None]
    requires: tuple[str, ...] = ()
    stochastic: bool = True
    repeats_option: str = "repeats"
    install_hint: str = ""
    description: str = ""


METHODS: dict[str, Method] = {}


def register(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (a later one of the same name replaces it)."""
    METHODS[method.name] = method
    return method


def missing_modules(method: Method) -> list[str]:
    """The required modules of ``method`` that cannot be imported here."""
    import importlib.util

    out = []
    for mod in method.requires:
        try:
            found = importlib.util.find_spec(mod) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            out.append(mod)
    return out


def run_repeat(settings: Settings, method: Method, repeat: int, seed: int | None) -> Outcome:
    """One repeat of ``method`` (or its stored outcome, when run with the same settings)."""
    path = Path(settings.out) / "results" / method.name / f"r{repeat}.json"
    fp = settings.fingerprint(method.name)
    if path.is_file():
        stored = _read_json(path)
        if stored.get("settings") == fp:
            return Outcome.from_dict(stored)
        log.info("%s: stored with other settings; running the repeat again (the run store is kept)", path)
    outcome = Outcome(method.name, repeat, seed, settings=fp)
    with _one_blas_thread():
        method.run(Ledger(settings, outcome), seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    runner.write_json_atomic(path, outcome.to_dict())
    return outcome


def _one_blas_thread():
    """One BLAS thread for the methods' own arithmetic (engines run in subprocesses, unaffected).

    On the shared 2 cores the default thread pool made tiny solves cost tens of ms each
    (GrainLearning's mixture fits: 40 ms per 2x2 triangular solve); threadpoolctl comes with
    scikit-learn, and without it nothing is limited.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def distinct_cpu(outcomes: Sequence[Outcome]) -> tuple[int, float]:
    """Distinct runs and their engine CPU seconds, each run counted once however often it was asked for."""
    cpu: dict[str, float] = {}
    for o in outcomes:
        for e in o.evaluations:
            if e.run_id:
                cpu[e.run_id] = max(cpu.get(e.run_id, 0.0), e.engine_cpu_s)
    return len(cpu), float(sum(cpu.values()))
