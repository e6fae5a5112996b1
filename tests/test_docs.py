"""The README, the Makefile, .ci/run and `--help` say the same thing as the code."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem.cli import main
from barleydem.cli.calibrate import TESTS
from conftest import digits5

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
MAKEFILE = (ROOT / "Makefile").read_text()
MEASUREMENTS = (ROOT / "docs" / "measurements.md").read_text()


def _commands(text: str) -> list[str]:
    """Shell commands of a block or script: comments and blank lines dropped."""
    out = []
    for line in text.splitlines():
        cmd = line.split("#", 1)[0].strip()
        if cmd and not cmd.startswith(("set ", "cd ")):
            out.append(" ".join(cmd.split()))
    return out


def _first_block() -> list[str]:
    return _commands(re.search(r"```sh\n(.*?)```", README, re.S).group(1))


def _targets() -> dict[str, str]:
    """Makefile target -> its recipe."""
    out, name = {}, None
    for line in MAKEFILE.splitlines():
        m = re.match(r"^([a-z0-9-]+):", line)
        if m:
            name = m.group(1)
            out[name] = ""
        elif name and line.startswith("\t"):
            out[name] += line + "\n"
    return out


def test_ci_runs_exactly_the_readme_commands_plus_nothing_else():
    ci = _commands((ROOT / ".ci" / "run").read_text())
    block = _first_block()
    assert ci == [c for c in block if c.startswith("make ")]
    assert ci[:2] == ["make install", "make test"]
    assert ci[2:] == ["make calibrate-tiny-rigid JOBS=2", "make calibrate-tiny-flexible JOBS=2"]


def test_readme_first_block_shows_the_main_job_on_its_default():
    block = _first_block()
    assert "barleydem calibrate flexible" in block
    assert TESTS["flexible"][1] == "quick-flexible"
    line = next(x for x in README.splitlines() if x.startswith("barleydem calibrate flexible "))
    assert "quick-flexible" in line and "37 min of engine CPU" in line


#: the guide pages the README links to (docs/measurements.md is the lab record, not a guide)
GUIDES = {name: (ROOT / "docs" / name).read_text() for name in
          ("model.md", "calibration.md", "statistics.md", "diagnosis.md", "peers.md", "scenarios.md", "architecture.md")}


def test_readme_is_a_short_guide_whose_links_exist():
    assert len(README.splitlines()) <= 150
    for link in re.findall(r"\]\(((?:docs)/[^)#]+)", README):
        assert (ROOT / link).exists(), link
    for name in GUIDES:
        assert f"docs/{name}" in README, name


def test_readme_costs_match_docs_measurements():
    guides = README + "".join(GUIDES.values())
    for number in ("37 min of engine CPU", "2197 s", "46 runs", "+0.10 %", "48 CPU-min", "2.7 min", "1.3 min", "217 s a run", "3.2 CPU-h", "2 h 9 min", "5.3 CPU-min",
                   "33.5", "5.9"):
        assert number in guides, number
        assert number.replace("5.9", "5.89") in MEASUREMENTS or number in MEASUREMENTS, number


def test_every_make_target_the_readme_names_exists():
    targets = _targets()
    named = set(re.findall(r"make ([a-z0-9-]+)", README))
    assert named and named <= set(targets), named - set(targets)


def test_paper_scenario_is_paper_rigid_300():
    t = _targets()
    assert "--scenario paper-rigid-300 " in t["precision-paper"]
    assert "--scenario paper-rigid " in t["precision-paper-450"]
    assert "--scenario paper-rigid-300 " in t["calibrate-rigid-paper"]
    res = CliRunner().invoke(main, ["calibrate", "--help"])
    assert res.exit_code == 0 and "paper-rigid-300" in res.output
    assert re.search(r"\| `paper-rigid-300` \| \*\*the paper scenario\*\*", README)


def test_tiny_targets_check_their_outcome():
    t = _targets()
    for name, engine in (("calibrate-tiny-rigid", "liggghts"), ("calibrate-tiny-flexible", "lammps")):
        assert "scripts/check_campaign.py" in t[name] and "--exit-code $$rc" in t[name], name
        assert f"--engine {engine}" in t[name] and "--expect " in t[name], name


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml"))
                         + sorted((ROOT / "tests" / "data" / "scenarios").glob("*.toml")), ids=lambda p: p.name)
def test_scenario_files_carry_no_measurement_log(path):
    """A scenario says what and why; measured numbers live in docs/measurements.md."""
    diary = re.compile(r"(?i)\bmeasured\b[^.\n]*\d|\d+ s (engine )?cpu|\bsd \d|\bseeds? \d+-\d+|\d+ min\b|"
                       r"\d+ of \d+ (stood|collapsed)")
    comments = [line.split("#", 1)[1] for line in path.read_text().splitlines() if "#" in line]
    hits = [c for c in comments if diary.search(c)]
    assert not hits, hits


@pytest.mark.parametrize("camp", sorted(p.name for p in (ROOT / "docs" / "data" / "campaigns").iterdir()))
def test_a_published_example_campaign_reports_what_is_committed(camp, tmp_path):
    """docs/data/campaigns/* (published by scripts/publish_campaign.sh, without run folders): the
    committed report is what `barleydem report` writes from the committed record and tables."""
    import shutil

    src = ROOT / "docs" / "data" / "campaigns" / camp
    shutil.copytree(src, tmp_path / camp)
    (tmp_path / camp / "report.md").unlink()
    r = CliRunner().invoke(main, ["report", str(tmp_path / camp)])
    assert r.exit_code == 0, r.output

    assert digits5((tmp_path / camp / "report.md").read_text()) == digits5((src / "report.md").read_text())
    assert {p.name for p in (src / "report").glob("*.png")} <= {p.name for p in (tmp_path / camp / "report").glob("*.png")}
