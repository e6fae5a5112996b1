"""Issue 9's defects 1-6, reproduced on the decision code (they failed before phase 2).

Each test runs the code path that takes the decision (``barleydem.doe.surface`` /
``barleydem.calibration.study`` functions, or a fake-engine campaign) and asserts what it must do now
that phase 2 wired :mod:`barleydem.inference` in.  They were strict xfails until then.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import fake_engine
from barleydem import inference, scenario
from barleydem.calibration.record import ANSWER_STATUSES
from barleydem.calibration.study import run_calibration, verification_stats
from barleydem.campaign.campaign import Campaign
from barleydem.cli import main
from barleydem.doe import surface
from barleydem.doe.design import rsm_design

FAKE = Path(__file__).parent / "data" / "scenarios" / "fake-plane.toml"
def fake_variant(tmp_path, name, params: dict, c_box=None) -> Path:
    """fake-plane with some [params] replaced and, optionally, factor c's box moved."""
    text = FAKE.read_text().replace('name = "fake-plane"', f'name = "{name}"')
    for key, value in params.items():
        text = re.sub(rf"(?m)^{key} = .*\n", "", text)
        text = text.replace("[params]\n", f"[params]\n{key} = {value!r}\n")
    if c_box is not None:
        text = text.replace('[factors.c]\nparam = "c"\nlow = 0.2\nhigh = 0.4',
                            f'[factors.c]\nparam = "c"\nlow = {c_box[0]!r}\nhigh = {c_box[1]!r}')
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def sd03_campaign(tmp_path_factory):
    """One calibrated fake-plane campaign at the file's noise (sd 0.3), through the CLI (report too)."""
    camp = tmp_path_factory.mktemp("defects") / "camp"
    with pytest.MonkeyPatch.context() as mp:
        fake_engine.install(mp)
        r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(FAKE), "--campaign", str(camp),
                                      "--jobs", "2"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return camp, json.loads((camp / "calibration.json").read_text())


# ------------------------------------------------------------------ defect 1
def test_defect1_identical_replicates_are_not_counted_as_observations():
    """A deterministic response: 5 identical BBD centre rows are one observation, not 5."""
    D, _ = rsm_design(3, 5)
    terms = surface.model_terms(list("abc"))
    rng = np.random.default_rng(5)
    c = rng.normal(0, 1, 10) * (rng.random(10) < 0.5)
    _, first, inv = np.unique(D, axis=0, return_index=True, return_inverse=True)
    misfit = rng.normal(0, 1, D.shape[0])[first[inv.ravel()]]      # the same value at every copy of a point
    y = surface.term_matrix(D, list("abc"), terms) @ c + misfit
    assert np.ptp(y[np.all(D == 0, axis=1)]) == 0.0                 # the centre rows are identical
    fit17 = surface.fit_coded(D, y, list("abc"))
    fit13 = surface.fit_coded(D[first], y[first], list("abc"))
    # today: 7 residual df (4 from copies), model p 8e-5; on the 13 observations: 3 df, p 0.029
    assert fit17.anova.loc["residual", "df"] == fit13.anova.loc["residual", "df"] == 3
    assert fit17.anova.loc["model", "p"] == pytest.approx(fit13.anova.loc["model", "p"], rel=1e-9)
    assert surface.reduce_model(fit17).terms == surface.reduce_model(fit13).terms
    assert "lack_of_fit" in getattr(fit17, "untestable", {})       # and it says what cannot be tested


# ------------------------------------------------------------------ defect 2
def test_defect2_a_factor_at_its_bound_does_not_make_the_target_unreachable(counter, tmp_path):
    """c's box [0.01, 0.21] puts its allowed bound 0 two path steps away; holding c at 0 and going
    on with a and b reaches 20 (the true surface reaches 28 with b alone), yet today the campaign
    stops after screening with "the model (or the factor ranges) cannot produce the target"."""
    sc = scenario.load(str(fake_variant(tmp_path, "fake-c-near-bound", {"noise_sd": 0.1}, c_box=(0.01, 0.21))))
    out = run_calibration(Campaign(tmp_path / "camp", sc, jobs=2)).to_dict()
    assert out["status"] not in ("outside_box", "path_limit"), out["message"]
    for pt in out["stages"]["path"]["points"]:                     # the walked path stays allowed
        assert all(0.0 <= pt[f] <= 2.0 for f in out["significant"])


def test_defect2_issue_reproduction_sd1_path_limit(counter, tmp_path):
    """The issue's case: fake-plane at noise sd 1.0 (noise set 1): the path stops at step 6 when the
    weak factor c would go below 0 and claims the target cannot be reached with allowed values."""
    sc = scenario.load(str(FAKE)).with_params({"noise_sd": 1.0, "noise_set": 1.0})
    out = run_calibration(Campaign(tmp_path / "camp", sc, jobs=2))
    assert out.status != "path_limit", out.message


# ------------------------------------------------------------------ defect 3
def test_defect3_verification_accounts_for_sampling_error():
    """4 verification seeds at sd 1 against a +-0.4 band: a perfect answer is "outside" 42 % of the time."""
    tgt = scenario.Target(response="y", value=20.0, cv_percent=2.0, repeats=5)
    rng = np.random.default_rng(33)
    called_outside, intervals = 0, 0
    for _ in range(300):
        v = verification_stats(20.0 + rng.normal(0, 1.0, 4), tgt)
        verdict = v.get("verdict", "equivalent" if v["within_scatter"] else "not equivalent")
        called_outside += verdict == "not equivalent"
        intervals += "interval" in v
    assert called_outside / 300 < 0.05
    assert intervals == 300


# ------------------------------------------------------------------ defect 4
def test_defect4_the_answer_comes_with_its_uncertainty(sd03_campaign):
    camp, rec = sd03_campaign
    assert rec["status"] in ANSWER_STATUSES
    u = rec["uncertainty"]
    lo, hi = u["response_interval"]
    assert lo < rec["predicted"]["chosen"] < hi
    region = u["inverse_region"]
    for f, v in rec["chosen"].items():
        assert region["range"][f][0] <= v <= region["range"][f][1]
    assert 0 < region["fraction"] <= 1
    boot = u["bootstrap"]
    assert boot["n_reached"] > 0 and all(math.isfinite(s) for s in boot["sd"].values())
    assert max(boot["sd"].values()) > 0 and boot["response_sd"] > 0
    assert (camp / "report" / "inverse_region.png").stat().st_size > 1000
    assert "inverse-prediction region" in (camp / "report.md").read_text()


# ------------------------------------------------------------------ defect 5
def test_defect5_power_and_multiplicity_are_planned_and_stated(sd03_campaign):
    camp, rec = sd03_campaign
    pb = rec["stages"]["pb"]
    res = rec["anova"]["pb"]["anova"]["residual"]
    rows = pd.read_csv(camp / "designs" / "01_pb.csv")
    rows = rows[rows["status"] == "ok"]
    n_rows = int((rows[[f"{f}_coded" for f in rec["factors"]]] != 0).any(axis=1).sum())   # two-level rows
    alpha = rec["calibration_settings"]["alpha"]
    per_test = pb.get("multiplicity", {}).get("alpha_per_test", alpha)
    power = inference.effect_power(pb["smallest_detectable_effect"], math.sqrt(res["ms"]), n_rows, res["df"],
                                   per_test)
    assert power == pytest.approx(0.8, abs=0.02)                 # today 0.5: the 50 %-power threshold
    dec = inference.screening_decisions(pb["p"], alpha, pb["multiplicity"]["method"])
    assert rec["significant"] == dec.significant and pb["multiplicity"]["controlled"] == dec.controlled
    assert pb["replicate_plan"]["power"] >= 0.8 or pb["replicate_plan"]["capped"]
    for key, fit in rec["anova"].items():
        if key.endswith("_reduced"):
            assert fit["post_selection"] is True


# ------------------------------------------------------------------ defect 6
def test_defect6_curvature_and_equal_variance_are_checked(sd03_campaign):
    camp, rec = sd03_campaign
    pb = pd.read_csv(camp / "designs" / "01_pb.csv")
    pb = pb[pb["status"] == "ok"]
    zc = pb[[f"{f}_coded" for f in rec["factors"]]].to_numpy(float)
    assert np.all(zc == 0, axis=1).sum() >= 2                     # centre runs in the screening design
    curv = inference.curvature_test(zc, pb["y"].to_numpy(float))
    # the design CSV keeps 10 significant digits of y (campaign._write_csv_atomic): p agrees to ~1e-8
    assert rec["stages"]["pb"]["curvature"]["p"] == pytest.approx(curv.p, rel=1e-6)
    bbd = pd.read_csv(camp / "designs" / "03_bbd.csv")
    bbd = bbd[bbd["status"] == "ok"]
    sig = rec["significant"]
    z = bbd[[f"{f}_coded" for f in sig]].to_numpy(float)
    y = bbd["y"].to_numpy(float)
    X = surface.term_matrix(z, sig, surface.model_terms(sig))
    chk = inference.variance_check(X, y, z, ["Intercept", *surface.model_terms(sig)])
    vc = rec["stages"]["bbd"][0]["variance_check"]
    assert vc["errors"] == chk.errors and vc["equal_variance"] == chk.equal_variance
    if math.isnan(chk.p):   # 2 seeds per point: Levene is untestable (pairs have no spread), said so
        assert vc["p"] is None and "3 or more seeds" in vc["statement"]
    else:
        assert vc["p"] == pytest.approx(chk.p, rel=1e-6)


# ------------------------------------------------------------------ the response-surface box's power
def test_a_box_too_narrow_for_the_noise_is_widened_not_a_stop(counter, tmp_path):
    """fake-plane at noise sd 1.0 (noise set 2, up to 10 seeds a point): the first response-surface
    box, one path step wide, has no significant term at its 2 seeds a point; the old sequence stopped
    there with "no term is significant" although the true surface changes across the box (10a + 6b).
    Twice as wide, the same seeds resolve it and the campaign calibrates."""
    import dataclasses

    sc = scenario.load(str(FAKE)).with_params({"noise_sd": 1.0, "noise_set": 2.0})
    sc = dataclasses.replace(sc, calibration=dataclasses.replace(sc.calibration, max_replicates=10))
    out = run_calibration(Campaign(tmp_path / "camp", sc, jobs=2))
    out.write(tmp_path / "calibration.json")
    rec = json.loads((tmp_path / "calibration.json").read_text())
    widen = [m for m in rec["messages"] if "widening the box" in m]
    assert out.status in ANSWER_STATUSES and len(widen) == 1, out.message
    first, second = rec["stages"]["bbd"][:2]
    assert first["reduced_terms"] == [] and second["reduced_terms"]
    for f, (lo, hi) in first["box"].items():     # twice as wide around the same centre
        lo2, hi2 = second["box"][f]
        assert hi2 - lo2 == pytest.approx(2 * (hi - lo)) and lo2 + hi2 == pytest.approx(lo + hi)
    assert abs(fake_engine.true_response(rec["params_chosen"]) - 20.0) < 0.5


def test_screening_seeds_are_topped_up_when_the_pooled_sd_asks_for_more(counter, tmp_path):
    """fake-plane at noise sd 1.0, noise set 8: the 4-run pilot's bound plans 2 seeds a point, but
    the screening's pooled sd (15 df) asks for 3.  The old screening ran 2 (4 + 24 runs); now every
    two-level point gets a third seed (the one it would have had if 3 had been planned), the later
    stages run 3, and a rerun of the campaign starts no engine run (the decision is reproducible)."""
    import dataclasses

    from barleydem.campaign.identity import derive_seed

    sc = scenario.load(str(FAKE)).with_params({"noise_sd": 1.0, "noise_set": 8.0})
    sc = dataclasses.replace(sc, calibration=dataclasses.replace(sc.calibration, max_replicates=10))
    out = run_calibration(Campaign(tmp_path / "camp", sc, jobs=2))
    out.write(tmp_path / "calibration.json")
    rec = json.loads((tmp_path / "calibration.json").read_text())
    top = rec["plan"]["topup"]
    assert rec["plan"]["replicates"] == 2 and top["planned"] == 2 and top["df"] == 12 + 3 and top["replicates"] == 3
    assert rec["run_counts"]["01_pb"] == 4 + 12 * 3
    assert rec["stages"]["pb"]["replicate_plan"]["replicates"] == 3
    pb = pd.read_csv(tmp_path / "camp" / "designs" / "01_pb.csv")
    third = pb[pb["replicate"] == 2]
    assert len(third) == 12 + 1 and all(s == derive_seed("01_pb", p, 2) for p, s in zip(third["point"], third["seed"]))
    later = [s for name, s in rec["stage_summaries"].items() if "_bbd" in name]
    assert later and all(s["replicate_runs_ok"] % 3 == 0 for s in later)
    calls = counter.read_text().count("\n")
    again = run_calibration(Campaign(tmp_path / "camp", sc, jobs=2))
    assert again.status == out.status and counter.read_text().count("\n") == calls
