"""Refinement of feature points onto their feature line (Eqs. 13–14).

docs/method.md step 8.  Detected feature points form a band a few spacings wide
along each crease.  Each point is projected onto the line through the
centroid of its same-class feature neighbourhood Ω'(p) (Eq. 13) along the
neighbourhood's principal direction (largest eigenvector of Eq. 14).  The
radius halves each iteration, r'_i = r'_1 / 2^(i-1).  All points of an
iteration are updated from the previous iteration's positions (Jacobi), so
the result does not depend on the order of the points.  Ridges and valleys
are refined separately (Eqs. 15–16) so a ridge is never pulled toward a
neighbouring valley.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError
from stoneline.labels import RIDGE, VALLEY
from stoneline.method.neighbors import radius_neighbors
from stoneline.method.normals import centroid_cov

__all__ = ["refine_points", "refine_labels"]


@nb.njit(cache=True, parallel=True)
def _project_kernel(points, idx, counts):  # pragma: no cover - numba
    n = points.shape[0]
    out = points.copy()
    for i in nb.prange(n):
        m = counts[i]
        if m < 3:
            continue  # too few same-class neighbours: the point stays
        c, cov = centroid_cov(points, idx[i], m)  # Eq. (14)
        w, v = np.linalg.eigh(cov)
        if not w[2] > 0.0:
            continue
        x0 = v[:, 2]  # principal direction (largest eigenvalue)
        t = 0.0
        for d in range(3):
            t += (points[i, d] - c[d]) * x0[d]
        for d in range(3):
            out[i, d] = c[d] + t * x0[d]
    return out


#: Largest η accepted: r' halves each iteration, so 30 is far below any spacing.
MAX_ITERATIONS = 30


def refine_points(points: np.ndarray, radius: float, iterations: int = 4, *, max_neighbors: int = 64,
                  stats: dict | None = None) -> np.ndarray:
    """Project points of one class onto their local principal line, η times.

    Parameters
    ----------
    points : (m, 3) float ndarray
        Feature points of one class (all ridges, or all valleys).
    radius : float
        r'_1, the first iteration's neighbourhood radius; iteration i uses
        ``radius / 2**(i - 1)``.
    iterations : int, default=4
        η, the number of iterations (the paper: 3 to 5).
    max_neighbors : int, default=64
        Cap on the neighbourhood size (the nearest are kept; ties at the cap
        are broken by index, the only way the point order can matter).
    stats : dict, optional
        If given, ``stats["truncated"]`` is increased by the number of
        neighbourhoods that hit the cap (summed over iterations).

    Returns
    -------
    refined : (m, 3) float64 ndarray
        The refined positions, row i for input row i.  Points with fewer
        than 3 same-class neighbours within the radius do not move.
    """
    if not (isinstance(iterations, (int, np.integer)) and not isinstance(iterations, bool)
            and 1 <= iterations <= MAX_ITERATIONS):
        raise InvalidParameterError(
            f"refine_iterations must be an integer in [1, {MAX_ITERATIONS}], got {iterations!r}",
            params=("refine_iterations",))
    if not (np.isfinite(radius) and radius > 0):
        raise InvalidParameterError(f"refine_radius must be > 0, got {radius!r}", params=("refine_radius",))
    cur = np.ascontiguousarray(points, dtype=np.float64)
    if len(cur) < 3:
        return cur.copy()
    for it in range(int(iterations)):
        r = radius / 2.0 ** it  # r'_i = r'_1 / 2^(i-1)
        nbh = radius_neighbors(cur, r, max_neighbors)  # Eq. (13), on the previous positions
        if stats is not None:
            stats["truncated"] = stats.get("truncated", 0) + nbh.truncated
        cur = _project_kernel(cur, nbh.idx, nbh.counts.astype(np.int64))
    return cur


def refine_labels(points: np.ndarray, labels: np.ndarray, radius: float, iterations: int = 4, *,
                  kinds=(RIDGE, VALLEY), max_neighbors: int = 64, stats: dict | None = None) -> np.ndarray:
    """Refine the points of each class in ``kinds`` (ridges, valleys), each class alone.

    Parameters
    ----------
    points : (n, 3) float ndarray
    labels : (n,) uint8 ndarray
        Labels from :func:`stoneline.method.run.detect_points`.
    radius, iterations, max_neighbors, stats
        As in :func:`refine_points`.
    kinds : tuple of int, default=(RIDGE, VALLEY)
        The classes to refine (Eqs. 15-16: ridges and valleys).

    Returns
    -------
    refined : (n, 3) float64 ndarray
        A copy of ``points`` in which the rows of ``kinds`` are refined;
        every other row is unchanged.
    """
    out = np.array(points, dtype=np.float64, copy=True)
    for kind in kinds:  # Eqs. (15)-(16): F_1 and F_2 separately
        sel = np.flatnonzero(labels == kind)
        if len(sel):
            out[sel] = refine_points(out[sel], radius, iterations, max_neighbors=max_neighbors, stats=stats)
    return out
