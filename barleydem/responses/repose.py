"""Angle of repose from the final state of a heap of spheres.

Several estimators, all reported, because they answer different questions:

``angle_deg`` (surface cone fit)
    A 1 mm height map of the sphere tops is built (the upper envelope seen from above).
    A cone ``z = h0 - tan(a) * |(x, y) - (cx, cy)|`` with a *free* apex is fitted (robust
    soft-L1 least squares) to the cells inside the fit window ``[lo, hi]`` of the heap's
    own height, so the window is defined on the heap, not on fixed bins: first the cells
    whose height lies in ``[lo, hi] * h`` (``h`` the 99.9th percentile of the map), then,
    iterated, the cells where the fitted cone lies in ``[lo, hi] * h0``.  The apex found is the heap
    centre; the surface is then split into ``n_sectors`` azimuthal sectors around it and
    a slope fitted in each; ``angle_spread_deg`` is the standard deviation across sectors.

``angle_image_deg`` (photo-like silhouette)
    The heap is projected on a vertical plane from ``n_views`` azimuths over 180 deg and
    rendered as a binary image (0.2 mm pixels); a morphological opening removes thin
    stem tips, the largest connected region is kept, its outer contour is extracted
    with OpenCV, and a line (height against horizontal position, robust loss) is fitted
    to the left and to the right upper contour between ``lo`` and ``hi`` of the
    silhouette height, as the physical test fits the contour of its side photo.  The angle is the mean over all 2 x ``n_views`` flanks;
    ``angle_image_spread_deg`` their standard deviation.  View 0 is written as an image.

``angle_profile_deg`` (photo-faithful and robust)
    The same side silhouettes, but their 2 x ``n_views`` half-contours (height against
    distance from the heap centre, the cone fit's apex) are reduced to one profile by the
    median at each distance before a Theil-Sen line is fitted in the window (see
    :func:`profile_angles`, which also gives trimmed-mean, mean and per-flank variants).

``angle_photo_deg`` (the study's measurement)
    One side view (view 0 of the silhouettes, the heap seen along ``y``), its right-hand (``+x``)
    contour, one line fitted between ``lo`` and ``hi`` of the silhouette height: what the physical
    test and the study's simulation measured on a single photo.  One flank of one view, so it
    scatters more than the 24-flank estimators that average it.

``angle_hr_deg`` = atan(h99.5 / r95) about the heap's centre of mass is a crude index
kept for comparison with the prototypes.

``collapsed`` (:func:`classify_collapse`): whether the column collapsed into a heap at all;
:func:`summarise_point` turns a design point's runs into its collapse fraction and its
angle over the collapsed runs.

All three are validated on synthetic cones of known slope in ``tests/test_repose_angle.py``.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

if TYPE_CHECKING:  # imported where it is used, so that the CLI starts without it
    import pandas as pd

FIT_LO = 0.2
FIT_HI = 0.8
# the photo-faithful robust estimators (see profile_angles) and the collapse outcome
ROBUST_RESPONSES: tuple[str, ...] = ("angle_profile_deg", "angle_profile_trim_deg", "angle_profile_mean_deg",
                                     "angle_image_median_deg", "angle_image_ts_deg")


def _disc_offsets(radius_px: float) -> tuple[np.ndarray, np.ndarray]:
    r = int(math.ceil(radius_px))
    o = np.arange(-r, r + 1)
    di, dj = np.meshgrid(o, o, indexing="ij")
    m = di ** 2 + dj ** 2 <= radius_px ** 2 + 1e-9
    return di[m], dj[m]


def height_map(x: np.ndarray, y: np.ndarray, z: np.ndarray, rad: np.ndarray, cell: float = 1e-3
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper envelope of sphere tops on a square grid.

    Returns
    -------
    H : (nx, ny) array of heights (0 where no sphere), gx, gy : cell-centre coordinates.
    """
    x0, y0 = x.min() - 2 * rad.max(), y.min() - 2 * rad.max()
    nx = int((x.max() - x0 + 2 * rad.max()) / cell) + 2
    ny = int((y.max() - y0 + 2 * rad.max()) / cell) + 2
    H = np.zeros((nx, ny))
    ix = np.floor((x - x0) / cell).astype(int)
    iy = np.floor((y - y0) / cell).astype(int)
    di, dj = _disc_offsets(rad.max() / cell + 0.5)
    cx = x0 + (ix + 0.5) * cell
    cy = y0 + (iy + 0.5) * cell
    for p, q in zip(di, dj):  # loop over the few stencil offsets, vectorised over spheres
        dx = cx + p * cell - x
        dy = cy + q * cell - y
        h2 = rad ** 2 - dx ** 2 - dy ** 2
        ok = h2 >= 0
        np.maximum.at(H, (np.clip(ix[ok] + p, 0, nx - 1), np.clip(iy[ok] + q, 0, ny - 1)),
                      z[ok] + np.sqrt(h2[ok]))
    gx = x0 + (np.arange(nx) + 0.5) * cell
    gy = y0 + (np.arange(ny) + 0.5) * cell
    return H, gx, gy


def cone_fit(H: np.ndarray, gx: np.ndarray, gy: np.ndarray, lo: float = FIT_LO, hi: float = FIT_HI,
             n_sectors: int = 8) -> dict:
    """Fit a free-apex cone to the height map cells within the window; see module doc."""
    from scipy import optimize

    X, Y = np.meshgrid(gx, gy, indexing="ij")
    filled = H > 0
    if filled.sum() < 10:
        return {"angle_deg": math.nan, "angle_spread_deg": math.nan, "angle_sectors_deg": [],
                "apex_x_mm": math.nan, "apex_y_mm": math.nan, "height_mm": math.nan,
                "cone_apex_height_mm": math.nan}
    h = float(np.quantile(H[filled], 0.999))
    w = H[filled]
    x0 = float(np.average(X[filled], weights=w))
    y0 = float(np.average(Y[filled], weights=w))
    cell = float(gx[1] - gx[0]) if len(gx) > 1 else 1e-3
    pv = np.array([x0, y0, h, 0.5])
    m = (H >= lo * h) & (H <= hi * h)
    # Selecting cells by their measured height truncates the response and flattens the
    # fitted slope; so after a first fit the window is re-selected on the fitted cone's
    # height at each cell (a selection on the regressor, which does not bias the slope).
    for _ in range(4):
        xs, ys, zs = X[m], Y[m], H[m]
        if len(zs) < 10:
            break
        sol = optimize.least_squares(
            lambda q: zs - (q[2] - q[3] * np.hypot(xs - q[0], ys - q[1])),
            pv, loss="soft_l1", f_scale=2 * cell)
        pv = sol.x
        pred = pv[2] - pv[3] * np.hypot(X - pv[0], Y - pv[1])
        m = filled & (pred >= lo * pv[2]) & (pred <= hi * pv[2])
    xs, ys, zs = X[m], Y[m], H[m]
    cx, cy, h0, t = pv
    r = np.hypot(xs - cx, ys - cy)
    phi = np.arctan2(ys - cy, xs - cx)
    sectors = []
    for s in range(n_sectors):
        a0 = -math.pi + 2 * math.pi * s / n_sectors
        sel = (phi >= a0) & (phi < a0 + 2 * math.pi / n_sectors)
        if sel.sum() >= 5 and np.ptp(r[sel]) > 2 * cell:
            slope = np.polyfit(r[sel], zs[sel], 1)[0]
            sectors.append(math.degrees(math.atan(max(-slope, 0.0))))
    return {"angle_deg": math.degrees(math.atan(max(t, 0.0))),
            "angle_spread_deg": float(np.std(sectors, ddof=1)) if len(sectors) > 1 else math.nan,
            "angle_sectors_deg": [round(v, 3) for v in sectors],
            "apex_x_mm": 1e3 * cx, "apex_y_mm": 1e3 * cy, "height_mm": 1e3 * h,
            "cone_apex_height_mm": 1e3 * h0}


def silhouette(u: np.ndarray, z: np.ndarray, rad: np.ndarray, px: float = 2e-4, opening: float = 1.2e-3
               ) -> tuple[np.ndarray, float]:
    """Binary side-view image (rows = height from the floor upwards, uint8 0/255).

    Returns the image and the coordinate ``u`` of column 0.
    """
    import cv2
    from scipy import stats

    u0 = u.min() - 3 * rad.max()
    nu = int((u.max() + 3 * rad.max() - u0) / px) + 2
    nz = int((z.max() + 3 * rad.max()) / px) + 2
    img = np.zeros((nz, nu), np.uint8)
    di, dj = _disc_offsets(rad.max() / px)
    iz = np.round(z / px).astype(int)
    iu = np.round((u - u0) / px).astype(int)
    img[np.clip(iz[:, None] + di, 0, nz - 1), np.clip(iu[:, None] + dj, 0, nu - 1)] = 255
    if opening > 0:
        k = max(3, int(round(opening / px)) | 1)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        base = int(round(2 * rad.max() / px))
        keep = img[:base].copy()       # the floor layer stays, so the foot is not eroded
        img = cv2.morphologyEx(img, cv2.MORPH_OPEN, kernel)
        img[:base] = keep
    n, lab, stats, _ = cv2.connectedComponentsWithStats(img, connectivity=8)
    if n > 1:
        big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        img = np.where(lab == big, 255, 0).astype(np.uint8)
    return img, u0


def _fit_flank(u: np.ndarray, zt: np.ndarray, top: float, lo: float, hi: float) -> tuple[float, float] | None:
    """Robust line z = a + b u through one flank of a profile, window on the fitted line."""
    from scipy import optimize

    sel = (zt >= lo * top) & (zt <= hi * top)
    line = None
    for _ in range(4):
        if sel.sum() < 5 or np.ptp(u[sel]) <= 0:
            return line
        us, zs = u[sel], zt[sel]
        b0, a0 = np.polyfit(us, zs, 1)
        sol = optimize.least_squares(lambda q: zs - (q[0] + q[1] * us), [a0, b0], loss="soft_l1",
                                     f_scale=0.02 * top)
        line = (float(sol.x[0]), float(sol.x[1]))
        pred = line[0] + line[1] * u
        # re-select on the fitted line (the regressor), not on the measured heights
        sel = (pred >= lo * top) & (pred <= hi * top) & (zt > 0)
    return line


def flank_angles(img: np.ndarray, lo: float = FIT_LO, hi: float = FIT_HI) -> tuple[float, float, dict]:
    """Fit lines to the left and right upper contour of a silhouette.

    The outer contour (OpenCV) gives, per image column, the top of the heap's profile
    (the line a side photo shows against the background).  Each flank, from the apex
    outwards, gets a robust straight-line fit of height against horizontal position in
    the window ``[lo, hi]`` of the silhouette height; a stem standing up at the edge
    spans few columns, so it cannot tilt the line as it would a fit of position
    against height.

    Returns (left angle, right angle, fit lines for drawing) in degrees; NaN where a flank
    has too few contour columns.
    """
    import cv2
    import pandas as pd

    contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return math.nan, math.nan, {}
    pts = max(contours, key=cv2.contourArea).reshape(-1, 2)  # (col, row); row 0 is the floor
    prof = pd.Series(pts[:, 1]).groupby(pts[:, 0]).max()      # upper contour per column
    cols = prof.index.to_numpy(float)
    zt = prof.to_numpy(float)
    top = float(np.quantile(zt, 0.995))
    # apex: where a profile smoothed over ~1/10 of the heap width peaks
    w = max(3, len(zt) // 10)
    smooth = pd.Series(zt).rolling(w, center=True, min_periods=1).median().to_numpy()
    c0 = cols[int(np.argmax(smooth))]
    out, lines = [], {}
    for side, sgn in (("left", -1), ("right", 1)):
        m = sgn * (cols - c0) >= 0
        line = _fit_flank(cols[m], zt[m], top, lo, hi)
        if line is None or sgn * line[1] >= 0:
            out.append(math.nan)
            continue
        out.append(math.degrees(math.atan(abs(line[1]))))
        # the fitted segment between the window's heights, for drawing
        lines[side] = (line, (line[0] - hi * top) / -line[1], (line[0] - lo * top) / -line[1])
    return out[0], out[1], lines


def side_views(x, y, z, rad, n_views: int = 12, px: float = 2e-4, opening: float = 1.2e-3
               ) -> list[tuple[float, np.ndarray, float]]:
    """``n_views`` side silhouettes over 180 deg: (azimuth, image, u of column 0) each."""
    out = []
    for k in range(n_views):
        ph = math.pi * k / n_views
        img, u0 = silhouette(x * math.cos(ph) + y * math.sin(ph), z, rad, px, opening)
        out.append((ph, img, u0))
    return out


def image_angle(x, y, z, rad, n_views: int = 12, px: float = 2e-4, opening: float = 1.2e-3,
                lo: float = FIT_LO, hi: float = FIT_HI, image_path: Path | str | None = None,
                views: list | None = None) -> dict:
    """Photo-like silhouette angle over ``n_views`` azimuths (see module doc)."""
    flanks = []
    views = views if views is not None else side_views(x, y, z, rad, n_views, px, opening)
    for k, (_, img, _) in enumerate(views):
        left, right, lines = flank_angles(img, lo, hi)
        flanks += [left, right]
        if k == 0 and image_path is not None:
            _write_image(img, lines, image_path)
    f = np.array(flanks, float)
    ok = np.isfinite(f)
    return {"angle_image_deg": float(f[ok].mean()) if ok.any() else math.nan,
            "angle_image_spread_deg": float(f[ok].std(ddof=1)) if ok.sum() > 1 else math.nan,
            "angle_image_flanks_valid": int(ok.sum()), "angle_image_flanks": [round(v, 3) for v in f]}


def _upper_contour(img: np.ndarray) -> np.ndarray:
    """Height (rows, floor = 0) of the highest filled pixel of every image column; 0 if none."""
    filled = img > 0
    top = img.shape[0] - 1 - np.argmax(filled[::-1], axis=0)
    return np.where(filled.any(axis=0), top + 1, 0).astype(float)


def half_profiles(x, y, z, rad, centre: tuple[float, float], n_views: int = 12, px: float = 2e-4,
                  opening: float = 1.2e-3, views: list | None = None) -> np.ndarray:
    """The right and left upper contours of ``n_views`` side silhouettes, about one centre.

    Each side view (azimuths over 180 deg, rendered as in :func:`silhouette`) gives two
    half-profiles: contour height against horizontal distance ``s`` from the heap centre's
    projection, to the right and to the left.  Returns a ``(2 n_views, n_s)`` array of
    heights in metres at ``s = j px`` (0 beyond the silhouette's foot).
    """
    rows = []
    views = views if views is not None else side_views(x, y, z, rad, n_views, px, opening)
    for ph, img, u0 in views:
        top = _upper_contour(img) * px
        jc = int(round((centre[0] * math.cos(ph) + centre[1] * math.sin(ph) - u0) / px))
        jc = min(max(jc, 0), len(top) - 1)
        rows += [top[jc:], top[jc::-1]]
    n = max(len(r) for r in rows)
    return np.array([np.pad(r, (0, n - len(r))) for r in rows])


def _theil_sen_window(s: np.ndarray, h: np.ndarray, lo: float, hi: float, max_points: int = 400
                      ) -> tuple[float, float] | None:
    """Theil-Sen line ``h = a + b s`` over the window ``[lo, hi]`` of the line's own apex height.

    The first window is on the measured heights (below ``hi`` of the profile's top, down to
    where it first falls below ``lo``); then, iterated, the window is re-selected on the
    fitted line (the regressor), whose intercept ``a`` is the apex height, so a stem standing
    up at the apex does not set the window.  Returns ``(a, b)`` or None (too few points).
    """
    from scipy import stats

    ok = np.isfinite(h)
    if ok.sum() < 5:
        return None
    top = float(np.max(h[ok]))
    below = np.nonzero(ok & (h < lo * top) & (s > s[np.argmax(np.where(ok, h, -1))]))[0]
    end = below[0] if len(below) else len(s)
    sel = ok & (h <= hi * top) & (h >= lo * top) & (np.arange(len(s)) < end)
    line = None
    for _ in range(4):
        idx = np.nonzero(sel)[0]
        if len(idx) < 5 or np.ptp(s[idx]) <= 0:
            return line
        if len(idx) > max_points:  # Theil-Sen is quadratic in the points: thin evenly
            idx = idx[np.linspace(0, len(idx) - 1, max_points).astype(int)]
        b, a, _, _ = stats.theilslopes(h[idx], s[idx])
        line = (float(a), float(b))
        if not (a > 0 and b < 0):
            return line
        pred = a + b * s
        sel = ok & (pred >= lo * a) & (pred <= hi * a)
    return line


def _angle(line: tuple[float, float] | None) -> float:
    if line is None or not line[1] < 0:
        return math.nan
    return math.degrees(math.atan(-line[1]))


def profile_angles(x, y, z, rad, centre: tuple[float, float], n_views: int = 12, px: float = 2e-4,
                   opening: float = 1.2e-3, lo: float = FIT_LO, hi: float = FIT_HI, trim: float = 0.25,
                   views: list | None = None) -> dict:
    """Photo-faithful angles made robust to single stems (see the module doc).

    ``angle_profile_deg``: the 2 x ``n_views`` half-profiles of the side silhouettes about the
    heap centre are reduced to one profile by their median at every distance (a stem sticking
    out in one view moves one of the 24), and a Theil-Sen line is fitted to it in the window.
    ``angle_profile_trim_deg`` and ``angle_profile_mean_deg`` reduce by a ``trim``-trimmed
    mean and by the mean instead.  ``angle_image_ts_deg``: a Theil-Sen line per half-profile,
    then the median over the flanks.
    """
    from scipy import stats

    P = half_profiles(x, y, z, rad, centre, n_views, px, opening, views)
    s = np.arange(P.shape[1]) * px
    out = {}
    for key, prof in (("angle_profile_deg", np.median(P, axis=0)),
                      ("angle_profile_trim_deg", stats.trim_mean(P, trim, axis=0)),
                      ("angle_profile_mean_deg", P.mean(axis=0))):
        out[key] = _angle(_theil_sen_window(s, prof, lo, hi))
    flanks = np.array([_angle(_theil_sen_window(s, row, lo, hi)) for row in P])
    ok = np.isfinite(flanks)
    out["angle_image_ts_deg"] = float(np.median(flanks[ok])) if ok.any() else math.nan
    out["angle_image_ts_flanks_valid"] = int(ok.sum())
    return out


def _write_image(img: np.ndarray, lines: dict, path: Path | str) -> None:
    import cv2

    pic = cv2.cvtColor(255 - img, cv2.COLOR_GRAY2BGR)
    for (a, b), u0, u1 in lines.values():
        p0 = (int(round(u0)), int(round(a + b * u0)))
        p1 = (int(round(u1)), int(round(a + b * u1)))
        cv2.line(pic, p0, p1, (0, 0, 255), 3)
    cv2.imwrite(str(path), cv2.flip(pic, 0))  # row 0 is the floor: flip so up is up


def height_over_radius(x, y, z, rad) -> dict:
    """``angle_photo_deg`` (the study's measurement)
    One side view (view 0 of the silhouettes, the heap seen along ``y``), its right-hand (``+x``)
    contour, one line fitted between ``lo`` and ``hi`` of the silhouette height: what the physical
    test and the study's simulation measured on a single photo.  One flank of one view, so it
    scatters more than the 24-flank estimators that average it.

``angle_hr_deg`` = atan(h99.5 / r95) about the centre of mass, with r95 and the offset."""
    cxm, cym = x.mean(), y.mean()
    h995 = float(np.quantile(z + rad, 0.995))
    r95 = float(np.quantile(np.hypot(x - cxm, y - cym), 0.95))
    return {"angle_hr_deg": math.degrees(math.atan2(h995, r95)), "spread_radius_mm": 1e3 * r95,
            "com_offset_mm": 1e3 * math.hypot(cxm, cym)}


def moment_angle(x, y, z) -> float:
    """``angle_moment_deg`` = atan(2 <z> / <rho>): the slope of the cone with the heap's first moments.

    A solid cone of height ``h`` and base radius ``R`` standing on the floor (z = 0) has its mass
    at a mean height ``h / 4`` and a mean distance ``R / 2`` from its axis, so ``h / R`` = 2 <z> /
    <rho>.  The spheres' centres are their masses' centres; distances are from the heap's centre of
    mass.  Every sphere counts in proportion to where it lies: no contour, no window, no quantile.
    """
    rho = np.hypot(x - x.mean(), y - y.mean())
    return math.degrees(math.atan2(2.0 * float(np.mean(z)), float(np.mean(rho))))


# collapse rule (see classify_collapse); checked on the measured runs in docs/measurements.md
COLLAPSE_MAX_HEIGHT_RATIO = 0.6
COLLAPSE_MIN_OUTSIDE = 0.2


def classify_collapse(height: float, packed_height: float | None, outside_fraction: float | None) -> bool:
    """Did the column collapse into a heap?  A documented rule on height and spread.

    Collapsed when the final heap (99.5th percentile of the sphere tops) is lower than
    ``COLLAPSE_MAX_HEIGHT_RATIO`` of the packed column's top *and* more than
    ``COLLAPSE_MIN_OUTSIDE`` of the spheres lie outside the tube's radius.  A standing
    column keeps its height and its spheres inside the footprint; a column that only sheds
    its top keeps most of its height.  Either quantity may be None (not known): the rule
    then rests on the other one.
    """
    checks = []
    if packed_height is not None and packed_height > 0:
        checks.append(height / packed_height < COLLAPSE_MAX_HEIGHT_RATIO)
    if outside_fraction is not None:
        checks.append(outside_fraction > COLLAPSE_MIN_OUTSIDE)
    if not checks:
        raise ValueError("classify_collapse needs the packed height or the outside fraction")
    return bool(all(checks))


def analyse(atoms: pd.DataFrame, tube_radius: float | None = None, packed_height: float | None = None,
            image_path: Path | str | None = None,
            lo: float = FIT_LO, hi: float = FIT_HI, n_views: int = 12, n_sectors: int = 8) -> dict:
    """All repose responses of a final heap (columns x, y, z and radius, SI units).

    ``packed_height`` (m, the packed column's top) and ``tube_radius`` feed the collapse
    classification (:func:`classify_collapse`).
    """
    d = atoms[atoms["z"] > -1e-3]
    x, y, z = (d[c].to_numpy(float) for c in ("x", "y", "z"))
    rad = d["radius"].to_numpy(float) if "radius" in d else np.full(len(d), 8e-4)
    H, gx, gy = height_map(x, y, z, rad)
    out = cone_fit(H, gx, gy, lo, hi, n_sectors)
    views = side_views(x, y, z, rad, n_views)
    out.update(image_angle(x, y, z, rad, lo=lo, hi=hi, image_path=image_path, views=views))
    f = np.array(out["angle_image_flanks"], float)
    # the study's own measurement: one side photo (view 0, looking along y), its right-hand contour
    # (the +x flank), one line
    out["angle_photo_deg"] = float(f[1])
    out["angle_image_median_deg"] = float(np.median(f[np.isfinite(f)])) if np.isfinite(f).any() else math.nan
    centre = (1e-3 * out["apex_x_mm"], 1e-3 * out["apex_y_mm"])
    if not all(map(math.isfinite, centre)):
        centre = (float(x.mean()), float(y.mean()))
    out.update(profile_angles(x, y, z, rad, centre, lo=lo, hi=hi, views=views))
    out.update(height_over_radius(x, y, z, rad))
    h995 = float(np.quantile(z + rad, 0.995))
    out["heap_height_mm"] = 1e3 * h995
    outside = float(np.mean(np.hypot(x, y) > tube_radius)) if tube_radius is not None else None
    if outside is not None:
        out["outside_tube_fraction"] = outside
    if packed_height is not None:
        out["height_ratio"] = h995 / packed_height
    if outside is not None or packed_height is not None:
        out["collapsed"] = classify_collapse(h995, packed_height, outside)
    return out


def summarise_point(rows: Sequence[Mapping], response: str) -> dict:
    """A design point's responses from its replicate rows: standing columns are an outcome.

    Parameters
    ----------
    rows : sequence of mappings
        The point's run results (each with ``collapsed`` and ``response``).
    response : str
        The angle to average.

    Returns
    -------
    dict
        ``n_runs``, ``n_collapsed``, ``collapse_fraction`` (a response of its own), and
        over the collapsed runs only: ``mean`` (NaN if none), ``sd`` (NaN if fewer than 2)
        and ``se``; ``n_mean`` is the number of runs the mean stands on.
    """
    n = len(rows)
    vals = np.array([float(r[response]) for r in rows if r.get("collapsed")], float)
    vals = vals[np.isfinite(vals)]
    k = int(sum(bool(r.get("collapsed")) for r in rows))
    sd = float(vals.std(ddof=1)) if len(vals) > 1 else math.nan
    return {"n_runs": n, "n_collapsed": k, "collapse_fraction": k / n if n else math.nan,
            "n_mean": int(len(vals)), "mean": float(vals.mean()) if len(vals) else math.nan,
            "sd": sd, "se": sd / math.sqrt(len(vals)) if len(vals) > 1 else math.nan}
