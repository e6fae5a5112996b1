"""Observables and test conditions the gap diagnosis compares between model and physical test.

Bend (three-point bending), every one reduced from a load-displacement curve by
:func:`barleydem.responses.bend.analyse` -- the same code for simulated curves and for
physical raw curves (:func:`bend_from_curve`):

==========================  ======  ======================================================
``stiffness_N_per_m``       N/m     initial stiffness: slope of the smoothed rising branch
                                    from 10 to 40 % of the peak (the reducer's default)
``slope_20_60_N_per_m``     N/m     slope of the rising branch from 20 to 60 % of the peak
``peak_load_N``             N       peak of the smoothed load
``disp_at_peak_mm``         mm      indenter travel at the peak
``load_drop_fraction``      1       post-peak drop, 1 - min(load after the peak) / peak
``energy_to_peak_mJ``       mJ      work of the indenter up to the peak
``bonds_broken``            1       bonds broken by the end of the run (simulation only)
==========================  ======  ======================================================

Conditions are scenario parameters a physical data set can name: ``span_mm`` and
``indenter_speed_m_s``.  The model's indenter speed is a numerical device (mass scaling at
a quasi-static speed, checked by ``benchmarks/bend_speed_study.py``): a physical speed
below the scenario's is run at the scenario's speed (:func:`model_conditions`), and the
mapping is reported.

The bend simulation is deterministic (bonded lattice without jitter: the seed changes
nothing), so its variance is 0; the uncertainty of an observation is the physical
replicate scatter (and the surrogate error where a surrogate is used).  Repose (the
lifting-cylinder heap, :data:`REPOSE`) is a random pour: each seed is another heap, so the
rigid diagnosis averages seeds and its simulation variance is their scatter
(:mod:`barleydem.diagnosis.rigid`); its condition is the lift speed, and for a sim-to-sim
comparison (another model's simulated tables as the "physical" data, e.g. the study's Tables 3
and 7) also the six screened contact parameters (:data:`DESIGN_CONDITIONS`): each row is then
the angle at one design point.

Transforms: observables that scale multiplicatively with the bond parameters (loads,
slopes, travel, energy) are compared in log space (their standardised discrepancy is a
relative one); the drop fraction and the bond count are compared as they are.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from barleydem.responses import bend as reducer


@dataclass(frozen=True)
class Observable:
    """One observable: name, unit, description, log-transformed or not, simulation-only."""

    name: str
    unit: str
    doc: str
    log: bool = True
    sim_only: bool = False
    segment: str = ""

    def transform(self, value: float) -> float:
        """Value in the space the diagnosis compares in (log for scale-like observables)."""
        v = float(value)
        if self.log:
            return math.log(v) if v > 0 else math.nan
        return v


BEND = (
    Observable("stiffness_N_per_m", "N/m", "initial stiffness (10-40 % of the peak)", segment="elastic slope"),
    Observable("slope_20_60_N_per_m", "N/m", "slope at 20-60 % of the peak", segment="elastic slope"),
    Observable("peak_load_N", "N", "peak load", segment="peak"),
    Observable("disp_at_peak_mm", "mm", "displacement at the peak", segment="peak"),
    Observable("load_drop_fraction", "1", "post-peak drop", log=False, segment="post-peak"),
    Observable("energy_to_peak_mJ", "mJ", "energy to the peak", segment="peak"),
    Observable("bonds_broken", "1", "bonds broken", log=False, sim_only=True, segment="post-peak"),
)

#: repose observables: the physical test's photo angle and what else a heap shows (a run whose column
#: stands, ``collapsed`` false, has no heap: :func:`repose_from_run` gives it no values)
REPOSE = (
    Observable("angle_image_deg", "deg", "angle of repose from heap silhouettes (the physical photo method)",
               log=False),
    Observable("angle_deg", "deg", "angle of repose, cone fit", log=False),
    Observable("angle_profile_deg", "deg", "angle of repose from the median side profile of the 12 views "
               "(photo-faithful and robust)", log=False),
    Observable("angle_photo_deg", "deg", "angle of repose as the study measured it: one side view, the "
               "right-hand contour", log=False),
    Observable("angle_hr_deg", "deg", "angle of repose from height / radius", log=False),
    Observable("height_mm", "mm", "heap height"),
    Observable("spread_radius_mm", "mm", "heap spread radius"),
    Observable("outside_tube_fraction", "1", "fraction of the spheres outside the tube's radius after the run-out",
               log=False),
)

OBSERVABLES: dict[str, dict[str, Observable]] = {
    "bend": {o.name: o for o in BEND},
    "repose": {o.name: o for o in REPOSE},
}
#: the repose parameters a sim-to-sim data set may set per row: the study's screened factors x1..x6
DESIGN_CONDITIONS = ("restitution_ss", "friction_ss", "rolling_ss", "restitution_sw", "friction_sw", "rolling_sw")
CONDITIONS: dict[str, tuple[str, ...]] = {
    "bend": ("span_mm", "indenter_speed_m_s"),
    "repose": ("lift_speed_m_s", *DESIGN_CONDITIONS),
}


def bend_from_curve(disp_mm, load_N, smooth_mm: float = 0.1, fit_lo: float = 0.1, fit_hi: float = 0.4,
                    deflection_mm=None) -> dict[str, float]:
    """The bend observables of one load-displacement curve (no ``bonds_broken``).

    Parameters
    ----------
    disp_mm, load_N : array_like
        Indenter travel (increasing) and load.
    smooth_mm, fit_lo, fit_hi : float
        The reducer's settings (the scenario's, for simulated and physical curves alike).
    """
    res = reducer.analyse(np.asarray(disp_mm, float), np.asarray(load_N, float), deflection_mm=deflection_mm,
                          smooth_mm=smooth_mm, fit_lo=fit_lo, fit_hi=fit_hi)
    s20 = reducer.analyse(np.asarray(disp_mm, float), np.asarray(load_N, float),
                          smooth_mm=smooth_mm, fit_lo=0.2, fit_hi=0.6)
    return {"stiffness_N_per_m": res["stiffness_N_per_m"], "slope_20_60_N_per_m": s20["stiffness_N_per_m"],
            "peak_load_N": res["peak_load_N"], "disp_at_peak_mm": res["disp_at_peak_mm"],
            "load_drop_fraction": res["load_drop_fraction"], "energy_to_peak_mJ": res["energy_to_peak_mJ"]}


def bend_from_run(result: Mapping[str, Any], params) -> dict[str, float]:
    """The bend observables of a finished run (its ``load_curve.csv``, reduced again, and its bond count)."""
    import pandas as pd
    from pathlib import Path

    curve = pd.read_csv(Path(result["run_dir"]) / "load_curve.csv")
    out = bend_from_curve(curve["disp_mm"], curve["load_N"], params.smooth_mm, params.fit_lo, params.fit_hi)
    out["bonds_broken"] = float(result["bonds_broken"])
    return out


def repose_from_run(result: Mapping[str, Any], include_standing: bool = False) -> dict[str, float]:
    """The repose observables of a finished run, plus ``collapsed`` (1 or 0).

    A standing column (``collapsed`` false) is an outcome, not a heap: its observables are NaN
    (the diagnosis counts it and averages the heaps, as the calibration does), unless
    ``include_standing`` (the scenario's ``calibration.standing_columns = "include"``), when its
    values are taken as measured and it counts as a heap.
    """
    collapsed = bool(result.get("collapsed", True)) or include_standing
    out = {o.name: (float(result[o.name]) if collapsed and result.get(o.name) is not None else math.nan)
           for o in REPOSE}
    out["collapsed"] = 1.0 if collapsed else 0.0
    return out


def model_conditions(test: str, sc, cond: Mapping[str, float]) -> tuple[dict[str, float], list[str]]:
    """Scenario overrides that realise physical condition ``cond`` in the model, and notes.

    A bend indenter speed below the scenario's (quasi-static) speed is run at the scenario's
    speed; a faster one is run as given.
    """
    out, notes = {}, []
    for k, v in cond.items():
        if test == "bend" and k == "indenter_speed_m_s" and v < sc.params.indenter_speed_m_s:
            notes.append(f"indenter_speed_m_s {v:g} (physical) is run at the model's quasi-static "
                         f"{sc.params.indenter_speed_m_s:g} m/s (mass-scaled)")
            continue
        out[k] = v
    return out, notes
