"""How rough is a deterministic bend response between parameter sets, against the target band?

Reads the finished bend runs of one scenario's box under the given run roots (no engine run:
e.g. the peers benchmark's store, ``barleydem store unpack docs/data/stores/peers-quick-flexible.tar.gz
runs/peers``), codes their factor values in the scenario's box, and fits a Gaussian process to the
log of the response (Matern 5/2 with one length scale per factor, plus a white-noise term).  A
deterministic DEM stem has no seed scatter, but it is not smooth either: a bond breaks one time
step earlier or later, and the peak jumps.  The white-noise term is that roughness.  Printed:

* the roughness as a relative sd of the response, and the 10-fold cross-validated error of the GP;
* the chance that a run at a uniformly drawn point of the box lands within the band (the GP mean
  with the roughness): the hit rate a uniform random search can expect per run, so
  ``ln 2 / rate`` is its median number of runs to the first hit (geometric);
* ``P(in band | exact mean)``: the chance that a run lands in the band when the smooth mean there
  is exactly the target, ``2 Phi(tol / roughness) - 1``.  No surrogate can beat it per run: a
  rough response puts a floor under the runs any method needs to its first hit;
* with ``--simulate N0[,N0...]``: barleydem's adaptive loop (``barleydem.calibration.gp``: the start design of
  N0 points, the surrogate, the next point) run on the fitted GP mean with a deterministic
  roughness of the fitted sd (the same draw for the same coded point), over start designs
  ``--designs FIRST-LAST``: the run of the first hit per design (``99`` = none within 14 runs).
  An emulator, not the engine: it says what the roughness alone implies.

    python benchmarks/bend_roughness.py runs/peers/runs --scenario quick-flexible --simulate 4,5,6
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
from scipy import stats

from barleydem import scenario
from barleydem.calibration import gp
from barleydem.calibration.adaptive import MIN_DISTANCE, ROUND_CODED

#: a run counts as a hit within this fraction of the band (a run on its edge is not taken for one inside)
BAND_INSIDE = 0.9
#: runs in all per simulated design (the 3-point-start study's cap: start, steps, verification, refinements)
MAX_RUNS = 14


def read_runs(roots: list[Path], sc) -> tuple[np.ndarray, np.ndarray]:
    """(coded points, responses) of the distinct finished runs of ``sc``'s test whose fixed
    parameters match the scenario's (the same span and stem), one per distinct factor set."""
    box = sc.box
    param = {f.id: f.param for f in sc.factors}
    base = {k: v for k, v in dataclasses.asdict(sc.params).items()
            if k not in param.values() and isinstance(v, (int, float)) and not isinstance(v, bool)}
    resp = sc.target.response
    zs, ys, seen = [], [], set()
    for root in roots:
        for res in sorted(root.glob("*/result.json")):
            spec_file = res.with_name("spec.json")
            if not spec_file.is_file():
                continue
            spec, r = json.loads(spec_file.read_text()), json.loads(res.read_text())
            if spec.get("test") != sc.test or r.get(resp) is None:
                continue
            p = spec["params"]
            if any(k in p and not math.isclose(float(p[k]), float(v)) for k, v in base.items()):
                continue                      # another span, stem or condition: not this box's model
            key = tuple(round(float(p[param[n]]), 9) for n in box.names)
            if key in seen:
                continue
            seen.add(key)
            zs.append(box.to_coded([float(p[param[n]]) for n in box.names]))
            ys.append(float(r[resp]))
    return np.array(zs, float).reshape(-1, box.k), np.array(ys, float)


def fit_emulator(z: np.ndarray, y: np.ndarray, seed: int = 0):
    """GP of log(y): Matern 5/2 (ARD) + white noise, normalised; returns (gp, roughness relative sd)."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    kernel = ConstantKernel(1.0) * Matern(np.ones(z.shape[1]), (1e-2, 1e2), nu=2.5) + WhiteKernel(1e-3, (1e-8, 1))
    g = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=3, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g.fit(z, np.log(y))
    # normalize_y scales the targets by their sd: the white level is in those units
    rough = math.sqrt(g.kernel_.k2.noise_level) * float(np.std(np.log(y)))
    return g, rough


def cv_error(g, z: np.ndarray, y: np.ndarray, folds: int = 10) -> float:
    """sd of the relative error of ``g``'s kernel (hyper-parameters fixed) over ``folds`` folds."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.model_selection import cross_val_predict

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pred = cross_val_predict(GaussianProcessRegressor(g.kernel_, normalize_y=True, optimizer=None),
                                 z, np.log(y), cv=min(folds, len(y)))
    return float(np.std(np.exp(pred) / y - 1.0))


def p_in_band(tol_rel: float, rough: float) -> float:
    """P(|N(0, rough)| <= tol_rel): a run at a point whose smooth value is exactly the target."""
    return 1.0 if rough <= 0 else float(2.0 * stats.norm.cdf(tol_rel / rough) - 1.0)


def hit_rate(mean: np.ndarray, target: float, tol: float, rough: float) -> float:
    """Mean over points of P(|mean (1 + rough e) - target| <= tol), e ~ N(0, 1): the chance that a
    run at a uniformly drawn point lands in the band (the plain indicator when ``rough`` is 0)."""
    mean = np.asarray(mean, float)
    if rough <= 0:
        return float(np.mean(np.abs(mean - target) <= tol))
    hi = ((target + tol) / mean - 1.0) / rough
    lo = ((target - tol) / mean - 1.0) / rough
    return float(np.mean(stats.norm.cdf(hi) - stats.norm.cdf(lo)))


class Emulator:
    """The GP mean with a deterministic roughness: the same coded point gives the same value."""

    def __init__(self, g, rough: float):
        self.g, self.rough = g, rough

    def __call__(self, z: np.ndarray) -> float:
        z = np.round(np.asarray(z, float), ROUND_CODED)
        h = int(hashlib.sha256(z.tobytes()).hexdigest()[:8], 16)
        e = np.random.default_rng(h).standard_normal()
        return float(np.exp(self.g.predict(z[None])[0]) * (1.0 + self.rough * e))


def first_hit(f, k: int, n0: int, design: int, target: float, tol: float, p_stop: float = 0.9) -> int | None:
    """The run (1-based) at which the adaptive loop (start of ``n0`` points from start design
    ``design``, then surrogate steps with the scenario's ``p_stop``) first lands within
    ``BAND_INSIDE * tol``; None within MAX_RUNS."""
    zs = list(np.round(gp.start_design(k, n0, design), ROUND_CODED))
    ys = [f(z) for z in zs]
    for step in range(1, MAX_RUNS + 1):
        hit = next((i + 1 for i, v in enumerate(ys) if abs(v - target) <= BAND_INSIDE * tol), None)
        if hit is not None or len(ys) >= MAX_RUNS:
            return hit
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sur = gp.fit_surrogate(np.array(zs), np.array(ys), None, 0.0, seed=design)
            nxt = gp.next_point(sur, target, tol, p_stop, seed=design + step, min_distance=MIN_DISTANCE)
        zs.append(np.round(nxt.z, ROUND_CODED))
        ys.append(f(zs[-1]))
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("roots", nargs="+", type=Path, help="run roots (folders holding bend-* run folders)")
    ap.add_argument("--scenario", default="quick-flexible")
    ap.add_argument("--tolerance", type=float, default=1.0, help="band half-width, percent of the target")
    ap.add_argument("--simulate", default="", metavar="N0[,N0...]", help="start sizes to simulate")
    ap.add_argument("--designs", default="1-10", metavar="FIRST-LAST")
    ap.add_argument("--samples", type=int, default=200_000, help="uniform points for the box's hit fraction")
    a = ap.parse_args(argv)
    sc = scenario.load(a.scenario)
    z, y = read_runs(a.roots, sc)
    if len(y) < 3 * sc.box.k:
        sys.exit(f"{', '.join(map(str, a.roots))}: {len(y)} distinct {sc.test} runs of {sc.name}'s box; "
                 f"the emulator needs at least {3 * sc.box.k}")
    target, tol = sc.target.value, abs(sc.target.value) * a.tolerance / 100.0
    g, rough = fit_emulator(z, y)
    u = np.random.default_rng(1).uniform(-1, 1, (a.samples, sc.box.k))
    rate = hit_rate(np.exp(g.predict(u)), target, tol, rough)
    print(f"{sc.name}: {len(y)} distinct runs of {sc.target.response}; GP of log: {g.kernel_}")
    print(f"  roughness (white-noise term) {100 * rough:.2f} % of the response; 10-fold CV error sd "
          f"{100 * cv_error(g, z, y):.2f} %")
    print(f"  a run at a uniform point of the box lands in {target:g} +- {a.tolerance:g} % with P {100 * rate:.2f} %"
          + (f" -> random search's median runs to a first hit ~{math.log(2) / rate:.0f}" if rate > 0 else ""))
    print(f"  P(in band | exact mean) = {p_in_band(a.tolerance / 100.0, rough):.2f} per run")
    if a.simulate:
        lo, hi = (int(v) for v in a.designs.split("-"))
        f = Emulator(g, rough)
        for n0 in (int(v) for v in a.simulate.split(",")):
            hits = [first_hit(f, sc.box.k, n0, d, target, tol, sc.calibration.adaptive_p_stop)
                    for d in range(lo, hi + 1)]
            arr = np.array([h or 99 for h in hits])
            print(f"  adaptive on the emulator, start of {n0}: first hit per design {arr.tolist()}; median "
                  f"{np.median(arr):g}, within 6 runs {np.mean(arr <= 6):.0%}, within 7 {np.mean(arr <= 7):.0%}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
