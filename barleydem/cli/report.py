"""``barleydem report CAMPAIGN``: rewrite report.md and its figures from a finished campaign."""
from __future__ import annotations

from pathlib import Path

import click

from barleydem.jsonout import dumps_strict


class ReportError(click.ClickException):
    """Not a finished campaign; exits with status 2."""

    exit_code = 2


@click.command("report")
@click.argument("campaign", type=click.Path(file_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print {\"report\": path, \"figures\": [paths]} as JSON.")
def report_cmd(campaign: Path, as_json: bool) -> None:
    """Rewrite CAMPAIGN/report.md (and report/*.png) from the campaign's files.

    Reads calibration.json and refits every stage from designs/*.csv and the runs'
    result.json; runs nothing.

    \b
    barleydem report campaigns/quick-flexible          # rewrites campaigns/quick-flexible/report.md
    """
    from barleydem.calibration import report
    from barleydem.calibration.record import RecordError
    from barleydem.calibration.record_load import load_record

    if not campaign.is_dir():
        raise ReportError(f"{campaign}: no such campaign folder")
    try:
        record = load_record(campaign)
    except RecordError as exc:
        raise ReportError(str(exc)) from None
    path = report.write_report(record, campaign)
    if as_json:
        click.echo(dumps_strict({"report": path, "figures": sorted((campaign / "report").glob("*.png"))}, indent=1))
    else:
        click.echo(str(path))
