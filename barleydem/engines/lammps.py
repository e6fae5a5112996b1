"""LAMMPS (PyPI ``lammps`` + ``mpich``, with the BPM and GRANULAR packages) as a subprocess engine.

The executable is ``$BARLEYDEM_LAMMPS``, else ``lmp`` on PATH, else the ``lmp`` that the
PyPI ``lammps`` wheel ships inside its package folder.  Runs are serial (one core each);
parallelism comes from running independent runs side by side.

Besides the protocol's checks (exit status, ``ERROR`` lines, "Lost atoms"), two LAMMPS
specific ones:

* BPM inputs use ``thermo_modify lost/bond ignore`` (a broken bond keeps a type-0 entry
  whose partner may be far away), which hides lost bonds and, with ``lost ignore``, lost
  atoms.  A template therefore prints ``BARLEYDEM_START atoms=N`` before and
  ``BARLEYDEM_END ... atoms=N`` after the run; a different count raises :class:`LostAtoms`.
* "Bond atoms missing" / "Bond atom missing" (when not ignored) also raise :class:`LostAtoms`.
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Callable

from .base import Engine, EngineRun, LostAtoms, tail

_VERSION = re.compile(r"Large-scale Atomic/Molecular Massively Parallel Simulator - ([^\n]+)")
_ATOMS_START = re.compile(r"^BARLEYDEM_START\b.*?\batoms=(\d+)", re.MULTILINE)
_ATOMS_END = re.compile(r"^BARLEYDEM_END\b.*?\batoms=(\d+)", re.MULTILINE)
_BOND_MISSING = re.compile(r"Bond atoms? missing[^\n]*", re.IGNORECASE)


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

    def argv(self, input_name: str, log_name: str) -> list[str]:
        # -nocite: no log.cite file; -screen none would hide errors printed before the log opens
        return ["lmp", "-in", input_name, "-log", log_name, "-echo", "log", "-nocite"]

    def _probe_version(self) -> str:
        text = self._run_probe([self.executable(), "-h"])
        m = _VERSION.search(text)
        return m.group(1).strip() if m else "unknown"

    def scan_log(self, text: str) -> tuple[str | None, str | None]:
        err, lost = super().scan_log(text)
        if lost is None:
            m = _BOND_MISSING.search(text)
            lost = m.group(0) if m else None
        return err, lost

    def run(self, run_dir: Path | str, input_name: str, timeout: float, log_name: str = "log.engine",
            progress: Callable[[Path], None] | None = None, poll_s: float = 5.0) -> EngineRun:
        """Run as :meth:`Engine.run`, then compare the atom counts printed before and after."""
        er = super().run(run_dir, input_name, timeout, log_name, progress, poll_s)
        check_atom_count(Path(er.log_path), Path(run_dir))
        return er


def check_atom_count(log_path: Path, run_dir: Path | None = None) -> None:
    """Raise :class:`LostAtoms` if the log's ``BARLEYDEM_END atoms=`` differs from ``BARLEYDEM_START``.

    Logs without the markers (inputs that do not print them) pass.
    """
    try:
        text = log_path.read_text(errors="replace")
    except OSError:
        return
    start = _ATOMS_START.findall(text)
    end = _ATOMS_END.findall(text)
    if start and end and int(start[0]) != int(end[-1]):
        raise LostAtoms(f"lammps lost particles: {start[0]} atoms at the start, {end[-1]} at the end",
                        run_dir, tail(log_path))


def which_lmp() -> str | None:
    """``lmp`` on PATH or in the ``lammps`` package (for diagnostics and install checks)."""
    return shutil.which("lmp") or package_executable()
