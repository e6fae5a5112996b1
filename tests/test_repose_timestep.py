"""The repose test's time step against a hand calculation: the restitution of one collision.

The coefficient of restitution is an input (e = v_after / v_before of a normal impact), so a
time step that integrates the Hertz contact faithfully returns it.  Two stem spheres meet
head-on and one falls onto the steel plate, with the scenario's own materials and time step
(quick-rigid, the same physics as paper-rigid but for its softer stems), at 0.5 m/s: about the
speed of a stem falling 13 mm, the short-contact (worst) case of the heap's collisions; a Hertz
contact gets shorter as the impact gets faster (t_c ~ v^-1/5).  Measured 2026-12-19 at the
study's 3.87 MPa stems (docs/measurements.md): 0.25 of the Rayleigh time returns e = 0.339 for a
set 0.35, half the Rayleigh time 0.307 (sphere-sphere) and 0.365 (sphere-plate).  The scenarios'
1 MPa stems (2026-12-22) resolve a contact in fewer steps: the Rayleigh time grows as G^-1/2, a
Hertz contact only as E^-2/5, so at 0.25 of it e = 0.321 (-8 %), at 0.125 0.343.
"""
from __future__ import annotations

import re

import pytest

from barleydem import scenario
from barleydem.engines import get_engine
from barleydem.virtual.repose import _common

SPEED = 0.5  # m/s, each sphere of the head-on pair and the one falling onto the plate

INPUT = """\
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
hard_particles yes
soft_particles yes
region domain block -0.01 0.01 -0.01 0.01 0.0 0.02 units box
create_box 2 domain
neighbor {skin} bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype {youngs_stem} {youngs_steel}
fix m2 all property/global poissonsRatio peratomtype {poisson_stem} {poisson_steel}
fix m3 all property/global coefficientRestitution peratomtypepair 2 {e_ss} {e_sw} {e_sw} {e_sw}
fix m4 all property/global coefficientFriction peratomtypepair 2 {mu_ss} {mu_sw} {mu_sw} {mu_sw}
fix m5 all property/global coefficientRollingFriction peratomtypepair 2 {rr_ss} {rr_sw} {rr_sw} {rr_sw}
pair_style gran model hertz tangential history rolling_friction {rolling}
pair_coeff * *
timestep {dt}
fix floor all wall/gran model hertz tangential history rolling_friction {rolling} primitive type 2 zplane 0.0
create_atoms 1 single {xa} 0.0 0.01 units box
create_atoms 1 single {xb} 0.0 0.01 units box
create_atoms 1 single 0.0 0.0 {z0} units box
set atom * diameter {d}
set atom * density {rho}
set atom 1 vx {v}
set atom 2 vx -{v}
set atom 3 vz -{v}
fix integr all nve/sphere
run {steps}
variable v1 equal vx[1]
variable v3 equal vz[3]
print "RESTITUTION ${{v1}} ${{v3}}"
"""


def restitution(tmp_path, dt_fraction: float, sc=None) -> tuple[float, float]:
    """(sphere-sphere, sphere-plate) restitution measured by LIGGGHTS at this time step (quick-rigid's
    materials, or ``sc``'s)."""
    p = (sc or scenario.load("quick-rigid")).with_params({"dt_rayleigh_fraction": dt_fraction}).params
    c = _common(p)
    d = p.sphere_diameter_mm * 1e-3
    gap = 1.5 * d  # the spheres start apart and meet after gap / SPEED (4.8 ms at 0.5 m/s)
    text = INPUT.format(skin=c["skin"], youngs_stem=c["youngs_stem"], youngs_steel=c["youngs_steel"],
                        poisson_stem=c["poisson_stem"], poisson_steel=c["poisson_steel"],
                        e_ss=c["restitution_ss"], e_sw=c["restitution_sw"], mu_ss=c["friction_ss"],
                        mu_sw=c["friction_sw"], rr_ss=c["rolling_ss"], rr_sw=c["rolling_sw"],
                        rolling=p.rolling_model, dt=c["dt"], xa=-(gap / 2 + d / 2), xb=gap / 2 + d / 2,
                        z0=d / 2 + gap, d=d, rho=p.density_kg_m3, v=SPEED,
                        steps=round(0.02 / c["dt"]))
    run_dir = tmp_path / f"dt{dt_fraction}-G{p.shear_modulus_Pa:g}"
    run_dir.mkdir()
    (run_dir / "in.restitution").write_text(text)
    get_engine("liggghts").run(run_dir, "in.restitution", timeout=120)
    m = re.search(r"^RESTITUTION (\S+) (\S+)", (run_dir / "log.engine").read_text(), re.M)
    assert m, f"no RESTITUTION line in {run_dir / 'log.engine'}"
    return -float(m.group(1)) / SPEED, float(m.group(2)) / SPEED


@pytest.mark.engine
def test_the_scenario_time_step_returns_the_set_restitution(tmp_path):
    p = scenario.load("quick-rigid").params
    assert p.dt_rayleigh_fraction == 0.25 and p.shear_modulus_Pa == 1.0e6
    e_ss, e_sw = restitution(tmp_path, p.dt_rayleigh_fraction)
    # within 10 % of the input, and low (the integration loses energy; measured -8 %): on the heap
    # angle that is ~0.1 deg, by the study's x1 effect (-1.13 deg for restitution 0.2 -> 0.5)
    for e, set_e in ((e_ss, p.restitution_ss), (e_sw, p.restitution_sw)):
        assert 0.90 * set_e <= e < set_e
    # and it converges to the input: half this step is within 3 % of it
    fine = restitution(tmp_path, p.dt_rayleigh_fraction / 2)
    assert fine[0] == pytest.approx(p.restitution_ss, rel=0.03) and fine[1] == pytest.approx(p.restitution_sw, rel=0.03)


@pytest.mark.engine
def test_at_the_studys_stiffness_the_same_fraction_returns_it_within_5_percent(tmp_path):
    """The study's 3.87 MPa stems at 0.25 of their Rayleigh time (a contact in ~14 steps)."""
    p = scenario.load("quick-rigid").params
    stiff = scenario.load("quick-rigid").with_params({"shear_modulus_Pa": 3.87e6})
    got = restitution(tmp_path, p.dt_rayleigh_fraction, stiff)
    assert got[0] == pytest.approx(p.restitution_ss, rel=0.05) and got[1] == pytest.approx(p.restitution_sw, rel=0.05)


@pytest.mark.engine
def test_half_the_rayleigh_time_misses_the_restitution_by_several_percent(tmp_path):
    """Why the scenarios keep 0.25: at 0.5 one collision's restitution is off by more than 5 %."""
    p = scenario.load("quick-rigid").params
    e_ss, e_sw = restitution(tmp_path, 0.5)
    worst = max(abs(e_ss / p.restitution_ss - 1), abs(e_sw / p.restitution_sw - 1))
    assert worst > 0.05
