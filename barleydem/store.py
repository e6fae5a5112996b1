"""Finished runs moved between machines: ``barleydem store pack`` and ``barleydem store unpack``.

A run store is a folder of content-addressed run folders (``<test>-<run id>``: a campaign's
``runs/``, the diagnosis store ``campaigns/store``, a benchmark's ``--out``).  A rerun of the
same command reads every finished run back from it, so a store carried to another machine (a
cluster's results brought home, a workstation that is wiped between sessions) lets a campaign,
a diagnosis or a benchmark resume there without running anything twice.

The archive (``.tar.gz``) holds, per run folder, what a resumed command reads: ``spec.json``
and ``result.json`` (or ``FAILED.json``: a failed run is data too) and the small outputs the
reports draw (:data:`OUTPUTS`); and every file another run folder links to (a shared repose
packing's ``packed.restart``, from which new design points of that seed start).  Dumps and logs
stay behind: a re-analysis that needs them (e.g. ``benchmarks/repose_estimators.py``) needs the
original folders.

Unpacking checks every member (a regular file named ``<test>-<16 hex>/<allowed name>``; no
links, no paths outside the store), writes each run folder beside the store and renames it into
place, so an interrupted unpack leaves no half-written run folder; a run folder the store
already holds is kept as it is (its run id names the same run) and counted as skipped.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import tarfile
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from .runner import write_json_atomic

#: a finished run folder holds one of these (a failed run is data too)
FINISHED = ("result.json", "FAILED.json")
#: what a resumed command reads from a run folder
RECORDS = ("spec.json",) + FINISHED
#: small outputs drawn by the reports (the bend's load curve, the repose heap's side view)
OUTPUTS = ("load_curve.csv", "heap_side.png")
#: a run folder's name: ``<test>-<run id>``
RUN_FOLDER = re.compile(r"[a-z][a-z0-9-]*-[0-9a-f]{16}")
_FILE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
#: a linked file larger than this is refused on packing (a restart of a 300-stem packing is 2.4 MB)
MAX_LINKED_BYTES = 64 * 2 ** 20


class StoreError(Exception):
    """A store or an archive that cannot be packed or unpacked; the message names the file."""


@dataclass
class Summary:
    """What a pack or an unpack did."""

    runs: int = 0
    failed: int = 0
    linked_files: int = 0
    skipped: list[str] = field(default_factory=list)
    bytes: int = 0

    def line(self, verb: str) -> str:
        out = f"{verb} {self.runs} run folders ({self.failed} failed runs among them)"
        if self.linked_files:
            out += f", {self.linked_files} linked files (prepared specimens)"
        if self.skipped:
            out += f"; {len(self.skipped)} already in the store, kept as they were"
        return out


def _run_folders(store: Path) -> list[Path]:
    return sorted(p for p in store.iterdir() if p.is_dir() and not p.is_symlink() and RUN_FOLDER.fullmatch(p.name))


def _linked(store: Path, folders: list[Path]) -> dict[str, set[str]]:
    """Files of one run folder that a link in another run folder points to: {folder: {file}}."""
    out: dict[str, set[str]] = {}
    for d in folders:
        for f in d.iterdir():
            if not f.is_symlink():
                continue
            target = Path(os.readlink(f))
            parts = target.parts
            if len(parts) == 3 and parts[0] == ".." and RUN_FOLDER.fullmatch(parts[1]) and _FILE.fullmatch(parts[2]):
                if (store / parts[1] / parts[2]).is_file():
                    out.setdefault(parts[1], set()).add(parts[2])
    return out


def pack(store: Path | str, out: Path | str, records_only: bool = False) -> Summary:
    """Write the finished and failed runs of ``store`` into the archive ``out`` (``.tar.gz``).

    ``records_only`` leaves the report outputs (:data:`OUTPUTS`) behind too: the archive holds what
    a resumed command reads and the files other runs link to, a few kB a run instead of ~50 kB for a
    bend run's load curve (reports drawn from such a store have no curves or side views).
    """
    store, out = Path(store), Path(out)
    if not store.is_dir():
        raise StoreError(f"{store}: no such run store (a folder of <test>-<run id> run folders)")
    folders = _run_folders(store)
    linked = _linked(store, folders)
    summary = Summary()
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    os.close(fd)
    try:
        with tarfile.open(tmp, "w:gz") as tar:
            for d in folders:
                records = [n for n in RECORDS if (d / n).is_file() and not (d / n).is_symlink()]
                if not set(FINISHED) & set(records):
                    continue  # unfinished (or running): nothing a resumed command could read
                names = records + ([] if records_only else
                                   [n for n in OUTPUTS if (d / n).is_file() and not (d / n).is_symlink()])
                extra = sorted(linked.get(d.name, ()))
                for n in extra:
                    if (d / n).stat().st_size > MAX_LINKED_BYTES:
                        raise StoreError(f"{d / n}: a linked file of {(d / n).stat().st_size} bytes, more than "
                                         f"{MAX_LINKED_BYTES} (not a prepared specimen of barleydem's tests?)")
                for n in dict.fromkeys(names + extra):
                    tar.add(d / n, arcname=f"{d.name}/{n}", recursive=False)
                summary.runs += 1
                summary.failed += "result.json" not in records
                summary.linked_files += len(extra)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    summary.bytes = out.stat().st_size
    return summary


def _members(archive: Path, tar: tarfile.TarFile) -> dict[str, dict[str, tarfile.TarInfo]]:
    """The archive's run folders and their files, every member checked."""
    folders: dict[str, dict[str, tarfile.TarInfo]] = {}
    for m in tar.getmembers():
        parts = m.name.split("/")
        if m.isdir() and len(parts) == 1 and RUN_FOLDER.fullmatch(parts[0]):
            continue
        if not m.isfile() or len(parts) != 2 or not RUN_FOLDER.fullmatch(parts[0]) or not _FILE.fullmatch(parts[1]):
            raise StoreError(f"{archive}: member {m.name!r} is not a run folder's regular file "
                             f"(<test>-<16 hex digits>/<file name>); nothing was unpacked")
        folders.setdefault(parts[0], {})[parts[1]] = m
    for name, files in folders.items():
        if "spec.json" not in files or not (set(FINISHED) & set(files)):
            raise StoreError(f"{archive}: run folder {name} has no spec.json and result.json (or FAILED.json); "
                             f"nothing was unpacked")
    return folders


def unpack(archive: Path | str, store: Path | str) -> Summary:
    """Put the run folders of ``archive`` into ``store`` (created if needed); existing runs are kept."""
    archive, store = Path(archive), Path(store)
    if not archive.is_file():
        raise StoreError(f"{archive}: no such archive")
    try:
        tar = tarfile.open(archive, "r:gz")
    except (tarfile.TarError, OSError) as exc:
        raise StoreError(f"{archive}: not a .tar.gz archive of a run store ({exc})") from None
    summary = Summary()
    with tar:
        folders = _members(archive, tar)
        store.mkdir(parents=True, exist_ok=True)
        for name, files in sorted(folders.items()):
            dest = store / name
            if dest.exists() and any((dest / n).is_file() for n in FINISHED):
                summary.skipped.append(name)
                continue
            tmp = Path(tempfile.mkdtemp(prefix=f".unpack-{name}.", dir=store))
            try:
                for fname, m in files.items():
                    fh = tar.extractfile(m)
                    data = fh.read() if fh is not None else b""
                    if fname == "result.json":
                        write_json_atomic(tmp / fname, _relocated(archive, name, data, dest))
                    else:
                        (tmp / fname).write_bytes(data)
                    # the packed times: a campaign's active wall time is read from when spec.json
                    # and result.json were written (Campaign.active_wall_s), on the machine that ran
                    os.utime(tmp / fname, (m.mtime, m.mtime))
                if dest.exists():  # an unfinished folder of the same run: replaced by the finished one
                    shutil.rmtree(dest)
                os.replace(tmp, dest)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            summary.runs += 1
            summary.failed += "result.json" not in files
            summary.linked_files += len(set(files) - set(RECORDS) - set(OUTPUTS))
    return summary


def _relocated(archive: Path, name: str, data: bytes, dest: Path) -> dict:
    """``result.json`` with ``run_dir`` naming its new folder (the rest as it was)."""
    try:
        res = json.loads(data)
    except ValueError as exc:
        raise StoreError(f"{archive}: {name}/result.json is not JSON ({exc}); nothing more was unpacked") from None
    if not isinstance(res, dict):
        raise StoreError(f"{archive}: {name}/result.json is not a JSON object; nothing more was unpacked")
    if "run_dir" in res:
        res["run_dir"] = str(dest.resolve())
    return res
