"""Every ``--json`` output parses with a strict parser: no NaN or Infinity (``null`` instead).

Each command runs on the fake engine, the diagnosis stand-in or a small table; its stdout goes
through ``json.loads(..., parse_constant=refuse)``, which fails on ``NaN``, ``Infinity`` and
``-Infinity`` (Python's own ``json.dumps`` writes them unless told not to).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import goldens
from barleydem import scenario
from barleydem.cli import main
from barleydem.jsonout import dumps_strict, plain

DATA = Path(__file__).parent / "data"


def refuse(name: str):
    raise ValueError(f"not strict JSON: {name}")


def strict(text: str):
    return json.loads(text, parse_constant=refuse)


def invoke(args: list[str]):
    res = CliRunner().invoke(main, args, catch_exceptions=False)
    assert res.exit_code in (0, 3), (res.exit_code, res.stdout, res.stderr)
    return res


def test_plain_turns_non_finite_and_numpy_values_into_json():
    o = {"a": math.nan, "b": [np.float32(1.5), np.inf, -math.inf], "c": np.array([[1.0, np.nan]]),
         "d": np.int64(3), "e": np.bool_(True), "f": Path("x/y"), 2: (None, "s")}
    assert plain(o) == {"a": None, "b": [1.5, None, None], "c": [[1.0, None]], "d": 3, "e": True, "f": "x/y",
                        "2": [None, "s"]}
    assert strict(dumps_strict(o)) == plain(o)
    with pytest.raises(ValueError):
        strict(json.dumps({"a": math.nan}))   # the parser here does refuse what json.dumps writes


def test_params_json():
    d = strict(invoke(["params", "--scenario", "quick-flexible", "--json"]).stdout)
    assert d["tests"][0]["test"] == "bend"


def test_analyze_json():
    d = strict(invoke(["analyze", str(DATA / "doe" / "montgomery_2x2_5centres.csv"), "-r", "yield", "--json"]).stdout)
    assert d["response"] == "yield" and "anova" in d


def test_run_json_writes_null_for_a_missing_number(monkeypatch, tmp_path):
    """A repose run without its end marker has sim_time_s NaN: it is printed as null."""
    from barleydem import runner

    def execute(sc, seed, out, force=False, progress=None):
        assert progress is not None   # progress goes on, on stderr
        return {"angle_image_deg": 33.1, "sim_time_s": math.nan, "lift_end_s": math.inf, "run_dir": tmp_path,
                "seed": seed}

    monkeypatch.setattr(runner, "execute", execute)
    d = strict(invoke(["run", "repose", "--json", "--out", str(tmp_path)]).stdout)
    assert d["sim_time_s"] is None and d["lift_end_s"] is None and d["angle_image_deg"] == 33.1


def test_calibrate_report_and_store_json(counter, tmp_path):
    sc = goldens.scenario_file("fake-flat", tmp_path)   # stops after the screening: no significant effect
    camp = tmp_path / "camp"
    d = strict(invoke(["calibrate", "rigid", "--scenario", str(sc), "--campaign", str(camp), "--jobs", "2",
                       "--json"]).stdout)
    assert d["status"] == "no_significant_effect"
    assert d == strict((camp / "calibration.json").read_text())
    rep = strict(invoke(["report", str(camp), "--json"]).stdout)
    assert Path(rep["report"]) == camp / "report.md" and rep["figures"]
    packed = strict(invoke(["store", "pack", str(camp / "runs"), "--out", str(tmp_path / "p.tar.gz"),
                            "--json"]).stdout)
    assert packed["runs"] == d["runs_total"]
    un = strict(invoke(["store", "unpack", str(tmp_path / "p.tar.gz"), str(tmp_path / "elsewhere"), "--json"]).stdout)
    assert un["runs"] == packed["runs"] and un["skipped"] == []


def test_synth_and_diagnose_json(tmp_path, monkeypatch):
    """On the diagnosis's analytic stand-in (no engine)."""
    from test_diagnose_logic import FakePool

    from barleydem.cli import diagnose as cli_diagnose, synth as cli_synth

    def pool(store, jobs):
        return FakePool(store, jobs or 1)

    monkeypatch.setattr(cli_synth, "make_pool", pool)
    monkeypatch.setattr(cli_diagnose, "make_pool", pool)
    twin = tmp_path / "twin.csv"
    s = strict(invoke(["synth", "flexible", "--scenario", "diagnose-flexible", "--store", str(tmp_path / "s"),
                       "--effect", "initial_bow=-1", "--out", str(twin), "--json"]).stdout)
    assert Path(s["out"]) == twin and s["rows"] > 0
    d = strict(invoke(["diagnose", "flexible", "--scenario", "diagnose-flexible", "--physical", str(twin),
                       "--store", str(tmp_path / "s"), "--campaign", str(tmp_path / "gap"), "--bootstrap", "20",
                       "--json"]).stdout)
    assert d == strict((tmp_path / "gap" / "gap.json").read_text())
    assert scenario.load("diagnose-flexible").test == d["test"]
