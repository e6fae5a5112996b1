"""The engine protocol: what every DEM engine offers, and its typed errors.

The errors (:class:`EngineError` and its kinds) are declared with every other failure kind in
:mod:`barleydem.failures` and re-exported here.

An engine owns only *where and how* to run (``version()``, ``run()``); the virtual
test owns *what* to run (rendering inputs, reading results).  An engine run is an
argv list (never a shell) started in the run folder, with stdout and stderr kept in
files, a wall-time limit, and the engine log scanned for ``ERROR`` and lost atoms.
"""
from __future__ import annotations

import logging
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..failures import EngineError, EngineFailed, EngineNotFound, EngineTimeout, LostAtoms  # noqa: F401 - re-exported

log = logging.getLogger(__name__)

TAIL_LINES = 40


@dataclass(frozen=True)
class EngineRun:
    """What one finished engine run left behind."""

    engine: str
    version: str
    argv: tuple[str, ...]
    returncode: int
    wall_s: float
    cpu_s: float            # user + system CPU time of the engine process
    log_path: str
    stdout_path: str
    stderr_path: str


def tail(path: Path, n: int = TAIL_LINES) -> str:
    """The last ``n`` lines of a text file ('' if it does not exist)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 200 * n))
            data = fh.read().decode("utf-8", "replace")
    except OSError:
        return ""
    return "\n".join(data.splitlines()[-n:])


#: (engine class, executable path) -> version string, for the life of the process
_VERSIONS: dict[tuple[str, str], str] = {}
_VERSIONS_LOCK = threading.Lock()

_ERROR = re.compile(r"^(ERROR(?: on proc \d+)?:.*)$", re.MULTILINE)
_LOST = re.compile(r"(Lost atoms|Lost bonds|lost atoms)[^\n]*", re.IGNORECASE)


class Engine(ABC):
    """A DEM engine run as a subprocess."""

    name = "engine"
    env_var = ""            # environment variable overriding the executable
    default_executable = ""

    def __init__(self, executable: str = "") -> None:
        self._requested = executable or os.environ.get(self.env_var, "") or self.default_executable
        self._version: str | None = None

    def executable(self) -> str:
        """Absolute path of the engine executable; raises :class:`EngineNotFound`."""
        exe = shutil.which(self._requested) if self._requested else None
        if exe is None:
            exe = self._find_fallback()
        if exe is None:
            raise EngineNotFound(f"{self.name} executable {self._requested!r} not found; "
                                 f"install it with `make install` or set {self.env_var}")
        return exe

    def _find_fallback(self) -> str | None:
        return None

    def launch_env(self) -> dict[str, str]:
        """Extra environment variables the executable needs (none by default)."""
        return {}

    @abstractmethod
    def argv(self, input_name: str, log_name: str) -> list[str]:
        """The command line running ``input_name`` in the current folder."""

    @abstractmethod
    def _probe_version(self) -> str:
        """Ask the executable for its version string."""

    def version(self) -> str:
        """The engine's version string, asked once per executable per process.

        Every run's id includes the version, so without the cache each run (cached ones
        included) would start the executable once more just to ask.
        """
        if self._version is None:
            key = (type(self).__qualname__, self.executable())
            with _VERSIONS_LOCK:
                if key not in _VERSIONS:
                    _VERSIONS[key] = self._probe_version()
                self._version = _VERSIONS[key]
        return self._version

    def _run_probe(self, argv: list[str], stdin: str = "") -> str:
        try:
            out = subprocess.run(argv, input=stdin, capture_output=True, text=True, timeout=60,
                                 cwd=os.environ.get("TMPDIR", "/tmp"), env=dict(os.environ, **self.launch_env()))
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise EngineNotFound(f"cannot run {argv[0]}: {exc}") from None
        return out.stdout + out.stderr

    def scan_log(self, text: str) -> tuple[str | None, str | None]:
        """(first ERROR line, first lost-atoms line) found in a log text."""
        err = _ERROR.search(text)
        lost = _LOST.search(text)
        return (err.group(1) if err else None, lost.group(0) if lost else None)

    def run(self, run_dir: Path | str, input_name: str, timeout: float, log_name: str = "log.engine",
            progress: Callable[[Path], None] | None = None, poll_s: float = 5.0) -> EngineRun:
        """Run ``input_name`` inside ``run_dir`` and check the log.

        ``progress(log_path)`` is called every ``poll_s`` seconds while the engine runs.

        Raises
        ------
        EngineNotFound, EngineTimeout, EngineFailed, LostAtoms
        """
        run_dir = Path(run_dir)
        exe_argv = self.argv(input_name, log_name)
        exe_argv[0] = self.executable()
        exe_argv = _die_with_parent() + exe_argv
        version = self.version()
        out_path, err_path, log_path = run_dir / "stdout.txt", run_dir / "stderr.txt", run_dir / log_name
        env = dict(os.environ, OMP_NUM_THREADS="1", **self.launch_env())
        t0 = time.monotonic()
        log.info("%s: %s in %s", self.name, " ".join(exe_argv), run_dir)
        with open(out_path, "wb") as out, open(err_path, "wb") as err:
            # start_new_session: the engine gets its own process group, killed as a whole
            proc = subprocess.Popen(exe_argv, cwd=run_dir, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                    env=env, start_new_session=True)
            try:
                rc, cpu = _wait(proc, t0, timeout, progress, log_path, poll_s)
            except subprocess.TimeoutExpired:
                _kill(proc)
                raise EngineTimeout(f"{self.name} exceeded its time limit of {timeout:g} s", run_dir,
                                    tail(log_path) or tail(out_path)) from None
            except BaseException:
                _kill(proc)
                raise
        wall = time.monotonic() - t0
        text = ""
        for p in (log_path, out_path, err_path):
            try:
                text += p.read_text(errors="replace") + "\n"
            except OSError:
                pass
        err_line, lost_line = self.scan_log(text)
        log_tail = tail(log_path) or tail(out_path)
        if lost_line:
            raise LostAtoms(f"{self.name} lost particles: {lost_line.strip()}", run_dir, log_tail)
        if err_line or rc != 0:
            msg = err_line or f"{self.name} exited with status {rc}"
            raise EngineFailed(msg.strip(), run_dir, log_tail + ("\n" + tail(err_path, 10) if rc else ""))
        return EngineRun(self.name, version, tuple(exe_argv), rc, wall, cpu, str(log_path), str(out_path),
                         str(err_path))


def _die_with_parent() -> list[str]:
    """A launcher prefix that kills the engine when its parent dies (even by kill -9).

    The engine runs in its own session (so a timeout can kill its whole group); without
    this, killing barleydem would leave the engine running as an orphan that may still
    write into the run folder.  ``setpriv --pdeathsig`` (util-linux) sets the parent-death
    signal and then execs the engine; where it is missing, nothing is prefixed.
    """
    exe = shutil.which("setpriv")
    return [exe, "--pdeathsig", "KILL", "--"] if exe else []


def _wait(proc: subprocess.Popen, t0: float, timeout: float, progress, log_path: Path, poll_s: float
          ) -> tuple[int, float]:
    """Wait for the engine; return (exit status, CPU seconds it used).

    ``os.wait4`` reaps the child with its own resource usage, so the CPU time is the
    engine's alone even when several runs go on side by side.
    """
    last = time.monotonic()
    while True:
        pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, ru.ru_utime + ru.ru_stime
        now = time.monotonic()
        if now - t0 > timeout:
            raise subprocess.TimeoutExpired(proc.args, timeout)
        if progress is not None and now - last >= poll_s:
            progress(log_path)
            last = now
        time.sleep(0.05 if now - t0 < 2 else 0.25)


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()
