"""benchmarks/repose_estimators.py: the pairs of one packing and the printed paired difference."""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
spec = importlib.util.spec_from_file_location("bench_repose_estimators", ROOT / "benchmarks" / "repose_estimators.py")
est = importlib.util.module_from_spec(spec)
spec.loader.exec_module(est)


def rows(pairs, collapsed=None):
    """Two points (dt 0.25 and 0.5) per seed on one shared packing, every estimator = the value."""
    out = []
    for i, (a, b) in enumerate(pairs):
        for dt, v in ((0.25, a), (0.5, b)):
            ok = True if collapsed is None else collapsed[i] or dt == 0.25
            out.append({"seed": 100 + i, "dt": dt, "x2": 0.63, "collapsed": ok, "packing": "shared",
                        "packing_id": f"p{i}", "packing_cpu_s": 60.0, "point_cpu_s": 120.0,
                        **{k: v for k in est.ESTIMATORS}})
    return out


def test_pairs_are_the_two_points_of_a_seed_and_a_standing_column_leaves_its_pair_out():
    r = rows([(20.0, 21.0), (25.0, 27.0), (30.0, 29.0), (22.0, 40.0)], collapsed=[True, True, True, False])
    p = est._pairs(r, "angle_hr_deg", [0.25, 0.5], "dt")
    assert p.tolist() == [[20.0, 21.0], [25.0, 27.0], [30.0, 29.0]]
    assert est._pairs(r, "angle_hr_deg", [0.25], "dt").shape == (0, 2)


def test_the_table_prints_the_paired_difference_with_its_t_interval(capsys):
    diffs = [1.0, 2.0, 0.0, 1.0, 3.0]
    est.table(rows([(20.0 + i, 20.0 + i + d) for i, d in enumerate(diffs)]), [1], "dt")
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith("angle_hr_deg"))
    # by hand: mean 1.4, sd 1.140, t(0.975, 4) = 2.776 -> half width 1.416
    half = 2.776445 * math.sqrt(sum((d - 1.4) ** 2 for d in diffs) / 4) / math.sqrt(5)
    assert f"+1.40 [{1.4 - half:+.2f}, {1.4 + half:+.2f}] (5)" in line


def _csv_row(run_id, seed, x2, value):
    r = {"run_id": run_id, "scenario": "paper-rigid-300", "template_hash": "t", "seed": seed, "packing": "shared",
         "x2": x2, "dt": 0.25, "lift": 0.1, "collapsed": True, "height_ratio": 0.3, "outside_tube_fraction": 0.7,
         "heap_height_mm": 25.0, "packed_height_mm": 90.0, "ended_by": "static", "point_cpu_s": 360.0,
         "packing_id": f"p{seed}", "packing_cpu_s": 200.0, "set": "B", "scenario_hash": "h", "commit": "c0"}
    r.update({k: value for k in est.ESTIMATORS})
    r.update({f"cpu_{ph}_s": 10.0 for ph in est.PHASES})
    return r


def test_csv_rows_read_back_with_their_types(tmp_path):
    rows_in = [_csv_row("a1", 2001, 0.5, 20.5), _csv_row("a2", 2001, 0.9, 24.25)]
    est.write_csv(tmp_path / "runs.csv", rows_in)
    back = est.read_csv_rows(tmp_path / "runs.csv")
    assert set(back) == {"a1", "a2"}
    assert back["a2"]["seed"] == 2001 and back["a2"]["collapsed"] is True
    assert back["a2"]["x2"] == 0.9 and back["a2"]["angle_hr_deg"] == 24.25 and back["a1"]["point_cpu_s"] == 360.0


def test_a_records_only_run_folder_is_read_from_its_csv_row(tmp_path, monkeypatch, capsys):
    """A store unpacked from a records-only pack has result.json but no dumps: its row comes from the CSV,
    and without a row the benchmark says which run it cannot analyse."""
    import json

    root = tmp_path / "store"
    for rid in ("a1", "a2"):
        (root / f"repose-{rid}").mkdir(parents=True)
        (root / f"repose-{rid}" / "result.json").write_text(json.dumps({"run_id": rid}))
    csv_path = tmp_path / "runs.csv"
    est.write_csv(csv_path, [_csv_row("a1", 2001, 0.5, 20.0), _csv_row("a2", 2001, 0.9, 26.0)])
    monkeypatch.setattr(sys, "argv", ["repose_estimators.py", str(root), "--set", "B=2001-2012", "--csv", str(csv_path)])
    assert est.main() == 0
    out = capsys.readouterr().out
    assert "paper-rigid-300, set B:" in out and "2 runs on 1 seeds" in out
    (root / "repose-a3").mkdir()
    (root / "repose-a3" / "result.json").write_text(json.dumps({"run_id": "a3"}))
    try:
        est.main()
    except SystemExit as exc:
        assert "repose-a3" in str(exc) and "no final dump" in str(exc)
    else:
        raise AssertionError("a run with neither dumps nor a CSV row was not reported")


def test_within_packing_sd_and_signal_by_hand():
    """Two points per packing: a packing's own level cancels in the difference.  Differences 1, 2,
    0, 1, 3: sd 1.140 -> one run's sd about its packing's mean 1.140 / sqrt(2) = 0.806; signal 1.4 / 0.806."""
    sd_w, sig = est.within_packing(np.array([1.0, 2.0, 0.0, 1.0, 3.0]))
    assert sd_w == pytest.approx(math.sqrt(1.3) / math.sqrt(2), rel=1e-9)
    assert sig == pytest.approx(1.4 / sd_w, rel=1e-9)
    # packings 10 deg apart, the same +2 deg shift on each: no within-packing scatter left
    pairs = np.array([[20.0, 22.0], [30.0, 32.0], [40.0, 42.0]])
    assert est.within_packing(pairs[:, 1] - pairs[:, 0])[0] == pytest.approx(0.0, abs=1e-12)


def test_fill_correlation_by_hand_and_undefined_on_too_few_packings():
    r = rows([(20.0, 21.0), (25.0, 26.0), (30.0, 31.0)])
    for x in r:                       # a looser (taller) packing gives a lower heap, exactly
        x["packed_height_mm"] = 120.0 - x["angle_hr_deg"]
    assert est.fill_correlation(r, "angle_hr_deg") == pytest.approx(-1.0)
    # by hand on three packings: heights 90, 95, 100 against values 1, 3, 2 -> r = 0.5
    r3 = rows([(1.0, 1.0), (3.0, 3.0), (2.0, 2.0)])
    for x, h in zip(r3, (90, 90, 95, 95, 100, 100)):
        x["packed_height_mm"] = float(h)
    assert est.fill_correlation(r3, "angle_hr_deg") == pytest.approx(0.5)
    for x in r3:
        x["packed_height_mm"] = 90.0 + (x["seed"] == 100)
    assert math.isnan(est.fill_correlation(r3, "angle_hr_deg"))


def test_phase_cpu_of_a_packing_without_its_log_is_empty(tmp_path):
    """A packing unpacked from a records-only store has its restart and result but no log.engine:
    its phases are unknown (nan in the row), not a crash of the whole analysis."""
    assert est._phase_cpu(tmp_path, 250.0) == {}
