"""Does the whole calibration tell the truth under noise?  (a measurement, not a test)

Runs ``barleydem.calibration.study.run_calibration`` on the fake engine (``fake-plane``:
y = 10 + 10 a + 6 b - 3 c - 4 a^2 + noise, true target 20) over ``--sets`` independent noise
realisations (the fake engine's ``noise_set`` parameter) for each cell of ``--cells``: a cell is
``NAME:noise_sd[:rough_sd[:packing_sd]]`` (seed noise; a deterministic roughness fixed per
parameter set; a shared packing's offset fixed per seed, which makes the campaign share seeds
across design points).  The physical target is drawn per campaign like a real one, the mean of
5 repeats at cv 2 % around the true 20, so every interval that carries the target's error can
be checked.  Printed per cell:

* ``calibrated``: fraction of campaigns that offered a verified answer (any of
  ``calibrated_equivalent`` / ``calibrated_consistent`` / ``not_equivalent``); ``false stop``:
  stops whose claim the known true surface contradicts (as before); ``equiv`` / ``cons`` /
  ``not eq``: the answer statuses;
* ``resp cov``: the answer's response interval holds the true response at the chosen point;
* ``cons cov``: the verification's ``1 - alpha`` interval of the difference holds the true one
  (true response at the chosen point minus 20); ``tost cov``: its ``1 - 2 alpha`` interval does
  (nominal 0.90 at the per-test level);
* ``region``: the inverse-prediction region's per-factor ranges (what the answer states) hold the
  true solution point nearest the chosen one (in the final box); ``region set``: that point lies in
  the region itself (the final box's full model refitted from ``designs/``: a sharper check than
  the ranges, pointwise 95 %);
* ``boot ratio``: the RMS of the true response at the answer minus the campaign's (drawn) target
  over the cell, divided by the RMS the bootstrap reported (1 = the bootstrap is right; > 1 too small);
* ``perfect eq``: among campaigns whose plan says the verification values suffice for
  equivalence, the fraction in which a perfect answer (true response 20, the campaign's own
  noise, values, target and level) is called equivalent (planned power 0.8); ``n plan``: how many
  campaigns that is;
* ``runs``: median engine runs per campaign.

Campaign folders live under ``--out`` (one per cell and set), so an interrupted study resumes;
``--jobs`` campaigns run side by side; the fake engine runs inside the process (no interpreter
start-up per run).

    nice -n 15 python benchmarks/calibration_coverage.py --out /dev/shm/coverage --sets 200 --first-set 101 \
        --jobs 2 --n-boot 10 --prune

``--prune`` drops each campaign's run folders once summarised (a campaign's record and designs stay);
``--no-run`` tabulates what has finished; the table is followed by every coverage's successes / n
and its exact binomial 95 % interval.
"""
from __future__ import annotations

import argparse
import functools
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


#: the default cells: three seed-noise levels, a deterministic response with 2 % roughness, shared packings
CELLS = "sd0.3:0.3,sd1:1.0,sd2:2.0,rough2pc:0:0.4,packing:0.5:0:0.5"
#: the true response the target is drawn around, and the drawn target's cv and repeats
TRUE_TARGET, TARGET_CV, TARGET_REPEATS = 20.0, 2.0, 5


def parse_cells(text: str) -> list[tuple[str, float, float, float]]:
    """``NAME:noise_sd[:rough_sd[:packing_sd]],...`` -> [(name, noise, rough, packing)]."""
    out = []
    for part in text.split(","):
        name, *vals = part.split(":")
        v = [float(x) for x in vals] + [0.0] * (3 - len(vals))
        out.append((name, v[0], v[1], v[2]))
    return out


def drawn_target(noise_set: int) -> float:
    """The physical target of one campaign: the mean of 5 repeats at cv 2 % around the true 20."""
    sd = TRUE_TARGET * TARGET_CV / 100.0
    return float(TRUE_TARGET + np.random.default_rng(10_000 + noise_set).normal(0.0, sd / math.sqrt(TARGET_REPEATS)))


def _scenario(path: str, cell: tuple, noise_set: int, overrides: dict, max_replicates: int = 0):
    import dataclasses

    from barleydem import scenario

    _, sd, rough, packing = cell
    sc = scenario.load(path).with_params({**overrides, "noise_sd": sd, "rough_sd": rough, "packing_sd": packing,
                                         "noise_set": float(noise_set)})
    tgt = dataclasses.replace(sc.target, value=drawn_target(noise_set), cv_percent=TARGET_CV, repeats=TARGET_REPEATS)
    cal = sc.calibration
    if max_replicates:
        cal = dataclasses.replace(cal, max_replicates=max_replicates)
    return dataclasses.replace(sc, target=tgt, calibration=cal)


def reachable_in_limits(sc) -> bool:
    """Whether the true fake surface meets the target somewhere inside the allowed parameter ranges."""
    import dataclasses

    import fake_engine
    from barleydem.campaign.campaign import param_limits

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


ANSWER = ("calibrated_equivalent", "calibrated_consistent", "not_equivalent")


def classify(sc, rec: dict) -> str:
    """``calibrated``, ``true_stop``, ``false_stop`` or ``failed`` for one campaign record."""
    import dataclasses

    import fake_engine

    status = rec["status"]
    if status in ANSWER:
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


def nearest_true_solution(sc, rec: dict) -> dict | None:
    """The point of the final box where the true response is 20, nearest the chosen point (coded distance)."""
    import dataclasses

    import fake_engine

    box = rec["stages"]["bbd"][-1]["box"] if rec["stages"].get("bbd") else None
    if not box:
        return None
    ids = list(box)
    lo, hi = np.array([box[f][0] for f in ids]), np.array([box[f][1] for f in ids])
    half = (hi - lo) / 2.0
    base = {**dataclasses.asdict(sc.params), **{sc.factor(f).param: v for f, v in rec["fixed"].items()}}
    x0 = np.array([rec["chosen"][f] for f in ids])

    def true(x):
        return fake_engine.true_response({**base, **{sc.factor(f).param: v for f, v in zip(ids, x)}}) - TRUE_TARGET

    r = optimize.minimize(lambda x: float(np.sum(((x - x0) / half) ** 2)), x0, method="SLSQP",
                          bounds=list(zip(lo, hi)), constraints=[{"type": "eq", "fun": true}])
    return dict(zip(ids, r.x)) if r.success and abs(true(r.x)) < 1e-6 else None


def in_region_set(folder: Path, sc, rec: dict, near: dict) -> bool | None:
    """Whether the true solution point ``near`` lies in the inverse-prediction region itself (not only in
    its per-factor ranges): the final box's full quadratic refitted from ``designs/`` with the
    production functions, ``|y_hat(x) - T| <= t * sqrt(se_fit(x)^2 + s_T^2 / n_T)`` at ``x = near``."""
    import csv

    from barleydem import inference
    from barleydem.doe import surface
    from barleydem.calibration.decide import target_sd

    bb = rec["stages"]["bbd"][-1]
    ids = list(bb["box"])
    path = folder / "designs" / f"{bb['stage']}.csv"
    if not path.is_file():
        return None
    rows = [r for r in csv.DictReader(path.open()) if r["status"] == "ok"]
    z = np.array([[float(r[f + "_coded"]) for f in ids] for r in rows])
    y = np.array([float(r["y"]) for r in rows])
    lo, hi = np.array([bb["box"][f][0] for f in ids]), np.array([bb["box"][f][1] for f in ids])
    full = surface.fit_coded(z, y, ids, model="quadratic", low=lo, high=hi)
    shared = sc.params.packing_sd > 0 and float(np.ptp(y)) > 0
    groups = [int(r["seed"]) for r in rows] if shared else None
    s_t, n_t = target_sd(sc.target)
    consistent = inference.consistent_with_target(full, sc.target.value, s_t, n_t, rec["uncertainty"]["alpha"], groups)
    return bool(consistent(((np.array([near[f] for f in ids]) - (lo + hi) / 2) / ((hi - lo) / 2))[None, :])[0])


#: how :func:`perfect_answer` simulates a deterministic verification: as the campaign runs it, without
#: the top-up, or (the benchmark before the top-up) as ``runs`` draws judged by their own sample sd
PERFECT_HOW = ("as-run", "no-topup", "sample-sd")


def perfect_answer(rec: dict, cell: tuple, target, noise_set: int, how: str = "as-run") -> bool | None:
    """Whether a perfect answer (true response 20) is called equivalent with the campaign's own plan,
    noise, target and level; None when the plan does not say the values suffice.  A deterministic
    response's verification is simulated as :func:`barleydem.calibration.verify.verify` runs it: the
    point and antithetic pairs (an odd count), the roughness re-estimated on them and pooled with the
    campaign's, the top-up it asks for (:func:`barleydem.calibration.verify.topup_count`), and the
    pooled roughness as the values' noise."""
    from barleydem.calibration import roughness
    from barleydem.calibration.decide import verify_responses
    from barleydem.calibration.verify import topup_count

    plan = (rec.get("plan") or {}).get("verification") or {}
    if not plan.get("suffice"):
        return None
    _, sd, rough, packing = cell
    noise = math.sqrt(sd ** 2 + rough ** 2 + packing ** 2)
    rng = np.random.default_rng(20_000 + noise_set)
    n, margin, alpha = int(plan["runs"]), plan["margin"], plan["alpha_each"]
    measured = (rec.get("determinism") or {}).get("roughness")
    if not measured or how == "sample-sd":
        return verify_responses(TRUE_TARGET + rng.normal(0.0, noise, n), target, margin, alpha).equivalent
    before = (measured["sd"], measured["df"])
    y = TRUE_TARGET + rng.normal(0.0, noise, 2 * (n // 2) + 1)
    s, df = roughness.pooled(before, roughness.local_scatter(y))
    extra = topup_count(s, df, y.size, margin, target, alpha, int(plan["cap"]))[0] if how == "as-run" else 0
    if extra:
        y = np.concatenate([y, TRUE_TARGET + rng.normal(0.0, noise, 2 * -(-extra // 2))])
        s, df = roughness.pooled(before, roughness.local_scatter(y))
    return verify_responses(y, target, margin, alpha, noise_sd=s, noise_df=df).equivalent


def one_campaign(args: tuple) -> dict:
    """Run (or resume) one campaign; returns the summary row (also cached as summary.json)."""
    path, cell, noise_set, out, overrides, max_reps, n_boot, prune = args
    import fake_engine

    fake_engine.install(in_process=True)
    if n_boot:
        from barleydem.calibration import study as calibrate, decide

        calibrate.answer_uncertainty = functools.partial(decide.answer_uncertainty, n_boot=n_boot)
    from barleydem.calibration.study import run_calibration
    from barleydem.campaign.campaign import Campaign

    folder = Path(out) / cell[0] / f"set{noise_set:03d}"
    summ = folder / "summary.json"
    if summ.is_file():
        return json.loads(summ.read_text())
    sc = _scenario(path, cell, noise_set, overrides, max_reps)
    run_calibration(Campaign(folder, sc, jobs=1)).write(folder / "calibration.json")
    rec = json.loads((folder / "calibration.json").read_text())
    row = {"cell": cell[0], "set": noise_set, "status": rec["status"], "kind": classify(sc, rec),
           "replicates": (rec.get("plan") or {}).get("replicates"),
           "runs": rec["runs_total"], "cpu_s": rec.get("engine_cpu_s_total", math.nan),
           "true_at_answer": None, "covered": None, "message": rec["message"][:300]}
    if rec["status"] in ANSWER:
        y_true = fake_engine.true_response(rec["params_chosen"])
        row["true_at_answer"] = y_true
        unc = rec.get("uncertainty") or {}
        iv = unc.get("response_interval")
        if iv is not None:
            row["covered"] = bool(iv[0] <= y_true <= iv[1])
        v = rec["verification"]["chosen"]
        d = y_true - TRUE_TARGET
        row["cons_covered"] = bool(v["consistency_interval"][0] <= d <= v["consistency_interval"][1])
        row["tost_covered"] = bool(v["interval"][0] <= d <= v["interval"][1])
        row["boot_rms"] = (unc.get("bootstrap") or {}).get("response_rms_error")
        near = nearest_true_solution(sc, rec)
        rng = (unc.get("inverse_region") or {}).get("range") or {}
        if near is not None and rng:
            box = rec["stages"]["bbd"][-1]["box"]
            tol = {f: 1e-9 * (box[f][1] - box[f][0]) for f in near}  # floating point only
            row["region_covered"] = bool(all(rng[f][0] - tol[f] <= v_ <= rng[f][1] + tol[f] for f, v_ in near.items()))
            row["region_set_covered"] = in_region_set(folder, sc, rec, near)
        row["perfect_equivalent"] = perfect_answer(rec, cell, sc.target, noise_set)
    summ.write_text(json.dumps(row, indent=1))
    if prune:  # the run folders are the bulk; designs/ and calibration.json keep what the analysis reads
        import shutil

        shutil.rmtree(folder / "runs", ignore_errors=True)
    return row


def _frac(rs, key):
    v = [r[key] for r in rs if r.get(key) is not None]
    return (float(np.mean(v)) if v else math.nan), len(v)


def table(rows: list[dict]) -> str:
    """The per-cell table (markdown)."""
    out = ["| cell | sets | calibrated | false stop | equiv | cons | not eq | resp cov | cons cov | tost cov "
           "| region | region set | boot ratio | perfect eq (n plan) | runs median |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for cell in dict.fromkeys(r["cell"] for r in rows):
        rs = [r for r in rows if r["cell"] == cell]
        n = len(rs)
        kind = {k: sum(r["kind"] == k for r in rs) / n for k in ("calibrated", "false_stop")}
        st = {k: sum(r["status"] == k for r in rs) / n for k in ANSWER}
        cols = {k: _frac(rs, k) for k in COVER}
        # the bootstrap's RMS is the answer's distance from the target it aimed at (the drawn one)
        err = [(r["true_at_answer"] - drawn_target(r["set"])) ** 2 for r in rs if r["true_at_answer"] is not None]
        boot = [r["boot_rms"] ** 2 for r in rs if r.get("boot_rms") is not None and math.isfinite(r["boot_rms"])]
        ratio = math.sqrt(np.mean(err) / np.mean(boot)) if err and boot and np.mean(boot) > 0 else math.nan

        def c(k):
            return f"{cols[k][0]:.3f}"

        out.append(f"| {cell} | {n} | {kind['calibrated']:.2f} | {kind['false_stop']:.2f} | "
                   f"{st['calibrated_equivalent']:.2f} | {st['calibrated_consistent']:.2f} | {st['not_equivalent']:.2f} | "
                   f"{c('covered')} | {c('cons_covered')} | {c('tost_covered')} | {c('region_covered')} | {c('region_set_covered')} | {ratio:.2f} | "
                   f"{c('perfect_equivalent')} ({cols['perfect_equivalent'][1]}) | {np.median([r['runs'] for r in rs]):.0f} |")
    return "\n".join(out)


#: the coverage columns (and the perfect answer's rate), with their binomial intervals
COVER = ("covered", "cons_covered", "tost_covered", "region_covered", "region_set_covered", "perfect_equivalent")


def binomial_table(rows: list[dict]) -> str:
    """Per cell and column: successes / n and the exact (Clopper-Pearson) 95 % interval."""
    from scipy.stats import binomtest

    out = []
    for cell in dict.fromkeys(r["cell"] for r in rows):
        rs = [r for r in rows if r["cell"] == cell]
        parts = []
        for k in COVER:
            v = [bool(r[k]) for r in rs if r.get(k) is not None]
            if v:
                ci = binomtest(sum(v), len(v)).proportion_ci(0.95, method="exact")
                parts.append(f"{k} {sum(v)}/{len(v)} [{ci.low:.3f}, {ci.high:.3f}]")
        out.append(f"{cell}: " + "; ".join(parts))
    return "\n".join(out)


def perfect_parts(tasks: list[tuple]) -> str:
    """The perfect answer's rate per cell under each of :data:`PERFECT_HOW`, from the finished records."""
    import fake_engine

    fake_engine.install(in_process=True)
    got: dict[tuple[str, str], list[bool]] = {}
    for path, cell, k, out, overrides, max_reps, *_ in tasks:
        f = Path(out) / cell[0] / f"set{k:03d}" / "calibration.json"
        rec = json.loads(f.read_text()) if f.is_file() else {}
        if rec.get("status") not in ANSWER:
            continue
        tgt = _scenario(path, cell, k, overrides, max_reps).target
        for how in PERFECT_HOW:
            v = perfect_answer(rec, cell, tgt, k, how)
            if v is not None:
                got.setdefault((cell[0], how), []).append(v)
    return "\n".join(f"{c} perfect eq {how}: {sum(v)}/{len(v)} = {sum(v) / len(v):.3f}" for (c, how), v in got.items())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(FAKE), help="a fake-engine scenario file")
    ap.add_argument("--cells", default=CELLS, help="NAME:noise_sd[:rough_sd[:packing_sd]],... (default %(default)s)")
    ap.add_argument("--sets", type=int, default=20, help="noise seed sets per level (>= 20 for the study)")
    ap.add_argument("--first-set", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1, help="campaigns side by side")
    ap.add_argument("--out", type=Path, default=Path("runs/coverage"))
    ap.add_argument("--max-replicates", type=int, default=10,
                    help="calibration.max_replicates of every campaign (the power rule's cap; 0: the scenario's)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="further parameter overrides (as barleydem --set)")
    ap.add_argument("--n-boot", type=int, default=0,
                    help="bootstrap draws of the answer (0: the campaign's 150); fewer make the study cheaper and "
                         "the bootstrap's RMS noisier, not biased")
    ap.add_argument("--prune", action="store_true",
                    help="delete each campaign's runs/ folder once its summary is written (1000 campaigns ~ 6 GB)")
    ap.add_argument("--no-run", action="store_true",
                    help="only tabulate the campaigns of --out that have finished (summary.json); start none")
    ap.add_argument("--perfect-parts", action="store_true",
                    help="also re-judge each campaign's perfect answer as run, without the top-up and with the "
                         "sample sd (the records of --out; no run)")
    ap.add_argument("--verbose", action="store_true", help="one line per campaign")
    a = ap.parse_args()
    from barleydem import scenario

    overrides = scenario.parse_overrides(tuple(a.set))
    cells = parse_cells(a.cells)
    tasks = [(a.scenario, cell, k, str(a.out), overrides, a.max_replicates, a.n_boot, a.prune) for k in
             range(a.first_set, a.first_set + a.sets) for cell in cells]
    t0 = time.monotonic()
    if a.no_run:
        rows = [json.loads(p.read_text()) for t in tasks
                if (p := Path(t[3]) / t[1][0] / f"set{t[2]:03d}" / "summary.json").is_file()]
    elif a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as pool:
            rows = list(pool.map(one_campaign, tasks))
    else:
        rows = [one_campaign(t) for t in tasks]
    if a.verbose:
        for r in rows:
            print(f"{r['cell']} set {r['set']:3d}: {r['kind']:10s} {r['status']:22s} runs {r['runs']:4d} "
                  f"r {r.get('replicates')} "
                  f"true {r['true_at_answer'] if r['true_at_answer'] is None else round(r['true_at_answer'], 3)}"
                  f" | {r['message'][:150]}")
    print(table(rows))
    print()
    if a.perfect_parts:
        print(perfect_parts(tasks))
        print()
    print(binomial_table(rows))
    print(f"\n{len(rows)} campaigns, wall {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
