"""The rigid (repose) diagnosis on a noisy analytic stand-in for the heap (no engine; the real
twin on LIGGGHTS runs behind ``make diagnose-twin-tiny-rigid``).

The stand-in has the structure the rigid diagnosis relies on: every seed is another heap (seeded
noise of a few percent on every observable), friction raises the angle and the height and narrows
the spread; cohesion raises the angle too but widens nothing and lifts the height less, and acts
more at the slow lift (0.05 m/s), where the tube leaves a cohesive heap more time to hold; the
length spread does nothing at all.
"""
from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import stats

from barleydem import scenario
from barleydem.cli import main
from barleydem.diagnosis.gap import pooled_variance, variance_test
from barleydem.diagnosis.physical import read as read_physical
from barleydem.diagnosis.rigid import RigidDiagnosis
from barleydem.diagnosis.rows import DiagnosisError
from barleydem.diagnosis.runs import RunPool

SPEEDS = (0.1, 0.05)
NAMES = ("angle_image_deg", "height_mm", "spread_radius_mm", "outside_tube_fraction")  # the twins' data
ALL = NAMES + ("angle_deg", "angle_hr_deg", "angle_profile_deg", "angle_photo_deg")  # every repose observable
# (synth writes them all)


def model(p, seed: int) -> dict[str, float]:
    key = json.dumps([seed, p.friction_ss, p.cohesion_ss_J_m3, p.lift_speed_m_s, p.length_spread])
    rng = np.random.default_rng(int(hashlib.sha256(key.encode()).hexdigest()[:8], 16))
    lf = math.log(p.friction_ss / 0.63)
    c = p.cohesion_ss_J_m3 / 1e5 * math.sqrt(0.1 / p.lift_speed_m_s)
    return {"angle_image_deg": 22.0 + 12.0 * lf + 4.0 * c + rng.normal(0, 1.0),
            "height_mm": 30.0 * math.exp(0.5 * lf + 0.05 * c + rng.normal(0, 0.02)),
            "spread_radius_mm": 48.0 * math.exp(-0.4 * lf + 0.15 * c + rng.normal(0, 0.02)),
            "outside_tube_fraction": 0.55 - 0.1 * lf - 0.02 * c + rng.normal(0, 0.01),
            "angle_deg": 15.0 + 10.0 * lf + 3.0 * c + rng.normal(0, 2.0),
            "angle_hr_deg": 20.0 + 8.0 * lf + 2.0 * c + rng.normal(0, 1.0),
            "angle_profile_deg": 21.0 + 11.0 * lf + 3.5 * c + rng.normal(0, 1.0),
            "angle_photo_deg": 21.0 + 11.0 * lf + 3.5 * c + rng.normal(0, 3.0),
            "collapsed": 1.0}


class FakePool(RunPool):
    """A run pool whose runs are the stand-in's heaps (``observe``; a subclass may give another stand-in)."""

    @staticmethod
    def observe(params, seed: int) -> dict[str, float]:
        return model(params, seed)

    def _one(self, sc, purpose, seed=1):
        rid = hashlib.sha256(json.dumps([seed, sc.params.__dict__], sort_keys=True, default=str).encode()
                             ).hexdigest()[:16]
        with self._lock:
            self.log.fresh += 1
            self.log.by_purpose[purpose] = self.log.by_purpose.get(purpose, 0) + 1
        return {"observables": self.observe(sc.params, seed), "run_id": rid, "run_dir": str(self.store / rid),
                "seed": seed, "cached": False}


@pytest.fixture(scope="module")
def sc():
    return scenario.load("quick-rigid")


def twin_csv(path, sc, effect=None, n=8):
    """Physical heaps: the truth's own pours (seeds far from the diagnosis's)."""
    truth = sc.with_params({"friction_ss": 0.7, **(effect or {})})
    lines = ["test,lift_speed_m_s,observable,replicate,value,unit"]
    for v in SPEEDS:
        for r in range(n):
            obs = model(truth.with_params({"lift_speed_m_s": v}).params, 10_000 + r)
            for name in NAMES:
                lines.append(f"repose,{v},{name},{r + 1},{obs[name]!r},")
    path.write_text("\n".join(lines) + "\n")
    return path


def diagnose(sc, tmp_path, effect=None, seeds=6, **kw):
    data = read_physical(twin_csv(tmp_path / "twin.csv", sc, effect))
    d = RigidDiagnosis(sc, data, FakePool(tmp_path / "store", jobs=2), seeds=list(range(1, seeds + 1)),
                       calibrate_at=[{"lift_speed_m_s": 0.1}], n_boot=60, **kw)
    return d.run()


def test_withheld_cohesion_is_named_recovered_and_shrinks_the_held_out_gap(sc, tmp_path):
    g = diagnose(sc, tmp_path, {"cohesion_ss_J_m3": 1e5})
    assert g["cause"] == "cohesion"
    assert g["fitted_value"] == pytest.approx(1e5, rel=0.25)
    # where: the recalibrated baseline misses the heap's shape at both lift speeds
    assert {"spread_radius_mm@lift_speed_m_s=0.1", "angle_image_deg@lift_speed_m_s=0.05"} <= set(g["where"])
    c = {x["effect"]: x for x in g["candidates"]}
    assert c["cohesion"]["held_out_gap"] and g["shrinkage"] >= 0.7
    assert g["shrinkage_interval"][0] <= g["shrinkage"] <= g["shrinkage_interval"][1] + 1e-12
    za = [z for z, o in zip(c["cohesion"]["z"], g["observables"]) if not o["calibration"] and math.isfinite(z)]
    assert c["cohesion"]["gap_after_chi2"] == pytest.approx(sum(z * z for z in za))
    assert g["gap_after_p"] == c["cohesion"]["gap_after_p"] and "what remains is" in g["verdict"]
    # the stand-in's length spread does nothing: its fingerprint is noise, and the report says so
    assert not c["length_spread"]["fingerprint_resolved"] and not c["length_spread"]["identifiable"]
    assert "not resolved by 6 seeds" in c["length_spread"]["note"]
    # every model value is a mean over the seeds, with the seed scatter beside it
    angle = next(o for o in g["observables"] if o["label"] == "angle_image_deg@lift_speed_m_s=0.1")
    assert angle["sim_heaps"] == 6 and angle["sim_sd"] == pytest.approx(1.0, rel=0.5)
    assert g["seeds"] == [1, 2, 3, 4, 5, 6] and g["standing_runs"] == 0
    # the plan's bound holds: 5 points x 2 lift speeds x 6 seeds for the surrogate, at most 4 verifications
    plan = RigidDiagnosis(sc, read_physical(tmp_path / "twin.csv"), FakePool(tmp_path / "p"),
                          seeds=list(range(1, 7))).planned_runs()
    assert plan == {"surrogate": 60, "verification": 48, "total": 108}
    assert g["runs"]["by_purpose"]["surrogate (anchor, slopes, fingerprints)"] == 60 and g["runs"]["total"] <= 108


def test_null_twin_names_no_cause(sc, tmp_path):
    g = diagnose(sc, tmp_path)
    assert g["cause"] is None and g["where"] == []
    assert g["verdict"].startswith("cause: none beats the baseline")
    assert g["baseline"]["params"]["friction_ss"] == pytest.approx(0.7, rel=0.1)
    # cohesion is identifiable, but its surrogate fit gains nothing: no runs are spent verifying it
    coh = next(c for c in g["candidates"] if c["effect"] == "cohesion")
    assert coh["identifiable"] and not coh["beats_baseline"] and "not verified" in coh["note"]
    assert "verify cohesion" not in g["runs"]["by_purpose"]


def test_one_angle_tells_no_cause(sc, tmp_path):
    """The study's physical data: one angle at one condition; every candidate is absorbed."""
    path = tmp_path / "one.csv"
    path.write_text("test,lift_speed_m_s,observable,replicate,value,unit,kind\n"
                    "repose,0.1,angle_image_deg,,20.42,deg,mean\nrepose,0.1,angle_image_deg,,1.48,%,cv_percent\n"
                    "repose,0.1,angle_image_deg,,5,,n\n")
    d = RigidDiagnosis(sc, read_physical(path), FakePool(tmp_path / "s", jobs=2), seeds=[1, 2, 3, 4], n_boot=0)
    g = d.run()
    assert g["cause"] is None and all(not c["identifiable"] for c in g["candidates"])
    assert any("every candidate is absorbed" in n for n in g["notes"])
    # the physical repeats scatter 0.30 deg, the stand-in's seeds 1 deg: the variance gap is measured
    v = g["variance"][0]
    assert v["physical_sd"] == pytest.approx(0.0148 * 20.42) and v["model_seed_sd"] == pytest.approx(1.0, rel=0.4)
    assert v["p"] == pytest.approx(variance_test(v["physical_sd"], 5, v["model_seed_sd"], v["model_dof"]))
    assert v["flagged"] == (v["p"] < 0.05)
    assert ("seed scatter of angle_image_deg@lift_speed_m_s=0.1" in g["where"]) == v["flagged"]


def test_pooled_variance_matches_a_hand_calculation():
    a = np.array([[1.0, 10.0], [3.0, np.nan], [2.0, 14.0]])
    b = np.array([[5.0, 1.0], [7.0, 3.0]])
    var, dof = pooled_variance([a, b])
    # row 0: SS 2 (about 2) + 2 (about 6), dof 2 + 1; row 1: SS 8 (about 12) + 2 (about 2), dof 1 + 1
    assert var.tolist() == pytest.approx([4.0 / 3.0, 5.0]) and dof.tolist() == [3, 2]


def test_variance_test_is_the_two_sided_f_test():
    # equal sds: F = 1, whose two-sided p on (10, 4) dof is 2 P(F < 1) (the median of F(10, 4) is above 1)
    assert variance_test(1.0, 5, 1.0, 10) == pytest.approx(2 * stats.f.cdf(1.0, 10, 4)) and \
        variance_test(1.0, 5, 1.0, 10) > 0.8
    p = variance_test(0.3, 5, 1.0, 20)
    assert p == pytest.approx(2 * stats.f.sf((1.0 / 0.3) ** 2, 20, 4))
    assert math.isnan(variance_test(0.3, 1, 1.0, 20))


def test_one_seed_is_refused(sc, tmp_path):
    data = read_physical(twin_csv(tmp_path / "t.csv", sc))
    with pytest.raises(DiagnosisError, match="at least 2 seeds"):
        RigidDiagnosis(sc, data, FakePool(tmp_path / "s"), seeds=[1])


def test_cli_rejects_seeds_for_the_bend_and_names_the_option(tmp_path):
    path = tmp_path / "b.csv"
    path.write_text("test,span_mm,observable,replicate,value,unit\nbend,40,peak_load_N,1,2.5,N\n"
                    "bend,40,peak_load_N,2,2.7,N\n")
    r = CliRunner().invoke(main, ["diagnose", "flexible", "--physical", str(path), "--seeds", "3",
                                  "--store", str(tmp_path / "s")])
    assert r.exit_code == 2 and "--seeds is for diagnose rigid" in r.output


class StandingPool(FakePool):
    """The stand-in, with every heap of seed 1000103 standing as a column."""

    def _one(self, sc, purpose, seed=1):
        out = super()._one(sc, purpose, seed)
        if seed % 100 == 3:
            out["observables"] = {**{k: math.nan for k in ALL}, "collapsed": 0.0}
        return out


def test_synth_rigid_pours_a_heap_per_replicate_and_leaves_standing_ones_out(tmp_path, monkeypatch):
    from barleydem.cli import synth as cli_synth

    pools = []

    def pool(store, jobs):
        pools.append(StandingPool(store, 2))
        return pools[-1]

    monkeypatch.setattr(cli_synth, "make_pool", pool)
    out = tmp_path / "heap.csv"
    r = CliRunner().invoke(main, ["synth", "rigid", "--effect", "cohesion=1e5", "--replicates", "3", "--out", str(out),
                                  "--store", str(tmp_path / "s")])
    assert r.exit_code == 0, r.output
    assert "2 of 6 twin heaps stood as columns" in r.output
    data = read_physical(out)
    obs = data.for_test("repose")
    # two conditions (the scenario's 0.1 m/s, the physical 0.05), 2 heaps each (the third stood)
    assert sorted({dict(o.condition)["lift_speed_m_s"] for o in obs}) == [0.05, 0.1]
    assert all(o.n == 2 for o in obs) and {o.observable for o in obs} == set(ALL)
    # each replicate is its own pour, far from the diagnosis's seeds 1, 2, ...; no noise by default
    truth = json.loads(out.read_text().splitlines()[1].split("twin truth: ", 1)[1])
    assert truth["heap_seeds"] == [[1010001, 1010002, 1010003], [1010101, 1010102, 1010103]]
    assert truth["noise_cv"] == 0.0 and truth["standing"] == 2
    sc0 = scenario.load("quick-rigid").with_params({"cohesion_ss_J_m3": 1e5})
    first = model(sc0.params, 1010001)["angle_image_deg"]
    assert any(o.observable == "angle_image_deg" and dict(o.condition)["lift_speed_m_s"] == 0.1
               and o.mean == pytest.approx((first + model(sc0.params, 1010002)["angle_image_deg"]) / 2) for o in obs)
    r = CliRunner().invoke(main, ["synth", "rigid", "--specimen-cv", "0.03", "--out", str(tmp_path / "x.csv")])
    assert r.exit_code == 2 and "--specimen-cv is for synth flexible" in r.output and not (tmp_path / "x.csv").exists()


class CohesiveColumnPool(FakePool):
    """The stand-in, with every cohesive column standing (as 48 stems with 1e5 J/m3 do on LIGGGHTS)."""

    def _one(self, sc, purpose, seed=1):
        out = super()._one(sc, purpose, seed)
        if sc.params.cohesion_ss_J_m3 > 0:
            out["observables"] = {**{k: math.nan for k in ALL}, "collapsed": 0.0}
        return out


def test_a_probe_whose_columns_stand_is_reported_as_such(sc, tmp_path):
    data = read_physical(twin_csv(tmp_path / "t.csv", sc, {"cohesion_ss_J_m3": 1e5}))
    d = RigidDiagnosis(sc, data, CohesiveColumnPool(tmp_path / "s", jobs=2), seeds=[1, 2, 3],
                       calibrate_at=[{"lift_speed_m_s": 0.1}], n_boot=0)
    g = d.run()
    coh = next(c for c in g["candidates"] if c["effect"] == "cohesion")
    assert not coh["fingerprint_resolved"] and coh["probe_standing"] == 6 == coh["probe_runs"]
    assert "6 of 6 runs stood as columns" in coh["note"] and g["standing_runs"] == 6
