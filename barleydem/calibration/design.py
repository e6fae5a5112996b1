"""Designs of the emulator method: single runs spread over the box, in packing blocks.

First wave: one optimised Latin hypercube (``scipy.stats.qmc``, centred discrepancy) of
``packings x per_packing`` points over the coded box, dealt to the packings in the order of its
first factor (packing b takes ranks b, b + B, b + 2B, ...), so every packing spans that factor's
range and the packing effect is not confounded with it.  Later waves: points inside the region
left, each the farthest from every point run so far (maximin), dealt to the packings alike.
Points are rounded to :data:`ROUND_CODED` decimals so that a resumed campaign meets the same run ids.
"""
from __future__ import annotations

import numpy as np

from .emulator import spread_points

__all__ = ["ROUND_CODED", "first_wave", "next_wave", "deal"]

#: decimals of the coded points run (a float's last bits must not change a run id on resume)
ROUND_CODED = 4


def deal(z: np.ndarray, packings: int) -> list[np.ndarray]:
    """Split ``z`` into ``packings`` blocks: sorted by the first factor, dealt round-robin."""
    order = np.argsort(z[:, 0], kind="stable")
    return [np.round(z[order[b::packings]], ROUND_CODED) for b in range(packings)]


def first_wave(k: int, packings: int, per_packing: int, seed: int) -> list[np.ndarray]:
    """The first wave's coded points, one array per packing block."""
    from scipy.stats import qmc

    n = packings * per_packing
    z = 2 * qmc.LatinHypercube(d=k, optimization="random-cd", seed=seed).random(n) - 1
    return deal(z, packings)


def next_wave(inside: np.ndarray, run: np.ndarray, packings: int, per_packing: int) -> list[np.ndarray]:
    """A later wave: ``packings x per_packing`` points of ``inside`` (the region's candidates), spread
    away from the points ``run``; fewer when the region has fewer candidates."""
    z = spread_points(inside, run, packings * per_packing)
    blocks = [b for b in deal(z, packings) if len(b)]
    # two identical points in one block would get two packings (the store's rule for repeated points)
    return [np.unique(b, axis=0) for b in blocks]
