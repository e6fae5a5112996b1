"""``barleydem diagnose flexible|rigid``: where the sim-to-real gap lies, which effect causes it, how far it shrinks.

flexible: the deterministic bend model (:mod:`barleydem.diagnosis.flexible`); rigid: the random repose
heap, every model value a mean over ``--seeds`` (:mod:`barleydem.diagnosis.rigid`).

Exit status: 0 diagnosis written (whatever its verdict); 1 runs failed or the engine is
missing (rerun to resume: finished runs are kept in the store); 2 usage errors (bad
scenario, bad physical data file -- named with row and column --, unknown candidate).
"""
from __future__ import annotations

from pathlib import Path

import click

from barleydem.cli.names import TEST_OF_MODE as TESTS
from barleydem.cli.names import mode_choice, scenario_option
from barleydem.cli.run import load_scenario
from barleydem.cli.synth import make_pool, parse_conditions, run_or_exit
from barleydem.diagnosis import effects as fx
from barleydem.diagnosis.physical import PhysicalDataError
from barleydem.diagnosis.physical import read as read_physical
from barleydem.jsonout import dumps_strict
from barleydem.scenario import ScenarioError



@click.command("diagnose")
@click.argument("mode", type=mode_choice(sorted(TESTS)))
@scenario_option("Scenario (default: quick-flexible / quick-rigid, the study's geometry).")
@click.option("--physical", "physical", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Physical data CSV (see barleydem.diagnosis.physical; the study's: barleydem/data/study_physical.csv).")
@click.option("--candidates", default="", metavar="a,b",
              help="Candidate effects (default: all of the test: flexible tool_friction, initial_bow, solid_core; "
                   "rigid cohesion, curvature, length_spread).")
@click.option("--calibrate", "calibrate", default="", metavar="p,q",
              help="Calibrated parameters (names or factor ids; default flexible: x7 normal stiffness, x9 normal "
                   "strength; rigid: x2 stem-stem friction; rigid 'none': calibrate nothing, for a sim-to-sim "
                   "comparison at another model's own parameters).")
@click.option("--seeds", "seeds", type=click.IntRange(2, 200), default=None,
              help="rigid only: seeds per model point (default: the scenario's calibration.replicates).")
@click.option("--first-seed", "first_seed", type=click.IntRange(1, 10 ** 9), default=1, show_default=True,
              help="rigid only: the first of the seeds (--seeds N uses FIRST..FIRST+N-1), e.g. to reuse a store's "
                   "packings.")
@click.option("--calibrate-at", "calibrate_at", multiple=True, metavar="KEY=VALUE[,KEY=VALUE]",
              help="A calibration condition (repeatable; default: the scenario's own); the rest are held out.")
@click.option("--campaign", "campaign_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Output folder for gap.json and report.md (default: campaigns/diagnose-<scenario>-<data>).")
@click.option("--store", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run store (default: campaigns/store, shared by every diagnosis and twin).")
@click.option("-j", "--jobs", type=click.IntRange(1, 1024), default=None, help="Engine runs side by side (default: cores).")
@click.option("--bootstrap", "n_boot", type=click.IntRange(0, 100000), default=300, show_default=True,
              help="Bootstrap draws for the shrinkage interval.")
@click.option("--json", "as_json", is_flag=True, help="Print gap.json.")
def diagnose_cmd(mode, scenario_name, physical, candidates, calibrate, seeds, first_seed, calibrate_at,
                 campaign_dir, store, jobs, n_boot, as_json):
    """Diagnose the sim-to-real gap of the MODE model against physical data (resumable).

    \b
    barleydem diagnose flexible --physical barleydem/data/study_physical.csv   # the study's bend data
    barleydem diagnose flexible --physical twins/bow.csv --json               # a twin from `synth`
    """
    from barleydem.diagnosis import report as gap_report
    from barleydem.diagnosis.flexible import Diagnosis
    from barleydem.diagnosis.rows import DiagnosisError
    from barleydem.diagnosis.rigid import RigidDiagnosis

    test = TESTS[mode]
    for given, opt in ((seeds is not None, "--seeds"), (first_seed != 1, "--first-seed")):
        if given and mode != "rigid":
            raise click.UsageError(f"{opt} is for diagnose rigid: the bend model is deterministic")
    if calibrate.strip().lower() == "none" and mode != "rigid":
        raise click.UsageError("--calibrate none is for diagnose rigid; the bend diagnosis calibrates x7 and x9 "
                               "by default")
    sc = load_scenario(test, scenario_name or ("quick-rigid" if mode == "rigid" else "quick-flexible"), ())
    try:
        data = read_physical(physical, {"smooth_mm": sc.params.smooth_mm, "fit_lo": sc.params.fit_lo,
                                        "fit_hi": sc.params.fit_hi} if test == "bend" else None)
        names = [c.strip() for c in candidates.split(",") if c.strip()]
        for n in names:
            fx.get(n, test, "--candidates")
        at = parse_conditions(calibrate_at, test) if calibrate_at else None
        cal = ([] if calibrate.strip().lower() == "none" else
               [c.strip() for c in calibrate.split(",") if c.strip()] or None)
        root = campaign_dir or Path("campaigns") / f"diagnose-{sc.name}-{physical.stem}"
        pool = make_pool(store or Path("campaigns/store"), jobs)
        if mode == "rigid":
            diag = RigidDiagnosis(sc, data, pool, candidates=names or None, calibrated=cal, calibrate_at=at,
                                  seeds=_seeds(sc, seeds, first_seed), n_boot=n_boot)
        else:
            diag = Diagnosis(sc, data, pool, candidates=names or None, calibrated=cal, calibrate_at=at,
                             n_boot=n_boot)
    except (PhysicalDataError, ScenarioError, DiagnosisError) as exc:
        raise click.UsageError(str(exc)) from None
    click.echo(f"barleydem: diagnose {mode} with scenario {sc.name}, data {physical}, "
               f"{len(diag.rows)} observations at {len(diag.conds)} condition(s), candidates "
               f"{', '.join(e.name for e in diag.effects)}; output {root}", err=True)
    if mode == "rigid":
        plan = diag.planned_runs()
        cost = sc.machine.run_cost_s
        click.echo(f"plan: {len(diag.seeds)} seeds a point; at most {plan['total']} runs ({plan['surrogate']} for the "
                   f"surrogate, {plan['verification']} verifying the baseline and the candidates)"
                   + (f", ~{plan['total'] * cost / 3600:.1f} CPU-h at machine.run_cost_s = {cost:g}" if cost > 0 else
                      "") + "; finished runs are read from the store", err=True)
    try:
        rec = run_or_exit(diag.run)
    except DiagnosisError as exc:
        raise click.UsageError(str(exc)) from None
    path = gap_report.write_gap(rec, root)
    rpath = gap_report.write_report(rec, root)
    if as_json:
        click.echo(dumps_strict(rec, indent=2, sort_keys=True))
    else:
        click.echo(rec["verdict"])
    r = rec["runs"]
    click.echo(f"runs {r['total']} ({r['fresh']} fresh, {r['cached']} from the store; engine CPU "
               f"{r['engine_cpu_s_fresh']:.0f} s), wall {rec['wall_s']:.0f} s; {path}, {rpath}", err=True)


def _seeds(sc, n: int | None, first: int) -> list[int] | None:
    """The rigid diagnosis' seeds: ``n`` (default the scenario's replicates) from ``first``."""
    if n is None and first == 1:
        return None
    n = n if n is not None else int(sc.calibration.replicates)
    return list(range(first, first + n))
