"""Property-based fuzz of the scenario loader (hypothesis): load, or exit 2 naming file and key.

Inputs are the tiny bend scenario with one to three random edits (a value replaced by any TOML
value, including NaN, inf, huge integers, injection strings, lists and tables; a key deleted; an
unknown key added; a factor id replaced by random text), and arbitrary bytes.  For each:

* the loader returns a Scenario, or raises ScenarioError whose message starts with the file and
  the key; no other exception, ever;
* a refused file makes ``barleydem calibrate`` exit 2 with that message and creates no campaign
  folder; an accepted one opens a campaign whose frozen scenario.json and scenario.toml are both
  complete (``Campaign`` runs nothing until a stage starts).

There is no physical-data reader (``barleydem/diagnosis/physical.py``) in this tree yet, so only the
loader is fuzzed.  Bounded (``max_examples``) so the default run stays fast.
"""
from __future__ import annotations

import json
import math
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from barleydem import scenario
from barleydem.campaign.campaign import Campaign
from barleydem.cli import main
from barleydem.scenario import ScenarioError

TINY = Path(__file__).parent / "data" / "scenarios" / "tiny-flexible.toml"
BASE = tomllib.loads(TINY.read_text())
SECTIONS = {"scenario", "params", "factors", "target", "calibration", "machine", "file", "syntax"}
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                    derandomize=True)

toml_values = st.recursive(
    st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=True, allow_infinity=True),
              st.text(max_size=20), st.sampled_from(["x7", "../x", "$(touch /tmp/pwned)", "a;b", "\n", "1e400"])),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=2),
    max_leaves=4)


def _paths(d: dict, prefix=()) -> list[tuple]:
    out = []
    for k, v in d.items():
        out.append((*prefix, k))
        if isinstance(v, dict):
            out += _paths(v, (*prefix, k))
    return out


PATHS = _paths(BASE)


@st.composite
def edited(draw) -> dict[str, Any]:
    doc = json.loads(json.dumps(BASE))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = doc
        for k in path[:-1]:
            parent = parent.get(k) if isinstance(parent, dict) else None
        if not isinstance(parent, dict):
            continue
        op = draw(st.sampled_from(["set", "set", "delete", "add", "rename"]))
        if op == "set":
            parent[path[-1]] = draw(toml_values)
        elif op == "delete":
            parent.pop(path[-1], None)
        elif op == "add":
            parent[draw(st.text(min_size=1, max_size=8))] = draw(toml_values)
        elif path[-1] in parent:
            parent[draw(st.text(min_size=1, max_size=12))] = parent.pop(path[-1])
    return doc


def _check(path: Path, root: Path) -> None:
    try:
        sc = scenario.load(str(path))
    except ScenarioError as exc:
        assert str(exc).startswith(f"{path}: {exc.key}: "), str(exc)
        top = _top_keys(path)
        assert exc.key and (exc.key in top or exc.key.split(".")[0].split("[")[0] in SECTIONS | set(top)), exc.key
        r = CliRunner().invoke(main, ["calibrate", "flexible", "--scenario", str(path), "--campaign", str(root)])
        assert r.exit_code == 2, (r.output, r.exception)
        assert str(path) in r.output and exc.key in r.output and "Traceback" not in r.output
        assert not root.exists(), "a refused scenario left a campaign folder"
        return
    # accepted: the numbers are validated, the name is a plain folder name
    assert all(math.isfinite(f.low) and math.isfinite(f.high) and f.low < f.high for f in sc.factors)
    assert "/" not in sc.name and sc.name not in (".", "..")
    with Campaign(root, sc):
        pass
    frozen = json.loads((root / "scenario.json").read_text())
    assert frozen["name"] == sc.name and (root / "scenario.toml").stat().st_size > 0


def _top_keys(path: Path) -> list[str]:
    try:
        return list(tomllib.loads(path.read_text()))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return []


def _with(section: str, key: str, value) -> dict:
    doc = json.loads(json.dumps(BASE))
    doc[section][key] = value
    return doc


@SETTINGS
@given(edited())
@example(_with("scenario", "test", ["bend"]))     # found by this test: TypeError (unhashable list) before the fix
def test_edited_scenarios_load_or_are_refused_naming_file_and_key(doc):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_text(tomli_w.dumps(doc))
        _check(path, Path(tmp) / "camp")


@SETTINGS
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_arbitrary_bytes_are_refused_naming_the_file(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_bytes(data)
        _check(path, Path(tmp) / "camp")
