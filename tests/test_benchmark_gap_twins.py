"""benchmarks/gap_twins.py's summary table: the named cause's gaps before and after, and their test."""
from __future__ import annotations

import importlib.util
from pathlib import Path

spec = importlib.util.spec_from_file_location("gap_twins", Path(__file__).parents[1] / "benchmarks" / "gap_twins.py")
gap_twins = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gap_twins)


def _row(twin, cause, mag, fitted, cand):
    return {"twin": twin, "magnitude": mag, "cause": cause, "fitted_value": fitted, "shrinkage":
            (cand or {}).get("shrinkage"), "shrinkage_interval": None, "where": ["peak_load_N@span_mm=34"],
            "runs": {"total": 40, "fresh": 12, "engine_cpu_s_fresh": 250.0}, "wall_s": 300.0,
            "magnitude_rel_error": None if fitted is None else (fitted - mag) / mag,
            "candidates": {"tool_friction": dict(cand or {}, moves=["peak_load_N@span_mm=34"])}}


def test_summary_gives_the_named_causes_gaps_and_the_confusion_table():
    named = {"gap_before": 2.5, "gap_after": 0.5, "gap_before_p": 1e-6, "shrinkage": 0.8}
    rows = [_row("tool_friction", "tool_friction", 0.15, 0.16, named), _row("null", None, None, None, None)]
    out = gap_twins.summary(rows)
    lines = out.splitlines()
    assert lines[0].startswith("| withheld \\ named |")
    fr = next(x for x in lines if x.startswith("| tool_friction | 0.15 |"))
    cells = [c.strip() for c in fr.strip("|").split("|")]
    assert cells[2] == "0.16" and cells[3] == "+7 %"
    assert cells[5] == "2.50 -> 0.50 (1e-06)" and cells[6] == "0.80" and cells[7] == "1 (1 moved by it)"
    nl = next(x for x in lines if x.startswith("| null | None |"))
    assert [c.strip() for c in nl.strip("|").split("|")][5] == "-"
    header = next(x for x in lines if x.startswith("| twin |"))
    assert len(header.strip("|").split("|")) == len(cells)


def test_rigid_twins_on_the_noisy_stand_in_name_cohesion_and_none(tmp_path, monkeypatch):
    """``--test rigid`` drives synth rigid and diagnose rigid end to end (stand-in heap, no engine):
    the cohesion twin is named with its magnitude, the null twin names none, and the record carries
    the rigid-only fields."""
    import json

    from test_diagnose_rigid import FakePool

    from barleydem.cli import diagnose as cli_diagnose, synth as cli_synth

    def pool(store, jobs):
        return FakePool(store, jobs or 1)

    monkeypatch.setattr(cli_synth, "make_pool", pool)
    monkeypatch.setattr(cli_diagnose, "make_pool", pool)
    out = tmp_path / "twins"
    gap_twins.main_(["--test", "rigid", "--out", str(out), "--store", str(tmp_path / "store"), "--twins",
                     "cohesion,null", "--candidates", "cohesion,length_spread", "--seeds", "6",
                     "--replicates", "8", "--bootstrap", "40", "--jobs", "2"])
    rows = {r["twin"]: r for r in json.loads((out / "twins-cv0-s1.json").read_text())}
    assert rows["cohesion"]["cause"] == "cohesion" and rows["cohesion"]["correct"]
    assert abs(rows["cohesion"]["magnitude_rel_error"]) < 0.25
    assert rows["null"]["cause"] is None and rows["null"]["correct"]
    assert rows["null"]["seeds"] == [1, 2, 3, 4, 5, 6] and rows["null"]["standing_runs"] == 0
    table = gap_twins.summary(list(rows.values()))
    assert "| cohesion | 60000.0 |" in table


def test_rigid_twins_refuse_flexible_only_options(tmp_path):
    import pytest

    with pytest.raises(SystemExit, match="specimen-cv"):
        gap_twins.main_(["--test", "rigid", "--out", str(tmp_path), "--specimen-cv", "0.03"])
    with pytest.raises(SystemExit, match="--seeds is for --test rigid"):
        gap_twins.main_(["--out", str(tmp_path), "--seeds", "3"])
    with pytest.raises(SystemExit, match="the rigid twins are null, cohesion, curvature"):
        gap_twins.main_(["--test", "rigid", "--out", str(tmp_path), "--twins", "solid_core"])
