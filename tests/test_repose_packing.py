"""Prepared packings: one per seed and recipe, shared by design points, restarted exactly."""
from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from barleydem import scenario
from barleydem.runspec import RunSpec
from barleydem.virtual import get_test
from barleydem.virtual.repose import POINT_ONLY, packing_params

from conftest import DATA


def _sc(**kw):
    return scenario.load(str(DATA / "scenarios" / "tiny-rigid.toml")).with_params(kw)


def test_shared_packing_ignores_the_design_point():
    a, b = _sc(packing="shared", x2=0.5), _sc(packing="shared", x2=0.9, runout_max_s=0.5, x1=0.2)
    assert packing_params(a.params) == packing_params(b.params)
    assert packing_params(a.params).friction_ss == a.params.pack_friction_ss
    assert packing_params(_sc(packing="shared", pack_friction_ss=0.7).params) != packing_params(a.params)


def test_two_time_steps_start_from_one_packing():
    """The packing is poured at the default time step: a run at another time step (the paired
    time-step comparison of docs/measurements.md) starts from the same packing."""
    a, b = _sc(packing="shared"), _sc(packing="shared", dt_rayleigh_fraction=0.5)
    assert packing_params(a.params) == packing_params(b.params)
    assert packing_params(b.params).dt_rayleigh_fraction == 0.25


def test_per_run_packing_is_poured_with_the_points_own_values():
    a, b = _sc(x2=0.5), _sc(x2=0.9)
    pa, pb = packing_params(a.params), packing_params(b.params)
    assert (pa.friction_ss, pb.friction_ss) == (0.5, 0.9)
    # a per-run point whose values equal the recipe pours the same packing as the shared one
    assert packing_params(_sc().params) == packing_params(_sc(packing="shared").params)
    for name in POINT_ONLY:
        assert getattr(pa, name) == getattr(type(pa)(), name)


def test_a_shared_packing_makes_the_seed_a_specimen_for_the_campaign():
    test = get_test("repose")
    assert test.seed_shared_across_points(_sc(packing="shared").params)
    assert not test.seed_shared_across_points(_sc().params)
    assert not get_test("bend").seed_shared_across_points(None)


def test_run_id_follows_the_packing():
    test = get_test("repose")

    def spec(**kw):
        return RunSpec.create(test, _sc(packing="shared", **kw).params, 7, "LIGGGHTS-PUBLIC 3.8.0")

    base, other_recipe = spec(), spec(pack_friction_ss=0.7)
    assert base.requires["repose-packing"] != other_recipe.requires["repose-packing"]
    assert base.run_id != other_recipe.run_id
    assert spec(x2=0.9).requires == base.requires and spec(x2=0.9).run_id != base.run_id
    assert RunSpec.create(test, _sc(packing="shared").params, 8, "x").requires != base.requires
    # runs without prerequisites keep the spec layout (and ids) they had
    bend = scenario.load("quick-flexible")
    assert "requires" not in RunSpec.create(get_test("bend"), bend.params, 1, "v").to_dict()


@pytest.mark.engine
def test_two_points_share_one_packing_made_once_and_restarted_exactly(tmp_path):
    """Two design points of one seed, run at the same time, share one packing (made once,
    under the lock); each starts exactly from its saved state and the bodies stay rigid.  The
    stems have a length spread (the ``length_spread`` effect), so the same real runs show that
    every sub-length is poured in its planned count."""
    from barleydem.virtual import geometry
    from barleydem.engines.dumps import read_dump
    from barleydem.runner import execute

    points = [_sc(packing="shared", x2=0.5, length_spread=0.24), _sc(packing="shared", x2=0.9, length_spread=0.24)]
    with ThreadPoolExecutor(2) as pool:
        res = list(pool.map(lambda sc: execute(sc, 5, tmp_path), points))
    packings = sorted(tmp_path.glob("repose-packing-*"))
    assert len(packings) == 1 and (packings[0] / "result.json").is_file()
    pre = [r["requires"]["repose-packing"] for r in res]
    assert pre[0]["run_id"] == pre[1]["run_id"] == packings[0].name.split("-")[-1]
    assert sorted(p["cached"] for p in pre) == [False, True]
    assert res[0]["run_id"] != res[1]["run_id"]
    packed = read_dump(packings[0] / "packed.liggghts")[-1].atoms.sort_values("id")
    for r in res:
        run_dir = Path(r["run_dir"])
        assert (run_dir / "packed.restart").resolve() == (packings[0] / "packed.restart").resolve()
        first = read_dump(run_dir / "traj.liggghts")[0].atoms.sort_values("id")  # right after read_restart
        assert (first["id"].to_numpy() == packed["id"].to_numpy()).all()
        assert (first["id_multisphere"].to_numpy() == packed["id_multisphere"].to_numpy()).all()
        assert np.abs(first[["x", "y", "z"]].to_numpy() - packed[["x", "y", "z"]].to_numpy()).max() < 1e-9
        final = read_dump(run_dir / "final.liggghts")[-1].atoms.sort_values("id")
        assert r["bodies_in_final_state"] == r["stems_inserted"] == 12
        assert np.abs(final[["vx", "vy", "vz"]].to_numpy()).max() < 2.0  # no explosion
        for _, body in final.groupby("id_multisphere"):  # rigid: sphere spacing as in the template
            gaps = np.linalg.norm(np.diff(body[["x", "y", "z"]].to_numpy(), axis=0), axis=1)
            assert np.ptp(gaps) < 1e-6 and 0.7e-3 < gaps.mean() < 0.9e-3
    # 4 stems a class over its 3 sub-lengths L (1 - 0.16), L, L (1 + 0.16): 2, 1 and 1 stems
    p = points[0].params
    want = sorted(n for lengths in p.sub_lengths_mm() for n, c in zip(
        [len(geometry.stem_centres(x * 1e-3, p.sphere_diameter_mm * 1e-3, p.sphere_spacing_mm * 1e-3, 0.0))
         for x in lengths], (2, 1, 1)) for _ in range(c))
    assert sorted(packed.groupby("id_multisphere").size().tolist()) == want and len(set(want)) == 9
    assert res[0]["stems_inserted_per_class"] == [4, 4, 4]
    # a third point of the same seed reuses the packing without running it
    third = execute(dataclasses.replace(points[0]).with_params({"x3": 0.3}), 5, tmp_path)
    assert third["requires"]["repose-packing"]["cached"] and len(list(tmp_path.glob("repose-packing-*"))) == 1
