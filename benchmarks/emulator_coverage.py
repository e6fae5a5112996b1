"""Do the emulator's 95 % intervals hold the truth?  (a measurement, not a test)

The fake heap (``tests/fake_heap_model.py``: a known mean response over packings, with a non-quadratic
term, a packing effect that also sets the packed height, and within-packing scatter) is sampled as the
emulator method samples the real test: one wave of ``--packings`` x ``--per-packing`` single heaps on the
first wave's blocked Latin hypercube over x2, x3, x5 (:func:`barleydem.calibration.design.first_wave`).
The emulator of each response is fitted as the method fits it (:func:`barleydem.calibration.emulator.choose_fit`:
the packed height enters when it lowers the leave-one-packing-out error), and its 95 % interval of E[f] is
checked against the truth at the box centre and at ``--points`` random points of the box.

One campaign per ``--runs`` seed (design seed and noise both from it), for each ``--level``
``PACKING_SD:NOISE_SD`` (deg on the image angle; the other responses scale as in the model).  Prints per
level and response: coverage at the centre (one draw per run), coverage over every test point, mean
interval half-width, and how often the packed height entered.  In-process (no engine runs).

    python benchmarks/emulator_coverage.py --runs 100 --levels 1.5:1 5:3 --seed0 0
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (str(ROOT), str(ROOT / "tests")):
    if p not in sys.path:
        sys.path.insert(0, p)

RESPONSES = ("angle_image_deg", "spread_radius_mm")
BOX = {"friction_ss": (0.5, 0.9), "rolling_ss": (0.05, 0.3), "friction_sw": (0.4, 0.8)}
MID = {"restitution_ss": 0.35, "restitution_sw": 0.35, "rolling_sw": 0.2}


def _params(z, packing_sd, noise_sd):
    p = dict(MID, packing_sd=packing_sd, noise_sd=noise_sd)
    for (name, (lo, hi)), c in zip(BOX.items(), z):
        p[name] = lo + (c + 1) / 2 * (hi - lo)
    return p


def one_run(seed: int, packing_sd: float, noise_sd: float, packings: int, per: int, n_points: int):
    """Coverage of one simulated wave: {response: (centre covered, covered count, points, half-widths, height)}."""
    import fake_heap_model as model
    from barleydem.calibration import design, emulator

    rng = np.random.default_rng(seed)
    blocks = design.first_wave(3, packings, per, seed)
    z, rows, labels = [], [], []
    for b, zb in enumerate(blocks):
        pack = [rng.normal(), rng.normal()]
        for zp in zb:
            rows.append(model.heap(_params(zp, packing_sd, noise_sd), 0, True, pack,
                                   list(rng.normal(size=len(model.RESPONSES)))))
            z.append(zp)
            labels.append(f"p{b}")
    z = np.asarray(z)
    height = np.array([r["packed_height_mm"] for r in rows])
    test = np.vstack([np.zeros((1, 3)), rng.uniform(-1, 1, (n_points, 3))])
    out = {}
    for resp in RESPONSES:
        em = emulator.choose_fit(resp, emulator.Heaps(z, np.array([r[resp] for r in rows]), labels, height))
        lo, hi = em.interval(test)
        true = np.array([model.truth(_params(t, packing_sd, noise_sd))[resp] for t in test])
        inside = (lo <= true) & (true <= hi)
        out[resp] = (bool(inside[0]), int(inside.sum()), len(test), float(np.mean((hi - lo) / 2)), em.uses_height)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--seed0", type=int, default=0, help="first seed (runs use seed0 .. seed0 + runs - 1)")
    ap.add_argument("--levels", nargs="+", default=["1.5:1", "5:3"], help="PACKING_SD:NOISE_SD pairs")
    ap.add_argument("--packings", type=int, default=12)
    ap.add_argument("--per-packing", type=int, default=4)
    ap.add_argument("--points", type=int, default=20, help="random test points per run besides the centre")
    args = ap.parse_args(argv)
    print("| packing sd : within sd | response | runs | centre coverage | coverage over all points | "
          "mean half-width | packed height used | CPU s |")
    print("|---|---|---|---|---|---|---|---|")
    for level in args.levels:
        ps, ns = (float(v) for v in level.split(":"))
        t0 = time.process_time()
        res = [one_run(args.seed0 + i, ps, ns, args.packings, args.per_packing, args.points) for i in range(args.runs)]
        cpu = time.process_time() - t0
        for resp in RESPONSES:
            r = [x[resp] for x in res]
            centre = np.mean([x[0] for x in r])
            allp = sum(x[1] for x in r) / sum(x[2] for x in r)
            print(f"| {ps:g} : {ns:g} | {resp} | {len(r)} | {100 * centre:.1f} % | {100 * allp:.1f} % | "
                  f"{np.mean([x[3] for x in r]):.3g} | {100 * np.mean([x[4] for x in r]):.0f} % | {cpu:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
