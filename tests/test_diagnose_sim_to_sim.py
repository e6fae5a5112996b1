"""The rigid diagnosis as a sim-to-sim comparison: another model's simulated tables (the study's) as the
"physical" data, rows keyed by design point, nothing calibrated, the fidelity variants' modelling
choices as candidates (no engine: a noisy analytic stand-in; the real run is in docs/measurements.md).

The stand-in's angle rises with the stem-stem friction and rolling friction of each design point;
the rolling arm about the centre of mass adds a level and strengthens the rolling friction's effect
(more resistance to rolling, as the study's code), the shear modulus does nothing measurable.
"""
from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import test_diagnose_rigid

from barleydem import scenario
from barleydem.cli import main
from barleydem.diagnosis import effects as fx
from barleydem.diagnosis import gap
from barleydem.diagnosis.physical import read as read_physical
from barleydem.diagnosis.rigid import RigidDiagnosis
from barleydem.diagnosis.rows import DiagnosisError

DESIGN = ("restitution_ss", "friction_ss", "rolling_ss", "restitution_sw", "friction_sw", "rolling_sw")
#: the calibrated set and Plackett-Burman runs 12 and 2 (the rows of barleydem/data/study_repose_sim.csv)
POINTS = ((0.35, 0.63, 0.12, 0.35, 0.53, 0.2), (0.2, 0.5, 0.05, 0.2, 0.4, 0.1), (0.2, 0.9, 0.3, 0.2, 0.8, 0.3))


def angle(p, seed: int) -> float:
    key = json.dumps([seed, [getattr(p, k) for k in DESIGN], p.rolling_arm, p.shear_modulus_Pa])
    rng = np.random.default_rng(int(hashlib.sha256(key.encode()).hexdigest()[:8], 16))
    com = p.rolling_arm == "centre_of_mass"
    return (20.0 + 10.0 * (p.friction_ss - 0.63) + (30.0 if com else 12.0) * (p.rolling_ss - 0.12)
            + 4.0 * (p.friction_sw - 0.53) + (-3.0 if com else 0.0) + rng.normal(0, 0.8))


class FakePool(test_diagnose_rigid.FakePool):
    @staticmethod
    def observe(params, seed: int) -> dict[str, float]:
        a = angle(params, seed)
        return {"angle_profile_deg": a, "angle_image_deg": a + 5, "collapsed": 1.0}


@pytest.fixture(scope="module")
def soft():
    """quick-rigid: 1 MPa stems (the shear modulus candidate's probe is the study's 3.87 MPa)."""
    sc = scenario.load("quick-rigid")
    assert sc.params.shear_modulus_Pa == 1.0e6
    return sc


def tables_csv(path, sc, truth_over, n_runs=(5, 1, 1), sd=0.55):
    """The other model's table: one mean per design point (its own runs, seeds far from the diagnosis's)."""
    truth = sc.with_params(truth_over)
    lines = ["test," + ",".join(DESIGN) + ",observable,replicate,value,unit,kind"]
    for pt, n in zip(POINTS, n_runs):
        p = truth.with_params(dict(zip(DESIGN, pt))).params
        mean = float(np.mean([angle(p, 50_000 + r) for r in range(n)]))
        cond = ",".join(repr(v) for v in pt)
        lines += [f"repose,{cond},angle_profile_deg,,{mean!r},deg,mean", f"repose,{cond},angle_profile_deg,,{sd},deg,sd",
                  f"repose,{cond},angle_profile_deg,,{n},,n"]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_packaged_study_table_reads_as_three_design_points():
    from importlib import resources

    data = read_physical(resources.files("barleydem") / "data" / "study_repose_sim.csv")
    obs = data.for_test("repose")
    assert [o.mean for o in obs] == [20.58, 18.13, 26.52] and [o.n for o in obs] == [5, 1, 1]
    assert all(o.sd == 0.55 and o.observable == "angle_profile_deg" for o in obs)
    assert [tuple(dict(o.condition)[k] for k in DESIGN) for o in obs] == list(POINTS)


def test_the_study_rolling_arm_is_named_when_the_tables_came_from_it(soft, tmp_path):
    data = read_physical(tables_csv(tmp_path / "tables.csv", soft, {"rolling_arm": "centre_of_mass"}))
    d = RigidDiagnosis(soft, data, FakePool(tmp_path / "store", jobs=2), candidates=["rolling_arm", "shear_modulus"],
                       calibrated=[], seeds=list(range(1, 7)), n_boot=40)
    g = d.run()
    # nothing is calibrated: the baseline is the model at the other model's own parameters
    assert g["baseline"]["params"] == {} and d.params == []
    # the design point equal to the scenario's values is the calibration condition, the corners held out
    assert d.cal == [0] and len(d.conds) == 3
    assert g["cause"] == "rolling_arm"
    c = {x["effect"]: x for x in g["candidates"]}
    assert c["rolling_arm"]["held_out_gap"] and c["rolling_arm"]["shrinkage"] >= 0.7
    # the stand-in's shear modulus does nothing: its fingerprint is the seeds' noise
    assert not c["shear_modulus"]["fingerprint_resolved"]
    # a binary effect's verification is its probe: the surrogate's 3 points x 3 conditions x 6 seeds,
    # and no verification runs beyond them except the shear modulus's (not verified: not resolved)
    assert g["runs"]["by_purpose"]["surrogate (anchor, slopes, fingerprints)"] == 54
    from barleydem.diagnosis.report import write_report

    text = write_report(g, tmp_path / "out").read_text()
    assert "Calibrated: nothing (the model at the data's own parameters)" in text


def test_tables_of_the_same_model_name_no_cause(soft, tmp_path):
    data = read_physical(tables_csv(tmp_path / "tables.csv", soft, {}))
    g = RigidDiagnosis(soft, data, FakePool(tmp_path / "store", jobs=2), candidates=["rolling_arm"], calibrated=[],
                       seeds=list(range(1, 7)), n_boot=0).run()
    assert g["cause"] is None


def test_a_parameter_set_by_the_design_conditions_cannot_be_calibrated(soft, tmp_path):
    data = read_physical(tables_csv(tmp_path / "tables.csv", soft, {}))
    with pytest.raises(DiagnosisError, match="friction_ss is set by the conditions.*--calibrate none"):
        RigidDiagnosis(soft, data, FakePool(tmp_path / "s"), candidates=["rolling_arm"], seeds=[1, 2])


def test_a_probe_equal_to_the_scenarios_value_is_refused(tmp_path):
    sc = scenario.load("paper-rigid")  # the study's 3.87 MPa: the shear modulus probe is no change
    data = read_physical(tables_csv(tmp_path / "tables.csv", sc, {}))
    with pytest.raises(DiagnosisError, match="shear_modulus's probe 3.87e\\+06 Pa is the value"):
        RigidDiagnosis(sc, data, FakePool(tmp_path / "s"), candidates=["shear_modulus"], calibrated=[], seeds=[1, 2])


def test_the_modelling_choices_are_candidates_only_by_name():
    assert [e.name for e in fx.candidates("repose")] == ["cohesion", "curvature", "length_spread"]
    arm = fx.get("rolling_arm", "repose")
    assert arm.kind == "binary" and arm.param_value(1.0) == "centre_of_mass" and arm.param_value(0.0) == "contact_radius"
    assert fx.get("shear_modulus", "repose").param_value(3.87e6) == 3.87e6


def test_a_fit_with_nothing_to_fit_is_the_model_as_it_stands():
    sur = gap.Surrogate(np.array([1.0, 2.0]), np.zeros(0), np.zeros((2, 0)), {})
    f = gap.fit(sur, np.array([2.0, 2.0]), np.array([0.5, 1.0]))
    assert f.u.size == 0 and f.k == 0 and f.chi2 == pytest.approx(4.0) and f.success


def test_cli_calibrate_none_and_first_seed_are_for_the_rigid_diagnosis(tmp_path):
    runner = CliRunner()
    r = runner.invoke(main, ["diagnose", "flexible", "--physical", str(tmp_path / "x.csv"), "--calibrate", "none"])
    assert r.exit_code == 2  # the file is missing too; click names the first problem
    data = tmp_path / "bend.csv"
    data.write_text("test,span_mm,observable,replicate,value\nbend,40,peak_load_N,1,2.4\nbend,40,peak_load_N,2,2.6\n")
    r = runner.invoke(main, ["diagnose", "flexible", "--physical", str(data), "--calibrate", "none"])
    assert r.exit_code == 2 and "--calibrate none is for diagnose rigid" in r.output
    r = runner.invoke(main, ["diagnose", "flexible", "--physical", str(data), "--first-seed", "3001"])
    assert r.exit_code == 2 and "--first-seed is for diagnose rigid" in r.output


def test_first_seed_sets_the_diagnosis_seeds():
    from barleydem.cli.diagnose import _seeds

    sc = scenario.load("quick-rigid")
    assert _seeds(sc, None, 1) is None
    assert _seeds(sc, 8, 3001) == list(range(3001, 3009))
    assert _seeds(sc, None, 3001) == [3001 + i for i in range(int(sc.calibration.replicates))]
    assert math.isfinite(float(sc.params.shear_modulus_Pa))
