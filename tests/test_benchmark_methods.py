"""benchmarks/methods.py: scenario variants, the summary of a finished campaign, the table and its ratios,
and one adaptive repeat on the fake engine through the CLI (resumed by the second invocation)."""
from __future__ import annotations

import importlib.util
import json
import re
import math
import sys
import tomllib
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_methods", ROOT / "benchmarks" / "methods.py")
methods = importlib.util.module_from_spec(spec)
spec.loader.exec_module(methods)
INSIDE = ROOT / "tests" / "data" / "scenarios" / "fake-inside.toml"


def test_variant_sets_the_start_seed_of_the_adaptive_method_only(tmp_path):
    a = tomllib.loads(methods.variant(str(INSIDE), tmp_path, "adaptive", 2).read_text())
    s = tomllib.loads(methods.variant(str(INSIDE), tmp_path, "study", 0).read_text())
    assert a["scenario"]["name"] == "fake-inside-adaptive-2" and a["calibration"] == {"start_seed": 2}
    assert a["scenario"]["base"] == str(INSIDE.resolve()) and "calibration" not in s
    assert methods.scenario_facts("quick-flexible")[2] is True          # quick-flexible says deterministic


def write_cal(folder: Path, runs: int, cpu: float, err: float, refined_err: float | None = None) -> Path:
    folder.mkdir()
    cal = {"status": "calibrated", "runs_total": runs, "engine_cpu_s_total": cpu,
           "verification": {"chosen": {"rel_error_percent": err}}}
    if refined_err is not None:
        cal["refinement"] = {"steps": [{"verification": {"rel_error_percent": refined_err}}]}
    (folder / "calibration.json").write_text(json.dumps(cal))
    return folder


def test_summary_takes_the_refined_error_and_the_table_gives_the_ratios(tmp_path):
    rows = [methods.summarise(write_cal(tmp_path / "s", 40, 2000.0, 2.0, refined_err=-0.5), "study", 0),
            methods.summarise(write_cal(tmp_path / "a0", 8, 400.0, 0.4), "adaptive", 0),
            methods.summarise(write_cal(tmp_path / "a1", 12, 600.0, -0.6), "adaptive", 0)]
    assert rows[0]["error_percent"] == -0.5 and rows[0]["refined"] == 1
    text = methods.table(rows)
    assert "adaptive: 2 campaign(s), mean runs 10.0, mean engine CPU 500 s, mean |verified error| 0.50 %" in text
    assert "ratio study / adaptive: runs 4.00, engine CPU 4.00, |verified error| 1.00" in text
    missing = methods.summarise(tmp_path / "nothing", "adaptive", 1)
    assert missing["status"] == "exit 1" and math.isnan(missing["runs"])


def test_one_adaptive_repeat_on_the_fake_engine_resumes(tmp_path, capsys):
    data = INSIDE.read_text().replace("noise_sd = 0.3", "noise_sd = 0.0").replace(
        "replicates = 2", 'replicates = 1\ndeterministic = "yes"')
    scen = tmp_path / "fake-bench.toml"
    scen.write_text(data.replace('name = "fake-inside"', 'name = "fake-bench"'))
    args = ["--scenario", str(scen), "--mode", "rigid", "--repeats", "1", "--methods", "adaptive", "--out",
            str(tmp_path / "out"), "--jobs", "2", "--cli", f"{sys.executable} {ROOT / 'tests' / 'fake_cli.py'}"]
    assert methods.main(args) == 0
    first = capsys.readouterr().out
    assert re.search(r"\| adaptive-0 \| adaptive \| calibrated_(equivalent|consistent) \|", first), first
    cal = json.loads((tmp_path / "out" / "adaptive-0" / "calibration.json").read_text())
    assert methods.main(args) == 0                                    # resumed: read back from disk
    again = json.loads((tmp_path / "out" / "adaptive-0" / "calibration.json").read_text())
    assert again["engine_runs_this_invocation"] == 0 and again["chosen"] == cal["chosen"]
    assert capsys.readouterr().out == first
