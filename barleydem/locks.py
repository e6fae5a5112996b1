"""Locks on disk: one process per campaign folder, one engine run per run folder.

A campaign folder is owned by one process through ``<campaign>/.lock`` (created with
``O_EXCL``; it holds the owner's pid, host and start time).  A second process is refused
with :class:`LockHeld`; a lock whose process is gone (same host, pid not alive, e.g. after
kill -9) is stale and taken over.  A lock of another host cannot be checked from here:
it is refused, and the message says which file to delete once that process is known gone.

A run folder is locked with ``flock`` while its run is checked, run and recorded, so two
executors handed the same run (a Dask task of a killed client still running while the
resumed campaign submits it again) run it once: the second waits, then finds the result.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import time
import uuid
from pathlib import Path
from typing import Any, Iterator

__all__ = ["LockHeld", "CampaignLock", "run_lock", "try_run_lock"]

#: a lock file that cannot be parsed is taken as being written for this long, then as stale
_UNREADABLE_GRACE_S = 5.0


class LockHeld(RuntimeError):
    """Another live process holds the lock.

    Attributes
    ----------
    holder : dict
        The lock file's content (pid, host, started).
    """

    def __init__(self, message: str, holder: dict[str, Any]) -> None:
        super().__init__(message)
        self.holder = holder


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:       # exists, owned by someone else
        return True
    return True


class CampaignLock:
    """The exclusive lock of one campaign folder (``acquire`` / ``release``).

    Parameters
    ----------
    path : path
        The lock file (``<campaign>/.lock``).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.token = uuid.uuid4().hex
        self.held = False

    def _read(self) -> dict[str, Any] | None:
        try:
            data = json.loads(self.path.read_text())
            return data if isinstance(data, dict) else None
        except FileNotFoundError:
            return {}
        except (OSError, ValueError):
            return None

    def _is_stale(self, holder: dict[str, Any] | None) -> bool:
        if holder is None:  # half-written by a starting process, or garbage left behind
            try:
                return time.time() - self.path.stat().st_mtime > _UNREADABLE_GRACE_S
            except FileNotFoundError:
                return True
        if holder.get("host") != socket.gethostname():
            return False
        pid = holder.get("pid")
        return not isinstance(pid, int) or pid == os.getpid() or not _alive(pid)

    def acquire(self) -> None:
        """Take the lock, taking over a stale one.

        Raises
        ------
        LockHeld
            A live process (or one on another host) holds it.
        OSError
            The lock file cannot be made (a folder in its place, a read-only folder).
        """
        me = {"pid": os.getpid(), "host": socket.gethostname(), "token": self.token,
              "started": time.strftime("%Y-%m-%d %H:%M:%S")}
        if self.path.is_dir():
            raise IsADirectoryError(errno.EISDIR, "a folder where the campaign's lock file belongs (barleydem "
                                    "never makes one); remove it", str(self.path))
        for _ in range(50):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self._read()
                if holder == {}:
                    continue                      # released meanwhile
                if not self._is_stale(holder):
                    if holder is None:
                        time.sleep(0.1)
                        continue
                    raise LockHeld(self._held_message(holder), holder)
                self._remove_stale(holder)
                continue
            with os.fdopen(fd, "w") as fh:
                json.dump(me, fh)
                fh.flush()
                os.fsync(fh.fileno())
            self.held = True
            return
        raise LockHeld(f"{self.path}: could not take the lock (it keeps changing hands)", {})

    def _remove_stale(self, holder: dict[str, Any] | None) -> None:
        """Move the stale lock away; put it back if it was a fresh lock of a faster taker."""
        stale = self.path.with_name(f"{self.path.name}.stale-{self.token}")
        try:
            os.rename(self.path, stale)
        except FileNotFoundError:
            return
        try:
            moved = json.loads(stale.read_text())
        except (OSError, ValueError):
            moved = None
        if holder is not None and isinstance(moved, dict) and moved.get("token") != holder.get("token"):
            with contextlib.suppress(FileExistsError):
                os.link(stale, self.path)         # never over a lock taken meanwhile
        stale.unlink(missing_ok=True)

    def _held_message(self, holder: dict[str, Any]) -> str:
        root = self.path.parent
        msg = (f"{root} is in use by process {holder.get('pid')} on {holder.get('host')} "
               f"(since {holder.get('started')}): one campaign folder takes one process at a time. "
               f"Wait for it to end, or use another --campaign folder.")
        if holder.get("host") != socket.gethostname():
            msg += f" That host cannot be checked from here: if that process is gone, delete {self.path}."
        return msg

    def release(self) -> None:
        """Remove the lock file if it is still this lock's (idempotent)."""
        if not self.held:
            return
        self.held = False
        holder = self._read()
        if holder and holder.get("token") == self.token:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()


@contextlib.contextmanager
def run_lock(run_dir: Path | str) -> Iterator[None]:
    """Hold the exclusive ``flock`` of a run folder (waits while another holder runs it).

    Where the file system does not support locks, the run goes on unlocked (the campaign
    lock still keeps a second campaign process out).
    """
    fd = os.open(Path(run_dir) / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError as exc:
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
                raise
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def try_run_lock(run_dir: Path | str, wait_s: float = 0.0) -> Iterator[bool]:
    """Take a run folder's ``flock`` if it is free within ``wait_s``: yields True when held, False
    when another still holds it.

    For what must not wait on a run in progress (``store unpack`` leaves such a folder alone, and
    waits ``wait_s`` only for another unpack, which holds it for milliseconds).  Where the file
    system does not support locks it yields True (as :func:`run_lock` runs unlocked).
    """
    fd = os.open(Path(run_dir) / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if time.monotonic() < deadline:
                    time.sleep(0.02)
                    continue
                held = False
            except OSError as exc:
                if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
                    raise
                held = True
            else:
                held = True
            break
        yield held
    finally:
        os.close(fd)
