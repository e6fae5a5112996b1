"""The LIGGGHTS engine: real binary, typed errors, timeout, log scan."""
from __future__ import annotations

import time

import pytest

from barleydem.engines import EngineFailed, EngineNotFound, EngineTimeout, get_engine

pytestmark = pytest.mark.engine


def test_version_is_recorded():
    assert get_engine("liggghts").version().startswith("LIGGGHTS-PUBLIC 3.")


def test_error_line_raises_with_log_tail(tmp_path):
    (tmp_path / "in.bad").write_text("units si\nnot_a_command 1 2 3\n")
    with pytest.raises(EngineFailed) as exc:
        get_engine("liggghts").run(tmp_path, "in.bad", timeout=60)
    assert "ERROR" in exc.value.message and "not_a_command" in exc.value.log_tail
    assert exc.value.run_dir == str(tmp_path)
    assert (tmp_path / "stdout.txt").exists() and (tmp_path / "log.engine").exists()


def test_timeout_kills_the_engine(tmp_path):
    # an endless loop in the engine's own input language
    (tmp_path / "in.loop").write_text("label top\nvariable a equal 1\njump SELF top\n")
    t0 = time.monotonic()
    with pytest.raises(EngineTimeout):
        get_engine("liggghts").run(tmp_path, "in.loop", timeout=2)
    assert time.monotonic() - t0 < 20


def test_missing_executable_is_a_typed_error(tmp_path):
    eng = get_engine("liggghts", executable="/nonexistent/liggghts")
    with pytest.raises(EngineNotFound, match="make install"):
        eng.run(tmp_path, "in.x", timeout=5)


def test_shell_metacharacters_in_file_names_are_not_interpreted(tmp_path):
    # argv list, no shell: the odd name is just a (missing) file for LIGGGHTS
    with pytest.raises(EngineFailed):
        get_engine("liggghts").run(tmp_path, "x; touch pwned", timeout=30)
    assert not (tmp_path / "pwned").exists()


def test_lost_atoms_are_a_typed_error(tmp_path):
    """A sphere shot out of a fixed box: LIGGGHTS drops it silently unless told; we make it an error."""
    from barleydem.engines import LostAtoms

    from conftest import DATA
    (tmp_path / "in.lost").write_text((DATA / "in.lost_atom.liggghts").read_text())
    with pytest.raises(LostAtoms, match="Lost atoms"):
        get_engine("liggghts").run(tmp_path, "in.lost", timeout=60)


def test_replacing_a_friction_fix_takes_effect(tmp_path):
    """The repose template fills with reduced friction and then replaces the property fix.

    A sphere sliding on the plate must then travel exactly as far as with the final
    friction throughout, and not as far as without friction.
    """
    import subprocess

    from conftest import DATA
    src = (DATA / "in.friction_switch.liggghts").read_text()

    def travel(f1, f2):
        (tmp_path / "in.f").write_text(src)
        out = subprocess.run(["liggghts", "-in", "in.f", "-var", "f1", str(f1), "-var", "f2", str(f2),
                              "-log", "none", "-echo", "none"], cwd=tmp_path, capture_output=True, text=True,
                             timeout=120, check=True).stdout
        return float(out.split("XFINAL")[1].split()[0])

    switched, real, frictionless = travel(0.0, 0.5), travel(0.5, 0.5), travel(0.0, 0.0)
    assert switched == pytest.approx(real, rel=1e-9)
    assert frictionless > 1.05 * real


def test_engine_dies_with_a_killed_parent(tmp_path):
    """kill -9 of the barleydem process must not leave the engine running as an orphan."""
    from conftest import assert_engine_dies_with_killed_parent

    assert_engine_dies_with_killed_parent("liggghts", tmp_path)


_LONG_RUN = """\
atom_style sphere
newton off
communicate single vel yes
neighbor 0.01 bin
neigh_modify delay 0
region box block 0 1 0 1 0 1 units box
create_box 1 box
create_atoms 1 single 0.5 0.5 0.5 units box
set atom 1 diameter 0.1 density 1000
pair_style gran model hertz tangential history
pair_coeff * *
fix m all property/global youngsModulus peratomtype 1e7
fix p all property/global poissonsRatio peratomtype 0.3
fix c all property/global coefficientRestitution peratomtypepair 1 0.5
fix f all property/global coefficientFriction peratomtypepair 1 0.5
fix i all nve/sphere
timestep 1e-5
run 1000000000
"""


def test_a_run_stopped_by_sigterm_is_an_engine_failure(tmp_path):
    """LIGGGHTS traps SIGTERM, writes restart_forced_*.data and exits with status 0.

    Found on two paper-rigid runs stopped with ``kill``: they were recorded as result
    errors ("did not reach its end") instead of engine failures.
    """
    import os
    import signal
    import subprocess
    import threading

    (tmp_path / "in.sigterm_long").write_text(_LONG_RUN)

    def stop_it():
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            pids = subprocess.run(["pgrep", "-f", "liggghts -in in.sigterm_long"], capture_output=True,
                                  text=True).stdout.split()
            if pids:
                time.sleep(3)           # into the run command (the log is block-buffered)
                for p in pids:
                    os.kill(int(p), signal.SIGTERM)
                return
            time.sleep(0.2)

    killer = threading.Thread(target=stop_it)
    killer.start()
    with pytest.raises(EngineFailed, match="stopped by a signal") as exc:
        get_engine("liggghts").run(tmp_path, "in.sigterm_long", timeout=120)
    killer.join()
    assert "SIGINT/SIGTERM caught" in exc.value.message
    assert list(tmp_path.glob("restart_forced_*.data")), "LIGGGHTS no longer writes a forced restart"
