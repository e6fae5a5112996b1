"""The diagnosis pipeline on an analytic stand-in for the bend model (no engine; the real twins run
behind ``make diagnose-twin-tiny`` and benchmarks/gap_twins.py).

The stand-in (:mod:`barleydem.diagnosis.standin`) has the structure the diagnosis relies on and
nothing more: stiffness ~ x7 / span^3, peak ~ x9 / span, travel and energy from both; tool friction
and the bow act on the peak, the travel and the energy with a span dependence the parameters cannot
copy; the solid core scales stiffness and peak only (so recalibration absorbs it exactly: not
identifiable).
"""
from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from barleydem import scenario
from barleydem.cli import main
from barleydem.diagnosis.flexible import Diagnosis
from barleydem.diagnosis.physical import read as read_physical
from barleydem.diagnosis.runs import RunPool
from barleydem.diagnosis.standin import model  # the stand-in (tests here swap it by monkeypatching)

CONDS = (30.0, 22.0, 34.0)


class FakePool(RunPool):
    def _one(self, sc, purpose):
        rid = hashlib.sha256(json.dumps(sc.params.__dict__, sort_keys=True, default=str).encode()).hexdigest()[:16]
        with self._lock:
            self.log.fresh += 1
            self.log.by_purpose[purpose] = self.log.by_purpose.get(purpose, 0) + 1
        return {"observables": model(sc.params), "run_id": rid, "run_dir": str(self.store / rid), "cached": False}


def twin_csv(path, sc, effect=None, cv=0.02, n=5, seed=3):
    rng = np.random.default_rng(seed)
    truth = sc.with_params({"normal_stiffness_N_m3": 3.0e12, "normal_strength_Pa": 0.9e8})
    if effect:
        truth = truth.with_params(effect)
    lines = ["test,span_mm,observable,replicate,value,unit"]
    for span in CONDS:
        obs = model(truth.with_params({"span_mm": span}).params)
        for name in ("stiffness_N_per_m", "slope_20_60_N_per_m", "peak_load_N", "disp_at_peak_mm",
                     "energy_to_peak_mJ"):
            for r in range(n):
                lines.append(f"bend,{span},{name},{r + 1},{obs[name] * math.exp(cv * rng.standard_normal())!r},")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def sc():
    return scenario.load("diagnose-flexible")


def diagnose(sc, tmp_path, effect=None, **kw):
    data = read_physical(twin_csv(tmp_path / "twin.csv", sc, effect, **kw))
    d = Diagnosis(sc, data, FakePool(tmp_path / "store", jobs=2), n_boot=60)
    return d.run()


def test_withheld_bow_is_named_recovered_and_shrinks_the_held_out_gap(sc, tmp_path):
    g = diagnose(sc, tmp_path, {"initial_bow_mm": -2.5})
    assert g["cause"] == "initial_bow" and g["verdict_kind"] == "effect" and g["verdict_effects"] == ["initial_bow"]
    assert g["fitted_value"] == pytest.approx(-2.5, rel=0.25)
    # the magnitude's t interval holds the truth and excludes "none" (0 mm)
    iv = g["fitted_interval"]
    assert iv[0] < -2.5 < iv[1] < 0.0
    assert g["held_out_gap"] is True and g["shrinkage_note"] is None
    assert g["shrinkage"] > 0.7 and g["shrinkage_interval"][0] > 0.0
    assert g["verdict"].startswith("effect: initial_bow")
    # what remains after the bow: the chi-square of the candidate's own held-out z, said in the verdict
    won = next(c for c in g["candidates"] if c["effect"] == "initial_bow")
    za = [z for z, o in zip(won["z"], g["observables"]) if not o["calibration"]]
    assert won["gap_after_chi2"] == pytest.approx(sum(z * z for z in za))
    assert g["gap_after_p"] == won["gap_after_p"] and g["remaining_within_noise"] == (won["gap_after_p"] > 0.05)
    # the other continuous candidate is not admissible, and the record says why
    fr = next(c for c in g["candidates"] if c["effect"] == "tool_friction")
    assert fr["not_admissible_because"] and won["not_admissible_because"] == []
    # the candidates compared pairwise over every row, the bow far ahead of friction
    assert g["pairwise_delta_T"]["initial_bow|tool_friction"] < -6.0
    assert any(w.startswith("peak_load_N@") or w.startswith("disp_at_peak_mm@") for w in g["where"])
    solid = next(c for c in g["candidates"] if c["effect"] == "solid_core")
    assert not solid["identifiable"] and solid["r"] < 1e-6 and "not identifiable" in solid["note"]
    assert "solid_core" in g["not_identifiable"]
    # the calibration condition is span 30 (the scenario's); every number comes from "runs"
    assert g["calibration_condition"] == {"span_mm": 30.0}
    assert g["runs"]["by_purpose"]["jacobian"] == 2 * len(CONDS)


def test_withheld_friction_is_named(sc, tmp_path):
    # friction hides mostly behind x9 (the peak); only its travel signature names it: low noise here
    g = diagnose(sc, tmp_path, {"friction_sw": 0.25}, cv=0.005)
    assert g["cause"] == "tool_friction"
    assert g["fitted_value"] == pytest.approx(0.25, rel=0.25)


def test_null_twin_names_no_cause(sc, tmp_path):
    g = diagnose(sc, tmp_path, None)
    assert g["cause"] is None and g["fitted_value"] is None
    assert g["verdict_kind"] == "no_gap" and g["verdict"].startswith("no gap")
    assert not g["where"]
    # a candidate recalibrated on null data has no held-out gap to shrink, and the record says so
    tried = [c for c in g["candidates"] if c["gap_before"] is not None]
    assert tried and all(c["held_out_gap"] is False and "no held-out gap" in c["shrinkage_note"] for c in tried)
    base = g["baseline"]["params"]
    assert base["normal_stiffness_N_m3"] == pytest.approx(3.0e12, rel=0.05)
    assert base["normal_strength_Pa"] == pytest.approx(0.9e8, rel=0.05)


def test_absorbed_solid_core_is_reported_not_identifiable_not_guessed(sc, tmp_path):
    g = diagnose(sc, tmp_path, {"section": "solid"})
    assert g["cause"] is None and "not identifiable from these data: solid_core" in g["verdict"]


def test_one_observable_at_one_condition_cannot_name_anything(sc, tmp_path):
    p = tmp_path / "one.csv"
    p.write_text("test,span_mm,observable,replicate,value\n" + "".join(
        f"bend,30,peak_load_N,{i},{v}\n" for i, v in enumerate([2.41, 2.52, 2.63, 2.73, 2.81], 1)))
    d = Diagnosis(sc, read_physical(p), FakePool(tmp_path / "s1", jobs=1), n_boot=10)
    g = d.run()
    assert g["cause"] is None and set(g["not_identifiable"]) == {"tool_friction", "initial_bow", "solid_core"}
    assert any("no held-out condition" in n for n in g["notes"])
    assert any("variance gap" in n for n in g["notes"])
    assert g["observables"][0]["z"] == pytest.approx(0.0, abs=0.05)


def test_cli_errors_exit_2_with_the_file_row_and_column(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("test,span_mm,observable,replicate,value\nbend,30,peak_load_N,1,2.4\nbend,30,peak_load_N,2,x\n")
    r = CliRunner().invoke(main, ["diagnose", "flexible", "--scenario", "diagnose-flexible", "--physical", str(bad),
                                  "--store", str(tmp_path / "s")])
    assert r.exit_code == 2 and "bad.csv: row 3: column 'value'" in r.output
    good = twin_csv(tmp_path / "g.csv", scenario.load("diagnose-flexible"))
    r = CliRunner().invoke(main, ["diagnose", "flexible", "--scenario", "diagnose-flexible", "--physical", str(good),
                                  "--candidates", "tool_friction,glue", "--store", str(tmp_path / "s")])
    assert r.exit_code == 2 and "glue" in r.output and "known: initial_bow, solid_core, tool_friction" in r.output
    r = CliRunner().invoke(main, ["diagnose", "rigid", "--physical", str(good), "--store", str(tmp_path / "s")])
    assert r.exit_code == 2 and "g.csv: no repose observations" in r.output
    r = CliRunner().invoke(main, ["diagnose", "flexible", "--scenario", "diagnose-flexible", "--physical", str(good),
                                  "--calibrate-at", "span_mm=50", "--store", str(tmp_path / "s")])
    assert r.exit_code == 2 and "no observations at that condition" in r.output
    r = CliRunner().invoke(main, ["synth", "flexible", "--effect", "initial_bow=20", "--out", str(tmp_path / "t.csv")])
    assert r.exit_code == 2 and "out of range" in r.output and not (tmp_path / "t.csv").exists()
    r = CliRunner().invoke(main, ["synth", "flexible", "--condition", "speed=3", "--out", str(tmp_path / "t.csv")])
    assert r.exit_code == 2 and "not a condition" in r.output


def test_two_calibration_conditions_leave_one_held_out(sc, tmp_path):
    data = read_physical(twin_csv(tmp_path / "twin.csv", sc, {"initial_bow_mm": -2.5}))
    d = Diagnosis(sc, data, FakePool(tmp_path / "store", jobs=2), n_boot=20,
                  calibrate_at=[{"span_mm": 30.0}, {"span_mm": 22.0}])
    g = d.run()
    assert g["calibration_conditions"] == [{"span_mm": 30.0}, {"span_mm": 22.0}]
    held = [o for o in g["observables"] if not o["calibration"]]
    assert held and all(o["condition"] == {"span_mm": 34.0} for o in held)
    assert g["cause"] == "initial_bow" and g["baseline"]["n_cal"] == 10


def test_gap_json_has_the_issue_keys_and_a_report(sc, tmp_path):
    from barleydem.diagnosis import report as gap_report

    g = diagnose(sc, tmp_path, {"initial_bow_mm": -2.5})
    path = gap_report.write_gap(g, tmp_path / "out")
    d = json.loads(path.read_text())
    for k in ("test", "observables", "where", "candidates", "cause", "fitted_value", "shrinkage", "runs", "wall_s"):
        assert k in d, k
    for k in ("name", "condition", "physical_mean", "sim_mean", "z", "implausibility", "flagged"):
        assert k in d["observables"][0], k
    for k in ("effect", "identifiable", "score", "delta_bic", "fitted_value", "gap_before", "gap_after", "shrinkage"):
        assert k in d["candidates"][0], k
    rep = gap_report.write_report(d, tmp_path / "out")
    text = rep.read_text()
    assert "tool_friction is not the verdict's effect: " in text
    assert "effect: initial_bow" in text and (tmp_path / "out" / "report" / "discrepancy.png").stat().st_size > 0
    assert (tmp_path / "out" / "report" / "candidates.png").is_file()


class FailingPool(FakePool):
    """Hollow-stem runs whose peak would exceed 7.5 N fail, as the real hollow lattice's spheres tunnel
    through a tool at such loads (the solid section spreads the contact and does not)."""

    def _one(self, sc, purpose):
        from barleydem.diagnosis.runs import RunFailed

        out = super()._one(sc, purpose)
        if sc.params.section == "hollow" and out["observables"]["peak_load_N"] > 7.5:
            raise RunFailed(f"{out['run_dir']}: ResultError: spheres passed through a tool")
        return out


def test_a_failed_held_out_run_is_data_not_a_crash(sc, tmp_path):
    # the solid twin's loads are ~1.7x: the baseline recalibrated to them fails at the short span
    data = read_physical(twin_csv(tmp_path / "twin.csv", sc, {"section": "solid"}))
    g = Diagnosis(sc, data, FailingPool(tmp_path / "store", jobs=2), n_boot=20).run()
    failed = [o for o in g["observables"] if o["model_failed"]]
    assert failed and all(o["condition"] == {"span_mm": 22.0} and o["flagged"] for o in failed)
    assert g["failed_runs"] and any("failed" in n for n in g["notes"])
    assert g["cause"] is None  # solid_core is absorbed (not identifiable) in this stand-in
    from barleydem.diagnosis import report as gap_report

    # the report draws the curves it has (a failed run has no folder); it failed on None before the fix
    assert gap_report.write_report(gap_report._clean(g), tmp_path / "out").is_file()


def test_resolution_variance_by_hand():
    from barleydem.diagnosis.resolution import resolution_variance

    r = [np.array([0.02, 0.0, np.nan]), np.array([-0.04, 0.0, np.nan])]
    v = resolution_variance(r, 3)
    # each residual is the difference of two runs' jumps: mean(r^2) / 2
    assert v == pytest.approx([(0.02 ** 2 + 0.04 ** 2) / 2 / 2, 0.0, 0.0])
    assert resolution_variance([], 2).tolist() == [0.0, 0.0]


def jumpy(p) -> dict[str, float]:
    """The stand-in with the real stem's flaw: the travel and energy at the peak jump by up to 4 %
    with any parameter change (which bond breaks first), while the elastic slopes stay smooth."""
    out = model(p)
    key = json.dumps([round(p.normal_stiffness_N_m3, -6), round(p.normal_strength_Pa, 0), p.span_mm,
                      p.friction_sw, p.initial_bow_mm, p.section])
    j = 0.04 * (2 * int(hashlib.sha256(key.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF - 1)
    out["disp_at_peak_mm"] *= 1 + j
    out["energy_to_peak_mJ"] *= 1 + j
    return out


class JumpyPool(FakePool):
    def _one(self, sc, purpose):
        res = super()._one(sc, purpose)
        res["observables"] = jumpy(sc.params)
        return res


def test_a_jumpy_observable_is_weighed_by_the_models_resolution(sc, tmp_path):
    """The resolution runs measure the jumps (travel and energy) and leave the smooth slopes at 0;
    the jumps enter sigma as simulation variance, so the null twin of the jumpy model names no cause."""
    data = read_physical(twin_csv(tmp_path / "twin.csv", sc, None))
    g = Diagnosis(sc, data, JumpyPool(tmp_path / "store", jobs=2), n_boot=20).run()
    var_sim = {o["label"]: o["sigma_components"]["var_sim"] for o in g["observables"]}
    assert all(v < 1e-12 for k, v in var_sim.items() if k.startswith(("stiffness", "slope", "peak")))
    jumps = [v for k, v in var_sim.items() if k.startswith(("disp_at_peak", "energy"))]
    assert jumps and all(1e-5 < v < 0.04 ** 2 for v in jumps)
    assert g["runs"]["by_purpose"]["resolution"] == 4 * len(CONDS)
    assert g["cause"] is None, g["verdict"]
    assert any("resolution" in n for n in g["notes"])
    # the baseline's own slopes are trusted where its runs lie on a plane (the smooth rows), not where
    # +-4 % jumps swamp a 2 % step (their standard error ~0.6 > SLOPE_SE_MAX): those keep the anchor's,
    # but for the chance (~1 in 6) that a 2-degree-of-freedom scatter looks small
    own = set(g["baseline"]["own_slope_rows"])
    assert own and all(o["label"] in own for o in g["observables"] if o["name"].startswith(("stiffness", "slope")))
    rough = [o["label"] for o in g["observables"] if o["name"].startswith(("disp_at_peak", "energy"))]
    assert len(rough) == 6 and sum(r in own for r in rough) <= 2


class EffectJumpyPool(FakePool):
    """The stand-in whose stem with an effect switched on (a bow, other tool friction) breaks its bonds
    in a parameter-dependent order: its peak, travel and energy jump by up to 1 %; the scenario's stem
    is smooth."""

    def _one(self, sc, purpose):
        res = super()._one(sc, purpose)
        if sc.params.initial_bow_mm != 0.0 or sc.params.friction_sw != 0.6:
            obs = dict(res["observables"])
            key = json.dumps([round(sc.params.normal_stiffness_N_m3, -6), round(sc.params.normal_strength_Pa, 0),
                              sc.params.span_mm, round(sc.params.initial_bow_mm, 6), round(sc.params.friction_sw, 6)])
            j = 0.01 * (2 * int(hashlib.sha256(key.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF - 1)
            for k in ("peak_load_N", "disp_at_peak_mm", "energy_to_peak_mJ"):
                obs[k] *= 1 + j
            res["observables"] = obs
        return res


def test_each_judged_model_has_its_own_resolution(sc, tmp_path):
    """The anchor's resolution (the scenario's stem: smooth) weighs the fits; the baseline and the named
    cause are each judged with the resolution measured at their own calibrated point, so the jumps of
    the stem with the effect enter its sigma (they did not before: every model had the anchor's 0)."""
    data = read_physical(twin_csv(tmp_path / "twin.csv", sc, {"initial_bow_mm": -2.5}))
    g = Diagnosis(sc, data, EffectJumpyPool(tmp_path / "store", jobs=2), n_boot=20).run()
    by = g["runs"]["by_purpose"]
    assert by["resolution"] == by["resolution baseline"] == 4 * len(CONDS)
    assert g["cause"] in ("initial_bow", "tool_friction"), g["verdict"]
    won = next(c for c in g["candidates"] if c["effect"] == g["cause"])
    assert by[f"resolution {won['effect']}"] == 4 * len(CONDS)
    own = won["resolution_sd_own"]
    # uniform jumps of +-1 %: sd 0.58 %; four runs estimate it within a factor ~2.5
    assert all(0.0015 < own[k] < 0.015 for k in own if k.startswith(("peak", "disp_at_peak", "energy")))
    assert all(own[k] < 1e-6 for k in own if k.startswith(("stiffness", "slope")))
    # the baseline (the scenario's stem) keeps a smooth resolution of its own
    assert all(o["sigma_components"]["var_sim"] < 1e-10 for o in g["observables"])
    # its held-out gap is read with its own sigma (wider than the baseline's), the other number beside it
    assert won["shrinkage"] >= won["shrinkage_same_sigma"] - 1e-9
    # each judged model's values are the local mean of its verified run and its 4 resolution runs
    assert won["local_mean"]["runs"] == [5] * len(won["sim"]) and "params_verified" in won
    assert g["baseline"]["local_mean"]["runs"] == [5] * len(g["observables"])
    assert any("local mean" in n for n in g["notes"])
    # candidates that do not beat the baseline are not given resolution runs
    assert all(f"resolution {c['effect']}" not in by for c in g["candidates"] if not c["beats_baseline"])


def test_local_fit_by_hand():
    """The plane through a centre run and a centred 2x2 pattern at +-h: slopes from the pattern alone,
    the centre's jump b shared out as b / 5 in the mean, and the slopes' standard error from the
    scatter (RSS 0.8 b^2 on 2 degrees of freedom, over sum d^2 = 4 h^2)."""
    from barleydem.diagnosis.resolution import local_fit

    h, b = 0.02, 0.01
    steps = [h * np.array(s) for s in ((1, 1), (-1, 1), (1, -1), (-1, -1))]
    g = np.array([0.7, 1.5])
    values = [np.array([0.3 + g @ d, 2.0]) for d in steps]        # row 2 does not move at all
    centre = np.array([0.3 + b, 2.0])
    mean, slopes, se = local_fit(centre, values, steps)
    assert mean == pytest.approx([0.3 + b / 5, 2.0])
    assert slopes[0] == pytest.approx(g) and slopes[1] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert se[0] == pytest.approx([math.sqrt(0.4 * b * b / (4 * h * h))] * 2) and se[1] == pytest.approx([0, 0], abs=1e-9)
    # a floor on the scatter (the anchor's resolution) bounds the standard errors from below
    _, _, se_f = local_fit(centre, values, steps, sd_floor=np.array([0.05, 0.05]))
    assert se_f == pytest.approx(np.full((2, 2), 0.05 / (2 * h)))
    # one failed run leaves 1 degree of freedom; two leave none, and a failed centre nothing (NaN)
    values[0] = np.array([np.nan, 2.0])
    m1, s1, e1 = local_fit(centre, values, steps)
    assert np.isfinite(m1).all() and np.isfinite(e1).all()
    values[1] = np.array([np.nan, 2.0])
    m2, s2, e2 = local_fit(centre, values, steps)
    assert np.isnan(m2[0]) and np.isnan(s2[0]).all() and np.isnan(e2[0]).all() and m2[1] == pytest.approx(2.0)
    assert np.isnan(local_fit(np.array([np.nan, 2.0]), values, steps)[0][0])


def test_local_mean_step_removes_the_verified_runs_lean_toward_the_data():
    """By hand, on a linear model: the verified run sits where a jump (b) at the calibration rows
    exactly hides its parameter error (the run matches the data: the winner's curse of keeping the run
    nearest the data); the four resolution runs around it are smooth.  The local mean of five runs
    carries b / 5, so one least-squares step leaves 1/5 of the parameter error, and the held-out rows
    (no jump) are predicted at the stepped point by the model's own slopes."""
    from barleydem.diagnosis import gap
    from barleydem.diagnosis.resolution import local_fit

    J = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, -1.0], [0.5, 1.5]])
    a = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    ci, hi = np.array([0, 1, 2]), np.array([3, 4])
    u_true, u_v = np.array([0.05, -0.02]), np.array([0.08, -0.04])
    smooth = lambda u: a + J @ u  # noqa: E731
    b = np.zeros(5)
    b[ci] = J[ci] @ (u_true - u_v)
    f_run = smooth(u_v) + b
    steps = [0.02 * np.array(s) for s in ((1, 1), (-1, 1), (1, -1), (-1, -1))]
    fbar, J_own, _ = local_fit(f_run, [smooth(u_v + d) for d in steps], steps)
    assert J_own == pytest.approx(J)
    d = Diagnosis.__new__(Diagnosis)
    d.cal_idx, d.held_idx, d.params = ci, hi, ["x7", "x9"]
    d.y = smooth(u_true)
    d.s_obs = np.full(5, 1e-3)
    d.u0 = np.zeros(2)
    d.bounds = (np.full(2, -1.0), np.full(2, 1.0))
    # the anchor's slopes are wrong here (x2 on x9): the model's own slopes are the ones used
    sur = gap.Surrogate(smooth(u_v), u_v.copy(), J * np.array([1.0, 2.0]))
    res = {"f": f_run.copy(), "fit": gap.Fit(u_v.copy(), None, 0.0, np.zeros(3), 2, 3, True), "m": None,
           "sur_cal": sur.rows(ci).reanchored(u_v, f_run[ci]), "J_own": J_own}
    assert np.allclose(f_run[ci], d.y[ci])  # the verified run matches the data at the wrong point
    d.local_mean_step(res, sur, None, fbar, [5] * 5)
    err = np.asarray(res["fit"].u) - u_true
    assert np.allclose(err, (u_v - u_true) / 5, atol=1e-5)
    assert np.allclose(res["f"][hi], smooth(u_true + (u_v - u_true) / 5)[hi], atol=1e-5)
    assert res["verified"]["u"] == pytest.approx(u_v.tolist()) and np.allclose(res["verified"]["f"], f_run)
    assert res["local_mean"]["runs"] == [5] * 5 and not res["local_mean"]["at_step_bound"]
    # runs that agree (a smooth model) get no step at all, whatever the slopes
    res_s = {**res, "f": smooth(u_v), "fit": gap.Fit(u_v.copy(), None, 0.0, np.zeros(3), 2, 3, True)}
    d.local_mean_step(res_s, sur, None, smooth(u_v), [5] * 5)
    assert np.asarray(res_s["fit"].u) == pytest.approx(u_v, abs=1e-9)
    # a calibration row without a finite mean leaves the model as verified
    res2 = {**res, "fit": gap.Fit(u_v.copy(), None, 0.0, np.zeros(3), 2, 3, True)}
    res2.pop("verified")
    f_nan = fbar.copy()
    f_nan[0] = np.nan
    d.local_mean_step(res2, sur, None, f_nan, [4] + [5] * 4)
    assert "verified" not in res2 and np.asarray(res2["fit"].u) == pytest.approx(u_v)


def test_parameter_uncertainty_is_propagated_with_the_models_own_slopes():
    """var_param = J_h Cov(u) J_h^T with Cov(u) = (J_c^T W J_c + I / prior^2)^-1, both J from the
    judged model's own plane (J_own), not the anchor's: here the anchor says x9 moves the calibration
    rows three times as much as it does (the hollow stem's peaks against the solid one's), which pins
    x9 too tightly and understates its share of the held-out uncertainty."""
    from dataclasses import replace

    from barleydem.diagnosis import gap
    from barleydem.diagnosis.options import DEFAULTS

    J = np.array([[1.0, 0.0], [0.0, 0.3], [1.0, 0.2], [2.0, -1.0], [0.5, 1.5]])
    ci, hi = np.array([0, 1, 2]), np.array([3, 4])
    d = Diagnosis.__new__(Diagnosis)
    d.cal_idx, d.held_idx, d.rows = ci, hi, [None] * 5
    d.var_obs = np.full(5, 0.01 ** 2)
    d.var_res = np.zeros(5)
    J_anchor = J.copy()
    J_anchor[ci, 1] *= 3.0
    sur = gap.Surrogate(np.zeros(5), np.zeros(2), J_anchor)
    res = {"miss": np.zeros(3), "var_res": np.zeros(5), "J_own": J}
    Jc = J[ci] / 0.01
    cov = np.linalg.inv(Jc.T @ Jc + np.eye(2) / DEFAULTS.prior_sd ** 2)
    want = np.einsum("ij,jk,ik->i", J[hi], cov, J[hi])
    got = d.sigmas(res, sur)["var_param"]
    assert got[hi] == pytest.approx(want) and np.all(got[ci] == 0.0)
    d.opts = replace(DEFAULTS, own_slopes=False)
    anchor = d.sigmas(res, sur)["var_param"]
    assert anchor[4] < 0.5 * want[1]   # the anchor's slopes understate x9's share there


def _synth(tmp_path, monkeypatch, name, *extra):
    """``barleydem synth flexible`` on the stand-in; the CSV's rows and the pool that ran them."""
    from barleydem.cli import synth as cli_synth

    pools = []

    def fake_pool(store, jobs):
        pools.append(FakePool(store, jobs or 1))
        return pools[-1]

    monkeypatch.setattr(cli_synth, "make_pool", fake_pool)
    out = tmp_path / f"{name}.csv"
    r = CliRunner().invoke(main, ["synth", "flexible", "--scenario", "diagnose-flexible", "--store",
                                  str(tmp_path / name), "--set", "normal_stiffness_N_m3=3e12",
                                  "--condition", "span_mm=30", "--condition", "span_mm=22", *extra,
                                  "--out", str(out)])
    assert r.exit_code == 0, r.output
    truth = json.loads(next(ln for ln in out.read_text().splitlines() if ln.startswith("# twin truth:"))
                       .split(":", 1)[1])
    return read_physical(out), pools[0], truth


def test_synth_specimens_are_one_stem_per_replicate_and_condition(tmp_path, monkeypatch):
    sc = scenario.load("diagnose-flexible")
    same, pool0, _ = _synth(tmp_path, monkeypatch, "same", "--noise-cv", "0")
    assert pool0.log.fresh == 2  # one deterministic stem per condition
    spec, pool, truth = _synth(tmp_path, monkeypatch, "spec", "--noise-cv", "0", "--specimen-cv", "0.05")
    assert pool.log.fresh == 2 * 5 and truth["specimen_cv"] == 0.05 and len(truth["runs"]) == 2
    draws = np.log([[s[f.param] / (3e12 if f.param == "normal_stiffness_N_m3" else getattr(sc.params, f.param))
                     for f in sc.factors] for per in truth["specimens"] for s in per])
    assert draws.shape == (10, 2) and 0.02 < draws.std() < 0.09 and abs(draws.mean()) < 0.05

    def values(data, span):
        return sorted(v for o in data.observations
                      if o.observable == "peak_load_N" and dict(o.condition).get("span_mm") == span for v in o.values)

    for span in (30.0, 22.0):
        a, b = values(same, span), values(spec, span)
        assert len(a) == len(b) == 5 and max(a) == min(a)  # no noise, no specimens: five equal copies
        # the stand-in's peak ~ x9: the specimens' spread is their strengths' (peak_k / peak_truth = x9_k / x9)
        want = sorted(a[0] * s["normal_strength_Pa"] / 1e8 for s in truth["specimens"][0 if span == 30.0 else 1])
        assert b == pytest.approx(want, rel=1e-9) and np.std(np.log(b)) > 0.01


def test_synth_specimens_leave_the_noise_draws_as_they_were(tmp_path, monkeypatch):
    plain, _, _ = _synth(tmp_path, monkeypatch, "plain")
    tiny, _, _ = _synth(tmp_path, monkeypatch, "tiny", "--specimen-cv", "1e-9")
    key = [(o.observable, o.condition, o.replicates) for o in plain.observations]
    assert len(key) >= 10 and key == [(o.observable, o.condition, o.replicates) for o in tiny.observations]
    flat = [v for o in plain.observations for v in o.values]
    assert [v for o in tiny.observations for v in o.values] == pytest.approx(flat, rel=1e-6)


def test_synth_correlates_the_noise_of_one_curve(tmp_path, monkeypatch):
    """--curve-rho: the observables of one replicate curve share part of their noise (one specimen, one
    reduction); without it they are independent, and the draws are the ones synth made before."""
    def corr(data):
        by = {}
        for o in data.observations:
            if dict(o.condition).get("span_mm") == 30.0:
                by[o.observable] = dict(zip(o.replicates, np.log(o.values)))
        ids = sorted(by["peak_load_N"])
        a = np.array([by["peak_load_N"][i] for i in ids])
        b = np.array([by["stiffness_N_per_m"][i] for i in ids])
        return float(np.corrcoef(a, b)[0, 1])

    plain, _, _ = _synth(tmp_path, monkeypatch, "r0", "--replicates", "60", "--noise-cv", "0.05")
    same, _, _ = _synth(tmp_path, monkeypatch, "r00", "--replicates", "60", "--noise-cv", "0.05", "--curve-rho", "0")
    rho, _, truth = _synth(tmp_path, monkeypatch, "r9", "--replicates", "60", "--noise-cv", "0.05",
                           "--curve-rho", "0.9")
    assert [v for o in same.observations for v in o.values] == [v for o in plain.observations for v in o.values]
    assert abs(corr(plain)) < 0.35 and corr(rho) > 0.75 and truth["curve_rho"] == 0.9


def test_a_log_scaled_observable_with_a_negative_replicate_is_left_out_with_a_note_not_a_crash(sc, tmp_path):
    # found by the real blind twins (twin 8): a strongly bowed stem bounces off the indenter at first
    # contact, the initial-stiffness fit then spans the bounce and comes out negative in 2 of 5
    # specimens; the replicates' logs were NaN and the baseline fit stopped with "Residuals are not
    # finite in the initial point"
    p = twin_csv(tmp_path / "twin.csv", sc)
    lines = p.read_text().splitlines()
    hit = [i for i, ln in enumerate(lines) if ln.startswith("bend,22.0,stiffness_N_per_m,")][:2]
    for i in hit:
        parts = lines[i].split(",")
        parts[4] = repr(-0.7 * float(parts[4]))
        lines[i] = ",".join(parts)
    p.write_text("\n".join(lines) + "\n")
    g = Diagnosis(sc, read_physical(p), FakePool(tmp_path / "store", jobs=2), n_boot=20).run()
    rows = {(o["name"], o["condition"].get("span_mm")) for o in g["observables"]}
    assert ("stiffness_N_per_m", 22.0) not in rows and ("stiffness_N_per_m", 30.0) in rows
    assert ("peak_load_N", 22.0) in rows
    note = [n for n in g["notes"] if "stiffness_N_per_m" in n and "not positive" in n]
    assert note and "left out" in note[0] and str(p) in note[0]
    assert isinstance(g["verdict"], str) and g["verdict"]
