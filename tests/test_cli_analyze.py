"""``barleydem analyze`` end to end (click CliRunner) against independent numbers."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from scipy import stats

from barleydem.cli import main

DATA = Path(__file__).parent / "data" / "doe"


def run(*args):
    return CliRunner().invoke(main, ["analyze", *map(str, args)])


def run_json(*args):
    res = run(*args, "--json")
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


def test_bbd17_json_matches_normal_equations():
    path = DATA / "bbd3_5centres.csv"
    out = run_json(path, "--response", "angle")  # run_id is skipped automatically
    assert out["response"] == "angle" and out["n"] == 17 and out["model"] == "quadratic"
    assert list(out) == ["response", "n", "model", "anova", "fit", "coefficients"]  # no effects
    terms = ["x2", "x3", "x5", "x2*x3", "x2*x5", "x3*x5", "x2^2", "x3^2", "x5^2"]
    assert list(out["anova"]) == ["model", *terms, "residual", "lack_of_fit", "pure_error", "total"]
    # independent: hand-built coded matrix, normal equations, b_j^2 / C_jj
    df = pd.read_csv(path)
    x = df[["x2", "x3", "x5"]].to_numpy(float)
    z = (x - (x.min(0) + x.max(0)) / 2) / ((x.max(0) - x.min(0)) / 2)
    A, B, C = z.T
    X = np.column_stack([np.ones(17), A, B, C, A * B, A * C, B * C, A**2, B**2, C**2])
    y = df["angle"].to_numpy(float)
    Cinv = np.linalg.inv(X.T @ X)
    b = Cinv @ X.T @ y
    e = y - X @ b
    ss_res = e @ e
    ms_res = ss_res / 7
    for j, t in enumerate(terms, start=1):
        ss = b[j] ** 2 / Cinv[j, j]
        assert out["anova"][t]["ss"] == pytest.approx(ss, rel=1e-8)
        assert out["anova"][t]["p"] == pytest.approx(stats.f.sf(ss / ms_res, 1, 7), rel=1e-6)
        assert out["coefficients"]["coded"][t] == pytest.approx(b[j], rel=1e-8, abs=1e-12)
    centre = y[np.all(np.abs(z) < 1e-9, axis=1)]
    ss_pe = np.sum((centre - centre.mean()) ** 2)
    assert out["anova"]["pure_error"] == pytest.approx({"ss": ss_pe, "df": 4, "ms": ss_pe / 4})
    lof = out["anova"]["lack_of_fit"]
    assert lof["df"] == 3 and lof["ss"] == pytest.approx(ss_res - ss_pe, rel=1e-8)
    assert lof["p"] == pytest.approx(stats.f.sf((ss_res - ss_pe) / 3 / (ss_pe / 4), 3, 4), rel=1e-6)
    ss_tot = np.sum((y - y.mean()) ** 2)
    assert out["anova"]["total"] == pytest.approx({"ss": ss_tot, "df": 16})
    m = out["anova"]["model"]
    assert m["df"] == 9 and m["ss"] == pytest.approx(ss_tot - ss_res, rel=1e-9)
    assert m["f"] == pytest.approx((ss_tot - ss_res) / 9 / ms_res, rel=1e-8)
    h = np.einsum("ij,jk,ik->i", X, Cinv, X)
    press = np.sum((e / (1 - h)) ** 2)
    assert out["fit"] == pytest.approx({"r2": 1 - ss_res / ss_tot,
                                        "adj_r2": 1 - ms_res / (ss_tot / 16),
                                        "pred_r2": 1 - press / ss_tot,
                                        "cv_percent": 100 * np.sqrt(ms_res) / y.mean()}, rel=1e-8)
    # natural-unit coefficients predict the same as the coded ones at the data points
    nat = out["coefficients"]["natural"]
    x2, x3, x5 = x.T
    pred = (nat["Intercept"] + nat["x2"] * x2 + nat["x3"] * x3 + nat["x5"] * x5
            + nat["x2*x3"] * x2 * x3 + nat["x2*x5"] * x2 * x5 + nat["x3*x5"] * x3 * x5
            + nat["x2^2"] * x2**2 + nat["x3^2"] * x3**2 + nat["x5^2"] * x5**2)
    np.testing.assert_allclose(pred, X @ b, rtol=1e-9)


def test_pb12_json_effects_no_pure_error():
    path = DATA / "pb12_6factors.csv"
    out = run_json(path, "-r", "angle", "--model", "linear")
    assert out["model"] == "linear"
    cols = [f"x{i}" for i in range(1, 7)]
    assert list(out["anova"]) == ["model", *cols, "residual", "total"]
    assert list(out["effects"]) == cols
    df = pd.read_csv(path)
    y = df["angle"].to_numpy(float)
    for c in cols:
        hi = df[c] == df[c].max()
        eff = y[hi].mean() - y[~hi].mean()
        assert out["effects"][c] == pytest.approx(eff, rel=1e-9)
        assert out["anova"][c]["ss"] == pytest.approx(12 * (eff / 2) ** 2, rel=1e-9)
    assert out["anova"]["residual"]["df"] == 5


def test_montgomery_json_textbook_values():
    out = run_json(DATA / "montgomery_2x2_5centres.csv", "--response", "yield",
                   "--factors", "time,temp", "--model", "linear")
    a = out["anova"]
    assert a["time"]["ss"] == pytest.approx(2.4025)
    assert a["temp"]["ss"] == pytest.approx(0.4225)
    assert a["pure_error"]["ss"] == pytest.approx(0.172) and a["pure_error"]["df"] == 4
    assert a["lack_of_fit"]["ss"] == pytest.approx(0.0052222222) and a["lack_of_fit"]["df"] == 2
    assert out["effects"] == pytest.approx({"time": 1.55, "temp": 0.65})
    assert out["coefficients"]["natural"]["time"] == pytest.approx(0.155)


def test_auto_model_choice():
    assert run_json(DATA / "pb12_6factors.csv", "-r", "angle")["model"] == "linear"
    assert run_json(DATA / "montgomery_2x2_5centres.csv", "-r", "yield")["model"] == "linear"
    assert run_json(DATA / "bbd3_5centres.csv", "-r", "angle")["model"] == "quadratic"


def test_levels_option_changes_coding_not_fit():
    path = DATA / "montgomery_2x2_5centres.csv"
    out = run_json(path, "-r", "yield", "-m", "linear", "--levels", "time=25:45,temp=150:160")
    assert out["coefficients"]["coded"]["time"] == pytest.approx(0.775 * 2)  # half-range 10
    assert out["coefficients"]["natural"]["time"] == pytest.approx(0.155)
    assert out["anova"]["time"]["ss"] == pytest.approx(2.4025)
    assert "effects" not in out  # time is no longer at +-1


def test_seed_table_and_reduced_model():
    path = DATA / "pb12_5factors_3seeds.csv"
    out = run_json(path, "-r", "max_load", "-m", "linear", "--reduced")  # run/seed skipped
    assert out["n"] == 36 and out["reduced"] is True
    assert set(out["coefficients"]["coded"]) == {"Intercept", "x7", "x8", "x11"}
    assert set(out["dropped"]) == {"x9", "x10"}
    assert out["anova"]["pure_error"]["df"] == 24


def test_readable_output():
    res = run(DATA / "bbd3_5centres.csv", "-r", "angle")
    assert res.exit_code == 0, res.output
    for word in ("ANOVA for angle", "lack_of_fit", "pure_error", "x2*x5", "x5^2", "pred R2"):
        assert word in res.output


def test_bad_inputs_exit_2_with_clear_message(tmp_path):
    bbd = DATA / "bbd3_5centres.csv"
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b,y\n1,2,3\n2,oops,4\n1,1,5\n2,2,6\n")
    small = tmp_path / "small.csv"
    pd.read_csv(bbd).head(8).to_csv(small, index=False)
    cases = [
        ((tmp_path / "nope.csv", "-r", "angle"), ["nope.csv", "no such file"]),
        ((bbd, "-r", "angel"), ["bbd3_5centres.csv", "'angel'", "not found"]),
        ((bbd, "-r", "angle", "--factors", "x2,x9"), ["bbd3_5centres.csv", "'x9'"]),
        ((bad, "-r", "y", "--factors", "a,b", "-m", "linear"), ["bad.csv", "'b'", "oops"]),
        ((small, "-r", "angle", "-m", "quadratic"), ["small.csv", "'angle'", "needs at least 11 runs"]),
        ((bbd, "-r", "angle", "--levels", "x2=0.5"), ["bbd3_5centres.csv", "NAME=LOW:HIGH"]),
    ]
    for args, fragments in cases:
        res = run(*args)
        assert res.exit_code == 2, (args, res.output)
        assert isinstance(res.exception, SystemExit), args  # a click error, not a crash
        assert "Traceback" not in res.output
        for frag in fragments:
            assert frag in res.output, (args, frag, res.output)
