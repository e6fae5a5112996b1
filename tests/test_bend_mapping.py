"""Parallel-bond factors -> bpm/rotational coefficients, checked against a hand calculation."""
from __future__ import annotations

import math
import re

import pytest

from barleydem import scenario
from barleydem.virtual.bend import SHEAR_OFF, BendTest, bond_coefficients

# The study's calibrated bond (x7 3.12e10 N/m3, x8 6.66e9 N/m3, R 0.35 mm, sigma = tau = 5e8 Pa),
# worked by hand:
#   A = pi R^2     = pi * 1.225e-7     = 3.848451e-7 m^2
#   I = pi R^4 / 4 = pi * 1.500625e-14 / 4 = 1.178588e-14 m^4
#   J = 2 I        = 2.357176e-14 m^4
#   k_r = x7 A = 1.200717e4 N/m      k_s = x8 A = 2.563069e3 N/m
#   k_b = x7 I = 3.677194e-4 N m     k_t = x8 J = 1.569879e-4 N m
#   F_rc = F_sc = 5e8 A = 192.4226 N
#   T_bc = 5e8 I / R = 1.683697e-2 N m    T_tc = 5e8 J / R = 3.367394e-2 N m
HAND = {"A": 3.848451e-7, "I": 1.178588e-14, "J": 2.357176e-14,
        "kr": 1.200717e4, "ks": 2.563069e3, "kb": 3.677194e-4, "kt": 1.569879e-4,
        "fcr": 192.4226, "fcs": 192.4226, "tcb": 1.683697e-2, "tct": 3.367394e-2}


def test_mapping_matches_the_hand_calculation():
    c = bond_coefficients(3.12e10, 6.66e9, 5e8, 5e8, 0.35e-3).as_dict()
    for key, want in HAND.items():
        assert c[key] == pytest.approx(want, rel=2e-6), key


def test_normal_switch_removes_only_the_shear_limits():
    s = bond_coefficients(3.12e10, 6.66e9, 2e8, 3e8, 0.3e-3, "sum")
    n = bond_coefficients(3.12e10, 6.66e9, 2e8, 3e8, 0.3e-3, "normal")
    assert (n.kr, n.ks, n.kb, n.kt, n.fcr, n.tcb) == (s.kr, s.ks, s.kb, s.kt, s.fcr, s.tcb)
    assert n.fcs == pytest.approx(s.fcs * SHEAR_OFF) and n.tct == pytest.approx(s.tct * SHEAR_OFF)
    with pytest.raises(ValueError):
        bond_coefficients(1, 1, 1, 1, 1e-3, "max")


def test_lammps_sum_equals_parallel_bond_stresses_over_strengths():
    """B = Fr/Frc + Tb/Tbc + Fs/Fsc + Tt/Ttc = sigma/sigma_c + tau/tau_c for this mapping."""
    R, sig, tau = 0.35e-3, 2e8, 3e8
    c = bond_coefficients(3e12, 7e11, sig, tau, R)
    Fr, Tb, Fs, Tt = 12.0, 2.0e-3, 5.0, 1.0e-3
    sigma = Fr / c.A + Tb * R / c.I          # parallel-bond peak normal stress
    tau_pb = Fs / c.A + Tt * R / c.J         # parallel-bond peak shear stress
    B = Fr / c.fcr + Fs / c.fcs + Tb / c.tcb + Tt / c.tct
    assert B == pytest.approx(sigma / sig + tau_pb / tau, rel=1e-12)
    n = bond_coefficients(3e12, 7e11, sig, tau, R, "normal")
    Bn = Fr / n.fcr + Fs / n.fcs + Tb / n.tcb + Tt / n.tct
    assert Bn == pytest.approx(sigma / sig, rel=1e-9)


def test_rendered_input_passes_the_coefficients_in_lammps_source_order(tmp_path):
    sc = scenario.load("quick-flexible")
    test = BendTest()
    name = test.write_inputs(sc.params, 1, tmp_path)
    text = (tmp_path / name).read_text()
    # BondBPMRotational::coeff reads Kr Ks Kt Kb Fcr Fcs Tct Tcb gn gs gr gt
    assert re.search(r"^bond_coeff\s+1 \$\{p_kr\} \$\{p_ks\} \$\{p_kt\} \$\{p_kb\} \$\{p_fcr\} \$\{p_fcs\} "
                     r"\$\{p_tct\} \$\{p_tcb\} \$\{p_gn\} \$\{p_gs\} \$\{p_gr\} \$\{p_gt\}$", text, re.M)
    c = test.coefficients(sc.params)
    values = dict(re.findall(r"^variable p_(\w+) equal (\S+)$", text, re.M))
    for key in ("kr", "ks", "kt", "kb", "fcr", "fcs", "tct", "tcb"):
        assert float(values[key]) == pytest.approx(getattr(c, key), rel=1e-15), key
    # every derived number is echoed, and nothing but numbers reaches the input
    assert set(values) == set(test.derived(sc.params, test.build_stem(sc.params)))


def test_time_step_follows_the_stiffest_bond():
    sc = scenario.load("paper-flexible")
    t = BendTest()
    st = t.build_stem(sc.params)
    base = sc.with_params({"density_scale": 1.0, "x7": 3.12e10, "x8": 6.66e9, "x11": 0.35}).params
    dt = t.time_step(base, st)
    assert 1.5e-7 < dt < 3e-7  # the study used 2e-7 s at these bond values
    stiffer = sc.with_params({"density_scale": 1.0, "x7": 3.12e12, "x8": 6.66e11, "x11": 0.35}).params
    assert t.time_step(stiffer, st) == pytest.approx(dt / 10, rel=1e-9)      # dt ~ 1/sqrt(k)
    heavy = sc.with_params({"density_scale": 100.0, "x7": 3.12e10, "x8": 6.66e9, "x11": 0.35}).params
    assert t.time_step(heavy, st) == pytest.approx(dt * 10, rel=1e-9)        # dt ~ sqrt(m)


def test_scenarios_validate_and_keep_the_study_ranges():
    paper = scenario.load("paper-flexible")
    quick = scenario.load("quick-flexible")
    assert [f.id for f in paper.factors] == ["x7", "x8", "x9", "x10", "x11"]
    study = {"x7": (1e10, 4e10), "x8": (3e9, 9e9), "x9": (1e8, 9e8), "x10": (1e8, 9e8), "x11": (0.28, 0.42)}
    for f in paper.factors:
        assert (f.low, f.high) == study[f.id]
    for sc in (paper, quick):
        assert sc.target.response == "peak_load_N" and sc.target.value == 2.62
        assert sc.target.values == (2.41, 2.52, 2.63, 2.73, 2.81)
    with pytest.raises(scenario.ScenarioError, match="span_mm"):
        quick.with_params({"span_mm": 59.5})
    with pytest.raises(scenario.ScenarioError, match="breaking"):
        quick.with_params({"breaking": "max"})
    assert math.isclose(quick.with_params({"x11": 0.3}).params.bond_radius_mm, 0.3)
