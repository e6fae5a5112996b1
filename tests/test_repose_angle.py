"""The repose reducers recover the slope of synthetic heaps of known angle."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pandas as pd
import pytest

from barleydem.responses import repose
from synthetic import cone_heap


@pytest.mark.parametrize("angle", [15.0, 20.0, 30.0])
@pytest.mark.parametrize("seed,centre", [(0, (0.0, 0.0)), (1, (0.007, -0.004))])
def test_cone_angle_within_one_degree(angle, seed, centre, tmp_path):
    heap = cone_heap(angle, seed=seed, centre=centre)
    res = repose.analyse(heap, tube_radius=0.025, image_path=tmp_path / "side.png")
    assert abs(res["angle_deg"] - angle) < 1.0, res["angle_deg"]
    assert abs(res["angle_image_deg"] - angle) < 1.0, res["angle_image_deg"]
    assert abs(res["angle_photo_deg"] - angle) < 1.5, res["angle_photo_deg"]
    # a perfect cone looks the same from every side
    assert res["angle_spread_deg"] < 1.0 and res["angle_image_spread_deg"] < 1.0
    assert res["angle_image_flanks_valid"] == 24
    # the fitted apex is the heap centre, wherever the heap lies
    assert math.hypot(res["apex_x_mm"] - 1e3 * centre[0], res["apex_y_mm"] - 1e3 * centre[1]) < 2.0
    img = cv2.imread(str(tmp_path / "side.png"))
    assert img is not None and img.shape[1] > img.shape[0] > 50
    assert res["collapsed"]
    for key in repose.ROBUST_RESPONSES:
        assert abs(res[key] - angle) < 1.0, (key, res[key])
    assert abs(repose.moment_angle(*(heap[c].to_numpy(float) for c in "xyz")) - angle) < 1.0


def _stem(start, direction, length=0.04, d=1.6e-3):
    """A straight chain of spheres (a stem) from ``start`` along ``direction``."""
    n = int(length / (d / 2))
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    p = np.asarray(start, float)[None, :] + (np.arange(n) * d / 2)[:, None] * u[None, :]
    return pd.DataFrame({"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "radius": np.full(n, d / 2)})


@pytest.mark.parametrize("where", ["mid flank, 45 deg up and out", "upright at r = 20 mm"])
def test_one_protruding_stem_does_not_move_the_robust_estimators(where):
    """One stem sticking out of a 25 deg cone: the median profile and the Theil-Sen flanks
    stay within 0.3 deg; the mean profile is what they guard against (it moves)."""
    a, radius = 25.0, 0.06
    t = math.tan(math.radians(a))
    h0 = t * radius
    heap = cone_heap(a, base_radius=radius, seed=2)
    stem = {"mid flank, 45 deg up and out": _stem((0.03, 0.0, h0 - t * 0.03), (1, 0, 1)),
            "upright at r = 20 mm": _stem((0.02, 0.0, h0 - t * 0.02), (0, 0, 1))}[where]
    base = repose.analyse(heap)
    spiked = repose.analyse(pd.concat([heap, stem], ignore_index=True))
    for key in ("angle_profile_deg", "angle_profile_trim_deg", "angle_image_ts_deg"):
        assert abs(spiked[key] - base[key]) < 0.3, (key, base[key], spiked[key])
    assert abs(spiked["angle_profile_mean_deg"] - base["angle_profile_mean_deg"]) > 0.5


def test_theil_sen_window_recovers_a_line_despite_outliers():
    s = np.arange(0, 0.06, 2e-4)
    h = np.clip(0.03 - 0.5 * s, 0, None)
    h[50:60] += 0.01  # a stem lying on the flank
    a, b = repose._theil_sen_window(s, h, 0.2, 0.8)
    assert b == pytest.approx(-0.5, rel=0.01) and a == pytest.approx(0.03, rel=0.01)
    assert repose._theil_sen_window(s[:3], h[:3], 0.2, 0.8) is None


def test_reducer_is_independent_of_the_fit_bins_and_window():
    """The prototype's angle varied 14-29 deg with bins and window; here the window is on the heap."""
    heap = cone_heap(25.0, seed=4)
    angles = [repose.analyse(heap, lo=lo, hi=hi)["angle_deg"] for lo, hi in ((0.1, 0.9), (0.2, 0.8), (0.3, 0.7))]
    assert np.ptp(angles) < 0.7 and abs(np.mean(angles) - 25.0) < 1.0


def test_lopsided_heap_spread_is_reported():
    """A heap steeper on one side: the sector spread and the flank spread show it."""
    heap = cone_heap(30.0, seed=2)
    lopsided = heap[~((heap["x"] > 0) & (heap["z"] > 0.02 - 0.3 * heap["x"]))]
    res = repose.analyse(lopsided)
    assert res["angle_spread_deg"] > 3.0 and res["angle_image_spread_deg"] > 3.0


def test_photo_angle_is_the_right_hand_contour_of_one_side_view():
    """The study's single photo: view 0's +x flank, so a mirrored heap shows its other flank."""
    heap = cone_heap(30.0, seed=2)
    lopsided = heap[~((heap["x"] > 0) & (heap["z"] > 0.02 - 0.3 * heap["x"]))]
    res = repose.analyse(lopsided)
    mirrored = repose.analyse(lopsided.assign(x=-lopsided["x"]))
    assert res["angle_photo_deg"] == res["angle_image_flanks"][1]
    assert mirrored["angle_photo_deg"] == pytest.approx(res["angle_image_flanks"][0], abs=0.5)
    assert abs(res["angle_photo_deg"] - mirrored["angle_photo_deg"]) > 3.0


def _column(height=0.06, n=4000, radius=0.024, seed=0):
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * np.pi, n)
    return pd.DataFrame({"x": r * np.cos(th), "y": r * np.sin(th), "z": rng.uniform(0.0008, height, n),
                         "radius": np.full(n, 8e-4)})


def test_standing_column_is_not_collapsed():
    res = repose.analyse(_column(), tube_radius=0.025, packed_height=0.0608)
    assert not res["collapsed"] and res["outside_tube_fraction"] < 0.05
    assert res["height_ratio"] == pytest.approx(1.0, abs=0.02)


def test_collapse_rule_needs_both_low_height_and_spread():
    cone = cone_heap(25.0, seed=3)                      # 28 mm high, most spheres outside 25 mm
    assert repose.analyse(cone, tube_radius=0.025, packed_height=0.095)["collapsed"]
    # the same heap, had it been packed only 35 mm high, has kept most of its height: not collapsed
    assert not repose.analyse(cone, tube_radius=0.025, packed_height=0.035)["collapsed"]
    # a column that sheds spheres around its foot but keeps its height stood
    wide = pd.concat([_column(), cone_heap(10.0, base_radius=0.07, seed=1)], ignore_index=True)
    res = repose.analyse(wide, tube_radius=0.025, packed_height=0.0608)
    assert res["outside_tube_fraction"] > 0.2 and not res["collapsed"]
    assert repose.classify_collapse(0.02, None, 0.5) and not repose.classify_collapse(0.02, 0.1, 0.1)
    with pytest.raises(ValueError):
        repose.classify_collapse(0.02, None, None)


def test_point_summary_averages_collapsed_runs_only():
    rows = [{"collapsed": True, "a": 20.0}, {"collapsed": True, "a": 24.0}, {"collapsed": False, "a": 70.0},
            {"collapsed": True, "a": 22.0}]
    s = repose.summarise_point(rows, "a")
    assert (s["n_runs"], s["n_collapsed"], s["n_mean"]) == (4, 3, 3)
    assert s["collapse_fraction"] == 0.75 and s["mean"] == pytest.approx(22.0)
    assert s["sd"] == pytest.approx(2.0) and s["se"] == pytest.approx(2.0 / math.sqrt(3))
    none = repose.summarise_point([{"collapsed": False, "a": 70.0}], "a")
    assert none["collapse_fraction"] == 0.0 and math.isnan(none["mean"]) and none["n_mean"] == 0
    assert math.isnan(repose.summarise_point([], "a")["collapse_fraction"])
