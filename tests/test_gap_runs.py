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


def test_a_cached_bend_run_without_its_load_curve_is_run_again_not_a_crash(tmp_path):
    """A store unpacked from an old records-only pack holds result.json but no load curve, from
    which the observables come: the pool runs it again (deterministic) instead of failing."""
    sc = scenario.load(str(TINY))
    pool = RunPool(tmp_path / "store", jobs=1)
    first = pool.run([(sc, "twin")], "twin")[0]
    (Path(first["run_dir"]) / "load_curve.csv").unlink()
    again = RunPool(tmp_path / "store", jobs=1).run([(sc, "twin")], "twin")[0]
    assert not again["cached"] and again["run_id"] == first["run_id"]
    assert again["observables"] == first["observables"]
    assert (Path(again["run_dir"]) / "load_curve.csv").is_file()
