"""Scenario files (TOML) validated into frozen dataclasses.

A scenario describes one virtual test set-up and its calibration::

    [scenario]   name, test ("repose" | "bend"), description
    [params]     every physical and numerical parameter of the virtual test;
                 the allowed keys, types, units and ranges are the fields of the
                 test's ``Params`` dataclass (see ``barleydem.virtual``)
    [factors.ID] param, low, high, label      (one table per calibration factor)
    [target]     response, value, cv_percent, repeats, values
    [calibration] replicates, pb_runs, ...
    [machine]    timeout_s, executable

Every error names the file, the key and the allowed range or choices
(:class:`ScenarioError`); the CLI turns it into exit status 2.
"""
from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from .box import Box
from .fields import ScenarioError, build, check_value, spec  # noqa: F401 - re-exported for older callers
from .paths import SCENARIO_DIR


@dataclass(frozen=True)
class Factor:
    """A calibration factor: a parameter of the test varied between coded -1 and +1."""

    id: str
    param: str
    low: float
    high: float
    label: str = ""

    @property
    def box(self) -> Box:
        """The one-factor box of this factor."""
        return Box((self.id,), (self.low,), (self.high,))

    def natural(self, coded: float) -> float:
        """Coded level -> natural value."""
        return float(self.box.to_natural([coded])[0])

    def coded(self, natural: float) -> float:
        """Natural value -> coded level."""
        return float(self.box.to_coded([natural])[0])


@dataclass(frozen=True)
class Target:
    """The physical measurement the calibration matches."""

    response: str = spec(doc="name of the simulated response matched to the target")
    value: float = spec(doc="physical mean")
    cv_percent: float = spec(0.0, 100.0, default=0.0, doc="coefficient of variation of the physical repeats")
    repeats: int = spec(1, 1000, default=1, doc="number of physical repeats")
    values: tuple[float, ...] = spec(default=(), doc="the individual physical results, when known")


@dataclass(frozen=True)
class Calibration:
    """Settings of the calibration sequence (PB -> steepest ascent -> BBD -> verification)."""

    replicates: int = spec(1, 200, default=1, doc="independent seeds averaged per design point")
    pb_runs: int = spec(4, 64, default=12, doc="Plackett-Burman run count")
    path_step: float = spec(0.05, 2.0, default=0.5, doc="steepest-ascent step of the largest factor, coded units")
    path_max_steps: int = spec(1, 20, default=6, doc="maximum steepest-ascent steps")
    bbd_centers: int = spec(1, 20, default=5, doc="Box-Behnken centre points")
    alpha: float = spec(0.001, 0.5, default=0.05, doc="significance level")
    verify_runs: int = spec(1, 200, default=5, doc="verification runs at the chosen and the rounded point")
    round_decimals: tuple[int, ...] = spec(0, 12, default=(), doc="decimals per factor for the rounded point")


@dataclass(frozen=True)
class Machine:
    """Where and how the engine runs (overridable by environment variables)."""

    timeout_s: float = spec(1.0, 7 * 86400.0, default=7200.0, unit="s", doc="wall-time limit of one engine run")
    executable: str = spec(default="", doc="engine executable (empty: found on PATH)")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: one virtual test and its calibration settings."""

    name: str
    test: str
    description: str
    source: str
    params: Any
    factors: tuple[Factor, ...]
    target: Target | None
    calibration: Calibration
    machine: Machine

    @property
    def box(self) -> Box:
        """The box of every factor, in the scenario's order."""
        return Box.from_factors(self.factors)

    def factor(self, fid: str) -> Factor:
        """The factor with id ``fid``."""
        for f in self.factors:
            if f.id == fid:
                return f
        raise KeyError(fid)

    def with_params(self, overrides: Mapping[str, Any], source: str = "--set") -> "Scenario":
        """A copy with parameters replaced (names may be parameter names or factor ids)."""
        if not overrides:
            return self
        by_factor = {f.id: f.param for f in self.factors}
        table = dataclasses.asdict(self.params)
        known = {f.name: f for f in fields(type(self.params))}
        for key, value in overrides.items():
            name = by_factor.get(key, key)
            if name not in known:
                allowed = ", ".join(sorted(known) + sorted(by_factor))
                raise ScenarioError(source, key, f"unknown parameter; allowed names are: {allowed}")
            label = key if key == name else f"{key} ({name})"
            table[name] = check_value(type(self.params), name, value, source, label)
        params = build(type(self.params), table, source, "params")
        return dataclasses.replace(self, params=params)


_SECTIONS = ("scenario", "params", "factors", "target", "calibration", "machine")


def resolve(name_or_path: str) -> Path:
    """A scenario name (``quick-rigid``) or a path to a TOML file -> the file's path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(str(p), "file", "no such scenario file")
        return p
    cand = SCENARIO_DIR / f"{name_or_path}.toml"
    if not cand.is_file():
        names = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
        raise ScenarioError(name_or_path, "scenario", f"no such scenario; known names: {', '.join(names)}")
    return cand


def load(name_or_path: str) -> Scenario:
    """Load and validate a scenario by name or path."""
    path = resolve(name_or_path)
    source = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "syntax", str(exc)) from None
    return from_dict(data, source)


def from_dict(data: Mapping[str, Any], source: str) -> Scenario:
    """Validate an already parsed scenario table."""
    from .virtual import get_test  # late import: virtual tests import this module

    for key in data:
        if key not in _SECTIONS:
            raise ScenarioError(source, key, f"unknown section; allowed sections are: {', '.join(_SECTIONS)}")
    head = data.get("scenario")
    if not isinstance(head, Mapping):
        raise ScenarioError(source, "scenario", "missing [scenario] table with name and test")
    for key in head:
        if key not in ("name", "test", "description"):
            raise ScenarioError(source, f"scenario.{key}", "unknown key; allowed keys are: description, name, test")
    name = head.get("name")
    if not isinstance(name, str) or not name:
        raise ScenarioError(source, "scenario.name", "expected a non-empty string")
    test_name = head.get("test")
    try:
        test = get_test(test_name)
    except KeyError as exc:
        raise ScenarioError(source, "scenario.test", str(exc.args[0])) from None
    description = head.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(source, "scenario.description", "expected a string")

    params = build(test.Params, data.get("params", {}), source, "params")
    param_names = {f.name for f in fields(test.Params)}

    factors = []
    ftable = data.get("factors", {})
    if not isinstance(ftable, Mapping):
        raise ScenarioError(source, "factors", "expected tables [factors.ID]")
    for fid, t in ftable.items():
        key = f"factors.{fid}"
        if not isinstance(t, Mapping):
            raise ScenarioError(source, key, "expected a table with param, low, high")
        for k in t:
            if k not in ("param", "low", "high", "label"):
                raise ScenarioError(source, f"{key}.{k}", "unknown key; allowed keys are: high, label, low, param")
        pname = t.get("param")
        if pname not in param_names:
            raise ScenarioError(source, f"{key}.param", f"{pname!r} is not a parameter of the {test_name} test; "
                                f"allowed: {', '.join(sorted(param_names))}")
        low = check_value(test.Params, pname, t.get("low"), source, f"{key}.low")
        high = check_value(test.Params, pname, t.get("high"), source, f"{key}.high")
        if not isinstance(low, float) or not high > low:
            raise ScenarioError(source, key, f"need numeric low < high, got low={low!r} high={high!r}")
        label = t.get("label", "")
        if not isinstance(label, str):
            raise ScenarioError(source, f"{key}.label", "expected a string")
        factors.append(Factor(fid, pname, low, high, label))

    target = None
    if "target" in data:
        target = build(Target, data["target"], source, "target")
        if target.response not in test.RESPONSES:
            raise ScenarioError(source, "target.response",
                                f"{target.response!r} is not a response of the {test_name} test; "
                                f"allowed: {', '.join(test.RESPONSES)}")
    calibration = build(Calibration, data.get("calibration", {}), source, "calibration")
    if calibration.round_decimals and len(calibration.round_decimals) != len(factors):
        raise ScenarioError(source, "calibration.round_decimals",
                            f"expected one value per factor ({len(factors)}), got {len(calibration.round_decimals)}")
    machine = build(Machine, data.get("machine", {}), source, "machine")
    return Scenario(name, test_name, description, source, params, tuple(factors), target, calibration, machine)


def parse_overrides(items: tuple[str, ...]) -> dict[str, Any]:
    """``NAME=VALUE`` strings (CLI ``--set``) -> dict; VALUE is read as a TOML value."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ScenarioError("--set", item, "expected NAME=VALUE")
        name, raw = item.split("=", 1)
        name = name.strip()
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()  # a bare word, e.g. a choice such as cdt
        out[name] = value
    return out
