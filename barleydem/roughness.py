"""A deterministic response's roughness, measured and carried as its noise.

A model without seeded randomness (the bend stem with ``jitter_mm = 0``) gives every seed the
same value, but it is not smooth: between neighbouring parameter sets the value jumps (a bond
breaks one time step earlier or later; ``benchmarks/bend_roughness.py`` puts the bend peak's
jump at ~2.2 %).  One run at one parameter set is then one draw of that roughness, and an
"exact" verdict on it is a verdict on the draw.  So wherever a noisy response would get
``n`` seeds, a deterministic one gets ``n`` parameter sets inside a small neighbourhood of the
point (:func:`neighbours`: the point itself and antithetic pairs ``z +- ROUGH_STEP u`` along
fixed random unit directions ``u``, so a linear trend cancels in their mean), one run each:
their scatter is the local roughness (:func:`local_scatter`), and their mean, with that
scatter as its noise, is what verification, refinement and the adaptive method judge.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["ROUGH_STEP", "ROUGH_POINTS", "ROUND_CODED", "neighbours", "local_scatter", "run_neighbourhood"]

#: half-width of the neighbourhood, coded units (1 % of the factor's range): distinct parameter
#: sets whose smooth response differs far less than the bend's roughness
ROUGH_STEP = 0.02
#: parameter sets of a roughness measurement where nothing else fixes the count
ROUGH_POINTS = 5
#: decimals of the coded points run (a float's last bits must not change a run id on resume)
ROUND_CODED = 4


def neighbours(z0, n: int, step: float = ROUGH_STEP, seed: int = 0, lower=None, upper=None) -> np.ndarray:
    """``n`` distinct coded points around ``z0``: ``z0`` first, then antithetic pairs ``z0 +- step u``.

    The directions are unit vectors drawn once from ``seed`` (the same points on a resume); the
    points are clipped to ``lower`` .. ``upper`` (default -1 .. +1) and rounded to
    :data:`ROUND_CODED` decimals.
    """
    z0 = np.asarray(z0, float)
    k = z0.size
    lo = -np.ones(k) if lower is None else np.asarray(lower, float)
    hi = np.ones(k) if upper is None else np.asarray(upper, float)
    rng = np.random.default_rng(seed)
    pts = [z0]
    while len(pts) < n:
        u = rng.normal(size=k)
        u /= np.linalg.norm(u) or 1.0
        for sign in (1.0, -1.0):
            if len(pts) < n:
                pts.append(np.clip(z0 + sign * step * u, lo, hi))
    return np.round(np.array(pts), ROUND_CODED)


def local_scatter(values: Sequence[float]) -> tuple[float, int]:
    """(sd, df) of the responses at the parameter sets of one neighbourhood (NaN, 0 for fewer than two)."""
    y = np.asarray([v for v in values if math.isfinite(v)], float)
    if y.size < 2:
        return math.nan, 0
    return float(y.std(ddof=1)), int(y.size - 1)


def run_neighbourhood(camp, det, name: str, fixed: dict[str, float], box, point: dict[str, float], n: int,
                      where: str, seed: int = 0) -> tuple[Any, dict[str, Any]]:
    """Run ``n`` values at ``point`` (natural values of ``box``'s factors): ``n`` seeds there when the
    response is noisy, ``n`` parameter sets of its neighbourhood (the point itself first, one run
    each) when it is deterministic.  Returns the stage and the noise entry (``from``, ``sd``,
    ``df``, ``points``, ``where``)."""
    if det.deterministic and n > 1:
        z0 = box.to_coded([point[f] for f in box.names])
        Z = neighbours(z0, n, seed=seed)
        pts = [dict(point)] + [box.point(z) for z in Z[1:]]
        Z[0] = z0
        stage = camp.run_stage(name, [{**fixed, **p} for p in pts], Z, box.names, box.low, box.high, replicates=1)
        sd, df = local_scatter([r.response for r in stage.ok()])
        return stage, {"from": f"roughness: the scatter over {len(pts)} parameter sets within +-{ROUGH_STEP:g} coded "
                               f"of the point (deterministic response, one run each)", "sd": sd, "df": df,
                       "points": len(pts), "where": where}
    stage = camp.run_stage(name, [{**fixed, **point}], None, replicates=det.replicates(n, where))
    det.observe(stage)
    sd, df = local_scatter([r.response for r in stage.ok()])
    return stage, {"from": "the seeds' scatter at the point", "sd": sd, "df": df, "points": 1, "where": where}


def measure(camp, det, box, fixed: dict[str, float], centre_values: Sequence[float], note=None,
            n: int = ROUGH_POINTS) -> dict[str, Any]:
    """The roughness at the centre of ``box`` (stage ``roughness``): ``n - 1`` neighbours of the
    centre, one run each, with the centre's own value; recorded in ``det.roughness``."""
    Z = neighbours(np.zeros(box.k), n)[1:]
    stage = camp.run_stage("roughness", [{**fixed, **box.point(z)} for z in Z], Z, box.names, box.low, box.high,
                           replicates=1)
    ys = [float(centre_values[0])] if len(centre_values) else []
    ys += [r.response for r in stage.ok()]
    sd, df = local_scatter(ys)
    centre = float(np.mean(ys)) if ys else math.nan
    det.roughness = {"sd": sd, "df": df, "relative": sd / abs(centre) if centre else math.nan, "points": len(ys),
                     "step_coded": ROUGH_STEP, "stage": stage.name,
                     "statement": f"roughness of the deterministic response: sd {sd:.4g} ({100 * sd / abs(centre):.2f} % "
                                  f"of {centre:.4g}) over {len(ys)} parameter sets within +-{ROUGH_STEP:g} coded of "
                                  f"the box centre, {df} df; it is this response's noise from here on"
                     if centre and math.isfinite(sd) else "roughness could not be measured (fewer than two runs)"}
    if note is not None:
        note(det.roughness["statement"])
    return det.roughness
