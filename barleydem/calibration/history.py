"""History matching: which parameter sets the physical data do not rule out.

For each response r with physical mean z_r (of n_r repeats, sd s_r) and emulator mean E_r[f](x):

    I_r(x) = |z_r - E_r[f](x)| / sqrt(Var_r[f](x) + s_r^2 / n_r + Var_md,r)

with ``Var_r[f]`` the emulator's variance of its mean, ``s_r^2 / n_r`` the physical mean's
sampling variance and ``Var_md,r`` the stated model discrepancy (``discrepancy_percent`` of
|z_r|, as an sd: what the model may miss the test by at its best parameters).  A point is ruled
out when the combined implausibility is at or above ``cutoff`` (3: Pukelsheim's three-sigma rule
holds any unimodal distribution to 95 %).  Combined: the largest I_r for one or two responses,
the second largest for three or more (one response may miss by chance; with two, the second
largest would let either one alone decide nothing).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["Target", "candidates", "implausibility", "combine", "Region", "match", "in_bands"]


@dataclass(frozen=True)
class Target:
    """One physical response: its mean, the sd of its repeats and their number."""

    response: str
    value: float
    sd: float
    n: int
    source: str = ""

    @property
    def var_mean(self) -> float:
        return self.sd ** 2 / max(self.n, 1)

    def to_dict(self) -> dict[str, Any]:
        return {"response": self.response, "value": self.value, "sd": self.sd, "n": self.n, "source": self.source}


def candidates(k: int, seed: int, extra: Sequence = ()) -> np.ndarray:
    """Points where the implausibility is evaluated: a scrambled Sobol' set over [-1, 1]^k
    (2^12 points up to 3 factors, 2^14 above), the box centre and ``extra`` (the design points)."""
    from scipy.stats import qmc

    m = 12 if k <= 3 else 14
    z = 2 * qmc.Sobol(k, scramble=True, seed=seed).random_base2(m) - 1
    parts = [np.zeros((1, k)), z] + ([np.asarray(extra, float).reshape(-1, k)] if len(extra) else [])
    return np.vstack(parts)


def implausibility(emulators: Mapping[str, Any], targets: Sequence[Target], z: np.ndarray,
                   discrepancy_percent: float) -> np.ndarray:
    """I_r at every point of ``z``: shape (n_points, n_targets), in the order of ``targets``."""
    cols = []
    for t in targets:
        em = emulators[t.response]
        var_md = (discrepancy_percent / 100.0 * abs(t.value)) ** 2
        cols.append(np.abs(t.value - em.mean(z)) / np.sqrt(em.var_mean(z) + t.var_mean + var_md))
    return np.column_stack(cols)


def combine(i_r: np.ndarray) -> np.ndarray:
    """The combined implausibility (module docstring): max for 1-2 responses, second largest for 3+."""
    i_r = np.atleast_2d(i_r)
    if i_r.shape[1] < 3:
        return i_r.max(axis=1)
    return np.sort(i_r, axis=1)[:, -2]


@dataclass
class Region:
    """The non-implausible region over the candidate points."""

    z: np.ndarray                 # candidates (coded)
    i_r: np.ndarray               # per-response implausibility
    i: np.ndarray                 # combined
    cutoff: float
    responses: list[str]

    @property
    def inside(self) -> np.ndarray:
        return self.i < self.cutoff

    @property
    def empty(self) -> bool:
        return not bool(self.inside.any())

    def nearest_centre(self, among: np.ndarray | None = None) -> np.ndarray:
        """The point of the region nearest the box centre (coded); with ``among`` (a mask over the
        candidates), of the region's points that ``among`` keeps."""
        keep = self.inside if among is None else self.inside & among
        zin = self.z[keep]
        return zin[int(np.argmin(np.linalg.norm(zin, axis=1)))]

    def closest(self) -> dict[str, Any]:
        """The least implausible point and the response that rules it out (the largest I_r there)."""
        j = int(np.argmin(self.i))
        r = int(np.argmax(self.i_r[j]))
        return {"coded": [float(v) for v in self.z[j]], "implausibility": float(self.i[j]),
                "per_response": {n: float(v) for n, v in zip(self.responses, self.i_r[j])},
                "ruled_out_by": self.responses[r]}

    def ranges(self, box) -> dict[str, list[float]]:
        """Per factor: the natural range of the region's points (None-free: only for a non-empty region)."""
        zin = self.z[self.inside]
        lo, hi = box.to_natural(zin.min(axis=0)), box.to_natural(zin.max(axis=0))
        return {n: [float(a), float(b)] for n, a, b in zip(box.names, lo, hi)}

    def summary(self, box) -> dict[str, Any]:
        out: dict[str, Any] = {"cutoff": self.cutoff, "candidates": int(len(self.z)),
                               "fraction": float(self.inside.mean()), "empty": self.empty,
                               "closest": self.closest(), "combined": ("largest" if self.i_r.shape[1] < 3
                                                                       else "second largest")}
        if not self.empty:
            out["ranges"] = self.ranges(box)
            per = {n: float(np.mean(self.i_r[:, c] < self.cutoff)) for c, n in enumerate(self.responses)}
            out["fraction_per_response"] = per
        return out


def match(emulators: Mapping[str, Any], targets: Sequence[Target], z: np.ndarray, discrepancy_percent: float,
          cutoff: float) -> Region:
    """The region of ``z`` that the targets do not rule out."""
    i_r = implausibility(emulators, targets, z, discrepancy_percent)
    return Region(np.asarray(z, float), i_r, combine(i_r), float(cutoff), [t.response for t in targets])


def in_bands(emulators: Mapping[str, Any], targets: Sequence[Target], z: np.ndarray) -> np.ndarray:
    """Points where every emulator's mean lies inside its target's band (value +- sd of the repeats)."""
    ok = np.ones(len(z), bool)
    for t in targets:
        ok &= np.abs(emulators[t.response].mean(z) - t.value) <= t.sd
    return ok


def implausibility_at(emulators: Mapping[str, Any], targets: Sequence[Target], z, discrepancy_percent: float) -> float:
    """The combined implausibility at one coded point (for scoring a twin's truth)."""
    return float(combine(implausibility(emulators, targets, np.atleast_2d(np.asarray(z, float)),
                                        discrepancy_percent))[0])


def finite(x: float | None) -> float | None:
    """``x`` when finite, else None (strict JSON)."""
    return None if x is None or not math.isfinite(float(x)) else float(x)
