"""What a new user meets first: both names of each model, "did you mean", an example in every help, `make help`."""
from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from barleydem import cli, scenario
from barleydem.fields import did_you_mean
from barleydem.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]


def invoke(*args: str):
    return CliRunner().invoke(cli.main, list(args))


def test_did_you_mean_names_the_closest_or_nothing():
    assert did_you_mean("span_m", ["span_mm", "smooth_mm", "gap_mm"]) == "; did you mean 'span_mm'?"
    assert did_you_mean("X9", ["x7", "x9"]) == "; did you mean 'x9'?"
    assert did_you_mean("zzzz", ["span_mm", "gap_mm"]) == ""


@pytest.mark.parametrize("args, hint", [
    (["run", "bend", "--scenario", "quick-flexibel"], "did you mean 'quick-flexible'?"),
    (["run", "bend", "--set", "span_m=30"], "did you mean 'span_mm'?"),
    (["calibrate", "flexibel"], "did you mean 'flexible'?"),
    (["params", "--test", "bnd"], "did you mean 'bend'?"),
    (["synth", "flexible", "--effect", "initial_bw=-1", "--out", "x.csv"], "did you mean 'initial_bow'?"),
    (["synth", "flexible", "--condition", "span=30", "--out", "x.csv"], "did you mean 'span_mm'?"),
    (["analyz", "x.csv"], "did you mean 'analyze'?"),
])
def test_a_mistyped_name_gets_did_you_mean(args, hint):
    res = invoke(*args)
    assert res.exit_code == 2 and hint in res.output and "Traceback" not in res.output, res.output


def test_a_mistyped_column_of_analyze_gets_did_you_mean(tmp_path):
    table = tmp_path / "t.csv"
    table.write_text("A,B,angle\n-1,-1,30\n1,-1,31\n-1,1,33\n1,1,35\n0,0,32\n")
    res = invoke("analyze", str(table), "-r", "angel")
    assert res.exit_code == 2 and "did you mean 'angle'?" in res.output


@pytest.mark.parametrize("section, line, hint", [
    ("[params]", "span_m = 30.0", "params.span_m: unknown key; allowed keys are: "),
    ("[params]", "[paramz]", "paramz: unknown section; "),
    ("[scenario]", "descripton = 'x'", "scenario.descripton: unknown key; "),
])
def test_a_mistyped_scenario_key_gets_did_you_mean(tmp_path, section, line, hint):
    f = tmp_path / "t.toml"
    head = "[scenario]\nname = 't'\ntest = 'bend'\nbase = 'quick-flexible'\n"
    f.write_text(head + (f"{line}\n" if section == "[scenario]" else f"{section}\n{line}\n"))
    with pytest.raises(ScenarioError) as err:
        scenario.load(str(f))
    msg = str(err.value)
    assert hint in msg and re.search(r"; did you mean '(span_mm|params|description)'\?$", msg), msg


@pytest.mark.parametrize("cmd, a, b, key, want", [
    ("run", "bend", "flexible", "test", "bend"),
    ("run", "repose", "rigid", "test", "repose"),
    ("calibrate", "flexible", "bend", "mode", "flexible"),
    ("calibrate", "rigid", "repose", "mode", "rigid"),
    ("synth", "flexible", "bend", "mode", "flexible"),
    ("diagnose", "rigid", "repose", "mode", "rigid"),
])
def test_both_names_of_a_model_are_accepted(cmd, a, b, key, want):
    command = cli.load_command(cmd)
    extra = {"synth": ["--out", "x.csv"], "diagnose": ["--physical", "x.csv"]}.get(cmd, [])
    for name in (a, b):
        ctx = command.make_context(cmd, [name, *extra])
        assert ctx.params[key] == want


def test_params_takes_the_model_name_too():
    assert invoke("params", "--test", "rigid").output == invoke("params", "--test", "repose").output


def _helps():
    """(command path, click command) of every command and store's sub-commands."""
    for name in cli.COMMANDS:
        cmd = cli.load_command(name)
        subs = getattr(cmd, "commands", {})
        yield [name], cmd
        for sub, c in subs.items():
            yield [name, sub], c


@pytest.mark.parametrize("path, cmd", list(_helps()), ids=lambda x: " ".join(x) if isinstance(x, list) else "")
def test_every_help_has_an_example_that_parses(path, cmd):
    res = invoke(*path, "-h")
    assert res.exit_code == 0, res.output
    examples = [ln.strip() for ln in res.output.splitlines() if ln.strip().startswith(f"barleydem {path[0]}")]
    assert examples, res.output
    for ex in examples:
        words = shlex.split(ex.split("#", 1)[0])
        assert words[:1 + len(path)] == ["barleydem", *path], ex
        args = words[1 + len(path):]
        if isinstance(cmd, click.Group):   # the group's examples call its sub-commands
            cmd.commands[args[0]].make_context(args[0], args[1:])
        else:
            cmd.make_context(path[-1], args)


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_help_lists_every_documented_target():
    out = subprocess.run(["make", "-s", "help"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    documented = re.findall(r"(?m)^([a-z0-9-]+):[^=\n]*## ", (ROOT / "Makefile").read_text())
    listed = re.findall(r"(?m)^  ([a-z0-9-]+) ", out)
    assert documented and listed == documented
    assert "bench-startup" in listed and "help" in listed
