"""Designed experiments: Plackett-Burman, Box-Behnken, steepest paths, unit coding.

This is the only module of barleydem that imports :mod:`pyDOE3`.  Every design
is returned in *coded* units (-1 / 0 / +1); :func:`coded_to_natural` and
:func:`natural_to_coded` convert to and from the physical values given arrays
of per-factor lows and highs (centre ``(low + high) / 2``, half-range
``(high - low) / 2``).

The helpers follow the calibration sequence of the barley-stem study:

1. :func:`plackett_burman` screens all factors (12 runs for 6 or 5 factors);
2. :func:`steepest_path` walks from the centre along the first-order
   coefficients of the significant factors, toward the target
   (:func:`path_direction` chooses ascent or descent);
3. :func:`first_pass_index` tells when the path responses pass the target and
   :func:`bbd_box_from_path` picks the path point closest to the target and
   uses its neighbours as the -1 / +1 levels of the Box-Behnken design;
4. :func:`box_behnken` builds that design with the requested centre points.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from pyDOE3 import bbdesign, ccdesign, pbdesign

from barleydem.box import Box

log = logging.getLogger(__name__)

__all__ = [
    "rsm_design",
    "plackett_burman",
    "screening_design",
    "valid_pb_sizes",
    "check_two_level_orthogonal",
    "box_behnken",
    "face_centred",
    "coded_to_natural",
    "natural_to_coded",
    "steepest_path",
    "path_direction",
    "first_pass_index",
    "PathBox",
    "bbd_box_from_path",
]


# --------------------------------------------------------------------------- PB
def valid_pb_sizes(max_runs: int = 100) -> list[int]:
    """Run counts for which pyDOE3 can build a Plackett-Burman design.

    Parameters
    ----------
    max_runs : int
        Largest run count to list.

    Returns
    -------
    list of int
        Sizes ``N`` of the form ``2**e``, ``12 * 2**e`` or ``20 * 2**e``
        (the Hadamard orders pyDOE3 constructs), ``4 <= N <= max_runs``.
    """
    sizes = set()
    for base in (1, 12, 20):
        n = base
        while n <= max_runs:
            if n >= 4:
                sizes.add(n)
            n *= 2
    return sorted(sizes)


def check_two_level_orthogonal(design: np.ndarray, atol: float = 1e-9) -> None:
    """Check that a coded two-level design is balanced and orthogonal.

    Parameters
    ----------
    design : ndarray, shape (n_runs, k)
        Coded matrix with entries -1 / +1.
    atol : float
        Tolerance for the column sums and cross products.

    Raises
    ------
    ValueError
        If an entry is not +-1, a column is unbalanced (sum != 0), or two
        columns are not orthogonal (dot product != 0).
    """
    d = np.asarray(design, dtype=float)
    if d.ndim != 2:
        raise ValueError(f"design must be 2-D, got shape {d.shape}")
    if not np.all(np.isclose(np.abs(d), 1.0)):
        raise ValueError("two-level design must contain only -1 and +1")
    sums = d.sum(axis=0)
    if not np.allclose(sums, 0.0, atol=atol):
        raise ValueError(f"design columns are not balanced: column sums {sums}")
    gram = d.T @ d
    off = gram - np.diag(np.diag(gram))
    if not np.allclose(off, 0.0, atol=atol):
        raise ValueError("design columns are not orthogonal")


def plackett_burman(k: int, runs: int | None = None) -> np.ndarray:
    """Plackett-Burman screening design in coded units.

    Parameters
    ----------
    k : int
        Number of factors (>= 1).
    runs : int, optional
        Number of runs.  ``None`` lets pyDOE3 pick the smallest Hadamard
        order above ``k`` (8 runs for 6 factors).  When given, the first
        ``k`` columns of the ``runs``-run design (``pbdesign(runs - 1)``) are
        used, as the study did with 12 runs for 6 and for 5 factors.

    Returns
    -------
    ndarray, shape (n_runs, k)
        Matrix of -1 / +1, balanced and with orthogonal columns.

    Raises
    ------
    ValueError
        If ``k < 1``, or ``runs`` is not a Plackett-Burman size (4, 8, 12,
        16, 20, 24, 32, 40, 48, ...) or is smaller than ``k + 1``.
    """
    k = int(k)
    if k < 1:
        raise ValueError(f"a Plackett-Burman design needs at least 1 factor, got {k}")
    if runs is None:
        design = np.asarray(pbdesign(k), dtype=float)
    else:
        runs = int(runs)
        if runs < k + 1:
            raise ValueError(
                f"a Plackett-Burman design for {k} factors needs at least {k + 1} runs, "
                f"got runs={runs}"
            )
        if runs not in valid_pb_sizes(max(runs, 4)):
            raise ValueError(
                f"runs={runs} is not a valid Plackett-Burman size; valid sizes are "
                f"{', '.join(map(str, valid_pb_sizes(max(48, runs))))}, ..."
            )
        full = np.asarray(pbdesign(runs - 1), dtype=float)
        if full.shape[0] != runs:  # pragma: no cover - defensive
            raise ValueError(f"pyDOE3 returned {full.shape[0]} runs for runs={runs}")
        design = full[:, _distinct_columns(full, k)]
    check_two_level_orthogonal(design)
    log.debug("Plackett-Burman design: %d runs x %d factors", *design.shape)
    return design


def _distinct_columns(full: np.ndarray, k: int) -> list[int]:
    """``k`` columns of a two-level design giving as many distinct runs as possible.

    The first ``k`` columns of a Sylvester-type (2^m) Hadamard design can repeat a half
    fraction: ``pbdesign(7)[:, :3]`` is the 4-run fraction twice, so 8 "runs" are 4 points
    and, with a deterministic response, pure error is 0 and every factor looks significant
    (one of them aliased with an interaction).  Columns are taken greedily, the earliest
    column that adds the most distinct rows first; for the 12-, 20-, ... run designs (and
    whenever the first columns already give distinct runs) this keeps the first ``k`` columns.
    """
    chosen: list[int] = []
    for _ in range(k):
        best, best_n = None, -1
        for j in range(full.shape[1]):
            if j in chosen:
                continue
            n = len(np.unique(full[:, chosen + [j]], axis=0))
            if n > best_n:
                best, best_n = j, n
        chosen.append(best)
    return sorted(chosen)


def screening_design(k: int, runs: int | None, centres: int) -> np.ndarray:
    """Plackett-Burman design plus ``centres`` centre runs (all factors at 0).

    The centre runs (:func:`barleydem.inference.with_centre_runs`) change no main-effect
    estimate; they give the curvature test and, replicated, pure error.
    """
    from barleydem.inference.screening import with_centre_runs

    return with_centre_runs(plackett_burman(k, runs), centres)


# -------------------------------------------------------------------------- BBD
def _sizes(k, centers, min_k: int, what: str) -> tuple[int, int]:
    k, centers = int(k), int(centers)
    if k < min_k:
        raise ValueError(f"{what} needs at least {min_k} factors, got {k}")
    if centers < 0:
        raise ValueError(f"centers must be >= 0, got {centers}")
    return k, centers


def box_behnken(k: int, centers: int) -> np.ndarray:
    """Box-Behnken design in coded units with a given number of centre points.

    Parameters
    ----------
    k : int
        Number of factors (>= 3).
    centers : int
        Number of centre-point replicates (>= 0).

    Returns
    -------
    ndarray, shape (n_runs, k)
        Coded matrix (-1 / 0 / +1); the centre points are the last rows.
        For 3 factors and 5 centres: 12 edge midpoints + 5 = 17 runs.

    Raises
    ------
    ValueError
        If ``k < 3`` or ``centers < 0``.
    """
    k, centers = _sizes(k, centers, 3, "a Box-Behnken design")
    design = np.asarray(bbdesign(k, center=centers), dtype=float)
    n_centre = int(np.sum(np.all(design == 0.0, axis=1)))
    if n_centre != centers:  # pragma: no cover - defensive against pyDOE3 changes
        raise ValueError(f"pyDOE3 returned {n_centre} centre points, asked for {centers}")
    return design


def face_centred(k: int, centers: int) -> np.ndarray:
    """Face-centred central composite design (every factor at 3 levels) with ``centers`` centre points.

    pyDOE3 ``ccdesign(k, center=(0, centers), face="ccf")``; the non-centre rows are put in
    lexicographic order (-1 before 0 before +1, first factor slowest), the order the
    calibration has always run them in (run seeds follow the point index), then the centres.
    For k = 2 this is the 3^2 factorial: 8 edge and corner points + ``centers``.

    Raises
    ------
    ValueError
        If ``k < 2`` or ``centers < 0``.
    """
    k, centers = _sizes(k, centers, 2, "a face-centred composite design")
    d = np.asarray(ccdesign(k, center=(0, centers), face="ccf"), dtype=float) + 0.0
    centre = np.all(d == 0.0, axis=1)
    edge = d[~centre]
    edge = edge[np.lexsort(edge.T[::-1])]
    return np.vstack([edge, np.zeros((centers, k))])


# ----------------------------------------------------------------------- coding
def _box(low, high) -> Box:
    k = np.broadcast(np.asarray(low, float), np.asarray(high, float)).size
    return Box(tuple(f"x{i + 1}" for i in range(k)), np.broadcast_to(low, (k,)), np.broadcast_to(high, (k,)))


def _shaped(out: np.ndarray, *args) -> np.ndarray:
    return out.reshape(np.broadcast_shapes(*(np.shape(a) for a in args)))


def coded_to_natural(coded, low, high) -> np.ndarray:
    """Convert coded values to natural (physical) units.

    Parameters
    ----------
    coded : array_like
        Coded values; the last axis runs over factors (a scalar, a point of
        shape ``(k,)`` or a design of shape ``(n, k)``).
    low, high : array_like
        Natural values at coded -1 and +1, one per factor (broadcastable).

    Returns
    -------
    ndarray
        ``centre + coded * half_range``.
    """
    return _shaped(_box(low, high).to_natural(coded), coded, low, high)


def natural_to_coded(nat, low, high) -> np.ndarray:
    """Convert natural values to coded units (inverse of :func:`coded_to_natural`).

    Parameters
    ----------
    nat : array_like
        Natural values, last axis over factors.
    low, high : array_like
        Natural values at coded -1 and +1, one per factor.

    Returns
    -------
    ndarray
        ``(nat - centre) / half_range``.
    """
    return _shaped(_box(low, high).to_coded(nat), nat, low, high)


# ---------------------------------------------------------------- steepest path
def path_direction(predicted_at_start: float, target: float) -> int:
    """Direction of the path toward a target.

    Parameters
    ----------
    predicted_at_start : float
        First-order model prediction at the path start (the design centre).
    target : float
        Target response.

    Returns
    -------
    int
        ``+1`` (steepest ascent) if the prediction is below the target,
        ``-1`` (steepest descent) otherwise.
    """
    return 1 if predicted_at_start < target else -1


def steepest_path(
    coefs: Sequence[float],
    step: float = 1.0,
    direction: int = 1,
    n_steps: int = 5,
    start: Sequence[float] | None = None,
) -> np.ndarray:
    """Points of the steepest ascent / descent path in coded units.

    Parameters
    ----------
    coefs : sequence of float
        First-order coded coefficients of the factors on the path (the
        significant ones), in factor order.
    step : float
        Coded distance moved per step by the factor with the largest
        ``|coef|``; the other factors move proportionally to their
        coefficients (``delta_i = step * coef_i / max|coef|``).
    direction : {+1, -1}
        ``+1`` climbs the fitted plane (ascent), ``-1`` descends.  Use
        :func:`path_direction` to head toward a target.
    n_steps : int
        Number of path points.
    start : sequence of float, optional
        Coded start point (default: the design centre, all zeros).

    Returns
    -------
    ndarray, shape (n_steps, k)
        Point ``j`` (1-based) is ``start + direction * j * delta``; the start
        itself is not included.  Points may lie outside the -1..+1 box (that
        is how a path leaves the screening box).

    Raises
    ------
    ValueError
        If all coefficients are zero, ``direction`` is not +-1 or
        ``n_steps < 1``.
    """
    b = np.asarray(coefs, dtype=float).ravel()
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction}")
    if int(n_steps) < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    scale = np.max(np.abs(b)) if b.size else 0.0
    if scale == 0.0:
        raise ValueError("all path coefficients are zero: no direction to follow")
    delta = float(step) * b / scale
    x0 = np.zeros_like(b) if start is None else np.asarray(start, dtype=float).ravel()
    if x0.shape != b.shape:
        raise ValueError(f"start has {x0.size} values for {b.size} coefficients")
    j = np.arange(1, int(n_steps) + 1, dtype=float)[:, None]
    return x0 + direction * j * delta


def first_pass_index(responses: Sequence[float], target: float, direction: int) -> int | None:
    """Index of the first path response that reaches or passes the target.

    Parameters
    ----------
    responses : sequence of float
        Responses measured along the path, in path order.
    target : float
        Target response.
    direction : {+1, -1}
        +1 if the path climbs toward the target (passed when ``r >= target``),
        -1 if it descends (passed when ``r <= target``).

    Returns
    -------
    int or None
        0-based index, or ``None`` if no response has passed the target yet
        (the caller should take more steps).
    """
    r = np.asarray(responses, dtype=float)
    passed = r >= target if direction > 0 else r <= target
    idx = np.flatnonzero(passed)
    return int(idx[0]) if idx.size else None


@dataclass(frozen=True)
class PathBox:
    """Box-Behnken levels chosen from a steepest path.

    Attributes
    ----------
    best_index : int
        0-based index of the path point closest to the target.
    best_point : ndarray
        That path point.
    low, high : ndarray
        The neighbouring path points, used as the -1 / +1 levels (sorted per
        factor so that ``low < high``).
    centre : ndarray
        ``(low + high) / 2``, the BBD centre (equal to ``best_point`` on an
        evenly spaced path; the study's 0.58 / 0.65 / 0.72 shows it may differ
        when the printed path is rounded).
    extrapolated : bool
        True when the best point is at an end of the path and a missing
        neighbour was extrapolated by one step (the path should be extended).
    """

    best_index: int
    best_point: np.ndarray
    low: np.ndarray
    high: np.ndarray
    centre: np.ndarray
    extrapolated: bool


def bbd_box_from_path(
    path: np.ndarray,
    responses: Sequence[float],
    target: float,
    origin: Sequence[float] | None = None,
) -> PathBox:
    """Apply the study's rule: BBD around the path point closest to the target.

    Parameters
    ----------
    path : ndarray, shape (n, k)
        Path points (coded or natural units; the result is in the same units).
    responses : sequence of float
        Response measured at each path point.
    target : float
        Target response.
    origin : sequence of float, optional
        The path start (design centre).  Used as the lower neighbour when the
        first path point is the best; otherwise that neighbour is
        extrapolated by one step.

    Returns
    -------
    PathBox
        E.g. a path x2 = 0.58, 0.64, 0.72, ... whose 2nd point is best gives
        the BBD levels 0.58 (-1) and 0.72 (+1).

    Raises
    ------
    ValueError
        If the path has fewer than 2 points or the lengths differ.
    """
    p = np.atleast_2d(np.asarray(path, dtype=float))
    r = np.asarray(responses, dtype=float).ravel()
    if p.shape[0] != r.size:
        raise ValueError(f"{p.shape[0]} path points but {r.size} responses")
    if p.shape[0] < 2:
        raise ValueError("need at least 2 path points to choose BBD levels")
    best = int(np.argmin(np.abs(r - target)))
    extrapolated = False
    if best > 0:
        below = p[best - 1]
    elif origin is not None:
        below = np.asarray(origin, dtype=float).ravel()
    else:
        below = p[0] - (p[1] - p[0])
        extrapolated = True
    if best < p.shape[0] - 1:
        above = p[best + 1]
    else:
        above = p[-1] + (p[-1] - p[-2])
        extrapolated = True
    if extrapolated:
        log.warning("best path point %d is at the end of the path; a neighbour was "
                    "extrapolated - extend the path", best)
    low = np.minimum(below, above)
    high = np.maximum(below, above)
    return PathBox(best, p[best].copy(), low, high, (low + high) / 2.0, extrapolated)


def rsm_design(k: int, centers: int) -> tuple[np.ndarray, str]:
    """Second-order design in coded units for ``k`` factors plus ``centers`` centre points.

    Returns
    -------
    design : ndarray
    name : str
        ``Box-Behnken`` for k >= 3; for k = 2 the face-centred 3x3 design (Box-Behnken
        needs 3 factors); for k = 1 the levels -1, +1 and the centre.
    """
    if k >= 3:
        return box_behnken(k, centers), "Box-Behnken"
    if k == 2:
        return face_centred(2, centers), "3x3 face-centred (2 factors)"
    return np.vstack([[[-1.0], [1.0]], np.zeros((max(centers, 1), 1))]), "three-level (1 factor)"
