"""The surrogate's pure parts: start design, GP fit, band probability, iso-surface, solution set; determinism;
the new calibration keys' effect on campaign hashes."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from barleydem.box import Box
from barleydem.calibration import gp
from barleydem.calibration.determinism import Determinism
from barleydem.campaign.records import RunRecord, StageResult


def test_start_design_is_the_centre_and_a_latin_hypercube():
    z = gp.start_design(4, 6, seed=3)
    assert z.shape == (6, 4) and np.all(z[0] == 0.0) and np.all(np.abs(z) <= 1.0)
    # a Latin hypercube: each of the 5 strata of every factor holds one point
    strata = np.floor((z[1:] + 1.0) / 2.0 * 5).astype(int)
    assert all(sorted(strata[:, j]) == list(range(5)) for j in range(4))
    assert np.array_equal(z, gp.start_design(4, 6, seed=3)) and not np.array_equal(z, gp.start_design(4, 6, seed=4))


def test_band_probability_known_values():
    assert gp.band_probability(10.0, 1.0, 10.0, 1.0) == pytest.approx(2 * stats.norm.cdf(1.0) - 1)
    assert gp.band_probability(12.0, 1.0, 10.0, 1.0) == pytest.approx(stats.norm.cdf(-1.0) - stats.norm.cdf(-3.0))
    assert gp.band_probability(10.5, 0.0, 10.0, 1.0) == pytest.approx(1.0)


def test_pooled_variance():
    v, df = gp.pooled_variance([np.array([1.0, 3.0]), np.array([5.0]), np.array([2.0, 2.0, 5.0])])
    assert df == 3 and v == pytest.approx((2.0 + 6.0) / 3)
    assert math.isnan(gp.pooled_variance([np.array([1.0])])[0])


def linear_surrogate(noise_var=0.0):
    z = gp.start_design(3, 12, seed=1)
    y = 5.0 + 2.0 * z[:, 0] - 1.0 * z[:, 1]
    return gp.fit_surrogate(z, y, noise_var=noise_var), z, y


def test_deterministic_fit_interpolates_and_noisy_fit_smooths():
    sur, z, y = linear_surrogate()
    m, s = sur.predict(z, return_std=True)
    assert np.max(np.abs(m - y)) < 1e-3 and np.max(s) < 1e-2
    assert sur.mean(z[3]) == pytest.approx(float(m[3]))
    noisy = gp.fit_surrogate(z, y + np.array([0.3, -0.3] * 6), noise_var=0.09)
    assert noisy.predict(z, return_std=True)[1].min() > 0.05     # not sure of any single run


def test_iso_points_of_a_linear_mean_give_the_nearest_point_analytically():
    sur, _, _ = linear_surrogate()
    best, sample, (lo, hi) = gp.iso_points(sur, 6.0)
    w = np.array([2.0, -1.0, 0.0])
    assert best == pytest.approx(w / 5.0, abs=0.02)               # (6 - 5) w / |w|^2
    assert np.all([abs(sur.mean(q) - 6.0) < 1e-6 for q in sample])
    assert lo < 3.0 and hi > 7.0
    assert gp.iso_points(sur, 50.0)[0] is None                   # beyond the box


def test_next_point_and_solution_set_of_a_known_surface():
    sur, _, _ = linear_surrogate()
    nxt = gp.next_point(sur, 6.0, 0.05, 0.9)
    assert nxt.p_in >= 0.9 and nxt.z == pytest.approx([0.4, -0.2, 0.0], abs=0.02)
    box = Box(("p", "q", "r"), [0.0, 0.0, 0.0], [2.0, 2.0, 2.0])
    ss = gp.solution_set(sur, 6.0, box)
    assert set(ss) == {"factors", "points", "rule", "n", "fraction"} and ss["n"] > 20
    z = box.to_coded(np.array([[p[f] for f in box.names] for p in ss["points"]]))
    assert np.all(np.abs(5.0 + 2.0 * z[:, 0] - z[:, 1] - 6.0) < 0.1)
    assert ss["factors"]["r"][0] < 0.3 and ss["factors"]["r"][1] > 1.7   # r has no effect: its whole range


def test_solution_set_carries_the_surrogates_uncertainty():
    """Like the inverse-prediction region, the set holds the points where the target is consistent with
    the posterior: a surrogate of few noisy runs cannot exclude points a tolerance band would."""
    z = gp.start_design(2, 5, seed=3)
    y = 5.0 + 2.0 * z[:, 0] + np.array([0.2, -0.3, 0.1, 0.25, -0.2])
    sur = gp.fit_surrogate(z, y, noise_var=0.09)
    box = Box(("p", "q"), [0.0, 0.0], [2.0, 2.0])
    ss = gp.solution_set(sur, 6.0, box, s_target=0.12, n_target=5)
    pts = box.to_coded(np.array([[p[f] for f in box.names] for p in ss["points"]]))
    mu, sd = sur.predict(pts, return_std=True)
    assert np.all(np.abs(mu - 6.0) <= 1.96 * np.sqrt(sd ** 2 + 0.12 ** 2 / 5) + 1e-9)
    assert np.max(np.abs(mu - 6.0)) > 0.1 and "posterior sd" in ss["rule"]
    assert gp.solution_set(sur, 6.0, box)["n"] < ss["n"]             # the target's own error widens it


def stage_with(values):
    st = StageResult("01_x", [], np.array([[0.0], [0.0], [1.0]]), ["u"], np.array([0.0]), np.array([1.0]))
    for i, (p, y) in enumerate(values):
        st.records.append(RunRecord("01_x", p, i, 0, i + 1, f"r{i}", {"u": float(p)}, status="ok", response=y))
    return st


def test_determinism_decided_by_the_first_repeats():
    same = Determinism("auto")
    same.observe(stage_with([(0, 2.5), (1, 2.5), (2, 3.0)]))     # points 0 and 1 share their coordinates
    assert same.deterministic and "identical" in same.evidence
    assert same.replicates(5, "verification") == 1 and same.to_dict()["replicates_saved"][0]["configured"] == 5
    noisy = Determinism("auto")
    noisy.observe(stage_with([(0, 2.5), (1, 2.6), (2, 3.0)]))
    assert not noisy.deterministic and noisy.replicates(5, "v") == 5 and noisy.to_dict() is None
    assert Determinism("yes").replicates(3, "c") == 1 and Determinism("no").replicates(3, "c") == 3
    undecided = Determinism("auto")
    undecided.observe(stage_with([(0, 1.0), (2, 2.0)]))
    assert undecided.detected is None and undecided.replicates(4, "v") == 4


def test_new_calibration_keys_at_their_default_keep_the_campaign_hash(tmp_path):
    from barleydem import scenario
    from barleydem.campaign.campaign import scenario_hash

    src = (Path(__file__).parent / "data" / "scenarios" / "fake-plane.toml").read_text()
    plain = tmp_path / "a.toml"
    plain.write_text(src)
    explicit = tmp_path / "b.toml"
    explicit.write_text(src.replace("[calibration]\n", '[calibration]\nmethod = "study"\nrefine_max = 2\n'))
    other = tmp_path / "c.toml"
    other.write_text(src.replace("[calibration]\n", '[calibration]\nmethod = "adaptive"\n'))
    import fake_engine
    fake_engine.install()
    a, b, c = (scenario.load(str(p)) for p in (plain, explicit, other))
    import json
    golden = Path(__file__).parent / "golden" / "campaigns" / "fake-plane" / "calibration.json"
    assert scenario_hash(a) == scenario_hash(b) == json.loads(golden.read_text())["scenario"]["hash"]
    assert scenario_hash(c) != scenario_hash(a)
    assert "method" not in scenario.calibration_dict(a.calibration)
    assert scenario.calibration_dict(c.calibration)["method"] == "adaptive"
    with pytest.raises(scenario.ScenarioError, match="deterministic"):
        bad = tmp_path / "d.toml"
        bad.write_text(src.replace("[calibration]\n", '[calibration]\ndeterministic = "maybe"\n'))
        scenario.load(str(bad))
    assert dataclasses.asdict(a.calibration)["tolerance_percent"] == 1.0
