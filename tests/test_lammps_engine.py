"""The LAMMPS engine: executable lookup, version, typed errors, timeout, lost atoms (real lmp)."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from barleydem.engines import EngineFailed, EngineNotFound, EngineTimeout, LostAtoms, get_engine
from barleydem.engines import base
from barleydem.engines import lammps as L
from barleydem.virtual.bend import check_atom_count

pytestmark = pytest.mark.engine

# atoms that vanish: a box with two atoms, one deleted between the START and END markers,
# with `lost ignore` (as the bend template) so LAMMPS itself says nothing
LOSING_INPUT = """units si
atom_style atomic
boundary f f f
region box block 0 1 0 1 0 1
create_box 1 box
create_atoms 1 single 0.5 0.5 0.5
create_atoms 1 single 0.2 0.2 0.2
mass 1 1.0
thermo_modify lost ignore
print "BARLEYDEM_START atoms=$(atoms)"
group one id 2
delete_atoms group one
print "BARLEYDEM_END ended_by=test atoms=$(atoms)"
"""


def test_executable_and_version():
    eng = get_engine("lammps")
    assert eng.executable().endswith("lmp")
    v = eng.version()
    assert v.startswith("22 Jul 2025"), v


def test_package_binary_is_the_fallback(monkeypatch):
    exe = L.package_executable()
    assert exe is not None and exe.endswith("/lammps/lmp")
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.delenv("BARLEYDEM_LAMMPS", raising=False)
    assert get_engine("lammps").executable() == exe


def test_explicit_missing_executable_fails_without_fallback(tmp_path, monkeypatch):
    monkeypatch.setenv("BARLEYDEM_LAMMPS", "/nonexistent/lmp")
    with pytest.raises(EngineNotFound, match="BARLEYDEM_LAMMPS"):
        get_engine("lammps").run(tmp_path, "in.x", timeout=5)


def test_error_line_raises_with_log_tail(tmp_path):
    (tmp_path / "in.bad").write_text("units si\nnot_a_command 1 2 3\n")
    with pytest.raises(EngineFailed) as exc:
        get_engine("lammps").run(tmp_path, "in.bad", timeout=60)
    assert "ERROR" in exc.value.message and "not_a_command" in exc.value.log_tail
    assert (tmp_path / "log.engine").exists()


def test_timeout_kills_the_engine(tmp_path):
    (tmp_path / "in.loop").write_text("label top\nvariable a equal 1\njump SELF top\n")
    t0 = time.monotonic()
    with pytest.raises(EngineTimeout):
        get_engine("lammps").run(tmp_path, "in.loop", timeout=2)
    assert time.monotonic() - t0 < 20


def test_vanished_atoms_are_caught_by_the_start_end_counts(tmp_path):
    # the engine knows nothing of the template's markers; the bend test checks them
    (tmp_path / "in.lose").write_text(LOSING_INPUT)
    er = get_engine("lammps").run(tmp_path, "in.lose", timeout=60)
    with pytest.raises(LostAtoms, match="2 atoms at the start, 1 at the end"):
        check_atom_count(Path(er.log_path), tmp_path)


def test_atom_count_check_on_logs(tmp_path):
    log = tmp_path / "log"
    log.write_text("BARLEYDEM_START atoms=10 bonds=3\nBARLEYDEM_END ended_by=drop atoms=10\n")
    check_atom_count(log)
    log.write_text("BARLEYDEM_START atoms=10\nBARLEYDEM_END ended_by=drop atoms=9\n")
    with pytest.raises(LostAtoms):
        check_atom_count(log)
    log.write_text("no markers here\n")
    check_atom_count(log)
    check_atom_count(tmp_path / "missing.log")


def test_engine_version_is_asked_once_per_executable(monkeypatch):
    calls = []
    monkeypatch.setattr(L.Lammps, "_probe_version", lambda self: calls.append(1) or "probe")
    monkeypatch.setattr(base, "_VERSIONS", {})
    assert get_engine("lammps").version() == "probe"
    assert get_engine("lammps").version() == "probe"      # a new Engine object, no new probe
    assert len(calls) == 1


def test_missing_bond_atoms_count_as_lost():
    err, lost = get_engine("lammps").scan_log("WARNING: Bond atoms missing at step 100 (src/ntopo.cpp:70)\n")
    assert err is None and lost.startswith("Bond atoms missing")


def test_engine_dies_with_a_killed_parent(tmp_path):
    """The pip ``lmp`` is a Python launcher that forks the real binary; the parent-death signal
    did not reach that grandchild, and a real campaign killed with -9 left LAMMPS running."""
    from conftest import assert_engine_dies_with_killed_parent

    assert_engine_dies_with_killed_parent("lammps", tmp_path)


def test_the_binary_is_run_not_the_pip_launcher_script():
    eng = get_engine("lammps")
    exe = eng.executable()
    with open(exe, "rb") as fh:
        assert fh.read(4) == b"\x7fELF", f"{exe} is a launcher script"
    if exe == L.package_executable():
        assert L.mpich_libdir() in eng.launch_env()["LD_LIBRARY_PATH"]


def test_bpm_and_granular_styles_are_compiled_in():
    """What `make install` checks, asked the way runs start the binary (with its library path)."""
    eng = get_engine("lammps")
    for style in ("bpm/rotational", "bpm/sphere", "granular"):
        assert eng.has_style(style), style
    assert not eng.has_style("bpm/rot")     # whole names only
