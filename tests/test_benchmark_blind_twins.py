"""benchmarks/blind_twins.py: truths kept apart from the diagnosis, the scores, and the real-engine path
(here through synth and the run store, on the stand-in) resuming where it stopped."""
from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np

from barleydem.diagnosis import twins

spec = importlib.util.spec_from_file_location("blind_twins", Path(__file__).parents[1] / "benchmarks" / "blind_twins.py")
blind = importlib.util.module_from_spec(spec)
spec.loader.exec_module(blind)

BOX = {"normal_stiffness_N_m3": (1e12, 4e12), "normal_strength_Pa": (5e7, 1.5e8)}


def test_truths_are_drawn_over_the_box_away_from_the_probes_with_both_signs():
    rng = np.random.default_rng(1)
    ts = [twins.draw_truth(rng, "single", BOX) for _ in range(300)]
    bows = [t["set"]["initial_bow_mm"] for t in ts if "initial_bow_mm" in t["set"]]
    fr = [t["set"]["friction_sw"] for t in ts if "friction_sw" in t["set"]]
    assert min(bows) < 0 < max(bows) and min(fr) < 0.6 < max(fr)
    assert all(min(abs(b - 2), abs(b + 2), abs(b)) >= 0.3 for b in bows)
    assert all(min(abs(f - 0.2), abs(f - 1.0), abs(f - 0.6)) >= 0.05 and f > 0 for f in fr)
    x7 = [t["factors"]["normal_stiffness_N_m3"] for t in ts]
    assert 1e12 < min(x7) < 1.6e12 and 2.5e12 < max(x7) < 4e12 and len(set(x7)) == len(x7)


def test_scores_count_a_wrong_single_cause_and_not_an_honest_none():
    t_null, t_bow = {"kind": "null", "set": {}}, {"kind": "single", "set": {"initial_bow_mm": -3.0}}
    rec = {"verdict_kind": "effect", "verdict_effects": ["tool_friction"], "fitted_value": 0.3}
    assert twins.score(t_null, rec)["false_cause"] and twins.score(t_bow, rec)["false_cause"]
    none = {"verdict_kind": "none", "verdict_effects": []}
    assert not twins.score(t_bow, none)["false_cause"] and twins.score(t_bow, none)["verdict"] == "none"
    amb = {"verdict_kind": "ambiguous", "verdict_effects": ["tool_friction", "initial_bow"]}
    s = twins.score(t_bow, amb)
    assert s["verdict"] == "A or B" and s["contains_truth"] and not s["false_cause"]
    right = {"verdict_kind": "effect", "verdict_effects": ["initial_bow"], "fitted_value": -2.7,
             "fitted_interval": [-3.3, -2.1]}
    s = twins.score(t_bow, right)
    assert abs(s["mag_rel_err"] + 0.1) < 1e-12 and s["covered"]


def test_the_real_engine_path_runs_through_synth_and_resumes(tmp_path, monkeypatch, capsys):
    from barleydem.cli import synth as cli_synth
    from barleydem.diagnosis.standin import StandinPool

    made = []

    def pool(store, jobs):
        made.append(StandinPool(store, jobs or 1))
        return made[-1]

    monkeypatch.setattr(cli_synth, "make_pool", pool)
    argv = ["--engine", "real", "--null", "1", "--single", "1", "--double", "0", "--withheld", "1", "--n-boot", "10",
            "--store", str(tmp_path / "store"), "--out", str(tmp_path / "out"), "--seed-set", "9"]
    assert blind.main(argv) == 0
    out = capsys.readouterr().out
    assert "| truth \\ verdict | no gap | none |" in out and "A or B" in out and "null twins: false cause" in out
    root = tmp_path / "out" / "set9-cal1"
    dirs = sorted(p for p in root.iterdir() if p.is_dir())
    assert [d.name.split("-", 1)[1] for d in dirs] == ["null", "single", "withheld"]
    # the diagnosis's inputs hold no truth: the data and the candidate list the user gives
    assert json.loads((dirs[2] / "setup.json").read_text()) == {"candidates": ["tool_friction", "solid_core"]}
    # synth's comment lines (its truth) moved from the data to the truth file
    assert "twin truth" not in (dirs[0] / "data.csv").read_text()
    assert any("twin truth" in ln for ln in json.loads((dirs[0] / "truth.json").read_text())["synth"])
    n = len(made)
    assert blind.main(argv) == 0  # resumed: every verdict is there, nothing is diagnosed or made again
    assert len(made) == n


def test_a_truth_the_model_cannot_run_is_replaced_by_a_fresh_draw_and_the_others_keep_theirs(tmp_path, monkeypatch,
                                                                                           capsys):
    """A twin whose data cannot be simulated (a run at its truth failed) is marked unrealisable and a fresh
    truth of its class is drawn after the plan's; the plan's other truths are the ones drawn without it."""
    argv = ["--null", "1", "--single", "2", "--double", "0", "--unlisted", "0", "--withheld", "0", "--n-boot", "10",
            "--seed-set", "9"]
    assert blind.main(argv + ["--out", str(tmp_path / "ok")]) == 0
    calls = []
    real = blind.make_twin

    def failing(d, truth, sc, args, rng, seed):
        calls.append(d.name)
        if d.name == "0001-single":
            raise blind.Unrealisable("error: 5 run(s) failed: spheres passed through a tool")
        return real(d, truth, sc, args, rng, seed)

    monkeypatch.setattr(blind, "make_twin", failing)
    assert blind.main(argv + ["--out", str(tmp_path / "bad")]) == 0
    err = capsys.readouterr()
    assert "1 drawn truth(s) not realisable" in err.out and "0001-single: not realisable" in err.err
    ok, bad = tmp_path / "ok" / "set9-cal1", tmp_path / "bad" / "set9-cal1"
    assert sorted(p.name for p in bad.iterdir() if p.is_dir()) == ["0000-null", "0001-single", "0002-single",
                                                                    "0003-single"]
    assert json.loads((bad / "0001-single" / "unrealisable.json").read_text())["kind"] == "single"
    assert not (bad / "0001-single" / "truth.json").exists()
    for name in ("0000-null", "0002-single"):
        assert json.loads((bad / name / "truth.json").read_text()) == json.loads((ok / name / "truth.json").read_text())
    assert len(json.loads((bad / "scores.json").read_text())) == 3
    # resumed: the unrealisable twin is not tried again
    calls.clear()
    assert blind.main(argv + ["--out", str(tmp_path / "bad")]) == 0
    assert calls == []


def test_score_finished_scores_the_written_verdicts_only_and_runs_nothing(tmp_path, monkeypatch, capsys):
    argv = ["--null", "1", "--single", "2", "--double", "0", "--unlisted", "0", "--withheld", "0", "--n-boot", "10",
            "--seed-set", "9", "--out", str(tmp_path / "o")]
    assert blind.main(argv) == 0
    root = tmp_path / "o" / "set9-cal1"
    (root / "0002-single" / "verdict.json").unlink()
    shutil.rmtree(root / "0001-single")                       # not even made yet
    capsys.readouterr()

    def no_runs(*a, **k):
        raise AssertionError("--score-finished ran a twin")

    monkeypatch.setattr(blind, "make_twin", no_runs)
    monkeypatch.setattr(blind, "diagnose", no_runs)
    assert blind.main(argv + ["--score-finished"]) == 0
    out = capsys.readouterr().out
    assert "# partial: 1 of 3 twins have a verdict" in out
    assert len(json.loads((root / "scores-partial.json").read_text())) == 1
    assert not (root / "0002-single" / "verdict.json").exists() and not (root / "0001-single").exists()
