"""Boundary points, docs/method.md step 7: the angle criterion (Bendels et al. 2006) and a robust test.

The angle criterion (``boundary_test="angle"``, the paper's): the neighbours
of p are projected onto its tangent plane; the angles of the projections
around p are sorted and the largest gap between consecutive angles (the
wrap-around included) is theta_max.  p is a boundary point when theta_max >
epsilon.  The paper's epsilon = 20 deg cannot work with this criterion (16
evenly spread neighbours already leave 22.5 deg gaps); the default is 90 deg,
as in PCL.

Alone it fails where the sampling is uneven: a fixed-radius neighbourhood in
a sparse part holds a handful of points, and a handful of random directions
leaves a gap > 90 deg more often than not (m random angles: a gap > theta
with probability ~ m (1 - theta / 2 pi)^(m - 1)); on closed surfaces ~1 %, on
open patches of varying density most of the "boundary" lies in the interior.
The robust test (``boundary_test="robust"``, the default) asks for what a
straight border seen from ``BAND`` x rho inside (rho: the farthest neighbour
used) looks like, by three pieces of evidence:

* the angle criterion: theta_max > max(epsilon, 2 acos(BAND)) (120 deg);
* the half-disc criterion (Bendels et al.): the neighbourhood's centroid in
  the tangent plane lies at least s(BAND) rho from p, s(delta) the centroid
  shift of a disc cut by a chord at delta rho (s(0) = 4 / (3 pi) = 0.42 for a
  half-disc, s(1/2) = 0.17); a random interior neighbourhood of m points
  shifts it by ~ rho / (2 sqrt(m)) per axis;
* support: a border is a line, so at least ``SUPPORT`` neighbours pass the two
  tests as well, with inward directions (the centroid's) within 60 deg of p's;
  scattered false positives of a sparse part almost never do.

A neighbourhood that spans no area (all neighbours on one line through p, or
none) is on the border, as with the angle criterion.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError

# Cephes' arctangent (S. L. Moshier): a rational approximation on
# |x| <= tan(pi/8) after range reduction, relative error ~2e-16.  Unlike the C
# library's atan2 (a call per neighbour, most of this kernel's time before)
# it vectorises.
_MOREBITS = 6.123233995736765886130e-17
_P0, _P1, _P2, _P3, _P4 = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
                           -1.228866684490136173410e2, -6.485021904942025371773e1)
_Q0, _Q1, _Q2, _Q3, _Q4 = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
                           4.853903996359136964868e2, 1.945506571482613964425e2)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _atan2(y, x):  # pragma: no cover - numba
    """arctan2(y, x) in [-pi, pi], within 1 ulp of pi of the C library's; NaN at (0, 0).

    Branch-free (selects only), so that a loop of it vectorises.
    """
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    r = min(ax, ay) / max(ax, ay)  # in [0, 1]
    big = r > 0.41421356237309503  # tan(pi / 8)
    xr = (r - 1.0) / (r + 1.0) if big else r  # then atan(r) = pi/4 + atan(xr)
    z = xr * xr
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    t = (0.25 * np.pi if big else 0.0) + ((xr * (z * p / q) + xr) + (0.5 * _MOREBITS if big else 0.0))
    t = (0.5 * np.pi - t) if swap else t
    t = (np.pi - t) if x < 0.0 else t
    return -t if y < 0.0 else t


@nb.njit(cache=True, inline="always")
def _tangent_basis(nx, ny, nz):  # pragma: no cover - numba
    """Unit vectors u, v spanning the plane normal to (nx, ny, nz)."""
    if abs(nx) < 0.9:
        ax, ay, az = 1.0, 0.0, 0.0
    else:
        ax, ay, az = 0.0, 1.0, 0.0
    ux = ay * nz - az * ny
    uy = az * nx - ax * nz
    uz = ax * ny - ay * nx
    un = np.sqrt(ux * ux + uy * uy + uz * uz)
    ux /= un
    uy /= un
    uz /= un
    vx = ny * uz - nz * uy
    vy = nz * ux - nx * uz
    vz = nx * uy - ny * ux
    return ux, uy, uz, vx, vy, vz


@nb.njit(cache=True, inline="always")
def _largest_gap(pu, pv, ang, c, lo, hi):  # pragma: no cover - numba
    """Largest gap between the circularly consecutive angles ``ang[:c]`` (2 pi if none; (0, 0) skipped)."""
    two_pi = 2.0 * np.pi
    m = 0
    for a in range(c):
        if not (pu[a] == 0.0 and pv[a] == 0.0):  # the point itself, or a duplicate
            m += 1
    if m == 0:
        return two_pi
    # the largest gap between circularly consecutive angles without
    # sorting: m + 1 equal buckets over [-pi, pi]; a gap inside one is
    # narrower than a bucket, < 2 pi / m <= the largest gap, so the
    # largest runs from a bucket's maximum to the next one's minimum
    # (the same differences of the same angles as in sorted order)
    nbk = m + 1
    scale = nbk / two_pi
    for b in range(nbk):
        lo[b] = np.inf
        hi[b] = -np.inf
    for a in range(c):
        if pu[a] == 0.0 and pv[a] == 0.0:
            continue
        x = ang[a]
        b = min(max(int((x + np.pi) * scale), 0), nbk - 1)
        lo[b] = min(lo[b], x)
        hi[b] = max(hi[b], x)
    first = np.inf
    for b in range(nbk):
        first = min(first, lo[b])
    prev = first  # the smallest angle: its own bucket then adds a gap 0
    g = 0.0
    for b in range(nbk):  # branch-free: empty buckets (lo > hi) change nothing
        full = lo[b] <= hi[b]
        d = lo[b] - prev
        g = max(g, d) if full else g
        prev = hi[b] if full else prev
    wrap = first + two_pi - prev
    return wrap if wrap >= g else g


@nb.njit(cache=True, inline="always", error_model="numpy")
def _project(points, idx, i, c, nx, ny, nz, pu, pv):  # pragma: no cover - numba
    """The first ``c`` neighbours of point i in its tangent plane (into pu, pv).

    Returns the tangent basis u, v and the squared distance of the farthest of them.
    """
    ux, uy, uz, vx, vy, vz = _tangent_basis(nx, ny, nz)
    far = 0.0
    for a in range(c):
        j = idx[i, a]
        dx = points[j, 0] - points[i, 0]
        dy = points[j, 1] - points[i, 1]
        dz = points[j, 2] - points[i, 2]
        pu[a] = dx * ux + dy * uy + dz * uz
        pv[a] = dx * vx + dy * vy + dz * vz
        far = max(far, dx * dx + dy * dy + dz * dz)
    return ux, uy, uz, vx, vy, vz, far


@nb.njit(cache=True, error_model="numpy")
def _gap_at(points, idx, i, c, nx, ny, nz, pu, pv, ang, lo, hi):  # pragma: no cover - numba
    """The largest angular gap of point i's first ``c`` neighbours in its tangent plane (they are left in pu, pv).

    Returns the gap, the tangent basis (ux, uy, uz, vx, vy, vz) and the squared
    distance of the farthest neighbour; ``ang``, ``lo``, ``hi`` are scratch.
    """
    ux, uy, uz, vx, vy, vz, far = _project(points, idx, i, c, nx, ny, nz, pu, pv)
    for a in range(c):  # separate loops: this one vectorises
        ang[a] = _atan2(pv[a], pu[a])
    return _largest_gap(pu, pv, ang, c, lo, hi), (ux, uy, uz, vx, vy, vz), far


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _max_gap(points, normals, idx, counts, n_chunks, gap):  # pragma: no cover - numba
    n, k = idx.shape
    for ch in nb.prange(n_chunks):
        pu = np.empty(k)
        pv = np.empty(k)
        ang = np.empty(k)
        lo = np.empty(k + 1)
        hi = np.empty(k + 1)
        for i in range(ch * n // n_chunks, (ch + 1) * n // n_chunks):
            nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
            gap[i] = np.nan
            if not nx == nx:
                continue
            gap[i], _, _ = _gap_at(points, idx, i, counts[i], nx, ny, nz, pu, pv, ang, lo, hi)


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _evidence(points, normals, idx, counts, n_chunks, gap, shift, inward, flat):  # pragma: no cover - numba
    n, k = idx.shape
    for ch in nb.prange(n_chunks):
        pu = np.empty(k)
        pv = np.empty(k)
        ang = np.empty(k)
        lo = np.empty(k + 1)
        hi = np.empty(k + 1)
        for i in range(ch * n // n_chunks, (ch + 1) * n // n_chunks):
            nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
            gap[i] = np.nan
            shift[i] = np.nan
            inward[i, 0] = 0.0
            inward[i, 1] = 0.0
            inward[i, 2] = 0.0
            flat[i] = False
            if not nx == nx:
                continue
            c = counts[i]
            gap[i], basis, far = _gap_at(points, idx, i, c, nx, ny, nz, pu, pv, ang, lo, hi)
            ux, uy, uz, vx, vy, vz = basis
            su = 0.0
            sv = 0.0
            suu = 0.0
            svv = 0.0
            suv = 0.0
            for a in range(c):
                du = pu[a]
                dv = pv[a]
                su += du
                sv += dv
                suu += du * du
                svv += dv * dv
                suv += du * dv
            # no area spanned (no neighbour, or all on one line through p): no surface to lie inside of
            flat[i] = not (suu * svv - suv * suv > 1e-12 * (suu + svv) * (suu + svv))
            # the centroid (the point itself counted) in the tangent plane, a fraction of the farthest neighbour
            su /= c
            sv /= c
            s = np.sqrt(su * su + sv * sv)
            shift[i] = s / np.sqrt(far) if far > 0.0 else 0.0
            if s > 0.0:
                inward[i, 0] = (su * ux + sv * vx) / s
                inward[i, 1] = (su * uy + sv * vy) / s
                inward[i, 2] = (su * uz + sv * vz) / s


@nb.njit(cache=True, parallel=True)
def _supported(cand, inward, idx, counts, need, cos_agree, out):  # pragma: no cover - numba
    n = idx.shape[0]
    for i in nb.prange(n):
        out[i] = False
        if not cand[i]:
            continue
        m = 0
        for a in range(counts[i]):
            j = idx[i, a]
            if j == i or not cand[j]:
                continue
            d = inward[i, 0] * inward[j, 0] + inward[i, 1] * inward[j, 1] + inward[i, 2] * inward[j, 2]
            m += d > cos_agree
        out[i] = m >= need


def max_angle_gap(points, normals, idx, counts) -> np.ndarray:
    """Largest angular gap theta_max (radians) between projected neighbours.

    Parameters
    ----------
    points, normals : (n, 3) float64 ndarray
    idx : (n, k) int32 ndarray
    counts : (n,) int ndarray

    Returns
    -------
    gap : (n,) float64 ndarray
        2 pi for an isolated point; NaN where the normal is undefined.
    """
    gap = np.empty(idx.shape[0])
    _max_gap(points, normals, idx, counts.astype(np.int64), min(idx.shape[0], 64 * nb.get_num_threads()), gap)
    return gap


def boundary_mask(gap: np.ndarray, angle_deg: float = 90.0) -> np.ndarray:
    """Boundary points: theta_max > ``angle_deg`` (degrees, in (0, 360))."""
    _check_angle(angle_deg)
    with np.errstate(invalid="ignore"):
        return gap > np.deg2rad(angle_deg)


def _check_angle(angle_deg: float) -> None:
    if not 0.0 < angle_deg < 360.0:
        raise InvalidParameterError(f"boundary_angle must be in (0, 360) degrees, got {angle_deg}",
                                    params=("boundary_angle",))


#: The robust test's band: a point within BAND x rho of a straight border (rho: its farthest neighbour).
BAND = 0.5
#: Neighbours that must pass as well, with inward directions within 60 deg of the point's.
SUPPORT = 3


def half_disc_shift(delta: float) -> float:
    """Centroid shift, a fraction of rho, of a uniform disc of radius rho cut by a chord at ``delta`` rho.

    4 / (3 pi) at 0 (a half-disc), 0 at 1 (the whole disc).
    """
    d = float(delta)
    area = np.pi - np.arccos(d) + d * np.sqrt(1.0 - d * d)
    return float((2.0 / 3.0) * (1.0 - d * d) ** 1.5 / area)


def boundary_evidence(points, normals, idx, counts):
    """The angle criterion's gap and the half-disc criterion's centroid shift of every point.

    Parameters
    ----------
    points, normals : (n, 3) float64 ndarray
    idx : (n, k) int32 ndarray
    counts : (n,) int ndarray

    Returns
    -------
    gap : (n,) float64 ndarray
        theta_max in radians (as :func:`max_angle_gap`); NaN where the normal is undefined.
    shift : (n,) float64 ndarray
        Distance from p of the tangent-plane centroid of p and its neighbours,
        as a fraction of the distance to the farthest of them (0 alone); NaN
        where the normal is undefined.
    inward : (n, 3) float64 ndarray
        Unit vector from p toward that centroid (zero where it is p).
    flat : (n,) bool ndarray
        The projected neighbours span no area (none, or all on one line through p).
    """
    n = idx.shape[0]
    gap, shift = np.empty(n), np.empty(n)
    inward = np.empty((n, 3))
    flat = np.empty(n, dtype=np.bool_)
    _evidence(points, normals, idx, counts.astype(np.int64), min(n, 64 * nb.get_num_threads()), gap, shift,
              inward, flat)
    return gap, shift, inward, flat


@nb.njit(cache=True, parallel=True)
def _near_strong(weak, strong, idx, counts, need, out):  # pragma: no cover - numba
    for i in nb.prange(idx.shape[0]):
        out[i] = strong[i]
        if out[i] or not weak[i]:
            continue
        m = 0
        for a in range(counts[i]):
            j = idx[i, a]
            if j >= 0 and j != i and strong[j]:
                m += 1
        out[i] = m >= need


def robust_boundary(points, normals, idx, counts, angle_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray]:
    """The robust test's boundary points, and the band the boundary lines grow from.

    The band adds, to the robust points, the points the angle criterion
    alone flags (gap > epsilon) with at least SUPPORT - 1 robust points
    among their neighbours: the robust test finds ~85 % of a randomly
    sampled border, and its gaps would break the outline, while the angle
    criterion's scattered interior points (and the robust test's rare false
    ones, alone) have none or one.
    """
    _check_angle(angle_deg)
    gap, shift, inward, flat = boundary_evidence(points, normals, idx, counts)
    mask = _robust_mask(gap, shift, inward, flat, idx, counts, angle_deg)
    band = np.empty(len(mask), dtype=np.bool_)
    with np.errstate(invalid="ignore"):
        weak = gap > np.deg2rad(angle_deg)
    _near_strong(weak, mask, idx, counts.astype(np.int64), SUPPORT - 1, band)
    return mask, band


def _robust_mask(gap, shift, inward, flat, idx, counts, angle_deg):
    min_gap = max(np.deg2rad(angle_deg), 2.0 * np.arccos(BAND))
    with np.errstate(invalid="ignore"):
        cand = (gap > min_gap) & (shift > half_disc_shift(BAND))
        out = np.empty(len(cand), dtype=np.bool_)
        _supported(cand, inward, idx, counts.astype(np.int64), SUPPORT, 0.5, out)  # cos 60 deg
        out |= flat & (gap > np.deg2rad(angle_deg))
    return out


def robust_boundary_mask(points, normals, idx, counts, angle_deg: float = 90.0) -> np.ndarray:
    """Boundary points by the robust test (module docstring): gap, centroid shift and support.

    Parameters
    ----------
    points, normals : (n, 3) float64 ndarray
    idx : (n, k) int32 ndarray
    counts : (n,) int ndarray
        Neighbours used per row (those within 1.5 r in the method).
    angle_deg : float, default=90.0
        epsilon of the angle criterion; the test uses max(epsilon, 2 acos(BAND)).

    Returns
    -------
    mask : (n,) bool ndarray
        False where the normal is undefined.
    """
    _check_angle(angle_deg)
    gap, shift, inward, flat = boundary_evidence(points, normals, idx, counts)
    return _robust_mask(gap, shift, inward, flat, idx, counts, angle_deg)


#: A neighbour whose oriented normal turns more than 120 deg from the point's lies on another sheet.
SHEET_COS = -0.5
#: A border point with at least this many neighbours on another sheet is the rim of a thin part.
RIM_SUPPORT = 3


@nb.njit(cache=True, parallel=True)
def _other_sheet(normals, idx, counts, cos, out):  # pragma: no cover - numba
    for i in nb.prange(idx.shape[0]):
        m = 0
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        for a in range(counts[i]):
            j = idx[i, a]
            if j < 0 or j == i:
                continue
            if nx * normals[j, 0] + ny * normals[j, 1] + nz * normals[j, 2] < cos:
                m += 1
        out[i] = m


def other_sheet(normals, idx, counts) -> np.ndarray:
    """Per point: how many of its neighbours face the other way (oriented normals more than 120 deg apart).

    On a part thinner than the neighbourhood (a plate, a rib, a wall), the
    neighbourhood holds the far face, whose outward normals face away: its
    border points are not a border of the surface but the rim where the
    two faces meet, a crease.  NaN normals count as none.
    """
    out = np.zeros(len(normals), np.int32)
    _other_sheet(np.ascontiguousarray(normals, np.float64), idx, counts.astype(np.int64), SHEET_COS, out)
    return out
