"""The CLI starts without the heavy libraries: they are imported where they are used.

Structural, not timed: a fresh interpreter imports every command module (and lists every
parameter, as `barleydem params` does) and then none of the libraries that take seconds to
import may be in ``sys.modules``.  ``benchmarks/cli_startup.py`` measures the wall time.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from barleydem import cli

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("statsmodels", "scipy", "pandas", "sklearn", "matplotlib", "dask", "distributed", "meshio", "cv2")


def _loaded_after(code: str) -> list[str]:
    """Heavy top-level packages in ``sys.modules`` after ``code`` runs in a fresh interpreter."""
    probe = code + f"\nimport json, sys\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_every_command_module_imports_without_heavy_libraries():
    imports = "\n".join(f"import barleydem.cli.{module}" for module, _, _ in cli.COMMANDS.values())
    assert _loaded_after("import barleydem.cli\n" + imports) == []


def test_help_and_params_listing_run_without_heavy_libraries():
    code = ("from click.testing import CliRunner\nfrom barleydem.cli import main\n"
            "for args in (['--help'], ['calibrate', '--help'], ['params'], ['params', '--scenario', 'quick-rigid']):\n"
            "    r = CliRunner().invoke(main, args)\n"
            "    assert r.exit_code == 0, (args, r.output)\n")
    assert _loaded_after(code) == []


def test_command_table_matches_the_commands():
    """The listing `barleydem --help` prints without importing is the commands that load."""
    for name in cli.COMMANDS:
        cmd = cli.load_command(name)
        assert cmd.name == name
    res = CliRunner().invoke(cli.main, ["--help"])
    assert res.exit_code == 0
    for name, (_, _, short) in cli.COMMANDS.items():
        assert f"{name} " in res.output and short.split()[0] in res.output


@pytest.mark.parametrize("args", [["-h"], ["run", "-h"], ["store", "-h"], ["store", "pack", "-h"],
                                  ["calibrate", "-h"], ["params", "-h"]])
def test_dash_h_is_help(args):
    res = CliRunner().invoke(cli.main, args)
    assert res.exit_code == 0, res.output
    assert "Usage:" in res.output and "Show this message and exit." in res.output


def test_mistyped_command_gets_did_you_mean():
    res = CliRunner().invoke(cli.main, ["calibrat", "flexible"])
    assert res.exit_code == 2
    assert "did you mean 'calibrate'?" in res.output
