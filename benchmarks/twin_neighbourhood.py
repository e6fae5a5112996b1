"""A bend model point's neighbourhood: its run and four runs at +-2 % (log) of two parameters, per span.

The diagnosis judges each model by runs in this pattern around its calibrated point (its own
resolution, ``FlexOptions.resolution_runs``).  This script runs the same pattern around
any point (by default a twin's truth: x7 3.0e12, x9 0.9e8, with an effect switched on) and
prints, per observable and span, the centre run, the neighbours' mean (the pattern is centred,
so that mean estimates the smooth trend at the centre), the centre's departure from it, and the
local slopes (log change per log change of each parameter).  It shows whether the twin's data
come from a run that sits off its own trend, and how the model moves with each parameter there.

Usage (runs through the diagnosis' run store, so cached runs are reused)::

    python benchmarks/twin_neighbourhood.py --scenario diagnose-flexible --store /work/runs/twins/store \
        --effect solid_core=1 --span 30 --span 22 --span 34
"""
from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

import numpy as np

OBSERVABLES = ("stiffness_N_per_m", "peak_load_N", "disp_at_peak_mm", "energy_to_peak_mJ")
STEP = 1.02
# the diagnosis' resolution pattern (barleydem.diagnosis.flexible.Diagnosis._resolution_steps): run q of 4
# moves parameter j by +-log(STEP) with the sign (-1)^(bit j of q)
SIGNS = np.array([[(-1.0) ** ((q >> j) & 1) for j in range(2)] for q in range(4)])


def factors(q: int) -> list[float]:
    """Parameter factors of pattern run ``q`` (0 = the centre, 1-4 = the two-level +-2 % pattern)."""
    if q == 0:
        return [1.0, 1.0]
    return [STEP ** s for s in SIGNS[q - 1]]


def neighbourhood(values: Sequence[float]) -> dict[str, float]:
    """Centre, neighbours' mean, centre's departure (%) and the two local log slopes from 5 runs."""
    v = np.log(np.asarray(values, float))
    h = math.log(STEP)
    mean = float(np.exp(v[1:].mean()))
    return {"centre": float(values[0]), "mean": mean, "departure_percent": 100.0 * (values[0] / mean - 1.0),
            "slope_0": float(SIGNS[:, 0] @ v[1:] / (4 * h)), "slope_1": float(SIGNS[:, 1] @ v[1:] / (4 * h))}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="diagnose-flexible")
    ap.add_argument("--store", default="runs/twins-store")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="PARAM=VALUE",
                    help="the point's parameters (default: x7 3.0e12, x9 0.9e8: the twins' truth)")
    ap.add_argument("--effect", default=None, metavar="EFFECT=MAGNITUDE", help="an effect switched on")
    ap.add_argument("--span", type=float, action="append", default=None, help="spans in mm (repeatable)")
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args(argv)
    from barleydem.diagnosis import effects as fx
    from barleydem import scenario
    from barleydem.diagnosis.runs import RunPool

    sc = scenario.load(a.scenario)
    point = {"normal_stiffness_N_m3": 3.0e12, "normal_strength_Pa": 0.9e8}
    for s in a.sets:
        k, _, v = s.partition("=")
        point[k] = float(v)
    names = list(point)[:2]
    effect = None
    if a.effect:
        name, _, mag = a.effect.partition("=")
        effect = (fx.get(name, sc.test, "--effect"), float(mag))
    spans = a.span or [30.0, 22.0, 34.0]
    items = []
    for span in spans:
        for q in range(5):
            f = factors(q)
            s = sc.with_params({**point, **{n: point[n] * f[j] for j, n in enumerate(names)}, "span_mm": span})
            items.append((effect[0].apply(s, effect[1]) if effect else s, f"neighbourhood {q}"))
    pool = RunPool(a.store, jobs=a.jobs)
    out = pool.run(items, allow_fail=True)
    print(f"| span mm | observable | centre run | neighbours' mean | centre vs mean | slope {names[0]} | "
          f"slope {names[1]} |")
    print("|---|---|---|---|---|---|---|")
    for i, span in enumerate(spans):
        obs = [o.get("observables") for o in out[5 * i:5 * i + 5]]
        if any(o is None for o in obs):
            print(f"| {span:g} | (a run failed) | | | | | |")
            continue
        for k in OBSERVABLES:
            n = neighbourhood([o[k] for o in obs])
            print(f"| {span:g} | {k} | {n['centre']:.4g} | {n['mean']:.4g} | {n['departure_percent']:+.2f} % | "
                  f"{n['slope_0']:+.2f} | {n['slope_1']:+.2f} |")
    log = pool.log.as_dict()
    print(f"\nruns {log['total']} ({log['fresh']} fresh, {log['engine_cpu_s_fresh']:.0f} s engine CPU)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
