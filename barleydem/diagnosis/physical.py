"""Physical test data: a long CSV of observations, optional raw load-displacement curves.

Format (UTF-8, comma-separated, one header row; lines starting with ``#`` are comments)::

    test,span_mm,indenter_speed_m_s,lift_speed_m_s,observable,replicate,value,unit,kind
    bend,40,8.333e-5,,peak_load_N,1,2.41,N,
    bend,40,8.333e-5,,load_displacement,2,curves/stem2.csv,,curve
    repose,,,0.05,angle_image_deg,,20.42,deg,mean
    repose,,,0.05,angle_image_deg,,1.48,%,cv_percent
    repose,,,0.05,angle_image_deg,,5,,n

Columns
    ``test`` (required)       ``bend`` or ``repose``.
    condition columns         the test's conditions (:data:`barleydem.diagnosis.observables.CONDITIONS`:
                              bend ``span_mm``, ``indenter_speed_m_s``; repose
                              ``lift_speed_m_s`` and, for another model's simulated tables
                              (a sim-to-sim comparison, e.g. ``barleydem/data/study_repose_sim.csv``),
                              the six screened contact parameters ``restitution_ss`` ...
                              ``rolling_sw``); a row leaves the other test's empty.  A
                              condition left empty means "the scenario's value".
    ``observable`` (required) one of the test's observables (:mod:`barleydem.diagnosis.observables`).
    ``replicate``             replicate label (specimen); must be unique per observation.
    ``value`` (required)      a finite number, or for ``kind = curve`` a CSV path (relative
                              to the data file, inside its folder; a regular file of at most
                              :data:`MAX_FILE_BYTES`) with columns ``disp_mm`` and ``load_N``.
    ``unit``                  optional; when given it must be the observable's unit
                              (``%`` for ``cv_percent``).
    ``kind``                  ``value`` (default: one replicate's result), ``curve`` (a raw
                              bend curve, reduced by :func:`barleydem.diagnosis.observables.bend_from_curve`,
                              the code that reduces simulated curves; it yields every curve
                              observable of that replicate), or a summary: ``mean``, ``sd``,
                              ``cv_percent``, ``n`` (for published data that give no
                              individual values; a summary needs ``mean`` and ``n``, and
                              ``sd`` or ``cv_percent``, and excludes replicate values).

Errors: :class:`PhysicalDataError` names the file, the row (line number in the file, the
header is row 1 when there are no comments above it) and the column.
"""
from __future__ import annotations

import csv
import math
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from barleydem.diagnosis.observables import CONDITIONS, OBSERVABLES, bend_from_curve

REQUIRED = ("test", "observable", "value")
KINDS = ("value", "curve", "mean", "sd", "cv_percent", "n")
#: a data or curve file larger than this is refused (a curve of 100 000 samples is ~3 MB)
MAX_FILE_BYTES = 32 * 2 ** 20
SUMMARY = ("mean", "sd", "cv_percent", "n")
CURVE_OBSERVABLE = "load_displacement"


class PhysicalDataError(ValueError):
    """A physical data file is unusable; the message names the file, row and column."""

    def __init__(self, path: Path | str, row: int | None, column: str | None, message: str) -> None:
        where = str(path)
        if row is not None:
            where += f": row {row}"
        if column is not None:
            where += f": column {column!r}"
        super().__init__(f"{where}: {message}")


@dataclass
class Observation:
    """One observable under one condition: the physical replicates or their published summary."""

    test: str
    condition: tuple[tuple[str, float], ...]
    observable: str
    values: list[float] = field(default_factory=list)
    replicates: list[str] = field(default_factory=list)
    summary: dict[str, float] = field(default_factory=dict)
    rows: list[int] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.summary["n"]) if self.summary else len(self.values)

    @property
    def mean(self) -> float:
        return float(self.summary["mean"]) if self.summary else float(np.mean(self.values))

    @property
    def sd(self) -> float | None:
        """Replicate standard deviation (ddof 1); None for a single value without a summary."""
        if self.summary:
            if "sd" in self.summary:
                return float(self.summary["sd"])
            return abs(self.mean) * float(self.summary["cv_percent"]) / 100.0
        return float(np.std(self.values, ddof=1)) if len(self.values) > 1 else None

    @property
    def kind(self) -> str:
        return "summary" if self.summary else "replicates"

    def label(self) -> str:
        cond = ",".join(f"{k}={v:g}" for k, v in self.condition)
        return f"{self.observable}@{cond or 'scenario'}"

    def as_dict(self) -> dict[str, Any]:
        return {"test": self.test, "condition": dict(self.condition), "observable": self.observable,
                "n": self.n, "mean": self.mean, "sd": self.sd, "kind": self.kind,
                "values": list(self.values), "rows": list(self.rows)}


@dataclass
class PhysicalData:
    """Every observation of a data file."""

    path: Path
    observations: list[Observation]

    def for_test(self, test: str) -> list[Observation]:
        return [o for o in self.observations if o.test == test]

    def conditions(self, test: str) -> list[tuple[tuple[str, float], ...]]:
        seen: list = []
        for o in self.for_test(test):
            if o.condition not in seen:
                seen.append(o.condition)
        return seen


def _number(text: str, path, row: int, col: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise PhysicalDataError(path, row, col, f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise PhysicalDataError(path, row, col, f"expected a finite number, got {text!r}")
    return v


def _regular(path: Path, limit: int) -> str | None:
    """Why ``path`` cannot be read as a data file (not a regular file, too large), or None."""
    try:
        st = path.stat()
    except OSError as exc:
        return f"cannot read: {exc.strerror or exc}"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if st.st_size > limit:
        return f"{st.st_size} bytes, more than the {limit} a data file may have"
    return None


def _confined(path: Path, line: int, rel: str, max_bytes: int) -> Path:
    """A curve file named in ``path``: inside the data file's folder, a regular file, not too large."""
    folder = path.parent.resolve()
    cpath = (path.parent / rel).resolve()
    if Path(rel).is_absolute() or not cpath.is_relative_to(folder):
        raise PhysicalDataError(path, line, "value", f"curve file {rel!r} is outside the data file's folder "
                                f"{folder}; give a path relative to it, inside it")
    why = _regular(cpath, max_bytes)
    if why:
        raise PhysicalDataError(path, line, "value", f"curve file {cpath}: {why}")
    return cpath


def _rows(path: Path, max_bytes: int):
    """(line number, header) and then (line number, dict) of every data line."""
    why = _regular(path, max_bytes)
    if why:
        raise PhysicalDataError(path, None, None, why)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PhysicalDataError(path, None, None, f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise PhysicalDataError(path, None, None, "not a UTF-8 text file") from None
    lines = [(i, line) for i, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise PhysicalDataError(path, None, None, "no header row and no data")
    reader = csv.reader([line for _, line in lines])
    parsed = list(reader)
    header = [h.strip() for h in parsed[0]]
    return lines[0][0], header, [(lines[k][0], parsed[k]) for k in range(1, len(parsed))]


def read(path: Path | str, reducer: Mapping[str, float] | None = None,
         max_file_bytes: int = MAX_FILE_BYTES) -> PhysicalData:
    """Read and validate a physical data file (see the module docstring).

    Parameters
    ----------
    path : path
    reducer : mapping, optional
        ``smooth_mm``, ``fit_lo``, ``fit_hi`` for raw curves (the scenario's settings;
        default the reducer's defaults).
    max_file_bytes : int
        The data file and each curve file are refused above this size (default
        :data:`MAX_FILE_BYTES`).

    Raises
    ------
    PhysicalDataError
    """
    path = Path(path)
    hrow, header, rows = _rows(path, max_file_bytes)
    all_conditions = sorted({c for cs in CONDITIONS.values() for c in cs})
    allowed = set(REQUIRED) | {"replicate", "unit", "kind"} | set(all_conditions)
    for col in header:
        if col not in allowed:
            raise PhysicalDataError(path, hrow, col, f"unknown column; allowed: {', '.join(sorted(allowed))}")
    if len(set(header)) != len(header):
        raise PhysicalDataError(path, hrow, None, "duplicate column names")
    for col in REQUIRED:
        if col not in header:
            raise PhysicalDataError(path, hrow, col, "required column missing")
    if not rows:
        raise PhysicalDataError(path, None, None, "no data rows")
    obs: dict[tuple, Observation] = {}
    for line, cells in rows:
        if len(cells) != len(header):
            raise PhysicalDataError(path, line, None, f"{len(cells)} cells, the header has {len(header)}")
        rec = {h: c.strip() for h, c in zip(header, cells)}
        _one_row(path, line, rec, obs, reducer or {}, max_file_bytes)
    for o in obs.values():
        _finish(path, o)
    return PhysicalData(path, list(obs.values()))


def _one_row(path: Path, line: int, rec: Mapping[str, str], obs: dict, reducer: Mapping[str, float],
             max_bytes: int) -> None:
    test = rec["test"]
    if test not in OBSERVABLES:
        raise PhysicalDataError(path, line, "test", f"{test!r} is not a test; allowed: {', '.join(OBSERVABLES)}")
    cond = []
    for c in sorted({c for cs in CONDITIONS.values() for c in cs}):
        text = rec.get(c, "")
        if not text:
            continue
        if c not in CONDITIONS[test]:
            raise PhysicalDataError(path, line, c, f"not a condition of the {test} test (leave it empty); "
                                    f"its conditions: {', '.join(CONDITIONS[test])}")
        v = _number(text, path, line, c)
        if v <= 0:
            raise PhysicalDataError(path, line, c, f"{v!r} is out of range: must be > 0")
        cond.append((c, v))
    kind = rec.get("kind", "") or "value"
    if kind not in KINDS:
        raise PhysicalDataError(path, line, "kind", f"{kind!r} is not allowed; allowed: {', '.join(KINDS)}")
    rep = rec.get("replicate", "")
    if kind == "curve":
        if test != "bend":
            raise PhysicalDataError(path, line, "kind", "raw curves are read for the bend test only")
        if rec["observable"] not in (CURVE_OBSERVABLE, ""):
            raise PhysicalDataError(path, line, "observable", f"a curve row's observable is {CURVE_OBSERVABLE!r}")
        for name, v in _curve(path, line, rec["value"], reducer, max_bytes).items():
            _add(path, line, obs, test, tuple(cond), name, rep, v)
        return
    name = rec["observable"]
    known = OBSERVABLES[test]
    if name not in known:
        raise PhysicalDataError(path, line, "observable", f"{name!r} is not an observable of the {test} test; "
                                f"allowed: {', '.join(known)}")
    if known[name].sim_only:
        raise PhysicalDataError(path, line, "observable", f"{name!r} cannot be measured physically")
    unit = rec.get("unit", "")
    want = "%" if kind == "cv_percent" else ("" if kind == "n" else known[name].unit)
    if unit and unit != want and not (want == "1" and unit in ("", "-")):
        raise PhysicalDataError(path, line, "unit", f"{unit!r} does not match {name}'s unit {want!r}")
    v = _number(rec["value"], path, line, "value")
    if kind in SUMMARY:
        o = obs.setdefault((test, tuple(cond), name), Observation(test, tuple(cond), name))
        if o.values:
            raise PhysicalDataError(path, line, "kind", f"{name}: a summary row next to replicate values")
        if kind in o.summary:
            raise PhysicalDataError(path, line, "kind", f"{name}: a second {kind!r} row")
        if kind == "n" and (v < 1 or not float(v).is_integer()):
            raise PhysicalDataError(path, line, "value", f"n must be a positive integer, got {v!r}")
        if kind in ("sd", "cv_percent") and v < 0:
            raise PhysicalDataError(path, line, "value", f"{kind} must be >= 0, got {v!r}")
        o.summary[kind] = v
        o.rows.append(line)
        return
    _add(path, line, obs, test, tuple(cond), name, rep, v)


def _add(path, line, obs, test, cond, name, rep, value) -> None:
    o = obs.setdefault((test, cond, name), Observation(test, cond, name))
    if o.summary:
        raise PhysicalDataError(path, line, "kind", f"{name}: replicate values next to a summary")
    if rep and rep in o.replicates:
        raise PhysicalDataError(path, line, "replicate", f"replicate {rep!r} of {name} appears twice")
    if not math.isfinite(value):
        raise PhysicalDataError(path, line, "value", f"{name} of this curve is not finite")
    o.values.append(float(value))
    o.replicates.append(rep or f"row{line}")
    o.rows.append(line)


def _finish(path: Path, o: Observation) -> None:
    if o.summary:
        missing = [k for k in ("mean", "n") if k not in o.summary]
        if not ("sd" in o.summary or "cv_percent" in o.summary):
            missing.append("sd or cv_percent")
        if missing:
            raise PhysicalDataError(path, o.rows[0], "kind", f"summary of {o.label()} lacks {', '.join(missing)}")


def _curve(path: Path, line: int, rel: str, reducer: Mapping[str, float], max_bytes: int) -> dict[str, float]:
    """The curve observables of a raw load-displacement CSV (``disp_mm``, ``load_N``)."""
    import pandas as pd

    if not rel:
        raise PhysicalDataError(path, line, "value", "a curve row needs the curve file's path")
    cpath = _confined(path, line, rel, max_bytes)
    try:
        df = pd.read_csv(cpath, comment="#", encoding="utf-8")
    except (OSError, ValueError) as exc:
        raise PhysicalDataError(path, line, "value", f"curve file {cpath}: {exc}") from None
    for col in ("disp_mm", "load_N"):
        if col not in df.columns:
            raise PhysicalDataError(cpath, 1, col, "required column missing")
        bad = ~np.isfinite(pd.to_numeric(df[col], errors="coerce").to_numpy(float))
        if bad.any():
            raise PhysicalDataError(cpath, int(np.argmax(bad)) + 2, col, "expected a finite number")
    x = df["disp_mm"].to_numpy(float)
    if len(x) < 5 or np.any(np.diff(x) <= 0):
        raise PhysicalDataError(cpath, None, "disp_mm", "need >= 5 samples of strictly increasing travel")
    try:
        return bend_from_curve(x, df["load_N"].to_numpy(float), **{k: float(v) for k, v in reducer.items()})
    except ValueError as exc:
        raise PhysicalDataError(cpath, None, None, f"cannot reduce the curve: {exc}") from None
