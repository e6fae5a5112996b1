"""``barleydem calibrate rigid | flexible``: the whole calibration, resumable, on disk.

Exit status: 0 calibrated (``calibrated_equivalent`` or ``calibrated_consistent``); 3 stopped
without a parameter set (no significant effect, target outside what the box / path can reach; the
reason is printed and written to ``calibration.json``), or a parameter set whose verification
differs from the target (``not_equivalent``), or refused to start the screening design because the plan's CPU-hours
exceed ``machine.budget_cpu_h`` (rerun with ``--yes``); 1 runs failed under ``--on-failure abort``,
every run of a stage failed, the engine is missing or the Dask scheduler cannot be reached; 2 usage
errors (bad scenario, wrong test, campaign folder of another scenario or in use by another process,
a folder that cannot be written, unusable ``--contacts``).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import os
import sys
from pathlib import Path

import click

from barleydem.campaign.executors import DASK_DEFAULTS, EXECUTORS, DaskOptions, ExecutorError, make_executor
from barleydem.campaign.records import POLICIES
from barleydem.cli.guard import EXIT_STOPPED
from barleydem.cli.names import mode_choice, scenario_option
from barleydem.jsonout import dumps_strict
from barleydem.progress import StageProgress
from barleydem.scenario import ScenarioError, load
from barleydem.virtual import get_test

log = logging.getLogger(__name__)

#: mode -> (virtual test, default scenario); a test whose ``calibration_mode`` is the mode is accepted too
TESTS: dict[str, tuple[str, str]] = {"rigid": ("repose", "quick-rigid"), "flexible": ("bend", "quick-flexible")}
#: rigid-calibration parameters that carry over to the bend test as stem-steel contacts
CONTACT_PARAMS = ("restitution_sw", "friction_sw", "rolling_sw")


def contacts_from(campaign_dir: Path, bend_params_cls) -> tuple[dict, dict]:
    """Stem-steel contact values of a finished rigid campaign, for the bend test.

    Parameters
    ----------
    campaign_dir : Path
        A rigid campaign folder with a ``calibration.json`` of a calibrated status
        (``calibrated_equivalent`` / ``calibrated_consistent``; ``calibrated`` in older records).
    bend_params_cls : type
        The bend test's Params dataclass (its fields decide what can be set).

    Returns
    -------
    overrides : dict
        ``{bend parameter: value}``.
    info : dict
        Provenance for ``calibration.json`` (source, values, what had no counterpart).

    Raises
    ------
    click.UsageError
        No calibration there, not a rigid one, not finished, or the bend test has none
        of the stem-steel contact parameters.
    """
    path = Path(campaign_dir) / "calibration.json"
    if not path.is_file():
        raise click.UsageError(f"--contacts {campaign_dir}: no calibration.json there (run `barleydem calibrate "
                               f"rigid --campaign {campaign_dir}` first)")
    try:
        cal = json.loads(path.read_text())
        if not isinstance(cal, dict) or not isinstance(cal.get("scenario", {}), dict):
            raise ValueError("not a calibration record (a JSON object with a scenario)")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise click.UsageError(f"--contacts {campaign_dir}: {path} is unreadable: {exc}") from None
    if cal.get("scenario", {}).get("test") != "repose":
        raise click.UsageError(f"--contacts {campaign_dir}: not a rigid (repose) calibration")
    from barleydem.calibration.record import CALIBRATED_STATUSES

    if cal.get("status") not in (*CALIBRATED_STATUSES, "calibrated"):
        raise click.UsageError(f"--contacts {campaign_dir}: the rigid calibration ended with status "
                               f"{cal.get('status')!r}, not one of {', '.join(CALIBRATED_STATUSES)}: "
                               f"{cal.get('message', '')}")
    refined = cal.get("refinement") if isinstance(cal.get("refinement"), dict) else {}
    params = ((refined.get("params") if refined.get("status") == "met" else None)
              or cal.get("params_rounded") or cal.get("params_chosen") or {})
    if not isinstance(params, dict):
        raise click.UsageError(f"--contacts {campaign_dir}: {path} has no parameter table (params_rounded)")
    names = {f.name for f in dataclasses.fields(bend_params_cls)}
    usable = [p for p in CONTACT_PARAMS if p in names and p in params]
    missing = [p for p in CONTACT_PARAMS if p not in names]
    if not usable:
        raise click.UsageError(f"--contacts: the bend test's parameters have none of the stem-steel contact "
                               f"fields {', '.join(CONTACT_PARAMS)}; nothing can be carried over")
    overrides = {p: params[p] for p in usable}
    info = {"from": str(path), "rigid_scenario": cal["scenario"], "set": overrides,
            "which": "rounded" if cal.get("params_rounded") else "chosen",
            "no_counterpart_in_bend": missing}
    return overrides, info


def _with_method(sc, method, factor_ids, choose_factors):
    """The scenario with ``--method`` / ``--factors`` set in its calibration (so they are part of its hash)."""
    cal = sc.calibration
    if method is not None:
        cal = dataclasses.replace(cal, method=method)
    if factor_ids is not None:
        if cal.method not in ("adaptive", "emulator"):
            raise click.UsageError("--factors is for --method adaptive or emulator (the study's screening picks "
                                   "its factors)")
        if cal.method == "emulator":
            cal = dataclasses.replace(cal, emulator_factors=factor_ids)
        else:
            cal = dataclasses.replace(cal, adaptive_factors=factor_ids)
    if cal.method == "emulator":
        return dataclasses.replace(sc, calibration=cal)
    sc = dataclasses.replace(sc, calibration=cal)
    try:
        choose_factors(sc, None)
    except ValueError as exc:
        raise click.UsageError(f"--factors / calibration.adaptive_factors: {exc}") from None
    return sc


@click.command("calibrate")
@click.argument("mode", type=mode_choice(sorted(TESTS)))
@scenario_option("Scenario name or TOML file (default: quick-rigid / quick-flexible; the paper "
                 "scenarios are paper-rigid-300, the study's set-up with the physical 300 stems, and "
                 "paper-flexible; paper-rigid is the study's 450-stem reproduction, whose column stands). "
                 "List a scenario's parameters with `barleydem params --scenario NAME`.")
@click.option("--campaign", "campaign_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Campaign folder (default: campaigns/<scenario name>); rerun to resume.")
@click.option("-j", "--jobs", type=click.IntRange(1, 1024), default=None,
              help="Engine runs side by side (default: number of cores).")
@click.option("--contacts", "contacts_dir", type=click.Path(file_okay=False, path_type=Path),
              help="flexible only: take the stem-steel contacts from this finished rigid campaign.")
@click.option("--on-failure", "policy", type=click.Choice(POLICIES), default="retry", show_default=True,
              help="Failed runs: retry with a new seed, drop from the analysis, or abort.")
@click.option("--max-retries", type=click.IntRange(0, 20), default=2, show_default=True,
              help="New seeds tried per failed replicate under --on-failure retry.")
@click.option("--method", type=click.Choice(["study", "adaptive", "emulator"]), default=None,
              help="study: the published sequence (PB, path, BBD, verify); adaptive: a space-filling start and "
                   "a Gaussian-process surrogate, then verify; emulator (rigid): single heaps in packing blocks, an "
                   "emulator per response over every heap and history matching in waves, then verify "
                   "(default: the scenario's calibration.method, study; the emulator method is not the default "
                   "until it is measured to answer on the real model).")
@click.option("--factors", "factor_ids", metavar="IDS",
              help="adaptive / emulator: comma-separated factor ids to vary (adaptive default: every factor, or "
                   "the screening's with calibration.adaptive_screen = true; emulator default: x2, x3, x5).")
@click.option("--all-factors", is_flag=True, help="emulator: vary every factor of the scenario (default x2, x3, x5).")
@click.option("--physical", "physical_file", type=click.Path(dir_okay=False, path_type=Path),
              help="emulator: physical data file (barleydem.diagnosis.physical format) whose repose observables are "
                   "targets beside the scenario's [target] (e.g. angle_hr_deg, height_mm, spread_radius_mm).")
@click.option("--executor", type=click.Choice(EXECUTORS), default=None,
              help="Where the runs go: local threads, or a Dask cluster (default: the scenario's "
                   "[machine] executor, else local). See docs/cluster.md for SLURM / PBS.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Dask scheduler address tcp://HOST:PORT or scheduler file (default: [machine] scheduler).")
@click.option("--yes", "confirm", is_flag=True,
              help="Go on when the plan's engine CPU-hours exceed the scenario's machine.budget_cpu_h.")
@click.option("--json", "as_json", is_flag=True, help="Print calibration.json's record (strict JSON) instead of the message.")
def calibrate_cmd(mode, scenario_name, campaign_dir, jobs, contacts_dir, policy, max_retries, method, factor_ids,
                  all_factors, physical_file, executor, scheduler, confirm, as_json):
    """Calibrate the rigid (repose) or flexible (bend) model: PB -> path -> BBD -> optimise -> verify.

    Writes calibration.json and report.md into the campaign folder.  Rerunning the same
    command resumes: finished runs are read from disk, never repeated.  The plan (seeds per
    point from the pilot's centre runs, runs and CPU-hours per stage) is printed before the
    screening design runs; over machine.budget_cpu_h it stops (exit 3) unless --yes.  Exit
    status: 0 calibrated (equivalent or consistent), 3 stopped with a reason, not equivalent
    or over budget, 1 runs failed or engine missing, 2 bad usage.

    \b
    barleydem calibrate flexible                            # quick-flexible, ~50 runs of ~1 CPU-min
    barleydem calibrate rigid --scenario paper-rigid-300    # the paper scenario (days on 2 cores)
    barleydem calibrate rigid --method emulator             # history matching over every heap
                                                            # (exit 3: no parameter set is left)
    """
    from barleydem.calibration import report
    from barleydem.calibration.adaptive import choose_factors, run_adaptive
    from barleydem.calibration.study import run_calibration
    from barleydem.campaign.campaign import Campaign

    test, default = TESTS[mode]
    try:
        sc = load(scenario_name or default)
    except ScenarioError as exc:
        raise click.UsageError(str(exc)) from None
    if sc.test != test and get_test(sc.test).calibration_mode != mode:
        raise click.UsageError(f"{sc.source}: scenario {sc.name!r} is a {sc.test!r} scenario; "
                               f"`calibrate {mode}` needs test {test!r}")
    if sc.target is None or not sc.factors:
        raise click.UsageError(f"{sc.source}: a calibration needs [target] and [factors.*]")
    sc = _with_method(sc, method, factor_ids, choose_factors)
    if sc.calibration.method == "emulator":
        from barleydem.cli.emulator import run_emulator_cli

        if mode != "rigid":
            raise click.UsageError("--method emulator is for `calibrate rigid` (heaps on shared packings)")
        run_emulator_cli(sc, campaign_dir, _executor(sc, executor, scheduler, jobs or os.cpu_count() or 1),
                         policy, max_retries, all_factors, physical_file, confirm)
        return
    if all_factors or physical_file:
        raise click.UsageError("--all-factors and --physical are for --method emulator")
    contacts = None
    if contacts_dir is not None:
        if mode != "flexible":
            raise click.UsageError("--contacts is for `calibrate flexible` (it reads a rigid campaign)")
        overrides, contacts = contacts_from(contacts_dir, type(sc.params))
        factor_params = {f.param for f in sc.factors}
        clash = sorted(set(overrides) & factor_params)
        if clash:
            raise click.UsageError(f"--contacts would set {', '.join(clash)}, which this scenario varies as a "
                                   f"factor; remove the factor or drop --contacts")
        try:
            sc = sc.with_params(overrides, source=f"--contacts {contacts_dir}")
        except ScenarioError as exc:
            raise click.UsageError(str(exc)) from None
        for p in contacts["no_counterpart_in_bend"]:
            click.echo(f"note: the bend test has no parameter {p}; the rigid value is not carried over", err=True)
    adaptive = sc.calibration.method == "adaptive"
    root = campaign_dir or Path("campaigns") / (f"{sc.name}-adaptive" if adaptive else sc.name)
    ex = _executor(sc, executor, scheduler, jobs or os.cpu_count() or 1)
    click.echo(f"barleydem: calibrate {mode} ({sc.calibration.method}) with scenario {sc.name} in {root} "
               f"({ex.describe()}, on failure: {policy})", err=True)
    from barleydem.cli.guard import campaign_guard

    with campaign_guard(ex, "the screening design", root):
        with Campaign(root, sc, policy=policy, max_retries=max_retries, progress=StageProgress(),
                      executor=ex) as camp:
            notify = lambda m: click.echo(f"note: {m}", err=True)  # noqa: E731
            if adaptive:
                record = run_adaptive(camp, contacts=contacts, notify=notify)
            else:
                record = run_calibration(camp, contacts=contacts, notify=notify, confirm=confirm)
            record.write(root / "calibration.json")
            for moved in camp.retire_stale():
                notify(f"{moved.relative_to(root)}: an earlier invocation's, for a stage this path no longer has; "
                       f"moved there")
    rpath = report.write_report(record, root)
    if as_json:
        click.echo(dumps_strict(record.to_dict(), indent=2))
    else:
        click.echo(record.message)
    rc = record.run_counts
    click.echo(f"runs per stage: {', '.join(f'{k} {v}' for k, v in rc.items())} (total {sum(rc.values())}); "
               f"wall time {record.totals.wall_s:.1f} s (runs in progress over all invocations "
               f"{record.totals.active_wall_s:.1f} s); report {rpath}", err=True)
    from barleydem.calibration.record import CALIBRATED_STATUSES

    if record.status not in CALIBRATED_STATUSES:
        sys.exit(EXIT_STOPPED)


def _executor(sc, kind: str | None, scheduler: str | None, jobs: int):
    """The executor from the options, else from the scenario's [machine] section.

    ``--scheduler`` alone means ``--executor dask``.  A :class:`DaskOptions` given as the
    command's context object (``CliRunner().invoke(main, args, obj=opts)``) says how to connect.
    """
    if kind == "local" and scheduler:
        raise click.UsageError("--scheduler is for --executor dask")
    kind = kind or ("dask" if scheduler else sc.machine.executor)
    scheduler = scheduler or sc.machine.scheduler
    if kind == "dask" and not scheduler:
        raise click.UsageError(f"--executor dask needs --scheduler ADDRESS (or [machine] scheduler in {sc.source})")
    try:
        dask = click.get_current_context().find_object(DaskOptions) or DASK_DEFAULTS
        return make_executor(kind, jobs=jobs, scheduler=scheduler or "", dask=dask)
    except ExecutorError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
