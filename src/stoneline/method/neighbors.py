"""Neighbourhoods: automatic radius, fixed-radius search, fixed-width neighbour arrays.

docs/method.md step 1 and the paper's "Parameter sensitivity analysis": the radius r of
Eq. (1) is chosen so that the mean neighbour count is close to an expected
value (default 16, the paper's best).  Neighbourhoods are stored as a
fixed-width ``(n, k)`` int32 index array, sorted by distance, padded with -1;
column 0 is the point itself.  The fixed-radius search runs on a uniform
grid of cells one search radius wide (a few times faster than the KD-tree
here, and insensitive to the points' order); the KD-tree serves the clouds
such a grid suits badly, and the radius estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

from stoneline.errors import InvalidInputError, InvalidParameterError


@dataclass(frozen=True)
class Neighborhoods:
    """Radius neighbourhoods of every point.

    Attributes
    ----------
    idx : (n, k) int32 ndarray
        Neighbour indices sorted by distance, column 0 the point itself,
        padded with -1 past ``counts[i]``.
    dist : (n, k) float32 ndarray or None
        Distances matching ``idx`` (``inf`` in the padding); None when the
        search was asked for the row summaries below only (``distances=False``:
        the array is as large as ``idx``).
    counts : (n,) int32 ndarray
        Number of entries within ``radius`` per row (at least 1: the point);
        they are a prefix of the row.
    counts_reach : (n,) int32 ndarray
        Number of valid entries per row, out to ``reach`` x ``radius``.
    radius : float
        The neighbourhood radius r.
    truncated : int
        Number of points whose neighbourhood filled all k slots, so that
        farther points within r may have been dropped (the k nearest are kept).
    nearest : (n,) float32 ndarray
        Distance to the nearest distinct neighbour (the first > 0 of the
        row; NaN if none).
    fourth : (n,) float32 ndarray
        Distance to the neighbour in column min(4, k - 1) (NaN in the padding).
    duplicate : (n,) bool ndarray
        The row's column 1 is at distance 0: the point has an exact copy.
    full : (n,) bool ndarray
        Every slot of the row is within r (k = max_neighbors only: farther
        neighbours within r may be missing); ``truncated`` counts them.
    """

    idx: np.ndarray
    dist: np.ndarray | None
    counts: np.ndarray
    counts_reach: np.ndarray
    radius: float
    truncated: int
    nearest: np.ndarray
    fourth: np.ndarray
    duplicate: np.ndarray
    full: np.ndarray


def build_tree(points: np.ndarray) -> cKDTree:
    """KD-tree over ``points`` ((n, 3) float ndarray)."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def estimate_radius(
    points: np.ndarray,
    expected_neighbors: int = 16,
    *,
    tree: cKDTree | None = None,
    sample_size: int = 4000,
    rel_tol: float = 0.002,
    max_iter: int = 40,
    seed: int = 0,
) -> float:
    """Radius whose mean neighbour count (self included) is ``expected_neighbors``.

    Starts from the bounding box: its surface area stands in for the object's
    area, giving r0 = sqrt(k A / (pi n)).  Neighbours are counted on a sample
    of points and r is rescaled by sqrt(target / mean) (counts grow like r^2
    on a surface), within a bracket, until the mean is within ``rel_tol``;
    that is tight enough (r within ~0.1 %) that the start does not matter,
    so a rotated cloud gets the same radius.  The sample is chosen by a hash
    of each point's position (:func:`position_sample`), not by its row: the
    same points in any order give the same radius.

    Parameters
    ----------
    points : (n, 3) float ndarray
    expected_neighbors : int, default=16
    tree : cKDTree, optional
        A tree over ``points`` (in any order) to reuse.
    sample_size : int, default=4000
        About this many points are counted (all of them in smaller clouds).
    rel_tol : float, default=0.002
    max_iter : int, default=40
    seed : int, default=0
        Chooses another sample.

    Returns
    -------
    r : float
    """
    n = len(points)
    if expected_neighbors < 3:
        raise InvalidParameterError(
            f"neighbors must be >= 3, got {expected_neighbors}", params=("neighbors",)
        )
    if n < expected_neighbors:
        raise InvalidInputError(
            f"cloud has {n} points, fewer than the expected neighbour count {expected_neighbors}"
        )
    lo, hi = bounds(points)
    ext = hi - lo
    ext = np.where(ext > 0, ext, ext.max() * 1e-3)
    area = 2.0 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
    if not np.isfinite(area) or area <= 0:
        raise InvalidInputError("all points are identical: no extent to measure")
    if tree is None:
        tree = build_tree(points)
    sample = points[position_sample(points, sample_size, seed)] if n > sample_size else points
    r = float(np.sqrt(expected_neighbors * area / (np.pi * n)))
    lo, hi = 0.0, np.inf  # bracket, so oscillation on odd clouds still converges
    for _ in range(max_iter):
        mean = float(tree.query_ball_point(sample, r, return_length=True, workers=-1).mean())
        if abs(mean - expected_neighbors) <= rel_tol * expected_neighbors:
            break
        if mean < expected_neighbors:
            lo = r
            new = r * np.sqrt(expected_neighbors / max(mean, 1.0))
        else:
            hi = r
            new = r * np.sqrt(expected_neighbors / mean)
        if not lo < new < hi:
            new = 0.5 * (lo + hi) if np.isfinite(hi) else 2.0 * r
        r = float(new)
    return r


#: The largest radius scale the noise rule gives.  The neighbour arrays grow with its square (8 bytes a
#: slot during the search): detect on 1M points peaks at 610 B/pt at scale 1, 1.3 KB at 1.94.
MAX_NOISE_SCALE = 2.0


#: The median over sampled points of min over their 3 nearest neighbours of |residual difference|, for
#: noise of unit sigma (measured on noisy planes at 16 neighbours: 0.35 at 0.1-0.5 spacing of noise).
NN_DIFF = 0.35


def noise_level(points: np.ndarray, radius: float, *, tree: cKDTree | None = None, sample_size: int = 4000,
                max_neighbors: int = 64, seed: int = 0) -> float:
    """nu of :func:`noise_levels`."""
    return noise_levels(points, radius, tree=tree, sample_size=sample_size, max_neighbors=max_neighbors,
                        seed=seed)[0]


def noise_levels(points: np.ndarray, radius: float, *, tree: cKDTree | None = None, sample_size: int = 4000,
                 max_neighbors: int = 64, seed: int = 0) -> tuple[float, float]:
    """The cloud's noise relative to ``radius``: nu = median |residual| / r of a local quadric fit.

    On the same position sample as :func:`estimate_radius`, each point's
    neighbours within r are put in their PCA frame and fitted by a height
    function h(u, v) of degree 2, which absorbs the surface's curvature;
    the residuals left are the noise (and, on the few points near a crease,
    the crease).  nu is the median over all those residuals, divided by r:
    0 to 0.03 on the clean files of the benchmarks, about 0.5 sigma / r for
    noise of sigma along the normal (0.11 on the noisy ABC files).  A sheet
    thinner than r reads as noise too (both faces in one neighbourhood: a
    plate 2 spacings thick gives 0.12), which matters only when most of the
    cloud is such a sheet.  NaN where no sampled point has 7 neighbours.

    Also returns sigma, the noise as a length: the residual of a sampled
    point and the nearest of its three nearest neighbours' residuals differ
    by noise alone on a smooth surface, so sigma = the median of that
    difference / ``NN_DIFF`` (its median for noise of unit sigma, measured
    on noisy planes).  A sheet thinner than r fakes some (the quadric bends
    between its faces: 0.36 spacings on a plate 2 or 3 spacings thick,
    none at 8).
    """
    n = len(points)
    if tree is None:
        tree = build_tree(points)
    sample = points[position_sample(points, sample_size, seed)] if n > sample_size else points
    k = int(min(max_neighbors, n))
    dist, idx = tree.query(sample, k=k, distance_upper_bound=radius, workers=-1)
    if k == 1:
        dist, idx = dist[:, None], idx[:, None]
    ok = np.isfinite(dist)
    use = ok.sum(axis=1) >= 7  # more points than the 6 coefficients
    if not use.any():
        return float("nan"), float("nan")
    ok, idx = ok[use], idx[use]
    m = ok.sum(axis=1)
    nb_pts = np.where(ok[..., None], points[np.minimum(idx, n - 1)], 0.0)
    centre = nb_pts.sum(axis=1) / m[:, None]
    d = np.where(ok[..., None], nb_pts - centre[:, None, :], 0.0) / radius
    _, frame = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    local = np.einsum("nki,nij->nkj", d, frame)  # columns: height along the normal, then the tangents
    h, u, v = local[..., 0], local[..., 2], local[..., 1]
    basis = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1) * ok[..., None]
    gram = np.einsum("nki,nkj->nij", basis, basis) + 1e-12 * np.eye(6)
    coef = np.linalg.solve(gram, np.einsum("nki,nk->ni", basis, h)[..., None])[..., 0]
    signed = h - np.einsum("nki,ni->nk", basis, coef)
    # the sample point itself is column 0 (distance 0), its nearest neighbours columns 1-3
    pair = ok[:, 0] & ok[:, 3]
    diff = np.abs(signed[pair, :1] - signed[pair, 1:4]).min(axis=1)
    sigma = float(np.median(diff) * radius / NN_DIFF) if pair.any() else float("nan")
    return float(np.median(np.abs(signed)[ok])), sigma


def noise_scale(nu: float, tolerance: float | None) -> float:
    """How much the radius grows for noise nu: sqrt(nu / tolerance), within [1, MAX_NOISE_SCALE].

    The noise in the centroid projection of k neighbours is ~ sigma / sqrt(k),
    against a crease signal that grows like r: with k ~ r^2 their ratio falls
    like nu / scale^2, so this scale brings nu / scale^2 down to ``tolerance``.
    None (or a NaN nu): 1.
    """
    if tolerance is None or not np.isfinite(nu) or nu <= tolerance:
        return 1.0
    return float(min(np.sqrt(nu / tolerance), MAX_NOISE_SCALE))


#: Cells per axis of the grid :func:`position_sample` hashes.
_SAMPLE_GRID = 2**20


def position_sample(points: np.ndarray, size: int, seed: int = 0) -> np.ndarray:
    """Rows of about ``size`` points chosen by a hash of their position, not of their row.

    Each point's cell on a grid of 2^20 cells per axis over the bounding box
    is hashed (splitmix64); the points whose hash falls below ``size / n``
    are the sample.  The same points in any order give the same sample (in
    row order), and a translation almost always does too.

    Returns
    -------
    rows : (m,) int64 ndarray, increasing; m ~ ``size`` (binomial).
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    lo, hi = bounds(p)
    span = float((hi - lo).max())
    scale = (_SAMPLE_GRID - 1) / span if span > 0 else 0.0
    limit = min(1.0, size / max(len(p), 1)) * 2.0**53
    return np.flatnonzero(_hash_below(p, lo, scale, np.uint64(seed), limit))


@nb.njit(cache=True, inline="always")
def mix_hash(h, v):  # pragma: no cover - numba
    """One splitmix64 step of a position hash: ``h`` (uint64) with one quantised coordinate ``v`` (uint64)."""
    h ^= v + np.uint64(0x632BE59BD9B4E019)
    h = (h ^ (h >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    h = (h ^ (h >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return h ^ (h >> np.uint64(31))


@nb.njit(cache=True, parallel=True)
def _hash_below(p, lo, scale, seed, limit):  # pragma: no cover - numba
    out = np.empty(len(p), dtype=np.bool_)
    for i in nb.prange(len(p)):
        h = seed * np.uint64(0x9E3779B97F4A7C15)
        for a in range(3):
            h = mix_hash(h, np.uint64(min(max((p[i, a] - lo[a]) * scale, 0.0), 1048575.0)))
        out[i] = float(h >> np.uint64(11)) < limit
    return out


def radius_neighbors(
    points: np.ndarray,
    radius: float,
    max_neighbors: int,
    *,
    tree: cKDTree | None = None,
    reach: float = 1.0,
    method: str = "auto",
    distances: bool = True,
) -> Neighborhoods:
    """All neighbours within ``radius`` (at most ``max_neighbors``, nearest first).

    With ``reach`` > 1 the arrays also hold the neighbours out to
    ``reach * radius`` (still at most ``max_neighbors``); ``counts`` marks the
    prefix within ``radius``, so one pass serves both.

    The search runs on a uniform grid of cells ``reach * radius`` wide (each
    point scans the 27 cells about its own); the KD-tree is the fallback for
    clouds whose grid would be too fine (more than ``_GRID_MAX_AXIS`` cells
    along an axis) or too crowded (more than ``_GRID_MAX_CANDIDATES``
    candidates per point).  Both give the same counts, distances and
    neighbour sets, up to the order of points at exactly the same distance
    and which of them a full row keeps.  The grid always lists the point
    itself in column 0; the KD-tree only if it is among the k nearest (more
    than k - 1 exact duplicates may crowd it out).

    Parameters
    ----------
    points : (n, 3) float ndarray
    radius : float
    max_neighbors : int
        Width k of the arrays; a point with more neighbours keeps the k nearest.
    tree : cKDTree, optional
        Used by the KD-tree search only.
    reach : float, default=1.0
    method : {"auto", "grid", "kdtree"}, default="auto"
        "auto": the grid unless it would be too fine or too crowded; "grid":
        the grid even when crowded (still the KD-tree where too fine).
    distances : bool, default=True
        Keep the (n, k) distance array; False keeps only its row summaries
        (``nearest``, ``fourth``, ``duplicate``, ``full``), and the grid
        search never holds it.

    Returns
    -------
    Neighborhoods
    """
    if not radius > 0:
        raise InvalidParameterError(f"radius must be > 0, got {radius}", params=("radius",))
    if method not in ("auto", "grid", "kdtree"):
        raise InvalidParameterError(f"radius_neighbors: method must be auto, grid or kdtree, got {method!r}")
    n = len(points)
    k = int(min(max_neighbors, n))
    capped = k == max_neighbors  # a full row may have lost neighbours within r
    if method == "grid" or (method == "auto" and n >= _GRID_MIN_POINTS and k >= 1):
        out = _grid_neighbors(points, float(radius), k, float(reach), distances, force=method == "grid")
        if out is not None:
            idx, dist, counts, counts_reach, rows = out
            full = rows[3].astype(bool) & capped
            return Neighborhoods(idx=idx, dist=dist if distances else None, counts=counts,
                                 counts_reach=counts_reach, radius=float(radius),
                                 truncated=int(np.count_nonzero(full)), nearest=rows[0], fourth=rows[1],
                                 duplicate=rows[2].astype(bool), full=full)
    if tree is None:
        tree = build_tree(points)
    dist, idx = tree.query(points, k=k, distance_upper_bound=reach * radius, workers=-1)
    if k == 1:
        dist, idx = dist[:, None], idx[:, None]
    idx, counts, counts_reach = _compact(idx, dist, n, radius)
    dist = dist.astype(np.float32)  # halve its memory
    fourth = dist[:, min(4, k - 1)].copy() if k else np.full(n, np.nan, np.float32)
    fourth[~np.isfinite(fourth)] = np.nan
    full = (dist[:, -1] < radius) & capped if k else np.zeros(n, dtype=bool)
    return Neighborhoods(idx=idx, dist=dist if distances else None, counts=counts, counts_reach=counts_reach,
                         radius=float(radius), truncated=int(np.count_nonzero(full)),
                         nearest=nearest_distinct(dist[:, 1:]).astype(np.float32) if k > 1
                         else np.full(n, np.nan, np.float32),
                         fourth=fourth, duplicate=dist[:, 1] == 0 if k > 1 else np.zeros(n, dtype=bool),
                         full=full)


#: Most cells per axis of the search grid (beyond it: the KD-tree).
_GRID_MAX_AXIS = 1 << 20
#: Fewer points than this go to the KD-tree: the grid's fixed costs (bounds, cell
#: sorting, waking numba's threads) outweigh its speed on small clouds.
_GRID_MIN_POINTS = 20_000
#: Most candidate points the grid search may look at per point, on average,
#: before the KD-tree (which prunes by the k-th distance) is the better choice.
_GRID_MAX_CANDIDATES = 1500


def bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis minimum and maximum of ``points`` ((n, 3), n >= 1) in one parallel pass.

    All NaN if a coordinate is NaN.  (numpy's ``min`` and ``max`` along axis 0
    are several times slower on an (n, 3) array.)
    """
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or p.dtype.kind != "f":
        return p.min(axis=0).astype(np.float64), p.max(axis=0).astype(np.float64)
    return _bounds(p, min(len(p), 16 * nb.get_num_threads()))


@nb.njit(cache=True, parallel=True)
def _bounds(p, n_chunks):  # pragma: no cover - numba
    n = len(p)
    part = np.empty((n_chunks, 6))
    for ch in nb.prange(n_chunks):
        lo0 = lo1 = lo2 = np.inf
        hi0 = hi1 = hi2 = -np.inf
        bad = False
        for i in range(ch * n // n_chunks, (ch + 1) * n // n_chunks):
            x, y, z = float(p[i, 0]), float(p[i, 1]), float(p[i, 2])
            bad |= not (x == x and y == y and z == z)
            lo0 = min(lo0, x)
            hi0 = max(hi0, x)
            lo1 = min(lo1, y)
            hi1 = max(hi1, y)
            lo2 = min(lo2, z)
            hi2 = max(hi2, z)
        part[ch, 0], part[ch, 1], part[ch, 2] = lo0, lo1, lo2
        part[ch, 3], part[ch, 4], part[ch, 5] = hi0, hi1, hi2
        if bad:
            part[ch, :] = np.nan
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = np.inf
        hi[d] = -np.inf
        for ch in range(n_chunks):
            a = part[ch, d]
            b = part[ch, 3 + d]
            if not a == a:
                lo[d] = np.nan
                hi[d] = np.nan
                break
            lo[d] = min(lo[d], a)
            hi[d] = max(hi[d], b)
    return lo, hi


def _grid_neighbors(points, radius, k, reach, distances=True, force=False):
    """The grid search of :func:`radius_neighbors`; None where the KD-tree should serve."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    n = len(pts)
    reach_r = reach * radius
    if n == 0 or not 1e-150 < reach_r < 1e150:  # keep reach_r^2 and its bucket scale normal numbers
        return None
    lo, hi = bounds(pts)
    ext = hi - lo  # NaN or inf where a coordinate is not finite
    # a cell a hair wider than the search radius: a neighbour closer than it
    # is in an adjacent cell despite the rounding of the cell coordinates
    h = reach_r * (1.0 + 1e-6)
    dims = np.floor(ext / h).astype(np.float64) + 1.0
    if not np.isfinite(dims).all() or dims.max() > _GRID_MAX_AXIS:
        return None
    dims = dims.astype(np.int64)
    keys = _cell_keys(pts, lo, 1.0 / h, dims)
    order = np.argsort(keys, kind="stable")
    ukeys, starts = _cells(keys, order)
    del keys
    n_chunks = min(len(ukeys), 256 * nb.get_num_threads())
    if not force and _grid_work(ukeys, starts, dims, n_chunks) > _GRID_MAX_CANDIDATES * n:
        return None
    ps = pts[order]
    # allocated by numpy, which asks for huge pages: half the page faults
    idx = np.empty((n, k), dtype=np.int32)
    dist = np.empty((n, k) if distances else (1, 1), dtype=np.float32)
    counts = np.empty(n, dtype=np.int32)
    counts_reach = np.empty(n, dtype=np.int32)
    rows = np.empty((4, n), dtype=np.float32)
    _grid_search(ps, order, ukeys, starts, dims, radius, reach_r * reach_r, n_chunks,
                 idx, dist, distances, counts, counts_reach, rows)
    return idx, dist, counts, counts_reach, rows


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _cell_keys(pts, lo, inv_h, dims):  # pragma: no cover - numba
    """Linear cell index per point, x fastest."""
    n = len(pts)
    keys = np.empty(n, dtype=np.int64)
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in nb.prange(n):
        cx = min(int(np.floor((pts[i, 0] - lo[0]) * inv_h)), nx - 1)
        cy = min(int(np.floor((pts[i, 1] - lo[1]) * inv_h)), ny - 1)
        cz = min(int(np.floor((pts[i, 2] - lo[2]) * inv_h)), nz - 1)
        keys[i] = (cz * ny + cy) * nx + cx
    return keys


@nb.njit(cache=True, error_model="numpy")
def _cells(keys, order):  # pragma: no cover - numba
    """Occupied cells (sorted keys) and where each starts in ``order`` (+ the end)."""
    n = len(order)
    m = 0
    prev = -1
    for s in range(n):
        key = keys[order[s]]
        if key != prev:
            m += 1
            prev = key
    ukeys = np.empty(m, dtype=np.int64)
    starts = np.empty(m + 1, dtype=np.int64)
    m = 0
    prev = -1
    for s in range(n):
        key = keys[order[s]]
        if key != prev:
            ukeys[m] = key
            starts[m] = s
            m += 1
            prev = key
    starts[m] = n
    return ukeys, starts


@nb.njit(cache=True, error_model="numpy")
def _lower(a, x):  # pragma: no cover - numba
    """First index of sorted ``a`` with a[i] >= x."""
    lo = 0
    hi = len(a)
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@nb.njit(cache=True, error_model="numpy")
def _runs(ukeys, starts, dims, c, r0, r1):  # pragma: no cover - numba
    """The 9 runs of sorted points covering the 27 cells about cell ``c``; how many."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    key = ukeys[c]
    cx = key % nx
    cy = (key // nx) % ny
    cz = key // (nx * ny)
    x0 = max(cx - 1, 0)
    x1 = min(cx + 1, nx - 1)
    m = 0
    for z in range(max(cz - 1, 0), min(cz + 1, nz - 1) + 1):
        for y in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
            base = (z * ny + y) * nx
            a = _lower(ukeys, base + x0)
            b = _lower(ukeys, base + x1 + 1)
            if a < b:
                r0[m] = starts[a]
                r1[m] = starts[b]
                m += 1
    return m


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _grid_work(ukeys, starts, dims, n_chunks):  # pragma: no cover - numba
    """Number of candidate pairs the grid search looks at."""
    nc = len(ukeys)
    part = np.zeros(n_chunks, dtype=np.int64)
    for ch in nb.prange(n_chunks):
        r0 = np.empty(9, dtype=np.int64)
        r1 = np.empty(9, dtype=np.int64)
        for c in range(ch * nc // n_chunks, (ch + 1) * nc // n_chunks):
            m = _runs(ukeys, starts, dims, c, r0, r1)
            cand = 0
            for t in range(m):
                cand += r1[t] - r0[t]
            part[ch] += cand * (starts[c + 1] - starts[c])
    return part.sum()


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _grid_search(ps, order, ukeys, starts, dims, radius, reach2, n_chunks,
                 idx, dist, distances, counts, counts_reach, rows):  # pragma: no cover - numba
    """k nearest within sqrt(reach2) of every point, laid out as :func:`_compact` does.

    ``ps`` are the points in cell order (``ps[s] = points[order[s]]``).
    Squared distances are summed as cKDTree sums them ((dx^2 + dy^2) +
    dz^2) and must be strictly below ``reach2``, so the sets are the
    KD-tree's.  The point itself goes to column 0; the other candidates are
    ordered by a stable counting sort on the squared distance (2 m + 1
    buckets over [0, reach2), then an insertion pass inside the buckets), so
    equal distances keep the scan order and the k nearest are a prefix.
    ``dist`` is written only where ``distances``; ``rows`` gets each row's
    summaries (:class:`Neighborhoods`): the nearest distinct distance, the
    distance in column min(4, k - 1), a copy at distance 0, a full row.
    """
    nc = len(ukeys)
    k = idx.shape[1]
    col4 = min(4, k - 1)
    for ch in nb.prange(n_chunks):
        r0 = np.empty(9, dtype=np.int64)
        r1 = np.empty(9, dtype=np.int64)
        cap = 0
        tmp = np.empty(0)
        cd = np.empty(0)
        cu = np.empty(0, dtype=np.int64)
        sd = np.empty(0)
        su = np.empty(0, dtype=np.int64)
        hist = np.empty(0, dtype=np.int64)
        for c in range(ch * nc // n_chunks, (ch + 1) * nc // n_chunks):
            nr = _runs(ukeys, starts, dims, c, r0, r1)
            total = 0
            for t in range(nr):
                total += r1[t] - r0[t]
            if total + 1 > cap:  # room for every candidate of this cell
                cap = 2 * (total + 1)
                tmp = np.empty(cap)
                cd = np.empty(cap)
                cu = np.empty(cap, dtype=np.int64)
                sd = np.empty(cap)
                su = np.empty(cap, dtype=np.int64)
                hist = np.empty(2 * cap + 2, dtype=np.int64)
            for s in range(starts[c], starts[c + 1]):
                qx = ps[s, 0]
                qy = ps[s, 1]
                qz = ps[s, 2]
                m = 0
                for t in range(nr):
                    a0 = r0[t]
                    a1 = r1[t]
                    for u in range(a0, a1):  # vectorises
                        dx = ps[u, 0] - qx
                        dy = ps[u, 1] - qy
                        dz = ps[u, 2] - qz
                        tmp[u - a0] = dx * dx + dy * dy + dz * dz
                    for u in range(a0, a1):  # branch-free compaction
                        d2 = tmp[u - a0]
                        cd[m] = d2
                        cu[m] = u
                        m += (d2 < reach2) & (u != s)
                nbk = 2 * m + 1
                scale = nbk / reach2
                for b in range(nbk + 1):
                    hist[b] = 0
                for t in range(m):
                    hist[min(int(cd[t] * scale), nbk - 1) + 1] += 1
                for b in range(1, nbk + 1):
                    hist[b] += hist[b - 1]
                for t in range(m):
                    b = min(int(cd[t] * scale), nbk - 1)
                    pos = hist[b]
                    hist[b] = pos + 1
                    sd[pos] = cd[t]
                    su[pos] = cu[t]
                for t in range(1, m):
                    x = sd[t]
                    if sd[t - 1] > x:
                        y = su[t]
                        q = t
                        while q > 0 and sd[q - 1] > x:
                            sd[q] = sd[q - 1]
                            su[q] = su[q - 1]
                            q -= 1
                        sd[q] = x
                        su[q] = y
                i = order[s]
                mk = min(m + 1, k)
                idx[i, 0] = i
                if distances:
                    dist[i, 0] = 0.0
                c_in = 1
                near = np.nan
                for a in range(1, mk):
                    d = np.sqrt(sd[a - 1])
                    idx[i, a] = order[su[a - 1]]
                    if distances:
                        dist[i, a] = d
                    c_in += d < radius
                    if d > 0 and near != near:
                        near = d
                for a in range(mk, k):
                    idx[i, a] = -1
                    if distances:
                        dist[i, a] = np.inf
                counts[i] = c_in
                counts_reach[i] = mk
                rows[0, i] = near
                rows[1, i] = 0.0 if col4 == 0 else (np.sqrt(sd[col4 - 1]) if col4 < mk else np.nan)
                rows[2, i] = 1.0 if mk > 1 and sd[0] == 0.0 else 0.0
                rows[3, i] = 1.0 if mk == k and (k == 1 or np.sqrt(sd[k - 2]) < radius) else 0.0


@nb.njit(cache=True, parallel=True)
def _compact(idx, dist, n, radius):  # pragma: no cover - numba
    """int32 indices with -1 padding, counts within r and overall, self first.

    A point with exact duplicates may be listed after them: it is swapped
    into column 0 so kernels can rely on it.
    """
    rows, k = idx.shape
    out = np.empty((rows, k), dtype=np.int32)
    counts = np.zeros(rows, dtype=np.int32)
    counts_reach = np.zeros(rows, dtype=np.int32)
    for i in nb.prange(rows):
        c = 0
        cr = 0
        for a in range(k):
            j = idx[i, a]
            if j >= n:
                out[i, a] = -1
                continue
            out[i, a] = j
            cr += 1
            if dist[i, a] < radius:
                c += 1
            if j == i and a > 0:
                out[i, a] = out[i, 0]
                out[i, 0] = i
                dist[i, a] = dist[i, 0]
                dist[i, 0] = 0.0
        counts[i] = c
        counts_reach[i] = cr
    return out, counts, counts_reach


def nearest_distinct(dist: np.ndarray) -> np.ndarray:
    """Per row of sorted neighbour distances, the first one > 0 (NaN if none).

    Exact duplicates of a point are at distance 0: the spacing of a cloud is
    the distance to its nearest *distinct* neighbour.
    """
    d = np.asarray(dist)
    if d.ndim != 2 or d.shape[1] == 0 or d.dtype.kind != "f":
        pos = (d > 0).argmax(axis=1)
        out = d[np.arange(len(d)), pos].astype(np.float64)
        ok = (d[np.arange(len(d)), pos] > 0) & np.isfinite(out)
        return np.where(ok, out, np.nan)
    return _nearest_distinct(d)


@nb.njit(cache=True, parallel=True)
def _nearest_distinct(d):  # pragma: no cover - numba
    n, k = d.shape
    out = np.empty(n)
    for i in nb.prange(n):
        v = np.nan
        for a in range(k):
            x = d[i, a]
            if x > 0:
                if np.isfinite(x):
                    v = float(x)
                break
        out[i] = v
    return out


def mean_spacing(points: np.ndarray, *, tree: cKDTree | None = None, k: int = 8) -> float:
    """Mean distance from each point to its nearest distinct point (duplicates skipped).

    Looks at the ``k`` nearest; a point with ``k`` - 1 exact duplicates does
    not count.  NaN when no point has a distinct neighbour.
    """
    if tree is None:
        tree = build_tree(points)
    k = int(min(k, len(points)))
    if k < 2:
        return float("nan")
    d, _ = tree.query(points, k=k, workers=-1)
    nn = nearest_distinct(d[:, 1:])
    return float(np.nanmean(nn)) if np.isfinite(nn).any() else float("nan")


def spatial_order(points: np.ndarray) -> np.ndarray:
    """A permutation putting ``points`` in Morton (Z-curve) order on a 2^10 grid (stable).

    Neighbours then sit close in memory: the neighbour search and every
    per-neighbourhood kernel run 2-3x faster than on a cloud in random order.
    Two stable 16-bit sorts of the 30-bit codes (numpy sorts 16-bit keys by radix).
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    if len(p) < 2:
        return np.arange(len(p))
    lo = p.min(axis=0)
    span = float((p.max(axis=0) - lo).max())
    code = _morton_codes(p, lo, 1023.0 / span if span > 0 else 0.0)
    low = np.argsort((code & 0xFFFF).astype(np.uint16), kind="stable")
    return low[np.argsort((code[low] >> 16).astype(np.uint16), kind="stable")]


@nb.njit(cache=True, parallel=True)
def _morton_codes(p, lo, scale):  # pragma: no cover - numba
    n = len(p)
    out = np.empty(n, dtype=np.uint32)
    for i in nb.prange(n):
        c = np.uint32(0)
        for a in range(3):
            x = np.uint32(min(max((p[i, a] - lo[a]) * scale, 0.0), 1023.0))
            x = (x | (x << 16)) & np.uint32(0x030000FF)
            x = (x | (x << 8)) & np.uint32(0x0300F00F)
            x = (x | (x << 4)) & np.uint32(0x030C30C3)
            x = (x | (x << 2)) & np.uint32(0x09249249)
            c |= x << a
        out[i] = c
    return out
