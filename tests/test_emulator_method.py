"""The emulator method (``calibrate rigid --method emulator``) on the fake heap (tests/fake_heap.py):
its blocked design, the emulator's fit, the implausibility by hand, the region, the empty-region
stop (exit 3), several responses, and resume after a kill -9 (no run twice)."""
from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import kill_midway_and_resume
import fake_heap
from barleydem.calibration import design, emulator, history
from barleydem.cli import main

TESTS = Path(__file__).parent
ROOT = TESTS.parent
HEAP = TESTS / "data" / "scenarios" / "fake-heap.toml"
#: the point the fake scenario's target (22.7 deg) was taken at, and the truth there
TRUTH = {"friction_ss": 0.75, "rolling_ss": 0.2, "friction_sw": 0.6, "restitution_ss": 0.35,
         "restitution_sw": 0.35, "rolling_sw": 0.2}
TRUTH_CODED = [(0.75 - 0.7) / 0.2, (0.2 - 0.175) / 0.125, 0.0]


@pytest.fixture
def heap_counter(monkeypatch, tmp_path):
    fake_heap.install()
    path = tmp_path / "invocations.txt"
    monkeypatch.setenv("FAKE_DEM_COUNTER", str(path))
    return path


def variant(folder: Path, name: str, replace: dict[str, str] = {}, calibration: str = "") -> Path:
    text = HEAP.read_text().replace('name = "fake-heap"', f'name = "{name}"')
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    for line in calibration.splitlines():     # a key given here replaces the file's own
        text = re.sub(rf"(?m)^{line.split('=')[0].strip()} = .*\n", "", text)
    text = text.replace("[calibration]\n", "[calibration]\n" + calibration)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def calibrate(args):
    return CliRunner().invoke(main, ["calibrate", "rigid", *args], catch_exceptions=False)


def physical_csv(path: Path, responses: dict[str, tuple[float, float]]) -> Path:
    rows = ["test,lift_speed_m_s,observable,replicate,value,unit,kind"]
    for r, (mean, sd) in responses.items():
        rows += [f"repose,,{r},,{mean},,mean", f"repose,,{r},,{sd},,sd", f"repose,,{r},,5,,n"]
    path.write_text("\n".join(rows) + "\n")
    return path


def strict_json(path: Path):
    def bad(c):
        raise AssertionError(f"{path}: non-finite {c} in the record")
    return json.loads(path.read_text(), parse_constant=bad)


# ------------------------------------------------------------------ design
def test_first_wave_is_a_latin_hypercube_dealt_so_each_packing_spans_the_first_factor():
    blocks = design.first_wave(3, 6, 4, seed=7)
    z = np.vstack(blocks)
    assert len(blocks) == 6 and all(b.shape == (4, 3) for b in blocks)
    for j in range(3):   # one point in each of the 24 strata of every factor
        strata = np.floor((z[:, j] + 1) / 2 * 24).clip(0, 23)
        assert sorted(strata) == list(range(24))
    for b in blocks:     # a block's points fall in the four quarters of x's first factor, one each
        quarters = np.floor((np.sort(b[:, 0]) + 1) / 2 * 4).clip(0, 3)
        assert list(quarters) == [0, 1, 2, 3]
    assert np.array_equal(z, np.vstack(design.first_wave(3, 6, 4, seed=7)))   # same seed, same points


def test_later_wave_stays_inside_the_region_and_away_from_the_runs():
    rng = np.random.default_rng(0)
    inside = rng.uniform(-1, 0, (500, 2))          # the region: the lower-left quarter
    run = np.array([[-0.5, -0.5]])
    blocks = design.next_wave(inside, run, 2, 3)
    z = np.vstack(blocks)
    assert len(z) == 6 and np.all(z <= 0) and np.all(z >= -1)
    assert np.min(np.linalg.norm(z - run, axis=1)) > 0.2


# ------------------------------------------------------------------ emulator
def _synthetic(seed, n_pack=12, per=4, sd_pack=2.0, sd_within=1.0, height=True):
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1, 1, (n_pack * per, 2))
    u = np.repeat(rng.normal(0, sd_pack, n_pack), per)
    y = 20 + 3 * z[:, 0] - 1 * z[:, 1] - 1.5 * z[:, 0] ** 2 + 0.5 * z[:, 0] * z[:, 1] + u + rng.normal(0, sd_within, len(z))
    h = 90 - 2 * u + np.repeat(rng.normal(0, 0.3, n_pack), per) if height else None
    return emulator.Heaps(z, y, [f"p{i // per}" for i in range(len(z))], h)


def test_emulator_recovers_the_surface_and_the_packing_scatter():
    h = _synthetic(1, height=False)
    em = emulator.fit("y", h)
    assert em.kind == "mixedlm"
    true = np.array([20, 3, -1, -1.5, 0, 0.5])          # terms 1, z0, z1, z0^2, z1^2, z0*z1
    se = np.sqrt(np.diag(em.cov))
    assert np.all(np.abs(em.beta - true) < 3.5 * se), (em.beta, se)
    assert 0.5 < np.sqrt(em.var_within) < 1.6 and np.sqrt(em.var_packing) > 0.5
    lo, hi = em.interval(np.zeros((1, 2)))
    assert lo[0] < 20 < hi[0]


def test_packed_height_enters_when_it_explains_the_packing_effect():
    em = emulator.choose_fit("y", _synthetic(2))
    assert em.uses_height
    assert em.check["rmse_with_height"] < em.check["rmse_without_height"]
    assert em.check["n"] == 48 and em.check["folds"] == 12


def test_one_heap_per_packing_falls_back_to_least_squares():
    h = _synthetic(3, height=False)
    h.packing = [f"r{i}" for i in range(len(h.y))]
    em = emulator.fit("y", h)
    assert em.kind == "ols" and em.var_packing == 0 and "cannot be told" in em.note


def test_emulator_round_trips_through_its_record():
    em = emulator.fit("y", _synthetic(4), use_height=True)
    assert em.uses_height
    back = emulator.Emulator.from_dict(json.loads(json.dumps(em.to_dict())))
    z = np.array([[0.3, -0.7], [1, 1]])
    assert np.allclose(back.mean(z), em.mean(z)) and np.allclose(back.var_mean(z), em.var_mean(z))


# ------------------------------------------------------------------ history matching
class _Flat:
    """A stand-in emulator: constant mean and variance."""

    def __init__(self, m, v):
        self.m, self.v = m, v

    def mean(self, z):
        return np.full(len(z), self.m)

    def var_mean(self, z):
        return np.full(len(z), self.v)


def test_implausibility_by_hand():
    t = history.Target("a", 20.0, 1.0, 4)                    # Var_phys = 0.25
    ems = {"a": _Flat(23.0, 0.75)}
    # Var_md = (5 % of 20)^2 = 1: I = 3 / sqrt(0.75 + 0.25 + 1)
    i = history.implausibility(ems, [t], np.zeros((1, 1)), 5.0)
    assert i[0, 0] == pytest.approx(3 / np.sqrt(2.0))


def test_in_bands_keeps_points_whose_means_lie_in_every_band():
    ems = {"a": _Flat(20.5, 1.0), "b": _Flat(9.0, 1.0)}
    z = np.zeros((2, 1))
    assert list(history.in_bands(ems, [history.Target("a", 20.0, 1.0, 5)], z)) == [True, True]
    assert not history.in_bands(ems, [history.Target("a", 20.0, 1.0, 5), history.Target("b", 10.0, 0.5, 5)], z).any()


def test_combined_implausibility_is_the_largest_for_two_and_the_second_largest_for_three():
    assert history.combine(np.array([[1.0, 4.0]]))[0] == 4.0
    assert history.combine(np.array([[1.0, 5.0, 2.0]]))[0] == 2.0


def test_region_answer_and_closest_approach():
    z = np.array([[0.0], [0.5], [-0.9], [1.0]])
    i_r = np.array([[4.0, 1], [2.0, 1], [1.0, 1], [5.0, 6.0]])
    reg = history.Region(z, i_r, history.combine(i_r), 3.0, ["a", "b"])
    assert list(reg.inside) == [False, True, True, False]
    assert reg.nearest_centre()[0] == 0.5                   # inside and nearest 0
    assert reg.nearest_centre(np.array([True, False, True, True]))[0] == -0.9
    assert reg.closest()["ruled_out_by"] == "a" and reg.closest()["coded"] == [-0.9]
    empty = history.Region(z, i_r + 10, history.combine(i_r + 10), 3.0, ["a", "b"])
    assert empty.empty and empty.closest()["ruled_out_by"] == "a"


# ------------------------------------------------------------------ the whole method
def test_several_responses_give_a_region_holding_the_truth(heap_counter, tmp_path):
    truth = fake_heap.truth(TRUTH)
    csv = physical_csv(tmp_path / "phys.csv", {"angle_hr_deg": (truth["angle_hr_deg"], 0.3),
                                               "spread_radius_mm": (truth["spread_radius_mm"], 1.0)})
    sc = variant(tmp_path, "heap-three", calibration="emulator_discrepancy_percent = 2.0\n")
    camp = tmp_path / "c"
    res = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--physical", str(csv), "--jobs", "2"])
    assert res.exit_code == 0, res.output
    rec = strict_json(camp / "calibration.json")
    assert rec["method"] == "emulator" and rec["status"] in ("calibrated_equivalent", "calibrated_consistent")
    assert [t["response"] for t in rec["targets"]] == ["angle_image_deg", "angle_hr_deg", "spread_radius_mm"]
    ems = {r: emulator.Emulator.from_dict(d) for r, d in rec["emulators"].items()}
    tg = [history.Target(**t) for t in rec["targets"]]
    assert history.implausibility_at(ems, tg, TRUTH_CODED, 2.0) < 3.0
    # the responses rule out part of the box (two of three must agree: the second-largest I)
    assert rec["region"]["fraction"] < 0.95 and rec["region"]["combined"] == "second largest"
    for f, natural in (("x2", 0.75), ("x3", 0.2), ("x5", 0.6)):
        lo, hi = rec["region"]["ranges"][f]
        assert lo <= natural <= hi
    assert len(rec["waves"]) == 2 and rec["verification"]["chosen"]["n"] == 3
    assert set(rec["verification"]["chosen"]["per_response"]) == {t.response for t in tg}
    # every point of wave 2 lies inside the region wave 1 left
    wave2 = [h["coded"] for h in rec["heaps"] if h["stage"] in rec["waves"][1]["stages"]]
    i2 = history.combine(history.implausibility(
        {r: emulator.Emulator.from_dict(d) for r, d in rec["emulators"].items()}, tg, np.array(wave2), 2.0))
    assert len(wave2) == 12 and np.mean(i2 < 4.0) > 0.8
    assert all((camp / "report" / f).is_file() for f in ("region.png", "heaps.png", "emulator.png"))
    assert "leave-one-packing-out" in (camp / "report.md").read_text()


def test_a_physical_target_is_judged_against_its_own_band_not_the_scenarios():
    from barleydem.calibration.method import equivalence, targets_from
    from barleydem.scenario import load

    fake_heap.install()
    sc = load(str(HEAP))
    own = targets_from(sc)[0]
    assert equivalence([22.7, 22.8], own, sc)["band"] == pytest.approx([22.7 * 0.985, 22.7 * 1.015])
    phys = history.Target("angle_image_deg", 20.0, 1.0, 5, "phys.csv rows [2]")
    assert targets_from(sc, [phys])[0] is phys
    assert equivalence([20.1, 19.9], phys, sc)["band"] == pytest.approx([19.0, 21.0])


def test_target_out_of_reach_is_an_empty_region_with_exit_3(heap_counter, tmp_path):
    sc = variant(tmp_path, "heap-far", {"value = 22.7": "value = 40.0"})
    camp = tmp_path / "c"
    res = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--jobs", "2"])
    assert res.exit_code == 3, res.output
    rec = strict_json(camp / "calibration.json")
    assert rec["status"] == "empty_region" and rec["region"]["fraction"] == 0
    assert rec["region"]["closest"]["ruled_out_by"] == "angle_image_deg"
    assert "closest approach" in rec["message"] and "verify_chosen" not in " ".join(rec["run_counts"])
    assert len(rec["waves"]) == 1        # an empty region runs no further wave


def test_bad_usage_exits_2(heap_counter, tmp_path):
    res = calibrate(["--scenario", str(HEAP), "--campaign", str(tmp_path / "c"), "--factors", "x2,x9"])
    assert res.exit_code == 2 and "x9" in res.output
    bad = tmp_path / "bad.csv"
    bad.write_text("test,observable,value\nrepose,angle_hr_deg,abc\n")
    res = calibrate(["--scenario", str(HEAP), "--campaign", str(tmp_path / "c"), "--physical", str(bad)])
    assert res.exit_code == 2 and "bad.csv" in res.output
    assert not (tmp_path / "c" / "calibration.json").exists()


def test_all_factors_vary_every_factor(heap_counter, tmp_path):
    sc = variant(tmp_path, "heap-six", calibration="emulator_packings = 8\nemulator_waves = 1\n")
    camp = tmp_path / "c"
    res = calibrate(["--scenario", str(sc), "--campaign", str(camp), "--all-factors", "--jobs", "2"])
    assert res.exit_code in (0, 3), res.output
    rec = strict_json(camp / "calibration.json")
    assert all(f["varied"] for f in rec["factors"].values()) and len(rec["heaps"][0]["coded"]) == 6


def test_killed_midway_resumes_without_rerunning_a_finished_run(tmp_path):
    camp = tmp_path / "c"
    counter = tmp_path / "invocations.txt"
    code = (f"import sys; sys.path[:0] = [{str(ROOT)!r}, {str(TESTS)!r}]; import fake_heap; fake_heap.install(); "
            "from barleydem.cli import main; main()")
    cmd = [sys.executable, "-c", code, "calibrate", "rigid", "--scenario", str(HEAP), "--campaign", str(camp),
           "--jobs", "1"]
    env = {**os.environ, "FAKE_DEM_COUNTER": str(counter)}
    done_before = kill_midway_and_resume(cmd, env, camp, after_runs=14)
    runs = counter.read_text().split()
    for name in done_before:                     # a run that had finished before the kill never reruns
        assert runs.count(name) == 1, f"{name} finished before the kill and ran again"
    # the one run in flight at the kill (--jobs 1; its engine may have ended, its result.json not yet
    # written) reruns; nothing else does
    assert len(runs) - len(set(runs)) <= 1, "a run ran twice"
    rec = strict_json(camp / "calibration.json")
    assert rec["status"] in ("calibrated_equivalent", "calibrated_consistent", "not_equivalent") and rec["runs_total"] == len(set(runs)) >= len(done_before)
    assert done_before <= set(runs)
