"""The factor box: the one coded <-> natural conversion."""
from __future__ import annotations

import numpy as np
import pytest

from barleydem import scenario
from barleydem.box import Box


def test_coding_round_trip_and_levels():
    b = Box(("x2", "x3"), [0.58, 0.10], [0.72, 0.20])
    assert b.k == 2 and b.names == ("x2", "x3")
    np.testing.assert_allclose(b.to_natural([-1, 1]), [0.58, 0.20])
    np.testing.assert_allclose(b.to_natural(np.zeros((3, 2))), [[0.65, 0.15]] * 3)
    z = np.array([[0.3, -0.7], [1.5, 2.0]])                     # outside the box is allowed
    np.testing.assert_allclose(b.to_coded(b.to_natural(z)), z, atol=1e-12)
    assert b.point([1, -1]) == {"x2": pytest.approx(0.72), "x3": pytest.approx(0.10)}
    assert b.bounds() == {"x2": [0.58, 0.72], "x3": [0.1, 0.2]}


def test_subset_moved_unit_and_refusals():
    b = Box(("a", "b", "c"), [0, 10, 100], [1, 20, 200])
    s = b.subset(["c", "a"])
    assert s.names == ("c", "a") and s.low.tolist() == [100, 0]
    m = b.moved(b.low + 1, b.high + 1)
    assert m.names == b.names and m.centre.tolist() == [1.5, 16.0, 151.0]
    assert Box.unit(["p", "q"]).to_natural([0.25, -1]).tolist() == [0.25, -1.0]
    with pytest.raises(ValueError, match="low != high"):
        Box(("a",), [1.0], [1.0])
    with pytest.raises(ValueError, match="2 names for 1 lows"):
        Box(("a", "b"), [0.0], [1.0])
    with pytest.raises(ValueError):
        b.low[0] = 5.0                                            # frozen


def test_scenario_box_matches_its_factors():
    sc = scenario.load("quick-rigid")
    box = sc.box
    assert box.names == tuple(f.id for f in sc.factors)
    for f, lo, hi in zip(sc.factors, box.low, box.high):
        assert (lo, hi) == (f.low, f.high)
        assert f.natural(0.5) == box.subset([f.id]).to_natural([0.5])[0]
        assert f.coded(f.high) == pytest.approx(1.0, abs=1e-12)
