"""Measured against the peers: the same target, the same engine, the same budget (issue 14).

Runs one scenario's target with barleydem's methods (the study's sequence, once: it is
deterministic; the adaptive method, one start design per repeat, once ``barleydem.calibration.adaptive``
exists) and with the peers a user would otherwise pick (uniform random search, CMA-ES,
GrainLearning), every run through barleydem's own engine and ONE shared run store
(``<out>/runs``), each method capped at the same budget of runs.  Methods are registered by name
(``peers_methods``); one whose module is missing is skipped with a printed note.

Printed per method (and written to ``<out>/peers.csv`` and ``<out>/peers.json``):

* ``first hit median / p90``: runs (in the order the method asked for them, cached ones included)
  to the first run whose response is within ``--tolerance`` of the target; a repeat that never
  gets there counts as more than the budget (``>80``); p90 is the nearest-rank 90th percentile;
* ``hit``: fraction of repeats with such a run within the budget;
* ``verified``: the answer each repeat returns (one set: random search and CMA-ES their best
  run, GrainLearning its most probable sample, barleydem's methods their chosen set), run on
  new seeds: the median |error| in percent, and the fraction of repeats whose verified answer is
  within the tolerance.  barleydem's methods verify inside their own runs (and budget); the
  peers' answers are verified by the harness, outside their budget (``verify runs``), with one
  seed when a new seed reproduces the value exactly (a deterministic response);
* ``+- 95 % interval``: the half-width of the verified error's 95 % interval (of the repeat at the
  median |error|): the target's own error (its physical repeats) and the response's roughness over
  the box (``--roughness``; by default fitted on the store's runs, ``benchmarks/bend_roughness.py``),
  by barleydem's verification test (:func:`verified_interval`);
* ``runs``: median runs a repeat spent (<= budget); ``CPU s``: engine CPU of the method's
  distinct runs (each run once, however many repeats asked for it); the last line gives the
  whole benchmark's distinct runs and CPU (each run once overall);
* ``reports``: what the method states beyond one set (solution set, posterior, or nothing).

A twin target (``--physical``, the rigid rows): the target is a physical data file of the
model's own heaps at a hidden truth (``benchmarks/rigid_twins.py`` writes ``twin-i/physical.csv``);
a hit is a run inside the physical band (mean +- sd, unless ``--tolerance``); the verified error's
interval comes from the verification heaps' own scatter (``--roughness seeds``: every new seed is a
new packing); the emulator method matches every observable of the file, the others the one
``--response``.  With ``--store`` the twin's calibration store and ``--seed-salt twinN`` the
emulator method's runs are those of the twin's calibration (read, not run again)::

    python benchmarks/peers.py --scenario quick-rigid --physical runs/rigid-twins/twin-1/physical.csv \
        --store runs/rigid-twins/twin-1/cal/runs --seed-salt twin1 --budget 85 --repeats 1 --jobs 2 \
        --out runs/peers-rigid-twin1

Resume: rerun the same command.  Finished repeats are read from ``<out>/results``; an unfinished
one replays from the run store (every method is deterministic given its seed), so no finished
run is run again.  The full quick-flexible table (about 800 runs, ~4+ CPU hours on 2 cores;
docs/measurements.md) in the background::

    nohup python benchmarks/peers.py --scenario quick-flexible --out runs/peers-quick-flexible \\
        --budget 80 --repeats 5 --gl-repeats 2 --jobs 2 > runs/peers-quick-flexible.log 2>&1 &
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import json
import logging
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for _p in (str(ROOT), str(HERE)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import peers_methods  # noqa: E402,F401  (registers the methods)
from peers_harness import METHODS, Outcome, Settings, distinct_cpu, missing_modules, run_repeat  # noqa: E402

log = logging.getLogger("peers")

DEFAULT_METHODS = ("study", "adaptive", "random", "cma-es", "grainlearning")
#: the methods on a twin target (``--physical``): the study's sequence does not answer on the noisy heap
TWIN_METHODS = ("emulator", "adaptive", "random", "cma-es", "grainlearning")
COLUMNS = ("method", "repeats", "hit_fraction", "first_hit_median", "first_hit_p90", "verified_error_median_percent",
           "verified_interval_half_width_percent", "verified_within_tolerance", "runs_median", "verify_runs",
           "engine_cpu_s", "reports")
#: fewest distinct factor sets in the store for ``--roughness auto`` to fit the roughness
ROUGH_MIN_RUNS = 30


def repeats_of(method, repeats: int, gl_repeats: int) -> int:
    """Repeats a method gets: 1 for a deterministic one, else its repeats option."""
    if not method.stochastic:
        return 1
    return gl_repeats if method.repeats_option == "gl_repeats" else repeats


def run_benchmark(settings: Settings, methods: Sequence[str], repeats: int = 5,
                  gl_repeats: int = 2, first_repeat: int = 1) -> tuple[list[Outcome], list[str]]:
    """Every repeat of every available method; the outcomes and the notes on skipped methods.

    Seeds: repeat ``k`` (1-based) of a stochastic method uses seed ``k``; a deterministic method
    runs once, without a seed.  ``first_repeat`` > 1 runs a stochastic method's repeats from
    that one on (a benchmark spread over machines or sessions: each part's table covers its
    repeats) and a deterministic method not at all (its one run belongs to the first part).
    """
    if first_repeat < 1:
        raise ValueError(f"first_repeat {first_repeat}: repeats are numbered from 1")
    outcomes, notes = [], []
    for name in methods:
        if name not in METHODS:
            raise KeyError(f"unknown method {name!r}; known: {', '.join(METHODS)}")
        m = METHODS[name]
        missing = missing_modules(m)
        if missing:
            notes.append(f"{name}: skipped: {', '.join(missing)} not importable here ({m.install_hint})")
            continue
        if not m.stochastic and first_repeat > 1:
            notes.append(f"{name}: deterministic, run once by the part from repeat 1 (not this one, from {first_repeat})")
            continue
        for k in range(first_repeat if m.stochastic else 1, repeats_of(m, repeats, gl_repeats) + 1):
            seed = k if m.stochastic else None
            t0 = time.monotonic()
            o = run_repeat(settings, m, k, seed)
            outcomes.append(o)
            log.info("%s repeat %d: first hit %s, %d runs, verified %s (%.0f s)", name, k,
                     o.first_hit(settings.target, settings.tolerance), len(o.runs()),
                     None if not o.verified else o.verified.get("rel_error_percent"), time.monotonic() - t0)
    return outcomes, notes


def _rank(n: int, q: float) -> int:
    """Index of the nearest-rank ``q`` quantile among ``n`` sorted values."""
    return max(0, math.ceil(q * n) - 1)


def _nearest_rank(values: Sequence[float], q: float) -> float:
    v = sorted(values)
    return v[_rank(len(v), q)]


def store_roughness(settings: Settings) -> tuple[float, int, str] | None:
    """The response's roughness over the box from every distinct factor set in the benchmark's store:
    the white-noise term of ``benchmarks/bend_roughness.py``'s GP (relative sd), its df (runs minus
    the GP's hyperparameters) and where it comes from; None with fewer than :data:`ROUGH_MIN_RUNS`."""
    import bend_roughness

    z, y = bend_roughness.read_runs([settings.store], settings.scenario)
    if len(y) < ROUGH_MIN_RUNS or not np.all(y > 0):
        return None
    _, rough = bend_roughness.fit_emulator(z, y)
    return (rough, len(y) - (z.shape[1] + 3),
            f"GP white-noise term over the {len(y)} distinct factor sets of the store (benchmarks/bend_roughness.py)")


#: ``--roughness seeds``: a noisy response (the heap): the verification values' own seed-to-seed scatter
SEEDS = "seeds"


def verified_interval(verified: dict[str, Any] | None, settings: Settings,
                      rough: tuple[float, int, str] | str | None) -> list[float] | None:
    """95 % interval (percent of the target) of one answer's verified error (verification mean minus
    target): the target's own error (its physical repeats) and the response's roughness ``rough``
    (relative sd, df), counted once per answer, by barleydem's own verification test
    (:func:`barleydem.calibration.decide.verify_responses`, Welch t).  Once, because a
    verification's values at one point (new seeds of a deterministic model) or at nearby parameter
    sets (their local scatter is ~0.01 % on the bend) are one draw of the roughness over the box,
    not several.  ``rough`` = :data:`SEEDS` (a noisy response, the heap): the verification values
    are independent draws (new seeds, new packings) and their own scatter is the noise.  None
    without a verified mean or a roughness (or, with :data:`SEEDS`, fewer than two values)."""
    from barleydem.calibration.decide import verify_responses

    if not verified or verified.get("mean") is None or rough is None:
        return None
    tgt = settings.scenario.target
    margin = abs(settings.tolerance * tgt.value)
    if rough == SEEDS:
        vals = [float(x) for x in verified.get("values") or []]
        if len(vals) < 2:
            return None
        v = verify_responses(vals, tgt, margin=margin, alpha=0.05)
    else:
        if not math.isfinite(rough[0]):
            return None
        mean = float(verified["mean"])
        v = verify_responses([mean], tgt, margin=margin, alpha=0.05,
                             noise_sd=rough[0] * abs(mean), noise_df=rough[1], noise_from=rough[2])
    lo, hi = v.consistency_interval
    return [100.0 * lo / tgt.value, 100.0 * hi / tgt.value]


def summarise(outcomes: Sequence[Outcome], settings: Settings,
              rough: tuple[float, int, str] | None = None) -> list[dict[str, Any]]:
    """One row per method (the table's columns, :data:`COLUMNS`); with ``rough`` (relative sd, df,
    from) the half-width of the 95 % interval of the repeat whose verified |error| is the median
    (nearest rank): :func:`verified_interval`."""
    rows = []
    tol_pct = 100.0 * settings.tolerance
    for name in dict.fromkeys(o.method for o in outcomes):
        os_ = [o for o in outcomes if o.method == name]
        hits = [o.first_hit(settings.target, settings.tolerance) for o in os_]
        to_hit = [math.inf if h is None else float(h) for h in hits]
        ranked = sorted((abs(o.verified["rel_error_percent"]), k) for k, o in enumerate(os_)
                        if o.verified and o.verified.get("rel_error_percent") is not None)
        errs = [e for e, _ in ranked]
        _, cpu = distinct_cpu(os_)
        iv = verified_interval(os_[ranked[_rank(len(ranked), 0.5)][1]].verified, settings, rough) if ranked else None
        rows.append({
            "method": name, "repeats": len(os_),
            "hit_fraction": sum(h is not None for h in hits) / len(os_),
            "first_hit_median": float(np.median(to_hit)), "first_hit_p90": _nearest_rank(to_hit, 0.9),
            "verified_error_median_percent": float(np.median(errs)) if errs else None,
            "verified_interval_half_width_percent": None if iv is None else (iv[1] - iv[0]) / 2.0,
            "verified_within_tolerance": sum(e <= tol_pct for e in errs) / len(os_),
            "runs_median": float(np.median([len(o.runs()) for o in os_])),
            "verify_runs": sum(e.kind == "verify" for o in os_ for e in o.evaluations),
            "engine_cpu_s": round(cpu, 1),
            "reports": os_[0].uncertainty.split(":")[0] if os_[0].uncertainty else "none",
        })
    return rows


def table(rows: Sequence[dict[str, Any]], budget: int, tolerance: float) -> str:
    """The Markdown table of :func:`summarise` rows."""
    def runs(v):
        return f">{budget}" if not math.isfinite(v) else f"{v:g}"

    out = [f"| method | repeats | hit within {budget} | first hit median | first hit p90 | verified |error| median "
           f"(+- 95 % interval) | verified within {100 * tolerance:g} % | runs median | verify runs | engine CPU s "
           f"| reports |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        hw = r.get("verified_interval_half_width_percent")
        err = "-" if r["verified_error_median_percent"] is None else (
            f"{r['verified_error_median_percent']:.2f} %" + ("" if hw is None else f" (+-{hw:.1f} %)"))
        out.append(f"| {r['method']} | {r['repeats']} | {r['hit_fraction']:.2f} | {runs(r['first_hit_median'])} | "
                   f"{runs(r['first_hit_p90'])} | {err} | {r['verified_within_tolerance']:.2f} | "
                   f"{r['runs_median']:g} | {r['verify_runs']} | {r['engine_cpu_s']:.0f} | {r['reports']} |")
    return "\n".join(out)


def repeat_lines(outcomes: Sequence[Outcome], settings: Settings) -> list[str]:
    """One line per repeat: first hit, runs, cached runs, verified error, how it ended."""
    lines = []
    for o in outcomes:
        v = o.verified or {}
        err = v.get("rel_error_percent")
        lines.append(f"{o.method:14s} r{o.repeat} seed {o.seed}: first hit {o.first_hit(settings.target, settings.tolerance)}"
                     f", {len(o.runs())} runs ({sum(e.cached for e in o.runs())} cached), verified "
                     f"{'-' if err is None else f'{err:+.2f} %'} ({v.get('n', 0)} runs), {o.status}")
    return lines


def ran_now(outcomes: Sequence[Outcome]) -> int:
    """Engine runs this invocation started (not read from the store or from stored results)."""
    return sum(not e.cached for o in outcomes if not o.from_results for e in o.evaluations if e.run_id)


def write_outputs(out: Path, rows, outcomes: Sequence[Outcome], settings: Settings, notes: Sequence[str],
                  rough: tuple[float, int, str] | None = None) -> None:
    """``peers.csv`` (the table) and ``peers.json`` (table, settings, repeats, totals)."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "peers.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    n, cpu = distinct_cpu(outcomes)
    doc = {"date": datetime.date.today().isoformat(), "commit": _commit(), "scenario": settings.scenario.name,
           "target": {"response": settings.response, "value": settings.target}, "budget": settings.budget,
           "tolerance": settings.tolerance, "engine_seed": settings.engine_seed, "notes": list(notes),
           "roughness": (None if rough is None else {"from": "the verification values' own seed scatter"}
                         if rough == SEEDS else {"relative_sd": rough[0], "df": rough[1], "from": rough[2]}),
           "rows": [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()}
                    for r in rows],
           "totals": {"distinct_runs": n, "engine_cpu_s": round(cpu, 1),
                      "run_requests": sum(len(o.evaluations) for o in outcomes)},
           "repeats": [{"method": o.method, "repeat": o.repeat, "seed": o.seed,
                        "first_hit": o.first_hit(settings.target, settings.tolerance), "runs": len(o.runs()),
                        "answer": o.answer, "verified": o.verified, "status": o.status,
                        "verified_interval_percent": verified_interval(o.verified, settings, rough),
                        "uncertainty": o.uncertainty} for o in outcomes]}
    (out / "peers.json").write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def _commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def parse_roughness(text: str, settings: Settings) -> tuple[float, int, str] | str | None:
    """``--roughness``: 'auto' (:func:`store_roughness`), 'seeds' (:data:`SEEDS`), 'none', or
    PERCENT[:DF] (DF default 1000)."""
    if text == "none":
        return None
    if text == SEEDS:
        return SEEDS
    if text == "auto":
        return store_roughness(settings)
    pct, _, df = text.partition(":")
    try:
        sd, dof = float(pct) / 100.0, int(df) if df else 1000
    except ValueError:
        raise ValueError(f"{text!r}: expected auto, seeds, none or PERCENT[:DF], e.g. 2.23:217") from None
    if not (math.isfinite(sd) and 0.0 <= sd < 1.0) or dof < 1:
        raise ValueError(f"{text!r}: PERCENT must be 0 to 100 and DF a whole number >= 1")
    return sd, dof, f"--roughness {text} (a relative sd given on the command line)"


def twin_target(sc, physical: Path, response: str | None):
    """The scenario with its ``[target]`` taken from a physical data file (a twin's heaps:
    ``benchmarks/rigid_twins.py`` writes them), and every target of that file.

    The target is the file's ``response`` (default: the scenario's target response): its mean, its
    cv (sd / mean) and its repeats.  Raises ValueError (a message naming the file) when the file is
    unusable or lacks the response."""
    import click

    from barleydem.cli.emulator import physical_targets
    from barleydem.scenario import Target

    try:
        targets = physical_targets(Path(physical), sc)
    except click.UsageError as exc:
        raise ValueError(exc.message) from None
    response = response or (sc.target.response if sc.target is not None else targets[0].response)
    main = [t for t in targets if t.response == response]
    if not main:
        raise ValueError(f"{physical}: no repose observable {response!r} (it has "
                         f"{', '.join(t.response for t in targets)})")
    t = main[0]
    if not (t.value and math.isfinite(t.value) and t.sd > 0):
        raise ValueError(f"{physical}: {response}: a target needs a non-zero mean and a scatter (mean {t.value}, sd {t.sd})")
    tgt = Target(response, float(t.value), 100.0 * float(t.sd) / abs(float(t.value)), int(t.n))
    return dataclasses.replace(sc, target=tgt), tuple(targets)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="quick-flexible", help="scenario name or TOML file (with a [target])")
    ap.add_argument("--out", type=Path, default=Path("runs/peers"), help="benchmark folder (run store, results)")
    ap.add_argument("--methods", default=None,
                    help=f"comma-separated method names (default {','.join(DEFAULT_METHODS)}; with --physical "
                         f"{','.join(TWIN_METHODS)})")
    ap.add_argument("--budget", type=int, default=80, help="runs per repeat at most, every method")
    ap.add_argument("--tolerance", type=float, default=None,
                    help="relative tolerance of a hit (default 0.01 = 1 %%; with --physical the target's own "
                         "scatter, sd / mean: a hit is a run inside the physical band)")
    ap.add_argument("--physical", type=Path, default=None,
                    help="a physical data file (a twin's heaps, benchmarks/rigid_twins.py) whose --response is the "
                         "target instead of the scenario's [target]; the emulator method matches all its repose "
                         "observables")
    ap.add_argument("--response", default=None, help="with --physical: the target response (default: the scenario's)")
    ap.add_argument("--store", type=Path, default=None,
                    help="the shared run store (default OUT/runs); e.g. a twin's calibration store with --seed-salt, "
                         "so that the emulator method's runs are read, not run again")
    ap.add_argument("--seed-salt", default="", help="the campaign methods' seed salt (a rigid twin's: twinN)")
    ap.add_argument("--repeats", type=int, default=5, help="repeats of a stochastic method (seeds 1..N)")
    ap.add_argument("--gl-repeats", type=int, default=2, help="repeats of GrainLearning")
    ap.add_argument("--first-repeat", type=int, default=1,
                    help="run the stochastic methods' repeats from this one on (a part of a benchmark spread over "
                         "machines or sessions; deterministic methods only in the part from 1)")
    ap.add_argument("--gl-samples", type=int, default=27, help="GrainLearning samples per iteration")
    ap.add_argument("--verify-runs", type=int, default=None,
                    help="new seeds at a peer's answer (default: the scenario's calibration.verify_runs)")
    ap.add_argument("--engine-seed", type=int, default=1, help="seed of every black-box run")
    ap.add_argument("--jobs", type=int, default=1, help="engine runs side by side")
    ap.add_argument("--fake", action="store_true", help="register the tests' fake engine (fake-plane scenarios)")
    ap.add_argument("--roughness", default=None,
                    help="the response's roughness in the verified error's interval: 'auto' (fitted on the store's "
                         f"runs, benchmarks/bend_roughness.py; none below {ROUGH_MIN_RUNS} distinct factor sets), "
                         "'seeds' (a noisy response: the verification values' own scatter), 'none', or "
                         "PERCENT[:DF] (a relative sd measured elsewhere); default auto, with --physical seeds")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if a.verbose else logging.WARNING, format="%(name)s: %(message)s")
    logging.getLogger("peers").setLevel(logging.INFO)
    if a.fake:
        sys.path.insert(0, str(ROOT / "tests"))
        import fake_engine

        fake_engine.install()
    from barleydem import scenario

    sc = scenario.load(a.scenario)
    targets: tuple = ()
    if a.physical is not None:
        try:
            sc, targets = twin_target(sc, a.physical, a.response)
        except ValueError as exc:
            print(f"error: --physical: {exc}", file=sys.stderr)
            return 2
    elif a.response:
        print("error: --response needs --physical (the scenario's [target] names its own response)", file=sys.stderr)
        return 2
    if sc.target is None:
        print(f"error: {sc.source} has no [target]", file=sys.stderr)
        return 2
    if a.tolerance is None:
        a.tolerance = sc.target.cv_percent / 100.0 if a.physical is not None else 0.01
    if a.roughness is None:
        a.roughness = SEEDS if a.physical is not None else "auto"
    settings = Settings(sc, a.out, budget=a.budget, tolerance=a.tolerance, engine_seed=a.engine_seed,
                        verify_runs=a.verify_runs or sc.calibration.verify_runs, jobs=a.jobs,
                        gl_samples=a.gl_samples, store_dir=a.store, targets=targets, seed_salt=a.seed_salt)
    t0 = time.monotonic()
    methods = a.methods or ",".join(TWIN_METHODS if a.physical is not None else DEFAULT_METHODS)
    outcomes, notes = run_benchmark(settings, [m.strip() for m in methods.split(",") if m.strip()],
                                    a.repeats, a.gl_repeats, first_repeat=a.first_repeat)
    try:
        rough = parse_roughness(a.roughness, settings)
    except ValueError as exc:
        print(f"error: --roughness: {exc}", file=sys.stderr)
        return 2
    if rough is None and a.roughness == "auto":
        notes.append(f"roughness: fewer than {ROUGH_MIN_RUNS} distinct factor sets in the store; the verified "
                     f"error has no interval (give --roughness PERCENT[:DF])")
    rows = summarise(outcomes, settings, rough)
    write_outputs(a.out, rows, outcomes, settings, notes, rough)
    for note in notes:
        print(f"note: {note}")
    print("\n".join(repeat_lines(outcomes, settings)))
    print(f"\n{sc.name}: target {settings.response} = {settings.target:g}, tolerance {100 * a.tolerance:g} %, "
          f"budget {a.budget} runs\n")
    print(table(rows, a.budget, a.tolerance))
    n, cpu = distinct_cpu(outcomes)
    print(f"\n{n} distinct runs, engine CPU {cpu:.0f} s (each run once); "
          f"{ran_now(outcomes)} run by this invocation; "
          f"wall {time.monotonic() - t0:.0f} s; tables in {a.out}/peers.csv, peers.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
