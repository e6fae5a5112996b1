"""benchmarks/peers.py on the fake engine: runs counted, one shared store, resume, first hits.

The scenario (tests/data/scenarios/fake-peers.toml) has no noise, so every response is the
fake's known true response and each first hit can be recomputed from the runs' values alone.
One benchmark (study, random search, a second random search with the same seeds, CMA-ES) is
run once per module: interrupted after a few engine runs, resumed, then replayed.
"""
from __future__ import annotations

import json
import math
import logging
import os
import shutil
import sys
from pathlib import Path

import pytest

import fake_engine
from barleydem import runner, scenario
from barleydem.calibration.record import ANSWER_STATUSES

TESTS = Path(__file__).resolve().parent
BENCH = TESTS.parent / "benchmarks"
sys.path.insert(0, str(BENCH))

import peers  # noqa: E402
import peers_methods  # noqa: E402
from peers_harness import (METHODS, Evaluation, Method, Outcome, Settings, distinct_cpu, register,  # noqa: E402
                           run_repeat)

SCENARIO = TESTS / "data" / "scenarios" / "fake-peers.toml"
BUDGET, TOL, TARGET = 8, 0.01, 13.0
STUDY_BUDGET = 28                     # the study's sequence needs 24 runs on fake-peers (4 of them the pilot)


def require(module: str, extra: str) -> None:
    """Skip when ``module`` is missing, naming the extra that installs it; in CI a missing
    module of the ``test`` extra is a broken install, not a skip."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        if extra == "test" and os.environ.get("CI"):
            pytest.fail(f"{module} is not installed although the 'test' extra lists it (pip install -e '.[test]')")
        pytest.skip(f"{module} is not installed: pip install -e '.[{extra}]'")


fake_engine.install()          # fake-peers is a scenario of the fake test
register(Method("random-again", peers_methods.run_random, description="random search again, same seeds (tests)"))


class Interrupt(Exception):
    pass


def settings(out: Path, budget: int = BUDGET, **kw) -> Settings:
    return Settings(scenario.load(str(SCENARIO)), out, budget=budget, tolerance=TOL, verify_runs=2,
                    cma_popsize=4, jobs=2, **kw)


def bench(out: Path, execute=runner.execute, store: Path | None = None):
    """The module's benchmark: the study (its own budget), then the black-box methods."""
    methods = ["random", "random-again", "cma-es"]          # without cma, CMA-ES is skipped with a note
    o_study, _ = peers.run_benchmark(settings(out, STUDY_BUDGET, execute=execute, store_dir=store), ["study"])
    o_rest, notes = peers.run_benchmark(settings(out, execute=execute, store_dir=store), methods, repeats=2)
    return o_study + o_rest, notes


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The benchmark interrupted after 12 engine runs, resumed, and replayed from the store."""
    fake_engine.install()
    tmp = tmp_path_factory.mktemp("peers")
    counter = tmp / "invocations.txt"
    old = os.environ.get("FAKE_DEM_COUNTER")
    os.environ["FAKE_DEM_COUNTER"] = str(counter)
    try:
        calls = {"n": 0}

        def flaky(*a, **k):
            calls["n"] += 1
            if calls["n"] > 12:                      # inside the study's Box-Behnken stage
                raise Interrupt("simulated interruption")
            return runner.execute(*a, **k)

        out = tmp / "bench"
        with pytest.raises(Interrupt):
            bench(out, flaky)
        before = {p.parent.name for p in (out / "runs").glob("*/result.json")}
        n_before = len(fake_engine.invocations(counter))
        outcomes, notes = bench(out)
        n_after = len(fake_engine.invocations(counter))
        # replay: results/ removed, the store kept: every repeat is derived again from stored runs
        shutil.rmtree(out / "results")
        replayed, _ = bench(out)
        n_replay = len(fake_engine.invocations(counter))
    finally:
        if old is None:
            os.environ.pop("FAKE_DEM_COUNTER", None)
        else:
            os.environ["FAKE_DEM_COUNTER"] = old
    return {"out": out, "outcomes": outcomes, "notes": notes, "replayed": replayed, "before": before,
            "counter": counter, "n_before": n_before, "n_after": n_after, "n_replay": n_replay}


def by(outcomes, method):
    return [o for o in outcomes if o.method == method]


def true_first_hit(outcome: Outcome) -> int | None:
    """The first budgeted run whose TRUE response (from its factor values) is within 1 % of the target."""
    sc = scenario.load(str(SCENARIO))
    for e in outcome.runs():
        if abs(fake_engine.true_response(sc.with_params(e.values).params) - TARGET) <= TOL * TARGET:
            return e.index
    return None


# ------------------------------------------------------------------ bookkeeping on the fake engine
def test_resume_after_interruption_repeats_no_run(run):
    inv = fake_engine.invocations(run["counter"])
    assert run["n_before"] == 12
    assert len(inv) == len(set(inv)), "a run was executed twice"
    assert run["before"] <= set(inv[:run["n_before"]])
    assert run["n_replay"] == run["n_after"], "replaying from the store ran the engine"
    # the replay derives the same runs, first hits and answers
    for a, b in zip(run["outcomes"], run["replayed"]):
        assert (a.method, a.repeat) == (b.method, b.repeat)
        assert [e.run_id for e in a.evaluations] == [e.run_id for e in b.evaluations]
        assert a.answer == b.answer and a.first_hit(TARGET, TOL) == b.first_hit(TARGET, TOL)


def test_one_shared_store_and_runs_counted_once(run):
    out, outcomes = run["out"], run["outcomes"]
    stored = {p.parent.name.split("-", 1)[1] for p in (out / "runs").glob("*/result.json")}
    asked = {e.run_id for o in outcomes for e in o.evaluations}
    assert asked == stored                                     # every run is in the one store ...
    assert not list((out / "campaigns").glob("*/runs/*"))      # ... and none in a campaign's own runs/
    n, cpu = distinct_cpu(outcomes)
    assert n == len(stored) == len(set(fake_engine.invocations(run["counter"])))
    cpu_by_run = {}
    for p in (out / "runs").glob("*/result.json"):
        cpu_by_run[p.parent.name.split("-", 1)[1]] = json.loads(p.read_text())["engine_cpu_s"]
    assert cpu == pytest.approx(sum(cpu_by_run.values()))
    # the same seeds again: the same runs, all counted as that method's runs, none run again
    first, again = by(outcomes, "random"), by(outcomes, "random-again")
    for a, b in zip(first, again):
        assert [e.run_id for e in a.evaluations] == [e.run_id for e in b.evaluations]
        assert len(b.runs()) == len(a.runs()) and b.first_hit(TARGET, TOL) == a.first_hit(TARGET, TOL)
    assert distinct_cpu(first + again) == distinct_cpu(first)
    rows = {r["method"]: r for r in peers.summarise(outcomes, settings(out))}
    assert rows["random-again"]["runs_median"] == rows["random"]["runs_median"]


def test_budget_and_stopping_rules(run):
    for o in run["outcomes"]:
        hit = o.first_hit(TARGET, TOL)
        budget = STUDY_BUDGET if o.method == "study" else BUDGET
        assert 0 < len(o.runs()) <= budget
        assert [e.index for e in o.runs()] == list(range(1, len(o.runs()) + 1))
        if o.method in ("random", "random-again", "cma-es"):
            batch = 4 if o.method == "cma-es" else 2          # popsize 4; random: a batch per job
            # they stop at the batch holding the first hit, else at the budget
            assert len(o.runs()) == (min(BUDGET, math.ceil(hit / batch) * batch) if hit else BUDGET)
    study = by(run["outcomes"], "study")[0]
    cal = json.loads((run["out"] / "campaigns" / "study-r1" / "calibration.json").read_text())
    assert cal["status"] in ANSWER_STATUSES and len(study.runs()) == cal["runs_total"]


def test_study_budget_cap_returns_no_answer(run):
    """A budget below the sequence's needs stops it: no answer, exactly the budget in runs (all cached)."""
    n = len(fake_engine.invocations(run["counter"]))
    s = settings(run["out"].parent / "capped", 9, store_dir=run["out"] / "runs")
    o = run_repeat(s, METHODS["study"], 1, None)
    assert len(o.runs()) == 9 and all(e.cached for e in o.runs())
    assert o.answer is None and o.verified is None and "budget of 9 runs used" in o.status
    assert len(fake_engine.invocations(run["counter"])) == n


def test_first_hits_match_the_known_true_response(run):
    sc = scenario.load(str(SCENARIO))
    hits = 0
    for o in run["outcomes"]:
        for e in o.evaluations:                                # noise 0: the response is the truth
            assert e.response == pytest.approx(fake_engine.true_response(sc.with_params(e.values).params))
        assert o.first_hit(TARGET, TOL) == true_first_hit(o)
        hits += o.first_hit(TARGET, TOL) is not None
    assert hits >= 3


def test_answers_and_their_verification(run):
    sc = scenario.load(str(SCENARIO))
    for o in run["outcomes"]:
        assert o.answer is not None, o.status
        truth = fake_engine.true_response(sc.with_params(o.answer).params)
        assert o.verified["mean"] == pytest.approx(truth)
        assert o.verified["rel_error_percent"] == pytest.approx(100 * (truth - TARGET) / TARGET)
        if o.method == "study":
            assert o.verified["how"].startswith("its own verification") and o.uncertainty.startswith("solution set")
        else:
            # the best run is the answer; deterministic fake: one new seed reproduced it, so one run
            best = min(o.runs(), key=lambda e: e.rel_error(TARGET))
            assert o.answer == best.values and o.verified["n"] == 1 and "deterministic" in o.verified["how"]
            assert [e.kind for e in o.evaluations].count("verify") == 1 and o.uncertainty == "none"


def test_cma_es_ran_with_its_settings(run):
    require("cma", "test")
    cma_runs = by(run["outcomes"], "cma-es")
    assert len(cma_runs) == 2 and cma_runs[0].settings["popsize"] == 4
    assert [e.coded for e in cma_runs[0].runs()] != [e.coded for e in cma_runs[1].runs()]  # seeds differ


def test_outputs_and_table(run, capsys):
    rows = peers.summarise(run["outcomes"], settings(run["out"]))
    peers.write_outputs(run["out"], rows, run["outcomes"], settings(run["out"]), run["notes"])
    doc = json.loads((run["out"] / "peers.json").read_text())
    assert [r["method"] for r in doc["rows"]][:3] == ["study", "random", "random-again"]
    assert doc["totals"]["distinct_runs"] == distinct_cpu(run["outcomes"])[0]
    csv_lines = (run["out"] / "peers.csv").read_text().splitlines()
    assert csv_lines[0].split(",")[:3] == ["method", "repeats", "hit_fraction"] and len(csv_lines) == len(rows) + 1
    text = peers.table(rows, BUDGET, TOL)
    assert "| study | 1 |" in text and "solution set" in text


# ------------------------------------------------------------------ summary arithmetic (no engine)
def _outcome(method, responses, verified=None, k=1):
    o = Outcome(method, k, k)
    o.evaluations = [Evaluation(i + 1, "run", {"a": 0.3}, 1, f"r{method}{k}{i}", y, 1.0) for i, y in enumerate(responses)]
    o.evaluations.append(Evaluation(0, "verify", {"a": 0.3}, 2, f"v{method}{k}", TARGET, 2.0))
    o.verified = verified
    return o


def test_first_hit_definition():
    o = _outcome("m", [20.0, None, 13.0 * 1.0101, 13.12, 13.0])
    assert o.first_hit(TARGET, TOL) == 4                       # 13.12 is 0.92 % off, 1.01 % is not; failed runs never hit
    assert _outcome("m", [20.0, 15.0]).first_hit(TARGET, TOL) is None   # verification runs are not searched


def test_summary_median_p90_and_misses():
    s = settings(Path("unused"))
    outs = [_outcome("m", [20.0] * (h - 1) + [13.0], {"rel_error_percent": e}, k)
            for k, (h, e) in enumerate([(3, 0.5), (5, -2.0), (9, 0.1), (4, 0.9)], 1)]
    outs.append(_outcome("m", [20.0] * 10, None, 5))           # a miss: counts as more than the budget
    (row,) = peers.summarise(outs, s)
    assert row["hit_fraction"] == 0.8 and row["first_hit_median"] == 5.0
    assert math.isinf(row["first_hit_p90"])                     # nearest rank: the 5th of 5
    assert row["verified_error_median_percent"] == pytest.approx(0.7)
    assert row["verified_within_tolerance"] == pytest.approx(3 / 5)
    assert row["verify_runs"] == 5 and row["engine_cpu_s"] == pytest.approx(sum(len(o.evaluations) - 1 for o in outs)
                                                                             + 2.0 * 5)
    assert "| m | 5 | 0.80 | 5 | >10 | 0.70 % | 0.60 |" in peers.table([row], 10, TOL)


def test_missing_module_skips_with_a_note(tmp_path):
    register(Method("needs-nothing-there", peers_methods.run_random, requires=("no_such_module_peers",),
                    install_hint="pip install no-such-module"))
    outs, notes = peers.run_benchmark(settings(tmp_path), ["needs-nothing-there"])
    assert outs == [] and notes == ["needs-nothing-there: skipped: no_such_module_peers not importable here "
                                    "(pip install no-such-module)"]
    with pytest.raises(KeyError, match="unknown method"):
        peers.run_benchmark(settings(tmp_path), ["no-such-method"])
    import importlib.util
    if importlib.util.find_spec("barleydem.calibration.adaptive") is None:
        _, notes = peers.run_benchmark(settings(tmp_path), ["adaptive"])
        assert "adaptive: skipped" in notes[0] and "issue 12" in notes[0]


@pytest.mark.bench
def test_grainlearning_with_its_workarounds(tmp_path, counter):
    """GrainLearning (optional: the [bench] extra): Halton start shared by both repeats, a hit found."""
    require("grainlearning", "bench")
    s = settings(tmp_path / "gl", budget=12, gl_samples=6)
    outs, _ = peers.run_benchmark(s, ["grainlearning"], gl_repeats=2)
    assert len(outs) == 2
    for o in outs:
        assert len(o.runs()) <= 12 and o.first_hit(TARGET, TOL) == true_first_hit(o)
        assert o.answer is not None and o.uncertainty.startswith("posterior mean")
        # workaround 1 (the error report): its error tolerance stops it at the end of the iteration
        # holding the first hit (GrainLearning's own error divides by the observation's range, 0 for
        # one scalar, and scikit-learn's mean_absolute_error then refuses the inf: ValueError)
        hit = o.first_hit(TARGET, TOL)
        assert hit is not None and len(o.runs()) == math.ceil(hit / 6) * 6
        assert o.status.startswith("hit its error tolerance") and "iterations finished" in o.status
    # the unscrambled Halton start is the same for both seeds: run once, counted in both repeats
    a, b = ([e.run_id for e in o.runs()[:6]] for o in outs)
    assert a == b and all(e.cached for e in outs[1].runs()[:6])
    inv = fake_engine.invocations(counter)
    assert len(inv) == len(set(inv)) == distinct_cpu(outs)[0]


def test_every_budgeted_run_logs_a_progress_line(tmp_path, caplog):
    """A benchmark of hours shows where it is: one line per budgeted run, with its error."""
    fake_engine.install()
    with caplog.at_level(logging.INFO, logger="peers"):
        outs, _ = peers.run_benchmark(settings(tmp_path, 6), ["random"], repeats=1)
    lines = [r.getMessage() for r in caplog.records if ": run " in r.getMessage()]
    n = len(outs[0].runs())
    assert n >= 1 and len(lines) == n
    # two runs side by side finish in either order
    assert sorted(int(x.split(": run ")[1].split()[0]) for x in lines) == list(range(1, n + 1))
    assert all(x.startswith("random repeat 1: run ") and " of at most 6: y " in x and x.endswith(" %)")
               for x in lines)


def test_first_repeat_runs_the_later_repeats_only(tmp_path):
    """A benchmark spread over sessions: the part from repeat 2 runs repeats 2.. with their own
    seeds, the same as the whole benchmark's repeats 2..; a deterministic method is left to part 1."""
    fake_engine.install()
    whole, _ = peers.run_benchmark(settings(tmp_path / "a", 6), ["random"], repeats=3)
    part, notes = peers.run_benchmark(settings(tmp_path / "b", 6), ["random", "study"], repeats=3, first_repeat=2)
    assert [o.repeat for o in part] == [2, 3]
    assert [[e.values for e in o.runs()] for o in part] == [[e.values for e in o.runs()] for o in whole[1:]]
    assert notes == ["study: deterministic, run once by the part from repeat 1 (not this one, from 2)"]
    with pytest.raises(ValueError, match="numbered from 1"):
        peers.run_benchmark(settings(tmp_path / "c", 6), ["random"], first_repeat=0)


def test_the_verified_error_carries_the_roughness_and_the_target_error():
    """One verified answer's 95 % interval against a hand Welch calculation: the roughness (2 % of the
    mean, 1000 df) once, the target's mean of 5 repeats at cv 2 % (fake-peers: 13 +- 0.26)."""
    from scipy import stats

    s = settings(Path("unused"))
    mean = 13.13
    iv = peers.verified_interval({"mean": mean}, s, (0.02, 1000, "given"))
    a, b = (0.02 * mean) ** 2, (0.02 * TARGET) ** 2 / 5
    df = (a + b) ** 2 / (a ** 2 / 1000 + b ** 2 / 4)
    hw = 100 * stats.t.ppf(0.975, df) * math.sqrt(a + b) / TARGET
    assert iv == pytest.approx([100 * (mean - TARGET) / TARGET - hw, 100 * (mean - TARGET) / TARGET + hw], rel=1e-6)
    # without a roughness the interval is not stated (it would be the target's alone, too narrow)
    assert peers.verified_interval({"mean": mean}, s, None) is None


def test_the_table_states_the_interval_of_the_median_repeat():
    s = settings(Path("unused"))
    outs = [_outcome("m", [13.0], {"rel_error_percent": e, "mean": TARGET * (1 + e / 100)}, k)
            for k, e in enumerate([0.5, -6.0, 0.1], 1)]
    (row,) = peers.summarise(outs, s, (0.02, 1000, "given"))
    lo, hi = peers.verified_interval(outs[0].verified, s, (0.02, 1000, "given"))   # median |error| 0.5: repeat 1
    assert row["verified_interval_half_width_percent"] == pytest.approx((hi - lo) / 2)
    assert f"0.50 % (+-{(hi - lo) / 2:.1f} %)" in peers.table([row], 10, TOL)
    assert peers.summarise(outs, s)[0]["verified_interval_half_width_percent"] is None


@pytest.mark.parametrize("text", ["x", "2.2:0", "150", "nan"])
def test_a_bad_roughness_option_is_refused(text):
    with pytest.raises(ValueError, match="PERCENT"):
        peers.parse_roughness(text, settings(Path("unused")))
    assert peers.parse_roughness("2.23:217", settings(Path("unused")))[:2] == (pytest.approx(0.0223), 217)


def test_peers_interval_restates_given_errors(tmp_path, capsys):
    import peers_interval

    args = ["--scenario", str(SCENARIO), "--store", str(tmp_path / "runs"), "--errors", "0.5,-0.5"]
    (tmp_path / "runs").mkdir()
    assert peers_interval.main(args) == 2 and "fewer than" in capsys.readouterr().err      # empty store: no roughness
    assert peers_interval.main(args + ["--roughness", "2:1000"]) == 0
    out = capsys.readouterr().out
    iv = peers.verified_interval({"mean": TARGET * 1.005}, settings(tmp_path), (0.02, 1000, "x"))
    assert f"[{iv[0]:+.2f}, {iv[1]:+.2f}] %" in out and "verified error -0.50 %" in out
