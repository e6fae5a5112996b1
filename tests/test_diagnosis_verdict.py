"""The open-world verdict and the noise model of the diagnosis, by hand and on the stand-in (no engine)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from barleydem import scenario
from barleydem.diagnosis import noise, twins
from barleydem.diagnosis.flexible import Diagnosis
from barleydem.diagnosis.options import DEFAULTS
from barleydem.diagnosis.physical import read as read_physical
from barleydem.diagnosis.standin import StandinPool, model
from barleydem.diagnosis.verdict import Score, at_bound, decide, words

CONDS = ({"span_mm": 30.0}, {"span_mm": 22.0}, {"span_mm": 34.0})
BOX = {"normal_stiffness_N_m3": (1e12, 4e12), "normal_strength_Pa": (5e7, 1.5e8)}


def good(name, T_all=10.0, **kw) -> Score:
    """A candidate that passes every test."""
    base = dict(name=name, k=3, fit_p=0.5, held_p=0.5, delta_p=0.5, T_all=T_all, beats=True, lr_p=1e-4,
                delta_bic=-20.0, m=-2.5, m_interval=(-3.0, -2.0), m_off=0.0, m_bounds=(-7.5, 7.5), unit="mm",
                shrinkage=0.9, shrinkage_interval=(0.6, 1.1))
    base.update(kw)
    return Score(**base)


BASE_GAP = Score(None, 2, fit_p=1e-4, held_p=1e-6, delta_p=1e-5, T_all=80.0, delta_where=["peak_load_N@span_mm=22"])


def test_the_verdict_by_hand():
    # no test of the baseline rejects: no gap, whatever the candidates say
    calm = Score(None, 2, fit_p=0.3, held_p=0.4, delta_p=0.6, T_all=14.0)
    assert decide(calm, [good("initial_bow")], [])["kind"] == "no_gap"
    # one admissible candidate, the other far behind over every row: that effect
    v = decide(BASE_GAP, [good("initial_bow"), good("tool_friction", T_all=30.0, held_p=1e-4)], [])
    assert v["kind"] == "effect" and v["effects"] == ["initial_bow"]
    assert v["reasons"]["tool_friction"] == ["leaves a held-out gap beyond noise (p = 0.0001)"]
    # two that fit alike (within 6 over every row): "E or F", the better first
    v = decide(BASE_GAP, [good("initial_bow", T_all=12.0), good("tool_friction", T_all=10.0)], [])
    assert v["kind"] == "ambiguous" and v["effects"] == ["tool_friction", "initial_bow"]
    assert words({**v, "separating_condition": {"label": "span_mm=42", "chi2": 31.0, "observables": 5,
                                                 "replicates": 5}}, {}).startswith(
        "tool_friction or initial_bow: these data cannot tell them apart; span_mm=42 would")
    # a magnitude at its bound, an interval holding "none", a shrinkage interval holding 0, a
    # discrepancy left over the conditions: each alone makes a candidate inadmissible -> "none", where
    # the baseline's discrepancy points
    for bad, why in ((dict(m=7.5, m_interval=(7.0, 7.5)), "magnitude at its upper bound 7.5 mm"),
                     (dict(m_interval=(-3.0, 0.4)), "holds the baseline 0"),
                     (dict(shrinkage_interval=(-0.2, 0.9)), "does not exclude 0"),
                     (dict(delta_p=1e-4, delta_where=["stiffness_N_per_m@span_mm=22"]),
                      "leaves a discrepancy over the conditions (p = 0.0001, at stiffness_N_per_m@span_mm=22)"),
                     (dict(fit_p=1e-3), "does not fit at the calibration conditions")):
        v = decide(BASE_GAP, [good("initial_bow", **bad)], ["disp_at_peak_mm@span_mm=22"])
        assert v["kind"] == "none" and v["where"] == ["peak_load_N@span_mm=22"], bad
        assert any(why in r for r in v["reasons"]["initial_bow"]), (why, v["reasons"])
    # an admissible candidate need not beat the baseline at the calibration condition (the held-out
    # conditions test it); a rival that is not identifiable is no rival
    v = decide(BASE_GAP, [good("initial_bow", beats=False), good("solid_core", T_all=9.0, identifiable=False)], [])
    assert v["kind"] == "effect" and v["effects"] == ["initial_bow"]


def test_at_bound_counts_the_bounds_not_the_baseline():
    s = good("tool_friction", m=0.0, m_off=0.6, m_bounds=(0.0, 2.0))
    assert at_bound(s, 0.02) == "lower"
    assert at_bound(good("tool_friction", m=0.61, m_off=0.6, m_bounds=(0.0, 2.0)), 0.02) is None
    # a lower bound that is the baseline itself (a cohesion of 0) is no bound to report
    assert at_bound(good("cohesion", m=0.0, m_off=0.0, m_bounds=(0.0, 1e7)), 0.02) is None


def test_f_reference_for_an_estimated_covariance():
    # with 4 degrees of freedom a single z beyond 3 is a 4 % event (t), not 0.27 %
    assert noise.chi2_p(9.0, 1, 4) == pytest.approx(0.0400, abs=5e-4)
    assert noise.chi2_p(9.0, 1, math.inf) == pytest.approx(0.0027, abs=1e-4)
    assert noise.t_quantile(0.9, 4) == pytest.approx(2.132, abs=1e-3)


def _twin(tmp_path, rng, kind, name, **kw):
    sc = scenario.load("diagnose-flexible")
    truth = twins.draw_truth(rng, kind, BOX)
    truth.update(kw)
    rows = twins.curves(truth, sc, model, CONDS, 5, 0.03, 0.5, 0.03, rng)
    p = tmp_path / f"{name}.csv"
    p.write_text("test,span_mm,observable,replicate,value\n"
                 + "".join(f"bend,{c['span_mm']},{o},{k},{v!r}\n" for c, o, k, v in rows))
    return sc, read_physical(p), truth


def test_null_twins_with_few_replicates_are_not_a_gap(tmp_path):
    """30 null twins (5 replicates, noise correlated within a curve, specimens varying): taking the
    replicates' variances as known and independent calls one in four or more a gap; the pooled noise
    model with its F-based tests stays near its levels (three tests at 1 %)."""
    rng = np.random.default_rng(7)
    kinds = {"pooled": 0, "known": 0}
    held = {"pooled": 0, "known": 0}
    for i in range(30):
        sc, data, _ = _twin(tmp_path, rng, "null", f"n{i}")
        for mode in kinds:
            g = Diagnosis(sc, data, StandinPool(tmp_path / f"s{i}{mode}"), candidates=["tool_friction"], n_boot=20,
                          opts=replace(DEFAULTS, noise=mode)).run()
            kinds[mode] += g["verdict_kind"] != "no_gap"
            held[mode] += g["gap_tests"]["held_out_p"] <= 0.05
            assert g["verdict_kind"] != "effect" or mode == "known", g["verdict"]
    print(kinds, held)
    # the held-out test alone at its nominal 5 %: 1.5 expected of 30 with the pooled model
    assert held["pooled"] <= 4 and held["known"] >= 2 * max(held["pooled"], 3), held
    assert kinds["pooled"] <= 3 and kinds["known"] > kinds["pooled"], kinds


def test_an_unlisted_effect_is_none_of_the_candidates(tmp_path):
    """A stiffness lost to shear at short spans (not in the registry): the friction fit absorbs part of
    it at the calibration span, but it leaves a discrepancy over the conditions at the stiffness rows,
    so the verdict is "none of the candidates" there, not a friction with an interval."""
    sc, data, _ = _twin(tmp_path, np.random.default_rng(3), "unlisted", "u",
                        unlisted={"name": "shear_loss", "c": 0.4})
    g = Diagnosis(sc, data, StandinPool(tmp_path / "s"), n_boot=40).run()
    assert g["verdict_kind"] == "none" and g["cause"] is None, g["verdict"]
    assert g["verdict"].startswith("none of the candidates: an unmodelled effect at")
    assert any(w.startswith(("stiffness", "slope")) for w in g["verdict_where"]), g["verdict_where"]


def test_when_two_candidates_cannot_be_told_apart_a_condition_that_would_is_named(tmp_path):
    """With the distinguishing margin set beyond reach every identifiable candidate is a rival, so the
    verdict is "E or F" and the diagnosis runs both fitted models at conditions the data lack; the one
    it names is where they differ most, it is a span the scenario accepts, and synth and diagnose take
    data there (as one more held-out condition)."""
    from barleydem.cli.synth import parse_conditions
    from barleydem.diagnosis.verdict import VerdictOptions

    sc, data, truth = _twin(tmp_path, np.random.default_rng(5), "single", "b", set={"initial_bow_mm": 3.2})
    d = Diagnosis(sc, data, StandinPool(tmp_path / "s"), n_boot=20, vopts=VerdictOptions(distinguish=1e9))
    g = d.run()
    assert g["verdict_kind"] == "ambiguous" and set(g["verdict_effects"]) == {"initial_bow", "tool_friction"}
    sep = g["separating_condition"]
    assert sep and set(sep["between"]) == {"initial_bow", "tool_friction"} and sep["chi2"] > 0
    assert "span_mm" in sep["condition"] and sep["condition"] not in [dict(c) for c in CONDS]
    assert f"{sep['label']} would (the fitted models differ there by chi2" in g["verdict"]
    assert g["runs"]["by_purpose"]["design"] > 0
    # the condition named is the best of those tried, by the same measure
    assert parse_conditions([sep["label"]], "bend") == [sep["condition"]]
    extra = twins.curves(truth, sc, model, [sep["condition"]], 5, 0.03, 0.5, 0.03, np.random.default_rng(6))
    p = tmp_path / "b.csv"
    p.write_text(p.read_text() + "".join(f"bend,{c['span_mm']},{o},{k},{v!r}\n" for c, o, k, v in extra))
    g2 = Diagnosis(sc, read_physical(p), StandinPool(tmp_path / "s2"), n_boot=20).run()
    assert sep["condition"] in g2["conditions"] and len(g2["conditions"]) == 4


def test_a_separating_condition_the_fitted_bow_does_not_fit_on_is_skipped(tmp_path):
    """A fitted bow of ~5 mm cannot sit on an 18 mm span (a bow is at most a quarter of the span): that
    span is not tried, instead of stopping the diagnosis with the scenario's error (as it did)."""
    from barleydem.diagnosis.verdict import VerdictOptions

    sc, data, _ = _twin(tmp_path, np.random.default_rng(5), "single", "b5", set={"initial_bow_mm": 5.0})
    g = Diagnosis(sc, data, StandinPool(tmp_path / "s"), n_boot=10, vopts=VerdictOptions(distinguish=1e9),
                  candidates=["initial_bow", "tool_friction"]).run()
    bow = next(c for c in g["candidates"] if c["effect"] == "initial_bow")
    assert g["verdict_kind"] == "ambiguous" and bow["fitted_value"] > 4.5
    assert g["separating_condition"] and g["separating_condition"]["condition"] != {"span_mm": 18.0}
