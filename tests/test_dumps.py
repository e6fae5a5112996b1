"""Dump and log readers on real LIGGGHTS output (snippets of a tiny-rigid run)."""
from __future__ import annotations

import numpy as np
import pytest

from barleydem.dumps import DumpError, read_dump, read_markers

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
