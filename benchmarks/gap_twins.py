"""Twin study of the gap diagnosis: withhold an effect, diagnose, score.

For every twin (one per candidate at a chosen magnitude, plus a null twin) this writes twin
data with ``barleydem synth flexible|rigid`` (true parameters off the scenario's, so the
calibration has to move), runs ``barleydem diagnose flexible|rigid`` on it, and scores the
diagnosis: the named cause, the flagged observables, the recovered magnitude, the held-out
shrinkage, runs and wall time.  All runs share one run store, so the surrogate (anchor,
Jacobian, fingerprints) is run once for all twins, and a stopped study resumes from it.

Usage::

    python benchmarks/gap_twins.py --scenario diagnose-flexible --out campaigns/twins \
        --condition span_mm=30 --condition span_mm=22 --condition span_mm=34 --jobs 2
    python benchmarks/gap_twins.py --test rigid --scenario quick-rigid --out campaigns/twins-rigid --jobs 2

Rigid (``--test rigid``): cohesion 6e4 J/m3, curvature 18 1/m (an arc of 56 mm radius) and null,
magnitudes away from the probes (1e5 J/m3, 25 1/m), the truth at friction_ss x1.2
of the scenario's, the heaps at the scenario's lift speed and the other of 0.05 / 0.1 m/s (synth
rigid's default conditions, the first the calibration condition), no measurement noise (each
replicate is its own pour: the heap's own scatter), the model's means over ``--seeds`` seeds.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from click.testing import CliRunner

from barleydem.cli import main

DEFAULT_TWINS = {"null": None, "tool_friction": 0.25, "initial_bow": -2.5, "solid_core": 1}
#: magnitudes away from the probes (cohesion 1e5 J/m3, curvature 25 1/m = a 40 mm arc)
DEFAULT_TWINS_RIGID = {"null": None, "cohesion": 6e4, "curvature": 18.0}


def run_cli(args: list[str]) -> str:
    r = CliRunner().invoke(main, args, catch_exceptions=False)
    if r.exit_code != 0:
        sys.exit(f"barleydem {' '.join(args)} failed ({r.exit_code}):\n{r.output}")
    return r.output


def main_(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--test", choices=("flexible", "rigid"), default="flexible")
    ap.add_argument("--scenario", default=None, help="default: diagnose-flexible, or quick-rigid with --test rigid")
    ap.add_argument("--out", type=Path, default=Path("campaigns/twins"))
    ap.add_argument("--store", type=Path, default=Path("campaigns/store"))
    ap.add_argument("--condition", action="append", default=None)
    ap.add_argument("--set", dest="sets", action="append", default=None,
                    help="the twins' true parameters (default: x7 x1.2, x9 x0.9 of the scenario's)")
    ap.add_argument("--twins", default=None, help="which twins (names of DEFAULT_TWINS or DEFAULT_TWINS_RIGID; default all)")
    ap.add_argument("--magnitude", action="append", default=[], metavar="EFFECT=VALUE",
                    help="a twin's withheld magnitude instead of DEFAULT_TWINS' (repeatable); the output "
                         "names carry it")
    ap.add_argument("--noise-cv", type=float, default=None,
                    help="measurement noise of the twin data (default 0.03 flexible, 0 rigid)")
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=None,
                    help="rigid: seeds per model point of the diagnosis (default: the scenario's calibration.replicates)")
    ap.add_argument("--candidates", default="", help="the diagnosis's candidates (default: all of the test's)")
    ap.add_argument("--specimen-cv", type=float, default=0.0,
                    help="synth's specimen-to-specimen variation (0: every replicate the same stem); names get -spCV")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--bootstrap", type=int, default=300)
    ap.add_argument("--calibrate-at", dest="cal_at", action="append", default=None,
                    help="calibration condition(s) of the diagnosis (default: the scenario's own)")
    ap.add_argument("--tag", default="", help="suffix of the output names (e.g. a calibration variant)")
    a = ap.parse_args(argv)
    from barleydem import scenario

    rigid = a.test == "rigid"
    if rigid and a.specimen_cv > 0:
        sys.exit("--specimen-cv is for the flexible test (a rigid replicate is already its own pour)")
    if not rigid and a.seeds is not None:
        sys.exit("--seeds is for --test rigid (the bend model is deterministic)")
    default_twins = DEFAULT_TWINS_RIGID if rigid else DEFAULT_TWINS
    a.scenario = a.scenario or ("quick-rigid" if rigid else "diagnose-flexible")
    a.noise_cv = (0.0 if rigid else 0.03) if a.noise_cv is None else a.noise_cv
    sc = scenario.load(a.scenario)
    if a.sets:
        sets = a.sets
    elif rigid:
        sets = [f"friction_ss={1.2 * sc.params.friction_ss!r}"]
    else:
        sets = [f"normal_stiffness_N_m3={1.2 * sc.params.normal_stiffness_N_m3!r}",
                f"normal_strength_Pa={0.9 * sc.params.normal_strength_Pa!r}"]
    conds = a.condition or []
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    mags = dict(default_twins)
    chosen = {}
    for item in a.magnitude:
        key, _, val = item.partition("=")
        if key not in default_twins or default_twins[key] is None or not val:
            sys.exit(f"--magnitude {item}: give EFFECT=VALUE with EFFECT one of "
                     f"{', '.join(k for k, v in default_twins.items() if v is not None)}")
        chosen[key] = mags[key] = float(val)
    twins = (a.twins or ",".join(default_twins)).split(",")
    unknown = [t for t in twins if t not in default_twins]
    if unknown:
        sys.exit(f"--twins {','.join(unknown)}: the {a.test} twins are {', '.join(default_twins)}")
    sp = f"-sp{a.specimen_cv:g}" if a.specimen_cv > 0 else ""
    for name in twins:
        mag = mags[name]
        tag = f"{name}-cv{a.noise_cv:g}-s{a.seed}{a.tag}" + (f"-m{mag:g}" if name in chosen else "") + sp
        csv = a.out / f"{tag}.csv"
        args = ["synth", a.test, "--scenario", a.scenario, "--store", str(a.store), "--jobs", str(a.jobs),
                "--noise-cv", str(a.noise_cv), "--replicates", str(a.replicates), "--seed", str(a.seed),
                "--out", str(csv)]
        if not rigid:
            args += ["--specimen-cv", str(a.specimen_cv)]
        for s in sets:
            args += ["--set", s]
        for c in conds:
            args += ["--condition", c]
        if mag is not None:
            args += ["--effect", f"{name}={mag}"]
        t0 = time.monotonic()
        run_cli(args)
        t_synth = time.monotonic() - t0
        droot = a.out / tag
        t0 = time.monotonic()
        dargs = ["diagnose", a.test, "--scenario", a.scenario, "--physical", str(csv), "--store", str(a.store),
                 "--campaign", str(droot), "--jobs", str(a.jobs), "--bootstrap", str(a.bootstrap)]
        if a.seeds is not None:
            dargs += ["--seeds", str(a.seeds)]
        if a.candidates:
            dargs += ["--candidates", a.candidates]
        for c in a.cal_at or []:
            dargs += ["--calibrate-at", c]
        run_cli(dargs)
        t_diag = time.monotonic() - t0
        g = json.loads((droot / "gap.json").read_text())
        truth = None if mag is None else name
        cand = {c["effect"]: c for c in g["candidates"]}
        base = cand.get(name) if mag is not None else None
        m0 = base["baseline_value"] if base else None
        rec = {"twin": name, "magnitude": mag, "cause": g["cause"], "correct": g["cause"] == truth,
               "not_identifiable": g["not_identifiable"], "fitted_value": g["fitted_value"],
               "shrinkage": g["shrinkage"], "shrinkage_interval": g["shrinkage_interval"],
               "held_out_gap": g.get("held_out_gap"),
               "where": g["where"], "verdict": g["verdict"], "runs": g["runs"], "wall_s": g["wall_s"],
               "wall_synth_s": round(t_synth, 1), "wall_diagnose_s": round(t_diag, 1),
               "standing_runs": g.get("standing_runs"), "seeds": g.get("seeds"),
               "candidates": {k: {x: c.get(x) for x in ("r", "delta_bic", "lr_p", "fitted_value", "gap_before",
                                                        "gap_after", "gap_before_p", "shrinkage", "identifiable",
                                                        "moves")}
                              for k, c in cand.items()}}
        if mag is not None and g["fitted_value"] is not None and g["cause"] == name and m0 is not None:
            # relative to the true magnitude and to the true departure from the model's assumed value
            rec["magnitude_rel_error"] = (g["fitted_value"] - mag) / mag if mag else None
            rec["departure_rel_error"] = (g["fitted_value"] - mag) / (mag - m0) if mag != m0 else None
        rows.append(rec)
        print(json.dumps({k: rec[k] for k in ("twin", "cause", "fitted_value", "shrinkage", "wall_s")}), flush=True)
        (a.out / f"twins-cv{a.noise_cv:g}-s{a.seed}{a.tag}{sp}.json").write_text(json.dumps(rows, indent=2, default=str))


def summary(rows) -> str:
    """Markdown: confusion table, magnitude recovery, shrinkage, runs and wall time per twin."""
    names = [r["twin"] for r in rows]
    causes = sorted({str(r["cause"]) for r in rows} | {"None"} | {n for n in names if n != "null"})
    L = ["| withheld \\ named | " + " | ".join(causes) + " |", "|---" * (len(causes) + 1) + "|"]
    for r in rows:
        L.append(f"| {r['twin']} | " + " | ".join("1" if str(r["cause"]) == c else "" for c in causes) + " |")
    L += ["", "| twin | true | fitted | error vs true | error vs departure | gap before -> after (p before) | shrinkage [90 %] | flagged (moved by the effect) | "
          "runs (fresh) | engine CPU s (fresh) | wall s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        iv = r.get("shrinkage_interval")
        sh = "-" if r["shrinkage"] is None else f"{r['shrinkage']:.2f}" + (f" [{iv[0]:.2f}, {iv[1]:.2f}]" if iv else "")
        fv = "-" if r["fitted_value"] is None else f"{r['fitted_value']:.3g}"
        e1 = "-" if r.get("magnitude_rel_error") is None else f"{100 * r['magnitude_rel_error']:+.0f} %"
        e2 = "-" if r.get("departure_rel_error") is None else f"{100 * r['departure_rel_error']:+.0f} %"
        moves = set((r["candidates"].get(r["twin"]) or {}).get("moves") or [])
        named = r["candidates"].get(str(r["cause"])) or {}
        gb, ga, pb = named.get("gap_before"), named.get("gap_after"), named.get("gap_before_p")
        gaps = "-" if gb is None else f"{gb:.2f} -> {ga:.2f}" + ("" if pb is None else f" ({pb:.2g})")
        fl = f"{len(r['where'])}" + (f" ({sum(w in moves for w in r['where'])} moved by it)" if moves else "")
        L.append(f"| {r['twin']} | {r['magnitude']} | {fv} | {e1} | {e2} | {gaps} | {sh} | {fl} | "
                 f"{r['runs']['total']} ({r['runs']['fresh']}) | {r['runs']['engine_cpu_s_fresh']:.0f} | "
                 f"{r['wall_s']:.0f} |")
    return "\n".join(L)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--summary":
        print(summary(json.loads(Path(sys.argv[2]).read_text())))
    else:
        main_()
