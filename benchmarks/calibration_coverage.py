"""Does the whole calibration tell the truth under noise?  (a measurement, not a test)

Runs ``barleydem.calibrate.run_calibration`` on the fake engine (``fake-plane``:
y = 10 + 10 a + 6 b - 3 c - 4 a^2 + N(0, sd), target 20) over ``--sets`` independent noise
realisations (the fake engine's ``noise_set`` parameter) for each noise sd in ``--sd``, and
prints per level:

* ``calibrated``: fraction of campaigns that ended ``calibrated``;
* ``false_stop``: fraction that stopped with a claim the known true surface contradicts
  ("no significant effect" when the true surface varies over the box; "cannot be reached" /
  "outside the box" / "path limit" when the target is reachable inside the allowed parameter
  ranges; "path not reached" when the true response at a walked path point passes the target);
* ``true_stop``: stops whose claim is true; ``failed``: ``analysis_failed``;
* ``coverage``: fraction of calibrated campaigns whose reported interval for the response at
  the answer (``record["uncertainty"]["response_interval"]``) holds the true response there;
  NaN while the campaign reports no interval;
* ``median |err|``: median |true response at the chosen point - target| over calibrated ones;
* ``runs``: median and maximum engine runs per campaign; ``cpu_s``: engine CPU seconds.

Replicates are whatever the campaign's own rule gives: the pilot's centre runs plan the seeds per
point for power 0.8 at the relevant effect (``barleydem.plan``), capped by ``--max-replicates``
(which sets ``calibration.max_replicates``; the scenario's own cap is its ``replicates`` = 2).  Campaign folders live under ``--out`` (one per level and
set), so an interrupted study resumes without rerunning a finished run; ``--jobs`` campaigns
run side by side (each one engine run at a time).

    python benchmarks/calibration_coverage.py --out runs/coverage --sets 20 --jobs 1 --max-replicates 10
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import optimize

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
FAKE = TESTS / "data" / "scenarios" / "fake-plane.toml"
for p in (str(ROOT), str(TESTS)):
    if p not in sys.path:
        sys.path.insert(0, p)

CLAIMS_UNREACHABLE = ("outside_box", "path_limit")


def _scenario(path: str, sd: float, noise_set: int, overrides: dict, max_replicates: int = 0):
    import dataclasses

    from barleydem import scenario

    sc = scenario.load(path).with_params({**overrides, "noise_sd": sd, "noise_set": float(noise_set)})
    if max_replicates:
        sc = dataclasses.replace(sc, calibration=dataclasses.replace(sc.calibration, max_replicates=max_replicates))
    return sc


def reachable_in_limits(sc) -> bool:
    """Whether the true fake surface meets the target somewhere inside the allowed parameter ranges."""
    import dataclasses

    import fake_engine
    from barleydem.campaign import param_limits

    base = dataclasses.asdict(sc.params)
    names = [f.param for f in sc.factors]
    bounds = [param_limits(sc, n) for n in names]

    def f(x):
        return fake_engine.true_response({**base, **dict(zip(names, x))})

    x0 = np.array([(lo + hi) / 2.0 for lo, hi in bounds])
    lo_v = optimize.minimize(lambda x: f(x), x0, bounds=bounds, method="L-BFGS-B").fun
    hi_v = -optimize.minimize(lambda x: -f(x), x0, bounds=bounds, method="L-BFGS-B").fun
    return bool(lo_v <= sc.target.value <= hi_v)


def _varies_over(sc, box: dict[str, list[float]]) -> bool:
    """Whether the true response differs between the corners of a box (factor id -> [low, high])."""
    import dataclasses
    import itertools

    import fake_engine

    base = dataclasses.asdict(sc.params)
    ids = list(box)
    vals = []
    for corner in itertools.product(*(box[i] for i in ids)):
        vals.append(fake_engine.true_response({**base, **{sc.factor(i).param: v for i, v in zip(ids, corner)}}))
    return float(np.ptp(vals)) > 1e-9


def classify(sc, rec: dict) -> str:
    """``calibrated``, ``true_stop``, ``false_stop`` or ``failed`` for one campaign record."""
    import dataclasses

    import fake_engine

    status = rec["status"]
    if status == "calibrated":
        return "calibrated"
    if status == "analysis_failed":
        return "failed"
    if status == "no_significant_effect":
        bbd = rec["stages"].get("bbd") or []
        box = bbd[-1]["box"] if bbd else {f.id: [f.low, f.high] for f in sc.factors}
        return "false_stop" if _varies_over(sc, box) else "true_stop"
    if status in CLAIMS_UNREACHABLE:
        return "false_stop" if reachable_in_limits(sc) else "true_stop"
    if status == "path_not_reached":
        base = dataclasses.asdict(sc.params)
        info = rec["stages"]["path"]
        direction = 1 if info["direction"] == "ascent" else -1
        for pt in info["points"]:
            vals = {**base, **{sc.factor(f).param: v for f, v in info["fixed"].items()},
                    **{sc.factor(f).param: pt[f] for f in rec["significant"]}}
            if direction * (fake_engine.true_response(vals) - sc.target.value) >= 0:
                return "false_stop"
        return "true_stop"
    return "failed"


def one_campaign(args: tuple) -> dict:
    """Run (or resume) one campaign; returns the summary row (also cached as summary.json)."""
    path, sd, noise_set, out, overrides, max_reps = args
    import fake_engine

    fake_engine.install()
    from barleydem.calibrate import run_calibration
    from barleydem.campaign import Campaign

    folder = Path(out) / f"sd{sd:g}" / f"set{noise_set:03d}"
    summ = folder / "summary.json"
    if summ.is_file():
        return json.loads(summ.read_text())
    sc = _scenario(path, sd, noise_set, overrides, max_reps)
    run_calibration(Campaign(folder, sc, jobs=1)).write(folder / "calibration.json")
    rec = json.loads((folder / "calibration.json").read_text())
    row = {"sd": sd, "set": noise_set, "status": rec["status"], "kind": classify(sc, rec),
           "replicates": (rec.get("plan") or {}).get("replicates"),
           "verdict": (rec.get("verification") or {}).get("chosen", {}).get("verdict"),
           "runs": rec["runs_total"], "cpu_s": rec.get("engine_cpu_s_total", math.nan),
           "true_at_answer": None, "covered": None, "message": rec["message"][:300]}
    if rec["status"] == "calibrated":
        y_true = fake_engine.true_response(rec["params_chosen"])
        row["true_at_answer"] = y_true
        iv = (rec.get("uncertainty") or {}).get("response_interval")
        if iv is not None:
            row["covered"] = bool(iv[0] <= y_true <= iv[1])
    summ.write_text(json.dumps(row, indent=1))
    return row


def table(rows: list[dict], target: float) -> str:
    """The per-level table (markdown)."""
    out = ["| noise sd | sets | calibrated | false stop | true stop | failed | coverage | median abs err "
           "| runs median (max) | engine cpu s |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for sd in sorted({r["sd"] for r in rows}):
        rs = [r for r in rows if r["sd"] == sd]
        n = len(rs)
        frac = {k: sum(r["kind"] == k for r in rs) / n for k in ("calibrated", "false_stop", "true_stop", "failed")}
        cov = [r["covered"] for r in rs if r["covered"] is not None]
        err = [abs(r["true_at_answer"] - target) for r in rs if r["true_at_answer"] is not None]
        runs = [r["runs"] for r in rs]
        out.append(f"| {sd:g} | {n} | {frac['calibrated']:.2f} | {frac['false_stop']:.2f} | "
                   f"{frac['true_stop']:.2f} | {frac['failed']:.2f} | "
                   f"{np.mean(cov) if cov else math.nan:.2f} | {np.median(err) if err else math.nan:.3f} | "
                   f"{np.median(runs):.0f} ({max(runs)}) | {sum(r['cpu_s'] or 0 for r in rs):.0f} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(FAKE), help="a fake-engine scenario file")
    ap.add_argument("--sd", default="0.3,1.0,2.0", help="comma-separated noise sds")
    ap.add_argument("--sets", type=int, default=20, help="noise seed sets per level (>= 20 for the study)")
    ap.add_argument("--first-set", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1, help="campaigns side by side")
    ap.add_argument("--out", type=Path, default=Path("runs/coverage"))
    ap.add_argument("--max-replicates", type=int, default=10,
                    help="calibration.max_replicates of every campaign (the power rule's cap; 0: the scenario's)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="further parameter overrides (as barleydem --set)")
    ap.add_argument("--verbose", action="store_true", help="one line per campaign")
    a = ap.parse_args()
    from barleydem import scenario

    overrides = scenario.parse_overrides(tuple(a.set))
    sds = [float(s) for s in a.sd.split(",")]
    tasks = [(a.scenario, sd, k, str(a.out), overrides, a.max_replicates) for sd in sds
             for k in range(a.first_set, a.first_set + a.sets)]
    t0 = time.monotonic()
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as pool:
            rows = list(pool.map(one_campaign, tasks))
    else:
        rows = [one_campaign(t) for t in tasks]
    if a.verbose:
        for r in rows:
            print(f"sd {r['sd']:g} set {r['set']:3d}: {r['kind']:10s} {r['status']:22s} runs {r['runs']:4d} "
                  f"r {r.get('replicates')} {r.get('verdict')} "
                  f"true {r['true_at_answer'] if r['true_at_answer'] is None else round(r['true_at_answer'], 3)}"
                  f" | {r['message'][:150]}")
    target = scenario.load(a.scenario).target.value
    print(table(rows, target))
    print(f"\n{len(rows)} campaigns, wall {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
