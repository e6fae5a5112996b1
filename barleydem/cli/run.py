"""``barleydem run TEST``: one simulation in its own run folder."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from barleydem.cli.names import scenario_option, set_option, test_choice
from barleydem.engines import EngineError
from barleydem.jsonout import dumps_strict
from barleydem.progress import RunStatus
from barleydem.scenario import ScenarioError, load, parse_overrides
from barleydem.virtual.base import ResultError
from barleydem.virtual.templates import TemplateError

DEFAULT_SCENARIO = {"repose": "quick-rigid", "bend": "quick-flexible"}


def load_scenario(test: str, name: str | None, overrides: tuple[str, ...]):
    """Load a scenario for ``test``, apply ``--set``; ScenarioError -> click usage error (exit 2)."""
    try:
        sc = load(name or DEFAULT_SCENARIO[test])
        if sc.test != test:
            raise ScenarioError(sc.source, "scenario.test", f"is {sc.test!r}, but `run {test}` needs {test!r}")
        return sc.with_params(parse_overrides(overrides))
    except ScenarioError as exc:
        raise click.UsageError(str(exc)) from None


@click.command("run")
@click.argument("test", type=test_choice(sorted(DEFAULT_SCENARIO)))
@scenario_option("Scenario name in scenarios/ or a TOML file (default: quick-rigid / quick-flexible).")
@set_option("Override a parameter (or a factor id such as x2); repeatable.")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=1, show_default=True,
              help="Seed of the run (insertion positions, orientations).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("runs"), show_default=True,
              help="Folder that receives the run folder <test>-<run_id>.")
@click.option("--force", is_flag=True, help="Run again even if this exact run has finished before.")
@click.option("--json", "as_json", is_flag=True, help="Print the responses as one JSON object.")
def run_cmd(test, scenario_name, overrides, seed, out, force, as_json):
    """Run one TEST simulation, bend (flexible) or repose (rigid), and print its responses.

    \b
    barleydem run bend --scenario quick-flexible --set x9=1.2e8   # one bend run, x9 = 120 MPa (~1 CPU-min)
    barleydem run rigid --seed 2 --json                           # one quick-rigid heap, responses as JSON
    """
    from barleydem.runner import execute

    sc = load_scenario(test, scenario_name, overrides)
    click.echo(f"barleydem: {test} with scenario {sc.name}, seed {seed}", err=True)
    status = RunStatus()   # on stderr: stdout keeps only the result (one JSON object with --json)
    try:
        res = execute(sc, seed, out, force=force, progress=status)
    except EngineError as exc:
        click.echo(f"error: {exc}\n--- log tail ---\n{exc.log_tail}", err=True)
        sys.exit(1)
    except (ResultError, TemplateError) as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except OSError as exc:   # --out not a folder, disk full
        click.echo(f"error: {out}: {exc.strerror or exc}", err=True)
        sys.exit(1)
    finally:
        status.close()
    if as_json:
        click.echo(dumps_strict(res, sort_keys=True, default=str))
    else:
        for k in sorted(res):
            if not isinstance(res[k], list):
                click.echo(f"{k:28s} {res[k]}")
