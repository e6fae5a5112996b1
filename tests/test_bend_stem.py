"""The bonded stem generator and the lattice's beam properties (no engine)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from barleydem import stem as S

MM = 1e-3


def _coeffs(x7=2.5e12, x8=6e11, R=0.35e-3):
    A, I = math.pi * R ** 2, math.pi * R ** 4 / 4
    return x7 * A, x8 * A, x7 * I, x8 * 2 * I


def test_default_hollow_stem_counts_and_geometry():
    st = S.make_stem(100 * MM, 1.8 * MM, 1.0 * MM)
    assert st.spheres_per_ring == 3 and st.section == "hollow"
    assert st.pitch == pytest.approx(math.sqrt(1.0 - 0.4 ** 2) * MM)       # next-ring spheres touch
    assert len(st.ring_x) == 109 and st.n_atoms == 327 and st.n_bonds == 975
    r = np.hypot(st.positions[:, 1], st.positions[:, 2])
    assert np.allclose(r + 0.5 * MM, 0.9 * MM)                              # outer diameter 1.8 mm
    assert (st.ring_x[-1] - st.ring_x[0]) + 1.0 * MM == pytest.approx(100 * MM, abs=0.5 * st.pitch)
    assert st.bond_lengths().max() <= 1.05 * MM
    per_atom = st.bonds_per_atom()
    assert per_atom.max() == 6 and per_atom.min() == 4 and (per_atom == 4).sum() == 6   # end rings
    assert st.n_bonds == 3 * 109 + 6 * 108      # 3 in-ring + 6 to the next ring per ring


def test_solid_variant_adds_a_core():
    h = S.make_stem(30 * MM, 1.8 * MM, 1.0 * MM)
    s = S.make_stem(30 * MM, 1.8 * MM, 1.0 * MM, section="solid")
    on_axis = np.hypot(s.positions[:, 1], s.positions[:, 2]) < 1e-12
    assert on_axis.sum() == len(s.ring_x) and s.n_atoms == h.n_atoms + len(s.ring_x)
    assert s.n_bonds > h.n_bonds
    wide = S.make_stem(20 * MM, 5.0 * MM, 1.0 * MM, section="solid")
    assert len(np.unique(np.round(np.hypot(wide.positions[:, 1], wide.positions[:, 2]), 9))) == 3


def test_impossible_geometry_is_refused():
    with pytest.raises(S.StemError):
        S.make_stem(10 * MM, 1.0 * MM, 2.0 * MM)
    with pytest.raises(S.StemError):
        S.make_stem(1.2 * MM, 1.8 * MM, 1.0 * MM)
    with pytest.raises(S.StemError):
        S.make_stem(10 * MM, 1.8 * MM, 1.0 * MM, bond_cutoff=0.5)


def test_jitter_is_seeded_and_keeps_the_topology():
    a = S.make_stem(20 * MM, 1.8 * MM, 1 * MM, jitter=0.01 * MM, rng=np.random.default_rng(5))
    b = S.make_stem(20 * MM, 1.8 * MM, 1 * MM, jitter=0.01 * MM, rng=np.random.default_rng(5))
    c = S.make_stem(20 * MM, 1.8 * MM, 1 * MM)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.bonds, c.bonds)
    assert 0 < np.abs(a.positions - c.positions).max() < 0.1 * MM


def test_data_file_lists_every_atom_and_bond(tmp_path):
    st = S.make_stem(10 * MM, 1.8 * MM, 1 * MM)
    S.write_data(tmp_path / "stem.data", st, density=125.0, pad=1 * MM)
    text = (tmp_path / "stem.data").read_text()
    assert f"\n{st.n_atoms} atoms\n" in text and f"\n{st.n_bonds} bonds\n" in text
    atoms = text.split("Atoms # bpm/sphere\n\n")[1].split("\n\nBonds")[0].splitlines()
    bonds = text.split("Bonds\n\n")[1].strip().splitlines()
    assert len(atoms) == st.n_atoms and len(bonds) == st.n_bonds
    assert atoms[0].split()[:5] == ["1", "1", "1", "0.001", "125.0"]
    assert "np.float" not in text


def test_lattice_bending_stiffness_below_the_affine_bound_and_length_independent():
    k = _coeffs()
    short = S.make_stem(30 * 0.9165 * MM, 1.8 * MM, 1 * MM)
    long_ = S.make_stem(60 * 0.9165 * MM, 1.8 * MM, 1 * MM)
    ei = S.lattice_bending_stiffness(short, *k)
    assert S.lattice_bending_stiffness(long_, *k) == pytest.approx(ei, rel=0.01)   # a section property
    aff = S.affine_bending_stiffness(long_, *k)
    assert ei <= aff * 1.001 and ei > 0.8 * aff


def test_lattice_stiffness_scales_linearly_with_the_bonds():
    st = S.make_stem(30 * MM, 1.8 * MM, 1 * MM)
    k = np.array(_coeffs())
    assert S.lattice_bending_stiffness(st, *(3 * k)) == pytest.approx(3 * S.lattice_bending_stiffness(st, *k))


def test_pure_bending_of_a_single_chain_matches_the_bond_bending_spring():
    """A straight chain of spheres bonded only axially bends only through k_b: EI = k_b * pitch."""
    chain = S.make_stem(20 * MM, 1.0 * MM, 1.0 * MM)      # ring radius 0: one sphere per ring
    assert chain.spheres_per_ring == 1
    kr, ks, kb, kt = _coeffs()
    pitch = chain.pitch
    assert pitch == pytest.approx(1.0 * MM)
    assert S.lattice_bending_stiffness(chain, kr, ks, kb, kt) == pytest.approx(kb * pitch, rel=1e-6)


def test_bond_loads_in_pure_bending_are_tension_below_and_compression_above():
    k = _coeffs()
    st = S.make_stem(40 * 0.9165 * MM, 1.8 * MM, 1 * MM)
    ei, u, mid = S.pure_bending(st, *k, kappa=1.0)
    loads = S.bond_loads(st, u, *k)
    zbar = 0.5 * (st.positions[st.bonds[:, 0], 2] + st.positions[st.bonds[:, 1], 2])
    axial = np.abs(st.positions[st.bonds[:, 1], 0] - st.positions[st.bonds[:, 0], 0]) > 0.1 * MM
    sel = mid & axial & (np.abs(zbar) > 0.1 * MM)
    # u_x = kappa x z stretches bonds with z > 0
    assert np.all(np.sign(loads["Fr"][sel]) == np.sign(zbar[sel]))
    # the axial bonds' stretch is close to the affine kappa z dx^2 / l (the lattice relaxes a little)
    v = st.positions[st.bonds[:, 1]] - st.positions[st.bonds[:, 0]]
    affine = k[0] * zbar * v[:, 0] ** 2 / np.linalg.norm(v, axis=1)
    assert np.allclose(loads["Fr"][sel], affine[sel], rtol=0.25)
