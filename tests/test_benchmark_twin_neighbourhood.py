"""benchmarks/twin_neighbourhood.py's reduction of a +-2 % pattern, by hand (the script's runs are real)."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location(
    "twin_neighbourhood", Path(__file__).parents[1] / "benchmarks" / "twin_neighbourhood.py")
tn = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tn)


def test_the_pattern_is_the_diagnosis_resolution_pattern_and_centred():
    assert tn.factors(0) == [1.0, 1.0]
    pats = [tn.factors(q) for q in range(1, 5)]
    assert sorted(map(tuple, pats)) == sorted([(1.02, 1.02), (1 / 1.02, 1.02), (1.02, 1 / 1.02),
                                               (1 / 1.02, 1 / 1.02)])
    assert math.prod(f[0] for f in pats) == pytest.approx(1.0) and math.prod(f[1] for f in pats) == pytest.approx(1.0)
    from barleydem.diagnosis.flexible import Diagnosis

    d = Diagnosis.__new__(Diagnosis)
    d.params = ["x7", "x9"]
    assert [[math.exp(x) for x in st] for st in d._resolution_steps()] == [pytest.approx(f) for f in pats]


def test_neighbourhood_recovers_slopes_and_the_centres_departure():
    g0, g1, c = 0.7, -1.5, 5.0
    runs = [c * 1.01] + [c * f[0] ** g0 * f[1] ** g1 for f in (tn.factors(q) for q in range(1, 5))]
    n = tn.neighbourhood(runs)
    assert n["slope_0"] == pytest.approx(g0) and n["slope_1"] == pytest.approx(g1)
    assert n["mean"] == pytest.approx(c, rel=1e-3) and n["departure_percent"] == pytest.approx(1.0, abs=0.01)
