#!/usr/bin/env python3
"""Quasi-static check of the bend test: how far does the peak load move when the speed halves?

Runs a bend scenario (default ``quick-flexible``) at its density scale with the indenter
speed multiplied by each ``--factors`` value (default 2, 1, 0.5, 0.25), one LAMMPS run at a
time, and prints a table: speed, speed * sqrt(density_scale), peak load, its change against
the run at twice the speed, stiffness, displacement at peak, bonds broken, wall time.
Finished runs are reused (content-addressed run folders), so the study can be resumed.

usage: python benchmarks/bend_speed_study.py [--scenario NAME] [--factors 2,1,0.5]
                                             [--set NAME=VALUE]... [--out DIR] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from barleydem.runner import execute
from barleydem.scenario import load, parse_overrides


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="quick-flexible")
    ap.add_argument("--factors", default="2,1,0.5,0.25", help="speed multipliers, fastest first")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=Path, default=Path("runs/bend-speed-study"))
    ap.add_argument("--json", type=Path, default=None, help="also write the table as JSON")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)

    base = load(args.scenario).with_params(parse_overrides(tuple(args.overrides)))
    v0 = base.params.indenter_speed_m_s
    scale = base.params.density_scale
    factors = sorted((float(f) for f in args.factors.split(",")), reverse=True)
    rows = []
    for f in factors:
        sc = base.with_params({"indenter_speed_m_s": v0 * f})
        t0 = time.monotonic()
        res = execute(sc, args.seed, args.out)
        rows.append({
            "speed_m_s": v0 * f, "speed_sqrt_scale": v0 * f * math.sqrt(scale),
            "peak_load_N": res["peak_load_N"], "stiffness_N_per_m": res["stiffness_N_per_m"],
            "beam_stiffness_N_per_m": res["beam_stiffness_N_per_m"], "disp_at_peak_mm": res["disp_at_peak_mm"],
            "load_drop_fraction": res["load_drop_fraction"], "bonds_broken": res["bonds_broken"],
            "quasi_static_error": res.get("quasi_static_error"), "steps": res.get("steps"),
            "wall_s": res["wall_s"], "engine_cpu_s": res.get("engine_cpu_s"), "cached": res.get("cached"),
            "run_dir": res["run_dir"], "study_wall_s": round(time.monotonic() - t0, 1),
        })
        print(f"done speed {v0 * f:g} m/s: peak {res['peak_load_N']:.4f} N ({res['wall_s']:.0f} s)",
              file=sys.stderr, flush=True)
    print(f"scenario {base.name}: density_scale {scale:g}, dt-limited, seed {args.seed}")
    hdr = (f"{'speed m/s':>10} {'v*sqrt(s)':>9} {'peak N':>8} {'d peak %':>8} {'k N/m':>8} {'k_beam':>8} "
           f"{'d@pk mm':>8} {'drop':>5} {'broken':>6} {'qs err':>6} {'steps':>8} {'wall s':>7} {'cpu s':>7}")
    print(hdr)
    for i, r in enumerate(rows):
        dp = "" if i == 0 else f"{100 * (r['peak_load_N'] / rows[i - 1]['peak_load_N'] - 1):+.2f}"
        print(f"{r['speed_m_s']:>10g} {r['speed_sqrt_scale']:>9.3f} {r['peak_load_N']:>8.4f} {dp:>8} "
              f"{r['stiffness_N_per_m']:>8.1f} {r['beam_stiffness_N_per_m']:>8.1f} {r['disp_at_peak_mm']:>8.3f} "
              f"{r['load_drop_fraction']:>5.2f} {r['bonds_broken']:>6d} {r['quasi_static_error'] or float('nan'):>6.3f} "
              f"{r['steps'] or 0:>8d} {r['wall_s']:>7.1f} {r['engine_cpu_s'] or float('nan'):>7.1f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
