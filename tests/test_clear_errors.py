"""Clear messages where tracebacks were (issue 13, defects 9 and 10); each test failed before its fix."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem import scenario
from barleydem.campaign.campaign import Campaign
from barleydem.cli import main
from barleydem.scenario import ScenarioError, parse_overrides

TESTS = Path(__file__).parent
FAKE = TESTS / "data" / "scenarios" / "fake-plane.toml"


def cli(*args):
    r = CliRunner().invoke(main, [*map(str, args)])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.output
    return r


# ------------------------------------------------------------------ defect 9
def test_a_non_utf8_scenario_file_is_a_usage_error(tmp_path):
    f = tmp_path / "latin1.toml"
    f.write_bytes(FAKE.read_text().replace("analytic fake", "fake \u00e9").encode("latin-1"))
    r = cli("calibrate", "rigid", "--scenario", f, "--campaign", tmp_path / "c")
    assert r.exit_code == 2 and f"{f}: file: not UTF-8 text" in r.output
    assert not (tmp_path / "c").exists()


def test_contacts_from_an_unreadable_calibration_json(tmp_path):
    (tmp_path / "rigid").mkdir()
    (tmp_path / "rigid" / "calibration.json").write_text('{"status": "calibrated"')
    r = cli("calibrate", "flexible", "--contacts", tmp_path / "rigid", "--campaign", tmp_path / "c")
    assert r.exit_code == 2 and "calibration.json is unreadable" in r.output
    (tmp_path / "rigid" / "calibration.json").write_text('[1, 2]')
    r = cli("calibrate", "flexible", "--contacts", tmp_path / "rigid", "--campaign", tmp_path / "c")
    assert r.exit_code == 2 and "is unreadable" in r.output


def test_a_corrupt_scenario_json_in_a_campaign(counter, tmp_path):
    Campaign(tmp_path / "c", scenario.load(str(FAKE))).close()
    (tmp_path / "c" / "scenario.json").write_text("{garbage")
    r = cli("calibrate", "rigid", "--scenario", FAKE, "--campaign", tmp_path / "c")
    assert r.exit_code == 2 and "scenario.json is unreadable" in r.output and "move it away" in r.output


def test_a_campaign_folder_that_cannot_be_made(counter, tmp_path):
    (tmp_path / "file").write_text("not a folder")
    r = cli("calibrate", "rigid", "--scenario", FAKE, "--campaign", tmp_path / "file" / "c")
    assert r.exit_code == 2 and "cannot use this folder as a campaign" in r.output


def test_run_with_an_output_folder_that_cannot_be_made(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    r = cli("run", "bend", "--scenario", TESTS / "data" / "scenarios" / "tiny-flexible.toml",
            "--out", tmp_path / "file" / "runs")
    assert r.exit_code == 1 and "error: " in r.output


def test_reading_a_real_repose_run_with_bad_dumps_is_a_result_error(tiny_repose_run, tmp_path):
    """A real LIGGGHTS run folder, its final dump given an inf coordinate, then truncated, then removed."""
    from barleydem.runner import BadDump, BadOutput, read_outputs
    from barleydem.virtual import get_test

    sc, root, result = tiny_repose_run
    run = tmp_path / "run"
    shutil.copytree(result["run_dir"], run)
    test = get_test("repose")
    assert read_outputs(test, run, sc.params, 3)["angle_deg"] == pytest.approx(result["angle_deg"])
    dump = run / "final.liggghts"
    lines = dump.read_text().splitlines()
    header = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS"))
    cols = lines[header].split()[2:]
    row = lines[header + 1].split()
    row[cols.index("x")] = "inf"
    dump.write_text("\n".join([*lines[:header + 1], " ".join(row), *lines[header + 2:]]) + "\n")
    with pytest.raises(BadOutput, match="OverflowError|ValueError") as exc:
        read_outputs(test, run, sc.params, 3)
    assert exc.value.kind == "bad_output"
    dump.write_text("\n".join(lines[: header + 5]) + "\n")         # truncated mid-frame
    with pytest.raises(BadDump) as exc:
        read_outputs(test, run, sc.params, 3)
    assert exc.value.kind == "bad_dump" and "final.liggghts" in str(exc.value)
    dump.unlink()
    with pytest.raises(BadDump, match="final.liggghts"):
        read_outputs(test, run, sc.params, 3)


# ------------------------------------------------------------------ defect 10
def _csv(tmp_path, text: str) -> Path:
    f = tmp_path / "t.csv"
    f.write_text(text)
    return f


def test_analyze_a_header_only_table(tmp_path):
    r = cli("analyze", _csv(tmp_path, "A,B,y\n"), "-r", "y")
    assert r.exit_code == 2 and "no data rows" in r.output


def test_analyze_a_factor_column_with_one_bad_cell_is_named(tmp_path):
    rows = "".join(f"{a},{b},{a + 2 * b}\n" for a, b in [(-1, -1), (1, -1), (-1, 1), (1, 1), (0, 0)])
    f = _csv(tmp_path, "A,B,y\n" + rows.replace("1,1,3", "1,oops,3"))
    r = cli("analyze", f, "-r", "y")
    assert r.exit_code == 2 and "'B'" in r.output and "'oops'" in r.output and "line 5" in r.output


def test_analyze_duplicate_column_names(tmp_path):
    r = cli("analyze", _csv(tmp_path, "A,A,y\n-1,1,2\n1,-1,3\n-1,-1,1\n1,1,4\n"), "-r", "y")
    assert r.exit_code == 2 and "column 'A' appears twice" in r.output


def test_analyze_a_constant_response(tmp_path):
    r = cli("analyze", _csv(tmp_path, "A,B,y\n-1,-1,5\n1,-1,5\n-1,1,5\n1,1,5\n0,0,5\n"), "-r", "y")
    assert r.exit_code == 2 and "response 'y' does not vary" in r.output


@pytest.mark.parametrize("alpha", ["0", "1", "-0.1", "nan", "2"])
def test_analyze_alpha_range(tmp_path, alpha):
    r = cli("analyze", TESTS / "data" / "doe" / "bbd3_5centres.csv", "-r", "angle", "--reduced", "--alpha", alpha)
    assert r.exit_code == 2 and "--alpha" in r.output


def test_duplicate_set_options_are_refused():
    with pytest.raises(ScenarioError, match=r"--set: x7: given twice"):
        parse_overrides(("x7=1e12", "x7=2e12"))
    r = cli("run", "bend", "--scenario", TESTS / "data" / "scenarios" / "tiny-flexible.toml",
            "--set", "x7=1e12", "--set", "x7=2e12")
    assert r.exit_code == 2 and "given twice" in r.output
    assert json.loads(json.dumps(parse_overrides(("a=1", "b=2")))) == {"a": 1, "b": 2}
