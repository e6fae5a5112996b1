"""Check a finished calibration campaign's OUTCOME, not only its exit status.

Used by the make targets ``calibrate-tiny-rigid`` / ``calibrate-tiny-flexible`` (and so by
CI) after ``barleydem calibrate``::

    python scripts/check_campaign.py CAMPAIGN --expect calibrated_equivalent [--expect STATUS ...]
        [--min-runs N] [--engine liggghts|lammps] [--exit-code RC] [--blocks]

It reads ``CAMPAIGN/calibration.json`` and fails (exit status 1, one line per problem)
when the status is not one of the expected ones, or when the record is not internally
consistent: an empty message, a stage with no runs, a total that is not the sum of the
stages, a record with a parameter set but without its verification, an exit status that does
not match the status (0 calibrated_equivalent / calibrated_consistent, 3 stopped or
not_equivalent), runs made by another engine than the one named, and
(``--blocks``) a screening on shared packings without its block term.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Mapping

EXIT_BY_STATUS = {"calibrated_equivalent": 0, "calibrated_consistent": 0}
#: statuses whose record offers a verified parameter set (barleydem.calibration.record.ANSWER_STATUSES)
ANSWER_STATUSES = ("calibrated_equivalent", "calibrated_consistent", "not_equivalent")
EXIT_STOPPED = 3


def check_record(rec: Mapping[str, Any], expect: set[str], min_runs: int = 1,
                 exit_code: int | None = None) -> list[str]:
    """Problems found in a ``calibration.json`` record (empty: all is well).

    Parameters
    ----------
    rec : mapping
        The parsed ``calibration.json``.
    expect : set of str
        Acceptable final statuses.
    min_runs : int
        Least number of runs the campaign must have made in total.
    exit_code : int, optional
        The exit status of ``barleydem calibrate``; checked against the status.
    """
    problems = []
    status = rec.get("status")
    message = rec.get("message")
    if status not in expect:
        problems.append(f"status {status!r} is not one of the expected {', '.join(sorted(expect))} "
                        f"(message: {message!r})")
    if not isinstance(message, str) or not message.strip():
        problems.append("the record has no message saying how the campaign ended")
    counts = rec.get("run_counts")
    if not isinstance(counts, Mapping) or not counts:
        problems.append("run_counts is missing or empty: no stage ran")
        counts = {}
    for stage, n in counts.items():
        if not isinstance(n, int) or n <= 0:
            problems.append(f"stage {stage} was reached but has {n!r} runs")
    total = rec.get("runs_total")
    if total != sum(v for v in counts.values() if isinstance(v, int)):
        problems.append(f"runs_total {total!r} is not the sum of the stage counts {dict(counts)}")
    if isinstance(total, int) and total < min_runs:
        problems.append(f"only {total} runs in total, expected at least {min_runs}")
    if status in ANSWER_STATUSES:
        problems += _check_calibrated(rec, counts)
    if rec.get("method") == "emulator":
        problems += check_emulator(rec)
    if exit_code is not None:
        want = EXIT_BY_STATUS.get(status, EXIT_STOPPED)
        if exit_code != want:
            problems.append(f"barleydem calibrate exited with {exit_code}, but status {status!r} means {want}")
    return problems


def _check_calibrated(rec: Mapping[str, Any], counts: Mapping[str, Any]) -> list[str]:
    problems = []
    status = rec.get("status")
    if not any("verify" in s for s in counts):
        problems.append(f"status {status}, but no verification stage ran")
    if not rec.get("chosen"):
        problems.append(f"status {status}, but no chosen parameter set")
    ver = rec.get("verification")
    if not isinstance(ver, Mapping):
        return problems + [f"status {status}, but the record has no verification"]
    # the emulator method verifies its one point (the region's nearest the box centre)
    for key in ("chosen",) if rec.get("method") == "emulator" else ("chosen", "rounded"):
        v = ver.get(key)
        if not isinstance(v, Mapping):
            problems.append(f"status {status}, but no verification at the {key} point")
            continue
        n, mean = v.get("n"), v.get("mean")
        if not isinstance(n, int) or n < 1:
            problems.append(f"verification at the {key} point has {n!r} runs")
        if not isinstance(mean, (int, float)) or not math.isfinite(mean):
            problems.append(f"verification at the {key} point has no finite mean ({mean!r})")
        if v.get("status") not in ("equivalent", "consistent", "not_equivalent"):
            problems.append(f"verification at the {key} point has no consistency / equivalence status "
                            f"({v.get('status')!r})")
    return problems


def check_emulator(rec: Mapping[str, Any]) -> list[str]:
    """Problems of an emulator record: no wave, no emulator, a region without its closest approach, a
    calibrated region without ranges, an empty region claimed with points left (or the reverse)."""
    problems = []
    waves, region, ems = rec.get("waves"), rec.get("region"), rec.get("emulators")
    if not isinstance(waves, list) or not waves:
        return ["the emulator record has no wave"]
    if not isinstance(ems, Mapping) or not ems:
        problems.append("the emulator record has no fitted emulator")
    if not isinstance(region, Mapping) or not isinstance(region.get("closest"), Mapping):
        return problems + ["the emulator record has no region with its closest approach"]
    frac = region.get("fraction")
    if rec.get("status") in ANSWER_STATUSES and not (isinstance(frac, (int, float)) and frac > 0 and region.get("ranges")):
        problems.append(f"status calibrated, but the region is empty or has no ranges (fraction {frac!r})")
    if rec.get("status") == "empty_region" and frac != 0:
        problems.append(f"status empty_region, but {frac!r} of the box is not ruled out")
    heaps, total = rec.get("heaps"), rec.get("runs_total")
    # a retried run is one heap after two attempts: at most as many heaps as runs
    if not isinstance(heaps, list) or not heaps or (isinstance(total, int) and len(heaps) > total):
        problems.append(f"the record lists {len(heaps) if isinstance(heaps, list) else heaps!r} heaps for "
                        f"{total!r} runs")
    return problems


def check_blocks(rec: Mapping[str, Any]) -> list[str]:
    """Problems if the screening did not test its effects within shared packings (``stages.pb.blocks``)."""
    b = (rec.get("stages") or {}).get("pb", {}).get("blocks")
    if not isinstance(b, Mapping):
        return ["the screening has no block term although its packings are shared (stages.pb.blocks missing)"]
    sd, df, n = b.get("sd_within"), b.get("df_within"), b.get("n_blocks")
    if not (isinstance(n, int) and n >= 2 and isinstance(df, int) and df >= 1
            and isinstance(sd, (int, float)) and math.isfinite(sd) and sd > 0):
        return [f"the screening's block term is not usable: {n!r} packings, sd within {sd!r} on {df!r} df"]
    return []


def check_engine(campaign: Path, engine: str) -> list[str]:
    """Problems if the campaign's runs were not made by ``engine`` (from each run's result.json)."""
    results = sorted((campaign / "runs").glob("*/result.json"))
    if not results:
        return [f"{campaign / 'runs'} holds no finished run (result.json)"]
    used = {json.loads(p.read_text()).get("engine") for p in results}
    if used != {engine}:
        return [f"runs were made by {', '.join(sorted(map(str, used)))}, expected only {engine}"]
    return []


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("campaign", type=Path, help="campaign folder (holds calibration.json)")
    ap.add_argument("--expect", action="append", required=True, metavar="STATUS",
                    help="an acceptable final status (repeat for several)")
    ap.add_argument("--min-runs", type=int, default=1, help="least number of runs in total (default 1)")
    ap.add_argument("--engine", help="every run must have been made by this engine (liggghts, lammps)")
    ap.add_argument("--exit-code", type=int, help="exit status of `barleydem calibrate`, checked against the status")
    ap.add_argument("--blocks", action="store_true",
                    help="the screening must test its effects within shared packings (stages.pb.blocks)")
    args = ap.parse_args(argv)
    path = args.campaign / "calibration.json"
    try:
        rec = json.loads(path.read_text())
    except FileNotFoundError:
        print(f"check_campaign: {path}: no such file (did the calibration run?)", file=sys.stderr)
        return 1
    except json.JSONDecodeError as exc:
        print(f"check_campaign: {path}: not valid JSON: {exc}", file=sys.stderr)
        return 1
    problems = check_record(rec, set(args.expect), args.min_runs, args.exit_code)
    if args.engine:
        problems += check_engine(args.campaign, args.engine)
    if args.blocks:
        problems += check_blocks(rec)
    counts = rec.get("run_counts") or {}
    print(f"{path}: status {rec.get('status')} | {rec.get('message')}")
    print(f"runs per stage: {counts} (total {rec.get('runs_total')}); wall {rec.get('wall_s')} s; "
          f"engine CPU {rec.get('engine_cpu_s_total')} s")
    for p in problems:
        print(f"check_campaign: {path}: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
