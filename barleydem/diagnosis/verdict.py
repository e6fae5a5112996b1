"""The open-world verdict of a gap diagnosis: a named effect, "E or F", "none of the candidates", "no gap".

The candidates are a short list; the world is not.  A verdict names an effect only when the
data say so on every count, and otherwise says what they do say (:func:`decide`):

``no_gap``
    The baseline fits the calibration conditions (its chi-square on ``n - k``), predicts the
    held-out conditions within their uncertainty, and leaves no discrepancy over the conditions
    (:mod:`barleydem.diagnosis.discrepancy`), each at :attr:`VerdictOptions.alpha_gap`.
``effect``
    One candidate E is *admissible*: it fits at the calibration conditions
    (``alpha_fit``), what it leaves at the held-out conditions is within noise
    (``alpha_remaining``), it leaves no discrepancy over the conditions (``alpha_delta``), its
    held-out shrinkage interval excludes 0, its magnitude is not at a bound of its range, and
    the magnitude's t interval excludes the baseline's value; and no other identifiable candidate
    comes within ``distinguish`` of its quadratic form over all rows.  Beating the baseline at the
    calibration conditions alone (the BIC, the likelihood ratio) is recorded but not required: at one
    calibration span an effect can hide behind the recalibrated parameters there and show only at
    the held-out spans, which the shrinkage interval tests out of sample.
``ambiguous``
    Two or more candidates fit the data alike (within ``distinguish``): "E or F", with the
    condition that would separate them when one was searched for.
``none``
    There is a gap and no candidate is admissible: an unmodelled effect, at the rows where the
    baseline's discrepancy term (or, failing that, its implausibility) points.

Each candidate's reasons for not being admissible are kept (``reasons``), so the record says
why, e.g. "magnitude at its bound 10 mm" or "leaves a discrepancy over the conditions".
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from barleydem.diagnosis.gap import DELTA_BIC_MIN


@dataclass(frozen=True)
class VerdictOptions:
    """Thresholds of the verdict (chosen on one seed set of blind twins, confirmed on a fresh one).

    Attributes
    ----------
    alpha_gap : float
        Level of each of the baseline's three tests (calibration fit, held-out, discrepancy) for "a gap".
    alpha_fit, alpha_remaining, alpha_delta : float
        Levels of a candidate's calibration fit, of what it leaves at the held-out conditions, and
        of the discrepancy it leaves over the conditions; below them it is not admissible.
    distinguish : float
        Two candidates are told apart when their quadratic forms over every row differ by this much
        (Kass & Raftery's "strong" BIC difference, :data:`barleydem.diagnosis.gap.DELTA_BIC_MIN`,
        at equal numbers of parameters; the rigid diagnosis tells its candidates apart by the same).
    bound_frac : float
        A magnitude within this fraction of its range from a bound is "at its bound".
    level : float
        Level of the magnitude's t interval.
    """

    alpha_gap: float = 0.01
    alpha_fit: float = 0.01
    alpha_remaining: float = 0.05
    alpha_delta: float = 0.01
    distinguish: float = DELTA_BIC_MIN
    bound_frac: float = 0.02
    level: float = 0.9


VERDICT_DEFAULTS = VerdictOptions()


@dataclass
class Score:
    """What the verdict needs of one model (the baseline: ``name`` None)."""

    name: str | None
    k: int
    fit_p: float
    held_p: float
    delta_p: float
    T_all: float
    delta_where: list[str] = field(default_factory=list)
    beats: bool = False
    lr_p: float = math.nan
    delta_bic: float = math.nan
    m: float | None = None
    m_interval: tuple[float, float] | None = None
    m_off: float | None = None
    m_bounds: tuple[float, float] | None = None
    unit: str = ""
    shrinkage: float | None = None
    shrinkage_interval: tuple[float, float] | None = None
    identifiable: bool = True


def _rejects(p: float, alpha: float) -> bool:
    return math.isfinite(p) and p <= alpha


def at_bound(s: Score, frac: float) -> str | None:
    """``"lower"``/``"upper"`` when the magnitude sits within ``frac`` of its range of a bound."""
    if s.m is None or s.m_bounds is None:
        return None
    lo, hi = s.m_bounds
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return None
    tol = frac * (hi - lo)
    if s.m <= lo + tol and (s.m_off is None or not math.isclose(lo, s.m_off)):
        return "lower"
    if s.m >= hi - tol:
        return "upper"
    return None


def reasons(s: Score, o: VerdictOptions) -> list[str]:
    """Why candidate ``s`` is not admissible (empty: admissible)."""
    out = []
    if not s.identifiable:
        return ["not identifiable from the calibration conditions"]
    if _rejects(s.fit_p, o.alpha_fit):
        out.append(f"does not fit at the calibration conditions (p = {s.fit_p:.2g})")
    if _rejects(s.held_p, o.alpha_remaining):
        out.append(f"leaves a held-out gap beyond noise (p = {s.held_p:.2g})")
    if _rejects(s.delta_p, o.alpha_delta):
        out.append(f"leaves a discrepancy over the conditions (p = {s.delta_p:.2g}"
                   + (f", at {', '.join(s.delta_where)}" if s.delta_where else "") + ")")
    iv = s.shrinkage_interval
    if iv is None or not all(math.isfinite(v) for v in iv):
        out.append("no held-out shrinkage interval")
    elif iv[0] <= 0.0:
        out.append(f"its held-out shrinkage interval [{iv[0]:.2f}, {iv[1]:.2f}] does not exclude 0")
    b = at_bound(s, o.bound_frac)
    if b is not None:
        lim = s.m_bounds[0 if b == "lower" else 1]
        out.append(f"magnitude at its {b} bound {lim:g}{' ' + s.unit if s.unit else ''}")
    if s.m_interval is not None and s.m_off is not None and s.m_interval[0] <= s.m_off <= s.m_interval[1]:
        out.append(f"its magnitude interval [{s.m_interval[0]:.3g}, {s.m_interval[1]:.3g}] holds the baseline "
                   f"{s.m_off:g}")
    return out


def has_gap(base: Score, o: VerdictOptions = VERDICT_DEFAULTS) -> bool:
    """Does any of the baseline's three tests (calibration fit, held-out, discrepancy) reject "no gap"?"""
    return any(_rejects(p, o.alpha_gap) for p in (base.fit_p, base.held_p, base.delta_p))


def decide(base: Score, cands: Sequence[Score], flagged: Sequence[str], o: VerdictOptions = VERDICT_DEFAULTS
           ) -> dict[str, Any]:
    """The verdict (see the module docstring) as a dict: ``kind``, ``effects``, ``where``, ``reasons``, ``gap``."""
    gap_tests = {"calibration_fit_p": base.fit_p, "held_out_p": base.held_p, "discrepancy_p": base.delta_p}
    why = {c.name: reasons(c, o) for c in cands}
    out: dict[str, Any] = {"gap_tests": gap_tests, "reasons": why, "effects": [], "where": []}
    if not has_gap(base, o):
        out.update(kind="no_gap")
        return out
    ok = sorted((c for c in cands if not why[c.name]), key=lambda c: c.T_all)
    if ok:
        best = ok[0]
        rivals = [c for c in cands if c is not best and c.identifiable and c.T_all - best.T_all < o.distinguish]
        if rivals:
            out.update(kind="ambiguous", effects=[best.name] + [c.name for c in sorted(rivals, key=lambda c: c.T_all)])
        else:
            out.update(kind="effect", effects=[best.name])
        return out
    out.update(kind="none", where=list(base.delta_where) or list(flagged))
    return out


def words(v: Mapping[str, Any], cands: Mapping[str, Mapping[str, Any]]) -> str:
    """The verdict in one line."""
    k = v["kind"]
    if k == "no_gap":
        g = v["gap_tests"]
        return (f"no gap: the baseline fits the calibration data (p = {g['calibration_fit_p']:.2g}), predicts the "
                f"held-out conditions (p = {g['held_out_p']:.2g}) and leaves no discrepancy over the conditions "
                f"(p = {g['discrepancy_p']:.2g})")
    if k == "effect":
        c = cands[v["effects"][0]]
        iv = c.get("fitted_interval") or [math.nan, math.nan]
        unit = f" {c['unit']}" if c.get("unit") else ""
        s = c.get("shrinkage_interval") or [math.nan, math.nan]
        return (f"effect: {c['effect']} {c['fitted_value']:.3g}{unit} [{iv[0]:.3g}, {iv[1]:.3g}] "
                f"(held-out gap shrinks {100 * c['shrinkage']:.0f} % [{100 * s[0]:.0f}, {100 * s[1]:.0f}])")
    if k == "ambiguous":
        names = v["effects"]
        s = f"{' or '.join(names)}: these data cannot tell them apart"
        d = v.get("separating_condition")
        if d:
            s += (f"; {d['label']} would (the fitted models differ there by chi2 {d['chi2']:.0f} on "
                  f"{d['observables']} observables with {d['replicates']} replicates)")
        return s
    where = v.get("where") or []
    parts = [f"none of the candidates: an unmodelled effect" + (f" at {', '.join(where)}" if where else "")]
    return "; ".join(parts)
