"""benchmarks/bend_roughness.py: the runs it reads, the roughness it fits, the hit chances by hand."""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from barleydem import scenario

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_bend_roughness", ROOT / "benchmarks" / "bend_roughness.py")
br = importlib.util.module_from_spec(spec)
spec.loader.exec_module(br)

SC = scenario.load("quick-flexible")


def smooth(z):
    """A monotone smooth peak load over the coded box, 2.62 N at the centre."""
    return 2.62 * math.exp(0.35 * z[2] + 0.15 * z[4] + 0.05 * z[0])


def write_runs(root: Path, zs, ys, span_mm=None):
    param = {f.id: f.param for f in SC.factors}
    base = dataclasses.asdict(SC.params)
    for i, (z, y) in enumerate(zip(zs, ys)):
        p = dict(base)
        p.update({param[n]: float(v) for n, v in zip(SC.box.names, SC.box.to_natural(z))})
        if span_mm is not None:
            p["span_mm"] = span_mm
        d = root / f"bend-{span_mm or 0}-{i:04d}"
        d.mkdir(parents=True)
        (d / "spec.json").write_text(json.dumps({"test": "bend", "params": p, "seed": 1}))
        (d / "result.json").write_text(json.dumps({"peak_load_N": y}))


def test_reads_one_run_per_factor_set_of_the_scenarios_own_model(tmp_path):
    rng = np.random.default_rng(3)
    zs = rng.uniform(-1, 1, (6, 5))
    write_runs(tmp_path / "a", zs, [smooth(z) for z in zs])
    write_runs(tmp_path / "b", zs[:2], [9.0, 9.0])                 # the same sets again: counted once
    write_runs(tmp_path / "c", -zs, [1.0] * 6, span_mm=SC.params.span_mm + 10)  # another span: not this model
    z, y = br.read_runs([tmp_path / "a", tmp_path / "b", tmp_path / "c"], SC)
    assert len(y) == 6
    order = np.argsort(y)
    assert np.allclose(np.sort(y), sorted(smooth(v) for v in zs))
    assert np.allclose(z[order][0], zs[np.argmin([smooth(v) for v in zs])], atol=1e-6)


def test_the_fitted_roughness_recovers_a_known_one():
    rng = np.random.default_rng(7)
    zs = rng.uniform(-1, 1, (90, 5))
    ys = np.array([smooth(z) for z in zs]) * (1 + 0.02 * rng.standard_normal(90))
    _, rough = br.fit_emulator(zs, ys)
    assert rough == pytest.approx(0.02, rel=0.3)


def test_hit_chances_by_hand():
    # 2 Phi(1 / 1.8) - 1 = 2 * 0.71076 - 1
    assert br.p_in_band(0.01, 0.018) == pytest.approx(0.4215, abs=2e-4)
    assert br.p_in_band(0.01, 0.0) == 1.0
    means = np.array([2.62, 2.70, 2.50, 2.63])
    assert br.hit_rate(means, 2.62, 0.0262, 0.0) == pytest.approx(0.5)     # 2.62 and 2.63 in the band
    # with roughness: a point exactly on the target lands in the band with p_in_band's chance
    assert br.hit_rate(np.array([2.62]), 2.62, 0.0262, 0.018) == pytest.approx(br.p_in_band(0.01, 0.018), abs=1e-3)


def test_the_emulator_is_deterministic_per_point_and_the_loop_hits_a_smooth_response():
    class Mean:                                  # a stand-in for the fitted GP: predict() gives the log
        def predict(self, z):
            return np.log([smooth(v) for v in z])

    f = br.Emulator(Mean(), 0.01)
    z = np.array([0.1, -0.2, 0.3, 0.0, 0.5])
    assert f(z) == f(z.copy()) and f(z) != f(z + 0.01)
    hit = br.first_hit(br.Emulator(Mean(), 0.0), 5, 6, 1, 2.62 * math.exp(0.2), 0.0262)
    assert hit is not None and hit <= br.MAX_RUNS
