"""Figure of merit of every repose angle estimator, re-analysed from finished run folders.

Reads the final dumps of the repose runs under the given roots (no engine run), computes
every estimator (:data:`ESTIMATORS`) and the collapse classification, and prints per set of
seeds and estimator:

* per design point (the stem-stem friction x2; the time step or the lift speed with
  ``--points dt|lift``): runs,
  collapsed runs, mean and sd over the collapsed runs;
* the single-run seed sd pooled over the points, and the figure of merit
  ``sd x sqrt(engine CPU-min per run)``; the CPU per run is the point's own engine CPU
  plus its packing's CPU shared by ``--amortise`` points (the points that start from one
  packing: 2 in a two-point study, one stage's design points in a campaign);
* the x2 signal ``(mean at the high x2 - mean at the low x2) / pooled sd``;
* the correlation between the two points over the seeds they share a packing with
  (common random numbers help a difference only as far as this is positive), and the paired
  difference (high - low) over those seeds with its 95 % t interval.
* within a packing (the packings as blocks, as the calibration's screening treats them): the
  seed sd of one run about its packing's mean, ``sd(paired difference) / sqrt(2)``, and the x2
  signal over it, ``mean paired difference / that sd``.
* ``r(fill)``: the correlation of the estimator with the packed column's height over the collapsed
  runs (which property of a packing sets its heap: a looser fill stands taller in the tube).

Every run's row (scenario, template hash, commit, seed, set, point, all estimators,
collapse, engine CPU per phase) is written to ``--csv`` (appended rows replace rows of the
same run id).  A run folder without its dumps (unpacked from a records-only ``barleydem store
pack``, so that a measurement goes on in another session) is read from its row in ``--csv``.
Engine CPU per phase = the run's engine CPU split in proportion to the
LIGGGHTS loop times of its phases (benchmarks/repose_profile.py).

    python benchmarks/repose_estimators.py /work/runs/rigid/pairs --set A=1001-1004 --set B=2001-2012 \\
        --csv docs/data/repose_runs.csv
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent))

from repose_profile import profile  # noqa: E402

from barleydem import scenario  # noqa: E402
from barleydem.engines.dumps import read_dump  # noqa: E402
from barleydem.responses import repose  # noqa: E402
from barleydem.virtual.repose import ReposeParams  # noqa: E402

ESTIMATORS = ("angle_profile_deg", "angle_profile_trim_deg", "angle_profile_mean_deg", "angle_image_ts_deg",
              "angle_image_median_deg", "angle_image_deg", "angle_deg", "angle_hr_deg",
              "angle_profile_deg@10-90", "angle_profile_deg@30-70", "angle_image_trim_deg", "angle_moment_deg")
# other fit windows of the median profile (lo, hi fractions of the apex height)
WINDOWS = {"angle_profile_deg@10-90": (0.1, 0.9), "angle_profile_deg@30-70": (0.3, 0.7)}
#: the row columns that can name a design point, and the parameter each one is
POINT_PARAMS = {"x2": "friction_ss", "dt": "dt_rayleigh_fraction", "lift": "lift_speed_m_s"}
_POINT_DEFAULTS = {c: getattr(ReposeParams(), n) for c, n in POINT_PARAMS.items()}
PHASES = ("fill", "settle", "resettle", "lift", "runout")


def _phase_cpu(run_dir: Path, cpu: float) -> dict[str, float]:
    """The run's engine CPU split over its phases; empty when its log is gone (a packing unpacked
    from a records-only store keeps its restart and result, not its log)."""
    log = run_dir / "log.engine"
    if not log.is_file():
        return {}
    prof = profile(log.read_text(errors="replace"))
    tot = prof["total"].get("loop_s", 0.0)
    return {ph: cpu * prof[ph]["loop_s"] / tot for ph in PHASES if ph in prof and tot > 0}


def analyse_run(run_dir: Path) -> dict:
    """One repose run folder -> a CSV row (estimators re-computed from its final dump)."""
    res = json.loads((run_dir / "result.json").read_text())
    spec = json.loads((run_dir / "spec.json").read_text())
    p = spec["params"]
    final = read_dump(run_dir / "final.liggghts")[-1].atoms
    packed = read_dump(run_dir / "packed.liggghts")[-1].atoms
    top = float((packed["z"] + packed["radius"]).max())
    est = repose.analyse(final, tube_radius=0.5e-3 * p["tube_diameter_mm"], packed_height=top)
    d = final[final["z"] > -1e-3]
    xyzr = [d[c].to_numpy(float) for c in ("x", "y", "z", "radius")]
    centre = (1e-3 * est["apex_x_mm"], 1e-3 * est["apex_y_mm"])
    f = np.array(est["angle_image_flanks"], float)
    est["angle_image_trim_deg"] = float(stats.trim_mean(f[np.isfinite(f)], 0.25))  # 25 % off each end
    est["angle_moment_deg"] = repose.moment_angle(*xyzr[:3])
    views = repose.side_views(*xyzr)
    for key, (lo, hi) in WINDOWS.items():
        est[key] = repose.profile_angles(*xyzr, centre, lo=lo, hi=hi, views=views)["angle_profile_deg"]
    row = {"run_id": res["run_id"], "scenario": res["scenario"], "template_hash": spec["template_hash"],
           "seed": res["seed"], "packing": p.get("packing", "per_run"),
           **{c: p.get(n, _POINT_DEFAULTS[c]) for c, n in POINT_PARAMS.items()},
           "collapsed": est["collapsed"], "height_ratio": round(est["height_ratio"], 4),
           "outside_tube_fraction": round(est["outside_tube_fraction"], 4),
           "heap_height_mm": round(est["heap_height_mm"], 2), "packed_height_mm": round(1e3 * top, 2),
           "ended_by": res["ended_by"], "point_cpu_s": res["engine_cpu_s"]}
    row.update({k: round(est[k], 3) for k in ESTIMATORS})
    pre = res.get("requires", {}).get("repose-packing")
    link = run_dir / "packed.restart"  # absent in runs of the older, single-input template
    pdir = link.resolve().parent if link.exists() else None
    pres = json.loads((pdir / "result.json").read_text()) if pdir and (pdir / "result.json").is_file() else {}
    row["packing_id"] = pre["run_id"] if pre else ""
    row["packing_cpu_s"] = pres.get("engine_cpu_s", math.nan)
    phases = _phase_cpu(run_dir, res["engine_cpu_s"])
    if pres:
        phases.update(_phase_cpu(pdir, pres["engine_cpu_s"]))
    row.update({f"cpu_{ph}_s": round(phases.get(ph, math.nan), 1) for ph in PHASES})
    return row


def read_csv_rows(path: Path) -> dict[str, dict]:
    """The rows of a CSV written by :func:`write_csv`, by run id, with the types :func:`analyse_run` gives."""
    if not path.is_file():
        return {}
    out = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            row: dict = dict(r)
            row["seed"] = int(r["seed"])
            row["collapsed"] = r["collapsed"] == "True"
            for c in POINT_PARAMS:
                row[c] = float(r[c]) if r.get(c) else _POINT_DEFAULTS[c]
            for c in (*ESTIMATORS, "height_ratio", "outside_tube_fraction", "heap_height_mm", "packed_height_mm",
                      "point_cpu_s", "packing_cpu_s", *(f"cpu_{ph}_s" for ph in PHASES)):
                row[c] = float(r[c]) if r.get(c) not in (None, "") else math.nan
            out[r["run_id"]] = row
    return out


def _sets(items: list[str]) -> dict[int, str]:
    out = {}
    for it in items:
        name, rng = it.split("=")
        lo, hi = (int(v) for v in rng.split("-"))
        out.update({s: name for s in range(lo, hi + 1)})
    return out


def table(rows: list[dict], amortise: list[int], by: str = "x2") -> None:
    """Print the per-estimator table of one set of rows (see the module doc); ``by`` is the
    row column that names the design point (a key of :data:`POINT_PARAMS`)."""
    pts = sorted({r[by] for r in rows})
    seeds = sorted({r["seed"] for r in rows})
    cpu_pt = np.mean([r["point_cpu_s"] for r in rows]) / 60
    packs = {r["packing_id"]: r["packing_cpu_s"] for r in rows if r["packing_id"]}
    cpu_pack = np.nanmean(list(packs.values())) / 60 if packs else 0.0
    n_pack_share = sum(1 for r in rows if r["packing_id"]) / max(1, len(packs))
    print(f"  {len(rows)} runs on {len(seeds)} seeds, points {by} = {pts}; collapsed "
          f"{sum(r['collapsed'] for r in rows)}; engine CPU per run {cpu_pt:.2f} min + packing {cpu_pack:.2f} min "
          f"(measured: {n_pack_share:.1f} runs per packing)")
    cost = {a: cpu_pt + cpu_pack / a for a in amortise}
    head = "  ".join(f"merit/{a}" for a in amortise)
    print(f"  {'estimator':24s} " + " ".join(f"{by + '=' + str(x):>16s}" for x in pts)
          + f" {'pooled sd':>9s}  {head}  {'signal':>6s}  {'r(pair)':>7s}  {'paired diff (95 % CI)':>24s}"
          + f"  {'sd within':>9s}  {'signal within':>13s}  {'r(fill)':>7s}")
    for key in ESTIMATORS:
        cells, ss, dof, means = [], 0.0, 0, []
        for x in pts:
            v = np.array([r[key] for r in rows if r[by] == x and r["collapsed"]], float)
            v = v[np.isfinite(v)]
            means.append(v.mean() if len(v) else math.nan)
            if len(v) > 1:
                ss += ((v - v.mean()) ** 2).sum()
                dof += len(v) - 1
            cells.append(f"{v.mean():6.2f}+-{v.std(ddof=1) if len(v) > 1 else math.nan:5.2f}({len(v)})")
        sd = math.sqrt(ss / dof) if dof else math.nan
        merits = "  ".join(f"{sd * math.sqrt(c):8.2f}" for c in cost.values())
        signal = (means[-1] - means[0]) / sd if len(pts) > 1 and sd > 0 else math.nan
        pairs = _pairs(rows, key, pts, by)
        r = float(np.corrcoef(pairs.T)[0, 1]) if len(pairs) > 2 else math.nan
        diff, sd_w, sig_w = "-", math.nan, math.nan
        if len(pairs) > 2:
            dd = pairs[:, 1] - pairs[:, 0]
            half = stats.t.ppf(0.975, len(dd) - 1) * dd.std(ddof=1) / math.sqrt(len(dd))
            diff = f"{dd.mean():+.2f} [{dd.mean() - half:+.2f}, {dd.mean() + half:+.2f}] ({len(dd)})"
            sd_w, sig_w = within_packing(dd)
        r_fill = fill_correlation(rows, key)
        print(f"  {key:24s} " + " ".join(f"{c:>16s}" for c in cells) + f" {sd:9.2f}  {merits}  {signal:6.2f}"
              f"  {r:7.2f}  {diff:>24s}  {sd_w:9.2f}  {sig_w:13.2f}  {r_fill:7.2f}")


def fill_correlation(rows: list[dict], key: str) -> float:
    """Pearson r of ``key`` with ``packed_height_mm`` over the collapsed runs with both finite;
    nan with fewer than 3 distinct packed heights (no line to correlate with)."""
    xy = np.array([(float(r.get("packed_height_mm", math.nan)), float(r[key])) for r in rows if r["collapsed"]],
                  float).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(np.unique(xy[:, 0])) < 3 or np.std(xy[:, 1]) == 0:
        return math.nan
    return float(np.corrcoef(xy.T)[0, 1])


def within_packing(dd: np.ndarray) -> tuple[float, float]:
    """(sd of one run about its packing's mean, signal over it) from the paired differences ``dd``
    (high - low) of the seeds whose two points share a packing: ``sd(dd) / sqrt(2)`` and
    ``mean(dd) / that``."""
    sd_w = float(np.std(dd, ddof=1) / math.sqrt(2)) if len(dd) > 1 else math.nan
    return sd_w, (float(np.mean(dd)) / sd_w if sd_w > 0 else math.nan)


def _pairs(rows: list[dict], key: str, pts: list, by: str) -> np.ndarray:
    """(low point, high point) values of the seeds whose two points both collapsed on one packing."""
    if len(pts) < 2:
        return np.empty((0, 2))
    per_seed = {}
    for r in rows:
        if r["collapsed"] and r["packing"] == "shared" and math.isfinite(r[key]):
            per_seed.setdefault(r["seed"], {})[r[by]] = r[key]
    return np.array([(d[pts[0]], d[pts[-1]]) for d in per_seed.values() if pts[0] in d and pts[-1] in d],
                    float).reshape(-1, 2)


def write_csv(path: Path, rows: list[dict]) -> None:
    """Merge ``rows`` into the CSV at ``path`` (rows with the same run id are replaced)."""
    old = []
    if path.is_file():
        with open(path) as fh:
            old = [r for r in csv.DictReader(fh) if r["run_id"] not in {x["run_id"] for x in rows}]
    allrows = old + rows
    keys = list(rows[0].keys()) if rows else list(old[0].keys())
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in sorted(allrows, key=lambda r: (str(r["scenario"]), str(r["set"]), int(r["seed"]),
                                                     *(float(r.get(c) or _POINT_DEFAULTS[c]) for c in POINT_PARAMS))):
            w.writerow(r)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("roots", nargs="+", type=Path, help="run roots (folders holding repose-* run folders)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=FIRST-LAST", help="seed sets")
    ap.add_argument("--amortise", type=int, action="append", default=[], help="points per packing (merit)")
    ap.add_argument("--points", choices=tuple(POINT_PARAMS), default="x2",
                    help="what names a design point: the stem-stem friction, the time step or the lift speed")
    ap.add_argument("--where", action="append", default=[], metavar="COLUMN=VALUE",
                    help="keep only the runs with this value (dt, lift or x2; repeatable), e.g. dt=0.25")
    ap.add_argument("--csv", type=Path)
    a = ap.parse_args()
    where = {}
    for item in a.where:
        col, _, val = item.partition("=")
        if col not in POINT_PARAMS or not val:
            ap.error(f"--where {item}: give dt=VALUE, lift=VALUE or x2=VALUE")
        where[col] = float(val)
    sets = _sets(a.set)
    amortise = a.amortise or [1, 2, 12]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    rows = []
    known = read_csv_rows(a.csv) if a.csv else {}
    for root in a.roots:
        for d in sorted(root.glob("repose-*/result.json")):
            run_dir = d.parent
            if run_dir.name.startswith("repose-packing-"):
                continue
            if not (run_dir / "final.liggghts").is_file():
                rid = json.loads(d.read_text())["run_id"]
                if rid not in known:
                    sys.exit(f"{run_dir}: no final dump (a records-only store?) and no row of run {rid} in "
                             f"{a.csv or 'a --csv file (none given)'}: cannot analyse it")
                row = dict(known[rid])               # its analysis's commit and scenario hash stay
                row["set"] = sets.get(row["seed"], "-")
                rows.append(row)
                continue
            row = analyse_run(run_dir)
            row["set"] = sets.get(row["seed"], "-")
            try:
                sc_path = scenario.resolve(row["scenario"])
                row["scenario_hash"] = hashlib.sha256(sc_path.read_bytes()).hexdigest()[:12]
            except scenario.ScenarioError:  # a test's own scenario file
                row["scenario_hash"] = ""
            row["commit"] = commit
            rows.append(row)
    shown = [r for r in rows if all(math.isclose(float(r[c]), v) for c, v in where.items())]
    for name in sorted({r["set"] for r in shown}):
        for scen in sorted({r["scenario"] for r in shown}):
            sub = [r for r in shown if r["set"] == name and r["scenario"] == scen]
            if sub:
                print(f"\n{scen}, set {name}:")
                table(sub, amortise, a.points)
    if a.csv and rows:
        write_csv(a.csv, rows)
        print(f"\n{len(rows)} rows merged into {a.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
