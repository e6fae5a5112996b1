"""Twin targets for ``calibrate rigid --method emulator``: does the region cover a truth it was not shown?

For each twin ``i`` (folder ``OUT/twin-i``):

1. **Truth** (``twin.json``, drawn once from ``--seed`` + i and never printed before scoring): a point of
   the emulator's box (coded, uniform in [-``--inner``, ``--inner``] per factor, so that it lies inside
   the ranges); the other factors at mid level, as the method fixes them.
2. **Physical data**: ``--repeats`` heaps of the model at the truth on fresh packings (campaign
   ``truth/``), reduced to mean, sd and n per ``--responses`` and written as a physical data file
   (``physical.csv``): what the calibration sees.
3. **Calibration**: the emulator method on the scenario with that file as its targets (campaign ``cal/``).
4. **Score** (the only step that reads ``twin.json`` after the draw): the region covers the truth (its
   combined implausibility under the final emulators below the cutoff, and inside every factor's
   range), the verified point's mean response within the physical band, the engine CPU-hours.

Every step is a campaign in the store: rerun the same command to resume (nothing finished runs twice).
``scores.json`` and a table on stdout hold the result.

    python benchmarks/rigid_twins.py --scenario quick-rigid --out runs/rigid-twins --twins 3 --jobs 2
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DEFAULT_RESPONSES = ("angle_image_deg", "angle_hr_deg", "height_mm", "spread_radius_mm")


def draw_truth(path: Path, sc, seed: int, inner: float) -> None:
    """Write the twin's truth to ``path`` (once: an existing file is kept)."""
    from barleydem.calibration.method import choose_factors
    from barleydem.runner import write_json_atomic

    if path.is_file():
        return
    fids = choose_factors(sc)
    box = sc.box.subset(fids)
    z = np.round(np.random.default_rng(seed).uniform(-inner, inner, box.k), 4)
    write_json_atomic(path, {"seed": seed, "factors": fids, "coded": [float(v) for v in z],
                             "natural": box.point(z), "scenario": sc.name})


def _read_truth(path: Path) -> dict:
    return json.loads(path.read_text())


def physical_heaps(folder: Path, sc, truth_path: Path, repeats: int, responses, jobs: int, twin: int) -> Path:
    """Run the truth's heaps and write ``physical.csv`` (mean, sd, n per response); its path.

    The stage is named after the twin, so that each twin's physical heaps start from packings of their own
    (a stage's seeds derive from its name)."""
    from barleydem.calibration.path import fixed_values
    from barleydem.campaign.campaign import Campaign
    from barleydem.campaign.executors import LocalExecutor

    t = _read_truth(truth_path)
    point = {**fixed_values(sc, t["factors"]), **t["natural"]}
    with Campaign(folder / "truth", sc, policy="retry", executor=LocalExecutor(jobs)) as camp:
        stage = camp.run_stage(f"physical_twin{twin}", [point], None, replicates=repeats)
        rows = ["# the model's own heaps at a twin truth (benchmarks/rigid_twins.py)",
                "test,lift_speed_m_s,observable,replicate,value,unit,kind"]
        for r in responses:
            v = np.array([run.responses.get(r) for run in stage.ok()], float)
            v = v[np.isfinite(v)]
            if v.size < 2:
                raise RuntimeError(f"{folder}: fewer than two heaps give {r}; cannot make a target")
            rows += [f"repose,,{r},,{float(v.mean())!r},,mean", f"repose,,{r},,{float(v.std(ddof=1))!r},,sd",
                     f"repose,,{r},,{v.size},,n"]
    path = folder / "physical.csv"
    path.write_text("\n".join(rows) + "\n")
    return path


def calibrate(folder: Path, sc, physical: Path, jobs: int, twin: int) -> dict:
    """Run (or resume) the emulator method against ``physical``; its record.

    The campaign's seeds are salted with the twin, so that twins do not share packings."""
    from barleydem.calibration.method import run_emulator
    from barleydem.calibration.emulator_record import write_report
    from barleydem.campaign.campaign import Campaign
    from barleydem.cli.emulator import physical_targets
    from barleydem.campaign.executors import LocalExecutor

    root = folder / "cal"
    with Campaign(root, sc, policy="retry", executor=LocalExecutor(jobs), seed_salt=f"twin{twin}") as camp:
        rec = run_emulator(camp, targets=physical_targets(physical, sc), notify=lambda m: print(f"  {m}"),
                           confirm=True)
        rec.write(root / "calibration.json")
    write_report(rec, root)
    return rec.to_dict()


def score(rec: dict, truth: dict) -> dict:
    """Did the region cover the truth, and was the verified point's response in the band?"""
    from barleydem.calibration import emulator, history

    ems = {r: emulator.Emulator.from_dict(d) for r, d in rec["emulators"].items()}
    tg = [history.Target(**t) for t in rec["targets"]]
    pct = rec["settings"].get("emulator_discrepancy_percent", 5.0)
    cutoff = rec["settings"].get("emulator_cutoff", 3.0)
    i_truth = history.implausibility_at(ems, tg, truth["coded"], pct)
    ranges = rec["region"].get("ranges") or {}
    in_ranges = bool(ranges) and all(ranges[f][0] <= v <= ranges[f][1] for f, v in truth["natural"].items())
    ver = (rec.get("verification") or {}).get("chosen") or {}
    per = ver.get("per_response") or {}
    in_band = {r: bool(v.get("within_scatter")) for r, v in per.items()}
    cpu_h = (rec.get("engine_cpu_s_total") or 0.0) / 3600.0
    return {"status": rec["status"], "implausibility_at_truth": i_truth, "covered": bool(i_truth < cutoff and in_ranges),
            "truth_in_ranges": in_ranges, "verified_in_band": in_band,
            "verified_main_in_band": bool(in_band.get(tg[0].response, False)),
            "verdicts": {r: v.get("verdict") for r, v in per.items()}, "runs": rec.get("runs_total"),
            "engine_cpu_h": cpu_h, "region_fraction": rec["region"].get("fraction"),
            "truth": truth["natural"], "chosen": rec.get("chosen")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="quick-rigid", help="scenario name or file (default quick-rigid)")
    ap.add_argument("--out", type=Path, required=True, help="folder of the twins (rerun to resume)")
    ap.add_argument("--twins", type=int, default=3)
    ap.add_argument("--seed", type=int, default=2912, help="the twins' truths derive from seed + i")
    ap.add_argument("--inner", type=float, default=0.6, help="truths lie in [-inner, inner] per coded factor")
    ap.add_argument("--repeats", type=int, default=5, help="physical heaps per twin (the study had 5)")
    ap.add_argument("--responses", nargs="+", default=list(DEFAULT_RESPONSES))
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    from barleydem.scenario import load

    sc = load(args.scenario)
    if sc.calibration.method != "emulator":
        import dataclasses

        sc = dataclasses.replace(sc, calibration=dataclasses.replace(sc.calibration, method="emulator"))
    args.out.mkdir(parents=True, exist_ok=True)
    scores = {}
    for i in range(1, args.twins + 1):
        folder = args.out / f"twin-{i}"
        folder.mkdir(exist_ok=True)
        draw_truth(folder / "twin.json", sc, args.seed + i, args.inner)
        print(f"twin {i}: physical heaps ({args.repeats})")
        physical = physical_heaps(folder, sc, folder / "twin.json", args.repeats, args.responses, args.jobs, i)
        print(f"twin {i}: calibration")
        rec = calibrate(folder, sc, physical, args.jobs, i)
        scores[f"twin-{i}"] = score(rec, _read_truth(folder / "twin.json"))   # the truth is read here only
    from barleydem.runner import write_json_atomic

    write_json_atomic(args.out / "scores.json", scores)
    print("| twin | status | I at truth | covered | verified in band | runs | engine CPU-h | region |")
    print("|---|---|---|---|---|---|---|---|")
    for k, s in scores.items():
        frac = s["region_fraction"]
        print(f"| {k} | {s['status']} | {s['implausibility_at_truth']:.2f} | {s['covered']} | "
              f"{s['verified_main_in_band']} | {s['runs']} | {s['engine_cpu_h']:.2f} | "
              f"{'-' if frac is None or not math.isfinite(frac) else f'{100 * frac:.0f} %'} |")
    ok = sum(s["covered"] and s["verified_main_in_band"] for s in scores.values())
    print(f"{ok} of {len(scores)} twins: region covers the truth and the verified point is in the band")
    return 0


if __name__ == "__main__":
    sys.exit(main())
