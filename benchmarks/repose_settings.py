"""Engine settings that are not physics, measured side by side on one prepared packing.

Starts the repose test's own input (rendered for a scenario) from a finished packing
folder's ``packed.restart``, cut to a short window (one settle step, then ``--chunks`` lift
chunks: the tube slides along the standing column, the phase that costs most), and runs
variants of that input alternately, ``--repeats`` times each.  Engine CPU is measured
per run (child-process rusage, so other load on the machine does not count); the table
gives each variant's CPU against the unchanged input, and the end state's difference
from the unchanged input (max sphere displacement) as a sanity check that the variant
does the same physics.  (A coarser tube mesh cannot be tried here: the mesh nodes come
from the restart, so it is a property of the packing.)

    python benchmarks/repose_settings.py /work/runs/rigid/pairs/repose-packing-<id> \\
        --scenario paper-rigid-300 --chunks 4 --repeats 2
"""
from __future__ import annotations

import argparse
import re
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from barleydem import scenario
from barleydem.engines.dumps import read_dump
from barleydem.virtual.repose import ReposeTest


def _set_line(text: str, pattern: str, new: str) -> str:
    out, n = re.subn(pattern, new, text, count=1, flags=re.MULTILINE)
    if n != 1:
        raise SystemExit(f"pattern not found in the input: {pattern}")
    return out


def window(text: str, chunks: int) -> str:
    """The point input cut to one settle step and ``chunks`` lift chunks, with an end dump."""
    text = _set_line(text, r"^run \$\{p_resettle_steps\}$", "run 1")
    text = _set_line(text, r"^variable nliftchunks equal .*$", f"variable nliftchunks equal {chunks}")
    # no early end of the lift in the window: every variant runs the same steps
    text = _set_line(text, r'^  if "\$\{cleared\} > 0".*$', "")
    head = text[: text.index("label lifted")]
    return head + "label lifted\nwrite_dump all custom end.liggghts id x y z\n"


NEIGHBOR = r"^neighbor .*$"
SORT = r"^atom_modify     sort .*$"
VARIANTS = {
    "unchanged": lambda t, d: t,
    "skin r, unsorted (before)": lambda t, d: _set_line(_set_line(t, NEIGHBOR, "neighbor 0.0008 bin"), SORT, ""),
    "skin r": lambda t, d: _set_line(t, NEIGHBOR, "neighbor 0.0008 bin"),
    "unsorted": lambda t, d: _set_line(t, SORT, ""),
    "skin 2r": lambda t, d: _set_line(t, NEIGHBOR, "neighbor 0.0016 bin"),
    "binsize 6d": lambda t, d: _set_line(t, r"^neigh_modify .*$", "neigh_modify delay 0 binsize 0.0096"),
    "no tube wall (share only)": lambda t, d: _set_line(t, r"^fix tubew all wall/gran .* meshes tube$", ""),
}


def run_variant(name: str, base: Path, packing: Path, work: Path, chunks: int) -> tuple[float, Path]:
    """Run one variant; return (engine CPU s, its folder)."""
    d = Path(tempfile.mkdtemp(prefix=re.sub(r"\W+", "_", name) + "-", dir=work))
    for f in base.iterdir():
        shutil.copy(f, d / f.name)
    (d / "packed.restart").symlink_to(packing / "packed.restart")
    text = VARIANTS[name](window((base / "in.repose").read_text(), chunks), d)
    (d / "in.repose").write_text(text)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(["liggghts", "-in", "in.repose", "-log", "log.engine", "-echo", "none"], cwd=d, check=True,
                   stdout=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), d


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("packing", type=Path, help="a finished repose-packing run folder")
    ap.add_argument("--scenario", default="paper-rigid-300")
    ap.add_argument("--chunks", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--only", action="append", default=[], help="run only these variants (and 'unchanged')")
    a = ap.parse_args()
    sc = scenario.load(a.scenario).with_params({"packing": "shared"})
    work = Path(tempfile.mkdtemp(prefix="bdem-settings-"))
    base = work / "base"
    base.mkdir()
    ReposeTest().write_inputs(sc.params, 1, base)
    names = ["unchanged"] + [n for n in VARIANTS if n != "unchanged" and (not a.only or n in a.only)]
    cpu: dict[str, list[float]] = {n: [] for n in names}
    ends: dict[str, Path] = {}
    for _ in range(a.repeats):
        for n in names:  # alternate, so drifting machine load hits every variant alike
            c, d = run_variant(n, base, a.packing.resolve(), work, a.chunks)
            cpu[n].append(c)
            ends[n] = d
            print(f"  {n:28s} {c:7.1f} s", flush=True)
    ref = np.mean(cpu["unchanged"])
    x0 = read_dump(ends["unchanged"] / "end.liggghts")[-1].atoms.sort_values("id")[["x", "y", "z"]].to_numpy()
    print(f"\n{a.scenario}, packing {a.packing.name}, {a.chunks} lift chunks, {a.repeats} repeats")
    print(f"  {'variant':28s} {'CPU s (mean)':>12s} {'ratio':>6s} {'max |dx| vs unchanged':>22s}")
    for n in names:
        x = read_dump(ends[n] / "end.liggghts")[-1].atoms.sort_values("id")[["x", "y", "z"]].to_numpy()
        dx = float(np.abs(x - x0).max()) if x.shape == x0.shape else float("nan")
        print(f"  {n:28s} {np.mean(cpu[n]):12.1f} {np.mean(cpu[n]) / ref:6.3f} {1e3 * dx:19.4f} mm")
    shutil.rmtree(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
