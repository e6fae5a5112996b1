"""Readers for engine outputs: ``dump custom`` and ``dump local`` text, log markers and thermo tables.

No physics here: text -> numpy / pandas, vectorised (the atom or entry block of a frame
is parsed by pandas' C reader in one call, never line by line in Python).
"""
from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # imported where it is used, so that the CLI starts without it
    import pandas as pd


class DumpError(ValueError):
    """A dump or log file is missing or malformed; names the file."""


@dataclass(frozen=True)
class Frame:
    """One snapshot of a ``dump custom`` file."""

    timestep: int
    natoms: int
    box: np.ndarray          # (3, 2) lo/hi per axis
    atoms: pd.DataFrame      # one column per dumped quantity


_INT_COLS = {"id", "type", "id_multisphere", "mol", "proc"}


def read_dump(path: Path | str) -> list[Frame]:
    """Read every frame of a LIGGGHTS/LAMMPS ``dump custom`` text file.

    Integer columns (``id``, ``type``, ``id_multisphere``...) are returned as int64.

    Raises
    ------
    DumpError
        The file is missing, empty or a frame is inconsistent (atom count, columns).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DumpError(f"{path}: cannot read dump: {exc.strerror}") from None
    chunks = text.split("ITEM: TIMESTEP")
    frames = []
    for chunk in chunks[1:]:
        frames.append(_parse_frame(chunk, path))
    if not frames:
        raise DumpError(f"{path}: no 'ITEM: TIMESTEP' frame found")
    return frames


def _parse_block(chunk: str, path: Path, count_item: str, rows_item: str
                 ) -> tuple[int, int, list[str], pd.DataFrame]:
    """One ``ITEM: TIMESTEP`` block: (timestep, row count, header lines, table of its rows).

    ``count_item`` / ``rows_item`` are ``NUMBER OF ATOMS`` / ``ATOMS`` for ``dump custom``
    and ``NUMBER OF ENTRIES`` / ``ENTRIES`` for ``dump local``.
    """
    import pandas as pd

    try:
        head, body = chunk.split(f"ITEM: {rows_item}", 1)
        h = head.split("\n")
        timestep = int(h[1])
        i_n = next(i for i, line in enumerate(h) if line.startswith(f"ITEM: {count_item}"))
        n = int(h[i_n + 1])
    except (ValueError, StopIteration, IndexError):
        raise DumpError(f"{path}: malformed frame header") from None
    line_end = body.find("\n")
    if line_end < 0:  # the column line is the file's last: no rows follow
        line_end = len(body)
    cols, rows = body[:line_end].split(), body[line_end + 1:]
    if n == 0 or not rows.strip():
        table = pd.DataFrame({c: np.empty(0) for c in cols})
    else:
        table = pd.read_csv(io.StringIO(rows), sep=r"\s+", header=None, names=cols, nrows=n,
                            dtype=np.float64, engine="c")
    if len(table) != n or table.isna().any().any():
        raise DumpError(f"{path}: frame at step {timestep} has {len(table)} complete rows, header says {n}")
    return timestep, n, h, table


def _parse_frame(chunk: str, path: Path) -> Frame:
    timestep, natoms, h, atoms = _parse_block(chunk, path, "NUMBER OF ATOMS", "ATOMS")
    try:
        i_b = next(i for i, line in enumerate(h) if line.startswith("ITEM: BOX BOUNDS"))
        box = np.array([[float(v) for v in h[i_b + 1 + k].split()[:2]] for k in range(3)])
    except (ValueError, StopIteration, IndexError):
        raise DumpError(f"{path}: malformed frame header") from None
    for c in atoms.columns:
        if c in _INT_COLS:
            atoms[c] = atoms[c].astype(np.int64)
    return Frame(timestep, natoms, box, atoms)


def read_local(path: Path | str) -> pd.DataFrame:
    """Read every block of a LAMMPS ``dump local`` text file into one table.

    Returns
    -------
    pandas.DataFrame
        Column ``timestep`` plus one float column per dumped quantity (named as in the
        ``ITEM: ENTRIES`` line); no rows when no block has entries.

    Raises
    ------
    DumpError
        The file is missing or a block is malformed.
    """
    import pandas as pd

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DumpError(f"{path}: cannot read dump: {exc.strerror}") from None
    tables = []
    for chunk in text.split("ITEM: TIMESTEP")[1:]:
        timestep, _, _, table = _parse_block(chunk, path, "NUMBER OF ENTRIES", "ENTRIES")
        table.insert(0, "timestep", np.full(len(table), timestep, dtype=np.int64))
        tables.append(table)
    if not tables:
        return pd.DataFrame({"timestep": np.empty(0, dtype=np.int64)})
    return pd.concat(tables, ignore_index=True)


_MARK = re.compile(r"^BARLEYDEM_(\w+)\s*(.*)$", re.MULTILINE)
_KV = re.compile(r"(\w+)=(\S+)")


def read_markers(path: Path | str) -> dict:
    """Parse the ``BARLEYDEM_*`` lines a template printed into an engine log.

    Returns
    -------
    dict
        ``params``: {name: float} from ``BARLEYDEM_PARAM name value``;
        ``inserted``: {class: float} from ``BARLEYDEM_INSERTED class n``;
        ``events``: {EVENT: {key: value}} for the last of each other marker
        (``key=value`` pairs); ``progress``: list of (EVENT, {key: value}) in order.
    """
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise DumpError(f"{path}: cannot read log: {exc.strerror}") from None
    params: dict[str, float] = {}
    inserted: dict[int, float] = {}
    events: dict[str, dict[str, str]] = {}
    progress = []
    for name, rest in _MARK.findall(text):
        if name == "PARAM":
            parts = rest.split()
            if len(parts) == 2:
                try:
                    params[parts[0]] = float(parts[1])
                except ValueError:
                    raise DumpError(f"{path}: unreadable parameter echo {rest!r}") from None
        elif name == "INSERTED":
            c, n = rest.split()
            inserted[int(c)] = float(n)
        else:
            kv = dict(_KV.findall(rest))
            events[name] = kv
            progress.append((name, kv))
    return {"params": params, "inserted": inserted, "events": events, "progress": progress}


def read_columns(path: Path | str, names: list[str] | None = None) -> pd.DataFrame:
    """Read a whitespace table with ``#`` comment lines (``fix ave/time`` output)."""
    import pandas as pd

    path = Path(path)
    try:
        return pd.read_csv(path, sep=r"\s+", comment="#", header=None, names=names, engine="c")
    except (OSError, pd.errors.EmptyDataError) as exc:
        raise DumpError(f"{path}: cannot read table: {exc}") from None
