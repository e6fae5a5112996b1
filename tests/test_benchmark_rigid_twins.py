"""benchmarks/rigid_twins.py on the fake heap: the truth is drawn once into twin.json, the calibration
sees only the physical file made from the truth's heaps, the score reads the truth, a rerun runs nothing."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import fake_heap

TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS.parent / "benchmarks"))
import rigid_twins  # noqa: E402

HEAP = TESTS / "data" / "scenarios" / "fake-heap.toml"


def test_one_twin_is_drawn_calibrated_scored_and_resumed(tmp_path, monkeypatch, capsys):
    fake_heap.install()
    counter = tmp_path / "invocations.txt"
    monkeypatch.setenv("FAKE_DEM_COUNTER", str(counter))
    out = tmp_path / "twins"
    args = ["--scenario", str(HEAP), "--out", str(out), "--twins", "1", "--repeats", "4", "--jobs", "2",
            "--responses", "angle_image_deg", "spread_radius_mm"]
    assert rigid_twins.main(args) == 0
    twin = json.loads((out / "twin-1" / "twin.json").read_text())
    assert twin["factors"] == ["x2", "x3", "x5"] and all(abs(c) <= 0.6 for c in twin["coded"])
    phys = (out / "twin-1" / "physical.csv").read_text()
    assert "angle_image_deg" in phys and "spread_radius_mm" in phys
    # the calibration saw the physical file, not the truth
    cal = (out / "twin-1" / "cal" / "calibration.json").read_text()
    assert all(repr(v) not in cal for v in twin["coded"] if v not in (0.0,))
    scores = json.loads((out / "scores.json").read_text())["twin-1"]
    assert scores["truth"] == twin["natural"] and isinstance(scores["covered"], bool)
    assert scores["implausibility_at_truth"] >= 0 and scores["runs"] > 20
    first = counter.read_text().split()
    assert len(first) == len(set(first))
    assert rigid_twins.main(args) == 0          # resume: every run is read from the store
    assert counter.read_text().split() == first
    assert "of 1 twins" in capsys.readouterr().out
