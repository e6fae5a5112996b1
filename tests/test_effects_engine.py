"""Real LAMMPS runs of a small bend with each candidate effect switched on: the expected direction.

The case is the diagnosis scenario itself (``diagnose-flexible``: 44 mm stem, 30 mm span, 15-40 s
of engine CPU a run): on tiny-flexible (dynamic, small deflection) and on a 20 mm span of the same
stem, tool friction hardly changes the peak and a sag raises it (docs/measurements.md), so a
smaller case would not show the effects the physical test is expected to have.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from barleydem import scenario
from barleydem.diagnosis import effects as fx
from barleydem.runner import execute
from barleydem.virtual.bend import BendTest

pytestmark = pytest.mark.engine

CASE = "diagnose-flexible"
CASES = {"base": None, "friction_low": ("tool_friction", 0.1), "friction_high": ("tool_friction", 0.9),
         "sag": ("initial_bow", -1.0), "solid": ("solid_core", 1)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    sc = scenario.load(CASE)
    root = tmp_path_factory.mktemp("effects")

    def one(item):
        name, eff = item
        s = sc if eff is None else fx.get(eff[0], "bend").apply(sc, eff[1])
        return name, (s, execute(s, seed=1, root=root))

    with ThreadPoolExecutor(2) as ex:
        return dict(ex.map(one, CASES.items()))


def test_tool_friction_raises_the_peak_and_barely_the_elastic_slope(runs):
    base, lo, hi = (runs[k][1] for k in ("base", "friction_low", "friction_high"))
    # the measurement on the 40 mm span: 0.1 / 0.9 move the peak -12 / +10 %
    assert lo["peak_load_N"] < 0.95 * base["peak_load_N"] and hi["peak_load_N"] > 1.03 * base["peak_load_N"]
    # friction acts through the stem sliding on the supports, i.e. late in the curve
    assert abs(hi["stiffness_N_per_m"] / base["stiffness_N_per_m"] - 1) < 0.05


def test_a_sagging_stem_peaks_lower_and_later(runs):
    base, sag = runs["base"][1], runs["sag"][1]
    # the measurement on the 40 mm span: a 1 mm sag lowers the peak 4 %, delays failure 0.3 mm
    assert sag["peak_load_N"] < 0.99 * base["peak_load_N"]
    assert sag["disp_at_peak_mm"] > base["disp_at_peak_mm"] + 0.1
    assert sag["n_bonds"] == base["n_bonds"] and sag["bonds_broken"] > 0


def test_solid_core_stiffens_as_the_lattice_predicts(runs):
    (sb, base), (ss, solid) = runs["base"], runs["solid"]
    assert solid["n_particles"] > base["n_particles"] and solid["n_bonds"] > base["n_bonds"]
    ratio = solid["stiffness_N_per_m"] / base["stiffness_N_per_m"]
    # independent estimate: E I of the bond lattice, hollow vs solid, from a linear solve (no LAMMPS)
    t = BendTest()
    ei = t.beam_theory(ss.params)["ei_Nm2"] / t.beam_theory(sb.params)["ei_Nm2"]
    assert ratio > 1.2 and ratio == pytest.approx(ei, rel=0.35)
    assert solid["peak_load_N"] > 1.2 * base["peak_load_N"]
