"""The rigid angle-of-repose test (cylinder lifting) on LIGGGHTS multisphere stems."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import geometry
from ..dumps import read_dump, read_markers
from ..responses import repose as reducer
from ..fields import ScenarioError, spec
from ..templates import render
from .base import ResultError, VirtualTest, check_echo

TEMPLATE = "repose.liggghts"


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
    restitution_ss: float = spec(0.05, 0.95, default=0.35, doc="x1 restitution stem-stem")
    friction_ss: float = spec(0.0, 2.0, default=0.7, doc="x2 static friction stem-stem")
    rolling_ss: float = spec(0.0, 1.0, default=0.2, doc="x3 rolling friction stem-stem")
    restitution_sw: float = spec(0.05, 0.95, default=0.35, doc="x4 restitution stem-steel")
    friction_sw: float = spec(0.0, 2.0, default=0.6, doc="x5 static friction stem-steel")
    rolling_sw: float = spec(0.0, 1.0, default=0.2, doc="x6 rolling friction stem-steel")
    rolling_model: str = spec(default="epsd2", choices=("epsd2", "cdt"), doc="LIGGGHTS rolling friction model")
    cohesion_ss_J_m3: float = spec(0.0, 1.0e7, default=0.0, unit="J/m3",
                                   doc="SJKR cohesion energy density stem-stem; 0 = off")
    dt_rayleigh_fraction: float = spec(0.01, 0.5, default=0.25, doc="time step as a fraction of the Rayleigh time")
    fill_friction_factor: float = spec(0.0, 1.0, default=1.0,
                                       doc="friction and rolling friction while filling, as a fraction of the "
                                           "test's values (compaction; 1 = none); restored before the lift")
    resettle_s: float = spec(0.0, 10.0, default=0.05, unit="s",
                             doc="settling time with the test's friction restored, before the lift")
    settle_max_s: float = spec(0.01, 100.0, default=1.0, unit="s", doc="longest settling before the lift")
    rest_speed_m_s: float = spec(1e-6, 1.0, default=0.005, unit="m/s",
                                 doc="settled when the rms body speed is below this")
    lift_speed_m_s: float = spec(1e-4, 10.0, default=0.1, unit="m/s", doc="tube lift speed")
    lift_margin_mm: float = spec(0.0, 1000.0, default=10.0, unit="mm",
                                 doc="lift until the tube bottom is this far above the packed top")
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
        if self.fill_height_mm < self.tube_height_mm:
            raise ScenarioError(source, f"{section}.fill_height_mm",
                                f"must be >= tube_height_mm ({self.tube_height_mm})")
        if max(self.stem_lengths_mm) >= self.tube_diameter_mm - 2 * self.sphere_diameter_mm \
                and self.fill_orientation == "random":
            raise ScenarioError(source, f"{section}.stem_lengths_mm",
                                "the longest stem must fit across the tube for random-orientation filling")
        if 2 * self.box_half_width_mm <= self.tube_diameter_mm + 4 * self.sphere_diameter_mm:
            raise ScenarioError(source, f"{section}.box_half_width_mm", "the domain must be wider than the tube")


def rayleigh_time(radius: float, density: float, shear_modulus: float, poisson: float) -> float:
    """Rayleigh time step of a sphere, pi R sqrt(rho/G) / (0.1631 nu + 0.8766)."""
    return math.pi * radius * math.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)


N_AZIMUTHS = 6  # horizontal fill: stem axes at 0, 30, ..., 150 deg


class ReposeTest(VirtualTest):
    """Angle of repose by lifting a tube filled with rigid sphere-chain stems."""

    name = "repose"
    engine = "liggghts"
    templates = (TEMPLATE,)
    Params = ReposeParams
    RESPONSES = ("angle_deg", "angle_image_deg", "angle_spread_deg", "height_mm", "spread_radius_mm",
                 "angle_hr_deg")

    # ------------------------------------------------------------------ inputs
    def derived(self, p: ReposeParams) -> dict[str, float | int]:
        """Numbers computed from the parameters (all echoed into the engine log)."""
        mm = 1e-3
        r = 0.5 * p.sphere_diameter_mm * mm
        dt = p.dt_rayleigh_fraction * rayleigh_time(r, p.density_kg_m3, p.shear_modulus_Pa, p.poisson_stem)
        check_steps = max(1, round(p.check_every_s / dt))
        lift_max = (p.tube_height_mm + p.lift_margin_mm) * mm
        box_top = max(p.fill_height_mm * mm, p.tube_height_mm * mm + lift_max) + 0.01
        return {
            "n_stems": p.n_stems,
            "youngs_stem": 2.0 * p.shear_modulus_Pa * (1.0 + p.poisson_stem),
            "youngs_steel": p.youngs_steel_Pa, "poisson_stem": p.poisson_stem, "poisson_steel": p.poisson_steel,
            "restitution_ss": p.restitution_ss, "restitution_sw": p.restitution_sw,
            "friction_ss": p.friction_ss, "friction_sw": p.friction_sw,
            "rolling_ss": p.rolling_ss, "rolling_sw": p.rolling_sw,
            "cohesion_ss": p.cohesion_ss_J_m3,
            "density": p.density_kg_m3, "dt": dt,
            "box_half": p.box_half_width_mm * mm, "box_top": box_top,
            "skin": r, "binsize": 3.0 * p.sphere_diameter_mm * mm,
            "ins_radius": 0.5 * p.tube_diameter_mm * mm - 1.5 * r,
            "ins_zlo": 2.0 * r, "ins_zhi": p.fill_height_mm * mm - r,
            "insert_every": max(1, round(0.02 / dt)), "insert_speed": p.insert_speed_m_s,
            "check_steps": check_steps, "thermo_every": 10 * check_steps,
            "fill_chunks": max(1, math.ceil(p.fill_max_s / p.check_every_s)),
            "settle_chunks": max(1, math.ceil(p.settle_max_s / p.check_every_s)),
            "rest_speed": p.rest_speed_m_s,
            "fill_friction_factor": p.fill_friction_factor,
            "resettle_steps": max(1, round(p.resettle_s / dt)),
            "lift_speed": p.lift_speed_m_s, "lift_margin": p.lift_margin_mm * mm,
            "runout_chunks": max(1, math.ceil(p.runout_max_s / p.check_every_s)),
            "static_speed": p.static_speed_m_s, "static_fraction": p.static_fraction,
            "dwell_chunks": max(1, math.ceil(p.dwell_s / p.check_every_s)),
            "dump_steps": max(1, round(p.dump_every_s / dt)) if p.dump_every_s > 0 else 0,
        }

    def write_inputs(self, params: ReposeParams, seed: int, run_dir: Path) -> str:
        p = params
        mm = 1e-3
        run_dir = Path(run_dir)
        d = p.sphere_diameter_mm * mm
        rng = np.random.default_rng(seed)
        k = len(p.stem_lengths_mm)
        n_orient = 1 if p.fill_orientation == "random" else N_AZIMUTHS
        seeds = iter(geometry.primes(rng, 2 * k + k * n_orient))
        geometry.write_tube_stl(run_dir / "tube.stl", 0.5 * p.tube_diameter_mm * mm, 0.0, p.tube_height_mm * mm)
        geometry.write_tube_stl(run_dir / "fill_extension.stl", 0.5 * p.tube_diameter_mm * mm,
                                p.tube_height_mm * mm, p.fill_height_mm * mm)
        der = self.derived(p)
        per_class = p.n_stems // k
        classes, inserts = [], []
        for i, length in enumerate(p.stem_lengths_mm, 1):
            centres = geometry.stem_centres(length * mm, d, p.sphere_spacing_mm * mm, p.curvature_radius_mm * mm)
            fname = f"stem{i}.txt"
            n_sph = geometry.write_stem(run_dir / fname, centres, d)
            names = []
            counts = [per_class // n_orient + (1 if j < per_class % n_orient else 0) for j in range(n_orient)]
            for j, n in enumerate(counts):
                if n == 0:
                    continue
                name = f"ins{i}_{j}"
                names.append(name)
                th = math.pi * j / n_orient  # horizontal: stem axis (x) turned by th about z
                offset = ((i - 1) * n_orient + j) / (k * n_orient)  # stagger the batches of the fixes
                inserts.append({"name": name, "cls": i, "n": n, "seed": next(seeds),
                                "rate": n / p.fill_time_s, "start": 1 + round(offset * der["insert_every"]),
                                "random": p.fill_orientation == "random",
                                "q0": math.cos(th / 2), "q3": math.sin(th / 2)})
            classes.append({"i": i, "file": fname, "nspheres": n_sph, "seed_template": next(seeds),
                            "seed_dist": next(seeds), "fixes": names})
        values = {
            "echo": sorted(der.items()),
            "classes": classes, "inserts": inserts,
            "rolling_model": p.rolling_model,
            "cohesion": p.cohesion_ss_J_m3 > 0,
            "trajectory": p.dump_every_s > 0,
        }
        text = render(TEMPLATE, values)
        (run_dir / "in.repose").write_text(text)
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
        per_class = [int(round(float(v))) for _, v in sorted(markers["inserted"].items())]
        inserted = sum(per_class)
        final = read_dump(run_dir / "final.liggghts")[-1].atoms
        packed = read_dump(run_dir / "packed.liggghts")[-1].atoms
        bodies = final["id_multisphere"].nunique() if "id_multisphere" in final else None
        res = reducer.analyse(final, tube_radius=0.5 * p.tube_diameter_mm * 1e-3,
                              image_path=run_dir / "heap_side.png")
        packed_top = float((packed["z"] + packed["radius"]).max())
        out = {
            "stems_requested": p.n_stems,
            "stems_inserted": inserted,
            "stems_inserted_per_class": per_class,
            "bodies_in_final_state": bodies,
            "spheres": int(len(final)),
            "packed_height_mm": 1e3 * packed_top,
            "overfilled": bool(packed_top > p.tube_height_mm * 1e-3),
            "ended_by": end.get("ended_by", "unknown"),
            "sim_time_s": float(end.get("t", "nan")),
            "dt_s": float(markers["params"]["dt"]),
        }
        out.update(res)
        if inserted < p.n_stems:
            out["warning"] = f"only {inserted} of {p.n_stems} stems were inserted within fill_max_s"
        return out

