"""Dump and log readers on real LIGGGHTS output (snippets of a tiny-rigid run)."""
from __future__ import annotations

import numpy as np
import pytest

from barleydem.engines.dumps import DumpError, read_dump, read_markers

from conftest import DATA

DUMPS = DATA / "dumps"


def test_multi_frame_dump_with_empty_first_frame():
    frames = read_dump(DUMPS / "traj_3frames.liggghts")
    assert [f.natoms for f in frames] == [0, 436, 436]
    assert frames[1].timestep > frames[0].timestep
    a = frames[1].atoms
    assert list(a.columns) == ["id", "type", "id_multisphere", "x", "y", "z", "vx", "vy", "vz", "radius"]
    assert a["id"].dtype == np.int64 and a["id_multisphere"].dtype == np.int64
    assert a["id"].is_unique and len(a) == 436
    np.testing.assert_allclose(frames[1].box, [[-0.15, 0.15], [-0.15, 0.15], [-0.002, 0.22]])
    # every stem is one body: 12 bodies, each with the sphere count of its length class
    counts = a.groupby("id_multisphere").size()
    assert counts.index.size == 12 and set(counts) <= {24, 36, 49}


def test_single_frame_final_state_values():
    (f,) = read_dump(DUMPS / "final_12stems.liggghts")
    assert f.natoms == 436
    assert np.allclose(f.atoms["radius"], 0.0008)
    assert (f.atoms["z"] > 0).all() and (f.atoms["z"] < 0.1).all()
    # the first line of the atom block, read back exactly
    first = (DUMPS / "final_12stems.liggghts").read_text().split("radius", 1)[1].split("\n")[1].split()
    row = f.atoms.iloc[0]
    assert row["id"] == int(first[0]) and row["x"] == float(first[3]) and row["radius"] == float(first[9])


def test_truncated_dump_is_an_error(tmp_path):
    text = (DUMPS / "final_12stems.liggghts").read_text()
    bad = tmp_path / "cut.liggghts"
    bad.write_text(text[: len(text) // 2])
    with pytest.raises(DumpError, match="cut.liggghts"):
        read_dump(bad)
    with pytest.raises(DumpError, match="no 'ITEM: TIMESTEP'"):
        (tmp_path / "empty").write_text("")
        read_dump(tmp_path / "empty")
    with pytest.raises(DumpError, match="cannot read"):
        read_dump(tmp_path / "missing")


def test_markers():
    m = read_markers(DUMPS / "markers.log")
    assert m["params"]["n_stems"] == 12 and m["params"]["friction_ss"] == 0.63
    assert sum(m["inserted"].values()) == 12 and set(m["inserted"]) == {1, 2, 3}
    assert m["events"]["END"]["ended_by"] in ("static", "max_time")
    assert [e for e, _ in m["progress"]][0] == "FILL"


def test_dump_local_blocks_read_in_one_table(tmp_path):
    from barleydem.engines.dumps import read_local

    t = read_local(DUMPS / "broken_local.lammps")
    assert list(t.columns) == ["timestep"] + [f"f_brk[{i}]" for i in range(1, 7)]
    assert t["timestep"].tolist() == [2000, 2000, 3000]          # the empty block adds no row
    assert t["f_brk[2]"].tolist() == [12.0, 40.0, 7.0] and t["f_brk[4]"].iloc[1] == 0.0505
    empty = tmp_path / "empty.lammps"
    empty.write_text((DUMPS / "broken_local.lammps").read_text().split("ITEM: TIMESTEP\n2000")[0])
    assert len(read_local(empty)) == 0
    cut = tmp_path / "cut.lammps"
    cut.write_text((DUMPS / "broken_local.lammps").read_text().rsplit("\n", 2)[0])
    with pytest.raises(DumpError, match="header says 1"):
        read_local(cut)
    with pytest.raises(DumpError, match="cannot read"):
        read_local(tmp_path / "missing")


def test_broken_bonds_from_dump_local():
    import pandas as pd

    from barleydem.virtual.bend import read_broken

    curve = pd.DataFrame({"time_s": [0.0, 1.0], "disp_mm": [0.0, 2.0]})
    b = read_broken(DUMPS / "broken_local.lammps", 1e-4, curve)
    assert b["step"].tolist() == [1500, 1980, 2500] and b["id1"].tolist() == [12, 40, 7]
    assert b["x_mm"].tolist() == pytest.approx([49.5, 50.5, 50.0])
    assert b["disp_mm"].tolist() == pytest.approx([0.3, 0.396, 0.5])     # 2 mm/s x step x dt
    assert list(b.columns) == ["step", "time_s", "disp_mm", "id1", "id2", "x_mm", "y_mm", "z_mm"]
    assert len(read_broken(DUMPS / "no_such_file", 1e-4, curve)) == 0
