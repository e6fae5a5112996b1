"""The 95 % interval of a verified error from the peers benchmark's store, without running it again.

``benchmarks/peers.py`` states each method's verified error with its interval (the target's own
error and the response's roughness, :func:`peers.verified_interval`).  For a table measured before
that column existed, this script fits the roughness on the committed store (no engine run) and
prints the interval of each given verified error (percent of the target, either sign: the
half-width barely depends on it)::

    barleydem store unpack docs/data/stores/peers-quick-flexible.tar.gz runs/peers-pack/runs
    python benchmarks/peers_interval.py --scenario quick-flexible --store runs/peers-pack/runs \\
        --errors 0.64,0.02,0.46,0.24,0.33
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import peers  # noqa: E402
from peers_harness import Settings  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="quick-flexible")
    ap.add_argument("--store", type=Path, required=True, help="the benchmark's run store (<out>/runs)")
    ap.add_argument("--errors", required=True, help="verified errors, percent of the target, comma-separated")
    ap.add_argument("--roughness", default="auto", help="as benchmarks/peers.py's --roughness")
    a = ap.parse_args(argv)
    from barleydem import scenario

    s = Settings(scenario.load(a.scenario), a.store.parent, store_dir=a.store)
    try:
        errors = [float(e) for e in a.errors.split(",") if e.strip()]
        rough = peers.parse_roughness(a.roughness, s)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if rough is None:
        print(f"error: no roughness: fewer than {peers.ROUGH_MIN_RUNS} distinct factor sets in {a.store}", file=sys.stderr)
        return 2
    print(f"roughness {100 * rough[0]:.2f} % on {rough[1]} df: {rough[2]}")
    alone = peers.verified_interval({"mean": s.target}, s, rough)
    for e in errors:
        iv = peers.verified_interval({"mean": s.target * (1 + e / 100.0)}, s, rough)
        print(f"verified error {e:+.2f} %: 95 % interval [{iv[0]:+.2f}, {iv[1]:+.2f}] % (half-width {(iv[1] - iv[0]) / 2:.2f} %)")
    from scipy import stats

    print(f"half-width at error 0: {(alone[1] - alone[0]) / 2:.2f} %; from the roughness alone (a target known "
          f"exactly): {100 * stats.t.ppf(0.975, rough[1]) * rough[0]:.2f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
