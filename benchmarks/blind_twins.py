"""Blind twin suite of the flexible gap diagnosis: truths drawn at random, verdicts scored afterwards.

For every twin the script draws a truth (:func:`barleydem.diagnosis.twins.draw_truth`: the
calibrated factors over the inner box, null / one effect of either sign away from the probes /
two at once / an effect outside the registry / an effect withheld from the candidate list),
writes ``<out>/<set>/<twin>/truth.json`` and the twin data ``data.csv`` (specimen-to-specimen
variation and noise correlated within a curve), then diagnoses ``data.csv`` alone and writes
``verdict.json``.  Only after every verdict of the set is written are the truths read back and
scored: the confusion table (truth class x verdict, with "no gap", "none" and "A or B"), the
false-cause rate on the null twins, how often the effect outside the list is named as a single
cause whose interval excludes "none", the magnitude error and the interval coverage.

A twin whose ``verdict.json`` exists is not diagnosed again, so a stopped suite resumes.

Engines: ``--engine standin`` (default) runs the analytic stand-in
(:mod:`barleydem.diagnosis.standin`: seconds per twin).  ``--engine real`` runs LAMMPS through the
run store (``barleydem synth flexible`` for the twin data, one specimen per replicate; the real
engine cannot realise the stand-in's unlisted shear loss, so ``unlisted`` twins are left out and
``withheld`` twins are the effect outside the list); each twin costs one diagnosis (~60-150
runs, most shared through the store), so start with ``--null 4 --single 4 --double 2
--withheld 2`` and resume.

Usage::

    nice -n 10 python benchmarks/blind_twins.py --seed-set 1 --out campaigns/blind
    nice -n 10 python benchmarks/blind_twins.py --seed-set 2 --out campaigns/blind   # fresh twins
    nice -n 10 python benchmarks/blind_twins.py --engine real --seed-set 3 --null 4 --single 4 \\
        --double 2 --unlisted 0 --withheld 2 --out campaigns/blind-real --jobs 2
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from barleydem import scenario  # noqa: E402
from barleydem.campaign.campaign import param_limits  # noqa: E402
from barleydem.diagnosis import twins  # noqa: E402

CONDS = ({"span_mm": 30.0}, {"span_mm": 22.0}, {"span_mm": 34.0})


def write_csv(path: Path, rows) -> None:
    lines = ["test,span_mm,observable,replicate,value,unit"]
    lines += [f"bend,{c['span_mm']!r},{name},{k},{v!r}," for c, name, k, v in rows]
    path.write_text("\n".join(lines) + "\n")


def make_twin(d: Path, truth, sc, args, rng, seed: int) -> None:
    """Write the twin's data (``data.csv``) and truth (``truth.json``)."""
    d.mkdir(parents=True, exist_ok=True)
    if args.engine == "standin":
        from barleydem.diagnosis.standin import model

        rows = twins.curves(truth, sc, model, CONDS, args.replicates, args.noise_cv, args.rho, args.specimen_cv, rng)
        write_csv(d / "data.csv", rows)
    else:
        truth = {**truth, "synth": real_synth(d, truth, args, seed)}
    (d / "truth.json").write_text(json.dumps(truth, indent=1, sort_keys=True))
    # what the user of the diagnosis knows: the candidate list (a withheld effect is not in it)
    (d / "setup.json").write_text(json.dumps({"candidates": truth["candidates"]}))


class Unrealisable(RuntimeError):
    """The twin's data cannot be simulated: a run at its truth failed (deterministic, so for good)."""


#: fresh draws of the same class, at most, for one unrealisable truth
REDRAWS = 3


def realise(d: Path, truth, sc, args, rng_noise, seed: int) -> bool:
    """Make the twin in ``d`` unless it is there; False (and ``unrealisable.json``) when its data
    cannot be simulated.  A folder marked unrealisable is not tried again on a resume."""
    if (d / "data.csv").is_file():
        return True
    if (d / "unrealisable.json").is_file():
        return False
    try:
        make_twin(d, truth, sc, args, rng_noise, seed)
        return True
    except Unrealisable as exc:
        d.mkdir(parents=True, exist_ok=True)
        for f in ("truth.json", "setup.json", "data.csv"):
            (d / f).unlink(missing_ok=True)
        (d / "unrealisable.json").write_text(json.dumps({"kind": d.name.split("-", 1)[1], "why": str(exc)}, indent=1))
        print(f"{d.name}: not realisable on the model (a run at its truth failed); a fresh truth of the same "
              f"class is drawn after the plan's", file=sys.stderr)
        return False


def real_synth(d: Path, truth, args, seed: int) -> list[str]:
    """The twin data from LAMMPS, by ``barleydem synth flexible`` (one specimen per replicate); synth's comment lines."""
    from click.testing import CliRunner

    from barleydem.cli import main

    argv = ["synth", "flexible", "--scenario", args.scenario, "--store", str(args.store), "--jobs", str(args.jobs),
            "--replicates", str(args.replicates), "--noise-cv", str(args.noise_cv), "--curve-rho", str(args.rho),
            "--specimen-cv", str(args.specimen_cv), "--seed", str(seed), "--out",
            str(d / "data.csv")]
    for p, v in truth["factors"].items():
        argv += ["--set", f"{p}={v!r}"]
    for p, v in truth["set"].items():
        argv += ["--effect", f"{twins.EFFECT_NAMES[p]}={v!r}"]
    for c in CONDS:
        argv += ["--condition", ",".join(f"{k}={v:g}" for k, v in c.items())]
    r = CliRunner().invoke(main, argv)
    if r.exit_code == 1 and "run(s) failed:" in r.output:
        # the model cannot run at this truth (e.g. spheres through a tool): no data to diagnose; the
        # message from the error line on (synth's first line states the truth, which stays unread)
        raise Unrealisable(r.output[r.output.index("error:"):][:2000])
    if r.exit_code != 0:
        why = "".join(traceback.format_exception(r.exception)) if r.exception and not isinstance(r.exception, SystemExit) else ""
        raise SystemExit(f"synth failed for {d}: {r.output[-2000:]}{why[-3000:]}")
    # synth writes its truth into the CSV's comment lines: they move to the truth file
    lines = (d / "data.csv").read_text().splitlines()
    (d / "data.csv").write_text("\n".join(ln for ln in lines if not ln.startswith("#")) + "\n")
    return [ln for ln in lines if ln.startswith("#")]


def diagnose(d: Path, sc, args, candidates) -> dict:
    """Diagnose ``data.csv`` (the truth is not read here) and write ``verdict.json``."""
    from barleydem.diagnosis.flexible import Diagnosis
    from barleydem.diagnosis.physical import read

    data = read(d / "data.csv")
    if args.engine == "standin":
        from barleydem.diagnosis.standin import StandinPool

        pool = StandinPool(d / "store", 1)
    else:
        from barleydem.cli.synth import make_pool

        pool = make_pool(args.store, args.jobs)
    at = [dict(c) for c in CONDS[:args.cal_spans]]
    t0 = time.process_time()
    g = Diagnosis(sc, data, pool, candidates=candidates, calibrate_at=at, n_boot=args.n_boot).run()
    keep = {k: g[k] for k in ("verdict", "verdict_kind", "verdict_effects", "verdict_where", "cause", "fitted_value",
                              "fitted_interval", "shrinkage", "shrinkage_interval", "gap_tests",
                              "separating_condition")}
    keep["cpu_s"] = time.process_time() - t0
    keep["runs"] = g["runs"]["total"]
    (d / "verdict.json").write_text(json.dumps(keep, indent=1, sort_keys=True, default=float))
    return keep


def table(scores) -> str:
    rows, cols, counts = twins.confusion(scores)
    lines = ["| truth \\ verdict | " + " | ".join(cols) + " | n |", "|---" * (len(cols) + 2) + "|"]
    for r in rows:
        n = sum(counts.get((r, c), 0) for c in cols)
        lines.append(f"| {r} | " + " | ".join(str(counts.get((r, c), 0)) for c in cols) + f" | {n} |")
    return "\n".join(lines)


def summary(scores) -> list[str]:
    out = []
    null = [s for s in scores if s["truth"] == "null"]
    if null:
        fc = sum(s["false_cause"] for s in null)
        alarm = sum(s["verdict"] != "no gap" for s in null)
        out.append(f"null twins: false cause {fc}/{len(null)} = {100 * fc / len(null):.1f} %; any verdict but 'no gap' "
                   f"{alarm}/{len(null)} = {100 * alarm / len(null):.1f} %")
    for kind in ("unlisted", "withheld"):
        u = [s for s in scores if s["truth"] == kind]
        if u:
            named = sum(s["verdict"] not in ("no gap", "none", "A or B") for s in u)
            amb = sum(s["verdict"] == "A or B" for s in u)
            out.append(f"{kind} twins: named as a single cause (interval excluding 'none') {named}/{len(u)} = "
                       f"{100 * named / len(u):.1f} %; 'A or B' {amb}/{len(u)}")
    single = [s for s in scores if s["truth"] in ("tool_friction", "initial_bow")]
    if single:
        right = sum(s["verdict"] == s["truth"] for s in single)
        wrong = sum(s["false_cause"] for s in single)
        amb = [s for s in single if s["verdict"] == "A or B"]
        out.append(f"single-effect twins: right {right}/{len(single)}, wrong single cause {wrong}, 'A or B' {len(amb)} "
                   f"({sum(bool(s['contains_truth']) for s in amb)} holding the truth), 'none' "
                   f"{sum(s['verdict'] == 'none' for s in single)}, 'no gap' {sum(s['verdict'] == 'no gap' for s in single)}")
        err = [abs(s["mag_rel_err"]) for s in single if s["mag_rel_err"] is not None]
        cov = [s["covered"] for s in single if s["covered"] is not None]
        if err:
            out.append(f"magnitude error where named: median {100 * float(np.median(err)):.1f} %, 90th percentile "
                       f"{100 * float(np.quantile(err, 0.9)):.1f} %, max {100 * max(err):.1f} %; the 90 % interval "
                       f"holds the truth in {sum(cov)}/{len(cov)}")
    dbl = [s for s in scores if s["truth"] == "double"]
    if dbl:
        out.append(f"two effects at once: false cause {sum(s['false_cause'] for s in dbl)}/{len(dbl)}; one of the two "
                   f"named alone {sum(s['verdict'] in ('tool_friction', 'initial_bow') for s in dbl)}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--engine", choices=("standin", "real"), default="standin")
    ap.add_argument("--scenario", default="diagnose-flexible")
    ap.add_argument("--seed-set", type=int, default=1, help="Seed of the truths and the noise (one set per seed).")
    ap.add_argument("--null", type=int, default=200)
    ap.add_argument("--single", type=int, default=60)
    ap.add_argument("--double", type=int, default=20)
    ap.add_argument("--unlisted", type=int, default=50)
    ap.add_argument("--withheld", type=int, default=20)
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--noise-cv", type=float, default=0.03)
    ap.add_argument("--rho", type=float, default=0.5, help="Correlation of the measurement noise within a curve.")
    ap.add_argument("--specimen-cv", type=float, default=0.03)
    ap.add_argument("--cal-spans", type=int, default=1, choices=(1, 2),
                    help="Calibration conditions: the first one (span 30) or the first two (30, 22).")
    ap.add_argument("--n-boot", type=int, default=100)
    ap.add_argument("--store", type=Path, default=Path("campaigns/store"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("campaigns/blind"))
    ap.add_argument("--score-finished", action="store_true",
                    help="diagnose nothing: score the twins whose verdict is written (a partial table, said so); "
                         "the truths of the others stay unread")
    args = ap.parse_args(argv)
    sc = scenario.load(args.scenario)
    box = {f.param: (f.low, f.high) for f in sc.factors if f.param in ("normal_stiffness_N_m3", "normal_strength_Pa")}
    for p in box:
        lo, hi = param_limits(sc, p)
        box[p] = (max(box[p][0], lo), min(box[p][1], hi))
    rng = np.random.default_rng([20261222, args.seed_set])
    plan = [k for k, n in (("null", args.null), ("single", args.single), ("double", args.double),
                           ("unlisted", 0 if args.engine == "real" else args.unlisted), ("withheld", args.withheld))
            for _ in range(n)]
    root = args.out / f"set{args.seed_set}-cal{args.cal_spans}"
    dirs = []
    # every truth of the set is drawn first, from one generator, so the set does not depend on what resumed
    truths = [(kind, twins.draw_truth(rng, kind, box)) for kind in plan]
    redraw: list[str] = []
    unrealisable = 0
    i = 0
    while i < len(truths):
        kind, truth = truths[i]
        d = root / f"{i:04d}-{kind}"
        if args.score_finished and not (d / "verdict.json").is_file() and not (d / "unrealisable.json").is_file():
            i += 1                               # not made or not diagnosed yet: nothing runs, nothing is scored
            continue
        if realise(d, truth, sc, args, np.random.default_rng([20261222, args.seed_set, i]), 1000 * args.seed_set + i):
            dirs.append(d)
        else:
            # a fresh truth of the class, drawn after every truth of the plan (which it leaves as they were)
            unrealisable += 1
            if redraw.count(kind) < REDRAWS * plan.count(kind):
                redraw.append(kind)
                truths.append((kind, twins.draw_truth(rng, kind, box)))
        i += 1
    t0 = time.process_time()
    for n, d in enumerate(dirs, 1):
        if (d / "verdict.json").is_file():
            continue
        diagnose(d, sc, args, json.loads((d / "setup.json").read_text())["candidates"])
        if n % 25 == 0:
            print(f"[{n}/{len(dirs)}] {time.process_time() - t0:.0f} CPU-s", file=sys.stderr)
    # scoring: the truths are read only now
    scores = [twins.score(json.loads((d / "truth.json").read_text()), json.loads((d / "verdict.json").read_text()))
              for d in dirs]
    cpu = sum(json.loads((d / "verdict.json").read_text())["cpu_s"] for d in dirs)
    print(f"# blind twins: engine {args.engine}, seed set {args.seed_set}, {len(dirs)} twins, calibration spans "
          f"{args.cal_spans}, {args.replicates} replicates, noise cv {args.noise_cv:g} (rho {args.rho:g}), specimen cv "
          f"{args.specimen_cv:g}; diagnosis CPU {cpu:.0f} s; {unrealisable} drawn truth(s) not realisable on the model "
          f"(a run at the truth failed), each replaced by a fresh draw of its class")
    if args.score_finished:
        print(f"# partial: {len(dirs)} of {len(plan)} twins have a verdict; the others are not scored (truths unread)")
    print(table(scores))
    for line in summary(scores):
        print("- " + line)
    (root / ("scores-partial.json" if args.score_finished else "scores.json")).write_text(json.dumps(scores, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
