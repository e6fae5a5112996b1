"""Behaviour is unchanged: fresh fake-engine campaigns and analyze outputs equal the golden copies.

The golden files under tests/golden/ were written by ``python tests/golden/regenerate.py``
(see ``tests/goldens.py`` for what is normalised); a deliberate change of behaviour
regenerates them in the same commit.  Numbers agree within ``goldens.REL_TOL`` (last-digit
differences between CPUs and BLAS builds are not behaviour); text, counts and decisions exactly.
"""
from __future__ import annotations

import shutil

import pytest

import goldens
from conftest import digits5


@pytest.mark.parametrize("name", list(goldens.CAMPAIGNS))
def test_fake_campaign_matches_golden(name, counter, tmp_path):
    fresh = goldens.run_campaign(name, tmp_path)
    for fname, text in fresh.items():
        want = (goldens.GOLDEN / "campaigns" / name / fname).read_text()
        diff = goldens.difference(text, want)
        assert diff is None, f"{name}/{fname} differs from the golden copy: {diff}"


@pytest.mark.parametrize("as_json", [False, True], ids=["text", "json"])
@pytest.mark.parametrize("name", list(goldens.ANALYZE))
def test_analyze_matches_golden(name, as_json):
    want = (goldens.GOLDEN / "analyze" / f"{name}.{'json' if as_json else 'txt'}").read_text()
    diff = goldens.difference(goldens.run_analyze(name, as_json), want)
    assert diff is None, diff


def test_every_golden_file_exists():
    missing = [f for f in goldens.golden_files() if not (goldens.GOLDEN / f).is_file()]
    assert not missing, f"run python tests/golden/regenerate.py: missing {missing}"


@pytest.mark.parametrize("name", ["fake-plane-2f", "fake-far"])
def test_report_command_rewrites_the_same_report(name, counter, tmp_path):
    from click.testing import CliRunner

    from barleydem.cli import main

    goldens.run_campaign(name, tmp_path)
    camp = tmp_path / "camp"
    written = (camp / "report.md").read_text()
    (camp / "report.md").unlink()
    for png in (camp / "report").glob("*.png"):
        png.unlink()
    r = CliRunner().invoke(main, ["report", str(camp)])
    assert r.exit_code == 0, r.output
    assert (camp / "report.md").read_text() == written
    # published without its run folders (as docs/data/campaigns/*), the design CSVs carry the responses
    shutil.rmtree(camp / "runs")
    (camp / "report.md").unlink()
    r = CliRunner().invoke(main, ["report", str(camp)])
    assert r.exit_code == 0, r.output
    assert digits5((camp / "report.md").read_text()) == digits5(written)
    if name == "fake-plane-2f":
        assert {p.name for p in (camp / "report").glob("*.png")} == {
            "pareto.png", "path.png", "contour_a_b.png", "verification.png", "inverse_region.png"}


def test_report_command_refuses_what_is_not_a_finished_campaign(counter, tmp_path):
    from click.testing import CliRunner

    from barleydem.cli import main

    r = CliRunner().invoke(main, ["report", str(tmp_path / "nowhere")])
    assert r.exit_code == 2 and "no such campaign folder" in r.output
    r = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "not a finished calibration campaign (no calibration.json)" in r.output
    (tmp_path / "calibration.json").write_text('{"status": "running"}')
    r = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "not a calibration record" in r.output
    assert not (tmp_path / "report.md").exists()


def test_report_command_names_a_missing_stage_design(counter, tmp_path):
    from click.testing import CliRunner

    from barleydem.cli import main

    goldens.run_campaign("fake-far", tmp_path)
    (tmp_path / "camp" / "designs" / "01_pb.csv").unlink()
    r = CliRunner().invoke(main, ["report", str(tmp_path / "camp")])
    assert r.exit_code == 2 and "the design of stage 01_pb is missing" in r.output


def test_the_golden_comparison_tolerates_last_digits_only():
    want = '{"f": 64.37283393216923, "id": "059cf76bbb5e84d4", "runs": 52, "status": "calibrated"}'
    assert goldens.difference(want.replace("3216923", "321694").replace("059cf76bbb5e84d4", "89f264362198174a"),
                              want) is None
    assert goldens.difference(want.replace("64.37", "64.38"), want) is not None      # a real change
    assert goldens.difference(want.replace("52", "53"), want) is not None            # a count
    assert goldens.difference(want.replace("52", "52000001"), want) is not None      # exactly, however large
    assert goldens.difference(want.replace("calibrated", "stopped"), want) is not None  # a decision
