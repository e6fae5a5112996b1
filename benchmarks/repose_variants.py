"""Fidelity variants of the rigid repose model against the study's own simulated numbers.

A measurement, not a test.  Each variant is a set of parameter overrides of the scenario
(:data:`VARIANTS`); each is run at the study's calibrated set and at two Plackett-Burman corners
(:data:`POINTS`: Table 3's runs 12 and 2, the lowest and the highest angle the study published),
on fresh packings (``packing = "shared"``: the three points of a seed and variant start from one
packing, so the points are blocked by packing).  Finished runs are reused (content-addressed run
folders), so ``run`` resumes where it stopped; ``table`` reads the records only (``result.json``),
so it works on a store unpacked from a records-only pack.

    python benchmarks/repose_variants.py run --scenario quick-rigid --variants g1,com-g1 \\
        --seeds 3001-3008 --out /work/runs/variants --jobs 2
    python benchmarks/repose_variants.py table /work/runs/variants --csv docs/data/repose_variants.csv

The table gives, per variant, estimator and point: runs, collapsed runs, the mean over the collapsed
runs; per variant and estimator the within-packing sd (the residual of packing + point over the
collapsed runs, i.e. what one more seed at one point scatters beyond its packing), the
between-packing sd (of the packing means, less the within part), the corner difference
(run 2 - run 12) against the study's 8.39 deg, and the engine CPU per run.
"""
from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

log = logging.getLogger("repose_variants")

#: the study's calibrated set (x2, x3, x5 at its optimum, x1, x4, x6 mid) and Table 3's runs 12 and 2
POINTS: dict[str, dict[str, float]] = {
    "cal": {"x1": 0.35, "x2": 0.63, "x3": 0.12, "x4": 0.35, "x5": 0.53, "x6": 0.2},
    "pb12": {"x1": 0.2, "x2": 0.5, "x3": 0.05, "x4": 0.2, "x5": 0.4, "x6": 0.1},
    "pb2": {"x1": 0.2, "x2": 0.9, "x3": 0.3, "x4": 0.2, "x5": 0.8, "x6": 0.3},
}
#: the study's angles at those points (deg): the verification mean and Table 3
STUDY = {"cal": 20.58, "pb12": 18.13, "pb2": 26.52}
#: the study's pure-error sd over its five Box-Behnken centre runs (Table 7), deg
STUDY_PURE_ERROR_SD = 0.55

#: variant name -> parameter overrides (on top of the scenario)
VARIANTS: dict[str, dict[str, object]] = {
    # the model before 2026-12-22, the study's 3.87 MPa stems (pinned: the scenarios' default is now g1)
    "current": {"shear_modulus_Pa": 3.87e6},
    "g1": {"shear_modulus_Pa": 1.0e6},                              # softer stems: about twice the time step
    "g1-lift05": {"shear_modulus_Pa": 1.0e6, "lift_speed_m_s": 0.05},          # the physical test's lift
    "g1-bow": {"shear_modulus_Pa": 1.0e6, "curvature_radius_mm": 200.0},       # a mild stem bow
    "com-g1": {"shear_modulus_Pa": 1.0e6, "rolling_arm": "centre_of_mass"},   # the study's rolling arm
    "com-g1-lift05": {"shear_modulus_Pa": 1.0e6, "rolling_arm": "centre_of_mass", "lift_speed_m_s": 0.05},
    "com-g1-bow": {"shear_modulus_Pa": 1.0e6, "rolling_arm": "centre_of_mass", "curvature_radius_mm": 200.0},
    "com-cdt-g1": {"shear_modulus_Pa": 1.0e6, "rolling_arm": "centre_of_mass", "rolling_model": "cdt"},
}
#: from the 24 flanks of the 12 side views (left, right of each): the mean of each view's lower
#: flank (the run-out side of a heap that fell one way) and the mean |left - right| (how lopsided)
FLANK_DERIVED = ("angle_lower_flank_deg", "flank_asymmetry_deg")
ESTIMATORS = ("angle_photo_deg", *FLANK_DERIVED, "angle_image_deg", "angle_profile_deg", "angle_hr_deg", "angle_deg",
              "heap_height_mm", "spread_radius_mm")


def job_order(seeds: list[int], variants: list[str], jobs: int) -> list[tuple[int, str, str]]:
    """(seed, variant, point): blocks of ``jobs`` seeds, variant by variant, point by point, so
    that the block's packings are made side by side and every variant advances together."""
    out = []
    for b in range(0, len(seeds), max(1, jobs)):
        block = seeds[b:b + max(1, jobs)]
        out += [(s, v, pt) for v in variants for pt in POINTS for s in block]
    return out


def run(a) -> int:
    from barleydem import scenario
    from barleydem.runner import execute

    base = scenario.load(a.scenario)
    variants = a.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        print(f"unknown variant(s) {unknown}; known: {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    lo, hi = (int(v) for v in a.seeds.split("-"))

    def one(job):
        s, v, pt = job
        sc = base.with_params({**VARIANTS[v], **POINTS[pt]})
        try:
            r = execute(sc, s, a.out)
        except Exception as exc:  # noqa: BLE001 - a failed run is reported, the study goes on
            log.error("seed %d %s %s FAILED: %s", s, v, pt, exc)
            return
        log.info("seed %d %-14s %-4s photo %6.2f image %6.2f profile %6.2f h/r %6.2f collapsed %s cpu %4.0f s%s",
                 s, v, pt, r.get("angle_photo_deg", math.nan), r["angle_image_deg"], r.get("angle_profile_deg", math.nan),
                 r["angle_hr_deg"], r.get("collapsed"), r.get("engine_cpu_s", 0), " (cached)" if r.get("cached") else "")

    with ThreadPoolExecutor(a.jobs) as pool:
        list(pool.map(one, job_order(list(range(lo, hi + 1)), variants, a.jobs)))
    return 0


def _variant_of(params: dict) -> str | None:
    for name, over in sorted(VARIANTS.items(), key=lambda kv: -len(kv[1])):
        if all(params.get(k) == v for k, v in over.items()):
            # the variant's own overrides, and no longer variant's ones
            return name
    return None


def _point_of(params: dict, factors: dict[str, str]) -> str | None:
    for name, pt in POINTS.items():
        if all(abs(float(params[factors[x]]) - v) < 1e-12 for x, v in pt.items()):
            return name
    return None


def read_rows(root: Path) -> list[dict]:
    """One row per finished repose run under ``root`` (records only)."""
    from barleydem import scenario

    factors = {f.id: f.param for f in scenario.load("quick-rigid").factors}
    packs = {}
    for res_path in root.glob("repose-packing-*/result.json"):
        res = json.loads(res_path.read_text())
        packs[res_path.parent.name.removeprefix("repose-packing-")] = res
    rows = []
    for res_path in sorted(root.glob("repose-[0-9a-f]*/result.json")):
        spec = json.loads((res_path.parent / "spec.json").read_text())
        res = json.loads(res_path.read_text())
        params = spec["params"]
        v, pt = _variant_of(params), _point_of(params, factors)
        if v is None or pt is None:
            continue
        pre = res.get("requires", {}).get("repose-packing", {})
        pres = packs.get(str(pre.get("run_id", "")).removeprefix("repose-packing-"), {})
        row = {"run_id": res_path.parent.name, "variant": v, "point": pt, "seed": spec["seed"],
               "n_stems": params["n_stems"], "template_hash": spec["template_hash"],
               "packing_id": pre.get("run_id", ""), "collapsed": bool(res.get("collapsed")),
               "packed_height_mm": res.get("packed_height_mm", math.nan),
               "point_cpu_s": res.get("engine_cpu_s", math.nan), "packing_cpu_s": pres.get("engine_cpu_s", math.nan)}
        row.update({e: res.get(e, math.nan) for e in ESTIMATORS if e not in FLANK_DERIVED})
        row.update(flank_summary(res.get("angle_image_flanks")))
        rows.append(row)
    return rows


def flank_summary(flanks) -> dict[str, float]:
    """:data:`FLANK_DERIVED` from a run's ``angle_image_flanks`` (NaN where a view lacks a flank)."""
    f = np.array([math.nan if v is None else v for v in (flanks or [])], float).reshape(-1, 2)
    ok = np.isfinite(f).all(axis=1)
    if not ok.any():
        return {k: math.nan for k in FLANK_DERIVED}
    return {"angle_lower_flank_deg": float(f[ok].min(axis=1).mean()),
            "flank_asymmetry_deg": float(np.abs(f[ok, 0] - f[ok, 1]).mean())}


def within_between(rows: list[dict], key: str) -> tuple[float, float, int]:
    """Within-packing sd (residual of packing + point) and between-packing sd, over collapsed runs."""
    import pandas as pd
    import statsmodels.formula.api as smf

    d = pd.DataFrame([r for r in rows if r["collapsed"] and np.isfinite(r[key])])
    if len(d) < 4 or d["packing_id"].nunique() < 2:
        return math.nan, math.nan, 0
    d = d.rename(columns={key: "y"})
    fit = smf.ols("y ~ C(packing_id) + C(point)", data=d).fit()
    sd_w = math.sqrt(fit.mse_resid) if fit.df_resid > 0 else math.nan
    # packing means after removing the point effects; their variance less the within part
    pt_means = d.groupby("point")["y"].transform("mean")
    pk = (d["y"] - pt_means).groupby(d["packing_id"])
    m, n = pk.mean(), pk.size()
    var_b = float(m.var(ddof=1) - (sd_w ** 2) * float((1 / n).mean()))
    return sd_w, math.sqrt(max(var_b, 0.0)), int(fit.df_resid)


def table(a) -> int:
    rows = read_rows(a.root)
    if a.csv:
        keys = list(rows[0]) if rows else []
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        with open(a.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, keys)
            w.writeheader()
            w.writerows(rows)
    by_v: dict[str, list[dict]] = {}
    for r in rows:
        by_v.setdefault(r["variant"], []).append(r)
    if a.packing_band > 0:
        # the packing-selection variant: only the packings whose height lies within the band about
        # the median packed height of the variant's packings (a selection, not a new run)
        for v, rr in list(by_v.items()):
            heights = {r["packing_id"]: r["packed_height_mm"] for r in rr}
            med = float(np.median(list(heights.values())))
            keep = {k for k, h in heights.items() if abs(h - med) <= a.packing_band}
            by_v[f"{v}+packed{a.packing_band:g}mm"] = [r for r in rr if r["packing_id"] in keep]
    for v, rr in sorted(by_v.items()):
        if not rr:
            print(f"\n### {v}: no runs")
            continue
        packs = {r["packing_id"]: r["packing_cpu_s"] for r in rr}
        heights = [r["packed_height_mm"] for r in rr if r["point"] == "cal"]
        over = VARIANTS[v.split("+")[0]]
        print(f"\n### {v}: {len(rr)} runs on {len(packs)} packings ({', '.join(f'{k}={x}' for k, x in over.items()) or 'as the scenario'})")
        print(f"engine CPU per run {np.median([r['point_cpu_s'] for r in rr]):.0f} s median, packing "
              f"{np.nanmedian(list(packs.values())):.0f} s median; collapsed "
              + ", ".join(f"{pt} {sum(r['collapsed'] for r in rr if r['point'] == pt)}/{sum(r['point'] == pt for r in rr)}"
                          for pt in POINTS)
              + (f"; packed height {min(heights):.1f}-{max(heights):.1f} mm" if heights else ""))
        print("| estimator | cal (study 20.58) | pb12 (18.13) | pb2 (26.52) | pb2 - pb12 (8.39) | sd within "
              "(study 0.55) | sd between | df |")
        print("|---|---|---|---|---|---|---|---|")
        for e in ESTIMATORS:
            cells = []
            means = {}
            for pt in POINTS:
                y = np.array([r[e] for r in rr if r["point"] == pt and r["collapsed"] and np.isfinite(r[e])])
                means[pt] = y.mean() if len(y) else math.nan
                cells.append(f"{means[pt]:.2f} (n {len(y)})" if len(y) else "-")
            sd_w, sd_b, df = within_between(rr, e)
            cells.append(f"{means['pb2'] - means['pb12']:+.2f}")
            cells += [f"{sd_w:.2f}", f"{sd_b:.2f}", str(df)]
            print(f"| {e} | " + " | ".join(cells) + " |")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--scenario", default="quick-rigid")
    r.add_argument("--variants", default="current,g1,com-g1")
    r.add_argument("--seeds", required=True, help="FIRST-LAST")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--jobs", type=int, default=1)
    t = sub.add_parser("table")
    t.add_argument("root", type=Path)
    t.add_argument("--csv", type=Path)
    t.add_argument("--packing-band", type=float, default=3.0,
                   help="also each variant on the packings within +- this many mm of its median packed height (0: off)")
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    return run(a) if a.cmd == "run" else table(a)


if __name__ == "__main__":
    sys.exit(main())
