"""The ``barleydem`` command group (click)."""
from __future__ import annotations

import logging

import click

from . import __version__


@click.group()
@click.version_option(__version__, prog_name="barleydem")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
def main(verbose: int) -> None:
    """Calibrate DEM models of barley seedling stems on real LIGGGHTS and LAMMPS runs."""
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


# Sub-commands are registered below, one line each.

from .cli_analyze import analyze  # noqa: E402
main.add_command(analyze)
from .cli_run import run_cmd  # noqa: E402

main.add_command(run_cmd)
from .cli_calibrate import calibrate_cmd  # noqa: E402
main.add_command(calibrate_cmd)
from .cli_report import report_cmd  # noqa: E402
main.add_command(report_cmd)
from .cli_params import params_cmd  # noqa: E402
main.add_command(params_cmd)
from .cli_diagnose import diagnose_cmd  # noqa: E402
main.add_command(diagnose_cmd)
from .cli_synth import synth_cmd  # noqa: E402
main.add_command(synth_cmd)
from .cli_store import store_cmd  # noqa: E402
main.add_command(store_cmd)
