"""A vessel's profile and the measurements a pottery report lists, about a fitted axis (issue 24).

About the axis (:func:`stoneline.geometry.revolution.fit_axis`) every point
has a radius ``r`` and a height ``z``; a surface of revolution collapses to
curves in that half-plane, a band as wide as the scan's noise.  The band's
centre line is found by moving least squares on a grid of cells one
spacing wide: each occupied cell is projected onto the principal line of
the points within ``REACH`` spacings of it, which averages the noise of
every point round the circumference.  The projected cells are thinned and
ordered (:func:`~stoneline.geometry.chains.longest_paths`): the profile
runs from one end of the wall, round the rim, to the other.

Measurements (:func:`measure`), in the points' units:

- ``height``: the profile's extent along the axis;
- ``rim_diameter``: twice the largest radius of the profile within
  ``END_SHARE`` of the height from the top, where the rim chart reads it
  (the outer lip); None where the rim is not present;
- ``base_diameter``: the same at the bottom, where the base closes on the
  axis; None otherwise;
- ``max_diameter``: twice the profile's largest radius;
- ``wall_thickness``: the distance across the wall from each profile point
  to the nearest point of the profile that lies far from it along the
  profile (the other face), as (median, 5th, 95th percentile);
- ``rim_fraction``: the share of the rim circle the rim's points cover
  (bins about two spacings long), the rim percentage a rim chart gives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stoneline.geometry.chains import longest_paths
from stoneline.geometry.revolution import END_SHARE, Revolution, arc_bins, arc_share, cylindrical, occupied_bins

__all__ = ["Profile", "Vessel", "vessel_profile", "measure"]

#: Moving least squares over the cells within this many spacings.
REACH = 3
#: A noisy band gets a window this many times its half width (in cells), up to MAX_REACH.
BAND_REACH, MAX_REACH = 3.0, 8
#: Projections of each sample onto the centre line.
SHIFTS = 3
#: Profile samples are this many spacings apart.
STEP = 1.0
#: The points collapsed onto the half-plane are at most this many (a seeded sample).
PROFILE_POINTS = 200_000
#: The outer face is read between these many spacings past the window's reach from the rim's or the base's level.
OUTER_NEAR, OUTER_FAR = 1.0, 6.0
#: An end's level is taken from the points beyond the profile's extreme when there are this many.
LEVEL_POINTS = 20
#: The rim is present where its level points cover this share of the object's angular extent.
RIM_ARC = 0.8


@dataclass(frozen=True)
class Profile:
    """The profile of a surface of revolution in its half-plane.

    Attributes
    ----------
    rz : (m, 2) float ndarray
        (radius, height) along the profile, in order, in the points' units;
        height is measured along the axis from its point.
    reach : float
        The half width of the window that drew it, in the points' units: its
        corners are rounded over about this much.
    """

    rz: np.ndarray
    reach: float = 0.0


@dataclass(frozen=True)
class Vessel:
    """A vessel's axis, profile and measurements (see the module docstring); lengths in the points' units."""

    revolution: Revolution
    profile: Profile
    height: float
    rim_diameter: float | None
    base_diameter: float | None
    max_diameter: float
    wall_thickness: tuple | None
    rim_fraction: float | None
    rim_present: bool
    base_present: bool

    def report(self) -> dict:
        """The ``"vessel"`` entry of report.json (file coordinates; ``None`` for what is not present)."""
        rev = self.revolution
        return {
            "axis": [round(float(v), 6) for v in rev.axis],
            "axis_point": [float(v) for v in rev.point],
            "axis_rule": rev.rule,
            "residual": round(rev.residual, 4),
            "height": _round(self.height),
            "rim_diameter": _round(self.rim_diameter),
            "base_diameter": _round(self.base_diameter),
            "max_diameter": _round(self.max_diameter),
            "wall_thickness": None if self.wall_thickness is None else {
                "median": _round(self.wall_thickness[0]),
                "range": [_round(self.wall_thickness[1]), _round(self.wall_thickness[2])]},  # 5th-95th percentile
            "rim_fraction": None if self.rim_fraction is None else round(self.rim_fraction, 3),
            "rim_present": self.rim_present,
            "base_present": self.base_present,
        }


def _round(v):
    return None if v is None else float(np.format_float_positional(v, precision=5, unique=True, fractional=False))


def _cell_moments(r, z, cell):
    """Per occupied cell of a grid on (r, z): its index (i, j) and the count and sums of r, z, r^2, rz, z^2."""
    i = np.floor(r / cell).astype(np.int64)
    j = np.floor((z - z.min()) / cell).astype(np.int64)
    shape = (int(i.max()) + 1, int(j.max()) + 1)
    flat = i * shape[1] + j
    size = shape[0] * shape[1]
    grids = [np.bincount(flat, weights=w, minlength=size).reshape(shape)
             for w in (np.ones_like(r), r, z, r * r, r * z, z * z)]
    return grids


def _box(grid, half):
    """Sums of a 2D grid over the (2 half + 1)^2 box about each cell (a summed-area table)."""
    g = np.pad(grid, ((half + 1, half), (half + 1, half)))
    s = g.cumsum(axis=0).cumsum(axis=1)
    w = 2 * half + 1
    return s[w:, w:] - s[:-w, w:] - s[w:, :-w] + s[:-w, :-w]


def vessel_profile(points: np.ndarray, rev: Revolution, spacing: float, *, seed: int = 0) -> Profile:
    """The profile's centre line in the (radius, height) half-plane (see the module docstring).

    Parameters
    ----------
    points : (n, 3) float ndarray
    rev : Revolution
        The fitted axis.
    spacing : float
        The cloud's mean point spacing (> 0).
    seed : int, default=0
        For the sample of at most ``PROFILE_POINTS`` points.

    Returns
    -------
    Profile
        Its ``rz`` is the longest ordered run of the centre line (empty when
        the points are too few).
    """
    p = np.asarray(points, dtype=np.float64)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) > PROFILE_POINTS:
        p = p[np.sort(np.random.default_rng(seed).choice(len(p), PROFILE_POINTS, replace=False))]
    r, z, _ = cylindrical(p, rev.axis, rev.point)
    cell = float(spacing)
    grids = _cell_moments(r, z, cell)
    origin = np.array([0.0, z.min()])
    reach = REACH
    proj, spread = _project(grids, reach, origin, cell)
    wider = int(np.ceil(BAND_REACH * spread / cell))
    if wider > REACH:  # a noisy band: a window that spans it
        reach = min(wider, MAX_REACH)
        proj, spread = _project(grids, reach, origin, cell)
    # thin the projected cells to one sample per STEP spacings, then order them
    key = np.floor(proj / (STEP * cell)).astype(np.int64)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    thin = np.column_stack([np.bincount(inv, weights=proj[:, k]) for k in (0, 1)]) / cnt[:, None]
    if len(thin) < 3:
        return Profile(rz=np.zeros((0, 2)), reach=reach * cell)
    paths = longest_paths(thin, 3.0 * STEP * cell)
    best = max(paths, key=len) if paths else np.arange(0)
    return Profile(rz=_smooth(thin[best]), reach=reach * cell)


def _project(grids, reach: int, origin: np.ndarray, cell: float):
    """Each occupied cell's centroid moved onto the band's centre line; the band's half width.

    A point is projected onto the principal line of the window about its
    cell, then again from the cell it lands in (``SHIFTS`` times): a window
    about a cell at the band's fringe sees the band's middle off centre, so
    one projection leaves the fringe's samples beside the line.
    """
    n = grids[0]
    box = [_box(g, reach) for g in grids]
    occ = n > 0
    safe = np.maximum(box[0], 1)
    mr, mz = box[1] / safe, box[2] / safe
    crr, crz, czz = box[3] / safe - mr * mr, box[4] / safe - mr * mz, box[5] / safe - mz * mz
    # the principal (tangent) direction of each window, and the variance across it
    half_tr, det = 0.5 * (crr + czz), crr * czz - crz * crz
    root = np.sqrt(np.maximum(half_tr * half_tr - det, 0.0))
    lam_big, lam_small = half_tr + root, np.maximum(half_tr - root, 0.0)
    tr_, tz_ = crz, lam_big - crr
    flat = np.hypot(tr_, tz_) < 1e-12  # already diagonal
    tr_ = np.where(flat, np.where(crr >= czz, 1.0, 0.0), tr_)
    tz_ = np.where(flat, np.where(crr >= czz, 0.0, 1.0), tz_)
    norm = np.hypot(tr_, tz_)
    tr_, tz_ = tr_ / norm, tz_ / norm
    pos = np.column_stack([grids[1][occ] / n[occ], grids[2][occ] / n[occ]])
    for _ in range(SHIFTS):
        i = np.clip(np.floor((pos[:, 0] - origin[0]) / cell).astype(np.int64), 0, n.shape[0] - 1)
        j = np.clip(np.floor((pos[:, 1] - origin[1]) / cell).astype(np.int64), 0, n.shape[1] - 1)
        along = (pos[:, 0] - mr[i, j]) * tr_[i, j] + (pos[:, 1] - mz[i, j]) * tz_[i, j]
        seen = box[0][i, j] > 0
        pos = np.where(seen[:, None], np.column_stack([mr[i, j] + along * tr_[i, j], mz[i, j] + along * tz_[i, j]]),
                       pos)
    return pos, float(np.median(np.sqrt(lam_small[occ])))


def _smooth(rz: np.ndarray) -> np.ndarray:
    """The ordered profile smoothed along itself by a (1, 2, 3, 2, 1) / 9 window; its ends kept."""
    if len(rz) < 5:
        return rz
    w = np.array([1.0, 2.0, 3.0, 2.0, 1.0]) / 9.0
    out = rz.copy()
    for k in range(2):
        out[2:-2, k] = np.convolve(rz[:, k], w, mode="valid")
    return out


def measure(points: np.ndarray, rev: Revolution, spacing: float, *, seed: int = 0) -> Vessel:
    """The vessel's profile and measurements about the axis ``rev`` (see the module docstring)."""
    prof = vessel_profile(points, rev, spacing, seed=seed)
    p = np.asarray(points, dtype=np.float64)
    p = p[np.isfinite(p).all(axis=1)]
    r, z, theta = cylindrical(p, rev.axis, rev.point)
    rz = prof.rz
    # near the axis the band holds few points (the circle there is short): its ends there are not the levels
    off_axis = rz[rz[:, 0] > 2.0 * prof.reach] if len(rz) else rz
    ref = off_axis if len(off_axis) else rz
    lo, hi = (float(ref[:, 1].min()), float(ref[:, 1].max())) if len(ref) else (float(z.min()), float(z.max()))
    # the centre line's window rounds a flat lip or foot inward: the points under its middle give the level
    lo, hi = _level(rz, r, z, lo, prof.reach), _level(rz, r, z, hi, prof.reach)
    top = z >= z.max() - END_SHARE * (z.max() - z.min())
    arc = arc_share(theta[top], theta, arc_bins(float(np.median(r[top])), spacing))
    rim_present = bool(rev.closed[1] is False and arc >= RIM_ARC)
    base_present = bool(rev.closed[0])
    rim_r = _outer_radius_at(rz, hi, -1.0, spacing, prof.reach) if rim_present else None
    base_r = _outer_radius_at(rz, lo, 1.0, spacing, prof.reach) if base_present else None
    rim_d = None if rim_r is None else 2.0 * rim_r
    base_d = None if base_r is None else 2.0 * base_r
    max_d = 2.0 * float(rz[:, 0].max()) if len(rz) else 2.0 * float(np.quantile(r, 0.99))
    rim_fraction = _circle_share(theta[top], r[top], spacing) if rim_present else None
    return Vessel(revolution=rev, profile=prof, height=hi - lo, rim_diameter=rim_d, base_diameter=base_d,
                  max_diameter=max_d, wall_thickness=_thickness(rz, spacing), rim_fraction=rim_fraction,
                  rim_present=rim_present, base_present=base_present)


def _level(rz: np.ndarray, r: np.ndarray, z: np.ndarray, extreme: float, reach: float) -> float:
    """An end's level: the median height of the points near the profile's ``extreme`` there, under the
    middle of the end's face (clear of its corners by the window's ``reach``, and of the axis); the
    extreme itself where the face is narrower or the points are few."""
    face = rz[np.abs(rz[:, 1] - extreme) <= reach, 0]
    if len(face) < 2:
        return extreme
    r_lo, r_hi = max(float(face.min()) + reach, 2.0 * reach), float(face.max()) - reach
    sel = (r >= r_lo) & (r <= r_hi) & (np.abs(z - extreme) <= 2.0 * reach)
    return float(np.median(z[sel])) if r_hi > r_lo and np.count_nonzero(sel) >= LEVEL_POINTS else extreme


def _outer_radius_at(rz: np.ndarray, level: float, inward: float, spacing: float, reach: float) -> float | None:
    """The outer face's radius at the height ``level`` (the rim's or the base's), extrapolated along the face.

    From the profile's extreme point at that end (``inward``: +1 for the
    bottom, -1 for the top) the profile is followed both ways; each way's
    first run of points between ``OUTER_NEAR`` and ``OUTER_FAR`` spacings
    past the window's ``reach`` from the level is a face (the exterior and the interior below a rim;
    below a base, the exterior only).  The face of the larger radius is the
    outer one: a line fitted to it is read at the level, so the face's
    slope and the rounding of the lip by the centre line's window cost
    nothing.
    """
    if len(rz) < 3:
        return None
    dz = inward * (rz[:, 1] - level)
    near, far = reach + OUTER_NEAR * spacing, reach + OUTER_FAR * spacing
    start = int(np.argmin(dz))
    faces = []
    for step in (-1, 1):
        k, run = start, []
        while 0 <= k < len(rz):
            inside = near <= dz[k] <= far
            if inside:
                run.append(k)
            elif run or dz[k] > far:
                break
            k += step
        if len(run) >= 2:
            faces.append(np.array(run))
    if not faces:
        return float(rz[dz <= far, 0].max())
    face = max(faces, key=lambda f: float(np.median(rz[f, 0])))
    _, icpt = np.polyfit(dz[face], rz[face, 0], 1)
    return float(icpt)


def _circle_share(theta, r, spacing) -> float:
    """The share of the full circle the points cover, in bins about two spacings long on the circle."""
    radius = float(np.median(r))
    bins = int(np.clip(2 * np.pi * radius / (2.0 * spacing), 36, 3600))
    return float(np.count_nonzero(occupied_bins(theta, bins)) / bins)


def _thickness(rz: np.ndarray, spacing: float):
    """(median, 5th, 95th percentile) of the distance across the wall, or None where the profile has one face."""
    if len(rz) > 3000:  # the pairwise distances stay small
        rz = rz[:: int(np.ceil(len(rz) / 3000))]
    if len(rz) < 10:
        return None
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(rz, axis=0), axis=1))]
    d = np.linalg.norm(rz[:, None, :] - rz[None, :, :], axis=2)
    # the other face: far along the profile for how near it is across (not a neighbour on the same face)
    far = np.abs(s[:, None] - s[None, :]) > 3.0 * d + 4.0 * spacing
    d = np.where(far, d, np.inf)
    across = d.min(axis=1)
    ok = np.isfinite(across)
    if np.count_nonzero(ok) < 5:
        return None
    a = across[ok]
    return float(np.median(a)), float(np.quantile(a, 0.05)), float(np.quantile(a, 0.95))
