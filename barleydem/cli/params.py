"""``barleydem params``: every parameter and factor, with unit, allowed range, value and doc.

The listing is generated from the same field specs that validate scenario files (the
``metadata`` of the dataclass fields made with ``scenario.spec``: the virtual tests'
``Params`` classes and the ``[target]``, ``[calibration]`` and ``[machine]`` tables), so it
cannot drift from what a scenario file accepts.
"""
from __future__ import annotations

import dataclasses
import typing
from typing import Any

import click

from barleydem.cli.calibrate import TESTS as CALIBRATE_TESTS
from barleydem.cli.names import scenario_option, test_choice
from barleydem.jsonout import dumps_strict, plain
from barleydem.scenario import Calibration, Machine, ScenarioError, Target, load
from barleydem.virtual import get_test

#: the virtual tests, in the order ``barleydem calibrate`` lists its modes
TEST_NAMES = tuple(dict.fromkeys(test for test, _ in CALIBRATE_TESTS.values()))
#: scenario tables whose keys are dataclass fields, besides ``[params]``
TABLES = (("target", Target), ("calibration", Calibration), ("machine", Machine))


def _type_name(kind: Any) -> str:
    if getattr(kind, "__origin__", None) is tuple:
        return f"list of {kind.__args__[0].__name__}"
    return getattr(kind, "__name__", str(kind))


def _allowed(meta: dict[str, Any], kind: Any) -> str:
    """The allowed values in words, as the scenario errors state them."""
    if meta.get("choices"):
        return "one of " + ", ".join(meta["choices"])
    if kind is bool:
        return "true or false"
    if kind is str:
        return "text"
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        rng = "any number"
    else:
        rng = f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
    if meta.get("length"):
        a, b = meta["length"]
        rng += f", {a}-{b} values"
    return rng


def field_rows(cls: type, obj: Any = None) -> list[dict[str, Any]]:
    """One row per field of the spec'd dataclass ``cls`` (``value`` from ``obj`` when given).

    Parameters
    ----------
    cls : type
        A dataclass whose fields carry ``scenario.spec`` metadata.
    obj : instance of ``cls``, optional
        The scenario's values.

    Returns
    -------
    list of dict
        ``name, type, unit, lo, hi, choices, length, allowed, default, required, value, doc``.
    """
    hints = typing.get_type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        meta, kind = dict(f.metadata), hints[f.name]
        required = f.default is dataclasses.MISSING
        rows.append({
            "name": f.name, "type": _type_name(kind), "unit": meta.get("unit") or "",
            "lo": meta.get("lo"), "hi": meta.get("hi"),
            "choices": list(meta["choices"]) if meta.get("choices") else None,
            "length": list(meta["length"]) if meta.get("length") else None,
            "allowed": _allowed(meta, kind), "required": required,
            "default": None if required else plain(f.default),
            "value": None if obj is None else plain(getattr(obj, f.name)),
            "doc": meta.get("doc") or "",
        })
    return rows


def describe(test_name: str, sc=None) -> dict[str, Any]:
    """The listing of one virtual test, or of a scenario (then with its values and factors)."""
    test = get_test(test_name)
    factor_of = {f.param: f.id for f in sc.factors} if sc is not None else {}
    params = field_rows(test.Params, None if sc is None else sc.params)
    for row in params:
        row["factor"] = factor_of.get(row["name"])
    sections = {"params": params}
    for name, cls in TABLES:
        obj = None if sc is None else getattr(sc, name)
        sections[name] = field_rows(cls, obj)
    units = {r["name"]: r["unit"] for r in params}
    factors = [] if sc is None else [
        {"id": f.id, "param": f.param, "low": f.low, "high": f.high, "unit": units.get(f.param, ""),
         "label": f.label} for f in sc.factors]
    head = None if sc is None else {"name": sc.name, "source": sc.source, "bases": list(sc.bases),
                                    "description": sc.description}
    return {"test": test_name, "engine": test.engine, "responses": list(test.RESPONSES),
            "scenario": head, "sections": sections, "factors": factors}


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _table(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1] for r in rows]


def format_listing(d: dict[str, Any]) -> str:
    """Plain-text tables of :func:`describe`'s result."""
    sc = d["scenario"]
    lines = [f"test {d['test']} (engine {d['engine']}); responses: {', '.join(d['responses'])}"]
    if sc:
        via = f", base {' -> '.join(sc['bases'])}" if sc["bases"] else ""
        lines.append(f"scenario {sc['name']} ({sc['source']}{via}): {sc['description']}")
    for section, rows in d["sections"].items():
        lines += ["", f"[{section}]"]
        out = [["name", *(["value"] if sc else []), "default", "unit", "allowed", "doc"]]
        for r in rows:
            default = "required" if r["required"] else _fmt(r["default"])
            doc = r["doc"] + (f" (factor {r['factor']})" if r.get("factor") else "")
            out.append([r["name"], *([_fmt(r["value"])] if sc else []), default, r["unit"], r["allowed"], doc])
        lines += _table(out)
    if d["factors"]:
        lines += ["", "[factors]"]
        lines += _table([["id", "param", "low", "high", "unit", "label"]] + [
            [f["id"], f["param"], _fmt(f["low"]), _fmt(f["high"]), f["unit"], f["label"]] for f in d["factors"]])
    return "\n".join(line.rstrip() for line in lines)


@click.command("params")
@scenario_option("List this scenario's values and factors beside the defaults.")
@click.option("--test", "test_name", type=test_choice(TEST_NAMES),
              help="List this virtual test's parameters (default: every test, or the scenario's).")
@click.option("--json", "as_json", is_flag=True, help="One JSON object: {\"tests\": [...]}.")
def params_cmd(scenario_name, test_name, as_json):
    """Every parameter and factor: unit, allowed range, default or scenario value, doc.

    Generated from the field specs that validate scenario files, so what is listed here
    is exactly what a scenario's tables accept.

    \b
    barleydem params --scenario quick-flexible      # its values beside the defaults, and its factors
    barleydem params --test rigid --json            # the repose test's parameters as JSON
    """
    sc = None
    if scenario_name:
        try:
            sc = load(scenario_name)
        except ScenarioError as exc:
            raise click.UsageError(str(exc)) from None
        if test_name and test_name != sc.test:
            raise click.UsageError(f"{sc.source}: scenario {sc.name!r} is a {sc.test!r} scenario, not {test_name!r}")
        listings = [describe(sc.test, sc)]
    else:
        listings = [describe(t) for t in ([test_name] if test_name else TEST_NAMES)]
    if as_json:
        click.echo(dumps_strict({"tests": listings}, indent=1))
    else:
        click.echo("\n\n".join(format_listing(d) for d in listings))
