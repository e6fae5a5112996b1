"""The methods ``benchmarks/peers.py`` compares, each registered by name in
:data:`peers_harness.METHODS`.

* ``study``: barleydem's study sequence, :func:`barleydem.calibration.study.run_calibration` (deterministic: once);
* ``emulator``: barleydem's emulator method (``calibrate rigid --method emulator``), deterministic: once;
* ``adaptive``: barleydem's adaptive method, ``barleydem.calibration.adaptive.run_adaptive``, one repeat per
  start design (``calibration.start_seed``); skipped with a note while that module is absent;
* ``random``: uniform random search in the coded box;
* ``cma-es``: CMA-ES (``cma``), popsize 8, sigma0 0.5 in the coded box, started at the box centre;
* ``grainlearning``: GrainLearning's iterative Bayesian filter (Halton start), with the two
  workarounds a scalar target needs (see :class:`_ScalarCalibration`).

A black-box method (random search, CMA-ES, GrainLearning) sees one number per run, the response
at the scenario's engine seed, and stops at the first run within the tolerance (random search,
CMA-ES: the user knows the target and the tolerance), at its own stopping rule, or at the
budget.  It returns one set: random search and CMA-ES their best run, GrainLearning its most
probable sample; the harness then verifies that set on new seeds (outside the budget).  A
campaign method runs its whole sequence through the same store and budget and returns its own
verified answer.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from peers_harness import BudgetExhausted, Ledger, Method, register, verification

log = logging.getLogger("peers")

#: a failed run's value for the optimisers (finite: CMA-ES and the filter need numbers)
FAILED_REL_ERROR = 1e3


# ------------------------------------------------------------------ black-box peers
def _finish_black_box(led: Ledger, answer_eval, status: str, uncertainty: str = "none") -> None:
    out = led.out
    out.status = status
    out.uncertainty = uncertainty
    if answer_eval is None or answer_eval.response is None:
        out.answer, out.verified = None, None
        return
    out.answer = dict(answer_eval.values)
    out.verified = led.verify(out.answer, answer_eval.response)


def run_random(led: Ledger, seed: int) -> None:
    """Uniform random search in the coded box until a run is within the tolerance or the budget ends."""
    rng = np.random.default_rng(seed)
    tol, target, k = led.s.tolerance, led.s.target, led.box.k
    status = "budget used"
    try:
        while True:
            ys = led.evaluate(rng.uniform(-1.0, 1.0, size=(max(1, led.s.jobs), k)))
            if any(math.isfinite(y) and abs(y - target) <= tol * abs(target) for y in ys):
                status = "hit the tolerance"
                break
    except BudgetExhausted:
        pass
    _finish_black_box(led, led.best(), status)


def run_cma(led: Ledger, seed: int) -> None:
    """CMA-ES on |y - target| / |target| in the coded box (x0 = centre), stopping at the tolerance."""
    import cma

    s, k = led.s, led.box.k
    opts = {"popsize": s.cma_popsize, "seed": seed, "bounds": [-1.0, 1.0], "ftarget": s.tolerance,
            "verbose": -9, "verb_log": 0, "verb_disp": 0, "maxfevals": s.budget}
    es = cma.CMAEvolutionStrategy(np.zeros(k), s.cma_sigma0, opts)
    status = "budget used"
    try:
        while not es.stop():
            X = es.ask()
            ys = led.evaluate(X)
            f = [abs(y - s.target) / abs(s.target) if math.isfinite(y) else FAILED_REL_ERROR for y in ys]
            es.tell(X, f)
        stop = es.stop()
        status = "hit the tolerance" if "ftarget" in stop else "cma stop: " + ", ".join(map(str, stop))
    except BudgetExhausted:
        pass
    _finish_black_box(led, led.best(), status)


def run_grainlearning(led: Ledger, seed: int) -> None:
    """GrainLearning's iterative Bayesian filter: Halton start, ``gl_samples`` runs an iteration.

    It stops by its own rule (a sample's error below the tolerance, checked when an iteration
    ends) or at the budget.  It returns the most probable sample of its last finished
    iteration, and reports its posterior mean and coefficient of variation per parameter.
    Its first iteration is GrainLearning's unscrambled Halton sequence, the same for every seed
    (``seed`` is the Gaussian mixture's ``random_state``, used from the second iteration on): a
    repeat that stops in its first iteration is the same run for run as every other.
    """
    s, box = led.s, led.box
    state: dict[str, Any] = {}

    def callback(calib) -> None:
        ys = led.evaluate(box.to_coded(np.asarray(calib.system.param_data, float)))
        sim = [y if math.isfinite(y) else s.target * (1.0 + FAILED_REL_ERROR) for y in ys]
        calib.system.set_sim_data(np.asarray(sim, float).reshape(-1, 1, 1))

    calib = _scalar_calibration_class().from_dict(_gl_config(s, box, callback, seed))
    calib.on_iteration = lambda c: state.update(_gl_state(c))
    status = "budget used"
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):   # GrainLearning prints its progress
            calib.run()
        if min(calib.error_array) < s.tolerance:
            status = "hit its error tolerance"
        elif calib.system.sigma_max < calib.system.sigma_tol:
            status = "stopped by sigma_tol"
        else:
            status = f"ran its {calib.num_iter} iterations"
    except BudgetExhausted:
        pass
    log.debug("grainlearning output:\n%s", buf.getvalue())
    led.out.status = f"{status} ({state.get('finished', 0)} iterations finished)"
    if "answer" not in state:
        _finish_black_box(led, None, led.out.status, "posterior over the samples (no iteration finished)")
        return
    # the run of the most probable sample (its values as run: coded points are rounded)
    z = box.to_coded(np.asarray(state["answer"], float))
    best = min(led.out.runs(), key=lambda e: float(np.sum((np.asarray(e.coded) - z) ** 2)))
    _finish_black_box(led, best, led.out.status, "posterior mean (cv): " + ", ".join(
        f"{n} {m:.4g} ({cv:.2f})" for n, m, cv in zip(box.names, state["mean"], state["cv"])))


def _gl_config(s, box, callback, seed: int) -> dict[str, Any]:
    """GrainLearning's settings: ESS target 0.3 (its default), a seeded mixture of at most 2
    full-covariance components, iterations enough for the budget, and workaround 2."""
    return {
        "num_iter": max(1, math.ceil(s.budget / s.gl_samples)),
        "callback": callback,
        "error_tol": s.tolerance,
        "save_fig": -1,
        "system": {"param_names": list(box.names), "param_min": [float(v) for v in box.low],
                   "param_max": [float(v) for v in box.high], "num_samples": s.gl_samples,
                   "obs_data": [s.target], "ctrl_data": [1.0],
                   # Workaround 2: sigma_tol is a floor on the filter's normalised uncertainty and a
                   # stopping rule (stop when the ESS-optimised sigma falls below it).  With one
                   # scalar observation that sigma can be small from the first iteration on (on
                   # quick-flexible the 0.01 a user first tried stopped the filter after iteration
                   # 0, issue 14), long before any sample is near the target.  Setting it to the
                   # filter's own sigma_lower_bound disables that stop; the calibration then stops
                   # on its error tolerance (the benchmark's) or the budget.
                   "sigma_tol": 1.0e-6, "sigma_lower_bound": 1.0e-6},
        "inference": {"Bayes_filter": {"ess_target": 0.3},
                      "sampling": {"max_num_components": 2, "covariance_type": "full", "random_state": seed}},
    }


def _gl_state(calib) -> dict[str, Any]:
    post = np.asarray(calib.inference.posterior, float)
    return {"answer": np.asarray(calib.system.param_data, float)[int(np.argmax(post))].tolist(),
            "mean": np.asarray(calib.system.estimated_params, float)[-1].tolist(),
            "cv": np.asarray(calib.system.estimated_params_cv, float)[-1].tolist(),
            "finished": int(calib.curr_iter) + 1}


def _scalar_calibration_class():
    """GrainLearning's ``BayesianCalibration`` with the error report fixed (imported on use: optional)."""
    from grainlearning import BayesianCalibration

    class ScalarCalibration(BayesianCalibration):
        """GrainLearning's calibration with the error report fixed for one scalar observation.

        Workaround 1: ``BayesianCalibration.compute_errors`` divides the error by the
        observation range (max - min over the observation), which is 0 for a single scalar
        target: the scaled data are inf, which scikit-learn's ``mean_absolute_error`` refuses
        (ValueError) after the first iteration's runs.
        Here the error of a sample is |sim - obs| / |obs| (the relative error the benchmark's
        tolerance is stated in); the ensemble error is its posterior-weighted mean, as
        GrainLearning's.  The hook also records the iteration's most probable sample while
        ``system.param_data`` still holds the samples the posterior belongs to (the next
        iteration overwrites it before its runs, which a spent budget may interrupt).
        """

        on_iteration: Callable | None = None

        def compute_errors(self):
            obs = np.asarray(self.system.obs_data, float)
            sim = np.asarray(self.system.sim_data, float)
            self.error_array = np.mean(np.abs(sim - obs[None]) / np.abs(obs[None]), axis=(1, 2))
            self.gl_errors.append(float(self.error_array @ np.asarray(self.inference.posterior, float)))
            if self.on_iteration is not None:
                self.on_iteration(self)

    return ScalarCalibration


# ------------------------------------------------------------------ barleydem's campaign methods
def campaign_method(name: str, driver: Callable, scenario_for: Callable | None = None) -> Callable:
    """A method that runs a barleydem campaign driver (``driver(camp, settings) -> record``).

    The campaign lives in ``<out>/campaigns/<name>-r<k>``; its runs go to the shared store
    (``camp.runs_dir`` and the ledger's ``campaign_execute``), budgeted like any other method's.
    ``scenario_for(sc, seed)`` gives the scenario of a repeat (e.g. another start design).
    """
    def run(led: Ledger, seed: int | None) -> None:
        sc = scenario_for(led.sc, seed) if scenario_for else led.sc
        folder = Path(led.s.out) / "campaigns" / f"{name}-r{led.out.repeat}"
        camp = _budgeted_campaign(folder, sc, led)
        try:
            record = driver(camp, led.s)
        except BudgetExhausted:
            led.out.status = f"budget of {led.s.budget} runs used before the sequence returned a set"
            led.out.uncertainty = "none (no answer)"
            return
        record.write(folder / "calibration.json")
        _answer_from_record(led, record)

    return run


def _budgeted_campaign(folder: Path, sc, led: Ledger):
    """A :class:`barleydem.campaign.campaign.Campaign` whose runs go to the shared store under the ledger's budget.

    Failure policy ``drop`` (no retried seeds: a retry would take a slot outside the design's
    order).  Each batch claims its budget slots in design order before it runs; when the
    budget ends inside a batch, the runs that fit are run and BudgetExhausted stops the driver.
    """
    from barleydem.campaign.campaign import Campaign

    class BudgetedCampaign(Campaign):
        def _run_batch(self, stage, records, label):
            m = led.claim_records(records)
            if m:
                super()._run_batch(stage, records[:m], label)
            if m < len(records):
                raise BudgetExhausted(f"{led.out.method} repeat {led.out.repeat}: budget of {led.s.budget} runs used")

    camp = BudgetedCampaign(folder, sc, jobs=led.s.jobs, policy="drop", execute=led.campaign_execute,
                            seed_salt=led.s.seed_salt)
    camp.runs_dir = led.s.store
    return camp


def _answer_from_record(led: Ledger, record) -> None:
    """The answer a campaign returned, read from its record's JSON form (``calibration.json``,
    the public contract of both drivers): the chosen set, or the last refinement step's point
    where the record has a refinement, with that point's own verification runs."""
    out = led.out
    d = record.to_dict()
    out.status = d.get("status", "")
    if not d.get("chosen"):
        out.uncertainty = "none (no answer)"
        return
    fixed = {k: float(v) for k, v in (d.get("fixed") or {}).items()}
    answer, v = {**fixed, **{k: float(x) for k, x in d["chosen"].items()}}, (d.get("verification") or {}).get("chosen")
    how = f"its own verification stage {v.get('stage')}" if v else ""
    steps = (d.get("refinement") or {}).get("steps") or []
    if steps:
        last = steps[-1]
        answer, v = {**fixed, **{k: float(x) for k, x in last["point"].items()}}, last["verification"]
        how = f"its own verification after refinement step {last['step']} (stage {last.get('stage')})"
    out.answer = answer
    if v is not None:
        out.verified = verification([float(x) for x in v.get("values", [])], led.s.target, how)
    if d.get("method") == "emulator":       # its answer's uncertainty is the non-implausible region
        rng, what = (d.get("region") or {}).get("ranges") or {}, "region"
    else:
        rng, what = (d.get("solution_set") or {}).get("range") or {}, "solution set"
    out.uncertainty = (f"{what}: " + ", ".join(f"{f} {lo:.4g}..{hi:.4g}" for f, (lo, hi) in rng.items())
                       if rng else what if d.get("solution_set") or d.get("region") else "none")


def _study(camp, settings):
    from barleydem.calibration.study import run_calibration

    return run_calibration(camp)


def _adaptive(camp, settings):
    from barleydem.calibration import adaptive

    return adaptive.run_adaptive(camp)


def _emulator(camp, settings):
    """The emulator method of ``calibrate rigid`` on every target of the physical file (``--physical``),
    as ``benchmarks/rigid_twins.py`` runs it."""
    from barleydem.calibration.method import run_emulator

    return run_emulator(camp, targets=settings.targets, confirm=True)


def _adaptive_scenario(sc, seed):
    """The scenario with start design ``seed`` (``calibration.start_seed``, where it exists)."""
    if not any(f.name == "start_seed" for f in dataclasses.fields(sc.calibration)):
        return sc
    return dataclasses.replace(sc, calibration=dataclasses.replace(sc.calibration, start_seed=int(seed)))


BENCH_HINT = "pip install -e '.[bench]' (cma, grainlearning)"

register(Method("study", campaign_method("study", _study), stochastic=False,
                description="barleydem's study sequence (PB, path, BBD, optimise, verify)"))
register(Method("adaptive", campaign_method("adaptive", _adaptive, _adaptive_scenario),
                requires=("barleydem.calibration.adaptive",),
                install_hint="barleydem.calibration.adaptive is not in this checkout yet (issue 12)",
                description="barleydem's adaptive method, one start design per repeat"))
register(Method("emulator", campaign_method("emulator", _emulator), stochastic=False,
                description="barleydem's emulator method (history matching over every heap, then verify)"))
register(Method("random", run_random, description="uniform random search in the coded box"))
register(Method("cma-es", run_cma, requires=("cma",), install_hint=BENCH_HINT,
                description="CMA-ES (cma), popsize 8, sigma0 0.5 in the coded box"))
register(Method("grainlearning", run_grainlearning, requires=("grainlearning",), repeats_option="gl_repeats",
                install_hint=BENCH_HINT, description="GrainLearning iterative Bayesian filter, Halton start"))
