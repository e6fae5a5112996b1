"""Run design points seed by seed (a measurement, not a test): the runs behind the figure of merit.

For every seed, every point of ``--points`` (values of one factor, the others at the
scenario's baseline) is run; with ``packing = "shared"`` the points of a seed start from
one packing, made by the first of them.  Runs go ``--jobs`` at a time (public multisphere
is serial: one core per run) in blocks of ``--jobs`` seeds: the first point of each seed of a
block, then the next points, so that the block's packings are made side by side and no run waits
for the packing of a seed whose other point is running (:func:`job_order`).  Finished runs are reused
(content-addressed run folders), so the command resumes where it stopped; re-analyse the
folders with ``benchmarks/repose_estimators.py``.

    python benchmarks/repose_pairs.py --scenario paper-rigid-300 --factor x2 --points 0.5 0.9 \\
        --seeds 1001-1004 --set packing=shared --out /work/runs/rigid/pairs --jobs 1
"""
from __future__ import annotations

import argparse
import logging
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from barleydem import scenario
from barleydem.runner import execute

log = logging.getLogger("repose_pairs")


def job_order(seeds: list[int], points: list[float], jobs: int) -> list[tuple[int, float]]:
    """(seed, point) in blocks of ``jobs`` seeds, point by point within a block."""
    out = []
    for b in range(0, len(seeds), max(1, jobs)):
        block = seeds[b:b + max(1, jobs)]
        out += [(s, x) for x in points for s in block]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper-rigid-300")
    ap.add_argument("--factor", default="x2")
    ap.add_argument("--points", nargs="+", type=float, default=[0.5, 0.9])
    ap.add_argument("--seeds", required=True, help="FIRST-LAST")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    base = scenario.load(a.scenario).with_params(scenario.parse_overrides(tuple(a.set)))
    lo, hi = (int(v) for v in a.seeds.split("-"))
    jobs = job_order(list(range(lo, hi + 1)), a.points, a.jobs)

    def one(job):
        s, x = job
        sc = base.with_params({a.factor: x})
        try:
            r = execute(sc, s, a.out)
        except Exception as exc:  # noqa: BLE001 - a failed run is reported, the study goes on
            log.error("seed %d %s=%s FAILED: %s", s, a.factor, x, exc)
            return
        pre = r.get("requires", {}).get("repose-packing", {})
        log.info("seed %d %s=%s: profile %.2f image %.2f h/r %.2f collapsed %s %s cpu %.0f s packing %s%s",
                 s, a.factor, x, r.get("angle_profile_deg", float("nan")), r["angle_image_deg"],
                 r["angle_hr_deg"], r.get("collapsed"), r["ended_by"], r.get("engine_cpu_s", 0),
                 pre.get("run_id", "-"), " (cached)" if r.get("cached") else "")

    with ThreadPoolExecutor(a.jobs) as pool:
        list(pool.map(one, jobs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
