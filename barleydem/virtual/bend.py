r"""The flexible-stem three-point bend test on LAMMPS BPM (``bond_style bpm/rotational``).

Set-up (SI units, stem axis x, load along -z, tool axes along y): a bonded stem of
spheres (:mod:`barleydem.stem`) rests on two cylindrical supports ``span`` apart; a
cylindrical indenter above mid-span moves down at ``indenter_speed_m_s`` after a smooth
start (constant acceleration over ``ramp_mm``).  Tools are ``fix wall/gran/region``
cylinders with Hertz-Mindlin contacts; stem-stem contacts between unbonded spheres are
``pair_style granular`` Hertz-Mindlin.  No gravity: the stem's weight (2e-4 N) is
negligible against the loads, but with mass scaling it would not be.

Parallel-bond factors -> ``bpm/rotational``
--------------------------------------------
The study's parallel-bond (EDEM "Hertz-Mindlin with bonding") factors are x7 normal
stiffness per area k_n (N/m^3), x8 tangential stiffness per area k_t (N/m^3), x9 critical
normal stress sigma_c (Pa), x10 critical tangential stress tau_c (Pa) and x11 bond radius R
(m).  A bond is a cylinder of radius R with

.. math::

   A = \pi R^2, \qquad I = \pi R^4 / 4, \qquad J = \pi R^4 / 2

(area, second moment, polar moment), and ``bpm/rotational`` takes

.. math::

   k_r = x_7 A,\quad k_s = x_8 A,\quad k_b = x_7 I,\quad k_t = x_8 J,

   F_{r,c} = \sigma_c A,\quad \tau_{b,c} = \sigma_c I / R,\quad
   F_{s,c} = \tau_c A,\quad \tau_{t,c} = \tau_c J / R .

``bond_coeff`` order (from the LAMMPS source, ``BondBPMRotational::coeff``; the doc page
lists the critical torques the other way round): ``Kr Ks Kt Kb Fcr Fcs Tct Tcb gn gs gr gt``.

Breaking criterion (scenario switch ``breaking``)
--------------------------------------------------
The parallel bond breaks when the larger of its two peak stresses reaches its strength:
``sigma = F_n/A + |M_b| R/I >= sigma_c`` (tension positive) **or**
``tau = |F_s|/A + |M_t| R/J >= tau_c``.  LAMMPS breaks a bpm/rotational bond when the *sum*
``B = F_r/F_rc + |F_s|/F_sc + |T_b|/T_bc + |T_t|/T_tc >= 1`` (F_r positive in tension).
With the mapping above, ``F_r/F_rc + |T_b|/T_bc = sigma/sigma_c`` exactly and
``|F_s|/F_sc + |T_t|/T_tc = tau/tau_c``, so LAMMPS's B is ``sigma/sigma_c + tau/tau_c``.

``breaking = "sum"`` (LAMMPS native)
    B = sigma/sigma_c + tau/tau_c.  Equals the parallel bond only when one stress is
    negligible; with both present it breaks earlier (by up to a factor 2 in load when
    sigma/sigma_c = tau/tau_c).  x10 acts.
``breaking = "normal"``
    The shear limits are raised by ``SHEAR_OFF`` (1e12) so B = sigma/sigma_c: exactly the
    parallel bond's normal-stress criterion.  It reproduces the parallel bond whenever bonds
    fail in tension-bending (the expected mode in three-point bending of a slender stem);
    it cannot reproduce shear failure, and x10 has no effect.
Neither setting is max(sigma/sigma_c, tau/tau_c) in general: LAMMPS has no per-bond
user criterion, and the bond torques are not available to the input script.

Damping, time step, mass scaling
--------------------------------
Bond damping is ``bond_damping`` (zeta) of the critical value of a two-sphere bond in each
mode (gn = zeta 2 sqrt(k_r m/2), gs likewise with k_s, gr = 2 zeta 2 sqrt(k_b I_p/2) / d,
gt = 2 zeta 2 sqrt(k_t I_p/2), I_p = m d^2/10).  The time step is ``dt_fraction`` of the
explicit stability limit 2/omega_max, with omega_max^2 a Gershgorin bound over the most
bonded sphere, the largest of 2 n_b (k_r + k_s)/m and 2 n_b (k_b + k_t + k_s d^2/2)/I_p;
so it follows the stiffest bond.  Mass scaling multiplies the density by
``density_scale``: dt grows by its square root and the loading time counts only through
``indenter_speed * sqrt(density_scale)``.  ``benchmarks/bend_speed_study.py`` measures how
far the peak load moves when the speed is halved: quick-flexible (0.04 m/s, x2000) moves
-1.4 % to 0.02 m/s and -0.25 % from there to 0.01 m/s.  A useful yardstick across set-ups is
omega_1 t_peak (first bending mode of the span times the loading time to the peak): ~50 for
both quick-flexible and paper-flexible (0.005 m/s, x1000, 60 mm span).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from barleydem.engines.dumps import DumpError, read_columns, read_local, read_markers
from barleydem.virtual.templates import render
from .. import stem as stemgen
from .base import ResultError, VirtualTest, check_echo
from .contacts import contact
from ..engines.base import LostAtoms, tail
from ..fields import ScenarioError, spec
from ..responses import bend as reducer

if TYPE_CHECKING:  # imported where it is used, so that the CLI starts without it
    import pandas as pd

TEMPLATE = "bend.lammps"
SHEAR_OFF = 1.0e12  # factor on the shear limits that removes them from LAMMPS's sum
CURVE_COLUMNS = ["step", "time", "disp", "load", "support", "deflection", "bonds"]


@dataclass(frozen=True)
class BendParams:
    """Parameters of the bend test (validated from ``[params]`` of a scenario)."""

    # --- stem
    stem_length_mm: float = spec(3.0, 1000.0, default=100.0, unit="mm", doc="stem (test piece) length")
    stem_diameter_mm: float = spec(0.2, 50.0, default=1.8, unit="mm", doc="outer stem diameter")
    particle_diameter_mm: float = spec(0.05, 20.0, default=1.0, unit="mm", doc="bonded sphere diameter")
    section: str = spec(default="hollow", choices=("hollow", "solid"), doc="hollow rings, or rings + core")
    spheres_per_ring: int = spec(0, 200, default=0, doc="spheres in the outer ring; 0 = fewest that touch")
    bond_cutoff: float = spec(1.0, 1.9, default=1.05, doc="bond sphere pairs closer than this x diameter")
    jitter_mm: float = spec(0.0, 0.05, default=0.0, unit="mm",
                            doc="random displacement (sd) of every sphere, seeded; 0 = perfect lattice")
    density_kg_m3: float = spec(1.0, 20000.0, default=125.0, unit="kg/m3", doc="stem (sphere) density")
    initial_bow_mm: float = spec(-10.0, 10.0, default=0.0, unit="mm",
                                 doc="mid-span bow of the unloaded stem over the supports (negative = sagging); "
                                     "|bow| <= span/4")
    # --- bonds: the study's factors x7..x11
    normal_stiffness_N_m3: float = spec(1e6, 1e18, default=2.5e10, unit="N/m3", doc="x7 normal stiffness per area")
    shear_stiffness_N_m3: float = spec(1e6, 1e18, default=6.0e9, unit="N/m3", doc="x8 tangential stiffness per area")
    normal_strength_Pa: float = spec(1e3, 1e14, default=5.0e8, unit="Pa", doc="x9 critical normal stress")
    shear_strength_Pa: float = spec(1e3, 1e14, default=5.0e8, unit="Pa", doc="x10 critical tangential stress")
    bond_radius_mm: float = spec(0.01, 10.0, default=0.35, unit="mm", doc="x11 bond radius")
    breaking: str = spec(default="sum", choices=("sum", "normal"),
                         doc="sum: LAMMPS sum of ratios; normal: parallel-bond normal-stress criterion only")
    bond_damping: float = spec(0.0, 1.0, default=0.1, doc="bond damping, fraction of critical")
    # --- tools and contacts
    span_mm: float = spec(1.0, 1000.0, default=40.0, unit="mm", doc="support distance")
    support_radius_mm: float = spec(0.1, 50.0, default=2.0, unit="mm")
    indenter_radius_mm: float = spec(0.1, 50.0, default=2.0, unit="mm")
    contact_youngs_Pa: float = spec(1e4, 1e12, default=10.31e6, unit="Pa",
                                    doc="Young's modulus of stem and tools in contacts (LAMMPS mixes it with itself)")
    contact_poisson: float = spec(0.0, 0.499, default=0.33)
    restitution_sw: float = contact("restitution", "sw", 0.35)
    friction_sw: float = contact("friction", "sw", 0.6)
    restitution_ss: float = contact("restitution", "ss", 0.35, "{} (unbonded spheres)")
    friction_ss: float = contact("friction", "ss", 0.7, "{} (unbonded spheres)")
    # --- loading and numerics
    indenter_speed_m_s: float = spec(1e-6, 10.0, default=0.005, unit="m/s")
    ramp_mm: float = spec(0.0, 10.0, default=0.05, unit="mm", doc="indenter travel over which the speed ramps up")
    gap_mm: float = spec(0.0, 5.0, default=0.01, unit="mm", doc="initial indenter gap above the stem")
    max_travel_mm: float = spec(0.01, 200.0, default=20.0, unit="mm", doc="longest indenter travel")
    stop_drop_fraction: float = spec(0.0, 1.0, default=0.5,
                                     doc="after a bond broke, stop when the load falls below this x peak")
    post_peak_mm: float = spec(0.0, 200.0, default=3.0, unit="mm",
                               doc="after a bond broke, stop this far past the peak")
    density_scale: float = spec(1.0, 1e9, default=1.0, doc="mass scaling factor on the density")
    dt_fraction: float = spec(0.01, 0.9, default=0.2, doc="time step as a fraction of the stability limit")
    sample_mm: float = spec(1e-4, 1.0, default=0.01, unit="mm", doc="indenter travel between curve samples")
    check_mm: float = spec(1e-3, 10.0, default=0.05, unit="mm", doc="travel between stop checks")
    smooth_mm: float = spec(0.0, 10.0, default=0.1, unit="mm", doc="moving-average window for the peak")
    fit_lo: float = spec(0.0, 0.9, default=0.1, doc="stiffness fit from this fraction of the peak ...")
    fit_hi: float = spec(0.05, 1.0, default=0.4, doc="... to this fraction (rising branch)")

    def check(self, source: str, section: str) -> None:
        """Cross-field checks (called by the scenario loader)."""
        if self.particle_diameter_mm > self.stem_diameter_mm:
            raise ScenarioError(source, f"{section}.particle_diameter_mm",
                                f"must be <= stem_diameter_mm ({self.stem_diameter_mm})")
        if self.span_mm + 2 * self.particle_diameter_mm >= self.stem_length_mm:
            raise ScenarioError(source, f"{section}.span_mm",
                                f"the stem ({self.stem_length_mm} mm) must overhang both supports")
        if self.fit_hi <= self.fit_lo:
            raise ScenarioError(source, f"{section}.fit_hi", f"must exceed fit_lo ({self.fit_lo})")
        if self.check_mm < self.sample_mm:
            raise ScenarioError(source, f"{section}.check_mm", f"must be >= sample_mm ({self.sample_mm})")
        if abs(self.initial_bow_mm) > 0.25 * self.span_mm:
            raise ScenarioError(source, f"{section}.initial_bow_mm",
                                f"{self.initial_bow_mm} is out of range: |bow| must be <= span_mm/4 "
                                f"({0.25 * self.span_mm:g} mm)")
        if self.ramp_mm >= self.max_travel_mm:
            raise ScenarioError(source, f"{section}.ramp_mm", "must be shorter than max_travel_mm")


@dataclass(frozen=True)
class BondCoefficients:
    """``bond_coeff`` values of ``bpm/rotational`` (SI) and the section constants behind them."""

    A: float
    I: float
    J: float
    kr: float
    ks: float
    kt: float
    kb: float
    fcr: float
    fcs: float
    tct: float
    tcb: float

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


def bond_coefficients(x7: float, x8: float, x9: float, x10: float, radius: float,
                      breaking: str = "sum") -> BondCoefficients:
    """Map parallel-bond factors to ``bpm/rotational`` (see the module docstring).

    Parameters
    ----------
    x7, x8 : normal and tangential stiffness per area (N/m^3)
    x9, x10 : critical normal and tangential stress (Pa)
    radius : bond radius R (m)
    breaking : "sum" (LAMMPS native) or "normal" (shear limits removed)
    """
    if breaking not in ("sum", "normal"):
        raise ValueError(f"breaking must be 'sum' or 'normal', got {breaking!r}")
    A = math.pi * radius ** 2
    I = math.pi * radius ** 4 / 4.0
    J = math.pi * radius ** 4 / 2.0
    off = SHEAR_OFF if breaking == "normal" else 1.0
    return BondCoefficients(A=A, I=I, J=J, kr=x7 * A, ks=x8 * A, kt=x8 * J, kb=x7 * I,
                            fcr=x9 * A, fcs=x10 * A * off, tct=x10 * J / radius * off, tcb=x9 * I / radius)


class BendTest(VirtualTest):
    """Three-point bending of a bonded-particle stem."""

    name = "bend"
    engine = "lammps"
    templates = (TEMPLATE,)
    Params = BendParams
    RESPONSES = ("peak_load_N", "stiffness_N_per_m", "beam_stiffness_N_per_m", "disp_at_peak_mm",
                 "load_drop_fraction", "energy_to_peak_mJ", "bonds_broken")

    # ------------------------------------------------------------------ inputs
    def build_stem(self, p: BendParams, seed: int = 0) -> stemgen.Stem:
        """The stem of these parameters (jittered with ``seed`` when ``jitter_mm > 0``)."""
        mm = 1e-3
        rng = np.random.default_rng(seed)
        return stemgen.make_stem(p.stem_length_mm * mm, p.stem_diameter_mm * mm, p.particle_diameter_mm * mm,
                                 p.section, p.spheres_per_ring, p.bond_cutoff, p.jitter_mm * mm, rng,
                                 bow=p.initial_bow_mm * mm, bow_span=p.span_mm * mm)

    def coefficients(self, p: BendParams) -> BondCoefficients:
        return bond_coefficients(p.normal_stiffness_N_m3, p.shear_stiffness_N_m3, p.normal_strength_Pa,
                                 p.shear_strength_Pa, p.bond_radius_mm * 1e-3, p.breaking)

    def time_step(self, p: BendParams, stem: stemgen.Stem) -> float:
        """``dt_fraction`` x 2/omega_max (Gershgorin bound over the most bonded sphere)."""
        c = self.coefficients(p)
        d = stem.diameter
        m = p.density_kg_m3 * p.density_scale * math.pi * d ** 3 / 6.0
        ip = 0.1 * m * d ** 2
        nb = int(stem.bonds_per_atom().max())
        w2 = max(2 * nb * (c.kr + c.ks) / m, 2 * nb * (c.kb + c.kt + 0.5 * c.ks * d ** 2) / ip)
        return p.dt_fraction * 2.0 / math.sqrt(w2)

    def derived(self, p: BendParams, stem: stemgen.Stem) -> dict[str, float | int]:
        """Every number the template uses (all echoed into the engine log)."""
        mm = 1e-3
        c = self.coefficients(p)
        d = stem.diameter
        rho = p.density_kg_m3 * p.density_scale
        m = rho * math.pi * d ** 3 / 6.0
        ip = 0.1 * m * d ** 2
        z = p.bond_damping
        dt = self.time_step(p, stem)
        v = p.indenter_speed_m_s
        zlo, zhi = stem.surface_z()
        if p.initial_bow_mm != 0.0:
            zlo, zhi = tool_heights(stem, 0.5 * p.span_mm * mm)
        rs, ri = p.support_radius_mm * mm, p.indenter_radius_mm * mm
        sample_steps = max(1, round(p.sample_mm * mm / (v * dt)))
        avg_n = min(10, sample_steps)
        avg_every = sample_steps // avg_n
        sample_steps = avg_n * avg_every
        chunk_steps = sample_steps * max(1, round(p.check_mm / p.sample_mm))
        chunk_travel = chunk_steps * dt * v
        ramp = p.ramp_mm * mm
        max_chunks = math.ceil((p.max_travel_mm * mm + ramp + p.gap_mm * mm) / chunk_travel) + 2
        half_w = 0.5 * p.stem_diameter_mm * mm + 10 * d
        slab = 1.01 * stem.pitch
        xs = 0.5 * p.span_mm * mm
        return {
            "kr": c.kr, "ks": c.ks, "kt": c.kt, "kb": c.kb,
            "fcr": c.fcr, "fcs": c.fcs, "tct": c.tct, "tcb": c.tcb,
            "gn": z * 2.0 * math.sqrt(c.kr * m / 2.0), "gs": z * 2.0 * math.sqrt(c.ks * m / 2.0),
            "gr": 2.0 * z * 2.0 * math.sqrt(c.kb * ip / 2.0) / d, "gt": 2.0 * z * 2.0 * math.sqrt(c.kt * ip / 2.0),
            "n_atoms": stem.n_atoms, "n_bonds": stem.n_bonds, "density": rho, "dt": dt,
            "contact_E": p.contact_youngs_Pa, "contact_nu": p.contact_poisson,
            "e_sw": p.restitution_sw, "mu_sw": p.friction_sw, "e_ss": p.restitution_ss, "mu_ss": p.friction_ss,
            "skin": 0.3 * d, "comm_cutoff": 3.0 * p.bond_cutoff * d,
            "xs": xs, "zs": zlo - rs, "rs": rs, "zi": zhi + ri + p.gap_mm * mm, "ri": ri, "tool_half": half_w,
            "slab": slab,
            "speed": v, "ramp_t": 2.0 * ramp / v if ramp > 0 else 0.0,
            "max_travel": p.max_travel_mm * mm, "post_peak": p.post_peak_mm * mm,
            "stop_fraction": p.stop_drop_fraction,
            "sample_steps": sample_steps, "avg_every": avg_every, "avg_n": avg_n,
            "chunk_steps": chunk_steps, "max_chunks": max_chunks,
            "tail_steps": chunk_steps * max(1, math.ceil(2.0 * p.smooth_mm / p.check_mm)), "thermo_every": 20 * chunk_steps,
        }

    def write_inputs(self, params: BendParams, seed: int, run_dir: Path) -> str:
        p = params
        run_dir = Path(run_dir)
        stem = self.build_stem(p, seed)
        der = self.derived(p, stem)
        stemgen.write_data(run_dir / "stem.data", stem, der["density"],
                           pad=p.stem_diameter_mm * 1e-3 + 2 * max(p.support_radius_mm, p.indenter_radius_mm) * 1e-3)
        text = render(TEMPLATE, {"echo": sorted(der.items())})
        (run_dir / "in.bend").write_text(text)
        return "in.bend"

    # ------------------------------------------------------------------ results
    def read(self, run_dir: Path, params: BendParams, seed: int) -> dict[str, Any]:
        import pandas as pd

        run_dir = Path(run_dir)
        p = params
        stem = self.build_stem(p, seed)
        der = self.derived(p, stem)
        markers = read_markers(run_dir / "log.engine")
        check_atom_count(markers, run_dir)
        check_echo(markers["params"], der, run_dir)
        end = markers["events"].get("END")
        start = markers["events"].get("START")
        if end is None or start is None:
            raise ResultError(f"{run_dir}: the run did not reach its end (no BARLEYDEM_END in log.engine)")
        try:
            raw = read_columns(run_dir / "curve.txt", CURVE_COLUMNS)
        except DumpError as exc:
            raise ResultError(str(exc)) from None
        if len(raw) < 5:
            raise ResultError(f"{run_dir}: load curve has only {len(raw)} samples")
        bonds0 = int(float(start["bonds"]))
        curve = pd.DataFrame({
            "time_s": raw["time"], "disp_mm": 1e3 * raw["disp"], "load_N": raw["load"],
            "support_N": raw["support"], "deflection_mm": 1e3 * raw["deflection"],
            "bonds": raw["bonds"], "bonds_broken": bonds0 - raw["bonds"],
        })
        curve.to_csv(run_dir / "load_curve.csv", index=False, float_format="%.9g")
        broken = read_broken(run_dir / "broken.txt", der["dt"], curve)
        broken.to_csv(run_dir / "broken_bonds.csv", index=False, float_format="%.9g")
        res = reducer.analyse(curve["disp_mm"].to_numpy(), curve["load_N"].to_numpy(),
                              deflection_mm=curve["deflection_mm"].to_numpy(),
                              support_N=curve["support_N"].to_numpy(),
                              smooth_mm=p.smooth_mm, fit_lo=p.fit_lo, fit_hi=p.fit_hi)
        bonds_end = int(float(end["bonds"]))
        self.check_tunnelling(end, der, run_dir)
        out = {
            "n_particles": stem.n_atoms, "n_bonds": stem.n_bonds, "spheres_per_ring": stem.spheres_per_ring,
            "ring_pitch_mm": 1e3 * stem.pitch,
            "bonds_broken": bonds0 - bonds_end,
            "bonds_broken_listed": int(len(broken)),
            "ended_by": end.get("ended_by", "unknown"),
            "travel_mm": 1e3 * float(end.get("disp", "nan")),
            "dt_s": der["dt"], "steps": int(float(end.get("step", 0))),
        }
        bt = self.beam_theory(p)
        out["beam_theory_N_per_m"] = bt["stiffness_N_per_m"]
        out["beam_theory_peak_N"] = bt["peak_load_N"]
        out["section_EI_Nm2"] = bt["ei_Nm2"]
        out.update(res)
        if out["bonds_broken"] > 0 and len(broken):
            out["disp_first_break_mm"] = float(broken["disp_mm"].min())
        if bonds0 != stem.n_bonds:
            raise ResultError(f"{run_dir}: LAMMPS read {bonds0} bonds, the generator wrote {stem.n_bonds}")
        return out

    @staticmethod
    def check_tunnelling(end: dict[str, str], der: dict[str, float], run_dir: Path) -> None:
        """Refuse a run in which spheres passed through a tool.

        A Hertz overlap larger than the sphere radius (soft contact modulus, high load) lets
        a sphere centre cross a tool's axis; the contact force then pushes it through and the
        load falls to zero without a bond breaking, which would pass for a fracture.  The
        template stops such a run (``ended_by=tunnel``) at the first stop check that finds a
        sphere centre beyond a tool axis within the tool's width.
        """
        if end.get("ended_by") == "tunnel" or float(end.get("tunnelled", "0")) > 0:
            raise ResultError(f"{run_dir}: spheres passed through a tool (Hertz overlap beyond the sphere "
                              f"radius): raise contact_youngs_Pa or the tool radii, or lower the loads")

    def beam_theory(self, p: BendParams) -> dict[str, float]:
        """Independent small-deflection estimates from the bond lattice (no LAMMPS).

        A piece of 41 rings is solved in pure bending (:func:`barleydem.stem.pure_bending`):
        ``ei_Nm2`` is its effective E I, ``stiffness_N_per_m`` = 48 E I / L^3, and
        ``peak_load_N`` = 4 M_b / L with M_b the moment at which the most loaded bond of the
        middle half reaches B = 1 under this scenario's breaking criterion (Euler-Bernoulli
        three-point bending; the shear force of the point load and the stress concentration
        under the indenter are ignored).
        """
        c = self.coefficients(p)
        mm = 1e-3
        d = p.particle_diameter_mm * mm
        pitch = self.build_stem(p).pitch
        piece = stemgen.make_stem(40 * pitch + d, p.stem_diameter_mm * mm, d, p.section, p.spheres_per_ring,
                                  p.bond_cutoff)
        ei, u, mid = stemgen.pure_bending(piece, c.kr, c.ks, c.kb, c.kt)
        loads = stemgen.bond_loads(piece, u, c.kr, c.ks, c.kb, c.kt)
        ratio = (loads["Fr"] / c.fcr + loads["Fs"] / c.fcs + loads["Tb"] / c.tcb + loads["Tt"] / c.tct)[mid]
        span = p.span_mm * mm
        kappa_break = 1.0 / float(ratio.max())
        return {"ei_Nm2": ei, "stiffness_N_per_m": stemgen.three_point_stiffness(ei, span),
                "peak_load_N": 4.0 * ei * kappa_break / span}

    def beam_theory_stiffness(self, p: BendParams, stem: stemgen.Stem | None = None) -> float:
        """48 E I / L^3 with E I of the bond lattice (see :meth:`beam_theory`)."""
        return self.beam_theory(p)["stiffness_N_per_m"]


def check_atom_count(log: Path | Mapping[str, Any], run_dir: Path | None = None) -> None:
    """Raise :class:`LostAtoms` when the template's ``BARLEYDEM_END atoms=`` differs from ``BARLEYDEM_START``.

    The bend input uses ``thermo_modify lost/bond ignore`` (a broken bond keeps a type-0
    entry whose partner may be far away), which hides lost bonds and, with ``lost ignore``,
    lost atoms; so the template prints the atom count before and after the run.

    Parameters
    ----------
    log : path or dict
        The engine log, or its :func:`barleydem.engines.dumps.read_markers` result.
    run_dir : path, optional
        Named in the error (its ``log.engine`` tail is attached).
    Logs without the markers pass.
    """
    if not isinstance(log, Mapping):
        try:
            log = read_markers(log)
        except DumpError:
            return
    start, end = log["events"].get("START", {}), log["events"].get("END", {})
    if "atoms" not in start or "atoms" not in end:
        return
    n0, n1 = int(float(start["atoms"])), int(float(end["atoms"]))
    if n0 != n1:
        raise LostAtoms(f"lammps lost particles: {n0} atoms at the start, {n1} at the end",
                        run_dir, tail(Path(run_dir) / "log.engine") if run_dir is not None else "")


def tool_heights(stem: stemgen.Stem, xs: float) -> tuple[float, float]:
    """(lowest sphere surface within a ring pitch of the supports at +-xs, highest within one of x = 0).

    A bowed stem is not lowest at its supports nor highest under the indenter; the tools
    are placed against these local surfaces, as on a straight stem (where both equal
    :meth:`Stem.surface_z`).
    """
    x, z = stem.positions[:, 0], stem.positions[:, 2]
    r = 0.5 * stem.diameter
    near_sup = np.abs(np.abs(x) - xs) <= stem.pitch
    near_mid = np.abs(x) <= stem.pitch
    return float(z[near_sup].min() - r), float(z[near_mid].max() + r)


def read_broken(path: Path, dt: float, curve: pd.DataFrame) -> pd.DataFrame:
    """Broken bonds from the ``dump local`` file: step, time, indenter travel, atom ids, position."""
    import pandas as pd

    try:
        entries = read_local(path)
    except DumpError:
        entries = pd.DataFrame()
    cols = list(entries.columns[1:7])  # f_brk[1..6]: step, id1, id2, x, y, z (SI)
    if len(cols) == 6 and len(entries):
        df = pd.DataFrame({"step": entries[cols[0]].astype(np.int64), "id1": entries[cols[1]].astype(np.int64),
                           "id2": entries[cols[2]].astype(np.int64), "x_mm": 1e3 * entries[cols[3]],
                           "y_mm": 1e3 * entries[cols[4]], "z_mm": 1e3 * entries[cols[5]]})
    else:
        df = pd.DataFrame(columns=["step", "id1", "id2", "x_mm", "y_mm", "z_mm"])
    df.insert(1, "time_s", df["step"] * dt)
    t, disp = curve["time_s"].to_numpy(), curve["disp_mm"].to_numpy()
    df.insert(2, "disp_mm", np.interp(df["time_s"], t, disp) if len(t) else np.nan)
    return df
