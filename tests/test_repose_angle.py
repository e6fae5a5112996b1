"""The repose reducers recover the slope of synthetic heaps of known angle."""
from __future__ import annotations

import math

import cv2
import numpy as np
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
    # a perfect cone looks the same from every side
    assert res["angle_spread_deg"] < 1.0 and res["angle_image_spread_deg"] < 1.0
    assert res["angle_image_flanks_valid"] == 24
    # the fitted apex is the heap centre, wherever the heap lies
    assert math.hypot(res["apex_x_mm"] - 1e3 * centre[0], res["apex_y_mm"] - 1e3 * centre[1]) < 2.0
    img = cv2.imread(str(tmp_path / "side.png"))
    assert img is not None and img.shape[1] > img.shape[0] > 50
    assert res["collapsed"]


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


def test_standing_column_is_not_collapsed():
    rng = np.random.default_rng(0)
    n = 4000
    r = 0.024 * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * np.pi, n)
    import pandas as pd
    col = pd.DataFrame({"x": r * np.cos(th), "y": r * np.sin(th), "z": rng.uniform(0.0008, 0.06, n),
                        "radius": np.full(n, 8e-4)})
    res = repose.analyse(col, tube_radius=0.025)
    assert not res["collapsed"] and res["outside_tube_fraction"] < 0.05
