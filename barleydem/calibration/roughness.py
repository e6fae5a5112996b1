"""A deterministic response's roughness, measured and carried as its noise.

A model without seeded randomness (the bend stem with ``jitter_mm = 0``) gives every seed the
same value, but it is not smooth: between neighbouring parameter sets the value jumps (a bond
breaks one time step earlier or later; ``benchmarks/bend_roughness.py`` puts the bend peak's
jump at ~2.2 %).  One run at one parameter set is then one draw of that roughness, and an
"exact" verdict on it is a verdict on the draw.  So wherever a noisy response would get
``n`` seeds, a deterministic one gets ``n`` parameter sets inside a small neighbourhood of the
point (:func:`neighbours`: the point itself and antithetic pairs ``z +- ROUGH_STEP u`` along
fixed random unit directions ``u``, so a linear trend cancels in their mean), one run each.
Their mean, with the local roughness as its noise, is what verification, refinement and the
adaptive method judge.  The roughness is measured without the smooth trend
(:func:`local_scatter`): a pair's mean ``m_j = (y(z + h u_j) + y(z - h u_j)) / 2`` has no linear
part, so the point's value ``y(z)`` (variance ``sigma^2`` for a white roughness of sd ``sigma``)
and the ``p`` pair means (variance ``sigma^2 / 2``) measure one level: the weighted least squares
of that level (the linear model ``y = b0 + h_j g_j`` with one slope per pair) leaves
``RSS = (y(z) - b0)^2 + 2 sum (m_j - b0)^2 ~ sigma^2 chi^2(p)``, and ``sigma^2 = RSS / p`` on
``p`` df, exactly chi-square, so its confidence bounds hold.  (Each pair's ``m_j - y(z)`` against
the shared ``y(z)`` would be correlated 2/3 between pairs: fewer df than counted, bounds too tight.)
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["ROUGH_STEP", "ROUGH_POINTS", "ROUND_CODED", "TOPUP_SEED", "neighbours", "local_scatter", "pooled",
           "run_neighbourhood", "top_up_neighbourhood", "measure"]

#: half-width of the neighbourhood, coded units (1 % of the factor's range): distinct parameter
#: sets whose smooth response differs far less than the bend's roughness
ROUGH_STEP = 0.02
#: parameter sets of a roughness measurement where nothing else fixes the count
ROUGH_POINTS = 5
#: decimals of the coded points run (a float's last bits must not change a run id on resume)
ROUND_CODED = 4
#: direction seed of a top-up's pairs (:func:`top_up_neighbourhood`): other directions than the first values'
TOPUP_SEED = 1


def neighbours(z0, n: int, step: float = ROUGH_STEP, seed: int = 0, lower=None, upper=None) -> np.ndarray:
    """Coded points around ``z0``: ``z0`` first, then antithetic pairs ``z0 +- h_j u_j`` (``n`` points,
    rounded up to an odd count so that every point but ``z0`` has its mirror and a linear trend cancels
    in their mean; ``h_j`` up to ``step``).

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
    pairs = (n - 1 + 1) // 2
    for j in range(pairs):
        u = rng.normal(size=k)
        u /= np.linalg.norm(u) or 1.0
        h = step * (j + 1) / pairs            # distinct distances: one factor's pairs would repeat otherwise
        pts += [np.clip(z0 + h * u, lo, hi), np.clip(z0 - h * u, lo, hi)]
    return np.round(np.array(pts), ROUND_CODED)


def local_scatter(values: Sequence[float]) -> tuple[float, int]:
    """(sd, df) of the roughness from the values at :func:`neighbours` (point first, then pairs),
    without the smooth trend (module docstring); (NaN, 0) without a finished pair."""
    y = np.asarray(values, float)
    if y.size < 3 or not math.isfinite(y[0]):
        return math.nan, 0
    m = np.array([(y[i] + y[i + 1]) / 2.0 for i in range(1, y.size - 1, 2) if math.isfinite(y[i] + y[i + 1])])
    if not m.size:
        return math.nan, 0
    level = (y[0] + 2.0 * m.sum()) / (1.0 + 2.0 * m.size)
    rss = (y[0] - level) ** 2 + 2.0 * float(np.sum((m - level) ** 2))
    return float(math.sqrt(rss / m.size)), int(m.size)


def pooled(a: tuple[float | None, int | None], b: tuple[float, int]) -> tuple[float, int]:
    """Two (sd, df) estimates of one roughness, pooled by their df."""
    parts = [(s, d) for s, d in (a, b) if s is not None and d and math.isfinite(s)]
    df = sum(d for _, d in parts)
    return (math.sqrt(sum(d * s ** 2 for s, d in parts) / df), df) if df else (math.nan, 0)


def run_neighbourhood(camp, det, name: str, fixed: dict[str, float], box, point: dict[str, float], n: int,
                      where: str, seed: int = 0) -> tuple[Any, dict[str, Any]]:
    """Run ``n`` values at ``point`` (natural values of ``box``'s factors): ``n`` seeds there when the
    response is noisy, ``n`` parameter sets of its neighbourhood (the point itself first, one run
    each, rounded up to an odd count: :func:`neighbours`) when it is deterministic.  Returns the
    stage and the noise entry (``from``, ``sd``, ``df``, ``points``, ``where``)."""
    if det.deterministic and n > 1:
        z0 = box.to_coded([point[f] for f in box.names])
        Z = neighbours(z0, n, seed=seed)
        pts = [dict(point)] + [box.point(z) for z in Z[1:]]
        Z[0] = z0
        stage = camp.run_stage(name, [{**fixed, **p} for p in pts], Z, box.names, box.low, box.high, replicates=1)
        by_point = {r.point: r.response for r in stage.ok()}
        return stage, _noise_entry(det, [by_point.get(i, math.nan) for i in range(len(pts))], where)
    stage = camp.run_stage(name, [{**fixed, **point}], None, replicates=det.replicates(n, where))
    det.observe(stage)
    ys = [r.response for r in stage.ok()]
    sd, df = (float(np.std(ys, ddof=1)), len(ys) - 1) if len(ys) > 1 else (math.nan, 0)
    return stage, {"from": "the seeds' scatter at the point", "sd": sd, "df": df, "points": 1, "where": where}


def top_up_neighbourhood(camp, det, name: str, fixed: dict[str, float], box, point: dict[str, float], first,
                         extra: int, where: str) -> tuple[Any, dict[str, Any]]:
    """``extra`` more values (rounded up to whole antithetic pairs, along other directions:
    :data:`TOPUP_SEED`) at a deterministic ``point`` whose first values are the stage ``first`` of
    :func:`run_neighbourhood`.  The roughness is re-estimated over the point and every pair of both
    stages (one :func:`local_scatter`: the point's value is shared, so two separate estimates would
    not be independent) and pooled with the one measured before.  Returns the top-up stage and the
    noise entry of all the values together."""
    pairs = -(-int(extra) // 2)
    z0 = box.to_coded([point[f] for f in box.names])
    Z = neighbours(z0, 2 * pairs + 1, seed=TOPUP_SEED)[1:]
    stage = camp.run_stage(name, [{**fixed, **box.point(z)} for z in Z], Z, box.names, box.low, box.high, replicates=1)
    got = {r.point: r.response for r in first.ok()}
    more = {r.point: r.response for r in stage.ok()}
    values = [got.get(i, math.nan) for i in range(len(first.coded))] + [more.get(i, math.nan) for i in range(len(Z))]
    return stage, _noise_entry(det, values, where, f", {len(Z)} of them a top-up")


def _noise_entry(det, values: Sequence[float], where: str, how: str = "") -> dict[str, Any]:
    """The noise entry of a deterministic point's ``values`` (the point first, then antithetic pairs):
    their local roughness pooled with the one measured before (``det.noise()``)."""
    here = local_scatter(values)
    sd, df = pooled(det.noise(), here)
    return {"from": f"roughness: {len(values)} parameter sets within +-{ROUGH_STEP:g} coded of the point "
                    f"(deterministic response, one run each{how}); their roughness pooled with the one "
                    f"measured before", "sd": sd, "df": df, "points": len(values), "where": where,
            "here": {"sd": here[0], "df": here[1]}}


def measure(camp, det, box, fixed: dict[str, float], centre_values: Sequence[float], note=None,
            n: int = ROUGH_POINTS) -> dict[str, Any]:
    """The roughness at the centre of ``box`` (stage ``roughness``): ``n - 1`` neighbours of the
    centre, one run each, with the centre's own value; recorded in ``det.roughness``."""
    Z = neighbours(np.zeros(box.k), n)[1:]
    stage = camp.run_stage("roughness", [{**fixed, **box.point(z)} for z in Z], Z, box.names, box.low, box.high,
                           replicates=1)
    by_point = {r.point: r.response for r in stage.ok()}
    ys = [float(centre_values[0]) if len(centre_values) else math.nan] + [by_point.get(i, math.nan)
                                                                           for i in range(len(Z))]
    sd, df = local_scatter(ys)
    centre = float(np.nanmean(ys)) if np.isfinite(ys).any() else math.nan
    det.roughness = {"sd": sd, "df": df, "relative": sd / abs(centre) if centre else math.nan, "points": len(ys),
                     "step_coded": ROUGH_STEP, "stage": stage.name,
                     "statement": f"roughness of the deterministic response: sd {sd:.4g} ({100 * sd / abs(centre):.2f} % "
                                  f"of {centre:.4g}) over {len(ys)} parameter sets within +-{ROUGH_STEP:g} coded of "
                                  f"the box centre (trend removed by antithetic pairs), {df} df; it is this "
                                  f"response's noise from here on"
                     if centre and math.isfinite(sd) else "roughness could not be measured (fewer than two runs)"}
    if note is not None:
        note(det.roughness["statement"])
    return det.roughness


def noise_args(det, noise: dict[str, Any]) -> dict[str, Any]:
    """``verification_stats`` keywords for values from :func:`run_neighbourhood`: a deterministic
    response's values carry the roughness (their own scatter holds the smooth trend too)."""
    if det.deterministic and noise.get("sd") is not None and math.isfinite(noise["sd"]):
        return {"noise_sd": noise["sd"], "noise_df": noise["df"], "noise_from": noise["from"]}
    return {"noise_from": noise["from"]}
