"""Target solving on a response surface (barleydem.doe.optimize) against analytic answers."""
import numpy as np
import pytest

from barleydem.doe import design, optimize, surface

A = np.array([0.6, -0.4, 0.2])  # sphere centre (coded)
R = 0.25                         # sphere radius: the target iso-surface f = R^2


def sphere(x):
    return float(np.sum((np.asarray(x) - A) ** 2))


def test_closest_point_on_sphere_matches_analytic_answer():
    sol = optimize.solve_target(sphere, R**2, k=3, n_samples=1000, seed=1)
    assert sol.status == "ok" and sol.reachable
    # closest point of the sphere |x - a| = r to the origin: a (1 - r/|a|)
    expected = A * (1 - R / np.linalg.norm(A))
    np.testing.assert_allclose(sol.point_coded, expected, atol=1e-5)
    assert sol.distance == pytest.approx(np.linalg.norm(A) - R, abs=1e-5)
    assert sol.predicted == pytest.approx(R**2, abs=1e-7)
    # the sample lies on the iso-surface and covers it: each axis spans a_i +- r
    radii = np.linalg.norm(sol.sample_coded - A, axis=1)
    np.testing.assert_allclose(radii, R, atol=1e-6)
    assert sol.sample_coded.shape[0] >= 900
    np.testing.assert_allclose(sol.range_coded[:, 0], A - R, atol=0.03)
    np.testing.assert_allclose(sol.range_coded[:, 1], A + R, atol=0.03)
    assert np.all(sol.range_coded[:, 0] >= A - R - 1e-9)
    assert np.all(sol.range_coded[:, 1] <= A + R + 1e-9)
    # box extremes of the sphere function: min 0 at a, max at the far corner
    assert sol.box_min == pytest.approx(0.0, abs=1e-8)
    np.testing.assert_allclose(sol.argmin_coded, A, atol=1e-4)
    assert sol.box_max == pytest.approx(1.6**2 + 1.4**2 + 1.2**2, rel=1e-9)
    np.testing.assert_allclose(sol.argmax_coded, [-1, 1, -1])


def test_preferred_point_and_natural_units():
    pref = np.array([0.6, 0.5, 0.2])  # straight "above" the centre in x2
    low, high = np.array([0.58, 0.10, 0.48]), np.array([0.72, 0.20, 0.64])
    sol = optimize.solve_target(sphere, R**2, preferred=pref, low=low, high=high,
                                decimals=[2, 2, 2])
    np.testing.assert_allclose(sol.point_coded, A + [0, R, 0], atol=1e-5)
    np.testing.assert_allclose(sol.point_natural, design.coded_to_natural(sol.point_coded, low, high))
    np.testing.assert_allclose(sol.rounded_natural, np.round(sol.point_natural, 2))
    np.testing.assert_allclose(sol.rounded_coded, design.natural_to_coded(sol.rounded_natural, low, high))
    assert sol.rounded_predicted == pytest.approx(sphere(sol.rounded_coded))
    assert sol.rounded_in_box
    lo_n = design.coded_to_natural(A - R, low, high)
    np.testing.assert_allclose(sol.range_natural[:, 0], lo_n, atol=0.03 * 0.07)


@pytest.mark.parametrize("target,status,extreme", [(10.0, "above_box", [-1, 1, -1]),
                                                   (-1.0, "below_box", A)])
def test_target_outside_the_box_is_reported_not_a_corner(target, status, extreme):
    sol = optimize.solve_target(sphere, target, k=3)
    assert sol.status == status and not sol.reachable
    assert sol.point_coded is None and sol.rounded_natural is None
    assert sol.sample_coded.shape == (0, 3)
    assert "outside" in sol.message
    assert ("above the maximum" if status == "above_box" else "below the minimum") in sol.message
    np.testing.assert_allclose(sol.nearest_extreme_coded, extreme, atol=1e-4)


def test_solve_on_a_fitted_bbd_surface():
    rng = np.random.default_rng(3)
    z = design.box_behnken(3, 5)
    y = 20 + 1.5 * z[:, 0] + 0.8 * z[:, 1] - 0.5 * z[:, 0] ** 2 + rng.normal(0, 0.05, 17)
    fit = surface.fit_coded(z, y, ["x2", "x3", "x5"], low=[0.58, 0.10, 0.48],
                            high=[0.72, 0.20, 0.64])
    target = fit.predict(np.zeros(3)) + 0.7
    sol = optimize.solve_target(fit.predict, target, low=fit.low, high=fit.high, sig_figs=2)
    assert sol.status == "ok"
    assert fit.predict(sol.point_coded) == pytest.approx(target, abs=1e-6)
    assert np.all(np.abs(sol.point_coded) <= 1 + 1e-9)
    # the chosen point is no farther from the centre than any sampled solution
    assert sol.distance <= np.linalg.norm(sol.sample_coded, axis=1).min() + 1e-6
    # non-uniqueness: the solution set spans a real range in x5 (an inert factor here)
    assert sol.range_coded[2, 1] - sol.range_coded[2, 0] > 1.0


def test_round_point_significant_figures_and_decimals():
    np.testing.assert_allclose(optimize.round_point([3.12e10, 6.66e9, 0.354], sig_figs=2),
                               [3.1e10, 6.7e9, 0.35])
    np.testing.assert_allclose(optimize.round_point([0.63, 0.12, 0.53], sig_figs=1),
                               [0.6, 0.1, 0.5])
    np.testing.assert_allclose(optimize.round_point([0.634, 12.345], decimals=[2, 0]),
                               [0.63, 12.0])
