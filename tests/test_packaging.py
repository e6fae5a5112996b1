"""A wheel carries the scenario files and the engine templates, and the package finds them there.

In the repository they stay in scenarios/ and templates/ at the root; setup.py maps them into the
wheel as barleydem/data/scenarios and barleydem/data/templates (:mod:`barleydem.paths`).
"""
from __future__ import annotations

import fnmatch
import runpy
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from barleydem import paths

ROOT = Path(__file__).resolve().parents[1]


def _setup_args() -> dict:
    """The arguments setup.py passes to setuptools.setup (called on a stand-in)."""
    seen: dict = {}
    import setuptools

    real = setuptools.setup
    setuptools.setup = lambda **kw: seen.update(kw)
    try:
        runpy.run_path(str(ROOT / "setup.py"), run_name="__main__")
    finally:
        setuptools.setup = real
    return seen


def test_every_scenario_and_template_file_goes_into_the_wheel():
    args = _setup_args()
    for package, folder in (("barleydem.data.scenarios", "scenarios"), ("barleydem.data.templates", "templates")):
        assert args["package_dir"][package] == folder and package in args["packages"]
        files = [p.name for p in (ROOT / folder).iterdir() if p.is_file()]
        assert files
        missed = [f for f in files if not any(fnmatch.fnmatch(f, g) for g in args["package_data"][package])]
        assert not missed, f"{folder}/{missed} would be left out of the wheel: add its pattern to setup.py"
    subpackages = {f"barleydem.{p.parent.name}" for p in (ROOT / "barleydem").glob("*/__init__.py")}
    assert {"barleydem.engines", "barleydem.virtual", "barleydem.cli"} <= subpackages <= set(args["packages"])
    assert not [d.name for d in (ROOT / "barleydem").iterdir()                # a folder without __init__.py
                if d.is_dir() and d.name not in ("data", "__pycache__") and not (d / "__init__.py").is_file()]


def test_data_dir_prefers_the_wheels_copy_then_the_repository(tmp_path):
    pkg = tmp_path / "site" / "barleydem"
    (pkg / "data" / "templates").mkdir(parents=True)
    assert paths.data_dir("templates", package=pkg) == pkg / "data" / "templates"      # installed wheel
    assert paths.data_dir("scenarios", package=pkg) == tmp_path / "site" / "scenarios"  # source tree layout
    assert paths.data_dir("scenarios", package=pkg, home=tmp_path / "h") == tmp_path / "h" / "scenarios"
    # this checkout: the repository's folders
    assert paths.SCENARIO_DIR == ROOT / "scenarios" and paths.TEMPLATE_DIR == ROOT / "templates"


@pytest.mark.slow
def test_the_built_wheel_holds_them(tmp_path):
    """Builds the wheel (pip, with build isolation: needs the package index)."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(ROOT), "-w", str(tmp_path)],
                   check=True, capture_output=True)
    names = zipfile.ZipFile(next(tmp_path.glob("barleydem-*.whl"))).namelist()
    for folder in ("scenarios", "templates"):
        for f in (ROOT / folder).iterdir():
            assert f"barleydem/data/{folder}/{f.name}" in names
