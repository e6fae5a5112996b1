"""The steepest path with bounds: hold a factor at its allowed limit and go on with the others.

The study's path moves every significant factor in proportion to its first-order
coefficient.  When one factor (often a weak, noisily estimated one) would leave its allowed
(physical) range, stopping there and saying "the target cannot be reached" is a claim the
data do not support: the other factors may still get there.  :func:`bounded_steepest_path`
is the projected-gradient path (the steepest direction projected onto the feasible box, as
in bound-constrained ascent; steepest ascent as in Box & Draper, *Response Surfaces, Mixtures,
and Ridge Analyses*, 2nd ed., 2007, ch. 6): a factor reaching its bound is held there, the direction
is re-normalised over the factors still free, and unreachability is claimed only when every
factor that moves the response toward the target is at its bound and the first-order
prediction still misses the target.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["BoundedPath", "bounded_steepest_path"]


@dataclass(frozen=True)
class BoundedPath:
    """Result of :func:`bounded_steepest_path` (coded units).

    Attributes
    ----------
    points : ndarray, shape (m, k)
        Path points after the start (never outside ``lower`` .. ``upper``).
    predicted : ndarray, shape (m,)
        First-order prediction ``b0 + b . x`` at each point.
    held : list of list of str
        Factors held at a bound at each point.
    status : {"reaches", "unreachable", "max_steps"}
        ``reaches``: the first-order prediction passes the target at ``points[pass_index]``;
        ``unreachable``: every factor moving toward the target is at its bound and the
        prediction still misses (a claim the first-order model supports);
        ``max_steps``: neither within ``max_steps``.
    pass_index : int or None
    statement : str
    """

    points: np.ndarray
    predicted: np.ndarray
    held: list = field(default_factory=list)
    status: str = "max_steps"
    pass_index: int | None = None
    statement: str = ""


def bounded_steepest_path(coefs: Sequence[float], b0: float, target: float, lower: Sequence[float],
                          upper: Sequence[float], step: float = 1.0, max_steps: int = 10,
                          factors: Sequence[str] | None = None, start: Sequence[float] | None = None,
                          stop_at_pass: bool = False) -> BoundedPath:
    """Steepest ascent / descent toward a target that holds factors at their bounds.

    Rule: the direction is ``sign(target - b0) * b`` (``b`` the first-order coded
    coefficients); each step moves the free factors by ``step * b_i / max_free |b_j|`` (the
    largest free factor moves ``step``, as :func:`barleydem.doe.design.steepest_path`); a factor
    that would cross its bound stops at it and is held from then on, and the direction is
    re-normalised over the others.  The path has ``max_steps`` points, fewer when no factor
    with a non-zero coefficient is free any more (or, with ``stop_at_pass``, when the
    first-order prediction passes the target).  The caller walks it until the *measured*
    means pass the target (curvature can make them lag the prediction); ``status`` says
    whether the first-order prediction passes (``reaches``), whether every factor moving
    toward the target ends at its bound with the prediction still short (``unreachable``:
    only then may the caller claim the target cannot be reached with allowed values), or
    neither within ``max_steps``.

    Parameters
    ----------
    coefs : sequence of float
        First-order coded coefficients of the path factors.
    b0 : float
        Predicted response at the start (the intercept at the centre).
    target : float
    lower, upper : sequence of float
        Allowed range of each factor in coded units of the screening box (the parameter
        limits mapped with the box's centre and half-range; +-inf when open).
    step : float
    max_steps : int
    factors : sequence of str, optional
        Names used in ``held`` and the statement.
    start : sequence of float, optional
        Coded start (default the centre).
    stop_at_pass : bool
        End the path at the first point whose prediction passes the target.

    Returns
    -------
    BoundedPath
    """
    b = np.asarray(coefs, float).ravel()
    k = b.size
    lo, up = np.asarray(lower, float), np.asarray(upper, float)
    names = list(factors) if factors is not None else [f"x{i + 1}" for i in range(k)]
    x = np.zeros(k) if start is None else np.asarray(start, float).copy()
    if np.any(x < lo - 1e-12) or np.any(x > up + 1e-12):
        raise ValueError("the path's start lies outside the allowed range")
    direction = 1.0 if target >= b0 else -1.0
    d_full = direction * b
    free = d_full != 0.0
    pts, preds, held = [], [], []
    passed = None
    for j in range(int(max_steps)):
        # a free factor at its bound in its direction of travel is held
        free &= ~(((d_full > 0) & (x >= up - 1e-12)) | ((d_full < 0) & (x <= lo + 1e-12)))
        if not free.any():
            break
        d = np.where(free, d_full, 0.0)
        d = float(step) * d / np.max(np.abs(d))
        x = np.clip(x + d, lo, up)
        pts.append(x.copy())
        y = float(b0 + b @ x)
        preds.append(y)
        at_bound = (x <= lo + 1e-12) | (x >= up - 1e-12)
        held.append([n for n, a, bj in zip(names, at_bound, b) if a and bj != 0])
        if passed is None and direction * (y - target) >= 0:
            passed = j
            if stop_at_pass:
                break
    P = np.array(pts) if pts else np.empty((0, k))
    moving = ((d_full > 0) & (x < up - 1e-12)) | ((d_full < 0) & (x > lo + 1e-12))
    return _result(P, np.array(preds), held, passed, bool(moving.any()), float(b0 + b @ x), x, names,
                   direction, target)


def _result(P, pr, held, passed, moving, y_end, x, names, direction, target) -> BoundedPath:
    """The path's status and statement: reaches, unreachable (only with nothing left to move), max_steps."""
    if passed is not None:
        st = (f"the first-order prediction passes the target {target:g} at step {passed + 1} "
              f"({pr[passed]:.4g})" + (f"; held at their allowed bounds: {', '.join(held[passed])}"
                                       if held[passed] else ""))
        return BoundedPath(P, pr, held, "reaches", passed, st)
    if not moving:
        at = ", ".join(f"{n} = {v:.4g}" for n, v in zip(names, x))
        st = (f"every factor that moves {'up' if direction > 0 else 'down'} toward the target is at its allowed "
              f"bound ({at}, coded) and the first-order prediction there, {y_end:.4g}, still misses the target "
              f"{target:g}: the target cannot be reached with allowed values according to the first-order model")
        return BoundedPath(P, pr, held, "unreachable", None, st)
    st = (f"after {len(P)} steps the first-order prediction {y_end:.4g} has not passed the target {target:g}; "
          f"more steps (or a larger step) are needed")
    return BoundedPath(P, pr, held, "max_steps", None, st)
