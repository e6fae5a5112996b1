"""Designs, coding and the steepest-path helpers (barleydem.doe.design)."""
import numpy as np
import pytest

from barleydem.doe import design, surface


@pytest.mark.parametrize("k,runs,n_expected", [(6, 12, 12), (5, 12, 12), (6, 8, 8),
                                               (6, None, 8), (11, 12, 12), (3, 20, 20)])
def test_pb_orthogonal_and_balanced(k, runs, n_expected):
    d = design.plackett_burman(k, runs)
    assert d.shape == (n_expected, k)
    assert set(np.unique(d)) == {-1.0, 1.0}
    # balance: every column has as many +1 as -1
    np.testing.assert_array_equal((d > 0).sum(axis=0), np.full(k, n_expected // 2))
    # orthogonality: X'X = N I
    np.testing.assert_allclose(d.T @ d, n_expected * np.eye(k), atol=1e-12)
    # no two runs identical while the runs fit into the 2^k corners
    if 2**k >= n_expected:
        assert len({tuple(r) for r in d}) == n_expected


def test_pb_default_is_smallest_hadamard_order():
    assert design.plackett_burman(6).shape == (8, 6)
    assert design.plackett_burman(7).shape == (8, 7)
    assert design.plackett_burman(8).shape == (12, 8)


@pytest.mark.parametrize("k,runs,fragment", [(6, 10, "not a valid"), (6, 6, "at least 7"),
                                             (5, 28, "not a valid"), (12, 12, "at least 13"),
                                             (0, None, "at least 1")])
def test_pb_bad_sizes_raise(k, runs, fragment):
    with pytest.raises(ValueError, match=fragment):
        design.plackett_burman(k, runs)


def test_check_two_level_orthogonal_rejects_bad_designs():
    with pytest.raises(ValueError, match="balanced"):
        design.check_two_level_orthogonal(np.array([[1, 1], [1, -1], [-1, 1], [1, -1]]))
    with pytest.raises(ValueError, match="orthogonal"):
        design.check_two_level_orthogonal(np.array([[1, 1], [1, 1], [-1, -1], [-1, -1]]))
    with pytest.raises(ValueError, match="only -1 and \\+1"):
        design.check_two_level_orthogonal(np.array([[1, 0], [-1, 0]]))


def test_bbd_three_factors_five_centres():
    d = design.box_behnken(3, 5)
    assert d.shape == (17, 3)
    centre = np.all(d == 0, axis=1)
    assert centre.sum() == 5
    edges = d[~centre]
    assert edges.shape[0] == 12
    # every edge run has exactly one factor at 0 and the others at +-1
    np.testing.assert_array_equal((edges == 0).sum(axis=1), np.ones(12))
    assert len({tuple(r) for r in edges}) == 12
    # each factor: 4 runs at -1, 4 at +1 (balanced)
    np.testing.assert_array_equal((d == 1).sum(axis=0), [4, 4, 4])
    np.testing.assert_array_equal((d == -1).sum(axis=0), [4, 4, 4])


def test_bbd_other_sizes_and_errors():
    assert design.box_behnken(4, 3).shape == (27, 4)
    assert design.box_behnken(3, 0).shape == (12, 3)
    with pytest.raises(ValueError):
        design.box_behnken(2, 3)
    with pytest.raises(ValueError):
        design.box_behnken(3, -1)


def test_coding_round_trip_and_values():
    low = np.array([0.58, 0.10, 2.2e10])
    high = np.array([0.72, 0.20, 3.4e10])
    coded = np.array([[-1, 0, 1], [1, -1, 0], [0.5, 0.25, -0.75]])
    nat = design.coded_to_natural(coded, low, high)
    np.testing.assert_allclose(nat[0], [0.58, 0.15, 3.4e10])
    np.testing.assert_allclose(nat[1], [0.72, 0.10, 2.8e10])
    np.testing.assert_allclose(design.natural_to_coded(nat, low, high), coded, atol=1e-12)
    # scalar / single-factor use
    assert design.natural_to_coded(0.65, 0.58, 0.72) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        design.coded_to_natural([0.0], [1.0], [1.0])


def test_steepest_path_steps_proportional_to_coefficients():
    coefs = np.array([1.0, -0.5, 0.25])
    path = design.steepest_path(coefs, step=0.5, direction=1, n_steps=4)
    assert path.shape == (4, 3)
    # largest-|coef| factor moves by `step` per step
    np.testing.assert_allclose(np.diff(np.vstack([np.zeros(3), path])[:, 0]), 0.5)
    # every step is parallel to the coefficient vector
    np.testing.assert_allclose(path[0], [0.5, -0.25, 0.125])
    np.testing.assert_allclose(path[3], 4 * path[0])
    down = design.steepest_path(coefs, step=0.5, direction=-1, n_steps=4, start=[0.1, 0, 0])
    np.testing.assert_allclose(down, np.array([0.1, 0, 0]) - path)
    with pytest.raises(ValueError):
        design.steepest_path([0.0, 0.0])
    with pytest.raises(ValueError):
        design.steepest_path([1.0], direction=2)


def test_path_direction_and_first_pass():
    assert design.path_direction(18.0, 20.42) == 1
    assert design.path_direction(22.0, 20.42) == -1
    assert design.first_pass_index([18, 19, 20.5, 22], 20.42, 1) == 2
    assert design.first_pass_index([18, 19, 20], 20.42, 1) is None
    assert design.first_pass_index([3.0, 2.7, 2.5], 2.62, -1) == 2


def test_bbd_box_from_path_reproduces_the_study_rule():
    # angle of repose: path (x2, x3, x5), the 2nd point closest to 20.42 deg
    path = np.array([[0.58, 0.10, 0.48], [0.64, 0.15, 0.56], [0.72, 0.20, 0.64],
                     [0.80, 0.25, 0.72], [0.88, 0.30, 0.80]])
    box = design.bbd_box_from_path(path, [18.9, 20.3, 21.6, 23.0, 24.1], 20.42)
    assert box.best_index == 1 and not box.extrapolated
    np.testing.assert_allclose(box.low, [0.58, 0.10, 0.48])
    np.testing.assert_allclose(box.high, [0.72, 0.20, 0.64])
    np.testing.assert_allclose(box.centre, [0.65, 0.15, 0.56])  # the study's BBD centre
    # bending: the 3rd point closest to 2.62 N
    bend = np.array([[1.6e10, 4.2e9, 0.29], [2.2e10, 5.4e9, 0.33], [2.8e10, 6.6e9, 0.36],
                     [3.4e10, 7.8e9, 0.39], [4.0e10, 9.0e9, 0.42]])
    box = design.bbd_box_from_path(bend, [1.9, 2.3, 2.6, 3.0, 3.3], 2.62)
    assert box.best_index == 2
    np.testing.assert_allclose(box.low, [2.2e10, 5.4e9, 0.33])
    np.testing.assert_allclose(box.high, [3.4e10, 7.8e9, 0.39])
    np.testing.assert_allclose(box.centre, [2.8e10, 6.6e9, 0.36])


def test_bbd_box_from_path_at_the_end_extrapolates():
    path = np.array([[0.1, 0.1], [0.2, 0.3], [0.3, 0.5]])
    box = design.bbd_box_from_path(path, [1.0, 2.0, 3.0], 5.0)
    assert box.best_index == 2 and box.extrapolated
    np.testing.assert_allclose(box.low, [0.2, 0.3])
    np.testing.assert_allclose(box.high, [0.4, 0.7])
    box = design.bbd_box_from_path(path, [1.0, 2.0, 3.0], 0.0, origin=[0.0, -0.1])
    assert box.best_index == 0 and not box.extrapolated
    np.testing.assert_allclose(box.low, [0.0, -0.1])
    np.testing.assert_allclose(box.high, [0.2, 0.3])


def test_face_centred_is_the_3x3_factorial_in_run_order():
    import itertools

    d = design.face_centred(2, 3)
    # the order the calibration has always run (run seeds follow the point index)
    want = [p for p in itertools.product((-1.0, 0.0, 1.0), repeat=2) if p != (0.0, 0.0)] + [(0.0, 0.0)] * 3
    assert d.tolist() == [list(p) for p in want]
    d3 = design.face_centred(3, 2)
    assert d3.shape == (8 + 6 + 2, 3) and set(np.unique(d3)) == {-1.0, 0.0, 1.0}
    with pytest.raises(ValueError, match="at least 2 factors"):
        design.face_centred(1, 3)


@pytest.mark.parametrize("k, runs", [(3, 8), (3, 16), (4, 16), (5, 16), (2, 4), (6, 12), (11, 12)])
def test_plackett_burman_gives_distinct_runs(k, runs):
    """plackett_burman(3, 8) was the 4-run half fraction twice (pyDOE3's first 3 columns of the
    8-run Hadamard design): with a deterministic response pure error was 0 and every factor
    "significant", one aliased with an interaction.  Now as many distinct runs as 2^k allows."""
    D = design.plackett_burman(k, runs)
    assert D.shape == (runs, k)
    assert len(np.unique(D, axis=0)) == min(runs, 2 ** k)
    design.check_two_level_orthogonal(D)


def test_plackett_burman_8_runs_3_factors_estimates_effects_without_false_pure_error():
    D = design.plackett_burman(3, 8)
    y = 1.0 + 2.0 * D[:, 0] + 0.5 * D[:, 0] * D[:, 1]          # deterministic, an a*b interaction
    fit = surface.fit_coded(D, y, ["a", "b", "c"], model="linear")
    assert not fit.deterministic and "pure_error" in fit.untestable     # 8 distinct points, no copies
    assert fit.anova.loc["c", "ss"] == pytest.approx(0.0, abs=1e-12)     # c is not aliased with a*b


def test_screening_design_appends_centre_runs():
    D = design.screening_design(4, 12, 3)
    assert D.shape == (15, 4) and np.all(D[-3:] == 0) and np.array_equal(D[:12], design.plackett_burman(4, 12))
