"""Scenario files (TOML) validated into frozen dataclasses.

A scenario describes one virtual test set-up and its calibration::

    [scenario]   name, test ("repose" | "bend"), description, base (optional)
    [params]     every physical and numerical parameter of the virtual test;
                 the allowed keys, types, units and ranges are the fields of the
                 test's ``Params`` dataclass (see ``barleydem.virtual``)
    [factors.ID] param, low, high, label      (one table per calibration factor)
    [target]     response, value, cv_percent, repeats, values
    [calibration] replicates, pb_runs, ...
    [machine]    timeout_s, executable

A file with ``base = "NAME"`` (a scenario in ``scenarios/``) or ``base = "FILE.toml"``
(relative to the file) states only what differs from its base: tables merge key by key,
``[factors.ID]`` by id and then key by key (a child adds factors or changes one key of an
inherited one; it cannot remove one), and any other value, lists included, replaces the
base's value whole.  Chains are allowed; a cycle, a missing base or a based file without
its own ``name`` is refused.

Every error names the file, the key and the allowed range or choices
(:class:`ScenarioError`); the CLI turns it into exit status 2.
"""
from __future__ import annotations

import dataclasses
import keyword
import re
import tomllib
import typing
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from .box import Box
from .fields import ScenarioError, build, check_value, did_you_mean, spec  # noqa: F401 - re-exported for older callers
from .paths import SCENARIO_DIR
from .virtual import get_test


@dataclass(frozen=True)
class Factor:
    """A calibration factor: a parameter of the test varied between coded -1 and +1."""

    id: str
    param: str
    low: float
    high: float
    label: str = ""

    def natural(self, coded: float) -> float:
        """Coded level -> natural value (by the factor's one-factor :class:`~barleydem.box.Box`)."""
        return float(Box.from_factors((self,)).to_natural([coded])[0])

    def coded(self, natural: float) -> float:
        """Natural value -> coded level (by the factor's one-factor :class:`~barleydem.box.Box`)."""
        return float(Box.from_factors((self,)).to_coded([natural])[0])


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
    multiplicity: str = spec(default="holm", choices=("holm", "fdr_bh", "none"),
                             doc="screening error rate: holm (family-wise), fdr_bh (false discovery) or none")
    pb_centers: int = spec(0, 50, default=4, doc="seeds at the screening box centre, run first (the pilot)")
    relevant_effect: float = spec(0.0, None, default=0.0,
                                  doc="whole-range effect that must be found with 80 % power, response units "
                                      "(0: 10 % of |target value|)")
    equivalence_margin: float = spec(0.0, None, default=0.0,
                                     doc="difference from the target that matters, response units: the verification "
                                         "calls the answer equivalent when |sim - target| < margin is shown "
                                         "(0: 5 % of |target value|)")
    max_replicates: int = spec(0, 200, default=0, doc="cap of the planned seeds per point (0: replicates)")
    seed_sd: float = spec(0.0, None, default=0.0,
                          doc="prior seed sd for planning before any run (0: plan from the pilot)")
    # Keys of refinement and of the methods beyond the study.  A campaign's hash and record
    # leave them out while they are at their default (NEW_KEYS), so folders started before they
    # existed still resume, and records of campaigns that do not use them stay as they were.
    method: str = spec(default="study", choices=("study", "adaptive", "emulator"),
                       doc="calibration method: the study's sequence, the adaptive Gaussian-process one, or "
                           "history matching on an emulator over every heap (rigid)")
    tolerance_percent: float = spec(0.0, 50.0, default=1.0,
                                    doc="verification miss (percent of the target) that triggers refinement; "
                                        "a noisy response also allows its mean's t standard errors")
    refine_max: int = spec(0, 10, default=2, doc="refinement steps (new point, new verification) at most; 0 = none")
    deterministic: str = spec(default="auto", choices=("auto", "yes", "no"),
                              doc="the response has no seeded randomness (yes: one run where seeds would repeat "
                                  "it; auto: decided by the first repeats)")
    adaptive_factors: str = spec(default="", doc="adaptive: comma-separated factor ids (empty: every factor, "
                                                 "or the screening's significant ones with adaptive_screen)")
    adaptive_screen: bool = spec(default=False, doc="adaptive: run the study's Plackett-Burman screening first")
    adaptive_start: int = spec(0, 64, default=0, doc="adaptive: space-filling start points (0: factors + 1)")
    adaptive_max_runs: int = spec(2, 200, default=11,
                                  doc="adaptive: surrogate-stage design points at most (start included)")
    adaptive_p_stop: float = spec(0.5, 0.999, default=0.9,
                                  doc="adaptive: stop when the surrogate is this sure of a point inside the band")
    start_seed: int = spec(0, 2**31 - 1, default=0, doc="adaptive: seed of the start design")
    standing_columns: str = spec(default="exclude", choices=("exclude", "include"),
                                 doc="runs whose repose column stood (collapsed false): exclude = an outcome, counted "
                                     "and left out of every fit; include = analysed like heaps (only for heaps below "
                                     "the collapse rule's scale, such as a 12-stem layer that never leaves the tube)")
    emulator_factors: str = spec(default="", doc="emulator: comma-separated factor ids (empty: x2, x3, x5 where the "
                                                 "scenario has them, else every factor)")
    emulator_packings: int = spec(2, 200, default=12, doc="emulator: packings of the first wave (one block each)")
    emulator_per_packing: int = spec(1, 64, default=4, doc="emulator: design points run on each packing")
    emulator_waves: int = spec(1, 10, default=3, doc="emulator: waves in all (each after the first adds runs inside "
                                                     "the region not ruled out)")
    emulator_wave_packings: int = spec(1, 200, default=4, doc="emulator: packings of each later wave")
    emulator_cutoff: float = spec(1.0, 10.0, default=3.0, doc="emulator: implausibility below which a point is not "
                                                              "ruled out")
    emulator_discrepancy_percent: float = spec(0.0, 100.0, default=5.0,
                                               doc="emulator: model-discrepancy sd, percent of each target (what "
                                                   "the model may miss the physical test by at its best)")


#: calibration keys left out of hashes and records while at their default (see Calibration)
NEW_KEYS = ("equivalence_margin", "method", "tolerance_percent", "refine_max", "deterministic", "adaptive_factors",
            "adaptive_screen", "adaptive_start", "adaptive_max_runs", "adaptive_p_stop", "start_seed", "standing_columns",
            "emulator_factors", "emulator_packings", "emulator_per_packing", "emulator_waves", "emulator_wave_packings",
            "emulator_cutoff", "emulator_discrepancy_percent")


def calibration_dict(cal: Calibration) -> dict[str, Any]:
    """The calibration settings as a dict, without the :data:`NEW_KEYS` that are at their default."""
    defaults = {f.name: f.default for f in fields(Calibration)}
    return {k: v for k, v in dataclasses.asdict(cal).items() if k not in NEW_KEYS or v != defaults[k]}


@dataclass(frozen=True)
class Machine:
    """Where and how the engine runs (overridable by environment variables)."""

    timeout_s: float = spec(1.0, 7 * 86400.0, default=7200.0, unit="s", doc="wall-time limit of one engine run")
    executable: str = spec(default="", doc="engine executable (empty: found on PATH)")
    executor: str = spec(default="local", choices=("local", "dask"),
                         doc="where the runs go: local threads, or a Dask cluster (see docs/cluster.md)")
    scheduler: str = spec(default="", doc="Dask scheduler address tcp://HOST:PORT or scheduler file *.json")

    run_cost_s: float = spec(0.0, None, default=0.0, unit="s",
                             doc="engine CPU seconds of one run, for the plan (0: measured by the pilot)")
    budget_cpu_h: float = spec(0.0, None, default=0.0, unit="h",
                               doc="planned engine CPU-hours above which calibrate asks for --yes (0: no limit)")

    def check(self, source: str, section: str) -> None:
        """The scheduler is one address or file name (no spaces, no control characters)."""
        if self.scheduler and not _SCHEDULER.fullmatch(self.scheduler):
            raise ScenarioError(source, f"{section}.scheduler", f"expected an address such as tcp://HOST:8786 "
                                                               f"or a scheduler file path, got {self.scheduler!r}")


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
    #: the base files merged under this one (its base first), empty without ``base``
    bases: tuple[str, ...] = ()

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
        set_by: dict[str, str] = {}
        for key, value in overrides.items():
            name = by_factor.get(key, key)
            if name in set_by:
                raise ScenarioError(source, key, f"sets {name}, which {set_by[name]} sets too; give it once")
            set_by[name] = key
            if name not in known:
                allowed = ", ".join(sorted(known) + sorted(by_factor))
                raise ScenarioError(source, key, f"unknown parameter; allowed names are: {allowed}"
                                                 f"{did_you_mean(key, [*known, *by_factor])}")
            label = key if key == name else f"{key} ({name})"
            table[name] = check_value(type(self.params), name, value, source, label)
        params = build(type(self.params), table, source, "params")
        return dataclasses.replace(self, params=params)


_SECTIONS = ("scenario", "params", "factors", "target", "calibration", "machine")
#: a scenario name is a campaign folder name (campaigns/<name>) and part of file names
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
_SCHEDULER = re.compile(r"[A-Za-z0-9._:/@\[\]~+-]{1,500}")
#: column names of the campaign's tables and fit terms that a factor id would shadow
RESERVED_IDS = frozenset({"stage", "point", "replicate", "attempt", "seed", "run_id", "status", "failed_attempts",
                          "response", "cached", "run_dir", "test", "scenario", "wall_s", "engine_cpu_s", "engine",
                          "engine_version", "Intercept"})
_HEAD_KEYS = ("base", "description", "name", "test")


def resolve(name_or_path: str) -> Path:
    """A scenario name (``quick-rigid``) or a path to a TOML file -> the file's path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(str(p), "file", "no such scenario file")
        return p
    return _named(name_or_path, name_or_path, "scenario", "no such scenario")


def _named(name: str, source: str, key: str, missing: str) -> Path:
    """The file of the scenario ``name`` in ``scenarios/``.

    When there is none: ScenarioError(source, key) saying ``missing``, the known names and the
    closest of them.
    """
    cand = SCENARIO_DIR / f"{name}.toml"
    if not cand.is_file():
        known = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
        raise ScenarioError(source, key, f"{missing}; known names: {', '.join(known)}{did_you_mean(name, known)}")
    return cand


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(path), "file", f"not UTF-8 text (byte {exc.start}: {exc.reason}); "
                                               f"save the scenario as UTF-8") from None
    except OSError as exc:
        raise ScenarioError(str(path), "file", f"cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "syntax", str(exc)) from None


def _base_path(base: Any, path: Path) -> Path:
    """The file named by ``[scenario] base`` of the scenario file ``path``.

    A value ending in ``.toml`` is a path relative to the folder of ``path``; any other
    value is a scenario name in ``scenarios/``.
    """
    source = str(path)
    if not isinstance(base, str) or not base.strip():
        raise ScenarioError(source, "scenario.base", f"expected a scenario name or a path to a .toml file "
                                                     f"(relative to this file), got {base!r}")
    if base.endswith(".toml"):
        cand = path.parent / base
        if not cand.is_file():
            raise ScenarioError(source, "scenario.base", f"no such file {base!r} (looked for {cand}, "
                                                         f"relative to this file's folder)")
        return cand
    return _named(base, source, "scenario.base", f"no such scenario {base!r}")


def _merge(base: Mapping[str, Any], child: Mapping[str, Any], origin: dict[str, str], source: str,
           prefix: str = "") -> dict[str, Any]:
    """``child`` over ``base``: tables merge key by key (recursively), any other value replaces.

    ``origin`` maps every dotted key that ``child`` sets to ``source`` (so a bad value can
    be reported in the file that holds it).
    """
    out = dict(base)
    for key, value in child.items():
        dotted = f"{prefix}{key}"
        old = out.get(key)
        if isinstance(value, Mapping) and isinstance(old, Mapping):
            out[key] = _merge(old, value, origin, source, dotted + ".")
        else:
            out[key] = value
            _mark(value, dotted, origin, source)
    return out


def _mark(value: Any, dotted: str, origin: dict[str, str], source: str) -> None:
    origin[dotted] = source
    if isinstance(value, Mapping):
        for k, v in value.items():
            _mark(v, f"{dotted}.{k}", origin, source)


def _resolved_data(path: Path) -> tuple[dict[str, Any], dict[str, str], tuple[str, ...]]:
    """The scenario table of ``path`` with its ``base`` chain merged in.

    Returns
    -------
    data : dict
        The merged table, without ``scenario.base``.
    origin : dict
        Dotted key -> the file that set it.
    chain : tuple of str
        The files, the scenario's own first, then its base, its base's base, ...
    """
    chain: list[Path] = []
    tables: list[dict[str, Any]] = []
    p = path
    while True:
        chain.append(p)
        data = _read(p)
        tables.append(data)
        head = data.get("scenario")
        if not isinstance(head, Mapping) or "base" not in head:
            break
        nxt = _base_path(head["base"], p)
        if any(nxt.resolve() == q.resolve() for q in chain):
            loop = " -> ".join(str(q) for q in [*chain, nxt])
            raise ScenarioError(str(p), "scenario.base", f"inheritance cycle: {loop}")
        if "name" not in head:
            raise ScenarioError(str(p), "scenario.name", "missing; a scenario with a base states its own name")
        p = nxt
    merged: dict[str, Any] = {}
    origin: dict[str, str] = {}
    for p, data in zip(reversed(chain), reversed(tables)):
        merged = _merge(merged, data, origin, str(p))
    head = merged.get("scenario")
    if isinstance(head, Mapping):
        merged["scenario"] = {k: v for k, v in head.items() if k != "base"}
    return merged, origin, tuple(str(q) for q in chain)


def _origins_of(key: str, origin: Mapping[str, str]) -> set[str]:
    """The files that set ``key`` (``params.x`` / ``factors.x5`` / ``params.y[2]``) or its parts."""
    key = key.split("[", 1)[0]
    found = {src for k, src in origin.items() if k == key or k.startswith(key + ".")}
    parts = key.split(".")
    for n in range(len(parts) - 1, 0, -1):  # a table set whole by one file
        if not found and ".".join(parts[:n]) in origin:
            found = {origin[".".join(parts[:n])]}
    return found


def _where(key: str, origin: Mapping[str, str], chain: tuple[str, ...]) -> str:
    """How an error of ``key`` names its file: the file itself, a base of it, or both."""
    files = [c for c in chain if c in _origins_of(key, origin)]
    if len(files) == 1 and files[0] != chain[0]:
        return f"{files[0]} (base of {chain[0]})"
    if len(files) > 1:
        return f"{chain[0]} (with values from {', '.join(f for f in files if f != chain[0])})"
    return chain[0]


def load(name_or_path: str) -> Scenario:
    """Load and validate a scenario by name or path, with its ``base`` chain merged in.

    Raises
    ------
    ScenarioError
        Naming the file that holds the bad value (for a scenario with a base, the base
        file when the value comes from there) and the key.
    """
    path = resolve(name_or_path)
    data, origin, chain = _resolved_data(path)
    try:
        sc = from_dict(data, str(path))
    except ScenarioError as exc:
        if len(chain) == 1:
            raise
        message = str(exc)[len(f"{exc.source}: {exc.key}: "):]
        raise ScenarioError(_where(exc.key, origin, chain), exc.key, message) from None
    return dataclasses.replace(sc, bases=chain[1:])


def from_dict(data: Mapping[str, Any], source: str) -> Scenario:
    """Validate an already parsed scenario table."""
    for key in data:
        if key not in _SECTIONS:
            raise ScenarioError(source, key, f"unknown section; allowed sections are: {', '.join(_SECTIONS)}"
                                             f"{did_you_mean(key, _SECTIONS)}")
    head = data.get("scenario")
    if not isinstance(head, Mapping):
        raise ScenarioError(source, "scenario", "missing [scenario] table with name and test")
    for key in head:
        if key not in _HEAD_KEYS:
            raise ScenarioError(source, f"scenario.{key}", f"unknown key; allowed keys are: {', '.join(_HEAD_KEYS)}"
                                                           f"{did_you_mean(key, _HEAD_KEYS)}")
        if key == "base":
            raise ScenarioError(source, "scenario.base", "a base is merged by scenario.load(); "
                                                         "from_dict() takes an already resolved table")
    name = head.get("name")
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ScenarioError(source, "scenario.name", f"expected a plain folder name (letters, digits, '.', '_', "
                                                     f"'-', starting with a letter or digit, at most 100 "
                                                     f"characters; it names campaigns/<name>), got {name!r}")
    test_name = head.get("test")
    if not isinstance(test_name, str):
        raise ScenarioError(source, "scenario.test", f"expected the name of a virtual test (a string), "
                                                     f"got {test_name!r}")
    try:
        test = get_test(test_name)
    except KeyError as exc:
        raise ScenarioError(source, "scenario.test", str(exc.args[0])) from None
    description = head.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(source, "scenario.description", "expected a string")

    params = build(test.Params, data.get("params", {}), source, "params")

    factors = _factors(data.get("factors", {}), test, source)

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


def _factors(ftable: Any, test, source: str) -> list[Factor]:
    """The ``[factors.ID]`` tables: real-valued parameters, one factor each, ids that shadow nothing."""
    if not isinstance(ftable, Mapping):
        raise ScenarioError(source, "factors", "expected tables [factors.ID]")
    kinds = typing.get_type_hints(test.Params)
    param_names = set(kinds)
    by_param: dict[str, str] = {}
    factors = []
    for fid, t in ftable.items():
        key = f"factors.{fid}"
        _check_factor_id(fid, pname=t.get("param") if isinstance(t, Mapping) else None, test=test,
                         param_names=param_names, source=source)
        if not isinstance(t, Mapping):
            raise ScenarioError(source, key, "expected a table with param, low, high")
        for k in t:
            if k not in ("param", "low", "high", "label"):
                raise ScenarioError(source, f"{key}.{k}", "unknown key; allowed keys are: high, label, low, param"
                                                          + did_you_mean(k, ("high", "label", "low", "param")))
        pname = t.get("param")
        if not isinstance(pname, str) or pname not in param_names:
            raise ScenarioError(source, f"{key}.param", f"{pname!r} is not a parameter of the {test.name} test; "
                                f"allowed: {', '.join(sorted(param_names))}")
        if kinds[pname] is not float:
            what = {int: "an integer", bool: "a true/false", str: "a text"}.get(kinds[pname], "a list")
            raise ScenarioError(source, f"{key}.param", f"{pname!r} is {what} parameter; factors must be "
                                                        f"real-valued (float) parameters")
        if pname in by_param:
            raise ScenarioError(source, f"{key}.param", f"{pname!r} is already varied by factor {by_param[pname]}; "
                                                        f"one factor per parameter")
        by_param[pname] = fid
        low = check_value(test.Params, pname, t.get("low"), source, f"{key}.low")
        high = check_value(test.Params, pname, t.get("high"), source, f"{key}.high")
        if not high > low:
            raise ScenarioError(source, key, f"need numeric low < high, got low={low!r} high={high!r}")
        label = t.get("label", "")
        if not isinstance(label, str):
            raise ScenarioError(source, f"{key}.label", "expected a string")
        factors.append(Factor(fid, pname, low, high, label))
    return factors


def _check_factor_id(fid: str, pname: Any, test, param_names: set[str], source: str) -> None:
    key = f"factors.{fid}"
    if not (fid.isascii() and fid.isidentifier()) or keyword.iskeyword(fid):
        raise ScenarioError(source, key, f"a factor id must be an ASCII identifier (letters, digits and _, not "
                                         f"starting with a digit, not a Python keyword), got {fid!r}")
    if fid in RESERVED_IDS or fid in test.RESPONSES or fid.endswith("_coded"):
        raise ScenarioError(source, key, f"{fid!r} is reserved (a column of the campaign's tables, a response of "
                                         f"the {test.name} test, or a *_coded column); choose another id")
    if fid in param_names and fid != pname:
        raise ScenarioError(source, key, f"{fid!r} is the name of another parameter of the {test.name} test; "
                                         f"a factor id may only equal its own parameter's name")


def parse_overrides(items: tuple[str, ...]) -> dict[str, Any]:
    """``NAME=VALUE`` strings (CLI ``--set``) -> dict; VALUE is read as a TOML value."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ScenarioError("--set", item, "expected NAME=VALUE")
        name, raw = item.split("=", 1)
        name = name.strip()
        if name in out:
            raise ScenarioError("--set", name, f"given twice ({name}={out[name]!r} and {item!r}); give each once")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()  # a bare word, e.g. a choice such as cdt
        out[name] = value
    return out
