"""Seed-to-seed scatter of the simulated repose angle (a measurement, not a test).

Runs N independent seeds of a scenario (``--jobs`` side by side; public multisphere is
serial), then prints per-seed values, mean, sd, median, a robust sd (1.4826 MAD), the
extremes, and the replicates needed for a design point's standard error <= --se.
Finished runs are reused (content-addressed run folders), so it can be resumed.

    python benchmarks/repose_precision.py --scenario quick-rigid --seeds 12 --jobs 2
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from barleydem import scenario
from barleydem.runner import execute

ESTIMATORS = ("angle_profile_deg", "angle_image_deg", "angle_deg", "angle_hr_deg")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="quick-rigid")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=Path, default=Path("runs/precision"))
    ap.add_argument("--se", type=float, default=1.5, help="target standard error of a design point, deg")
    a = ap.parse_args()
    sc = scenario.load(a.scenario).with_params(scenario.parse_overrides(tuple(a.set)))
    seeds = list(range(a.first_seed, a.first_seed + a.seeds))
    rows, t0 = [], time.monotonic()
    with ThreadPoolExecutor(a.jobs) as pool:
        futs = {pool.submit(execute, sc, s, a.out / sc.name): s for s in seeds}
        for fut in as_completed(futs):
            s = futs[fut]
            try:
                r = fut.result()
            except Exception as exc:  # noqa: BLE001 - a failed seed is reported, the study goes on
                print(f"seed {s}: FAILED {exc}", file=sys.stderr)
                continue
            rows.append(r)
            print(f"seed {s:3d}: profile {r['angle_profile_deg']:6.2f}  angle {r['angle_deg']:6.2f}  "
                  f"image {r['angle_image_deg']:6.2f}  "
                  f"h/r {r['angle_hr_deg']:6.2f}  inserted {r['stems_inserted']}  {r['ended_by']:8s}  "
                  f"collapsed {r['collapsed']}  wall {r['wall_s']:7.1f} s  cpu {r.get('engine_cpu_s', 0):7.1f} s"
                  f"{'  (cached)' if r['cached'] else ''}", flush=True)
    rows.sort(key=lambda r: r["seed"])
    summary = {"scenario": sc.name, "n": len(rows), "seeds": [r["seed"] for r in rows],
               "wall_s": [r["wall_s"] for r in rows], "engine_cpu_s": [r.get("engine_cpu_s") for r in rows],
               "ended_by": [r["ended_by"] for r in rows], "collapsed": [r["collapsed"] for r in rows],
               "stems_inserted": [r["stems_inserted"] for r in rows], "study_wall_s": time.monotonic() - t0}
    print(f"\n{sc.name}: {len(rows)} seeds")
    for key in ESTIMATORS:
        v = np.array([r[key] for r in rows], float)
        v = v[np.isfinite(v)]
        if len(v) < 2:
            continue
        sd = float(v.std(ddof=1))
        mad = float(1.4826 * np.median(np.abs(v - np.median(v))))
        need = math.ceil((sd / a.se) ** 2)
        summary[key] = {"values": [round(x, 3) for x in v], "mean": float(v.mean()), "sd": sd,
                        "median": float(np.median(v)), "robust_sd": mad, "min": float(v.min()),
                        "max": float(v.max()), "replicates_for_se": need}
        print(f"  {key:16s} mean {v.mean():6.2f}  sd {sd:5.2f}  median {np.median(v):6.2f}  robust sd {mad:5.2f}"
              f"  range {v.min():6.2f}..{v.max():6.2f}  -> replicates for SE <= {a.se}: {need}")
    cpu = [c for c in summary["engine_cpu_s"] if c]
    if cpu:
        print(f"  engine CPU per run: mean {np.mean(cpu):.0f} s (wall {np.mean(summary['wall_s']):.0f} s)")
    out = a.out / f"{sc.name}-precision.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=2))
    print(f"  summary written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
