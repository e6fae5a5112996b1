"""The ``barleydem`` command group (click).

Sub-commands are loaded when they are called: ``barleydem --help`` lists them from
:data:`COMMANDS` (name, module, short help) and imports none of them, so it starts in a
fraction of a second; ``barleydem CMD ...`` imports only ``CMD``'s module.
"""
from __future__ import annotations

import difflib
import importlib
import logging

import click

from barleydem import __version__

#: every ``-h`` is ``--help``
CONTEXT = {"help_option_names": ["-h", "--help"]}

#: name -> (module, command object, one-line help shown by ``barleydem --help``)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "run": ("run", "run_cmd", "Run one bend (flexible) or repose (rigid) simulation and print its responses."),
    "calibrate": ("calibrate", "calibrate_cmd",
                  "Calibrate the rigid (repose) or flexible (bend) model, resumable."),
    "report": ("report", "report_cmd", "Rewrite a finished campaign's report.md and figures."),
    "params": ("params", "params_cmd", "Every parameter and factor: unit, allowed range, default, doc."),
    "analyze": ("analyze", "analyze", "ANOVA / response-surface fit of any designed-experiment CSV."),
    "synth": ("synth", "synth_cmd", "Twin \"physical\" data from real runs, with an effect withheld."),
    "diagnose": ("diagnose", "diagnose_cmd", "Diagnose the sim-to-real gap against physical data."),
    "store": ("store", "store_cmd", "Pack or unpack finished runs to carry them between machines."),
}


def load_command(name: str) -> click.Command:
    """The click command ``name`` (imports its module), taking ``-h`` as well as ``--help``."""
    module, attr, _ = COMMANDS[name]
    cmd = getattr(importlib.import_module(f"{__package__}.{module}"), attr)
    # set before the command first parses: click fixes its help option then
    for c in [cmd, *getattr(cmd, "commands", {}).values()]:
        c.context_settings = {**CONTEXT, **c.context_settings}
    return cmd


class LazyGroup(click.Group):
    """A group whose sub-commands are imported on first use; unknown names get a "did you mean"."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        return load_command(name)

    def resolve_command(self, ctx: click.Context, args: list[str]):
        name = args[0] if args else ""
        if name and not name.startswith("-") and name not in COMMANDS:
            close = difflib.get_close_matches(name, list(COMMANDS), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; commands: {', '.join(sorted(COMMANDS))}"
            ctx.fail(f"no such command {name!r}{hint}")
        return super().resolve_command(ctx, args)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The listing from :data:`COMMANDS`, without importing the commands."""
        rows = [(name, COMMANDS[name][2]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings=CONTEXT)
@click.version_option(__version__, prog_name="barleydem")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
def main(verbose: int) -> None:
    """Calibrate DEM models of barley seedling stems on real LIGGGHTS and LAMMPS runs.

    \b
    barleydem run bend --scenario quick-flexible      # one bend simulation (~1 CPU-min)
    barleydem calibrate flexible                      # the whole calibration, resumable
    barleydem params --scenario quick-flexible        # what a scenario sets, with units
    barleydem CMD -h                                  # a command's options and an example
    """
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
