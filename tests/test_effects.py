"""Candidate effects: the registry, the scenario switches, and the bowed stem's geometry (no engine)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from barleydem import scenario
from barleydem import stem as S
from barleydem.diagnosis import effects as fx
from barleydem.scenario import ScenarioError
from barleydem.virtual.bend import BendTest, tool_heights

MM = 1e-3
TINY = str(Path(__file__).resolve().parent / "data" / "scenarios" / "tiny-flexible.toml")


def test_registry_has_the_issue_names_and_maps_rigid_ones_to_repose_params():
    assert set(fx.for_test("bend")) == {"tool_friction", "initial_bow", "solid_core"}
    assert {k: e.param for k, e in fx.for_test("repose").items()} == {
        "cohesion": "cohesion_ss_J_m3", "curvature": "curvature_radius_mm", "length_spread": "length_spread",
        "rolling_arm": "rolling_arm", "shear_modulus": "shear_modulus_Pa"}
    from barleydem.virtual.bend import BendParams
    from barleydem.virtual.repose import ReposeParams
    for e in fx.EFFECTS.values():
        cls = BendParams if e.test == "bend" else ReposeParams
        assert e.param in cls.__dataclass_fields__
    with pytest.raises(ScenarioError, match="known: initial_bow, solid_core, tool_friction"):
        fx.get("glue", "bend")


def test_effects_switch_the_scenario_and_validate_magnitudes():
    sc = scenario.load(TINY)
    tf = fx.get("tool_friction", "bend")
    assert tf.baseline(sc) == sc.params.friction_sw
    assert tf.apply(sc, 0.2).params.friction_sw == 0.2
    assert fx.get("initial_bow", "bend").apply(sc, -1.5).params.initial_bow_mm == -1.5
    sol = fx.get("solid_core", "bend")
    assert sol.apply(sc, 1).params.section == "solid" and sol.apply(sc, 0).params.section == "hollow"
    with pytest.raises(ScenarioError, match="expected 0 or 1"):
        sol.apply(sc, 0.5)
    with pytest.raises(ScenarioError, match=r"out of range: allowed is \[0, 2\]"):
        tf.apply(sc, 3.0)
    # the bow is limited to a quarter of the span (tiny: 14 mm -> 3.5 mm), by the scenario check
    with pytest.raises(ScenarioError, match=r"initial_bow_mm.*span_mm/4"):
        fx.get("initial_bow", "bend").apply(sc, 4.0)
    assert fx.parse_assignments(["initial_bow=-1"], "bend") == {"initial_bow": -1.0}
    with pytest.raises(ScenarioError, match="expected NAME=VALUE"):
        fx.parse_assignments(["initial_bow"], "bend")


def _centre_line(st):
    """Mean position of each ring's spheres (the centre line; 3 spheres per ring here)."""
    n = st.spheres_per_ring
    return st.positions.reshape(-1, n, 3).mean(axis=1)


@pytest.mark.parametrize("bow", [-2.0, -0.5, 1.0, 3.0])
def test_bowed_stem_rises_by_the_bow_over_the_supports(bow):
    span = 30 * MM
    straight = S.make_stem(40 * MM, 1.8 * MM, 1 * MM)
    st = S.make_stem(40 * MM, 1.8 * MM, 1 * MM, bow=bow * MM, bow_span=span)
    assert np.array_equal(st.bonds, straight.bonds)
    # the ring centroid sits off the axis by the same amount in both stems (stagger), so
    # compare the bowed centre line against the straight one at the same ring
    c, c0 = _centre_line(st), _centre_line(straight)
    rise = c[:, 2] - c0[:, 2]
    mid = np.argmin(np.abs(c0[:, 0]))
    # independent estimate: a circular arc through (+-span/2, 0) and (0, bow), at arc length x
    k = S.bow_curvature(bow * MM, span)
    assert k == pytest.approx(8 * bow * MM / span ** 2, rel=0.05)   # small-bow limit
    x = c0[:, 0]
    assert rise[mid] == pytest.approx(bow * MM - (1 - math.cos(k * x[mid])) / k, abs=1e-9)
    sup = np.argmin(np.abs(x - 0.5 * span))
    assert rise[sup] == pytest.approx(bow * MM - (1 - math.cos(k * x[sup])) / k, abs=2e-3 * MM)
    assert abs(rise[mid] - bow * MM) < 0.01 * MM and abs(bow * MM - (1 - math.cos(0.5 * k * span)) / k) < 1e-12
    # a rigid-section bend: bonds keep their length to first order in (section height x curvature)
    assert np.max(np.abs(st.bond_lengths() / straight.bond_lengths() - 1)) < abs(k) * 0.9 * MM * 1.05


def test_bow_limits_and_tools_against_the_bowed_stem():
    with pytest.raises(S.StemError):
        S.make_stem(40 * MM, 1.8 * MM, 1 * MM, bow=8 * MM, bow_span=30 * MM)
    sc = scenario.load(TINY)
    t = BendTest()
    straight = t.build_stem(sc.params)
    # on a straight stem the tools sit where they always did (surface_z); heights change only with a bow
    assert tool_heights(straight, 0.5 * sc.params.span_mm * MM) == pytest.approx(straight.surface_z(), abs=1e-12)
    sag = sc.with_params({"initial_bow_mm": -1.0}).params
    st = t.build_stem(sag)
    zlo, zhi = tool_heights(st, 0.5 * sag.span_mm * MM)
    der = t.derived(sag, st)
    assert der["zs"] == pytest.approx(zlo - sag.support_radius_mm * MM)
    assert der["zi"] == pytest.approx(zhi + sag.indenter_radius_mm * MM + sag.gap_mm * MM)
    # the sagging stem's top under the indenter is ~1 mm lower than the straight one's
    assert straight.surface_z()[1] - zhi == pytest.approx(1.0 * MM, abs=0.05 * MM)
    # and it is not lowest at the supports, so the supports are not at its global minimum
    assert zlo > st.surface_z()[0] + 0.5 * MM


def test_length_spread_pours_three_sub_lengths_per_class_in_equal_counts(tmp_path):
    """By hand: s = 0.24 on 20/30/40 mm gives the midpoints of three equal-probability bins of the
    uniform L (1 +- s), L (1 - 0.16), L, L (1 + 0.16); the packing input gets one template per
    sub-length (its own stem file, type and seeds) and the class's stems split 2/1/1 (12 stems)."""
    import re

    from barleydem.virtual import get_test
    from barleydem.virtual.repose import packing_params

    rigid = str(Path(__file__).resolve().parent / "data" / "scenarios" / "tiny-rigid.toml")
    sc = fx.get("length_spread", "repose").apply(scenario.load(rigid), 0.24)
    subs = sc.params.sub_lengths_mm()
    assert subs == [pytest.approx([16.8, 20.0, 23.2]), pytest.approx([25.2, 30.0, 34.8]),
                    pytest.approx([33.6, 40.0, 46.4])]
    text = (tmp_path / get_test("repose-packing").write_inputs(packing_params(sc.params), 1, tmp_path)).read_text()
    tpl = re.findall(r"^fix pts(\S+) all particletemplate/multisphere (\d+) .* nspheres (\d+) .* spheres file "
                     r"(\S+) .* type (\d+)$", text, re.M)
    assert [t[0] for t in tpl] == [f"{i}_{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    assert sorted(int(t[4]) for t in tpl) == list(range(1, 10))
    for (tid, _, n, fname, _), length in zip(tpl, [x for ls in subs for x in ls]):
        xyz = np.loadtxt(tmp_path / fname)[:, :3]
        assert len(xyz) == int(n)
        # end to end (sphere surfaces) the stem is its sub-length, to one sphere spacing
        assert abs(1e3 * np.ptp(xyz[:, 0]) + sc.params.sphere_diameter_mm - length) <= sc.params.sphere_spacing_mm
    ins = re.findall(r"^fix ins\S+ all insert/rate/region seed (\d+) distributiontemplate pdd(\S+) nparticles (\d+)",
                     text, re.M)
    per_tpl = {t: int(n) for _, t, n in ins}
    assert [per_tpl[f"{i}_{j}"] for i in (1, 2, 3) for j in (1, 2, 3)] == [2, 1, 1] * 3
    seeds = [int(t[1]) for t in tpl] + [int(s) for s, _, _ in ins]
    assert len(set(seeds)) == len(seeds)
    # the BARLEYDEM_INSERTED markers stay one per class (summing its sub-lengths' fixes)
    assert re.findall(r"^variable ins_c(\d) equal (.*)$", text, re.M)[0] == (
        "1", "f_ins1_1_0[1]+f_ins1_2_0[1]+f_ins1_3_0[1]")
    # horizontal filling (6 azimuths a sub-length): quick-rigid's 60 stems a class still split 20/20/20
    hz = scenario.load("quick-rigid").with_params({"length_spread": 0.2, "fill_orientation": "horizontal"})
    text = (tmp_path / get_test("repose-packing").write_inputs(packing_params(hz.params), 1, tmp_path)).read_text()
    counts: dict[str, int] = {}
    for _, t, n in re.findall(r"^fix ins\S+ all insert/rate/region seed (\d+) distributiontemplate pdd(\S+) "
                              r"nparticles (\d+)", text, re.M):
        counts[t] = counts.get(t, 0) + int(n)
    assert counts == {f"{i}_{j}": 20 for i in (1, 2, 3) for j in (1, 2, 3)}
    # too wide a spread for the tube (random filling) or for the sphere: the key and the limit named
    with pytest.raises(ScenarioError, match=r"length_spread.*48 mm.*fit across the tube \(46.8 mm\).*below 0.255"):
        fx.get("length_spread", "repose").apply(scenario.load(rigid), 0.3)
    short = scenario.load(rigid).with_params({"stem_lengths_mm": [2.0, 30.0, 40.0]})
    with pytest.raises(ScenarioError, match=r"length_spread.*no longer than a sphere.*below 0.3\b"):
        short.with_params({"length_spread": 0.31})


def test_curvature_is_one_over_the_radius_and_zero_is_straight():
    sc = scenario.load("quick-rigid")
    cu = fx.get("curvature", "repose")
    assert cu.unit == "1/m" and cu.baseline(sc) == 0.0 and cu.even
    assert cu.apply(sc, 25.0).params.curvature_radius_mm == pytest.approx(40.0)   # 1/R = 25 1/m: R = 40 mm
    assert cu.apply(sc, 50.0).params.curvature_radius_mm == pytest.approx(20.0)   # more curved: a smaller arc
    assert cu.apply(sc, 0.0).params.curvature_radius_mm == 0.0                    # straight
    assert cu.apply(sc, 0.005).params.curvature_radius_mm == 0.0                  # R > 100 m: straight
    with pytest.raises(ScenarioError, match=r"out of range: allowed is \[0, 50\] 1/m"):
        cu.apply(sc, 80.0)


def test_an_even_fingerprint_from_one_probe_holds_away_from_the_probe():
    """A stem bent either way is the same stem: the heap's change is even in the curvature.  From
    the one probe (25 1/m) the parabola through the baseline predicts the change at 10 and 18 1/m
    (magnitudes away from the probe) within 12 %; a line through the baseline and the probe (the
    fingerprint of an odd effect) is 1.4-2.5x too large there."""
    from barleydem.diagnosis import gap

    def heap(k):  # a response even in k, with a quartic term as a real heap might have
        return np.array([0.004 * k * k * (1 + 0.0002 * k * k), -0.002 * k * k])

    cu = fx.get("curvature", "repose")
    even = gap.EffectModel.from_probes(0.0, cu.probe, [heap(25.0)], even=cu.even)
    line = gap.EffectModel.from_probes(0.0, cu.probe, [heap(25.0)])
    for k in (10.0, 18.0):
        assert even.delta(k) == pytest.approx(heap(k), rel=0.12)
        assert np.all(np.abs(line.delta(k)) > 1.3 * np.abs(heap(k)))
    assert even.delta(25.0) == pytest.approx(heap(25.0)) and even.delta(-18.0) == pytest.approx(even.delta(18.0))
