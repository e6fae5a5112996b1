"""``barleydem synth flexible|rigid``: twin "physical" data from real runs, with an effect withheld.

The twin runs the scenario (optionally with ``--set`` overrides as the twin's true
parameters and ``--effect NAME=VALUE`` switched on) at every ``--condition`` and writes
``--replicates`` noisy copies of every physical observable in the physical-data format
(:mod:`barleydem.diagnosis.physical`).  Noise: each replicate is ``value * exp(cv * N(0, 1))`` (a
log-normal of CV ~ ``--noise-cv``), seeded by ``--seed``; ``--curve-rho`` correlates the noise
of the observables of one curve (a physical curve's slopes, peak and energy share its specimen and
its reduction).  ``load_drop_fraction`` is left
out when the runs saturate it at 0 or 1 (a bounded observable at its bound carries no
information and cannot take multiplicative noise).

Specimens (``--specimen-cv``, default 0): by default every replicate is the same deterministic
stem plus measurement noise, so a local jump of the model's response at the twin's truth is in
every replicate.  A physical bend test breaks its specimen, so each replicate at each condition
is another stem; with ``--specimen-cv S`` each one is its own run whose calibrated factors
(the scenario's ``[factors]``: the stem material's bond stiffness and strength) are the truth's
times ``exp(S * N(0, 1))``, drawn from a generator of its own (the noise draws are the same as
without specimens).  It costs ``replicates x conditions`` runs instead of one per condition.

Rigid (repose): a physical heap is a new pour, so each replicate at each condition is its own
run with its own seed (:func:`twin_seed`: far from the diagnosis's seeds 1, 2, ..., so the twin's
heaps are never the model's own), plus measurement noise at ``--noise-cv`` (default 0 for rigid:
the photo's line fit is precise beside the heap-to-heap scatter).  A replicate whose column stands
is reported and left out, as a physical test would be repeated.  Default conditions: the scenario's
lift speed, then the physical test's 0.05 m/s (or 0.1 m/s when the scenario lifts at 0.05).

The twin's truth is written into the CSV's comment lines (the reader skips them) so that a
twin study can score a diagnosis.

Conditions: each ``--condition`` is one test condition, ``KEY=VALUE[,KEY=VALUE]``; the
first is the calibration condition.  Default: the scenario's span, then 0.75x and 1.15x of
it (those the stem's length allows).
"""
from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import click
import numpy as np

from barleydem.cli.names import TEST_OF_MODE as TESTS
from barleydem.cli.names import mode_choice, scenario_option, set_option
from barleydem.cli.run import load_scenario
from barleydem.diagnosis import effects as fx
from barleydem.diagnosis.observables import BEND, CONDITIONS, REPOSE
from barleydem.diagnosis.runs import RunFailed, RunPool
from barleydem.engines import EngineNotFound
from barleydem.jsonout import dumps_strict
from barleydem.scenario import ScenarioError, did_you_mean, parse_overrides

OBS = {"bend": BEND, "repose": REPOSE}
#: the twin's heap seeds start here (the diagnosis's seeds are 1, 2, ...)
TWIN_SEED0 = 1_000_000


def twin_seed(noise_seed: int, cond: int, replicate: int) -> int:
    """Seed of a rigid twin's heap: one per noise seed, condition and replicate (1-based)."""
    return TWIN_SEED0 + 10_000 * noise_seed + 100 * cond + replicate


def make_pool(store, jobs: int | None) -> RunPool:
    """The run store of ``synth`` and ``diagnose``, with a progress line per finished run on stderr."""
    return RunPool(store, jobs or os.cpu_count() or 1,
                   progress=lambda lab, d, t: click.echo(f"[{lab}] {d}/{t} runs done", err=True))


def run_or_exit(work):
    """``work()``; a missing engine or a failed run becomes an error line and exit status 1."""
    try:
        return work()
    except EngineNotFound as exc:
        click.echo(f"error: {exc}", err=True)
    except RunFailed as exc:
        click.echo(f"error: {exc}\nrerun the same command to resume (finished runs are kept)", err=True)
    sys.exit(1)


def parse_conditions(items, test: str) -> list[dict[str, float]]:
    """``KEY=VALUE[,KEY=VALUE]`` strings -> condition dicts (keys checked against the test's conditions)."""
    out = []
    for item in items:
        cond = {}
        for part in item.split(","):
            if "=" not in part:
                raise ScenarioError("--condition", item, "expected KEY=VALUE[,KEY=VALUE]")
            k, v = (s.strip() for s in part.split("=", 1))
            if k not in CONDITIONS[test]:
                raise ScenarioError("--condition", k, f"not a condition of the {test} test; "
                                    f"allowed: {', '.join(CONDITIONS[test])}{did_you_mean(k, CONDITIONS[test])}")
            try:
                cond[k] = float(v)
            except ValueError:
                raise ScenarioError("--condition", k, f"expected a number, got {v!r}") from None
        out.append(cond)
    return out


def default_conditions(sc) -> list[dict[str, float]]:
    """Bend: the scenario's span, then 0.75x and 1.15x of it where the stem is long enough.
    Repose: the scenario's lift speed, then the physical test's 0.05 m/s (0.1 if the scenario's is 0.05)."""
    if sc.test == "repose":
        v = float(sc.params.lift_speed_m_s)
        return [{"lift_speed_m_s": v}, {"lift_speed_m_s": 0.1 if math.isclose(v, 0.05) else 0.05}]
    span = float(sc.params.span_mm)
    out = [{"span_mm": span}]
    for f in (0.75, 1.15):
        c = {"span_mm": round(f * span, 1)}
        try:
            sc.with_params(c)
        except ScenarioError:
            continue
        out.append(c)
    return out


def specimen_overrides(sc, conds, replicates: int, cv: float, seed: int) -> list[list[dict[str, float]]]:
    """Per condition, per replicate: the overrides of one specimen (its factors x exp(cv N(0, 1))).

    ``sc`` is the twin's true scenario; every factor parameter of it varies independently.  The
    generator is seeded by ``(seed, 1)``, apart from the measurement noise's.
    """
    rng = np.random.default_rng([seed, 1])
    params = [f.param for f in sc.factors]
    return [[{p: float(getattr(sc.params, p)) * math.exp(cv * rng.standard_normal()) for p in params}
             for _ in range(replicates)] for _ in conds]


def twin_rows(results, conds, replicates: int, cv: float, seed: int, test: str = "bend", rho: float = 0.0):
    """Noisy replicate rows ``(condition, observable, replicate, value, unit)`` from real-run observables.

    ``results[i]`` holds condition ``i``'s ``replicates`` runs (one per specimen, or one stem's run
    repeated).  ``rho`` is the correlation of the measurement noise of the observables of one curve
    (replicate): each one's log-noise is ``sqrt(rho) a + sqrt(1 - rho) b`` with ``a`` one draw per
    curve (from a generator of its own, seeded ``(seed, 2)``) and ``b`` its own; at 0 the draws are
    those without it.
    """
    rng = np.random.default_rng(seed)
    shared = np.random.default_rng([seed, 2]).standard_normal((len(conds), replicates)) if rho > 0 else None
    units = {o.name: o.unit for o in OBS[test]}
    rows = []
    names = [o.name for o in OBS[test] if not o.sim_only]
    if test == "bend":
        drop = [r["observables"]["load_drop_fraction"] for res in results for r in res]
        if all(d <= 0.0 or d >= 1.0 for d in drop):
            names.remove("load_drop_fraction")
    for ci, (cond, res) in enumerate(zip(conds, results)):
        for name in names:
            for k in range(1, replicates + 1):
                v = float(res[k - 1]["observables"][name])
                e = rng.standard_normal()
                if shared is not None:
                    e = math.sqrt(rho) * shared[ci, k - 1] + math.sqrt(1.0 - rho) * e
                noisy = v * math.exp(cv * e)
                if math.isfinite(v):  # a standing repose column has no heap: that replicate is left out
                    rows.append((cond, name, k, noisy, units[name]))
    return rows, names


def write_twin_csv(path: Path, rows, header_comments, test: str = "bend") -> None:
    """Write the twin data (atomically) in the physical-data format."""
    keys = list(CONDITIONS[test])
    cols = ["test"] + keys + ["observable", "replicate", "value", "unit", "kind"]
    lines = [f"# {c}" for c in header_comments] + [",".join(cols)]
    for cond, name, rep, val, unit in rows:
        lines.append(",".join([test] + [_c(cond, k) for k in keys] + [name, str(rep), repr(float(val)), unit,
                                                                       "value"]))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)


def _c(cond, key) -> str:
    return repr(float(cond[key])) if key in cond else ""


@click.command("synth")
@click.argument("mode", type=mode_choice(sorted(TESTS)))
@scenario_option("Scenario (default: diagnose-flexible / quick-rigid).")
@set_option("The twin's true parameters (overrides of the scenario); repeatable.")
@click.option("--effect", "effect_items", multiple=True, metavar="NAME=VALUE",
              help="Switch a candidate effect on at this magnitude (withheld from the diagnosis).")
@click.option("--condition", "cond_items", multiple=True, metavar="KEY=VALUE[,KEY=VALUE]",
              help="One test condition (repeatable); the first is the calibration condition.")
@click.option("--replicates", type=click.IntRange(1, 1000), default=5, show_default=True,
              help="Noisy replicates per observable and condition.")
@click.option("--noise-cv", type=click.FloatRange(0.0, 0.5), default=None,
              help="Relative measurement noise (sd / value), e.g. 0.03 for 3 % (default: 0.03 flexible, 0 rigid: "
                   "each rigid replicate is its own heap).")
@click.option("--specimen-cv", type=click.FloatRange(0.0, 0.2), default=0.0, show_default=True,
              help="flexible only: specimen-to-specimen variation of the calibrated factors (sd of their log); "
                   ">0 runs one stem per replicate and condition.")
@click.option("--curve-rho", "curve_rho", type=click.FloatRange(0.0, 0.99), default=0.0, show_default=True,
              help="flexible: correlation of the measurement noise of the observables of one curve (they share a "
                   "specimen and a reduction).")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=1, show_default=True,
              help="Seed of the noise (and of the specimens).")
@click.option("--store", type=click.Path(file_okay=False, path_type=Path), default=Path("campaigns/store"),
              show_default=True, help="Run store shared with `diagnose` (finished runs are reused).")
@click.option("-j", "--jobs", type=click.IntRange(1, 1024), default=None, help="Engine runs side by side (default: cores).")
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="CSV file to write.")
@click.option("--json", "as_json", is_flag=True, help="Print what was written (file, rows, runs, the twin's truth) as JSON.")
def synth_cmd(mode, scenario_name, overrides, effect_items, cond_items, replicates, noise_cv, specimen_cv, curve_rho,
              seed, store, jobs, out, as_json):
    """Write twin "physical" data of the MODE model, with an effect switched on or none.

    \b
    barleydem synth flexible --effect initial_bow=-1 --out twins/bow.csv   # a 1 mm sag withheld
    """
    test = TESTS[mode]
    if noise_cv is None:
        noise_cv = 0.0 if test == "repose" else 0.03
    if test == "repose" and specimen_cv > 0:
        raise click.UsageError("--specimen-cv is for synth flexible: every rigid replicate is already its own heap")
    if test == "repose" and replicates > 99:
        raise click.UsageError(f"--replicates {replicates}: synth rigid allows at most 99 heaps per condition")
    sc0 = load_scenario(test, scenario_name or ("quick-rigid" if test == "repose" else "diagnose-flexible"), ())
    try:
        sc = sc0.with_params(parse_overrides(overrides)) if overrides else sc0
        eff = fx.parse_assignments(effect_items, test)
        for name, val in eff.items():
            sc = fx.get(name, test).apply(sc, val)
        conds = parse_conditions(cond_items, test) if cond_items else default_conditions(sc0)
        scs = [sc.with_params(c, source="--condition") for c in conds]
        specimens = specimen_overrides(sc, conds, replicates, specimen_cv, seed) if specimen_cv > 0 else None
        if specimens:
            scs = [s.with_params(o, source="--specimen-cv") for s, per in zip(scs, specimens) for o in per]
    except ScenarioError as exc:
        raise click.UsageError(str(exc)) from None
    pool = make_pool(store, jobs)
    click.echo(f"barleydem: synth {mode} from {sc.name}, effect {eff or 'none'}, {len(conds)} condition(s)"
               + (f", {replicates} specimens each (cv {specimen_cv:g})" if specimens else ""), err=True)
    if test == "repose":
        # a heap per replicate: its own pour (seed)
        items = [(s, "twin", twin_seed(seed, i, k)) for i, s in enumerate(scs) for k in range(1, replicates + 1)]
    else:
        items = [(s, "twin") for s in scs]
    flat = run_or_exit(lambda: pool.run(items, "twin"))
    # per condition, its replicates' runs: one per specimen or heap, or the one stem's run for every replicate
    per_rep = bool(specimens) or test == "repose"
    results = ([flat[i * replicates:(i + 1) * replicates] for i in range(len(conds))] if per_rep
               else [[r] * replicates for r in flat])
    rows, names = twin_rows(results, conds, replicates, noise_cv, seed, test, rho=curve_rho)
    standing = sum(1 for res in results for r in res if not r["observables"].get("collapsed", 1.0))
    if standing:
        click.echo(f"synth: {standing} of {len(flat)} twin heaps stood as columns; their replicates are left out",
                   err=True)
    truth = {"scenario": sc0.name, "set": parse_overrides(overrides), "effect": eff, "conditions": conds,
             "noise_cv": noise_cv, "replicates": replicates, "seed": seed, "specimen_cv": specimen_cv,
             "curve_rho": curve_rho,
             "runs": [[r["run_id"] for r in res] if per_rep else res[0]["run_id"] for res in results],
             "model_values": [{k: float(np.nanmean([r["observables"][k] for r in res])) for k in names}
                              for res in results]}
    if test == "repose":
        truth["heap_seeds"] = [[twin_seed(seed, i, k) for k in range(1, replicates + 1)] for i in range(len(conds))]
        truth["standing"] = standing
    if specimens:
        truth["specimens"] = specimens
    write_twin_csv(out, rows, ["barleydem synth twin data (the diagnosis reads no comment line)",
                               "twin truth: " + json.dumps(truth, sort_keys=True)], test)
    log = pool.log.as_dict()
    click.echo(f"wrote {out}: {len(rows)} rows; runs {log['total']} ({log['fresh']} fresh, engine CPU "
               f"{log['engine_cpu_s_fresh']:.0f} s)", err=True)
    if as_json:
        click.echo(dumps_strict({"out": out, "rows": len(rows), "observables": names, "runs": log, "truth": truth},
                                indent=1, sort_keys=True))
