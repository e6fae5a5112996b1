"""The rigid angle-of-repose test (cylinder lifting) on LIGGGHTS multisphere stems."""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from barleydem.engines.dumps import read_dump, read_markers
from barleydem.virtual import geometry
from barleydem.virtual.templates import render
from .base import Prerequisite, ResultError, VirtualTest, check_echo
from .contacts import NAMES, contact
from ..fields import ScenarioError, spec
from ..responses import repose as reducer

TEMPLATE = "repose.liggghts"
#: doc of the ``pack_*`` parameters (the contact values a shared packing is poured with)
RECIPE = "shared packing recipe: {}"


@dataclass(frozen=True)
class ReposeParams:
    """Parameters of the repose test (validated from ``[params]`` of a scenario)."""

    n_stems: int = spec(3, 5000, default=450, doc="stems in total, equal numbers per length class")
    stem_lengths_mm: tuple[float, ...] = spec(2.0, 300.0, default=(20.0, 30.0, 40.0), length=(1, 6), unit="mm",
                                              doc="length classes")
    sphere_diameter_mm: float = spec(0.2, 10.0, default=1.6, unit="mm", doc="stem sphere diameter")
    sphere_spacing_mm: float = spec(0.05, 10.0, default=0.8, unit="mm",
                                    doc="centre distance of neighbouring spheres in a stem (<= diameter)")
    curvature_radius_mm: float = spec(0.0, 1.0e5, default=0.0, unit="mm",
                                      doc="stem centre-line arc radius; 0 = straight stems")
    length_spread: float = spec(0.0, 0.5, default=0.0,
                                doc="relative spread of stem lengths within each class: lengths uniform on "
                                    "L (1 +- this), as LENGTH_LEVELS sub-lengths of equal counts; 0 = every "
                                    "stem of a class has its class length")
    tube_diameter_mm: float = spec(5.0, 1000.0, default=50.0, unit="mm", doc="inner diameter of the tube")
    tube_height_mm: float = spec(5.0, 2000.0, default=100.0, unit="mm", doc="height of the physical tube")
    fill_height_mm: float = spec(5.0, 5000.0, default=250.0, unit="mm",
                                 doc="top of the virtual fill tube (removed before the lift)")
    fill_orientation: str = spec(default="random", choices=("random", "horizontal"),
                                 doc="stem orientation at insertion (horizontal: 6 azimuths per class)")
    fill_time_s: float = spec(0.01, 100.0, default=0.5, unit="s", doc="nominal time over which stems are inserted")
    fill_max_s: float = spec(0.01, 100.0, default=3.0, unit="s", doc="give up filling after this time")
    insert_speed_m_s: float = spec(0.0, 10.0, default=0.5, unit="m/s", doc="downward speed of inserted stems")
    density_kg_m3: float = spec(1.0, 20000.0, default=125.0, unit="kg/m3")
    shear_modulus_Pa: float = spec(1.0e5, 1.0e11, default=3.87e6, unit="Pa", doc="stem shear modulus")
    poisson_stem: float = spec(0.0, 0.499, default=0.33)
    youngs_steel_Pa: float = spec(5.0e6, 1.0e12, default=2.0e11, unit="Pa",
                                  doc="steel Young's modulus (real steel; the study printed 3.87e6 Pa shear)")
    poisson_steel: float = spec(0.0, 0.499, default=0.3)
    restitution_ss: float = contact("restitution", "ss", 0.35, "x1 {}")
    friction_ss: float = contact("friction", "ss", 0.7, "x2 static {}")
    rolling_ss: float = contact("rolling", "ss", 0.2, "x3 {}")
    restitution_sw: float = contact("restitution", "sw", 0.35, "x4 {}")
    friction_sw: float = contact("friction", "sw", 0.6, "x5 static {}")
    rolling_sw: float = contact("rolling", "sw", 0.2, "x6 {}")
    rolling_model: str = spec(default="epsd2", choices=("epsd2", "cdt"), doc="LIGGGHTS rolling friction model")
    rolling_arm: str = spec(default="contact_radius", choices=("contact_radius", "centre_of_mass"),
                            doc="lever arm of the rolling torque mu_r F_n arm: contact_radius = LIGGGHTS' own "
                                "(the contact's effective sphere radius); centre_of_mass = the study's code (the "
                                "distance from the contact point to the stem's centre of mass), given to LIGGGHTS "
                                "as per-type-pair coefficients, one atom type per stem template, scaled by the "
                                "template's mean contact arm (rolling_scales)")
    cohesion_ss_J_m3: float = spec(0.0, 1.0e7, default=0.0, unit="J/m3",
                                   doc="SJKR cohesion energy density stem-stem; 0 = off")
    dt_rayleigh_fraction: float = spec(0.01, 0.5, default=0.25, doc="time step as a fraction of the Rayleigh time")
    fill_friction_factor: float = spec(0.0, 1.0, default=1.0,
                                       doc="friction and rolling friction while filling, as a fraction of the "
                                           "packing's values (compaction; 1 = none); the test's own values "
                                           "apply from the brief settle before the lift")
    resettle_s: float = spec(0.0, 10.0, default=0.05, unit="s",
                             doc="settling time with the test's own contact values, after the packing and "
                                 "before the lift")
    settle_max_s: float = spec(0.01, 100.0, default=1.0, unit="s", doc="longest settling before the lift")
    rest_speed_m_s: float = spec(1e-6, 1.0, default=0.005, unit="m/s",
                                 doc="settled when the rms body speed is below this (or see settle_fraction)")
    settle_fraction: float = spec(0.0, 1.0, default=0.02,
                                  doc="settled also when at most this fraction of spheres is faster than "
                                      "static_speed_m_s (rattling stems keep the rms speed up after the column "
                                      "has come to rest)")
    packing: str = spec(default="per_run", choices=("per_run", "shared"),
                        doc="per_run: each run pours and settles its stems with its own contact values; "
                            "shared: every run of a seed starts from one packing poured with the pack_* "
                            "recipe (common random numbers across design points, and the fill is paid once)")
    pack_restitution_ss: float = contact("restitution", "ss", 0.35, RECIPE)
    pack_friction_ss: float = contact("friction", "ss", 0.63, RECIPE)
    pack_rolling_ss: float = contact("rolling", "ss", 0.12, RECIPE)
    pack_restitution_sw: float = contact("restitution", "sw", 0.35, RECIPE)
    pack_friction_sw: float = contact("friction", "sw", 0.53, RECIPE)
    pack_rolling_sw: float = contact("rolling", "sw", 0.2, RECIPE)
    lift_speed_m_s: float = spec(1e-4, 10.0, default=0.1, unit="m/s", doc="tube lift speed")
    lift_margin_mm: float = spec(0.0, 1000.0, default=10.0, unit="mm",
                                 doc="lift until the tube bottom is this far above the heap's current top "
                                     "(at most this far above the packed top)")
    runout_max_s: float = spec(0.01, 100.0, default=2.0, unit="s", doc="longest run-out after the lift")
    static_speed_m_s: float = spec(1e-6, 1.0, default=0.01, unit="m/s", doc="a sphere faster than this is moving")
    static_fraction: float = spec(0.0, 1.0, default=0.01,
                                  doc="static when at most this fraction of spheres moves (a high percentile)")
    dwell_s: float = spec(0.0, 10.0, default=0.1, unit="s", doc="static criterion must hold this long")
    check_every_s: float = spec(1e-4, 1.0, default=0.02, unit="s", doc="interval of the stop checks")
    dump_every_s: float = spec(0.0, 100.0, default=0.0, unit="s",
                               doc="write traj.liggghts every this much simulated time; 0 = no trajectory")
    box_half_width_mm: float = spec(10.0, 5000.0, default=150.0, unit="mm", doc="half width of the domain")

    def check(self, source: str, section: str) -> None:
        """Cross-field checks (called by the scenario loader)."""
        k = len(self.stem_lengths_mm)
        if self.n_stems % k:
            raise ScenarioError(source, f"{section}.n_stems",
                                f"{self.n_stems} is not a multiple of the {k} length classes")
        if self.sphere_spacing_mm > self.sphere_diameter_mm:
            raise ScenarioError(source, f"{section}.sphere_spacing_mm",
                                f"must be <= sphere_diameter_mm ({self.sphere_diameter_mm}) so spheres touch")
        if min(self.stem_lengths_mm) <= self.sphere_diameter_mm:
            raise ScenarioError(source, f"{section}.stem_lengths_mm", "every length must exceed the sphere diameter")
        reach = (LENGTH_LEVELS - 1) / LENGTH_LEVELS  # the outer sub-lengths are L (1 +- reach s)
        subs = self.sub_lengths_mm()
        shortest, longest = min(min(ls) for ls in subs), max(max(ls) for ls in subs)
        if shortest <= self.sphere_diameter_mm:
            raise ScenarioError(source, f"{section}.length_spread",
                                f"{self.length_spread:g} makes the shortest stem no longer than a sphere "
                                f"({self.sphere_diameter_mm} mm); allowed: below "
                                f"{(1 - self.sphere_diameter_mm / min(self.stem_lengths_mm)) / reach:.3g}")
        if self.fill_height_mm < self.tube_height_mm:
            raise ScenarioError(source, f"{section}.fill_height_mm",
                                f"must be >= tube_height_mm ({self.tube_height_mm})")
        across = self.tube_diameter_mm - 2 * self.sphere_diameter_mm
        if self.fill_orientation == "random" and max(self.stem_lengths_mm) >= across:
            raise ScenarioError(source, f"{section}.stem_lengths_mm",
                                "the longest stem must fit across the tube for random-orientation filling")
        if self.fill_orientation == "random" and longest >= across:
            raise ScenarioError(source, f"{section}.length_spread",
                                f"{self.length_spread:g} makes the longest stem {longest:.3g} mm; "
                                f"it must fit across the tube ({across:.3g} mm) for random-orientation filling; "
                                f"allowed: below {(across / max(self.stem_lengths_mm) - 1) / reach:.3g}")
        if 2 * self.box_half_width_mm <= self.tube_diameter_mm + 4 * self.sphere_diameter_mm:
            raise ScenarioError(source, f"{section}.box_half_width_mm", "the domain must be wider than the tube")

    def sub_lengths_mm(self) -> list[list[float]]:
        """Per length class, the lengths its stems get: the class length, or with ``length_spread``
        ``s`` the midpoints of LENGTH_LEVELS equal-probability bins of the uniform L (1 +- s)."""
        if self.length_spread <= 0:
            return [[float(length)] for length in self.stem_lengths_mm]
        m = LENGTH_LEVELS
        return [[float(length) * (1 + self.length_spread * (2 * j + 1 - m) / m) for j in range(m)]
                for length in self.stem_lengths_mm]


#: sub-lengths per class with a length spread (3: L (1 - 2s/3), L, L (1 + 2s/3); their sd is
#: 0.544 s L against the uniform's 0.577 s L)
LENGTH_LEVELS = 3


def rayleigh_time(radius: float, density: float, shear_modulus: float, poisson: float) -> float:
    """Rayleigh time step of a sphere, pi R sqrt(rho/G) / (0.1631 nu + 0.8766)."""
    return math.pi * radius * math.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)


N_AZIMUTHS = 6  # horizontal fill: stem axes at 0, 30, ..., 150 deg
PACKING_TEMPLATE = "repose_packing.liggghts"
CONTACT = NAMES  # the six contact values, which the shared packing's pack_* recipe replaces
# parameters that act only after the packing: set to their defaults in the packing's own
# parameters, so that runs differing only in these share a packing (anything not listed
# here, including future fields, keeps its value: the safe side is an unneeded re-packing).
# The time step is among them: the packing is preparation, poured and settled at the default
# fraction of the Rayleigh time, and the test sets its own time step after reading the restart,
# so runs at two time steps start from one packing (a paired comparison of the time step).
POINT_ONLY = ("resettle_s", "lift_speed_m_s", "runout_max_s", "static_fraction", "dwell_s", "dump_every_s",
              "dt_rayleigh_fraction")
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(ReposeParams)}


def packing_params(p: ReposeParams) -> ReposeParams:
    """The parameters of the packing a repose run starts from.

    ``packing = "shared"``: the contact values are the ``pack_*`` recipe, so every design
    point of a seed starts from the same packing.  ``"per_run"``: the run's own contact
    values (the stems are poured as they are tested), so each point has its own packing.
    The post-packing parameters are reset to their defaults (see ``POINT_ONLY``).
    """
    recipe = {c: getattr(p, ("pack_" if p.packing == "shared" else "") + c) for c in CONTACT}
    return dataclasses.replace(p, packing="shared", **recipe, **{"pack_" + c: v for c, v in recipe.items()},
                               **{k: _DEFAULTS[k] for k in POINT_ONLY})


#: atom type of the steel (plate and tube); the stems are type 1, and with per-template stem types
#: (``rolling_arm = "centre_of_mass"``) types 1, 3, 4, ... in template order
STEEL_TYPE = 2


def stem_templates(p: ReposeParams) -> list[tuple[str, float]]:
    """(template id, length in mm) of every multisphere stem template, in template order."""
    subs = p.sub_lengths_mm()
    m = len(subs[0])
    return [(f"{i}" if m == 1 else f"{i}_{jl + 1}", float(length))
            for i, lengths in enumerate(subs, 1) for jl, length in enumerate(lengths)]


def stem_atom_types(p: ReposeParams) -> list[int]:
    """The atom type of each stem template's spheres (see :data:`STEEL_TYPE`)."""
    n = len(stem_templates(p))
    if p.rolling_arm == "contact_radius":
        return [1] * n
    return [1] + list(range(STEEL_TYPE + 1, STEEL_TYPE + n))


def n_atom_types(p: ReposeParams) -> int:
    return max(*stem_atom_types(p), STEEL_TYPE)


def contact_arm(centres: np.ndarray, radius: float) -> float:
    """Mean lever arm of a side contact about a stem's centre of mass.

    A contact on the side of sphere ``i`` lies ``radius`` from its centre, across the stem's
    axis, so its distance from the centre of mass ``c`` is ``sqrt(|c_i - c|^2 + radius^2)``.
    Averaged over the spheres: the arm of the total rolling torque when every sphere carries an
    equal share of the normal load (a stem lying on the plate; the mean over random contacts).
    """
    c = np.asarray(centres, float)
    d2 = ((c - c.mean(axis=0)) ** 2).sum(axis=1)
    return float(np.sqrt(d2 + radius ** 2).mean())


def rolling_scales(p: ReposeParams) -> dict[tuple[int, int], float]:
    """Per atom-type pair ``(a, b)``, ``a <= b``: the factor on the rolling friction coefficient.

    LIGGGHTS' rolling models (``epsd2``, ``cdt``) limit the rolling torque at
    ``mu_r F_n R_eff``, with ``R_eff`` the contact's effective radius (``r/2`` between two
    stem spheres, ``r`` at a wall).  The study's code uses the distance from the contact point to
    the particle's centre of mass instead.  With ``rolling_arm = "centre_of_mass"`` each stem
    template has its own atom type and the coefficient of a pair is scaled by
    ``arm / R_eff``: the template's mean contact arm (:func:`contact_arm`) at a wall, and
    the mean of the two templates' arms between stems (LIGGGHTS applies one torque, equal and
    opposite, to both spheres of a contact, where the study's code gives each body its own arm).
    The spring stiffness of ``epsd2`` (``k_t R_eff^2``) is not scaled, so the time step stays
    stable; only the limit torque grows.
    """
    types = stem_atom_types(p)
    nt = n_atom_types(p)
    pairs = [(a, b) for a in range(1, nt + 1) for b in range(a, nt + 1)]
    if p.rolling_arm == "contact_radius":
        return {ab: 1.0 for ab in pairs}
    mm = 1e-3
    d, r = p.sphere_diameter_mm * mm, 0.5 * p.sphere_diameter_mm * mm
    arms = {t: contact_arm(geometry.stem_centres(length * mm, d, p.sphere_spacing_mm * mm,
                                                 p.curvature_radius_mm * mm), r)
            for t, (_, length) in zip(types, stem_templates(p))}
    out = {}
    for a, b in pairs:
        if a == b == STEEL_TYPE:
            out[(a, b)] = 1.0
        elif STEEL_TYPE in (a, b):
            out[(a, b)] = arms[b if a == STEEL_TYPE else a] / r
        else:
            out[(a, b)] = 0.5 * (arms[a] + arms[b]) / (0.5 * r)
    return out


def _type_matrices(p: ReposeParams, friction: tuple[str, str]) -> dict[str, Any]:
    """Template values for the per-type properties: the count of atom types and, per property, the
    engine variable of each type (``peratomtype``) or type pair (``peratomtypepair``, row major).
    ``friction`` names the stem-stem and stem-steel friction variables (the packing's are scaled)."""
    nt = n_atom_types(p)

    def pair(a: int, b: int, ss: str, sw: str) -> str:
        return sw if STEEL_TYPE in (a, b) else ss

    grid = [(a, b) for a in range(1, nt + 1) for b in range(1, nt + 1)]
    return {
        "ntypes": nt,
        "youngs": ["p_youngs_steel" if t == STEEL_TYPE else "p_youngs_stem" for t in range(1, nt + 1)],
        "poisson": ["p_poisson_steel" if t == STEEL_TYPE else "p_poisson_stem" for t in range(1, nt + 1)],
        "m_restitution": [pair(a, b, "p_restitution_ss", "p_restitution_sw") for a, b in grid],
        "m_friction": [pair(a, b, *friction) for a, b in grid],
        "m_rolling": [f"p_roll_{min(a, b)}_{max(a, b)}" for a, b in grid],
        "m_cohesion": [pair(a, b, "p_cohesion_ss", "p_cohesion_sw") for a, b in grid],
    }


def _rolling_values(p: ReposeParams, factor: float = 1.0) -> dict[str, float]:
    """``roll_a_b``: the rolling friction coefficient of each type pair (x ``factor``)."""
    return {f"roll_{a}_{b}": factor * (p.rolling_sw if STEEL_TYPE in (a, b) else p.rolling_ss) * k
            for (a, b), k in rolling_scales(p).items()}


def _common(p: ReposeParams) -> dict[str, float | int]:
    mm = 1e-3
    r = 0.5 * p.sphere_diameter_mm * mm
    dt = p.dt_rayleigh_fraction * rayleigh_time(r, p.density_kg_m3, p.shear_modulus_Pa, p.poisson_stem)
    check_steps = max(1, round(p.check_every_s / dt))
    return {
        "youngs_stem": 2.0 * p.shear_modulus_Pa * (1.0 + p.poisson_stem),
        "youngs_steel": p.youngs_steel_Pa, "poisson_stem": p.poisson_stem, "poisson_steel": p.poisson_steel,
        **{c: getattr(p, c) for c in CONTACT},
        "cohesion_ss": p.cohesion_ss_J_m3, "cohesion_sw": 0.0, "dt": dt,
        # half-radius skin: fewer neighbour pairs, rebuilt when a sphere moved skin/2 (checked every step)
        "skin": 0.5 * r, "binsize": 3.0 * p.sphere_diameter_mm * mm,
        "check_steps": check_steps, "thermo_every": 10 * check_steps, "static_speed": p.static_speed_m_s,
    }


def _stl_files(p: ReposeParams, run_dir: Path) -> None:
    mm = 1e-3
    geometry.write_tube_stl(run_dir / "tube.stl", 0.5 * p.tube_diameter_mm * mm, 0.0, p.tube_height_mm * mm)
    geometry.write_tube_stl(run_dir / "fill_extension.stl", 0.5 * p.tube_diameter_mm * mm,
                            p.tube_height_mm * mm, p.fill_height_mm * mm)


class ReposePackingTest(VirtualTest):
    """The prepared packing of the repose test: stems poured into the tube and settled.

    Its run folder holds ``packed.restart`` (LIGGGHTS binary restart, read by the test) and
    ``packed.liggghts``; its result the inserted counts and the packed height.
    """

    name = "repose-packing"
    engine = "liggghts"
    templates = (PACKING_TEMPLATE,)
    Params = ReposeParams
    RESPONSES = ("packed_height_mm",)
    shared_outputs = ("packed.restart",)

    def derived(self, p: ReposeParams) -> dict[str, float | int]:
        """Numbers computed from the parameters (all echoed into the engine log)."""
        mm = 1e-3
        d = _common(p)
        r = d["skin"]
        lift_max = (p.tube_height_mm + p.lift_margin_mm) * mm
        d.update({
            "n_stems": p.n_stems, "density": p.density_kg_m3,
            "box_half": p.box_half_width_mm * mm,
            "box_top": max(p.fill_height_mm * mm, p.tube_height_mm * mm + lift_max) + 0.01,
            "ins_radius": 0.5 * p.tube_diameter_mm * mm - 1.5 * r,
            "ins_zlo": 2.0 * r, "ins_zhi": p.fill_height_mm * mm - r,
            "insert_every": max(1, round(0.02 / d["dt"])), "insert_speed": p.insert_speed_m_s,
            "fill_chunks": max(1, math.ceil(p.fill_max_s / p.check_every_s)),
            "settle_chunks": max(1, math.ceil(p.settle_max_s / p.check_every_s)),
            "rest_speed": p.rest_speed_m_s, "settle_fraction": p.settle_fraction,
            "fill_friction_factor": p.fill_friction_factor,
            **_rolling_values(p, p.fill_friction_factor),
        })
        return d

    def write_inputs(self, params: ReposeParams, seed: int, run_dir: Path) -> str:
        p = params
        mm = 1e-3
        run_dir = Path(run_dir)
        d = p.sphere_diameter_mm * mm
        rng = np.random.default_rng(seed)
        k = len(p.stem_lengths_mm)
        subs = p.sub_lengths_mm()
        m = len(subs[0])
        n_orient = 1 if p.fill_orientation == "random" else N_AZIMUTHS
        seeds = iter(geometry.primes(rng, (2 * k + k * n_orient) * m))
        _stl_files(p, run_dir)
        der = self.derived(p)
        per_class = p.n_stems // k
        # one multisphere template per (class, sub-length); without a spread, one per class, named by it
        classes, templates, inserts = [], [], []
        atom_types = iter(stem_atom_types(p))
        for i, lengths in enumerate(subs, 1):
            names = []
            counts = [per_class // (m * n_orient) + (1 if q < per_class % (m * n_orient) else 0)
                      for q in range(m * n_orient)]
            for jl, length in enumerate(lengths):
                tid = f"{i}" if m == 1 else f"{i}_{jl + 1}"
                centres = geometry.stem_centres(length * mm, d, p.sphere_spacing_mm * mm,
                                                p.curvature_radius_mm * mm)
                fname = f"stem{tid}.txt"
                n_sph = geometry.write_stem(run_dir / fname, centres, d)
                for j in range(n_orient):
                    n = counts[j * m + jl]  # the remainder goes round the sub-lengths first
                    if n == 0:
                        continue
                    name = f"ins{i}_{j}" if m == 1 else f"ins{tid}_{j}"
                    names.append(name)
                    th = math.pi * j / n_orient  # horizontal: stem axis (x) turned by th about z
                    # stagger the batches of the fixes
                    offset = (((i - 1) * m + jl) * n_orient + j) / (k * m * n_orient)
                    inserts.append({"name": name, "tpl": tid, "n": n, "seed": next(seeds),
                                    "rate": n / p.fill_time_s, "start": 1 + round(offset * der["insert_every"]),
                                    "random": p.fill_orientation == "random",
                                    "q0": math.cos(th / 2), "q3": math.sin(th / 2)})
                templates.append({"id": tid, "type": (i - 1) * m + jl + 1, "atom_type": next(atom_types),
                                  "file": fname, "nspheres": n_sph,
                                  "seed_template": next(seeds), "seed_dist": next(seeds)})
            classes.append({"i": i, "fixes": names})
        values = {"echo": sorted(der.items()), "classes": classes, "templates": templates, "inserts": inserts,
                  "rolling_model": p.rolling_model, "cohesion": p.cohesion_ss_J_m3 > 0,
                  **_type_matrices(p, ("ff_ss", "ff_sw"))}
        (run_dir / "in.packing").write_text(render(PACKING_TEMPLATE, values))
        return "in.packing"

    def read(self, run_dir: Path, params: ReposeParams, seed: int) -> dict[str, Any]:
        run_dir = Path(run_dir)
        p = params
        markers = read_markers(run_dir / "log.engine")
        check_echo(markers["params"], self.derived(p), run_dir)
        end = markers["events"].get("END")
        if end is None or not (run_dir / "packed.restart").is_file():
            raise ResultError(f"{run_dir}: the packing did not reach its end (no BARLEYDEM_END or packed.restart)")
        per_class = [int(round(float(v))) for _, v in sorted(markers["inserted"].items())]
        packed = read_dump(run_dir / "packed.liggghts")[-1].atoms
        top = float((packed["z"] + packed["radius"]).max())
        out = {"stems_requested": p.n_stems, "stems_inserted": sum(per_class),
               "stems_inserted_per_class": per_class,
               "bodies_packed": int(packed["id_multisphere"].nunique()), "spheres": int(len(packed)),
               "packed_height_mm": 1e3 * top, "overfilled": bool(top > p.tube_height_mm * 1e-3),
               "settled_by": end.get("ended_by", "unknown"), "packed_at_s": float(end.get("t", "nan"))}
        if out["stems_inserted"] < p.n_stems:
            out["warning"] = f"only {out['stems_inserted']} of {p.n_stems} stems were inserted within fill_max_s"
        return out


class ReposeTest(VirtualTest):
    """Angle of repose by lifting a tube filled with rigid sphere-chain stems.

    Every run starts from a prepared packing (a prerequisite run of
    :class:`ReposePackingTest`, shared by the design points of a seed when
    ``packing = "shared"``).
    """

    name = "repose"
    engine = "liggghts"
    templates = (PACKING_TEMPLATE, TEMPLATE)
    Params = ReposeParams
    RESPONSES = ("angle_deg", "angle_image_deg", "angle_photo_deg", "angle_spread_deg", "height_mm", "spread_radius_mm",
                 "angle_hr_deg", *reducer.ROBUST_RESPONSES)

    def prerequisites(self, params: ReposeParams) -> tuple[Prerequisite, ...]:
        return (Prerequisite(ReposePackingTest.name, packing_params(params), ReposePackingTest.shared_outputs),)

    def seed_shared_across_points(self, params: ReposeParams) -> bool:
        """A shared packing is the specimen: every design point of a seed starts from it."""
        return params.packing == "shared"

    def derived(self, p: ReposeParams) -> dict[str, float | int]:
        """Numbers computed from the parameters (all echoed into the engine log)."""
        d = _common(p)
        d.update({
            "resettle_steps": max(1, round(p.resettle_s / d["dt"])),
            "lift_speed": p.lift_speed_m_s, "lift_margin": p.lift_margin_mm * 1e-3,
            "runout_chunks": max(1, math.ceil(p.runout_max_s / p.check_every_s)),
            "static_fraction": p.static_fraction,
            "dwell_chunks": max(1, math.ceil(p.dwell_s / p.check_every_s)),
            "dump_steps": max(1, round(p.dump_every_s / d["dt"])) if p.dump_every_s > 0 else 0,
            **_rolling_values(p),
        })
        return d

    def write_inputs(self, params: ReposeParams, seed: int, run_dir: Path) -> str:
        p = params
        run_dir = Path(run_dir)
        _stl_files(p, run_dir)
        values = {"echo": sorted(self.derived(p).items()), "rolling_model": p.rolling_model,
                  "cohesion": p.cohesion_ss_J_m3 > 0, "trajectory": p.dump_every_s > 0,
                  **_type_matrices(p, ("p_friction_ss", "p_friction_sw"))}
        (run_dir / "in.repose").write_text(render(TEMPLATE, values))
        return "in.repose"

    # ------------------------------------------------------------------ results
    def read(self, run_dir: Path, params: ReposeParams, seed: int) -> dict[str, Any]:
        run_dir = Path(run_dir)
        p = params
        log_path = run_dir / "log.engine"
        markers = read_markers(log_path)
        check_echo(markers["params"], self.derived(p), run_dir)
        end = markers["events"].get("END")
        if end is None:
            raise ResultError(f"{run_dir}: the run did not reach its end (no BARLEYDEM_END in {log_path.name})")
        packing = _packing_result(run_dir)
        final = read_dump(run_dir / "final.liggghts")[-1].atoms
        packed = read_dump(run_dir / "packed.liggghts")[-1].atoms
        bodies = final["id_multisphere"].nunique() if "id_multisphere" in final else None
        packed_top = float((packed["z"] + packed["radius"]).max())
        res = reducer.analyse(final, tube_radius=0.5 * p.tube_diameter_mm * 1e-3,
                              packed_height=packed_top, image_path=run_dir / "heap_side.png")
        lifted = markers["events"].get("LIFTED", {})
        out = {
            "stems_requested": p.n_stems,
            "stems_inserted": packing["stems_inserted"],
            "stems_inserted_per_class": packing["stems_inserted_per_class"],
            "bodies_in_final_state": bodies,
            "spheres": int(len(final)),
            "packed_height_mm": 1e3 * packed_top,
            "overfilled": bool(packed_top > p.tube_height_mm * 1e-3),
            "ended_by": end.get("ended_by", "unknown"),
            "sim_time_s": float(end.get("t", "nan")),
            "lift_end_s": float(lifted.get("t", "nan")),
            # False if something rose with the tube (then dropped when the tube is removed)
            "tube_cleared": bool(float(lifted.get("tube", "nan"))
                                 > float(lifted.get("zmax", "nan")) + p.lift_margin_mm * 1e-3),
            "dt_s": float(markers["params"]["dt"]),
        }
        out.update(res)
        if packing.get("warning"):
            out["warning"] = packing["warning"]
        return out


def _packing_result(run_dir: Path) -> dict[str, Any]:
    """The result of the packing a run started from (through its linked ``packed.restart``)."""
    link = run_dir / "packed.restart"
    res = link.resolve().parent / "result.json"
    if not res.is_file():
        raise ResultError(f"{run_dir}: the packing this run started from has no result ({res})")
    return json.loads(res.read_text())
