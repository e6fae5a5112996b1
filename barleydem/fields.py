"""Field specs: validated dataclass fields, and the checks that build them from TOML tables.

A test's ``Params`` dataclass declares each parameter with :func:`spec` (range, unit,
doc, choices); :func:`build` turns a TOML table into that frozen dataclass, refusing
unknown keys and out-of-range values with a :class:`ScenarioError` that names the file,
the key and the allowed range.  Imports nothing of barleydem, so virtual tests and the
scenario loader can both import it without a cycle.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import typing
from dataclasses import field, fields
from typing import Any, Mapping

__all__ = ["ScenarioError", "spec", "check_value", "build", "describe_range", "did_you_mean"]


def did_you_mean(word: object, choices) -> str:
    """``"; did you mean 'x'?"`` for the one of ``choices`` closest to ``word`` (difflib), or ``""``.

    Case is ignored in the comparison; nothing is suggested when no choice is close.
    """
    by_lower = {str(c).lower(): str(c) for c in choices}
    close = difflib.get_close_matches(str(word).lower(), list(by_lower), n=1, cutoff=0.6)
    return f"; did you mean {by_lower[close[0]]!r}?" if close else ""


class ScenarioError(ValueError):
    """A scenario file, or an override of it, is invalid.

    The message always names the file (or ``--set``) and the key.
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        super().__init__(f"{source}: {key}: {message}")


def spec(lo: float | None = None, hi: float | None = None, *, default: Any = dataclasses.MISSING,
         unit: str = "", doc: str = "", choices: tuple[str, ...] | None = None,
         length: tuple[int, int] | None = None) -> Any:
    """A dataclass field with validation metadata.

    Parameters
    ----------
    lo, hi : float, optional
        Inclusive allowed range of a number (or of every element of a list).
    default : optional
        Default value; a field without one is required.
    unit, doc : str
        Shown in error messages and in ``barleydem params``.
    choices : tuple of str, optional
        Allowed values of a string field.
    length : (int, int), optional
        Allowed length range of a list field.
    """
    meta = {"lo": lo, "hi": hi, "unit": unit, "doc": doc, "choices": choices, "length": length}
    return field(default=default, metadata=meta)


def describe_range(meta: Mapping[str, Any]) -> str:
    """The allowed values of a field, in words (for error messages and listings)."""
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi, unit = meta.get("lo"), meta.get("hi"), meta.get("unit") or ""
    unit = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f"a number in [{lo:g}, {hi:g}]{unit}"
    if lo is not None:
        return f"a number >= {lo:g}{unit}"
    if hi is not None:
        return f"a number <= {hi:g}{unit}"
    return "a number"


def _check_number(value: Any, kind: type, meta: Mapping[str, Any], source: str, key: str) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(source, key, f"expected {describe_range(meta)}, got {value!r}")
    if kind is int:
        if isinstance(value, float):
            if not value.is_integer():
                raise ScenarioError(source, key, f"expected an integer, got {value!r}")
            value = int(value)
    else:
        value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(source, key, f"expected a finite number, got {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ScenarioError(source, key, f"{value!r} is out of range: allowed is {describe_range(meta)}")
    return value


@functools.lru_cache(maxsize=None)
def _type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints(cls)``, once per class (it re-evaluates every annotation per call)."""
    return typing.get_type_hints(cls)


def check_value(cls: type, name: str, value: Any, source: str, key: str) -> Any:
    """Validate ``value`` for field ``name`` of dataclass ``cls``; return it normalised."""
    meta = next(f for f in fields(cls) if f.name == name).metadata
    kind = _type_hints(cls)[name]
    if kind is bool:
        if not isinstance(value, bool):
            raise ScenarioError(source, key, f"expected true or false, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ScenarioError(source, key, f"expected a string, got {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ScenarioError(source, key, f"{value!r} is not allowed: expected {describe_range(meta)}")
        return value
    if kind in (int, float):
        return _check_number(value, kind, meta, source, key)
    # tuple[float, ...] / tuple[int, ...]
    origin = getattr(kind, "__origin__", None)
    if origin is tuple:
        elem = kind.__args__[0]
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(source, key, f"expected a list of numbers, got {value!r}")
        length = meta.get("length")
        if length and not (length[0] <= len(value) <= length[1]):
            raise ScenarioError(source, key, f"expected {length[0]} to {length[1]} values, got {len(value)}")
        return tuple(_check_number(v, elem, meta, source, f"{key}[{i}]") for i, v in enumerate(value))
    raise TypeError(f"unsupported field type {kind!r} for {key}")  # programming error


def build(cls: type, table: Mapping[str, Any], source: str, section: str) -> Any:
    """Build a frozen dataclass ``cls`` from a TOML table, refusing unknown keys."""
    if not isinstance(table, Mapping):
        raise ScenarioError(source, section, f"expected a table, got {table!r}")
    known = {f.name: f for f in fields(cls)}
    for key in table:
        if key not in known:
            raise ScenarioError(source, f"{section}.{key}",
                                f"unknown key; allowed keys are: {', '.join(sorted(known))}{did_you_mean(key, known)}")
    values = {}
    for name, f in known.items():
        if name in table:
            values[name] = check_value(cls, name, table[name], source, f"{section}.{name}")
        elif f.default is dataclasses.MISSING:
            raise ScenarioError(source, f"{section}.{name}", f"missing; expected {describe_range(f.metadata)}")
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        check(source, section)
    return obj
