"""The rolling torque's lever arm against a hand calculation: one stem rolled across the plate.

A straight stem lying on the steel plate is set rolling about its own axis without slipping
(v0 across its axis, omega0 = v0 / r).  Once the ``epsd2`` spring has reached its limit (a
rotation of ~1e-4 rad), the rolling torque is the limit ``mu_r F_n arm`` summed over the spheres
on the plate, ``T = mu_r m g arm``, with ``arm = r`` for LIGGGHTS' own arm (the wall contact's
effective radius) and the stem's mean contact arm about its centre of mass for
``rolling_arm = "centre_of_mass"`` (the study's code).

* It keeps rolling while the friction can supply the force that rolling needs,
  ``T / (r (1 + k)) <= mu m g`` with ``k = I / (m r^2)``; the kinetic energy
  ``(m + I / r^2) v0^2 / 2`` is then spent over the rolled distance ``d`` (a rotation ``d / r``):
  ``d = v0^2 r (1 + k) / (2 mu_r g arm)``.
* Otherwise it skids at once: the spin stops first and is held at zero by the rolling torque
  (which exceeds the friction's ``mu m g r``), and the stem slides ``d = v0^2 / (2 mu g)``.

At the study's calibrated stem-steel values (mu_r 0.2, mu 0.53) LIGGGHTS' own arm rolls and the
centre-of-mass arm skids: a stem on the plate does not roll at all with the study's rolling model.
``k`` of the sphere chain is integrated here independently of the engine, as a solid of
revolution (the union of the spheres along the axis).  The engine runs the coefficients the repose
templates are given (:func:`barleydem.virtual.repose.rolling_scales`).
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from barleydem import scenario
from barleydem.engines import get_engine
from barleydem.virtual import geometry
from barleydem.virtual.repose import (STEEL_TYPE, _common, _rolling_values, _type_matrices, contact_arm,
                                      n_atom_types, rolling_scales)

G = 9.81
LENGTH_MM = 30.0

INPUT = """\
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
hard_particles yes
soft_particles yes
region domain block -0.025 0.025 -0.03 0.03 -0.002 0.04 units box
create_box {ntypes} domain
neighbor {skin} bin
neigh_modify delay 0
{variables}
fix m1 all property/global youngsModulus peratomtype {youngs}
fix m2 all property/global poissonsRatio peratomtype {poisson}
fix m3 all property/global coefficientRestitution peratomtypepair {ntypes} {restitution}
fix m4 all property/global coefficientFriction peratomtypepair {ntypes} {friction}
fix m5 all property/global coefficientRollingFriction peratomtypepair {ntypes} {rolling}
pair_style gran model hertz tangential history rolling_friction {model}
pair_coeff * *
timestep {dt}
fix gravi all gravity 9.81 vector 0.0 0.0 -1.0
fix floor all wall/gran model hertz tangential history rolling_friction {model} primitive type {steel} zplane 0.0
fix pts all particletemplate/multisphere 15485863 atom_type {stem_type} density constant {rho} nspheres {nsph} ntry 1000000 spheres file stem.txt scale 1.0 type 1
fix pdd all particledistribution/discrete/numberbased 32452843 1 pts 1.0
region ins block -0.002 0.002 -0.002 0.002 {zlo} {zhi} units box
fix ins all insert/pack seed 49979687 distributiontemplate pdd insert_every once overlapcheck yes all_in no orientation constant 1.0 0.0 0.0 0.0 vel constant 0.0 {v0} 0.0 omega constant {w0} 0.0 0.0 region ins particles_in_region 1 ntry_mc 2000000 check_dist_from_subdomain_border no
fix integr all multisphere
compute ym all reduce ave y
compute vym all reduce ave vy
variable ycm equal c_ym
variable vy equal c_vym
# on the thermo line, so that the computes are current at the end of each run
thermo_style custom step c_ym c_vym
thermo 1000
run 1
print "ROLL_START ${{ycm}} ${{vy}}"
run {steps}
print "ROLL_END ${{ycm}} ${{vy}}"
"""


def inertia_ratio(centres: np.ndarray, r: float, n: int = 200_001) -> float:
    """I / (m r^2) about the axis of a straight chain of spheres of radius ``r`` (solid of revolution)."""
    x = centres[:, 0]
    z = np.linspace(x.min() - r, x.max() + r, n)
    rho2 = np.clip(r * r - (z[:, None] - x[None, :]) ** 2, 0.0, None).max(axis=1)  # radius^2 of the union
    return float(np.trapezoid(0.5 * rho2 ** 2, z) / (r * r * np.trapezoid(rho2, z)))


def predicted_distance(v0: float, mu_r: float, mu: float, r: float, arm: float, k: float) -> tuple[float, str]:
    """Hand calculation of the distance and the regime (module doc)."""
    if mu_r * arm <= mu * r * (1.0 + k):
        return v0 ** 2 * r * (1.0 + k) / (2.0 * mu_r * G * arm), "rolls"
    return v0 ** 2 / (2.0 * mu * G), "skids"


def roll(tmp_path, arm_kind: str, v0: float, contact: dict) -> tuple[float, float, dict]:
    """(distance rolled, final speed, numbers for the prediction) for one stem on the plate."""
    p = scenario.load("quick-rigid").with_params({"stem_lengths_mm": (LENGTH_MM,), "n_stems": 3,
                                                  "rolling_arm": arm_kind, **contact}).params
    c = _common(p)
    d, r = p.sphere_diameter_mm * 1e-3, 0.5 * p.sphere_diameter_mm * 1e-3
    centres = geometry.stem_centres(LENGTH_MM * 1e-3, d, p.sphere_spacing_mm * 1e-3)
    values = {**c, **_rolling_values(p)}
    mats = _type_matrices(p, ("p_friction_ss", "p_friction_sw"))

    def refs(names):
        return " ".join(f"${{{n}}}" for n in names)

    used = set(mats["youngs"] + mats["poisson"] + mats["m_restitution"] + mats["m_friction"] + mats["m_rolling"])
    variables = "\n".join(f"variable {n} equal {values[n[2:]]!r}" for n in sorted(used))
    text = INPUT.format(ntypes=mats["ntypes"], skin=c["skin"], variables=variables, youngs=refs(mats["youngs"]),
                        poisson=refs(mats["poisson"]), restitution=refs(mats["m_restitution"]),
                        friction=refs(mats["m_friction"]), rolling=refs(mats["m_rolling"]), model=p.rolling_model,
                        dt=c["dt"], steel=STEEL_TYPE, stem_type=1, rho=p.density_kg_m3, nsph=len(centres),
                        zlo=r + 2e-5, zhi=r + 1e-4, v0=v0, w0=-v0 / r,
                        steps=round(4 * max(predicted_distance(v0, p.rolling_sw, p.friction_sw, r, r, 0.5)[0],
                                             v0 ** 2 / (2 * p.friction_sw * G)) / v0 / c["dt"]))
    run_dir = tmp_path / arm_kind
    run_dir.mkdir()
    geometry.write_stem(run_dir / "stem.txt", centres, d)
    (run_dir / "in.roll").write_text(text)
    get_engine("liggghts").run(run_dir, "in.roll", timeout=300)
    log = (run_dir / "log.engine").read_text()
    start = re.search(r"^ROLL_START (\S+) (\S+)", log, re.M)
    end = re.search(r"^ROLL_END (\S+) (\S+)", log, re.M)
    assert start and end, f"no ROLL_START/ROLL_END in {run_dir / 'log.engine'}"
    arm = r if arm_kind == "contact_radius" else contact_arm(centres, r)
    k = inertia_ratio(centres, r)
    pred, regime = predicted_distance(v0, p.rolling_sw, p.friction_sw, r, arm, k)
    return float(end.group(1)) - float(start.group(1)), float(end.group(2)), {
        "pred": pred, "regime": regime, "arm": arm, "k": k}


def test_contact_arm_is_the_mean_distance_of_side_contacts_from_the_centre():
    r = 8e-4
    # two spheres 2 mm either side of the centre: every side contact is sqrt(2^2 + 0.8^2) mm away
    assert contact_arm(np.array([[-2e-3, 0, 0], [2e-3, 0, 0]]), r) == pytest.approx(math.hypot(2e-3, r))
    # a long straight stem: the mean |s| of a uniform chain tends to a quarter of its length
    c = geometry.stem_centres(0.04, 1.6e-3, 0.8e-3)
    assert contact_arm(c, r) == pytest.approx((0.04 - 1.6e-3) / 4, rel=0.03)


def test_rolling_scales_give_the_arm_over_the_effective_radius():
    p = scenario.load("quick-rigid").with_params({"rolling_arm": "centre_of_mass"}).params
    sc = rolling_scales(p)
    assert n_atom_types(p) == 4  # three length classes and the steel
    r = 0.5 * p.sphere_diameter_mm * 1e-3
    arms = [contact_arm(geometry.stem_centres(L * 1e-3, 2 * r, p.sphere_spacing_mm * 1e-3), r)
            for L in p.stem_lengths_mm]
    assert sc[(1, STEEL_TYPE)] == pytest.approx(arms[0] / r)                    # wall: R_eff = r
    assert sc[(STEEL_TYPE, 4)] == pytest.approx(arms[2] / r)
    assert sc[(1, 3)] == pytest.approx(0.5 * (arms[0] + arms[1]) / (0.5 * r))  # stem-stem: R_eff = r/2
    # LIGGGHTS' own arm leaves every coefficient as given, with the single stem type of old
    q = scenario.load("quick-rigid").params
    assert n_atom_types(q) == 2 and set(rolling_scales(q).values()) == {1.0}


def test_inertia_ratio_of_one_sphere_is_two_fifths():
    assert inertia_ratio(np.zeros((1, 3)), 8e-4) == pytest.approx(0.4, rel=1e-4)


@pytest.mark.engine
@pytest.mark.parametrize("arm_kind, v0, contact, regime", [
    ("contact_radius", 0.1, {}, "rolls"),                                             # the scenario's 0.2, 0.53
    ("centre_of_mass", 0.2, {"rolling_sw": 0.05, "friction_sw": 0.9}, "rolls"),
    ("centre_of_mass", 0.3, {}, "skids"),                                             # the scenario's 0.2, 0.53
])
def test_a_rolled_stem_stops_where_the_rolling_torque_says(tmp_path, arm_kind, v0, contact, regime):
    dist, v_end, n = roll(tmp_path, arm_kind, v0, contact)
    assert n["regime"] == regime
    assert abs(v_end) < 0.01 * v0, f"still moving at {v_end} m/s"
    # within 10 %: the spring phase, the settling drop of at most 0.1 mm and the Monte Carlo inertia
    # of the multisphere body are the differences from the hand calculation
    assert dist == pytest.approx(n["pred"], rel=0.10), (
        f"moved {dist * 1e3:.2f} mm, hand calculation {n['pred'] * 1e3:.2f} mm ({n['regime']}; "
        f"arm {n['arm'] * 1e3:.2f} mm, I/(m r^2) {n['k']:.3f})")
