"""The physical-data reader: the shipped study data, summaries, raw curves, and errors naming file/row/column."""
from __future__ import annotations

from importlib import resources

import numpy as np
import pandas as pd
import pytest

from barleydem.diagnosis import physical
from barleydem.diagnosis.observables import bend_from_curve
from barleydem.responses import bend as reducer

HEAD = "test,span_mm,indenter_speed_m_s,observable,replicate,value,unit,kind\n"


def _write(tmp_path, text, name="d.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_study_data_as_published():
    path = resources.files("barleydem") / "data" / "study_physical.csv"
    d = physical.read(path)
    bend = d.for_test("bend")
    assert len(bend) == 1
    peak = bend[0]
    assert peak.observable == "peak_load_N" and peak.values == [2.41, 2.52, 2.63, 2.73, 2.81]
    assert peak.mean == pytest.approx(2.62) and peak.sd == pytest.approx(np.std(peak.values, ddof=1))
    assert dict(peak.condition) == {"span_mm": 40.0, "indenter_speed_m_s": 8.333e-5}
    rep = d.for_test("repose")[0]
    # published only as mean, CV and repeat count: a summary, no invented replicates
    assert rep.kind == "summary" and rep.values == [] and rep.n == 5
    assert rep.mean == pytest.approx(20.42) and rep.sd == pytest.approx(20.42 * 0.0148)


@pytest.mark.parametrize("body, row, column, words", [
    ("bend,40,,peak_load_N,1,abc,N,\n", 3, "value", "expected a number"),
    ("bend,40,,peak_load_N,1,nan,N,\n", 3, "value", "finite"),
    ("bend,40,,peak_load,1,2.4,N,\n", 3, "observable", "not an observable"),
    ("bend,40,,bonds_broken,1,3,,\n", 3, "observable", "cannot be measured"),
    ("bend,-4,,peak_load_N,1,2.4,N,\n", 3, "span_mm", "must be > 0"),
    ("bend,40,,peak_load_N,1,2.4,kN,\n", 3, "unit", "does not match"),
    ("bend,40,,peak_load_N,1,2.4,N,median\n", 3, "kind", "not allowed"),
    ("beam,40,,peak_load_N,1,2.4,N,\n", 3, "test", "is not a test"),
    ("bend,40,,peak_load_N,1,2.4,N,\nbend,40,,peak_load_N,1,2.5,N,\n", 4, "replicate", "appears twice"),
    ("bend,40,,peak_load_N,,2.4,N,mean\nbend,40,,peak_load_N,,5,,n\n", 3, "kind", "lacks sd or cv_percent"),
    ("bend,40,,peak_load_N,1,2.4,N\n", 3, None, "cells"),
])
def test_bad_rows_name_the_file_row_and_column(tmp_path, body, row, column, words):
    p = _write(tmp_path, "# a comment line\n" + HEAD + body)
    with pytest.raises(physical.PhysicalDataError) as ei:
        physical.read(p)
    msg = str(ei.value)
    assert str(p) in msg and f"row {row}" in msg and words in msg
    if column:
        assert f"column '{column}'" in msg


def test_bad_header_and_other_tests_condition(tmp_path):
    with pytest.raises(physical.PhysicalDataError, match="column 'weight'.*unknown column"):
        physical.read(_write(tmp_path, "test,weight,observable,value\nbend,1,peak_load_N,2\n"))
    with pytest.raises(physical.PhysicalDataError, match="column 'value'.*required column missing"):
        physical.read(_write(tmp_path, "test,observable\nbend,peak_load_N\n"))
    with pytest.raises(physical.PhysicalDataError, match="row 2: column 'lift_speed_m_s': not a condition"):
        physical.read(_write(tmp_path, "test,lift_speed_m_s,observable,value\nbend,0.1,peak_load_N,2\n"))
    with pytest.raises(physical.PhysicalDataError, match="cannot read"):
        physical.read(tmp_path / "missing.csv")


def test_raw_curve_is_reduced_by_the_simulation_reducer(tmp_path):
    x = np.linspace(0.0, 3.0, 301)
    y = np.where(x < 2.0, 1.5 * x - 0.1 * x ** 2, 0.2)
    pd.DataFrame({"disp_mm": x, "load_N": y}).to_csv(tmp_path / "c1.csv", index=False)
    p = _write(tmp_path, HEAD + "bend,40,,load_displacement,s1,c1.csv,,curve\n")
    d = physical.read(p, {"smooth_mm": 0.1, "fit_lo": 0.1, "fit_hi": 0.4})
    got = {o.observable: o.values[0] for o in d.observations}
    want = bend_from_curve(x, y, 0.1, 0.1, 0.4)
    assert got == pytest.approx(want)
    direct = reducer.analyse(x, y, smooth_mm=0.1)
    assert got["peak_load_N"] == direct["peak_load_N"] and got["stiffness_N_per_m"] == direct["stiffness_N_per_m"]
    assert got["slope_20_60_N_per_m"] == reducer.analyse(x, y, smooth_mm=0.1, fit_lo=0.2, fit_hi=0.6)[
        "stiffness_N_per_m"]
    # a broken curve file is named with its own row and column
    (tmp_path / "c2.csv").write_text("disp_mm,load_N\n0,0\n0.1,x\n")
    with pytest.raises(physical.PhysicalDataError, match=r"c2.csv: row 3: column 'load_N'"):
        physical.read(_write(tmp_path, HEAD + "bend,40,,load_displacement,s2,c2.csv,,curve\n", "e.csv"))
