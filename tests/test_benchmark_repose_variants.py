"""benchmarks/repose_variants.py: job order, which variant and point a run is, and the within- and
between-packing sd on heaps of known scatter (no engine)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_repose_variants", ROOT / "benchmarks" / "repose_variants.py")
rv = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rv)


def test_a_block_of_seeds_advances_variant_by_variant_and_point_by_point():
    order = rv.job_order([1, 2, 3], ["a", "b"], 2)
    assert order[:4] == [(1, "a", "cal"), (2, "a", "cal"), (1, "a", "pb12"), (2, "a", "pb12")]
    assert order[6] == (1, "b", "cal") and order[12] == (3, "a", "cal") and len(order) == 18


def test_a_run_is_the_longest_variant_its_parameters_match():
    com = {"shear_modulus_Pa": 1.0e6, "rolling_arm": "centre_of_mass", "lift_speed_m_s": 0.1,
           "rolling_model": "epsd2", "curvature_radius_mm": 0.0}
    assert rv._variant_of(com) == "com-g1"
    assert rv._variant_of({**com, "lift_speed_m_s": 0.05}) == "com-g1-lift05"
    assert rv._variant_of({**com, "rolling_arm": "contact_radius"}) == "g1"
    assert rv._variant_of({**com, "rolling_arm": "contact_radius", "shear_modulus_Pa": 3.87e6}) == "current"
    assert rv._variant_of({**com, "rolling_arm": "contact_radius", "lift_speed_m_s": 0.05}) == "g1-lift05"


def test_current_is_the_studys_stiffness_whatever_the_scenarios_default():
    """The scenarios' default became g1 (1 MPa): 'current' still runs the model the variants were
    measured against, and g1 on quick-rigid is its default."""
    from barleydem import scenario

    base = scenario.load("quick-rigid")
    assert base.with_params(rv.VARIANTS["current"]).params.shear_modulus_Pa == 3.87e6
    assert base.with_params(rv.VARIANTS["g1"]).params == base.params
    factors = {"x1": "e_ss", "x2": "mu_ss", "x3": "r_ss", "x4": "e_sw", "x5": "mu_sw", "x6": "r_sw"}
    params = dict(zip(factors.values(), (0.2, 0.9, 0.3, 0.2, 0.8, 0.3)))
    assert rv._point_of(params, factors) == "pb2"
    assert rv._point_of({**params, "mu_ss": 0.7}, factors) is None


def test_within_and_between_packing_sd_recover_the_scatter_that_made_the_heaps():
    rng = np.random.default_rng(5)
    rows = []
    for k in range(400):                                # packings: sd 3 between, 1 within
        pk = rng.normal(0.0, 3.0)
        for pt, level in (("cal", 30.0), ("pb12", 27.0), ("pb2", 35.0)):
            rows.append({"packing_id": f"p{k}", "point": pt, "collapsed": True,
                         "y": level + pk + rng.normal(0.0, 1.0)})
    sd_w, sd_b, df = rv.within_between(rows, "y")
    assert df == 400 * 3 - 400 - 2
    assert sd_w == pytest.approx(1.0, rel=0.06) and sd_b == pytest.approx(3.0, rel=0.1)
    # a standing column has no heap: left out
    rows[0]["collapsed"] = False
    assert rv.within_between(rows, "y")[2] == df - 1


def test_flank_summary_reads_a_heap_that_fell_one_way():
    # three views: the steep side is the left flank in each
    out = rv.flank_summary([60.0, 20.0, 58.0, 22.0, None, 21.0])
    assert out["angle_lower_flank_deg"] == pytest.approx(21.0)
    assert out["flank_asymmetry_deg"] == pytest.approx(38.0)
    assert np.isnan(rv.flank_summary([None, None])["flank_asymmetry_deg"])
