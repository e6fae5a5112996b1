#!/usr/bin/env python3
"""Executors side by side on the same batch of real runs: 1 local job, 2 local jobs, 2 Dask workers.

The batch is one campaign stage of ``--runs`` real LAMMPS bends of a scenario (default the tiny
bend, a few seconds each), the design points spread over its first factor's range, one seed
each.  Every configuration runs the same batch in a fresh campaign folder (nothing cached),
through :class:`barleydem.campaign.campaign.Campaign` exactly as a calibration does; the Dask one on a
``LocalCluster`` on loopback (2 single-thread workers).  Printed: the batch wall time and the
engine CPU seconds of each configuration, the speed-up of 2 local jobs over 1 (target >= 1.8 on
2 free cores), and the Dask executor's overhead against the 2-job local pool in % of the batch
wall time (target < 3 %).  ``--rounds`` repeats the three configurations in turn (medians are
printed) to even out a shared machine's load.

usage: python benchmarks/executors.py [--scenario FILE] [--runs 8] [--rounds 1] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from barleydem.campaign.campaign import Campaign
from barleydem.campaign.executors import DaskExecutor, LocalExecutor
from barleydem.scenario import load

TINY = Path(__file__).resolve().parents[1] / "tests" / "data" / "scenarios" / "tiny-flexible.toml"


def batch(sc, n: int):
    """``n`` design points over the first factor's range (coded -1 .. +1), the others at their centres."""
    coded = np.linspace(-1.0, 1.0, n)
    pts = [{f.id: (f.natural(z) if j == 0 else f.natural(0.0)) for j, f in enumerate(sc.factors)} for z in coded]
    f0 = sc.factors[0]
    return pts, coded.reshape(-1, 1), [f0.id], [f0.low], [f0.high]


def run_once(sc, n: int, executor, root: Path) -> dict:
    """Wall time and engine CPU of the batch through ``executor`` in the fresh folder ``root``."""
    pts, coded, fids, lo, hi = batch(sc, n)
    t0 = time.monotonic()
    with Campaign(root, sc, policy="abort", executor=executor) as camp:
        st = camp.run_stage("bench", pts, coded, fids, lo, hi, replicates=1)
    wall = time.monotonic() - t0
    assert st.n_cached == 0 and st.n_engine_runs == n, "the batch must run, not come from disk"
    return {"wall_s": wall, "engine_cpu_s": sum(r.engine_cpu_s for r in st.records),
            "responses": [r.response for r in st.records]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(TINY))
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    import distributed

    sc = load(args.scenario)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                                       host="127.0.0.1", dashboard_address=None)
    client = distributed.Client(cluster)
    configs = {"local, 1 job": lambda: LocalExecutor(1), "local, 2 jobs": lambda: LocalExecutor(2),
               "dask, 2 workers": lambda: DaskExecutor(client=client)}
    results: dict[str, list[dict]] = {k: [] for k in configs}
    try:
        with tempfile.TemporaryDirectory(prefix="barleydem-bench-") as tmp:
            for rnd in range(args.rounds):
                for name, make in configs.items():
                    root = Path(tmp) / f"r{rnd}-{name.replace(', ', '-').replace(' ', '')}"
                    results[name].append(run_once(sc, args.runs, make(), root))
                    print(f"round {rnd + 1}: {name}: {results[name][-1]['wall_s']:.1f} s", flush=True)
    finally:
        client.close()
        cluster.close()
    ref = results["local, 1 job"][0]["responses"]
    for name, rs in results.items():   # the same runs: the same responses, whatever the executor
        assert all(np.allclose(r["responses"], ref, rtol=1e-9) for r in rs), name
    wall = {k: statistics.median(r["wall_s"] for r in v) for k, v in results.items()}
    cpu = {k: statistics.median(r["engine_cpu_s"] for r in v) for k, v in results.items()}
    speedup = wall["local, 1 job"] / wall["local, 2 jobs"]
    overhead = 100.0 * (wall["dask, 2 workers"] - wall["local, 2 jobs"]) / wall["local, 2 jobs"]
    load1, load5, _ = os.getloadavg()
    print(f"\nscenario {sc.name}: {args.runs} real runs per batch, {args.rounds} round(s), "
          f"{os.cpu_count()} cores, load average {load1:.2f} (1 min) {load5:.2f} (5 min)")
    print(f"{'configuration':<18} {'batch wall s':>12} {'engine CPU s':>12}")
    for k in configs:
        print(f"{k:<18} {wall[k]:>12.1f} {cpu[k]:>12.1f}")
    print(f"speed-up of 2 local jobs over 1: {speedup:.2f}x (target >= 1.8x on 2 free cores)")
    print(f"Dask overhead against the 2-job local pool: {overhead:+.1f} % of the batch wall time (target < 3 %)")
    if args.json:
        args.json.write_text(json.dumps({"wall_s": wall, "engine_cpu_s": cpu, "speedup": speedup,
                                         "dask_overhead_percent": overhead, "runs": args.runs,
                                         "rounds": args.rounds, "load1": load1, "load5": load5}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
