"""Start-up time of the CLI: `barleydem --help` (and each command's `--help`, `params`) vs `python -c pass`.

Each command is started as a fresh interpreter, alternately with the bare interpreter, and the
median wall of ``--repeats`` starts is printed beside the bare one with their ratio.  The CLI is
started as ``python -c 'from barleydem.cli import main; main()'``, so it measures the package that
Python imports from the current directory.

    python benchmarks/cli_startup.py [--repeats 5] [--all]
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

CLI = [sys.executable, "-c", "from barleydem.cli import main; main()"]
BARE = [sys.executable, "-c", "pass"]
COMMANDS = ["run", "calibrate", "report", "params", "analyze", "synth", "diagnose", "store"]


def wall(cmd: list[str]) -> float:
    """Wall seconds of one start of ``cmd`` (its output discarded; a failure stops the benchmark)."""
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="starts of each command (median reported)")
    ap.add_argument("--all", action="store_true", help="every command's --help and `params` too")
    a = ap.parse_args()
    cases = [["--help"]]
    if a.all:
        cases += [[c, "--help"] for c in COMMANDS] + [["params"]]
    print(f"{'command':32s} {'wall s':>8s} {'python -c pass s':>17s} {'ratio':>6s}")
    for args in cases:
        cli, bare = [], []
        for _ in range(a.repeats):   # alternately, so that a load change hits both alike
            cli.append(wall(CLI + args))
            bare.append(wall(BARE))
        c, b = statistics.median(cli), statistics.median(bare)
        print(f"{'barleydem ' + ' '.join(args):32s} {c:8.3f} {b:17.3f} {c / b:6.1f}")


if __name__ == "__main__":
    main()
