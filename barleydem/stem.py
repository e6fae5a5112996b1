"""A bonded-particle stem: sphere lattice, bond list, LAMMPS data file, lattice stiffness.

Geometry (SI units, stem axis = x, centred at x = 0, axis at y = z = 0):

``hollow`` (default, the study's model)
    Staggered rings of ``n`` spheres of diameter ``d`` whose outer surface touches the stem's
    outer diameter ``D`` (ring radius ``Rc = D/2 - d/2``); every other ring is turned by
    ``pi/n``.  The ring pitch is chosen so that a sphere touches its two nearest spheres of
    the next ring: ``p = sqrt(d^2 - c^2)`` with ``c = 2 Rc sin(pi/(2n))`` the in-plane offset
    of the staggered neighbour.  ``n`` (auto) is the smallest count >= 3 whose in-ring
    spacing ``2 Rc sin(pi/n)`` does not exceed ``d``.  For D = 1.8 mm, d = 1 mm: n = 3,
    Rc = 0.4 mm, p = 0.9165 mm.
``solid``
    The same outer rings plus concentric inner rings (radius ``Rc - k d``) while they fit,
    and a central chain of spheres on the axis at every ring position.

Initial bow (``bow``, ``bow_span``): the straight lattice is bent onto a circular arc in
the x-z plane whose centre line rises by ``bow`` at x = 0 above its points at arc length
``+-bow_span/2`` (the supports); negative = sagging.  Sections stay normal to the centre
line (a rigid-section bend: ring spacing and the neutral axis keep their length), and the
bond list is that of the straight lattice, so the bowed stem is stress-free in its bowed
shape (LAMMPS ``bpm/rotational`` takes the reference state of every bond at set-up).

Bonds join every pair of sphere centres closer than ``bond_cutoff * d`` in the unperturbed
lattice (a k-d tree query, so the bond list is known, counted and written to the data
file; LAMMPS's ``create_bonds`` is not needed).

Lattice stiffness: :func:`lattice_bending_stiffness` solves the linear-elastic bond network
(the small-strain limit of ``bond_style bpm/rotational``: normal, shear, bending and twist
springs per bond) under pure bending and returns the effective ``E I`` of the bonded
section; :func:`affine_bending_stiffness` is the closed-form affine (Voigt, upper-bound)
estimate.  Both feed the beam-theory check ``48 E I / L^3`` of the three-point bend test.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # imported where it is used, so that the CLI starts without it
    from scipy import sparse


class StemError(ValueError):
    """The requested stem geometry cannot be built."""


@dataclass(frozen=True)
class Stem:
    """A bonded sphere stem.

    Attributes
    ----------
    positions : (n, 3) array, m
    diameter : float, m (sphere diameter)
    bonds : (m, 2) int array of 0-based atom indices, i < j
    pitch : float, m (ring pitch along the axis)
    ring_x : (k,) array, m (axial position of every ring)
    spheres_per_ring : int (outer ring)
    section : str ("hollow" | "solid")
    """

    positions: np.ndarray
    diameter: float
    bonds: np.ndarray
    pitch: float
    ring_x: np.ndarray
    spheres_per_ring: int
    section: str

    @property
    def n_atoms(self) -> int:
        return int(len(self.positions))

    @property
    def n_bonds(self) -> int:
        return int(len(self.bonds))

    def bonds_per_atom(self) -> np.ndarray:
        """Number of bonds of every atom."""
        return np.bincount(self.bonds.ravel(), minlength=self.n_atoms)

    def surface_z(self) -> tuple[float, float]:
        """(lowest, highest) z of the sphere surfaces."""
        z = self.positions[:, 2]
        return float(z.min() - 0.5 * self.diameter), float(z.max() + 0.5 * self.diameter)

    def bond_lengths(self) -> np.ndarray:
        """Reference length of every bond (m)."""
        d = self.positions[self.bonds[:, 1]] - self.positions[self.bonds[:, 0]]
        return np.linalg.norm(d, axis=1)


def auto_ring_count(ring_radius: float, d: float) -> int:
    """Smallest sphere count >= 3 whose in-ring spacing does not exceed ``d``."""
    if ring_radius <= 0:
        return 1
    s = d / (2.0 * ring_radius)
    if s >= 1.0:
        return 3
    return max(3, math.ceil(math.pi / math.asin(s) - 1e-9))


def make_stem(length: float, outer_diameter: float, d: float, section: str = "hollow",
              spheres_per_ring: int = 0, bond_cutoff: float = 1.05, jitter: float = 0.0,
              rng: np.random.Generator | None = None, bow: float = 0.0, bow_span: float = 0.0) -> Stem:
    """Build a bonded stem.

    Parameters
    ----------
    length, outer_diameter, d : float
        Stem length, stem outer diameter and sphere diameter (m).
    section : {"hollow", "solid"}
    spheres_per_ring : int
        Spheres in the outer ring; 0 chooses :func:`auto_ring_count`.
    bond_cutoff : float
        Bond every pair closer than ``bond_cutoff * d``.
    jitter : float
        Standard deviation (m) of a random displacement of every sphere (after the bonds
        are found, so the topology does not depend on the seed); 0 = a perfect lattice.
    rng : numpy Generator, needed when ``jitter > 0``.
    bow, bow_span : float
        Mid-span rise (m, negative = sag) of the centre line over the chord of length
        ``bow_span`` (see the module docstring); 0 = straight.  ``|bow|`` must not exceed
        ``bow_span / 4`` (a half circle at most ``bow_span / 2``; beyond a quarter the arc
        is no longer a bow of a stem on two supports).

    Raises
    ------
    StemError
        Impossible geometry (sphere wider than the stem, stem shorter than a ring pitch,
        or a lattice that leaves spheres unbonded).
    """
    from scipy.spatial import cKDTree

    if section not in ("hollow", "solid"):
        raise StemError(f"section must be 'hollow' or 'solid', got {section!r}")
    rc = 0.5 * outer_diameter - 0.5 * d
    if rc < 0:
        raise StemError(f"sphere diameter {d} exceeds the stem diameter {outer_diameter}")
    n = spheres_per_ring or auto_ring_count(rc, d)
    if rc == 0:
        n = 1
    stagger = 2.0 * rc * math.sin(math.pi / (2 * n)) if n > 1 else 0.0
    if stagger >= d:
        raise StemError(f"{n} spheres per ring are too few: neighbouring rings would not touch")
    pitch = math.sqrt(max(d * d - stagger * stagger, (0.5 * d) ** 2))
    n_rings = int(round((length - d) / pitch)) + 1
    if n_rings < 2:
        raise StemError(f"stem length {length} is shorter than two rings")
    ring_x = (np.arange(n_rings) - 0.5 * (n_rings - 1)) * pitch
    # (radius, count) of every ring layer of the cross-section
    layers = [(rc, n)]
    if section == "solid" and rc > 0:
        r = rc - d
        while r >= 0.5 * d:
            layers.append((r, auto_ring_count(r, d)))
            r -= d
        layers.append((0.0, 1))
    pts = []
    for k, x in enumerate(ring_x):
        for r, m in layers:
            if r == 0.0:
                pts.append((x, 0.0, 0.0))
                continue
            ph = (math.pi / m) * (k % 2)
            t = ph + 2.0 * math.pi * np.arange(m) / m
            pts.extend(zip(np.full(m, x), r * np.cos(t), r * np.sin(t)))
    pos = np.asarray(pts, dtype=float)
    pos[np.abs(pos) < 1e-15] = 0.0
    pairs = cKDTree(pos).query_pairs(bond_cutoff * d, output_type="ndarray")
    bonds = np.sort(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), axis=1)
    bonds = bonds[np.lexsort((bonds[:, 1], bonds[:, 0]))]
    if np.any(np.bincount(bonds.ravel(), minlength=len(pos)) == 0):
        raise StemError("some spheres have no bond: raise bond_cutoff or change the lattice")
    if bow != 0.0:
        pos = bow_positions(pos, bow, bow_span)
    if jitter > 0:
        if rng is None:
            raise StemError("jitter needs a random generator")
        pos = pos + rng.normal(0.0, jitter, pos.shape)
    return Stem(pos, float(d), bonds, float(pitch), ring_x, int(n), section)


def bow_curvature(bow: float, span: float) -> float:
    """Signed curvature k (1/m) of the arc whose centre line rises ``bow`` over arc length ``+-span/2``.

    Solves ``bow = (1 - cos(k span / 2)) / k`` (positive k: upward bow, centre of curvature
    below); small bows give ``k ~ 8 bow / span^2``.
    """
    from scipy import optimize

    if bow == 0.0:
        return 0.0
    if span <= 0 or abs(bow) > 0.25 * span:
        raise StemError(f"bow {bow} must satisfy |bow| <= span/4 with span > 0 (span {span})")
    h = 0.5 * span
    b = abs(bow)
    # (1 - cos(k h)) / k rises monotonically from 0 to 2h/pi on (0, pi/h], which brackets |bow| <= h/2
    k = optimize.brentq(lambda q: (1.0 - math.cos(q * h)) / q - b, 1e-12 / h, (math.pi - 1e-9) / h, xtol=1e-15)
    return math.copysign(k, bow)


def bow_positions(pos: np.ndarray, bow: float, span: float) -> np.ndarray:
    """Positions of a straight stem (axis x, centre x = 0) bent onto the arc of :func:`bow_curvature`.

    A point at axial coordinate x and height z above the axis goes to
    ``X = (1/k + z) sin(k x)``, ``Z = (1/k + z) cos(k x) - 1/k + bow``: the centre line
    (z = 0) keeps its length, sections stay normal to it, and the axis point at x = 0
    moves to height ``bow``.
    """
    k = bow_curvature(bow, span)
    if k == 0.0:
        return pos.copy()
    x, z = pos[:, 0], pos[:, 2]
    rho = 1.0 / k + z
    out = pos.copy()
    out[:, 0] = rho * np.sin(k * x)
    out[:, 2] = rho * np.cos(k * x) - 1.0 / k + bow
    return out


def write_data(path: Path | str, stem: Stem, density: float, pad: float) -> None:
    """Write a LAMMPS ``read_data`` file (``atom_style bpm/sphere``) with the bond list.

    Atoms lines are ``id type molecule diameter density x y z``; one atom type, one bond type.
    ``pad`` is added around the stem on every side of the (shrink-wrapped) box.
    """
    lo = [float(v) for v in stem.positions.min(axis=0) - pad]
    hi = [float(v) for v in stem.positions.max(axis=0) + pad]
    lines = [f"# barleydem bonded stem: {stem.section}, {stem.n_atoms} spheres, {stem.n_bonds} bonds, "
             f"d={stem.diameter!r} m, pitch={stem.pitch!r} m, {stem.spheres_per_ring} per ring", "",
             f"{stem.n_atoms} atoms", "1 atom types", f"{stem.n_bonds} bonds", "1 bond types", "",
             f"{lo[0]!r} {hi[0]!r} xlo xhi", f"{lo[1]!r} {hi[1]!r} ylo yhi", f"{lo[2]!r} {hi[2]!r} zlo zhi",
             "", "Atoms # bpm/sphere", ""]
    ids = np.arange(1, stem.n_atoms + 1)
    lines += [f"{i} 1 1 {stem.diameter!r} {float(density)!r} {x!r} {y!r} {z!r}"
              for i, (x, y, z) in zip(ids, stem.positions.tolist())]
    lines += ["", "Bonds", ""]
    lines += [f"{k} 1 {a + 1} {b + 1}" for k, (a, b) in enumerate(stem.bonds, 1)]
    Path(path).write_text("\n".join(lines) + "\n")


# ---------------------------------------------------------------------------------------
# Linear elasticity of the bond lattice
# ---------------------------------------------------------------------------------------

def _cross_matrix(n: np.ndarray) -> np.ndarray:
    """[n]x with [n]x v = n x v."""
    return np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])


def bond_stiffness_matrix(vec: np.ndarray, kr: float, ks: float, kb: float, kt: float) -> np.ndarray:
    """12 x 12 stiffness of one bond (DOFs: u_i, theta_i, u_j, theta_j) in small strain.

    Normal stretch ``n.(u_j - u_i)`` (k_r); shear of the bond's mid-point
    ``P (u_j - u_i) + (l/2) [n]x (theta_i + theta_j)`` with ``P = 1 - n n`` (k_s);
    bending ``P (theta_j - theta_i)`` (k_b); twist ``n.(theta_j - theta_i)`` (k_t).
    This is the linearised parallel bond of Potyondy & Cundall, which LAMMPS's
    ``bpm/rotational`` (Wang 2009) reduces to for small rotations.
    """
    length = float(np.linalg.norm(vec))
    n = vec / length
    P = np.eye(3) - np.outer(n, n)
    nx = _cross_matrix(n)
    Z = np.zeros((3, 3))
    Bn = np.concatenate([-n, np.zeros(3), n, np.zeros(3)])[None, :]
    Bs = np.hstack([-P, 0.5 * length * nx, P, 0.5 * length * nx])
    Bb = np.hstack([Z, -P, Z, P])
    Bt = np.concatenate([np.zeros(3), -n, np.zeros(3), n])[None, :]
    return kr * Bn.T @ Bn + ks * Bs.T @ Bs + kb * Bb.T @ Bb + kt * Bt.T @ Bt


def assemble(stem: Stem, kr: float, ks: float, kb: float, kt: float) -> sparse.csr_matrix:
    """Global stiffness matrix (6 DOFs per sphere) of the bond lattice."""
    from scipy import sparse

    pos = stem.positions
    rows, cols, vals = [], [], []
    for a, b in stem.bonds:
        ke = bond_stiffness_matrix(pos[b] - pos[a], kr, ks, kb, kt)
        dofs = np.concatenate([6 * a + np.arange(6), 6 * b + np.arange(6)])
        rows.append(np.repeat(dofs, 12))
        cols.append(np.tile(dofs, 12))
        vals.append(ke.ravel())
    ndof = 6 * stem.n_atoms
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(ndof, ndof))


def affine_bending_stiffness(stem: Stem, kr: float, ks: float, kb: float, kt: float) -> float:
    """Affine (upper-bound) effective E I of the bonded section for bending about y.

    Under a uniform curvature kappa every bond of axial extent dx at mean height z stretches by
    ``kappa z dx^2 / l``, shears by ``kappa z dx sqrt(l^2 - dx^2) / l`` and turns by
    ``kappa dx`` (bending part ``sqrt(1 - n_y^2)``, twist part ``n_y``); the energy per unit
    length equals ``EI kappa^2 / 2``.  Non-affine relaxation of the lattice lowers the true
    value (see :func:`lattice_bending_stiffness`).
    """
    p = stem.positions
    v = p[stem.bonds[:, 1]] - p[stem.bonds[:, 0]]
    zbar = 0.5 * (p[stem.bonds[:, 1], 2] + p[stem.bonds[:, 0], 2])
    zbar = zbar - np.average(p[:, 2])
    length = np.linalg.norm(v, axis=1)
    dx, ny = v[:, 0], v[:, 1] / length
    e = (kr * zbar ** 2 * dx ** 4 / length ** 2 + ks * zbar ** 2 * dx ** 2 * (length ** 2 - dx ** 2) / length ** 2
         + dx ** 2 * (kb * (1 - ny ** 2) + kt * ny ** 2))
    extent = stem.ring_x[-1] - stem.ring_x[0]
    # bonds fully inside the stem span (n_rings - 1) pitches: normalise by that length
    return float(e.sum() / extent)


def pure_bending(stem: Stem, kr: float, ks: float, kb: float, kt: float, kappa: float = 1.0
                 ) -> tuple[float, np.ndarray, np.ndarray]:
    """Linear solve of the bond lattice under pure bending about y (curvature ``kappa``).

    The spheres of the two end rings are given the rigid-section motion of curvature kappa
    (u_x = kappa x z, u_z = -kappa x^2/2, theta_y = kappa x); every other sphere relaxes
    (K u = 0 on the free DOFs).  E I is taken from the strain energy of the bonds in the
    middle half of the stem (away from the imposed ends), counted per whole ring pitch (a
    bond belongs to the lower of its rings): ``E I = 2 U_mid / (kappa^2 L_mid)``.

    Returns
    -------
    (EI, u, mid) : float, (6 n,) displacement/rotation vector, bool mask of the middle-half bonds
    """
    from scipy.sparse import linalg as splinalg

    K = assemble(stem, kr, ks, kb, kt)
    pos = stem.positions
    x, z = pos[:, 0], pos[:, 2] - np.average(pos[:, 2])
    ring_tol = 0.25 * stem.pitch
    ends = (np.abs(x - stem.ring_x[0]) < ring_tol) | (np.abs(x - stem.ring_x[-1]) < ring_tol)
    u = np.zeros(6 * stem.n_atoms)
    u[0::6] = kappa * x * z
    u[2::6] = -0.5 * kappa * x ** 2
    u[4::6] = kappa * x
    fixed = np.repeat(ends, 6)
    free = ~fixed
    Kff = K[free][:, free].tocsc()
    u[free] = splinalg.spsolve(Kff, -K[free][:, fixed] @ u[fixed])
    # every bond belongs to the lower of its two rings; the middle 2m rings hold 2m periods
    ring = np.rint((x - stem.ring_x[0]) / stem.pitch).astype(int)
    low = np.minimum(ring[stem.bonds[:, 0]], ring[stem.bonds[:, 1]])
    n_rings = len(stem.ring_x)
    m = max(1, (n_rings - 1) // 4)
    k0 = (n_rings - 1) // 2 - m
    mid = (low >= k0) & (low < k0 + 2 * m)
    energy = 0.0
    for (a, b) in stem.bonds[mid]:
        ke = bond_stiffness_matrix(pos[b] - pos[a], kr, ks, kb, kt)
        ue = np.concatenate([u[6 * a:6 * a + 6], u[6 * b:6 * b + 6]])
        energy += 0.5 * ue @ ke @ ue
    return float(2.0 * energy / (kappa ** 2 * 2 * m * stem.pitch)), u, mid


def lattice_bending_stiffness(stem: Stem, kr: float, ks: float, kb: float, kt: float) -> float:
    """Effective E I of the bonded section from a linear solve of the lattice (:func:`pure_bending`)."""
    return pure_bending(stem, kr, ks, kb, kt)[0]


def bond_loads(stem: Stem, u: np.ndarray, kr: float, ks: float, kb: float, kt: float) -> dict[str, np.ndarray]:
    """Per-bond loads of a small displacement field ``u`` (6 DOFs per sphere).

    Returns ``Fr`` (normal force, tension positive), ``Fs`` (shear force magnitude),
    ``Tb`` (bending torque magnitude) and ``Tt`` (twisting torque magnitude), as in the
    linearised bond of :func:`bond_stiffness_matrix`.
    """
    pos = stem.positions
    out = {k: np.zeros(stem.n_bonds) for k in ("Fr", "Fs", "Tb", "Tt")}
    for m, (a, b) in enumerate(stem.bonds):
        vec = pos[b] - pos[a]
        length = float(np.linalg.norm(vec))
        n = vec / length
        P = np.eye(3) - np.outer(n, n)
        du = u[6 * b:6 * b + 3] - u[6 * a:6 * a + 3]
        ti, tj = u[6 * a + 3:6 * a + 6], u[6 * b + 3:6 * b + 6]
        shear = P @ du + 0.5 * length * np.cross(n, ti + tj)
        dth = tj - ti
        out["Fr"][m] = kr * float(n @ du)
        out["Fs"][m] = ks * float(np.linalg.norm(shear))
        out["Tb"][m] = kb * float(np.linalg.norm(P @ dth))
        out["Tt"][m] = kt * abs(float(n @ dth))
    return out


def three_point_stiffness(ei: float, span: float) -> float:
    """Euler-Bernoulli mid-span stiffness of a simply supported beam, 48 E I / L^3."""
    return 48.0 * ei / span ** 3
