"""benchmarks/peers.py on a rigid twin target (``--physical``), on the fake heap: the target and the hit
band come from the twin's physical file, the emulator method's runs are the twin calibration's own
(read from its store with its seed salt, none run again), a black-box peer is verified on new seeds
whose own scatter gives the interval."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

import fake_heap

TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS.parent / "benchmarks"))
import peers  # noqa: E402
import rigid_twins  # noqa: E402

HEAP = TESTS / "data" / "scenarios" / "fake-heap.toml"


def _physical(path: Path) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for line in path.read_text().splitlines():
        if line.startswith("repose,"):
            parts = line.split(",")
            out.setdefault(parts[2], {})[parts[6]] = float(parts[4])
    return out


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    fake_heap.install()
    tmp = tmp_path_factory.mktemp("peers-twin")
    counter = tmp / "invocations.txt"
    mp = pytest.MonkeyPatch()
    mp.setenv("FAKE_DEM_COUNTER", str(counter))
    try:
        out = tmp / "twins"
        assert rigid_twins.main(["--scenario", str(HEAP), "--out", str(out), "--twins", "1", "--repeats", "4",
                                 "--jobs", "2", "--responses", "angle_image_deg", "spread_radius_mm"]) == 0
        n_twin = len(counter.read_text().split())
        rec = json.loads((out / "twin-1" / "cal" / "calibration.json").read_text())
        bench = tmp / "peers"
        args = ["--scenario", str(HEAP), "--physical", str(out / "twin-1" / "physical.csv"),
                "--store", str(out / "twin-1" / "cal" / "runs"), "--seed-salt", "twin1",
                "--methods", "emulator,random", "--budget", str(rec["runs_total"] + 5), "--repeats", "1",
                "--verify-runs", "3", "--jobs", "2", "--out", str(bench)]
        assert peers.main(args) == 0
        new = counter.read_text().split()[n_twin:]
        doc = json.loads((bench / "peers.json").read_text())
    finally:
        mp.undo()
    return {"out": out, "rec": rec, "new": new, "doc": doc, "n_twin": n_twin}


def test_the_target_and_the_hit_band_are_the_twins_physical_heaps(twin):
    phys = _physical(twin["out"] / "twin-1" / "physical.csv")["angle_image_deg"]
    doc = twin["doc"]
    assert doc["target"] == {"response": "angle_image_deg", "value": phys["mean"]}
    assert doc["tolerance"] == pytest.approx(phys["sd"] / phys["mean"], rel=1e-12)
    assert doc["roughness"]["from"].startswith("the verification values' own seed scatter")


def test_the_emulator_row_reads_the_twin_calibrations_runs_and_answers_with_its_region(twin):
    doc, rec = twin["doc"], twin["rec"]
    (emu,) = [r for r in doc["repeats"] if r["method"] == "emulator"]
    assert emu["runs"] == rec["runs_total"]
    assert emu["uncertainty"].startswith("region")
    assert emu["answer"] is not None and all(
        math.isclose(emu["answer"][k], v, rel_tol=1e-12) for k, v in rec["chosen"].items())
    main = rec["verification"]["chosen"]
    assert emu["verified"]["values"] == main["values"]
    # every engine run the benchmark started was the random search's (its runs and its verification)
    (rnd,) = [r for r in doc["repeats"] if r["method"] == "random"]
    assert 0 < len(twin["new"]) <= rnd["runs"] + 3


def test_a_black_box_answer_is_verified_on_new_packings_with_its_own_scatter(twin):
    doc = twin["doc"]
    (rnd,) = [r for r in doc["repeats"] if r["method"] == "random"]
    v = rnd["verified"]
    assert v["n"] == 3 and len(set(v["values"])) == 3          # new seeds are new packings: a noisy response
    lo, hi = rnd["verified_interval_percent"]
    assert lo < v["rel_error_percent"] < hi
    row = [r for r in doc["rows"] if r["method"] == "random"][0]
    assert row["verified_interval_half_width_percent"] > 0


def test_a_physical_file_without_the_response_is_refused(tmp_path, capsys):
    bad = tmp_path / "physical.csv"
    bad.write_text("test,lift_speed_m_s,observable,replicate,value,unit,kind\n"
                   "repose,,height_mm,,40.0,,mean\nrepose,,height_mm,,2.0,,sd\nrepose,,height_mm,,5,,n\n")
    fake_heap.install()
    assert peers.main(["--scenario", str(HEAP), "--physical", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "angle_image_deg" in err
    assert not (tmp_path / "o").exists()
