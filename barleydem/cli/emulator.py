"""``barleydem calibrate rigid --method emulator``: the command's side of :mod:`barleydem.calibration`.

Exit status: 0 a region and a verified point; 3 the region is empty (closest approach printed and
recorded) or the plan exceeds ``machine.budget_cpu_h`` without ``--yes``; 1 runs failed under
``--on-failure abort``, every run of a stage failed, or the engine is missing; 2 usage errors (bad
physical data, unknown factors or responses, a campaign folder of another scenario).
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import click

from barleydem.campaign.campaign import Campaign
from barleydem.cli.guard import EXIT_STOPPED, campaign_guard
from barleydem.progress import StageProgress


def physical_targets(path: Path, sc) -> list:
    """The repose observables of a physical data file as emulator targets.

    Raises
    ------
    click.UsageError
        The file is unusable, or holds no repose observation with a scatter.
    """
    from barleydem.calibration.history import Target
    from barleydem.diagnosis.physical import PhysicalDataError, read

    try:
        data = read(path)
    except PhysicalDataError as exc:
        raise click.UsageError(str(exc)) from None
    out = []
    for o in data.for_test("repose"):
        if o.sd is None or o.n < 2:
            raise click.UsageError(f"{path}: {o.label()}: a target needs its scatter (two or more replicates, or "
                                   f"a summary with sd or cv_percent)")
        out.append(Target(o.observable, o.mean, float(o.sd), int(o.n), f"{path} rows {o.rows}"))
    if not out:
        raise click.UsageError(f"{path}: no repose observation (test column 'repose')")
    return out


def run_emulator_cli(sc, campaign_dir: Path | None, ex, policy: str, max_retries: int, all_factors: bool,
                     physical_file: Path | None, confirm: bool) -> None:
    """Run the emulator method and exit with its status (module docstring)."""
    from barleydem.calibration.method import choose_factors, run_emulator, targets_from
    from barleydem.calibration.emulator_record import write_report

    if all_factors:
        if sc.calibration.emulator_factors:
            raise click.UsageError("--all-factors and --factors / calibration.emulator_factors exclude each other")
        cal = dataclasses.replace(sc.calibration, emulator_factors=",".join(f.id for f in sc.factors))
        sc = dataclasses.replace(sc, calibration=cal)
    extra = physical_targets(physical_file, sc) if physical_file else []
    try:
        choose_factors(sc)
        targets_from(sc, extra)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    root = campaign_dir or Path("campaigns") / f"{sc.name}-emulator"
    click.echo(f"barleydem: calibrate rigid (emulator) with scenario {sc.name} in {root} ({ex.describe()}, on "
               f"failure: {policy})", err=True)
    with campaign_guard(ex, "the design"):
        with Campaign(root, sc, policy=policy, max_retries=max_retries, progress=StageProgress(),
                      executor=ex) as camp:
            rec = run_emulator(camp, notify=lambda m: click.echo(f"note: {m}", err=True), confirm=confirm,
                               targets=extra)
            rec.write(root / "calibration.json")
    rpath = write_report(rec, root)
    click.echo(rec.message)
    rc = rec.run_counts
    click.echo(f"runs: {sum(rc.values())} in {len(rc)} stages; wall time {rec.totals.get('wall_s', 0):.1f} s; "
               f"report {rpath}", err=True)
    from barleydem.calibration.record import CALIBRATED_STATUSES

    if rec.status not in CALIBRATED_STATUSES:
        sys.exit(EXIT_STOPPED)
