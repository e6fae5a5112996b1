"""``barleydem store pack|unpack``: carry finished runs to another machine (see :mod:`barleydem.store`)."""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

import click

from barleydem.jsonout import dumps_strict


class StoreCliError(click.ClickException):
    """A store or an archive that cannot be packed or unpacked; exits with status 2."""

    exit_code = 2


@click.group("store")
def store_cmd() -> None:
    """Carry finished runs between machines: a rerun of the same command elsewhere resumes from them.

    \b
    barleydem store pack campaigns/store --out store.tar.gz      # here
    barleydem store unpack store.tar.gz campaigns/store          # there; then rerun the command
    """


@store_cmd.command("pack")
@click.argument("store", type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="The archive to write (.tar.gz).")
@click.option("--records-only", is_flag=True,
              help="Leave the report outputs (heap side views) behind too: only what a resumed command reads "
                   "(records, the bend's load curves) and linked files.")
@click.option("--json", "as_json", is_flag=True, help="Print what was packed as JSON.")
def pack_cmd(store: Path, out: Path, records_only: bool, as_json: bool) -> None:
    """Pack the finished (and failed) runs of STORE into an archive.

    STORE is a folder of run folders: a campaign's runs/, the diagnosis store
    (campaigns/store) or a benchmark's output folder.  Packed per run: spec.json, result.json
    or FAILED.json, the small outputs the reports draw, and the files other runs link to (a
    shared repose packing's restart); dumps and logs stay behind.

    \b
    barleydem store pack campaigns/quick-flexible/runs --out quick-flexible-runs.tar.gz
    """
    from barleydem.store import pack

    _carry(lambda: pack(store, out, records_only=records_only), out, store, as_json,
           lambda s: f"{s.line('packed')} into {out} ({s.bytes / 1e6:.2f} MB)")


@store_cmd.command("unpack")
@click.argument("archive", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("store", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print what was unpacked as JSON.")
def unpack_cmd(archive: Path, store: Path, as_json: bool) -> None:
    """Unpack ARCHIVE (from `barleydem store pack`) into the run folder STORE.

    Runs STORE already holds are kept as they are; each run folder is written whole or not
    at all.  Then rerun the campaign, diagnosis or benchmark with the same store: it reads
    the unpacked runs back and runs only what is missing.

    \b
    barleydem store unpack quick-flexible-runs.tar.gz campaigns/quick-flexible/runs
    """
    from barleydem.store import unpack

    _carry(lambda: unpack(archive, store), archive, store, as_json, lambda s: f"{s.line('unpacked')} into {store}")


def _carry(run: Callable[[], Any], archive: Path, store: Path, as_json: bool, line: Callable[[Any], str]) -> None:
    """Pack or unpack (``run``) and print its summary: as JSON, or as ``line(summary)``.

    A StoreError exits with status 2.
    """
    from barleydem.store import StoreError

    try:
        s = run()
    except StoreError as exc:
        raise StoreCliError(str(exc)) from None
    if as_json:
        click.echo(dumps_strict({"archive": archive, "store": store, **dataclasses.asdict(s)}, indent=1))
    else:
        click.echo(line(s))
