"""Refinement's pure parts (tolerance, secant step) and its driver on a known linear response."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import fake_engine
from barleydem import scenario
from barleydem.box import Box
from barleydem.calibration.decide import verification_stats
from barleydem.calibration.determinism import Determinism
from barleydem.calibration.refine import refine, secant_step, tolerance
from barleydem.campaign.campaign import Campaign
from test_adaptive import DETERMINISTIC, inside_variant


def test_tolerance_is_the_percentage_or_the_noisy_mean_s_half_width():
    assert tolerance(16.0, {"n": 1, "sd": math.nan}, 1.0) == (pytest.approx(0.16), "1 % of the target")
    assert tolerance(16.0, {"n": 5, "sd": 0.0}, 1.0)[0] == pytest.approx(0.16)   # deterministic: sd 0
    tol, how = tolerance(16.0, {"n": 4, "sd": 0.3}, 1.0)
    assert tol == pytest.approx(stats.t.ppf(0.975, 3) * 0.3 / 2) and "half-width" in how
    assert tolerance(16.0, {"n": 4, "sd": 0.01}, 1.0)[0] == pytest.approx(0.16)  # small scatter: the 1 %


def test_secant_step_of_a_shifted_surface_lands_on_the_target():
    box = Box(("u", "v"), [0.0, 0.0], [1.0, 1.0])
    true = lambda z: 3.0 + 2.0 * z[0] + 1.0 * z[1]            # noqa: E731
    wrong = lambda z: true(z) + 0.4                            # noqa: E731 - right slope, wrong level
    z1 = np.array([0.1, 0.0])                                  # wrong(z1) = 3.6, measured 3.2
    z, pred, slope = secant_step(wrong, box, [(z1, true(z1))], 3.6)
    assert slope == 1.0 and pred == pytest.approx(3.6) and true(z) == pytest.approx(3.6, abs=1e-6)
    assert np.all(np.abs(z - z1) <= 0.5 + 1e-12)              # inside the trust region


def test_secant_step_with_two_points_corrects_the_slope():
    box = Box(("u",), [0.0], [1.0])
    true = lambda z: 3.0 + 2.0 * z[0]                          # noqa: E731
    flat = lambda z: 3.0 + 1.0 * z[0]                          # noqa: E731 - half the slope
    hist = [(np.array([0.0]), true([0.0])), (np.array([0.2]), true([0.2]))]
    z, _, slope = secant_step(flat, box, hist, 3.7)
    assert slope == pytest.approx(2.0) and true(z) == pytest.approx(3.7, abs=1e-6)


def test_secant_step_that_cannot_reach_stops_at_the_trust_region_edge():
    box = Box(("u",), [0.0], [1.0])
    f = lambda z: 3.0 + 2.0 * z[0]                             # noqa: E731
    z, pred, _ = secant_step(f, box, [(np.array([0.0]), 3.0)], 10.0, radius=0.25)
    assert z == pytest.approx([0.25]) and pred == pytest.approx(3.5)


def test_refine_drives_a_wrong_surface_to_the_target_in_two_steps(counter, tmp_path):
    """On y = 10 + 6 b + const (a, c, d fixed), a surface with half the slope: offset step, then secant."""
    sc = scenario.load(str(inside_variant(tmp_path, "fake-lin", *DETERMINISTIC)))
    camp = Campaign(tmp_path / "c", sc, jobs=1)
    box = sc.box.subset(["b"])
    fixed = {"a": 0.5, "c": 0.5, "d": 0.5}
    truth = lambda zb: fake_engine.true_response(  # noqa: E731
        camp.scenario_at({**fixed, "b": float(box.to_natural(zb)[0])}).params)
    surface = lambda z: truth([0.0]) + 1.5 * float(np.asarray(z).ravel()[0])  # noqa: E731 - true slope 3/coded
    z0 = np.array([0.0])
    first = verification_stats([truth(z0)], sc.target)        # 15.5 vs 16: -3.1 %
    notes = []
    ref = refine(camp, Determinism("yes"), box, fixed, lambda history: surface, first, z0, notes.append)
    assert ref.status == "met" and len(ref.steps) == 2
    assert ref.steps[0].slope == 1.0 and ref.steps[1].slope == pytest.approx(2.0)
    assert ref.steps[1].stats["mean"] == pytest.approx(16.0, abs=1e-3)      # points run are rounded to 1e-4 coded
    assert ref.params["b"] == pytest.approx(0.5 + 0.5 / 6.0, abs=1e-4)
    assert [s.stage for s in ref.steps] == ["01_refine", "02_refine"] and all(s.stats["n"] == 5 for s in ref.steps)
    # a deterministic response's steps are verified on 4 + 1 nearby parameter sets (an odd, symmetric count)
    assert all("roughness" in s.stats["noise"]["from"] for s in ref.steps)
    assert any("refining" in m for m in notes)
    # a verification within the tolerance needs no refinement
    assert refine(camp, Determinism("yes"), box, fixed, lambda h: surface,
                  verification_stats([16.1], sc.target), z0, notes.append) is None
