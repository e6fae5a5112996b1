"""Re-analyse finished repose run folders with variants of the angle estimators.

Reads each folder's final.liggghts (no engine run) and prints, per estimator variant, the
per-seed values, mean, sd and robust sd (1.4826 MAD) across the folders, so estimators
can be compared on the same heaps.

    python benchmarks/repose_estimators.py runs/precision/quick-rigid
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from barleydem.dumps import read_dump
from barleydem.responses import repose

VARIANTS = {
    "image mean 20-80 (default)": dict(kind="image", lo=0.2, hi=0.8, stat="mean"),
    "image median 20-80": dict(kind="image", lo=0.2, hi=0.8, stat="median"),
    "image mean 10-90": dict(kind="image", lo=0.1, hi=0.9, stat="mean"),
    "image mean 30-70": dict(kind="image", lo=0.3, hi=0.7, stat="mean"),
    "image mean, opening 3 mm": dict(kind="image", lo=0.2, hi=0.8, stat="mean", opening=3e-3),
    "cone 20-80 (default)": dict(kind="cone", lo=0.2, hi=0.8),
    "cone 10-90": dict(kind="cone", lo=0.1, hi=0.9),
    "cone sector median": dict(kind="cone_sector_median", lo=0.2, hi=0.8),
    "h/r (h99.5 / r95)": dict(kind="hr"),
}


def evaluate(atoms, v: dict) -> float:
    d = atoms[atoms["z"] > -1e-3]
    x, y, z, r = (d[c].to_numpy(float) for c in ("x", "y", "z", "radius"))
    if v["kind"] == "image":
        res = repose.image_angle(x, y, z, r, lo=v["lo"], hi=v["hi"], opening=v.get("opening", 1.2e-3))
        f = np.array(res["angle_image_flanks"], float)
        f = f[np.isfinite(f)]
        return float(np.mean(f) if v["stat"] == "mean" else np.median(f))
    if v["kind"] == "hr":
        return repose.height_over_radius(x, y, z, r)["angle_hr_deg"]
    H, gx, gy = repose.height_map(x, y, z, r)
    res = repose.cone_fit(H, gx, gy, v["lo"], v["hi"])
    if v["kind"] == "cone_sector_median":
        return float(np.median(res["angle_sectors_deg"]))
    return res["angle_deg"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+", type=Path, help="run folders or folders holding run folders")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    runs = []
    for f in a.folders:
        runs += [f] if (f / "result.json").exists() else sorted(p.parent for p in f.glob("*/result.json"))
    seeds, heaps = [], []
    for r in runs:
        seeds.append(json.loads((r / "result.json").read_text())["seed"])
        heaps.append(read_dump(r / "final.liggghts")[-1].atoms)
    out = {"runs": [str(r) for r in runs], "seeds": seeds}
    print(f"{len(runs)} heaps, seeds {seeds}")
    for name, v in VARIANTS.items():
        vals = np.array([evaluate(h, v) for h in heaps])
        ok = vals[np.isfinite(vals)]
        sd = float(ok.std(ddof=1)) if len(ok) > 1 else math.nan
        rsd = float(1.4826 * np.median(np.abs(ok - np.median(ok))))
        out[name] = {"values": vals.round(2).tolist(), "mean": float(ok.mean()), "sd": sd, "robust_sd": rsd}
        print(f"  {name:28s} mean {ok.mean():6.2f}  sd {sd:5.2f}  robust sd {rsd:5.2f}  "
              f"values {' '.join(f'{x:.1f}' for x in vals)}")
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
