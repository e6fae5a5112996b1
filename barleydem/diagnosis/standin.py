"""An analytic stand-in for the bend model: the diagnosis's logic without an engine.

It has the structure the diagnosis relies on and nothing more: stiffness ~ x7 / span^3, peak
~ x9 / span, travel and energy from both; tool friction and the bow act on the peak, the
travel and the energy with a span dependence the parameters cannot copy; the solid core
scales stiffness and peak only (so recalibration absorbs it exactly: not identifiable).
:class:`StandinPool` runs it in place of the engine (same interface as
:class:`barleydem.diagnosis.runs.RunPool`), for the tests and ``benchmarks/blind_twins.py``.

:data:`UNLISTED` are effects the registry does not have (so no candidate list can name them),
applied to the stand-in's observables of a twin: ``shear_loss`` is the stiffness lost at short
spans to shear deformation (Timoshenko: the shear compliance grows as (h / L)^2 beside the
bending one), with the peak's travel and energy following the softer stem.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping

from barleydem.diagnosis.runs import RunPool

#: the stand-in's observables that a physical curve gives (``load_drop_fraction`` saturates at 1)
CURVE_OBSERVABLES = ("stiffness_N_per_m", "slope_20_60_N_per_m", "peak_load_N", "disp_at_peak_mm",
                     "energy_to_peak_mJ")


def model(p) -> dict[str, float]:
    """The stand-in's observables at scenario parameters ``p`` (a :class:`BendParams`-like object)."""
    s = p.span_mm / 30.0
    mu, bow = p.friction_sw - 0.6, p.initial_bow_mm
    solid = p.section == "solid"
    k = 600.0 * (p.normal_stiffness_N_m3 / 2.5e12) / s ** 3 * (1.6 if solid else 1.0)
    peak = 3.8 * (p.normal_strength_Pa / 1e8) / s * (1.7 if solid else 1.0)
    peak *= (1 + 0.2 * mu * s ** 2) * (1 + 0.02 * bow + 0.006 * bow ** 2)
    disp = 0.9e3 * peak / k * (1 - 0.15 * mu * s) * (1 - 0.04 * bow)
    return {"stiffness_N_per_m": k, "slope_20_60_N_per_m": 1.05 * k, "peak_load_N": peak,
            "disp_at_peak_mm": disp, "load_drop_fraction": 1.0, "energy_to_peak_mJ": 0.5 * peak * disp,
            "bonds_broken": 6.0}


def shear_loss(obs: Mapping[str, float], span_mm: float, c: float) -> dict[str, float]:
    """``obs`` of a stem whose stiffness is divided by ``1 + c (30 / span)^2`` (shear compliance)."""
    f = 1.0 + c * (30.0 / span_mm) ** 2
    out = dict(obs)
    out["stiffness_N_per_m"] /= f
    out["slope_20_60_N_per_m"] /= f
    out["disp_at_peak_mm"] *= f
    out["energy_to_peak_mJ"] *= f
    return out


UNLISTED: dict[str, Callable[[Mapping[str, float], float, float], dict[str, float]]] = {"shear_loss": shear_loss}


class StandinPool(RunPool):
    """A run pool whose "runs" are the stand-in (``fn``, default :func:`model`), instantly."""

    def __init__(self, store, jobs: int = 1, fn: Callable | None = None, progress=None) -> None:
        super().__init__(store, jobs, progress)
        self.fn = fn or model

    def _one(self, sc, purpose, seed: int | None = None):
        rid = hashlib.sha256(json.dumps(sc.params.__dict__, sort_keys=True, default=str).encode()).hexdigest()[:16]
        with self._lock:
            self.log.fresh += 1
            self.log.by_purpose[purpose] = self.log.by_purpose.get(purpose, 0) + 1
        return {"observables": self.fn(sc.params), "run_id": rid, "run_dir": str(self.store / rid), "cached": False}
