"""PFR-LSV baseline: plane-fitting residual x local surface variation.

Re-implemented from the published description of Chen, Huang, Xie, Liu,
Zhang, Wei and Wang, "Multiscale feature line extraction from raw point
clouds based on local surface variation and anisotropic contraction",
IEEE Trans. Automation Science and Engineering 19(2):1003-1016, 2022
(doi:10.1109/TASE.2021.3053006), the paper's ref. 70 and the "PFR-LSV"
column of its Table 1.  No code of the authors was available.

What the publication describes (its Sec. IV-A, "feature point candidates
localization"):

* **LSV**, the local surface variation of p_i, is the largest distance of a
  neighbour p_j in the ball of radius r about p_i to the tangent plane
  through p_i with the PCA normal n_i: D_i = max_j |(p_j - p_i) . n_i|.
* **PFR**, the plane-fitting residual, comes from a robust plane fitted over
  a larger ball of radius r_2 (the paper: r_2 = 5 r):
  theta_i = argmax_theta E_i(theta), E_i(theta) = 1/|P_i^{r_2}|
  sum_j exp(-d(p_j, theta)^2 / sigma_f^2), with sigma_f a "residual
  bandwidth".  E_i is near 1 where the wide neighbourhood is one plane
  (also a noisy one) and small near structures.
* The joint PFR-LSV metric L_i combines the two with an "augmentation"
  parameter eta so that PFR restrains L_i on (noisy) planes and leaves it
  large near structures; a smaller eta makes PFR count less (the authors
  lower it on curved, non-planar models such as cylinders, whose smooth
  parts otherwise pass).  Points with L_i >= l_th are feature candidates.
* The later steps (an anisotropic L1-median normal filter on the candidates,
  the anisotropic contraction of the candidates onto the feature lines, and
  a minimum-spanning-tree connection) form lines from the candidates; they
  do not change which points are candidates.  **They are left out here**:
  this module is the point score only, and the pipeline's threshold and
  line stage replace l_th and the line forming, as for every method.

"Multiscale" in the title means features of several sizes (the LSV is meant
to respond to shallow surface bumps as well as deep creases), not a score
accumulated over several radii; this module computes the LSV at the one
radius r the main method uses.  The citing paper's criticism is expected of
it: D_i is a maximum over the ball, so every point within about r of a deep
crease scores high too ("non-feature points near deep features being
incorrectly identified").

Filled in (left open by the description available, or changed to fit the
shared neighbourhood arrays):

* The exact formula of L_i (an image in the publication, not recovered).
  Chosen: L_i = D_i / E_i^eta (E_i in (0, 1]), so that eta = 0 gives the
  plain LSV, PFR only ever augments (never sign-flips) the LSV, a perfect or
  noisy plane (E_i ~ 1) keeps L_i ~ D_i, and a poor plane fit near a
  structure multiplies it by up to (1/E_i)^eta.  eta = 1 by default.
* The PFR ball: the 1.5 r reach the neighbour arrays hold (every valid
  entry of the row, so at most the arrays' width k nearest; the paper's
  r_2 = 5 r is not available to a method sharing the main method's
  neighbourhood).
* sigma_f: 0.1 r (the paper sets it per model; a fixed fraction of r keeps
  the score invariant to the cloud's scale).
* The maximisation over planes theta: the best of the tangent planes
  (p_j, n_j) of the points within r (the plane of a neighbour on the
  dominant face is near the optimum), refined by iteratively reweighted PCA
  (weights exp(-d^2 / sigma_f^2), the half-quadratic fixed point of E,
  which never lowers E), 2 rounds.
* Undefined (NaN): fewer than 4 points within r (the PCA plane of 3 points
  passes through all of them, so D_i would be 0 whatever the shape), an
  undefined normal, or a degenerate ball (all points coincident or
  collinear, lambda_1 <= 1e-9 lambda_2).

The score is a length (D_i scaled by a unit-free factor), so
``LENGTH_UNITS = True`` and the main method's threshold floor applies; it is
a magnitude (``SIGNED = False``).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError
from stoneline.method.normals import centroid_cov

SIGNED = False
LENGTH_UNITS = True

#: Default residual bandwidth sigma_f as a fraction of r (filled in).
SIGMA_F = 0.1
#: Default augmentation exponent eta of L_i = D_i / E_i^eta (filled in).
ETA = 1.0
#: Iteratively reweighted PCA rounds refining the PFR plane (filled in).
REFINE = 2
#: Fewest points within r for a defined score.
MIN_POINTS = 4


@nb.njit(cache=True)
def _plane_fit_score(points, row, mr, cx, cy, cz, nx, ny, nz, inv_s2):  # pragma: no cover - numba
    """sum_j exp(-d_j^2 / sigma_f^2) over ``row[:mr]`` for the plane (c, n)."""
    e = 0.0
    for b in range(mr):
        q = row[b]
        d = (points[q, 0] - cx) * nx + (points[q, 1] - cy) * ny + (points[q, 2] - cz) * nz
        e += np.exp(-d * d * inv_s2)
    return e


@nb.njit(cache=True, parallel=True)
def _pfr_lsv_kernel(points, normals, idx, counts, inv_s2, eta, refine, min_points):  # pragma: no cover - numba
    n, k = idx.shape
    score = np.full(n, np.nan)
    lsv = np.full(n, np.nan)
    pfr = np.full(n, np.nan)
    for i in nb.prange(n):
        m = counts[i]
        if m < min_points or not normals[i, 0] == normals[i, 0]:
            continue
        row = idx[i]
        _, cov = centroid_cov(points, row, m)
        lam = np.linalg.eigvalsh(cov)  # ascending
        if not (lam[2] > 0.0 and lam[1] > 1e-9 * lam[2]):
            continue  # coincident or collinear points: no surface
        # LSV: largest distance to the tangent plane of p_i within r
        d_max = 0.0
        for a in range(m):
            j = row[a]
            d = abs((points[j, 0] - points[i, 0]) * normals[i, 0]
                    + (points[j, 1] - points[i, 1]) * normals[i, 1]
                    + (points[j, 2] - points[i, 2]) * normals[i, 2])
            if d > d_max:
                d_max = d
        # PFR ball: every valid entry of the row (out to the 1.5 r reach)
        mr = m
        while mr < k and row[mr] >= 0:
            mr += 1
        # argmax_theta E_i(theta): best neighbour tangent plane ...
        best = -1.0
        cx = cy = cz = nx = ny = nz = 0.0
        for a in range(m):
            j = row[a]
            if not normals[j, 0] == normals[j, 0]:
                continue
            e = _plane_fit_score(points, row, mr, points[j, 0], points[j, 1], points[j, 2],
                                 normals[j, 0], normals[j, 1], normals[j, 2], inv_s2)
            if e > best:
                best = e
                cx, cy, cz = points[j, 0], points[j, 1], points[j, 2]
                nx, ny, nz = normals[j, 0], normals[j, 1], normals[j, 2]
        # ... refined by iteratively reweighted PCA
        w = np.empty(mr)
        wc = np.empty(3)
        for _ in range(refine):
            wsum = 0.0
            wc[:] = 0.0
            for b in range(mr):
                q = row[b]
                d = (points[q, 0] - cx) * nx + (points[q, 1] - cy) * ny + (points[q, 2] - cz) * nz
                w[b] = np.exp(-d * d * inv_s2)
                wsum += w[b]
                for t in range(3):
                    wc[t] += w[b] * points[q, t]
            wc /= wsum
            wcov = np.zeros((3, 3))
            for b in range(mr):
                q = row[b]
                for s in range(3):
                    ds = points[q, s] - wc[s]
                    for t in range(s, 3):
                        wcov[s, t] += w[b] * ds * (points[q, t] - wc[t])
            for s in range(3):
                for t in range(s):
                    wcov[s, t] = wcov[t, s]
            _, vec = np.linalg.eigh(wcov)
            e = _plane_fit_score(points, row, mr, wc[0], wc[1], wc[2], vec[0, 0], vec[1, 0], vec[2, 0], inv_s2)
            if not e > best:
                break
            best = e
            cx, cy, cz = wc[0], wc[1], wc[2]
            nx, ny, nz = vec[0, 0], vec[1, 0], vec[2, 0]
        if best <= 0.0:
            continue  # no defined normal in the ball
        E = best / mr  # in (0, 1]
        lsv[i] = d_max
        pfr[i] = E
        score[i] = d_max * E ** (-eta)  # L_i = D_i / E_i^eta (filled in)
    return score, lsv, pfr


def terms(points, normals, idx, counts, radius, *, sigma_f: float = SIGMA_F, eta: float = ETA,
          refine: int = REFINE):
    """PFR-LSV score L_i and its two terms D_i (LSV) and E_i (PFR).

    Parameters
    ----------
    points : (n, 3) float64 ndarray
    normals : (n, 3) float64 ndarray
        Unit normals (NaN where undefined); their sign does not matter.
    idx : (n, k) int32 ndarray
        Neighbours sorted by distance, column 0 the point, -1 padding, out to
        the 1.5 r reach.
    counts : (n,) int ndarray
        Entries within ``radius`` (a prefix of each row).
    radius : float
        The neighbourhood radius r.
    sigma_f : float, default=0.1
        Residual bandwidth as a fraction of r.
    eta : float, default=1.0
        Augmentation exponent of L_i = D_i / E_i^eta.
    refine : int, default=2
        Reweighted-PCA rounds refining the plane of the PFR.

    Returns
    -------
    score : (n,) float64 ndarray
        L_i, a length >= 0; NaN where undefined.
    lsv : (n,) float64 ndarray
        D_i = max_j |(p_j - p_i) . n_i| over the ball of radius r.
    pfr : (n,) float64 ndarray
        E_i, the mean Gaussian plane-fit weight of the best plane over the
        reach, in (0, 1].
    """
    if not radius > 0:
        raise InvalidParameterError(f"radius must be > 0, got {radius}")
    if not sigma_f > 0:
        raise InvalidParameterError(f"sigma_f must be > 0 (a fraction of r), got {sigma_f}")
    if not eta >= 0:
        raise InvalidParameterError(f"eta must be >= 0, got {eta}")
    if refine < 0:
        raise InvalidParameterError(f"refine must be >= 0, got {refine}")
    s_f = float(sigma_f) * float(radius)
    return _pfr_lsv_kernel(
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(normals, dtype=np.float64),
        np.ascontiguousarray(idx, dtype=np.int32),
        np.asarray(counts).astype(np.int64),
        1.0 / (s_f * s_f),
        float(eta),
        int(refine),
        MIN_POINTS,
    )


def score(points, normals, idx, counts, radius) -> np.ndarray:
    """PFR-LSV feature score L_i = D_i / E_i^eta (Chen et al. 2022, Sec. IV-A).

    D_i: the largest distance of a point within r to p_i's tangent plane
    (LSV); E_i: the plane-fitting score of the best robust plane over the
    1.5 r reach (PFR).  See the module docstring for what was filled in.

    Parameters
    ----------
    points : (n, 3) float64 ndarray
    normals : (n, 3) float64 ndarray
    idx : (n, k) int32 ndarray
    counts : (n,) int32 ndarray
    radius : float

    Returns
    -------
    (n,) float64 ndarray
        Unsigned score (a length); NaN where undefined.
    """
    return terms(points, normals, idx, counts, radius)[0]
