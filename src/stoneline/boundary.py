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

from .errors import InvalidParameterError


@nb.njit(cache=True, parallel=True)
def _max_gap(points, normals, idx, counts):  # pragma: no cover - numba
    n, k = idx.shape
    gap = np.full(n, np.nan)
    for i in nb.prange(n):
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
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
        ang = np.empty(k)
        m = 0
        for a in range(counts[i]):
            j = idx[i, a]
            dx = points[j, 0] - points[i, 0]
            dy = points[j, 1] - points[i, 1]
            dz = points[j, 2] - points[i, 2]
            pu = dx * ux + dy * uy + dz * uz
            pv = dx * vx + dy * vy + dz * vz
            if pu == 0.0 and pv == 0.0:
                continue  # the point itself, or a duplicate
            ang[m] = np.arctan2(pv, pu)
            m += 1
        if m == 0:
            gap[i] = 2.0 * np.pi
            continue
        # insertion sort: m <= k is small, and no temporary arrays
        for t in range(1, m):
            x = ang[t]
            u = t - 1
            while u >= 0 and ang[u] > x:
                ang[u + 1] = ang[u]
                u -= 1
            ang[u + 1] = x
        g = ang[0] + 2.0 * np.pi - ang[m - 1]
        for t in range(1, m):
            d = ang[t] - ang[t - 1]
            if d > g:
                g = d
        gap[i] = g
    return gap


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
    return _max_gap(points, normals, idx, counts.astype(np.int64))


def boundary_mask(gap: np.ndarray, angle_deg: float = 90.0) -> np.ndarray:
    """Boundary points: theta_max > ``angle_deg`` (degrees, in (0, 360))."""
    if not 0.0 < angle_deg < 360.0:
        raise InvalidParameterError(f"--boundary-angle must be in (0, 360) degrees, got {angle_deg}")
    with np.errstate(invalid="ignore"):
        return gap > np.deg2rad(angle_deg)
