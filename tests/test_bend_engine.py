"""Real LAMMPS bend runs: a tiny brittle bend (peak and drop) and the beam-theory stiffness check."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from barleydem import scenario
from barleydem.cli import main
from barleydem.runner import execute
from barleydem.virtual.bend import BendTest

pytestmark = pytest.mark.engine

DATA = Path(__file__).resolve().parent / "data"
TINY = str(DATA / "scenarios" / "tiny-flexible.toml")


@pytest.fixture(scope="module")
def tiny_bend(tmp_path_factory):
    sc = scenario.load(TINY)
    root = tmp_path_factory.mktemp("bend")
    return sc, execute(sc, seed=1, root=root)


def test_tiny_bend_peaks_then_drops_as_bonds_break(tiny_bend):
    sc, res = tiny_bend
    assert res["wall_s"] < 60
    assert res["n_particles"] == 66 and res["n_bonds"] == 192
    assert res["bonds_broken"] > 0 and res["bonds_broken_listed"] == res["bonds_broken"]
    assert res["ended_by"] in ("drop", "post_peak")
    assert res["peak_load_N"] > 1.0 and 0.0 < res["disp_at_peak_mm"] < sc.params.max_travel_mm
    assert res["load_drop_fraction"] > 0.4
    assert res["stiffness_N_per_m"] > 0 and res["energy_to_peak_mJ"] > 0
    assert res["engine"] == "lammps" and res["engine_version"].startswith("22 Jul 2025")
    # the first bond breaks at (or just after) the peak, on the tension side under the indenter
    run_dir = Path(res["run_dir"])
    broken = pd.read_csv(run_dir / "broken_bonds.csv")
    first = broken.sort_values("step").iloc[0]
    assert abs(first["x_mm"]) < 1.5 and first["z_mm"] < 0
    assert res["disp_first_break_mm"] >= res["disp_at_peak_mm"] - 0.2


def test_tiny_bend_writes_the_curve_and_checks_the_echo(tiny_bend):
    sc, res = tiny_bend
    run_dir = Path(res["run_dir"])
    curve = pd.read_csv(run_dir / "load_curve.csv")
    assert list(curve.columns) == ["time_s", "disp_mm", "load_N", "support_N", "deflection_mm", "bonds",
                                   "bonds_broken"]
    assert curve["disp_mm"].is_monotonic_increasing and len(curve) > 100
    assert curve["bonds_broken"].iloc[0] == 0 and curve["bonds_broken"].iloc[-1] == pytest.approx(
        res["bonds_broken"], abs=1)
    # the load after the peak falls well below it (the drop is in the curve itself)
    ipk = curve["load_N"].idxmax()
    assert curve["load_N"].iloc[ipk:].min() < 0.6 * curve["load_N"].max()
    for f in ("spec.json", "result.json", "in.bend", "stem.data", "log.engine", "curve.txt", "broken.txt"):
        assert (run_dir / f).is_file(), f


def test_tiny_bend_peak_agrees_with_the_lattice_beam_estimate(tiny_bend):
    """Independent estimate: 4 M_b / L with the bond lattice's breaking moment (no LAMMPS)."""
    sc, res = tiny_bend
    assert res["peak_load_N"] == pytest.approx(res["beam_theory_peak_N"], rel=0.3)


def test_cli_json_has_the_issue_keys(tiny_bend, tmp_path):
    sc, res = tiny_bend
    out = Path(res["run_dir"]).parent
    r = CliRunner().invoke(main, ["run", "bend", "--scenario", TINY, "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("peak_load_N", "stiffness_N_per_m", "disp_at_peak_mm", "load_drop_fraction", "bonds_broken",
                "wall_s", "run_dir"):
        assert key in data, key
    assert data["cached"] is True and data["peak_load_N"] == res["peak_load_N"]


def test_initial_stiffness_matches_beam_theory(tmp_path):
    """Simulated mid-span stiffness vs 48 E I / L^3, E I of the bond lattice, within 25 %.

    A 36 mm stem on a 30 mm span (slenderness 17), unbreakable bonds, 1.2 mm of travel
    (deflection < 2.5 % of the span, linear range).  The stem's own mid-span deflection relative
    to its sections over the supports is used, so the Hertz indentation at the tools is excluded.
    """
    sc = scenario.load(TINY).with_params({
        "stem_length_mm": 36.0, "span_mm": 30.0, "normal_strength_Pa": 1e13, "shear_strength_Pa": 1e13,
        "normal_stiffness_N_m3": 2.5e12, "shear_stiffness_N_m3": 6.0e11,
        "indenter_speed_m_s": 0.05, "density_scale": 100.0, "max_travel_mm": 1.2, "smooth_mm": 0.05})
    res = execute(sc, seed=1, root=tmp_path)
    theory = BendTest().beam_theory(sc.params)["stiffness_N_per_m"]
    assert res["bonds_broken"] == 0 and res["ended_by"] == "max_travel"
    assert res["beam_theory_N_per_m"] == pytest.approx(theory)
    assert res["beam_stiffness_N_per_m"] == pytest.approx(theory, rel=0.25)
    # the machine-like stiffness (indenter travel) is lower: it includes the contact indentation
    assert res["stiffness_N_per_m"] < res["beam_stiffness_N_per_m"]
    assert math.isfinite(res["quasi_static_error"]) and res["wall_s"] < 90


def test_spheres_tunnelling_through_the_indenter_are_refused(tiny_bend, tmp_path):
    """At ~8 N the soft Hertz contact (E = 10 MPa) lets spheres pass through the indenter, the
    load falls to zero without fracture: the run must be refused, not read as a peak and a drop."""
    from barleydem.virtual.base import ResultError

    sc, _ = tiny_bend
    strong = sc.with_params({"breaking": "normal", "normal_strength_Pa": 1e8, "shear_strength_Pa": 1e3})
    with pytest.raises(ResultError, match="passed through a tool"):
        execute(strong, seed=1, root=tmp_path)
    failed = json.loads(next(tmp_path.glob("bend-*/FAILED.json")).read_text())
    assert "passed through" in failed["message"]


def test_normal_switch_ignores_the_shear_strength(tiny_bend, tmp_path):
    """With breaking = "normal" a negligible shear strength changes nothing (parallel-bond
    normal-stress criterion); with the LAMMPS sum it would break every bond at once."""
    sc, res = tiny_bend
    normal = execute(sc.with_params({"breaking": "normal", "shear_strength_Pa": 1e3}), seed=1, root=tmp_path)
    assert normal["bonds_broken"] > 0
    # the sum criterion is the stricter one: dropping the shear terms can only raise the peak
    assert normal["peak_load_N"] >= 0.98 * res["peak_load_N"]
    assert normal["peak_load_N"] == pytest.approx(res["peak_load_N"], rel=0.3)
    # and the ratio of the two peaks is the one the lattice predicts (sum vs normal criterion)
    assert normal["peak_load_N"] / res["peak_load_N"] == pytest.approx(
        normal["beam_theory_peak_N"] / res["beam_theory_peak_N"], rel=0.1)
