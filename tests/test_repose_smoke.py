"""A real LIGGGHTS repose run end to end (tiny-rigid, about 20 s), and its run folder."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem.cli import main
from barleydem.runner import execute
from barleydem.virtual import get_test
from barleydem.virtual.base import ResultError

pytestmark = pytest.mark.engine


def test_tiny_run_produces_a_heap_and_a_complete_run_folder(tiny_repose_run):
    sc, root, res = tiny_repose_run
    run_dir = Path(res["run_dir"])
    assert res["stems_inserted"] == sc.params.n_stems == 12
    assert res["stems_inserted_per_class"] == [4, 4, 4]
    assert res["bodies_in_final_state"] == 12 and res["spheres"] == 4 * (24 + 36 + 49)
    assert res["ended_by"] in ("static", "max_time")
    assert res["engine_version"].startswith("LIGGGHTS-PUBLIC")
    assert 0.0 <= res["angle_deg"] < 60.0 and 0.0 < res["angle_image_deg"] < 90.0
    for f in ("spec.json", "result.json", "in.repose", "log.engine", "final.liggghts", "packed.liggghts",
              "heap_side.png", "tube.stl", "traj.liggghts"):
        assert (run_dir / f).is_file(), f
    assert not (run_dir / "FAILED.json").exists()
    # the lift ended once the tube had cleared the heap, before the run-out
    assert res["tube_cleared"] and res["lift_end_s"] < res["sim_time_s"]
    assert isinstance(res["collapsed"], bool) and 0 < res["height_ratio"] < 1.2
    # the run started from its own packing (per_run), linked from the packing's folder
    pre = res["requires"]["repose-packing"]
    assert (root / f"repose-packing-{pre['run_id']}" / "packed.restart").is_file()
    assert (run_dir / "packed.restart").resolve() == (root / f"repose-packing-{pre['run_id']}" / "packed.restart")
    # the run-out loops until static (for the dwell) or until its time limit
    from barleydem.engines.dumps import read_markers
    n_runout = sum(1 for e, _ in read_markers(run_dir / "log.engine")["progress"] if e == "RUNOUT")
    derived = get_test("repose").derived(sc.params)
    chunks, dwell = derived["runout_chunks"], derived["dwell_chunks"]
    assert chunks == math.ceil(sc.params.runout_max_s / sc.params.check_every_s)
    assert n_runout == chunks if res["ended_by"] == "max_time" else dwell <= n_runout < chunks
    assert json.loads((run_dir / "result.json").read_text())["run_id"] == res["run_id"] == run_dir.name.split("-")[1]


def test_rerun_is_served_from_the_finished_folder(tiny_repose_run):
    sc, root, res = tiny_repose_run
    again = execute(sc, seed=3, root=root)
    assert again["cached"] and again["angle_deg"] == res["angle_deg"]


def test_echo_mismatch_is_detected(tiny_repose_run, tmp_path):
    sc, root, res = tiny_repose_run
    run_dir = Path(res["run_dir"])
    test = get_test("repose")
    assert test.read(run_dir, sc.params, 3)["stems_inserted"] == 12  # consistent as written
    log = (run_dir / "log.engine").read_text()
    bad = tmp_path / "copy"
    bad.mkdir()
    for f in run_dir.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    (bad / "log.engine").write_text(log.replace("BARLEYDEM_PARAM friction_ss 0.63", "BARLEYDEM_PARAM friction_ss 0.5"))
    with pytest.raises(ResultError, match="friction_ss: log says 0.5, spec says 0.63"):
        test.read(bad, sc.params, 3)


def test_cli_json(tmp_path):
    from conftest import DATA
    res = CliRunner().invoke(main, ["run", "repose", "--scenario", str(DATA / "scenarios" / "tiny-rigid.toml"),
                                    "--seed", "4", "--set", "n_stems=6", "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    for key in ("angle_deg", "angle_image_deg", "angle_spread_deg", "stems_inserted", "ended_by", "wall_s", "run_dir"):
        assert key in out, key
    assert out["stems_inserted"] == 6 and Path(out["run_dir"]).parent == tmp_path
