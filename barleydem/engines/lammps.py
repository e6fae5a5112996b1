"""LAMMPS (PyPI ``lammps`` + ``mpich``, with the BPM and GRANULAR packages) as a subprocess engine.

The executable is ``$BARLEYDEM_LAMMPS``, else ``lmp`` on PATH, else the ``lmp`` that the
PyPI ``lammps`` wheel ships inside its package folder.  Runs are serial (one core each);
parallelism comes from running independent runs side by side.

Besides the protocol's checks (exit status, ``ERROR`` lines, "Lost atoms"), "Bond atoms
missing" / "Bond atom missing" (when not ignored) also raise :class:`LostAtoms`.  What a
template prints (the bend template's atom counts before and after the run) is checked by
the virtual test that owns the template (:func:`barleydem.virtual.bend.check_atom_count`).

The ``lmp`` that ``pip install lammps`` puts on PATH is a Python script that starts the real
binary as a *child* process.  The parent-death signal that makes an engine die with a
killed barleydem (``setpriv --pdeathsig``) does not reach that grandchild, so a kill -9 of
barleydem left LAMMPS running (found on a real campaign).  When the default ``lmp`` is such
a script, the package's ELF binary is run directly, with the library path to mpich's
``libmpi`` that the script would have set.
"""
from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from .base import Engine

_VERSION = re.compile(r"Large-scale Atomic/Molecular Massively Parallel Simulator - ([^\n]+)")
_BOND_MISSING = re.compile(r"Bond atoms? missing[^\n]*", re.IGNORECASE)


def _is_elf(path: str) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(4) == b"\x7fELF"
    except OSError:
        return False


def mpich_libdir() -> str | None:
    """The folder holding the PyPI ``mpich`` wheel's ``libmpi.so*``, if installed."""
    try:
        from importlib import metadata
        files = metadata.files("mpich") or []
    except Exception:       # not installed, or broken metadata
        return None
    for f in files:
        if "libmpi.so" in f.name:
            return str(Path(f.locate()).parent.resolve())
    return None


def package_executable() -> str | None:
    """The ``lmp`` inside the installed ``lammps`` Python package, if there is one."""
    try:
        import importlib.util
        spec = importlib.util.find_spec("lammps")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for loc in spec.submodule_search_locations:
        cand = Path(loc) / "lmp"
        if cand.is_file():
            return str(cand)
    return None


class Lammps(Engine):
    """The ``lmp`` executable; ``BARLEYDEM_LAMMPS`` overrides its path."""

    name = "lammps"
    env_var = "BARLEYDEM_LAMMPS"
    default_executable = "lmp"

    def _find_fallback(self) -> str | None:
        # Only when the default name was asked for: an explicit path that does not exist
        # must fail instead of silently running another binary.
        if self._requested != self.default_executable:
            return None
        return package_executable()

    def executable(self) -> str:
        """The LAMMPS binary itself, never a launcher script that would fork it (see the module doc)."""
        exe = super().executable()
        if self._requested == self.default_executable and not _is_elf(exe):
            pkg = package_executable()
            if pkg is not None and _is_elf(pkg):
                return pkg
        return exe

    def launch_env(self) -> dict[str, str]:
        exe = self.executable()
        pkg = package_executable()
        libdir = mpich_libdir()
        if pkg is None or exe != pkg or libdir is None:
            return {}
        old = os.environ.get("LD_LIBRARY_PATH", "")
        return {"LD_LIBRARY_PATH": f"{old}:{libdir}" if old else libdir}

    def argv(self, input_name: str, log_name: str) -> list[str]:
        # -nocite: no log.cite file; -screen none would hide errors printed before the log opens
        return ["lmp", "-in", input_name, "-log", log_name, "-echo", "log", "-nocite"]

    def help_text(self) -> str:
        """``lmp -h``: version, packages and styles compiled in (run with :meth:`launch_env`)."""
        return self._run_probe([self.executable(), "-h"])

    def has_style(self, style: str) -> bool:
        """Whether ``lmp -h`` lists ``style`` (e.g. ``bpm/rotational``) among its styles."""
        return re.search(rf"(?<![\w/]){re.escape(style)}(?![\w/])", self.help_text()) is not None

    def _probe_version(self) -> str:
        text = self.help_text()
        m = _VERSION.search(text)
        return m.group(1).strip() if m else "unknown"

    def scan_log(self, text: str) -> tuple[str | None, str | None]:
        err, lost = super().scan_log(text)
        if lost is None:
            m = _BOND_MISSING.search(text)
            lost = m.group(0) if m else None
        return err, lost


def which_lmp() -> str | None:
    """``lmp`` on PATH or in the ``lammps`` package (for diagnostics and install checks)."""
    return shutil.which("lmp") or package_executable()
