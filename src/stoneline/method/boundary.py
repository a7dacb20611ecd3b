"""Boundary points by the angle criterion (Bendels et al. 2006), DESIGN §2.7.

The neighbours of p are projected onto its tangent plane; the angles of the
projections around p are sorted and the largest gap between consecutive
angles (the wrap-around included) is theta_max.  p is a boundary point when
theta_max > epsilon.  The paper's epsilon = 20 deg cannot work with this
criterion (16 evenly spread neighbours already leave 22.5 deg gaps); the
default is 90 deg, as in PCL.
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


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _max_gap(points, normals, idx, counts, n_chunks, gap):  # pragma: no cover - numba
    n, k = idx.shape
    two_pi = 2.0 * np.pi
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
            # tangent basis (u, v)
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
            c = counts[i]
            for a in range(c):
                j = idx[i, a]
                dx = points[j, 0] - points[i, 0]
                dy = points[j, 1] - points[i, 1]
                dz = points[j, 2] - points[i, 2]
                pu[a] = dx * ux + dy * uy + dz * uz
                pv[a] = dx * vx + dy * vy + dz * vz
            for a in range(c):  # separate loops: this one vectorises
                ang[a] = _atan2(pv[a], pu[a])
            m = 0
            for a in range(c):
                if not (pu[a] == 0.0 and pv[a] == 0.0):  # the point itself, or a duplicate
                    m += 1
            if m == 0:
                gap[i] = two_pi
                continue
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
            gap[i] = wrap if wrap >= g else g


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
    if not 0.0 < angle_deg < 360.0:
        raise InvalidParameterError(f"--boundary-angle must be in (0, 360) degrees, got {angle_deg}")
    with np.errstate(invalid="ignore"):
        return gap > np.deg2rad(angle_deg)
