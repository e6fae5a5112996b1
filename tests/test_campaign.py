"""The campaign store against the fake engine: design CSVs, results.csv, resume, failures."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fake_engine import invocations
from barleydem import scenario
from barleydem.campaign.campaign import Campaign, CampaignAborted, CampaignError, derive_seed, scenario_hash
from barleydem.doe.design import rsm_design

FAKE = Path(__file__).parent / "data" / "scenarios" / "fake-plane.toml"


def fake_scenario(tmp_path, **params):
    """fake-plane with [params] overrides (a new file, so the scenario is self-contained)."""
    text = FAKE.read_text()
    extra = "".join(f"{k} = {v!r}\n" for k, v in params.items())
    text = text.replace("[params]\n", "[params]\n" + extra)
    f = tmp_path / f"fake-{abs(hash(extra)) % 10**8}.toml"
    f.write_text(text)
    return scenario.load(str(f))


def pb_points(sc):
    from barleydem.doe import design
    D = design.plackett_burman(len(sc.factors), sc.calibration.pb_runs)
    pts = [{f.id: f.natural(z) for f, z in zip(sc.factors, row)} for row in D]
    return D, pts, [f.id for f in sc.factors], [f.low for f in sc.factors], [f.high for f in sc.factors]


def test_seeds_are_deterministic_and_distinct():
    seeds = {derive_seed(s, p, r, a) for s in ("01_pb", "02_path") for p in range(12) for r in range(3)
             for a in range(2)}
    assert len(seeds) == 2 * 12 * 3 * 2
    assert derive_seed("01_pb", 3, 1) == derive_seed("01_pb", 3, 1)
    assert all(1 <= s < 2**31 - 1 for s in seeds)


def test_design_csv_and_results_csv(counter, tmp_path):
    sc = scenario.load(str(FAKE))
    camp = Campaign(tmp_path / "c", sc, jobs=2)
    D, pts, fids, lo, hi = pb_points(sc)
    st = camp.run_stage("pb", pts, D, fids, lo, hi)
    df = pd.read_csv(tmp_path / "c" / "designs" / "01_pb.csv")
    assert len(df) == 12 * sc.calibration.replicates
    assert {"stage", "point", "replicate", "seed", "run_id", "status", "a_coded", "a", "y"} <= set(df.columns)
    assert (df["status"] == "ok").all()
    np.testing.assert_allclose(df.groupby("point")["a_coded"].first().to_numpy(), D[:, 0])
    for _, row in df.iterrows():  # every row's run id names a finished run folder
        assert (tmp_path / "c" / "runs" / f"fake-{row.run_id}" / "result.json").is_file()
    res = pd.read_csv(tmp_path / "c" / "results.csv")
    assert len(res) == len(df) and set(res["run_id"]) == set(df["run_id"])
    np.testing.assert_allclose(res.sort_values("run_id")["y"], df.sort_values("run_id")["y"])
    # the fake's noise-free response is recovered up to its noise (sd 0.3)
    assert np.abs(res["y"] - res["y_true"]).max() < 5 * 0.3
    assert st.summary()["runs"] == len(df) and len(invocations(counter)) == len(df)
    # frozen scenario with its hash
    frozen = json.loads((tmp_path / "c" / "scenario.json").read_text())
    assert frozen["hash"] == scenario_hash(sc) and (tmp_path / "c" / "scenario.toml").is_file()


def test_rerun_repeats_nothing(counter, tmp_path, executor):
    sc = scenario.load(str(FAKE))
    D, pts, fids, lo, hi = pb_points(sc)
    Campaign(tmp_path / "c", sc, jobs=2, executor=executor).run_stage("pb", pts, D, fids, lo, hi)
    n = len(invocations(counter))
    st = Campaign(tmp_path / "c", sc, jobs=2, executor=executor).run_stage("pb", pts, D, fids, lo, hi)
    assert len(invocations(counter)) == n
    assert st.n_cached == n and st.n_engine_runs == 0


def test_other_scenario_in_the_same_folder_is_refused(counter, tmp_path):
    sc = scenario.load(str(FAKE))
    Campaign(tmp_path / "c", sc)
    with pytest.raises(CampaignError, match="another scenario"):
        Campaign(tmp_path / "c", sc.with_params({"noise_sd": 0.5}))


def test_failed_runs_leave_failed_json_and_retry_with_new_seed(counter, tmp_path, executor):
    sc = fake_scenario(tmp_path, fail_rate=0.3)
    D, pts, fids, lo, hi = pb_points(sc)
    st = Campaign(tmp_path / "c", sc, jobs=2, policy="retry", max_retries=5, executor=executor).run_stage(
        "pb", pts, D, fids, lo, hi)
    failed = sorted((tmp_path / "c" / "runs").glob("*/FAILED.json"))
    assert failed, "fail_rate 0.3 should make some runs fail"
    rec = json.loads(failed[0].read_text())
    assert rec["kind"] == "engine_failed" and "fake engine fault" in rec["message"]
    assert st.n_failed == len(failed)
    assert all(r.status == "ok" for r in st.records)          # every replicate got a result
    retried = [r for r in st.records if r.failed_attempts]
    assert retried and all(r.attempt >= 1 and r.seed == derive_seed(r.stage, r.point, r.replicate, r.attempt)
                           for r in retried)
    n = len(invocations(counter))
    # resume: finished and failed runs are both taken from disk (a crash is data)
    st2 = Campaign(tmp_path / "c", sc, jobs=2, policy="retry", max_retries=5).run_stage(
        "pb", pts, D, fids, lo, hi)
    assert len(invocations(counter)) == n and st2.n_failed == st.n_failed


def test_drop_policy(counter, tmp_path, executor):
    sc = fake_scenario(tmp_path, fail_rate=0.3)
    D, pts, fids, lo, hi = pb_points(sc)
    st = Campaign(tmp_path / "c", sc, jobs=2, policy="drop", executor=executor).run_stage("pb", pts, D, fids, lo, hi)
    dropped = [r for r in st.records if r.status == "dropped"]
    assert dropped and st.n_dropped == len(dropped) == st.n_failed
    df = pd.read_csv(tmp_path / "c" / "designs" / "01_pb.csv")
    assert (df["status"] == "dropped").sum() == len(dropped)
    assert len(pd.read_csv(tmp_path / "c" / "results.csv")) == len(st.records) - len(dropped)


def test_abort_policy_finishes_the_batch_then_raises(counter, tmp_path, executor):
    sc = fake_scenario(tmp_path, fail_rate=0.3)
    D, pts, fids, lo, hi = pb_points(sc)
    camp = Campaign(tmp_path / "c", sc, jobs=2, policy="abort", executor=executor)
    with pytest.raises(CampaignAborted, match="failure policy is 'abort'") as exc:
        camp.run_stage("pb", pts, D, fids, lo, hi)
    st = camp.stages[0]
    assert len(invocations(counter)) == len(st.records)      # the batch went on
    assert {r.status for r in st.records} == {"ok", "failed"}
    assert len(exc.value.failures) == sum(r.status == "failed" for r in st.records)


def test_rsm_designs():
    d3, name3 = rsm_design(3, 5)
    assert d3.shape == (17, 3) and name3 == "Box-Behnken"
    d2, _ = rsm_design(2, 3)
    assert d2.shape == (11, 2) and len({tuple(r) for r in d2}) == 9
    d1, _ = rsm_design(1, 2)
    assert sorted(set(d1[:, 0])) == [-1.0, 0.0, 1.0]


def test_a_shared_specimen_gives_every_distinct_point_the_replicates_seeds(counter, tmp_path, monkeypatch):
    """A test whose seed is a prepared specimen (the repose test's shared packing): replicate r of
    every distinct point of a stage gets one seed (the packing is made once per replicate), a
    repeated point (a second centre) gets seeds of its own, and topping a point up keeps the rule."""
    import fake_engine

    monkeypatch.setattr(fake_engine.FakeTest, "seed_shared_across_points", lambda self, p: True, raising=False)
    sc = scenario.load(str(FAKE))
    camp = Campaign(tmp_path / "c", sc, jobs=2)
    D, pts, fids, lo, hi = pb_points(sc)
    centre = {f.id: f.natural(0.0) for f in sc.factors}
    st = camp.run_stage("pb", [centre, *pts[:3], centre], np.vstack([np.zeros((1, len(fids))), D[:3],
                                                                     np.zeros((1, len(fids)))]),
                        fids, lo, hi, replicates=2)
    seeds = {(r.point, r.replicate): r.seed for r in st.records}
    for r in range(2):
        assert len({seeds[(p, r)] for p in range(4)}) == 1          # the distinct points share replicate r's seed
        assert seeds[(4, r)] not in {seeds[(p, q)] for p in range(4) for q in range(2)}  # the repeated centre
    assert seeds[(0, 0)] == derive_seed("01_pb", 0, 0) and seeds[(4, 1)] == derive_seed("01_pb", 1, 1)
    camp.add_replicates(st, 3, range(1, 4))
    assert {r.seed for r in st.records if r.replicate == 2} == {derive_seed("01_pb", 0, 2)}
    # without the shared specimen (the default) every point has its own seeds, as before
    monkeypatch.setattr(fake_engine.FakeTest, "seed_shared_across_points", lambda self, p: False, raising=False)
    st2 = Campaign(tmp_path / "c2", sc, jobs=2).run_stage("pb", pts[:3], D[:3], fids, lo, hi, replicates=1)
    assert [r.seed for r in st2.records] == [derive_seed("01_pb", p, 0) for p in range(3)]


def test_merged_length_counts_overlaps_once():
    from barleydem.campaign.campaign import merged_length

    assert merged_length([]) == 0.0
    # by hand: [0, 10] u [5, 12] = 12; [20, 25] separate; [21, 22] inside it; a reversed span ignored
    assert merged_length([(5, 12), (0, 10), (20, 25), (21, 22), (30, 29)]) == pytest.approx(17.0)


def test_active_wall_time_is_the_union_of_the_runs_intervals_over_invocations(counter, tmp_path):
    """Two invocations (a stage, then another stage after a 'night'): the runs' intervals come from
    their spec.json and result.json times, so the gap between the invocations does not count."""
    import os

    sc = scenario.load(str(FAKE))
    camp = Campaign(tmp_path / "c", sc, jobs=2)
    D, pts, fids, lo, hi = pb_points(sc)
    st = camp.run_stage("pb", pts[:2], D[:2], fids, lo, hi)
    later = Campaign(tmp_path / "c", sc, jobs=2)  # the resumed campaign sees the first stage too
    later.run_stage("pb", pts[:2], D[:2], fids, lo, hi)
    st2 = later.run_stage("path", pts[2:3], D[2:3], fids, lo, hi)
    runs = [r for s in (st, st2) for r in s.records]
    assert len(runs) == 2 * sc.calibration.replicates + sc.calibration.replicates
    t0 = 1.0e9
    pb = [r for r in runs if r.stage.endswith("pb")]
    path = [r for r in runs if r.stage.endswith("path")]
    # by hand: the pb runs start 30 s apart and last 60 s (a chain of overlaps: 30 (n - 1) + 60 s);
    # the path runs, 10 h later, 100 s apart and 60 s long (disjoint: 60 s each)
    times = {r.run_id: t0 + 30.0 * i for i, r in enumerate(pb)}
    times.update({r.run_id: t0 + 36000.0 + 100.0 * j for j, r in enumerate(path)})
    for rid, a in times.items():
        d = tmp_path / "c" / "runs" / f"fake-{rid}"
        os.utime(d / "spec.json", (a, a))
        os.utime(d / "result.json", (a + 60.0, a + 60.0))
    assert later.active_wall_s() == pytest.approx(30.0 * (len(pb) - 1) + 60.0 + 60.0 * len(path))


def test_a_seed_salt_gives_a_campaign_seeds_of_its_own_and_none_keeps_todays(counter, tmp_path):
    sc = scenario.load(str(FAKE))
    D, pts, fids, lo, hi = pb_points(sc)
    seeds = {}
    for salt in ("", "twin1", "twin2"):
        camp = Campaign(tmp_path / f"c{salt}", sc, jobs=2, seed_salt=salt)
        camp.run_stage("pb", pts[:2], D[:2], fids, lo, hi)
        seeds[salt] = pd.read_csv(tmp_path / f"c{salt}" / "designs" / "01_pb.csv")["seed"].tolist()
    assert seeds[""] == [derive_seed("01_pb", p, r) for p in range(2) for r in range(sc.calibration.replicates)]
    assert not set(seeds["twin1"]) & set(seeds[""]) and not set(seeds["twin1"]) & set(seeds["twin2"])
    assert Campaign(tmp_path / "d", sc, seed_salt="twin1").seed("01_pb", 0, 0, 1) not in seeds["twin1"]
