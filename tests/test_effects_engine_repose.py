"""Real LIGGGHTS runs of the tiny repose case with each rigid candidate effect switched on.

``cohesion`` once failed on the engine for every run ("Unknown argument or wrong keyword order:
'cohesion'"): LIGGGHTS wants the pair style's model types in a fixed order (model, tangential,
cohesion, rolling_friction, surface; LIGGGHTS-PUBLIC doc/pair_gran.txt), and the template had the
cohesion model after the rolling friction.  These runs would have caught it.  ``curvature``: the
stems in the final state still lie on arcs of the requested radius (a rigid body keeps its shape;
independent check: the circumradius of three sphere centres of each body).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from barleydem import scenario
from barleydem.diagnosis import effects as fx
from barleydem.engines.dumps import read_dump
from barleydem.runner import execute

pytestmark = pytest.mark.engine

DATA = Path(__file__).parent / "data" / "scenarios"


def circumradius(a, b, c) -> float:
    ab, bc, ca = np.linalg.norm(a - b), np.linalg.norm(b - c), np.linalg.norm(c - a)
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a))
    return float(ab * bc * ca / (4.0 * area))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    sc = scenario.load(str(DATA / "tiny-rigid.toml")).with_params({"dump_every_s": 0.0})
    root = tmp_path_factory.mktemp("repose-effects")
    cases = {"cohesion": ("cohesion", 1e5), "curvature": ("curvature", 25.0)}  # 25 1/m: a 40 mm arc

    def one(item):
        name, (eff, val) = item
        s = fx.get(eff, "repose").apply(sc, val)
        return name, execute(s, seed=5, root=root)

    with ThreadPoolExecutor(2) as ex:
        return dict(ex.map(one, cases.items()))


def test_cohesion_runs_on_the_engine_with_the_sjkr_model(runs):
    r = runs["cohesion"]
    run_dir = Path(r["run_dir"])
    text = (run_dir / "in.repose").read_text()
    assert "cohesion sjkr rolling_friction" in text and "cohesionEnergyDensity" in text
    assert r["bodies_in_final_state"] == r["stems_inserted"] == 12 and np.isfinite(r["angle_image_deg"])


def test_curved_stems_keep_their_arc_radius(runs):
    r = runs["curvature"]
    final = read_dump(Path(r["run_dir"]) / "final.liggghts")[-1].atoms
    radii = []
    for _, body in final.groupby("id_multisphere"):
        xyz = body.sort_values("id")[["x", "y", "z"]].to_numpy()
        radii.append(circumradius(xyz[0], xyz[len(xyz) // 2], xyz[-1]))
    assert len(radii) == 12 and np.allclose(radii, 40e-3, rtol=0.02)
