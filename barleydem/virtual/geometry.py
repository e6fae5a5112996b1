"""Geometry for the repose test: the lifting tube (STL) and sphere-chain stem templates."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def tube_mesh(radius: float, z0: float, z1: float, nseg: int = 72, nz: int = 1
              ) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated open cylinder (no caps) about the z axis.

    The vertices lie on the circumscribed circle ``radius / cos(pi/nseg)`` so that the
    flat facets sit exactly at ``radius`` from the axis (the inner wall particles see).
    The height may be split into ``nz`` rings; one ring (long thin facets) is the default
    because it is the fastest: rings as tall as a facet is wide about doubled the engine
    CPU time of a small run (docs/measurements.md, "the tube mesh").

    Returns
    -------
    points : ((nz+1)*nseg, 3) array
    triangles : (2*nseg*nz, 3) int array
    """
    if not (radius > 0 and z1 > z0 and nseg >= 8):
        raise ValueError(f"bad tube: radius={radius}, z0={z0}, z1={z1}, nseg={nseg}")
    rv = radius / np.cos(np.pi / nseg)
    if nz < 1:
        raise ValueError(f"bad tube: nz={nz}")
    th = np.linspace(0.0, 2 * np.pi, nseg, endpoint=False)
    ring = np.c_[rv * np.cos(th), rv * np.sin(th)]
    zs = np.linspace(z0, z1, nz + 1)
    pts = np.vstack([np.c_[ring, np.full(nseg, z)] for z in zs])
    i = np.arange(nseg)
    j = (i + 1) % nseg
    tri = np.vstack([np.vstack([np.c_[i, j, j + nseg], np.c_[i, j + nseg, i + nseg]]) + k * nseg
                     for k in range(nz)])
    return pts, tri


def write_tube_stl(path: Path | str, radius: float, z0: float, z1: float, nseg: int = 72,
                   nz: int = 1) -> None:
    """Write the tube as an ASCII STL (LIGGGHTS reads ASCII STL)."""
    import meshio

    pts, tri = tube_mesh(radius, z0, z1, nseg, nz)
    meshio.write_points_cells(str(path), pts, [("triangle", tri)], file_format="stl", binary=False)


def stem_centres(length: float, diameter: float, spacing: float, curvature_radius: float = 0.0) -> np.ndarray:
    """Sphere centres of a stem of tip-to-tip ``length`` made of spheres ``diameter``.

    The centres are evenly spaced along the centre line at (about) ``spacing``, with the
    end spheres' outer surfaces exactly ``length`` apart.  ``curvature_radius`` > 0 bends
    the centre line into a circular arc in the x-y plane (a switch for curved stems);
    0 gives a straight stem along x.  The centroid is at the origin.
    """
    if not (length > diameter > 0 and spacing > 0):
        raise ValueError(f"bad stem: length={length}, diameter={diameter}, spacing={spacing}")
    n = int(round((length - diameter) / spacing)) + 1
    s = np.linspace(-(length - diameter) / 2, (length - diameter) / 2, n)
    if curvature_radius <= 0:
        p = np.c_[s, np.zeros(n), np.zeros(n)]
    else:
        th = s / curvature_radius
        p = np.c_[curvature_radius * np.sin(th), curvature_radius * np.cos(th), np.zeros(n)]
    return p - p.mean(axis=0)


def write_stem(path: Path | str, centres: np.ndarray, diameter: float) -> int:
    """Write a multisphere template file (``x y z r`` per line); return the sphere count."""
    r = np.full(len(centres), diameter / 2)
    np.savetxt(path, np.c_[centres, r], fmt="%.9e")
    return len(centres)


def primes(rng: np.random.Generator, k: int, lo: int = 10_007, hi: int = 2_000_000_000) -> list[int]:
    """``k`` distinct random primes in [lo, hi) (LIGGGHTS seeds must be primes > 10000)."""
    out: list[int] = []
    while len(out) < k:
        n = int(rng.integers(lo, hi)) | 1
        while not _is_prime(n):
            n += 2
        if n not in out:
            out.append(n)
    return out


def _is_prime(n: int) -> bool:
    if n < 2:
        return False
    for p in (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37):
        if n % p == 0:
            return n == p
    d, s = n - 1, 0
    while d % 2 == 0:
        d //= 2
        s += 1
    for a in (2, 3, 5, 7, 11, 13, 17):  # deterministic for n < 3.4e14
        x = pow(a, d, n)
        if x in (1, n - 1):
            continue
        for _ in range(s - 1):
            x = x * x % n
            if x == n - 1:
                break
        else:
            return False
    return True
