"""``barleydem analyze``: ANOVA / response-surface fit of any designed-experiment CSV.

The output is the fit's own presentation: :meth:`barleydem.doe.surface.SurfaceFit.to_dict`
(``--json``) and :meth:`barleydem.doe.surface.SurfaceFit.table`.
"""
from __future__ import annotations

import csv
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING

import click

from barleydem.box import Box
from barleydem.fields import did_you_mean
from barleydem.jsonout import dumps_strict

if TYPE_CHECKING:  # pandas is imported where it is used, so that `barleydem --help` starts fast
    import pandas as pd

log = logging.getLogger(__name__)

#: Columns never taken as factors when ``--factors`` is not given.
BOOKKEEPING = {"run_id", "seed", "run", "std"}


class AnalyzeError(click.ClickException):
    """A bad input table or option; exits with status 2 and no traceback."""

    exit_code = 2


def _parse_levels(text: str | None, src: str) -> dict[str, tuple[float, float]]:
    """Parse ``A=LOW:HIGH,B=LOW:HIGH``."""
    out: dict[str, tuple[float, float]] = {}
    if not text:
        return out
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            name, rng = item.split("=", 1)
            lo, hi = rng.split(":", 1)
            low, high = float(lo), float(hi)
        except ValueError:
            raise AnalyzeError(f"{src}: --levels item {item!r} is not NAME=LOW:HIGH") from None
        if not (math.isfinite(low) and math.isfinite(high)) or low == high:
            raise AnalyzeError(f"{src}: --levels for column {name.strip()!r} needs two "
                               f"different finite numbers, got {rng!r}")
        out[name.strip()] = (low, high)
    return out


def _numeric(df: pd.DataFrame, col: str, src: str) -> pd.Series:
    import numpy as np
    import pandas as pd

    s = pd.to_numeric(df[col], errors="coerce")
    bad = s.isna() | ~np.isfinite(s.to_numpy(dtype=float, na_value=np.nan))
    if bad.any():
        rows = ", ".join(str(i + 2) for i in np.flatnonzero(bad.to_numpy())[:5])
        sample = df[col][bad].astype(str).iloc[0]
        raise AnalyzeError(f"{src}: column {col!r} has non-numeric or missing values "
                           f"(e.g. {sample!r} on line {rows})")
    return s.astype(float)


def load_table(path: str, response: str, factors: str | None,
               levels: str | None) -> tuple[pd.DataFrame, list[str], dict]:
    """Read and validate the CSV; return numeric table, factor list and levels.

    Parameters
    ----------
    path : str
        CSV file.
    response : str
        Response column.
    factors : str or None
        Comma-separated factor columns, or None for all numeric columns except
        the response and ``run_id``/``seed``/``run``/``std``.
    levels : str or None
        ``A=LOW:HIGH,...`` natural values at coded -1 / +1.

    Returns
    -------
    data, factor_names, levels

    Raises
    ------
    AnalyzeError
        Missing / unreadable file, unknown or non-numeric column, bad levels.
    """
    import pandas as pd

    src = str(path)
    p = Path(path)
    if not p.is_file():
        raise AnalyzeError(f"{src}: no such file")
    _check_header(p, src)
    try:
        raw = pd.read_csv(p)
    except Exception as exc:  # pandas raises several types
        raise AnalyzeError(f"{src}: cannot read as CSV ({exc})") from None
    raw.columns = [str(c).strip() for c in raw.columns]
    if raw.empty:
        raise AnalyzeError(f"{src}: no data rows (only a header: {', '.join(raw.columns)})")
    if response not in raw.columns:
        raise AnalyzeError(f"{src}: response column {response!r} not found; columns are "
                           f"{', '.join(raw.columns)}{did_you_mean(response, raw.columns)}")
    if factors:
        names = [f.strip() for f in factors.split(",") if f.strip()]
        missing = [f for f in names if f not in raw.columns]
        if missing:
            raise AnalyzeError(f"{src}: factor column(s) {', '.join(map(repr, missing))} not "
                               f"found; columns are {', '.join(raw.columns)}{did_you_mean(missing[0], raw.columns)}")
        if response in names:
            raise AnalyzeError(f"{src}: column {response!r} is the response and cannot be a factor")
        if len(set(names)) != len(names):
            raise AnalyzeError(f"{src}: a factor column is listed twice in --factors")
    else:
        names = []
        for c in raw.columns:
            if c == response or c.lower() in BOOKKEEPING:
                continue
            numeric = pd.to_numeric(raw[c], errors="coerce").notna()
            if numeric.all():
                names.append(c)
            elif numeric.any():  # a number column with a bad cell: say so rather than drop the factor
                _numeric(raw, c, src)
            else:
                log.info("%s: column %r is not numeric; not used as a factor", src, c)
        if not names:
            raise AnalyzeError(f"{src}: no numeric factor columns besides response {response!r}")
    lev = _parse_levels(levels, src)
    unknown = [n for n in lev if n not in names]
    if unknown:
        raise AnalyzeError(f"{src}: --levels names column(s) {', '.join(map(repr, unknown))} "
                           f"that are not factors ({', '.join(names)})")
    data = pd.DataFrame({c: _numeric(raw, c, src) for c in [*names, response]})
    if data[response].min() == data[response].max():
        raise AnalyzeError(f"{src}: response {response!r} does not vary (every row is "
                           f"{data[response].iloc[0]:g}); there is nothing to fit")
    for c in names:
        if c not in lev and data[c].min() == data[c].max():
            raise AnalyzeError(f"{src}: factor column {c!r} does not vary; drop it or give "
                               f"--levels {c}=LOW:HIGH")
    return data, names, lev


def _check_header(p: Path, src: str) -> None:
    """Refuse a header naming a column twice (pandas would rename the second)."""
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            header = next(csv.reader(fh), [])
    except (UnicodeDecodeError, csv.Error) as exc:
        raise AnalyzeError(f"{src}: cannot read as CSV ({exc})") from None
    seen: set[str] = set()
    for name in (h.strip() for h in header):
        if name in seen:
            raise AnalyzeError(f"{src}: column {name!r} appears twice in the header; give every column its own name")
        seen.add(name)


def _alpha(ctx, param, value: float) -> float:
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise click.BadParameter(f"expected a significance level in (0, 1), got {value!r}", ctx, param)
    return value


def _auto_model(data: pd.DataFrame, names: list[str], lev: dict) -> str:
    """``linear`` for a two-level design (centre points allowed), else ``quadratic``."""
    import numpy as np

    from barleydem.doe import surface

    x = data[names].to_numpy(dtype=float)
    low = np.array([lev[n][0] if n in lev else x[:, j].min() for j, n in enumerate(names)])
    high = np.array([lev[n][1] if n in lev else x[:, j].max() for j, n in enumerate(names)])
    coded = Box(tuple(names), low, high).to_coded(x)
    two = surface.two_level_effects(coded, data[names[0]].to_numpy(dtype=float), names)
    return "linear" if two is not None else "quadratic"


@click.command("analyze")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--response", "-r", required=True, help="Response column.")
@click.option("--factors", "-f", default=None,
              help="Comma-separated factor columns (default: all numeric columns except the "
                   "response and run_id/seed/run/std).")
@click.option("--model", "-m", type=click.Choice(["auto", "linear", "interaction", "quadratic"]),
              default="auto", show_default=True,
              help="Model to fit on coded factors; auto = linear for a two-level design "
                   "(centre points allowed), quadratic otherwise.")
@click.option("--levels", default=None,
              help="Natural values at coded -1/+1, e.g. x2=0.58:0.72,x3=0.1:0.2 "
                   "(default: each column's min and max).")
@click.option("--reduced", is_flag=True,
              help="Report the hierarchical reduced model (non-significant terms dropped, refitted).")
@click.option("--alpha", type=float, default=0.05, show_default=True, callback=_alpha,
              help="Significance level for --reduced, in (0, 1).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
def analyze(file: str, response: str, factors: str | None, model: str, levels: str | None,
            reduced: bool, alpha: float, as_json: bool) -> None:
    """Fit a designed-experiment table FILE.csv (natural units) and print its ANOVA.

    Factors are coded min -> -1, max -> +1 (or by --levels).  Terms are named
    by the columns: A, A*B, A^2.  Each term's SS is adjusted for all others
    (Type III); lack of fit and pure error appear when design points are
    replicated (e.g. centre points, or several seeds per point).

    \b
    barleydem analyze tests/data/doe/bbd3_5centres.csv -r angle --reduced     # a Box-Behnken table
    """
    from barleydem.doe import surface

    data, names, lev = load_table(file, response, factors, levels)
    if model == "auto":
        model = _auto_model(data, names, lev)
        log.info("%s: --model auto chose %s", file, model)
    try:
        fit = surface.fit_surface(data, response, names, model=model, levels=lev)
        if reduced:
            fit = surface.reduce_model(fit, alpha=alpha)
    except ValueError as exc:
        raise AnalyzeError(f"{file}: cannot fit the {model} model of {response!r} on "
                           f"{', '.join(names)}: {exc}") from None
    if as_json:
        click.echo(dumps_strict(fit.to_dict(), indent=2))
    else:
        click.echo(f"{file}: factors {', '.join(names)}; coding "
                   + ", ".join(f"{n} {lo:g}:{hi:g}" for n, lo, hi in zip(names, fit.low, fit.high)))
        click.echo(fit.table())
