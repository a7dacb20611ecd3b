"""SSI baseline: the Smooth Shrink Index of Nie (2016).

Re-implemented from the published description of J. Nie, "Extracting feature
lines from point clouds based on smooth shrink and iterative thinning",
*Graphical Models* 84 (2016) — the paper's Table 1 method "SSI" (its ref. 57).
No code of the publication was available; this module follows what is known
of it (docs/method.md, The comparison methods) and fills in the rest as stated below (*Filled in*).

The idea: Laplacian smoothing shrinks a point cloud most where the surface
bends sharply.  A point on a flat or gently curved patch hardly moves along its
normal; a point on a crease is pulled toward the inside of the fold.  The
index is that shrink, measured along the normal and made unit-free by the
local point spacing.

Filled in
---------
The publication's description as available here (docs/method.md, The comparison methods) names
Laplacian smoothing, a shrink normalised by the local spacing, and a
thinning step; the following was left open and is chosen here:

* **Smoothing operator.** Uniform (umbrella) Laplacian over the given
  neighbourhood Omega(p_i) within r (``idx[i, :counts[i]]``, p_i included,
  the same sets as the main method; the 1.5 r reach is not used).  The
  neighbour sets stay fixed while the points move (no re-search), and all
  points are updated from the previous iteration's positions (Jacobi), so
  the result does not depend on point order.
* **Iterations and step.** T = 6 iterations (``ITERATIONS``) of step
  lambda = 0.5 (``STEP``).  lambda = 0.5 makes each step I - lambda L
  (L the random-walk Laplacian, spectrum in [0, 2]) a monotone low-pass
  filter with no oscillating mode.  T was chosen by measurement on the
  test cube (16 neighbours, edges vs faces): more smoothing makes the
  index more robust to noise (Gaussian noise of 0.075 r: share of the
  points within 0.5 r of an edge among the top 10 % of |SSI| 0.64 for one
  full centroid step, 0.85 for T = 4, 0.92 for T = 6, 0.97 for T = 12)
  but widens the band around a crease (|SSI| at 1.5-2 r from a noise-free
  edge, relative to the edge: 0.2 % for T = 4, 0.9 % for T = 6, 4 % for
  T = 12).  T = 6 is the compromise; it matches how the comparison
  paper describes SSI's results (noise points told apart, some features
  lost: its Results, Figs. 9-11).  T = 1,
  lambda = 1 would reduce the index to the unweighted centroid projection
  divided by the spacing.
* **Which displacement.** The total displacement q_i^T - p_i after T
  iterations, projected on the (unsmoothed, oriented) input normal n_i.
  The projection drops the tangential drift, so open borders (which
  shrink sideways) and uneven sampling do not score.
* **Normalisation.** "Local spacing" l_i is the mean distance from p_i to
  its other neighbours in Omega(p_i).  For one full step the index is then
  bounded by 1 in magnitude (|c_i - p_i| <= l_i), so it is a unit-free
  ratio (``LENGTH_UNITS = False``) that does not change with the cloud's
  units.  (A nearest-neighbour spacing would make the index depend on the
  sampling density at fixed r and add per-point noise.)
* **Sign.** Kept (``SIGNED = True``).  Whether the publication signs its
  index is not known here; the sign along the oriented normal gives the
  ridge/valley class the comparison needs, and |SSI| is the magnitude.
* **Thinning left out.** SSI's "iterative thinning" reduces the
  candidate feature points to a thin set along the feature line; it is a
  line-extraction step, not part of the per-point score, so it is not
  implemented; the pipeline's own refinement
  and curve growing play that role for every method alike.  Threshold:
  the pipeline's shared rule (percentile of |score|), not SSI's own.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError

#: The sign says convex (< 0, ridge) or concave (> 0, valley), like s_i.
SIGNED = True
#: A ratio to the local spacing, not a length: no angle floor (``min_angle``).
LENGTH_UNITS = False

#: Default number of Laplacian smoothing iterations T.
ITERATIONS = 6
#: Default step size lambda of each iteration (0 < lambda <= 1).
STEP = 0.5


@nb.njit(cache=True, parallel=True)
def _smooth_step(q, idx, counts, step, out):  # pragma: no cover - numba
    """One Jacobi step q_i <- q_i + step (mean_{j in Omega_i} q_j - q_i)."""
    n = idx.shape[0]
    for i in nb.prange(n):
        m = counts[i]
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for a in range(m):
            j = idx[i, a]
            cx += q[j, 0]
            cy += q[j, 1]
            cz += q[j, 2]
        if m > 0:
            out[i, 0] = q[i, 0] + step * (cx / m - q[i, 0])
            out[i, 1] = q[i, 1] + step * (cy / m - q[i, 1])
            out[i, 2] = q[i, 2] + step * (cz / m - q[i, 2])
        else:
            out[i, 0] = q[i, 0]
            out[i, 1] = q[i, 1]
            out[i, 2] = q[i, 2]


@nb.njit(cache=True, parallel=True)
def _shrink_index(points, smoothed, normals, idx, counts):  # pragma: no cover - numba
    """(q_i^T - p_i) . n_i / l_i, l_i = mean |p_j - p_i| over Omega(p_i)."""
    n = idx.shape[0]
    s = np.full(n, np.nan)
    for i in nb.prange(n):
        m = counts[i]
        if m < 3:
            continue
        nx = normals[i, 0]
        ny = normals[i, 1]
        nz = normals[i, 2]
        if not (np.isfinite(nx) and np.isfinite(ny) and np.isfinite(nz)):
            continue
        spacing = 0.0
        for a in range(m):
            j = idx[i, a]
            if j == i:
                continue
            dx = points[j, 0] - points[i, 0]
            dy = points[j, 1] - points[i, 1]
            dz = points[j, 2] - points[i, 2]
            spacing += np.sqrt(dx * dx + dy * dy + dz * dz)
        spacing /= m - 1
        if not spacing > 0.0:
            continue  # all neighbours coincide with p_i: no scale
        shrink = ((smoothed[i, 0] - points[i, 0]) * nx + (smoothed[i, 1] - points[i, 1]) * ny
                  + (smoothed[i, 2] - points[i, 2]) * nz)
        s[i] = shrink / spacing
    return s


def laplacian_smooth(points: np.ndarray, idx: np.ndarray, counts: np.ndarray, *,
                     iterations: int = ITERATIONS, step: float = STEP) -> np.ndarray:
    """Positions after ``iterations`` Jacobi steps of Laplacian (umbrella) smoothing.

    q^0 = p; q_i^{t+1} = q_i^t + step * (mean_{j in Omega(p_i)} q_j^t - q_i^t),
    every point updated from the previous iteration's positions, over the fixed
    neighbour sets ``idx[i, :counts[i]]`` (p_i itself included, as in the main
    method's centroid).

    Parameters
    ----------
    points : (n, 3) float ndarray
    idx : (n, k) int ndarray
        Neighbour indices, padded with -1 past ``counts``.
    counts : (n,) int ndarray
    iterations : int, default=ITERATIONS
    step : float, default=STEP

    Returns
    -------
    smoothed : (n, 3) float64 ndarray
    """
    q = np.ascontiguousarray(points, dtype=np.float64).copy()
    out = np.empty_like(q)
    counts = np.asarray(counts, dtype=np.int64)
    for _ in range(iterations):  # T iterations, each a parallel kernel over all points
        _smooth_step(q, idx, counts, step, out)
        q, out = out, q
    return q


def score(points: np.ndarray, normals: np.ndarray, idx: np.ndarray, counts: np.ndarray, radius: float,
          *, iterations: int = ITERATIONS, step: float = STEP) -> np.ndarray:
    """Smooth Shrink Index per point (Nie 2016), signed like the main method's s_i.

    Re-implemented from the published description (Nie, *Graphical Models* 84,
    2016; the paper's Table 1 baseline "SSI").  The cloud is Laplacian-smoothed
    for T iterations; the index of p_i is its displacement along its normal,
    divided by its local spacing:

        SSI_i = (q_i^T - p_i) . n_i / l_i,   l_i = mean_{j in Omega(p_i), j != i} |p_j - p_i|

    With outward normals a convex crease shrinks inward (SSI < 0, ridge) and a
    concave one outward (SSI > 0, valley), the convention of
    s_i = (c_i - p_i) . n_i (docs/method.md step 6).

    See the module docstring (*Filled in*) for what the publication leaves
    open and what is chosen here.

    Parameters
    ----------
    points : (n, 3) float64 ndarray
        Local coordinates, finite.
    normals : (n, 3) float64 ndarray
        Oriented unit normals (NaN where undefined).
    idx : (n, k) int32 ndarray
        Neighbour indices sorted by distance, column 0 the point, -1 padding.
    counts : (n,) int32 ndarray
        Entries of each row within ``radius`` (a prefix of the row).
    radius : float
        The shared neighbourhood radius r (the index is scale-free; r only
        enters through ``idx``/``counts``).
    iterations : int, default=6
        Smoothing iterations T (>= 1).
    step : float, default=0.5
        Step size lambda, in (0, 1].

    Returns
    -------
    ssi : (n,) float64 ndarray
        NaN where Omega(p_i) has fewer than 3 points, the normal is undefined,
        or all neighbours coincide with p_i.
    """
    if int(iterations) != iterations or iterations < 1:
        raise InvalidParameterError(f"SSI iterations must be an integer >= 1, got {iterations!r}")
    if not 0.0 < step <= 1.0:
        raise InvalidParameterError(f"SSI step must be in (0, 1], got {step!r}")
    points = np.ascontiguousarray(points, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    idx = np.ascontiguousarray(idx)
    counts = np.asarray(counts, dtype=np.int64)
    if len(points) == 0:
        return np.zeros(0)
    q = laplacian_smooth(points, idx, counts, iterations=int(iterations), step=float(step))
    return _shrink_index(points, q, normals, idx, counts)
