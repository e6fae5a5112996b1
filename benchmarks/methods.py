"""Both calibration methods side by side on one scenario and engine: runs, engine CPU, verified error.

Every repeat is a campaign folder under ``--out`` (``<method>-<repeat>``), run through the CLI
(``barleydem calibrate MODE --method M``), so an interrupted benchmark resumes with the same
command: finished runs are read from disk.  Repeat ``i`` of the adaptive method uses start seed
``i`` (a different start design; for a deterministic response that is the only thing that can
vary); the study's sequence has no seed of its own to vary, so on a deterministic scenario it
runs once (its repeats would be the same runs).  The printed table gives, per campaign, the
engine runs (all stages, verification and refinement included), the engine CPU seconds, the
verified relative error (after refinement) and the status, then each method's mean and the
ratio study / adaptive measured in this one invocation.

Usage::

    python benchmarks/methods.py --scenario quick-flexible --mode flexible --repeats 3 \\
        --out /work/runs/adaptive --methods adaptive          # the adaptive repeats only
    python benchmarks/methods.py --scenario quick-flexible --mode flexible --repeats 3 --out DIR

``--cli`` replaces the command that runs ``barleydem`` (the tests use the fake engine's).
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import shlex
import subprocess
import sys
from pathlib import Path

log = logging.getLogger("benchmarks.methods")

DEFAULT_CLI = [sys.executable, "-c", "from barleydem.cli import main; main(prog_name='barleydem')"]


def scenario_facts(scenario: str) -> tuple[Path, str, bool]:
    """The scenario's file, name and whether it says its response is deterministic.

    A scenario of a test that only the ``--cli`` process knows (the fake test) cannot be
    loaded here; then its own file is read as plain TOML.
    """
    import tomllib

    from barleydem import scenario as scen

    src = scen.resolve(scenario).resolve()
    try:
        sc = scen.load(str(src))
        return src, sc.name, sc.calibration.deterministic == "yes"
    except scen.ScenarioError:
        data = tomllib.loads(src.read_text())
        return src, data["scenario"]["name"], data.get("calibration", {}).get("deterministic") == "yes"


def variant(scenario: str, out: Path, method: str, repeat: int) -> Path:
    """A scenario file based on ``scenario`` with its own name and (adaptive) start seed."""
    src, name, _ = scenario_facts(scenario)
    text = (f'# benchmarks/methods.py: {method} repeat {repeat} of {name}\n[scenario]\nbase = "{src}"\n'
            f'name = "{name}-{method}-{repeat}"\n')
    if method == "adaptive":
        text += f"\n[calibration]\nstart_seed = {repeat}\n"
    path = out / f"{name}-{method}-{repeat}.toml"
    path.write_text(text)
    return path


def run_one(cli: list[str], mode: str, scen_file: Path, camp: Path, method: str, jobs: int,
            extra: list[str]) -> dict:
    """Run (or resume) one campaign; its summary row."""
    cmd = [*cli, "calibrate", mode, "--scenario", str(scen_file), "--campaign", str(camp), "--method", method,
           "--jobs", str(jobs), *extra]
    log.info("running %s", shlex.join(cmd))
    with open(camp.parent / f"{camp.name}.log", "a") as fh:
        rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT).returncode
    return summarise(camp, method, rc)


def summarise(camp: Path, method: str, rc: int) -> dict:
    """Runs, engine CPU and the verified error of a finished campaign (its calibration.json)."""
    path = camp / "calibration.json"
    if not path.is_file():
        return {"campaign": camp.name, "method": method, "status": f"exit {rc}", "runs": math.nan,
                "cpu_s": math.nan, "error_percent": math.nan}
    cal = json.loads(path.read_text())
    err = cal.get("verification", {}).get("chosen", {}).get("rel_error_percent", math.nan)
    ref = cal.get("refinement")
    if ref and ref.get("steps"):
        err = ref["steps"][-1]["verification"]["rel_error_percent"]
    return {"campaign": camp.name, "method": method, "status": cal["status"], "runs": cal.get("runs_total", math.nan),
            "cpu_s": cal.get("engine_cpu_s_total", math.nan), "error_percent": math.nan if err is None else err,
            "refined": len(ref["steps"]) if ref else 0}


def _mean(rows, key):
    vals = [abs(r[key]) if key == "error_percent" else r[key] for r in rows]
    vals = [v for v in vals if isinstance(v, (int, float)) and math.isfinite(v)]
    return sum(vals) / len(vals) if vals else math.nan


def table(rows: list[dict]) -> str:
    """The benchmark table, each method's means and the ratios study / adaptive."""
    out = ["| campaign | method | status | runs | engine CPU s | verified error % | refinements |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['campaign']} | {r['method']} | {r['status']} | {r['runs']} | {r['cpu_s']:.0f} | "
                   f"{r['error_percent']:+.2f} | {r.get('refined', 0)} |")
    by = {m: [r for r in rows if r["method"] == m] for m in dict.fromkeys(r["method"] for r in rows)}
    out.append("")
    for m, rs in by.items():
        out.append(f"{m}: {len(rs)} campaign(s), mean runs {_mean(rs, 'runs'):.1f}, mean engine CPU "
                   f"{_mean(rs, 'cpu_s'):.0f} s, mean |verified error| {_mean(rs, 'error_percent'):.2f} %")
    if {"study", "adaptive"} <= set(by):
        s, a = by["study"], by["adaptive"]
        out.append(f"ratio study / adaptive: runs {_mean(s, 'runs') / _mean(a, 'runs'):.2f}, engine CPU "
                   f"{_mean(s, 'cpu_s') / _mean(a, 'cpu_s'):.2f}, |verified error| "
                   f"{_mean(s, 'error_percent') / max(_mean(a, 'error_percent'), 1e-12):.2f}")
    return "\n".join(out)


def main(argv=None) -> int:
    """Run the benchmark; print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="quick-flexible")
    ap.add_argument("--mode", default="flexible", choices=["rigid", "flexible"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--methods", default="study,adaptive")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--cli", default=None, help="command that runs barleydem (default: this Python)")
    ap.add_argument("--extra", default="", help="more calibrate options, e.g. '--factors x7,x9'")
    ap.add_argument("--only", type=int, default=None,
                    help="run only this repeat (repeats side by side as separate processes; a last run "
                         "without --only reads them all back and prints the table)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    cli = shlex.split(args.cli) if args.cli else DEFAULT_CLI
    deterministic = scenario_facts(args.scenario)[2]
    rows = []
    for method in [m.strip() for m in args.methods.split(",") if m.strip()]:
        n = 1 if (method == "study" and deterministic) else args.repeats
        if n < args.repeats:
            log.info("study: deterministic scenario, so one campaign (its repeats would be the same runs)")
        for i in range(n):
            if args.only is not None and i != args.only:
                continue
            f = variant(args.scenario, args.out, method, i)
            extra = shlex.split(args.extra) if method == "adaptive" else []
            rows.append(run_one(cli, args.mode, f, args.out / f"{method}-{i}", method, args.jobs, extra))
            log.info("%s", rows[-1])
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
