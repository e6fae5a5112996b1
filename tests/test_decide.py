"""The calibration's decisions as pure functions of fits (known answers, no runs)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from barleydem.box import Box
from barleydem.calibration.decide import box_reach, lack_of_fit, screen
from barleydem.doe import design, surface


def _pb_fit(noise: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    D = np.vstack([design.plackett_burman(3, 12)] * 2)          # two seeds per point
    y = 10 + 2.0 * D[:, 0] - 1.0 * D[:, 1] + rng.normal(0, noise, len(D))
    return surface.fit_coded(D, y, ["a", "b", "c"], model="linear")


def test_screen_finds_the_acting_factors_and_the_noise():
    d = screen(_pb_fit(0.1), ["a", "b", "c"], 0.05)
    assert d.significant == ["a", "b"] and d.pure_error
    assert d.effects["a"] == pytest.approx(4.0, abs=0.2) and d.effects["b"] == pytest.approx(-2.0, abs=0.2)
    assert d.seed_sd == pytest.approx(0.1, rel=0.6) and 0 < d.threshold < 0.5
    assert screen(_pb_fit(50.0), ["a", "b", "c"], 0.05).significant == []


def test_box_reach_inside_and_beyond():
    fit = _pb_fit(0.01)
    box = Box(("a", "b", "c"), [0.0, 0.0, 0.0], [2.0, 2.0, 2.0])
    inside = box_reach(fit, ["a", "b"], 11.0, 1.0, box)
    assert inside.inside and inside.steps_needed is None and inside.low == pytest.approx(7, abs=0.1)
    far = box_reach(fit, ["a", "b"], 20.0, 1.0, box)
    # per step: coefs 2 and -1 move 1 and -0.5 coded, the prediction by 2 + 0.5 = 2.5: 10 / 2.5 = 4 steps
    assert not far.inside and far.steps_needed == pytest.approx(4.0, rel=0.01)
    assert far.far["a"] == pytest.approx(1.0 + 4.0, rel=0.01) and far.far["b"] == pytest.approx(1.0 - 2.0, rel=0.02)


def test_lack_of_fit_significant_untestable_or_not():
    z = np.array([[-1.0], [0.0], [1.0]] * 3)
    curved = (z[:, 0] ** 2) * 5 + np.repeat([0.0, 0.01, -0.01], 3)      # replicate-to-replicate noise
    state, p = lack_of_fit(surface.fit_coded(z, curved, ["a"], model="linear"), 0.05)
    assert state == "significant" and p < 0.05
    exact = 2 * z[:, 0] + (z[:, 0] ** 2)
    state, p = lack_of_fit(surface.fit_coded(z, exact, ["a"], model="linear"), 0.05)
    assert state == "untestable" and math.isnan(p)
    rng = np.random.default_rng(3)
    state, _ = lack_of_fit(surface.fit_coded(z, 2 * z[:, 0] + rng.normal(0, 1, 9), ["a"], model="linear"), 0.001)
    assert state == ""
