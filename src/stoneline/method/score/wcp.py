"""Weighted centroid projection: the paper's feature-point score (the labels above a threshold: method.threshold).

docs/method.md steps 3-6, Eqs. (3)-(12), (15)-(16).  With outward normals n_i and a
(weighted) neighbourhood centroid c_i, the score is s_i = (c_i - p_i) . n_i:
s_i < 0 on convex creases (ridges), s_i > 0 on concave ones (valleys).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError


def roughness(points: np.ndarray, normals: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """Distance R_i of p_i to its neighbourhood's fitted plane (Eqs. 4-5).

    Parameters
    ----------
    points, normals, centroids : (n, 3) float ndarray
        Normals are unit; the plane passes through the neighbourhood centroid.

    Returns
    -------
    R : (n,) float64 ndarray
    """
    return np.abs(np.einsum("ij,ij->i", points - centroids, normals))


@nb.njit(cache=True, parallel=True)
def _neighborhood_stats(points, normals, R, idx, counts):  # pragma: no cover - numba
    n = idx.shape[0]
    r_mean = np.full(n, np.nan)
    theta = np.full(n, np.nan)
    for i in nb.prange(n):
        m = counts[i]
        s = 0.0
        cnt = 0
        b_sum = 0.0
        b_sq = 0.0
        b_cnt = 0
        for a in range(m):
            j = idx[i, a]
            if R[j] == R[j]:
                s += R[j]
                cnt += 1
            if j == i:
                continue
            dot = normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1] + normals[i, 2] * normals[j, 2]
            if not dot == dot:
                continue
            dot = min(1.0, max(-1.0, dot))
            dx = points[j, 0] - points[i, 0]
            dy = points[j, 1] - points[i, 1]
            dz = points[j, 2] - points[i, 2]
            dist = np.sqrt(dx * dx + dy * dy + dz * dz)
            if dist == 0.0:
                continue
            beta = np.arccos(dot) / dist  # Eq. (8)
            b_sum += beta
            b_sq += beta * beta
            b_cnt += 1
        if cnt > 0:
            r_mean[i] = s / cnt  # Eq. (7)
        if b_cnt > 0:
            mu = b_sum / b_cnt
            theta[i] = max(0.0, b_sq / b_cnt - mu * mu)  # Eq. (10)
    return r_mean, theta


def neighborhood_stats(points, normals, R, idx, counts):
    """Mean roughness r_i (Eq. 7) and normal-difference variance theta_i (Eq. 10).

    Parameters
    ----------
    points, normals : (n, 3) float64 ndarray
    R : (n,) float64 ndarray
        Roughness of every point (Eq. 5).
    idx : (n, k) int32 ndarray
    counts : (n,) int ndarray

    Returns
    -------
    r : (n,) float64 ndarray
    theta : (n,) float64 ndarray
        Variance of beta_ij = angle(n_i, n_j) / |p_i - p_j| over the neighbours.
    """
    return _neighborhood_stats(points, normals, R, idx, counts.astype(np.int64))


@nb.njit(cache=True, parallel=True)
def _weighted_projection(points, normals, log_w, idx, counts):  # pragma: no cover - numba
    n = idx.shape[0]
    s = np.full(n, np.nan)
    for i in nb.prange(n):
        if not normals[i, 0] == normals[i, 0]:
            continue
        m = counts[i]
        top = -np.inf
        for a in range(m):
            lw = log_w[idx[i, a]]
            if lw > top:
                top = lw
        if not np.isfinite(top):
            continue
        wsum = 0.0
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for a in range(m):
            j = idx[i, a]
            lw = log_w[j]
            if not lw == lw:
                continue
            w = np.exp(lw - top)  # log space: nothing overflows
            wsum += w
            cx += w * (points[j, 0] - points[i, 0])
            cy += w * (points[j, 1] - points[i, 1])
            cz += w * (points[j, 2] - points[i, 2])
        s[i] = (cx * normals[i, 0] + cy * normals[i, 1] + cz * normals[i, 2]) / wsum
    return s


def weighted_projection(points, normals, log_weights, idx, counts) -> np.ndarray:
    """Signed projection s_i = (c_i^w - p_i) . n_i of the weighted centroid (Eq. 12).

    c_i^w = sum_j W_j p_j / sum_j W_j over j in Omega(p_i): the neighbours carry
    the weights (docs/method.md step 5), which keeps s_i independent of the origin.

    Parameters
    ----------
    points, normals : (n, 3) float64 ndarray
    log_weights : (n,) float64 ndarray
        log W_j of every point (any constant offset cancels).
    idx : (n, k) int32 ndarray
    counts : (n,) int ndarray

    Returns
    -------
    s : (n,) float64 ndarray
        NaN where the normal is undefined.
    """
    return _weighted_projection(points, normals, log_weights, idx, counts.astype(np.int64))


def log_weights(r: np.ndarray, theta: np.ndarray, mu_r: float, mu_theta: float) -> np.ndarray:
    """log W_i of Eq. (11) with the weights of Eqs. (6) and (9).

    W_r = exp(-r/mu_r + 1) (Eq. 6 read with the sign its text demands),
    W_n = exp(-theta/mu_theta + 1), W = 1/(W_r W_n), so
    log W = r/mu_r + theta/mu_theta - 2: W grows with roughness and normal
    variation.
    """
    if not mu_r > 0:
        raise InvalidParameterError(f"mu_r must be > 0, got {mu_r}", params=("mu_r",))
    if not mu_theta > 0:
        raise InvalidParameterError(f"mu_theta must be > 0, got {mu_theta}", params=("mu_theta",))
    return r / mu_r + theta / mu_theta - 2.0
