"""benchmarks/repose_estimators.py: the pairs of one packing and the printed paired difference."""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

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
