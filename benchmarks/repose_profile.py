"""Where the engine CPU of a repose run goes: per phase and per LIGGGHTS timing category.

Reads a finished run folder's ``log.engine`` (no engine run).  Every LIGGGHTS ``run``
prints a "Loop time" block (Pair, Neigh, Comm, Outpt, Other; fixes such as multisphere
and the mesh walls are inside Other in LIGGGHTS-PUBLIC 3.8); the template prints a
``BARLEYDEM_<PHASE>`` marker after each chunk, so a block belongs to the phase of the
next marker.  Prints seconds and shares per phase, simulated time per phase, and the
loop total against the run's engine CPU (the rest is set-up between runs).

    python benchmarks/repose_profile.py /work/runs/profile/repose-*/
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from collections import defaultdict
from pathlib import Path

_LOOP = re.compile(r"^Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms")
_CAT = re.compile(r"^(Pair|Neigh|Comm|Outpt|Other)\s+time \(%\) = ([0-9.eE+-]+)")
_MARK = re.compile(r"^BARLEYDEM_([A-Z]+) t=([0-9.eE+-]+)")
# the markers printed after each chunk, and the phase they close
PHASE_OF = {"FILL": "fill", "SETTLE": "settle", "PACKED": "resettle", "RESTARTED": "resettle",
            "LIFTING": "lift", "RUNOUT": "runout", "END": "runout"}
CATS = ("Pair", "Neigh", "Comm", "Outpt", "Other")


def profile(log_text: str) -> dict:
    """Loop seconds per phase and category, steps and simulated end time per phase.

    Parameters
    ----------
    log_text : str
        A repose run's LIGGGHTS log.

    Returns
    -------
    dict
        ``{phase: {"loop_s", "steps", "t_end", "Pair", ..., "Other"}}`` plus ``"total"``.
    """
    phases: dict[str, dict] = defaultdict(lambda: defaultdict(float))
    pending: dict[str, float] = {}
    for line in log_text.splitlines():
        m = _LOOP.match(line)
        if m:
            pending = {"loop_s": float(m.group(1)), "steps": int(m.group(2)), "atoms": int(m.group(3))}
            continue
        m = _CAT.match(line)
        if m and pending:
            pending[m.group(1)] = float(m.group(2))
            continue
        m = _MARK.match(line)
        if m and m.group(1) in PHASE_OF and pending:  # a marker closes the loop block before it
            ph = phases[PHASE_OF[m.group(1)]]
            ph["t_end"] = float(m.group(2))
            for k in ("loop_s", "steps", *CATS):
                ph[k] += pending.get(k, 0.0)
            ph["atoms"] = pending["atoms"]
            pending = {}
    total = defaultdict(float)
    for ph in phases.values():
        for k in ("loop_s", "steps", *CATS):
            total[k] += ph.get(k, 0.0)
    out = {k: dict(v) for k, v in phases.items()}
    out["total"] = dict(total)
    return out


def report(run_dir: Path) -> dict:
    """Print the profile of one run folder and return it (with the run's engine CPU)."""
    prof = profile((run_dir / "log.engine").read_text(errors="replace"))
    res = run_dir / "result.json"
    cpu = json.loads(res.read_text()).get("engine_cpu_s") if res.is_file() else None
    tot = prof["total"]["loop_s"] or float("nan")
    print(f"{run_dir}: loop total {tot:.1f} s" + (f", engine CPU {cpu:.1f} s" if cpu else ""))
    print(f"  {'phase':9s} {'sim end s':>9s} {'steps':>8s} {'loop s':>8s} {'share':>6s}  "
          + "  ".join(f"{c:>6s}" for c in CATS))
    t_prev = None
    for name in ("fill", "settle", "resettle", "lift", "runout"):
        ph = prof.get(name)
        if not ph:
            continue
        cats = "  ".join(f"{100 * ph.get(c, 0) / ph['loop_s']:5.1f}%" for c in CATS)
        print(f"  {name:9s} {ph['t_end']:9.3f} {int(ph['steps']):8d} {ph['loop_s']:8.1f} "
              f"{100 * ph['loop_s'] / tot:5.1f}%  {cats}"
              + (f"   (sim {ph['t_end'] - t_prev:.3f} s)" if t_prev is not None else ""))
        t_prev = ph["t_end"]
    prof["engine_cpu_s"] = cpu
    return prof


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dirs", nargs="+", type=Path)
    ap.add_argument("--json", type=Path, help="write the profiles here")
    a = ap.parse_args()
    out = {str(d): report(d) for d in a.run_dirs}
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
