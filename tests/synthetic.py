"""Synthetic heaps of known slope for testing the repose reducers."""
from __future__ import annotations

import numpy as np
import pandas as pd


def cone_heap(angle_deg: float, base_radius: float = 0.06, d: float = 1.6e-3, seed: int = 0,
              centre: tuple[float, float] = (0.0, 0.0), jitter: float = 0.15) -> pd.DataFrame:
    """Spheres of diameter ``d`` on a jittered cubic lattice filling a cone of slope ``angle_deg``.

    The cone's surface is ``z = h0 - tan(a) r`` with ``h0 = tan(a) base_radius``; every sphere
    lies completely below it and above the floor.
    """
    rng = np.random.default_rng(seed)
    t = np.tan(np.radians(angle_deg))
    h0 = t * base_radius
    g = np.arange(-base_radius, base_radius + d, d)
    zg = np.arange(d / 2, h0 + d, d)
    X, Y, Z = np.meshgrid(g, g, zg, indexing="ij")
    X = X + rng.uniform(-jitter, jitter, X.shape) * d
    Y = Y + rng.uniform(-jitter, jitter, Y.shape) * d
    r = np.hypot(X, Y)
    # the sphere's top point must stay below the cone surface measured along the normal
    keep = (Z + (d / 2) / np.cos(np.arctan(t)) <= h0 - t * r) & (Z >= d / 2)
    x, y, z = X[keep] + centre[0], Y[keep] + centre[1], Z[keep]
    return pd.DataFrame({"id": np.arange(1, len(x) + 1), "type": 1, "x": x, "y": y, "z": z,
                         "radius": np.full(len(x), d / 2)})
