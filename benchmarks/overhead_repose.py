"""Pipeline overhead: `barleydem run` vs the bare `liggghts` command on the same input.

Both run the identical rendered input of the tiny-rigid scenario, alternately, in one
process, and the ratio (pipeline wall / bare wall) is printed side by side.  Both start
from the same prepared packing (made once by the first pipeline run, not timed again).

    python benchmarks/overhead_repose.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from barleydem import scenario
from barleydem.runner import execute

HERE = Path(__file__).resolve().parent
TINY = HERE.parent / "tests" / "data" / "scenarios" / "tiny-rigid.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    sc = scenario.load(str(TINY))
    work = Path(tempfile.mkdtemp(prefix="bdem-bench-"))
    pipe, bare = [], []
    for i in range(a.repeats):
        t0 = time.perf_counter()
        res = execute(sc, seed=11, root=work / "pipe", force=True)
        pipe.append(time.perf_counter() - t0)
        src = Path(res["run_dir"])
        bdir = work / f"bare{i}"
        bdir.mkdir()
        for f in ("in.repose", "tube.stl", "fill_extension.stl"):
            shutil.copy(src / f, bdir / f)
        # the test starts from its packing (a prerequisite run, reused after the first repeat)
        (bdir / "packed.restart").symlink_to((src / "packed.restart").resolve())
        t0 = time.perf_counter()
        subprocess.run(["liggghts", "-in", "in.repose", "-log", "log.bare", "-echo", "log"], cwd=bdir,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        bare.append(time.perf_counter() - t0)
        print(f"repeat {i + 1}: pipeline {pipe[-1]:7.2f} s   bare liggghts {bare[-1]:7.2f} s   "
              f"ratio {pipe[-1] / bare[-1]:5.3f}", flush=True)
    mp, mb = min(pipe), min(bare)
    print(f"best of {a.repeats}: pipeline {mp:.2f} s, bare {mb:.2f} s, overhead ratio {mp / mb:.3f} "
          f"(+{mp - mb:.2f} s: rendering, stem/tube files, dump reading, angle reducers, image)")
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
