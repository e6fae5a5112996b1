"""Strict JSON for every file and every ``--json`` output: no NaN or Infinity, ``null`` instead.

Python's :func:`json.dumps` writes ``NaN`` and ``Infinity`` by default, which no strict parser
(JavaScript's ``JSON.parse``, ``jq``, Rust's serde) reads.  :func:`plain` makes a JSON-safe copy
(numpy scalars and arrays to Python, non-finite floats to ``None``, paths to text) and
:func:`dumps_strict` writes it with ``allow_nan=False``, so a NaN that slips through is an error
here rather than in the reader.  numpy is not imported: its values are recognised by their module.
"""
from __future__ import annotations

import json
import math
from pathlib import PurePath
from typing import Any, Mapping


def plain(o: Any) -> Any:
    """JSON-safe copy of ``o``: numpy values to Python, non-finite floats to None, paths to str."""
    if type(o).__module__ == "numpy" and hasattr(o, "tolist"):
        o = o.tolist()                     # numpy scalar or array -> Python number / nested lists
    if isinstance(o, Mapping):
        return {str(k): plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [plain(v) for v in o]
    if isinstance(o, bool) or o is None:
        return o
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, PurePath):
        return str(o)
    return o


def dumps_strict(o: Any, **kw: Any) -> str:
    """``json.dumps(plain(o), allow_nan=False, **kw)``: text any strict JSON parser reads."""
    return json.dumps(plain(o), allow_nan=False, **kw)
