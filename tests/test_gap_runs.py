"""The diagnosis's run store on a real (tiny) LAMMPS bend."""
from __future__ import annotations

import math
from pathlib import Path

from barleydem import scenario
from barleydem.diagnosis.runs import RunPool

TINY = Path(__file__).resolve().parent / "data" / "scenarios" / "tiny-flexible.toml"


def test_a_store_written_through_a_relative_path_is_read_from_anywhere(tmp_path, monkeypatch):
    sc = scenario.load(str(TINY))
    monkeypatch.chdir(tmp_path)
    first = RunPool(Path("store"), jobs=1).run([(sc, "twin")], "twin")[0]
    assert not first["cached"] and math.isfinite(first["observables"]["peak_load_N"])
    # the same store from another working directory (and moved): the run is read back, not repeated
    (tmp_path / "store").rename(tmp_path / "moved")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    again = RunPool(tmp_path / "moved", jobs=1).run([(sc, "twin")], "twin")[0]
    assert again["cached"] and again["run_id"] == first["run_id"]
    assert again["observables"] == first["observables"]
    assert Path(again["run_dir"]).parent == tmp_path / "moved"
