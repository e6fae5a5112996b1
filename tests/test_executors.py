"""Executors: the local pool and a Dask LocalCluster run the same campaign to the same tables.

The Dask cluster is the session's ``dask_cluster`` (2 workers on loopback, in this process);
the kill -9 test runs the campaign in a subprocess that connects to it as a client.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from conftest import kill_midway_and_resume
import goldens
from fake_engine import invocations
from barleydem import scenario
from barleydem.calibration.study import run_calibration
from barleydem.campaign.campaign import Campaign
from barleydem.campaign.executors import DASK_DEFAULTS, DaskExecutor, ExecutorError
from barleydem.cli import main

TESTS = Path(__file__).parent
FAKE = TESTS / "data" / "scenarios" / "fake-plane.toml"
TINY_BEND = TESTS / "data" / "scenarios" / "tiny-flexible.toml"
TIMING = ["wall_s", "engine_cpu_s"]


def table(path: Path) -> pd.DataFrame:
    """A campaign table without its timing columns (everything else must be identical)."""
    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    return df.drop(columns=[c for c in TIMING if c in df.columns])


def scheduler_address(client) -> str:
    return client.scheduler.address


@pytest.mark.engine
def test_real_bend_stage_through_dask_matches_the_local_pool(dask_cluster, tmp_path):
    sc = scenario.load(str(TINY_BEND))
    f = sc.factor("x7")
    points = [{"x7": f.low}, {"x7": f.high}]
    dask_st = Campaign(tmp_path / "dask", sc, executor=DaskExecutor(client=dask_cluster)).run_stage(
        "pb", points, [[-1.0], [1.0]], ["x7"], [f.low], [f.high])
    local_st = Campaign(tmp_path / "local", sc, jobs=2).run_stage(
        "pb", points, [[-1.0], [1.0]], ["x7"], [f.low], [f.high])
    assert [r.status for r in dask_st.records] == ["ok", "ok"] and dask_st.n_engine_runs == 2
    for d, loc in zip(dask_st.records, local_st.records):
        assert d.run_id == loc.run_id and d.seed == loc.seed
        assert d.response == pytest.approx(loc.response, rel=1e-9) and d.response > 0
        assert d.engine_cpu_s > 0            # a real LAMMPS run took CPU on the worker
        assert (tmp_path / "dask" / "runs" / f"bend-{d.run_id}" / "result.json").is_file()
    pd.testing.assert_frame_equal(table(tmp_path / "dask" / "results.csv"), table(tmp_path / "local" / "results.csv"))
    # stiffer bonds, higher peak: the stage measured something
    assert dask_st.records[1].response > dask_st.records[0].response


def test_fake_campaign_through_dask_named_in_the_machine_section_gives_the_local_tables(counter, dask_cluster,
                                                                                        tmp_path):
    # the flat fake stops after screening (exit 3): 4 pilot + 24 runs are enough to compare the tables
    local = goldens.fake_variant(tmp_path, "fake-flat", params="ca = 0.0\ncb = 0.0\ncc = 0.0\ncaa = 0.0\n")
    dask = tmp_path / "fake-flat-dask.toml"
    dask.write_text(local.read_text().replace("[machine]\n", f'[machine]\nexecutor = "dask"\n'
                                              f'scheduler = "{scheduler_address(dask_cluster)}"\n'))
    for sc, camp in ((local, "local"), (dask, "dask")):
        r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(sc), "--campaign", str(tmp_path / camp),
                                      "--jobs", "2"], catch_exceptions=False)
        assert r.exit_code == 3 and "no factor has an effect" in r.output, r.output
        assert ("Dask scheduler tcp://127.0.0.1:" in r.output) == (camp == "dask")
    assert len(invocations(counter)) == 2 * (4 + 24)
    for name in ("results.csv", "designs/01_pb.csv"):
        pd.testing.assert_frame_equal(table(tmp_path / "dask" / name), table(tmp_path / "local" / name))
    cal = [json.loads((tmp_path / c / "calibration.json").read_text()) for c in ("local", "dask")]
    assert goldens._cpu(cal[0]["message"]) == goldens._cpu(cal[1]["message"])   # the runs' CPU differs


def test_executor_usage_errors(counter, tmp_path):
    quick = dataclasses.replace(DASK_DEFAULTS, connect_timeout_s=1.0)
    base = ["calibrate", "rigid", "--scenario", str(FAKE), "--campaign", str(tmp_path / "c")]
    r = CliRunner().invoke(main, [*base, "--executor", "dask"])
    assert r.exit_code == 2 and "needs --scheduler" in r.output
    r = CliRunner().invoke(main, [*base, "--executor", "local", "--scheduler", "tcp://127.0.0.1:1"])
    assert r.exit_code == 2 and "--scheduler is for --executor dask" in r.output
    r = CliRunner().invoke(main, [*base, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"], obj=quick)
    assert r.exit_code == 1 and "cannot reach the Dask scheduler" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "c").exists()
    with pytest.raises(ExecutorError, match="needs a scheduler"):
        DaskExecutor("")
    bad = tmp_path / "bad.toml"
    bad.write_text(FAKE.read_text().replace("[machine]\n", '[machine]\nscheduler = "tcp://a b"\n'))
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(bad)])
    assert r.exit_code == 2 and "machine.scheduler" in r.output


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory):
    """An uninterrupted local campaign of fake-quick (its own invocation log): (scenario file, folder).

    One seed per point keeps it short (~45 runs through all five stages)."""
    import fake_engine
    fake_engine.install()
    folder = tmp_path_factory.mktemp("reference")
    sc = goldens.fake_variant(folder, "fake-quick", calibration="replicates = 1\n")
    with pytest.MonkeyPatch.context() as mp:   # the library, as the CLI runs it, without the report's figures
        mp.setenv("FAKE_DEM_COUNTER", str(folder / "invocations.txt"))
        with Campaign(folder / "ref", scenario.load(str(sc)), jobs=2) as camp:
            run_calibration(camp).write(folder / "ref" / "calibration.json")
    return sc, folder / "ref"


@pytest.mark.parametrize("kind", ["local", "dask"])
def test_kill_9_midway_loses_nothing_repeats_nothing_and_gives_the_same_tables(counter, dask_cluster, tmp_path,
                                                                               slow_reference, kind):
    sc, ref = slow_reference
    camp = tmp_path / "camp"
    cmd = [sys.executable, str(TESTS / "fake_cli.py"), "calibrate", "rigid", "--scenario", str(sc),
           "--campaign", str(camp), "--jobs", "2"]
    if kind == "dask":
        cmd += ["--executor", "dask", "--scheduler", scheduler_address(dask_cluster)]
    done_before = kill_midway_and_resume(cmd, dict(os.environ), camp, 16)  # inside the steepest path (PB has 12)
    inv = invocations(counter)
    assert done_before and done_before <= set(inv)
    for name in done_before:                                        # 0 lost, 0 repeated
        assert inv.count(name) == 1, f"{name} finished before the kill and ran again"
    if kind == "dask":  # runs in flight at the kill went on on the workers; the resumed tasks waited for them
        assert len(inv) == len(set(inv)), "a run was executed twice"
    for name in ("results.csv", *(f"designs/{p.name}" for p in (ref / "designs").glob("*.csv"))):
        pd.testing.assert_frame_equal(table(camp / name), table(ref / name), obj=name)
    cal = [json.loads((c / "calibration.json").read_text()) for c in (ref, camp)]
    assert len(cal[0]["run_counts"]) >= 3, "the kill should fall inside a multi-stage campaign"
    assert cal[0]["chosen"] == cal[1]["chosen"] and cal[0]["status"] == cal[1]["status"]
    assert cal[0]["runs_total"] == cal[1]["runs_total"] == len(set(inv))


def test_a_lost_worker_reruns_the_run_with_its_seed(counter, tmp_path):
    """An executor whose first task dies with its worker: the run goes again, same seed, no failure recorded."""
    import concurrent.futures

    from barleydem.campaign.executors import LocalExecutor

    class LosesOne(LocalExecutor):
        n = 0

        def submit(self, fn, *args):
            self.n += 1
            if self.n == 1:
                fut = concurrent.futures.Future()
                fut.set_exception(ConnectionResetError("worker gone"))
                return fut
            return super().submit(fn, *args)

        def lost(self, exc):
            return isinstance(exc, ConnectionResetError)

    sc = scenario.load(str(FAKE))
    f = sc.factors
    pts = [{x.id: x.natural(0.0) for x in f}]
    st = Campaign(tmp_path / "c", sc, policy="abort", executor=LosesOne(2)).run_stage("path", pts)
    assert [r.status for r in st.records] == ["ok", "ok"]
    assert all(r.attempt == 0 and not r.failed_attempts for r in st.records)
    assert len(invocations(counter)) == 2 and not list((tmp_path / "c" / "runs").glob("*/FAILED.json"))
