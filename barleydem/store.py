"""Finished runs moved between machines: ``barleydem store pack`` and ``barleydem store unpack``.

A run store is a folder of content-addressed run folders (``<test>-<run id>``: a campaign's
``runs/``, the diagnosis store ``campaigns/store``, a benchmark's ``--out``).  A rerun of the
same command reads every finished run back from it, so a store carried to another machine (a
cluster's results brought home, a workstation that is wiped between sessions) lets a campaign,
a diagnosis or a benchmark resume there without running anything twice.

The archive (``.tar.gz``) holds, per run folder, what a resumed command reads: ``spec.json``
and ``result.json`` (or ``FAILED.json``: a failed run is data too), the bend's load curve
(:data:`DATA`: the diagnosis derives its observables from it) and the small outputs the
reports draw (:data:`OUTPUTS`); and every file another run folder links to (a shared repose
packing's ``packed.restart``, from which new design points of that seed start).  Dumps and logs
stay behind: a re-analysis that needs them (e.g. ``benchmarks/repose_estimators.py``) needs the
original folders.

Unpacking checks every member (a regular file named ``<test>-<16 hex>/<allowed name>``, of at
most :attr:`StoreLimits.record_bytes` for a record and :attr:`StoreLimits.linked_bytes` for another file; no links,
no paths outside the store) before it writes anything, streams each member to a staging folder
beside the store and renames the folder into place, so an interrupted unpack leaves no
half-written run folder.  A run folder the store already holds with a result (or a failure) is
kept as it is (its run id names the same run) and counted as skipped; one whose run is in
progress (its ``.lock`` held by a runner) is left alone and counted as in use; an unfinished one
nobody works in gets the archive's files under its lock, the finishing record last.  Unpacks
beside a running campaign, or beside each other, are safe.  A run folder of the store that is a
link or a file is refused.
"""
from __future__ import annotations

import contextlib
import errno
import gzip
import json
import os
import re
import shutil
import tarfile
import tempfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from barleydem.campaign.files import umask_mode
from .locks import try_run_lock
from .runner import write_json_atomic
from .virtual import get_test

#: a finished run folder holds one of these (a failed run is data too)
FINISHED = ("result.json", "FAILED.json")
#: what a resumed command reads from a run folder
RECORDS = ("spec.json",) + FINISHED
#: small outputs a resumed command reads besides the records: the bend's load curve (the diagnosis
#: derives its observables from it); packed always
DATA = ("load_curve.csv",)
#: small outputs only the reports draw (the repose heap's side view); a records-only pack leaves them
OUTPUTS = ("heap_side.png",)
#: a run folder's name: ``<test>-<run id>``
RUN_FOLDER = re.compile(r"[a-z][a-z0-9-]*-[0-9a-f]{16}")
_FILE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


@dataclass(frozen=True)
class StoreLimits:
    """What a pack or an unpack allows (a test passes ``dataclasses.replace(LIMITS, ...)``).

    Attributes
    ----------
    linked_bytes : int
        A linked file larger than this is refused on packing and unpacking (a restart of a
        300-stem packing is 2.4 MB).
    record_bytes : int
        A record (spec.json, result.json, FAILED.json) larger than this is refused on unpacking
        (they are kB).
    unpack_bytes : int
        All members of one archive together, unpacked (a few MB a campaign; far more is a
        hostile archive).
    unpack_wait_s : float
        How long an unpack waits for a run folder's lock held by another unpack (which writes a
        few files under it); a runner holds it for its whole run: then the folder is left alone.
    """

    linked_bytes: int = 64 * 2 ** 20
    record_bytes: int = 2 ** 20
    unpack_bytes: int = 8 * 2 ** 30
    unpack_wait_s: float = 5.0


LIMITS = StoreLimits()


class StoreError(Exception):
    """A store or an archive that cannot be packed or unpacked; the message names the file."""


@dataclass
class Summary:
    """What a pack or an unpack did."""

    runs: int = 0
    failed: int = 0
    linked_files: int = 0
    skipped: list[str] = field(default_factory=list)
    in_use: list[str] = field(default_factory=list)
    bytes: int = 0

    def line(self, verb: str) -> str:
        out = f"{verb} {self.runs} run folders ({self.failed} failed runs among them)"
        if self.linked_files:
            out += f", {self.linked_files} linked files (prepared specimens)"
        if self.skipped:
            out += f"; {len(self.skipped)} already in the store, kept as they were"
        if self.in_use:
            out += (f"; {len(self.in_use)} being run now, left alone (unpack again once the run is done "
                    f"if its result is wanted from the archive)")
        return out


def _run_folders(store: Path) -> list[Path]:
    return sorted(p for p in store.iterdir() if p.is_dir() and not p.is_symlink() and RUN_FOLDER.fullmatch(p.name))


def _linked(store: Path, folders: list[Path]) -> dict[str, set[str]]:
    """Files of one run folder that later runs start from: {folder: {file}}.  Those a link in another
    run folder points to, and a prerequisite test's shared outputs (its ``shared_outputs``: a repose
    packing's restart) whether or not a link is left, for an unpacked store has none and a store
    packed again from it must not lose them."""
    out: dict[str, set[str]] = {}
    for d in folders:
        try:
            shared = get_test(d.name.rsplit("-", 1)[0]).shared_outputs
        except KeyError:
            shared = ()
        for name in shared:
            if (d / name).is_file() and not (d / name).is_symlink():
                out.setdefault(d.name, set()).add(name)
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


def pack(store: Path | str, out: Path | str, records_only: bool = False, limits: StoreLimits = LIMITS) -> Summary:
    """Write the finished and failed runs of ``store`` into the archive ``out`` (``.tar.gz``).

    ``records_only`` leaves the report outputs (:data:`OUTPUTS`) behind too: the archive holds what
    a resumed command reads (the records and :data:`DATA`, the bend's load curve from which the
    diagnosis derives its observables) and the files other runs link to (reports drawn from such a
    store have no heap side views).
    """
    store, out = Path(store), Path(out)
    if not store.is_dir():
        raise StoreError(f"{store}: no such run store (a folder of <test>-<run id> run folders)")
    folders = _run_folders(store)
    linked = _linked(store, folders)
    summary = Summary()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
        umask_mode(fd)
        os.close(fd)
    except OSError as exc:
        raise StoreError(f"{out}: cannot write the archive there: {exc.strerror or exc}") from None
    try:
        with tarfile.open(tmp, "w:gz") as tar:
            for d in folders:
                _pack_folder(tar, d, linked.get(d.name, ()), records_only, summary, limits)
        os.replace(tmp, out)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise StoreError(f"{out}: cannot write the archive: {exc.strerror or exc} "
                         f"({getattr(exc, 'filename', '') or out}); nothing was written") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    summary.bytes = out.stat().st_size
    return summary


def _pack_folder(tar: tarfile.TarFile, d: Path, linked, records_only: bool, summary: Summary,
                 limits: StoreLimits) -> None:
    """Add one finished run folder to ``tar``, whole: its files are opened first, so a file replaced or
    removed meanwhile by a runner (a rerun starting) leaves the folder out instead of half in."""
    records = [n for n in RECORDS if (d / n).is_file() and not (d / n).is_symlink()]
    if not set(FINISHED) & set(records):
        return  # unfinished (or running): nothing a resumed command could read
    names = records + [n for n in DATA + ((), OUTPUTS)[not records_only]
                       if (d / n).is_file() and not (d / n).is_symlink()]
    extra = sorted(linked)
    with contextlib.ExitStack() as stack:
        handles = {}
        for n in dict.fromkeys(names + extra):
            try:
                handles[n] = stack.enter_context(open(d / n, "rb"))
            except FileNotFoundError:
                return  # changed while packing: a rerun started in it, so it is not finished now
        if not set(FINISHED) & set(handles):
            return
        for n in extra:
            size = os.fstat(handles[n].fileno()).st_size
            if size > limits.linked_bytes:
                raise StoreError(f"{d / n}: a linked file of {size} bytes, more than "
                                 f"{limits.linked_bytes} (not a prepared specimen of barleydem's tests?)")
        for n, fh in handles.items():
            tar.addfile(tar.gettarinfo(arcname=f"{d.name}/{n}", fileobj=fh), fh)
    summary.runs += 1
    summary.failed += "result.json" not in handles
    summary.linked_files += len(extra)


def _members(archive: Path, tar: tarfile.TarFile, limits: StoreLimits) -> dict[str, dict[str, tarfile.TarInfo]]:
    """The archive's run folders and their files, every member checked (names, types, sizes)."""
    folders: dict[str, dict[str, tarfile.TarInfo]] = {}
    total = 0
    for m in tar:  # streamed: each header read as it comes, no member held in memory
        parts = m.name.split("/")
        if m.isdir() and len(parts) == 1 and RUN_FOLDER.fullmatch(parts[0]):
            continue
        if not m.isfile() or len(parts) != 2 or not RUN_FOLDER.fullmatch(parts[0]) or not _FILE.fullmatch(parts[1]):
            raise StoreError(f"{archive}: member {m.name!r} is not a run folder's regular file "
                             f"(<test>-<16 hex digits>/<file name>); nothing was unpacked")
        limit = limits.record_bytes if parts[1] in RECORDS else limits.linked_bytes
        if m.size > limit:
            raise StoreError(f"{archive}: member {m.name} would be {m.size} bytes, more than the {limit} a "
                             f"{'record' if limit == limits.record_bytes else 'file'} of a run folder may be; "
                             f"nothing was unpacked")
        total += m.size
        if total > limits.unpack_bytes:
            raise StoreError(f"{archive}: the members would be more than {limits.unpack_bytes} bytes in all; "
                             f"nothing was unpacked (split the store into several archives)")
        folders.setdefault(parts[0], {})[parts[1]] = m
    for name, files in folders.items():
        if "spec.json" not in files or not (set(FINISHED) & set(files)):
            raise StoreError(f"{archive}: run folder {name} has no spec.json and result.json (or FAILED.json); "
                             f"nothing was unpacked")
    return folders


#: errors of reading a damaged archive (a truncated gzip stream ends in EOFError, a flipped byte in
#: a tar, gzip or zlib error)
_READ_ERRORS = (tarfile.TarError, EOFError, zlib.error, gzip.BadGzipFile)


def unpack(archive: Path | str, store: Path | str, limits: StoreLimits = LIMITS) -> Summary:
    """Put the run folders of ``archive`` into ``store`` (created if needed); existing runs are kept.

    A run folder of the store that holds a result (or a failure) is kept as it is; one whose run is
    in progress (its ``.lock`` held by a runner, :func:`barleydem.locks.run_lock`) is left alone and
    counted as in use; an unfinished folder no one works in gets the archive's files, written under
    its lock, ``result.json`` last.  Concurrent unpacks of one archive write each folder once.

    Raises
    ------
    StoreError
        A missing, damaged or hostile archive, a store that is not a folder, a run folder of the
        store that is a link or a file, or a file that cannot be written; the message names it.
    """
    archive, store = Path(archive), Path(store)
    if not archive.is_file():
        raise StoreError(f"{archive}: no such archive")
    try:
        with tarfile.open(archive, "r:gz") as tar:
            folders = _members(archive, tar, limits)
    except _READ_ERRORS as exc:
        raise StoreError(f"{archive}: not a .tar.gz archive of a run store, or a damaged one "
                         f"({type(exc).__name__}: {exc}); nothing was unpacked") from None
    except OSError as exc:
        raise StoreError(f"{archive}: cannot be read ({exc.strerror or exc})") from None
    _check_store(store, folders)
    summary = Summary()
    try:
        with tarfile.open(archive, "r:gz") as tar:
            wanted = {m.name: m for files in folders.values() for m in files.values()}
            staged: dict[str, Path] = {}
            try:
                for m in tar:  # one pass in archive order: each member copied to its staging folder
                    if m.name not in wanted:
                        continue
                    name, fname = m.name.split("/")
                    if name not in staged:
                        staged[name] = Path(tempfile.mkdtemp(prefix=f".unpack-{name}.", dir=store))
                        umask_mode(staged[name], directory=True)
                    _copy_member(archive, tar, m, staged[name] / fname)
                for name, files in sorted(folders.items()):
                    outcome = _place(archive, name, staged[name], store / name, files, limits)
                    if outcome == "skipped":
                        summary.skipped.append(name)
                    elif outcome == "in_use":
                        summary.in_use.append(name)
                    else:
                        summary.runs += 1
                        summary.failed += "result.json" not in files
                        summary.linked_files += len(set(files) - set(RECORDS) - set(DATA) - set(OUTPUTS))
            finally:
                for tmp in staged.values():
                    shutil.rmtree(tmp, ignore_errors=True)
    except _READ_ERRORS as exc:
        raise StoreError(f"{archive}: damaged while unpacking ({type(exc).__name__}: {exc}); the run folders "
                         f"written before it are whole ({summary.runs}), nothing else was written") from None
    except OSError as exc:
        raise StoreError(f"{store}: cannot write the unpacked run folders: {exc.strerror or exc} "
                         f"({getattr(exc, 'filename', '') or store}); {summary.runs} run folders were written "
                         f"whole before it, nothing half-written") from None
    return summary


def _check_store(store: Path, folders: Mapping[str, Any]) -> None:
    """Refuse a store that is not a folder, or whose run folders are links or files (nothing written yet)."""
    if store.is_symlink() and not store.is_dir() or store.exists() and not store.is_dir():
        raise StoreError(f"{store}: is a file, not a run store (a folder of <test>-<run id> run folders)")
    try:
        store.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"{store}: cannot make the run store folder: {exc.strerror or exc}") from None
    for name in folders:
        dest = store / name
        if dest.is_symlink() or dest.exists() and not dest.is_dir():
            raise StoreError(f"{dest}: is a {'link' if dest.is_symlink() else 'file'}, not a run folder; "
                             f"nothing was unpacked (move it away first)")


def _copy_member(archive: Path, tar: tarfile.TarFile, m: tarfile.TarInfo, path: Path) -> None:
    """Copy one member to ``path`` in chunks, with its packed time."""
    src = tar.extractfile(m)
    with open(path, "wb") as fh:
        if src is not None:
            shutil.copyfileobj(src, fh, 1 << 20)
    # the packed times: a campaign's active wall time is read from when spec.json and
    # result.json were written (Campaign.active_wall_s), on the machine that ran
    os.utime(path, (m.mtime, m.mtime))


def _place(archive: Path, name: str, staged: Path, dest: Path, files: Mapping[str, tarfile.TarInfo],
           limits: StoreLimits) -> str:
    """Move a staged run folder into the store: ``unpacked``, ``skipped`` (finished there) or ``in_use``."""
    res = staged / "result.json"
    if res.is_file():
        mtime = res.stat().st_mtime
        write_json_atomic(res, _relocated(archive, name, res.read_bytes(), dest))
        os.utime(res, (mtime, mtime))
    if not dest.exists():
        try:
            os.rename(staged, dest)   # whole or not at all; fails when the folder appeared meanwhile
            return "unpacked"
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
    if dest.is_symlink() or not dest.is_dir():
        raise StoreError(f"{dest}: is not a run folder (a link or a file appeared there while unpacking)")
    with try_run_lock(dest, wait_s=limits.unpack_wait_s) as held:
        if not held:
            return "in_use"
        if any((dest / n).is_file() for n in FINISHED):
            return "skipped"
        # an unfinished folder of the same run (interrupted, nobody working in it): the archive's
        # files go in one by one through renames, the record that makes it finished last
        order = sorted(files, key=lambda n: n in FINISHED)
        for fname in order:
            os.replace(staged / fname, dest / fname)
    return "unpacked"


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
