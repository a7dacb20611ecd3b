"""Feature lines from feature points: sparse points, curve growing, junctions.

The second half of the paper's "Feature line construction" (docs/method.md steps
9–11).  Kernels take arrays and return arrays or :class:`Polyline` lists.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError
from stoneline.geometry.lines import Polyline
from stoneline.labels import BOUNDARY
from stoneline.method.neighbors import radius_neighbors
from stoneline.method.normals import centroid_cov

__all__ = ["Polyline", "voxel_downsample", "principal_directions", "grow_curves", "link_ends", "join_to_boundary",
           "smooth_polyline", "simplify_polyline", "simplified"]


# ---------------------------------------------------------------- sparse points


def voxel_downsample(points: np.ndarray, size: float, weights: np.ndarray | None = None):
    """Voxel-grid downsampling: the mean of the points in each occupied voxel.

    The grid is anchored at the coordinate origin, so any part of a cloud
    (a tile) gets the same voxels as the whole.

    Parameters
    ----------
    points : (n, 3) float ndarray
    size : float
        Voxel edge length, > 0.
    weights : (n,) float ndarray, optional
        A per-point value averaged into each voxel as well (e.g. |score|).

    Returns
    -------
    centres : (v, 3) float64 ndarray
        Mean position per voxel, voxels in ascending key order.
    inverse : (n,) int64 ndarray
        Voxel row of each input point.
    mean_weight : (v,) float64 ndarray or None
    """
    if not (np.isfinite(size) and size > 0):
        raise InvalidParameterError(f"voxel must be > 0, got {size!r}", params=("voxel",))
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64), (None if weights is None else np.zeros(0))
    if not np.isfinite(p).all():
        raise InvalidParameterError("voxel_downsample: points must be finite")
    extent = np.ptp(p, axis=0) / size
    if not np.all(extent < 2.0 ** 62):
        raise InvalidParameterError(f"voxel {size!r} is too small for the extent of the points", params=("voxel",))
    cell = np.floor(p / size).astype(np.int64)
    cell -= cell.min(axis=0)
    dims = cell.max(axis=0) + 1
    if float(dims[0]) * float(dims[1]) * float(dims[2]) < 2.0 ** 62:
        key = np.ravel_multi_index(cell.T, dims)
        _, inverse = np.unique(key, return_inverse=True)
    else:  # extent / size too large for one int64 key
        _, inverse = np.unique(cell, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    v = int(inverse.max()) + 1
    cnt = np.bincount(inverse, minlength=v).astype(np.float64)
    centres = np.stack([np.bincount(inverse, p[:, d], minlength=v) for d in range(3)], axis=1) / cnt[:, None]
    mw = None
    if weights is not None:
        mw = np.bincount(inverse, np.asarray(weights, dtype=np.float64), minlength=v) / cnt
    return centres, inverse, mw


# ---------------------------------------------------------------- curve growing


@nb.njit(cache=True, parallel=True)
def _principal_kernel(points, idx, counts):  # pragma: no cover - numba
    """Unit principal direction and linearity (l0 - l1) / l0 per point."""
    n = points.shape[0]
    dirs = np.full((n, 3), np.nan)
    lin = np.zeros(n)
    for i in nb.prange(n):
        m = counts[i]
        if m < 2:
            continue
        c, cov = centroid_cov(points, idx[i], m)
        w, v = np.linalg.eigh(cov)
        if not w[2] > 0.0:
            continue
        dirs[i, 0] = v[0, 2]
        dirs[i, 1] = v[1, 2]
        dirs[i, 2] = v[2, 2]
        lin[i] = (w[2] - w[1]) / w[2]
    return dirs, lin


def principal_directions(points: np.ndarray, radius: float, max_neighbors: int = 32):
    """PCA principal line direction of every point's neighbourhood within ``radius``.

    Returns
    -------
    dirs : (m, 3) float64 ndarray
        Unit eigenvector of the largest eigenvalue (NaN when the point has no
        neighbour, or all its neighbours coincide with it).
    linearity : (m,) float64 ndarray
        (λ0 − λ1) / λ0 in [0, 1]: 1 on a straight line of points.
    nbh : Neighborhoods
        The neighbourhoods used (radius ``radius``, nearest first).
    """
    nbh = radius_neighbors(points, radius, min(max_neighbors, max(len(points), 1)))
    dirs, lin = _principal_kernel(np.ascontiguousarray(points, dtype=np.float64), nbh.idx,
                                  nbh.counts.astype(np.int64))
    return dirs, lin, nbh


@nb.njit(cache=True)
def _seg_dist2(p, a, b):  # pragma: no cover - numba
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    L = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
    t = 0.0
    if L > 0.0:
        t = (ap0 * ab0 + ap1 * ab1 + ap2 * ab2) / L
        t = min(1.0, max(0.0, t))
    d0, d1, d2 = ap0 - t * ab0, ap1 - t * ab1, ap2 - t * ab2
    return d0 * d0 + d1 * d1 + d2 * d2


@nb.njit(cache=True)
def _dist(points, i, j):  # pragma: no cover - numba
    d0 = points[i, 0] - points[j, 0]
    d1 = points[i, 1] - points[j, 1]
    d2 = points[i, 2] - points[j, 2]
    return np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@nb.njit(cache=True)
def _step(points, idx, counts, dirs, used, prev, end, cos_grow):  # pragma: no cover - numba
    """Next vertex after ``end`` (coming from ``prev``), or -1."""
    d0, d1, d2 = dirs[end, 0], dirs[end, 1], dirs[end, 2]
    if not np.isfinite(d0):  # no principal line: continue straight on
        d0 = points[end, 0] - points[prev, 0]
        d1 = points[end, 1] - points[prev, 1]
        d2 = points[end, 2] - points[prev, 2]
        ln = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if ln == 0.0:
            return -1
        d0, d1, d2 = d0 / ln, d1 / ln, d2 / ln
    u0 = points[prev, 0] - points[end, 0]
    u1 = points[prev, 1] - points[end, 1]
    u2 = points[prev, 2] - points[end, 2]
    best = -1
    best_c = cos_grow
    for a in range(counts[end]):
        j = idx[end, a]
        if j == end or used[j]:
            continue
        v0 = points[j, 0] - points[end, 0]
        v1 = points[j, 1] - points[end, 1]
        v2 = points[j, 2] - points[end, 2]
        if u0 * v0 + u1 * v1 + u2 * v2 >= 0.0:
            continue  # turn angle prev-end-j must exceed 90 degrees
        ln = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if ln == 0.0:
            continue
        c = abs(v0 * d0 + v1 * d1 + v2 * d2) / ln  # cos of the angle to the principal line
        if c > best_c:
            best_c = c
            best = j
    return best


@nb.njit(cache=True)
def _grow_kernel(points, idx, counts, dirs, order, cos_tau, cos_grow, absorb2, radius2, loop_arc):  # pragma: no cover
    m = points.shape[0]
    used = np.zeros(m, dtype=np.bool_)
    closed = np.zeros(m, dtype=np.bool_)
    verts = np.empty(m, dtype=np.int64)
    starts = np.zeros(m + 1, dtype=np.int64)
    fwd = np.empty(m, dtype=np.int64)
    bwd = np.empty(m, dtype=np.int64)
    nv = 0
    nc = 0
    for s in order:
        if used[s]:
            continue
        used[s] = True
        if not np.isfinite(dirs[s, 0]):
            continue
        # Step (1): the nearest neighbour within tau of the principal line l_0.
        p1 = -1
        for a in range(counts[s]):
            j = idx[s, a]
            if j == s or used[j]:
                continue
            v0 = points[j, 0] - points[s, 0]
            v1 = points[j, 1] - points[s, 1]
            v2 = points[j, 2] - points[s, 2]
            ln = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            if ln == 0.0:
                continue
            if abs(v0 * dirs[s, 0] + v1 * dirs[s, 1] + v2 * dirs[s, 2]) / ln >= cos_tau:
                p1 = j
                break
        if p1 < 0:
            continue
        used[p1] = True
        # Steps (2)-(3): grow from both ends.
        nf = 0
        prev, end = s, p1
        arc = _dist(points, s, p1)
        loop = False
        while True:
            nxt = _step(points, idx, counts, dirs, used, prev, end, cos_grow)
            if nxt < 0:
                break
            used[nxt] = True
            fwd[nf] = nxt
            nf += 1
            arc += _dist(points, end, nxt)
            prev, end = end, nxt
            # back at the seed after a long way round: a loop (do not run on past it)
            if arc > loop_arc and _dist(points, end, s) * _dist(points, end, s) <= radius2:
                loop = True
                break
        nb_ = 0
        prev, end = p1, s
        while not loop:
            nxt = _step(points, idx, counts, dirs, used, prev, end, cos_grow)
            if nxt < 0:
                break
            used[nxt] = True
            bwd[nb_] = nxt
            nb_ += 1
            prev, end = end, nxt
        c0 = nv
        for a in range(nb_ - 1, -1, -1):
            verts[nv] = bwd[a]
            nv += 1
        verts[nv] = s
        nv += 1
        verts[nv] = p1
        nv += 1
        for a in range(nf):
            verts[nv] = fwd[a]
            nv += 1
        closed[nc] = loop
        nc += 1
        starts[nc] = nv
        # Points the line passed close by are represented by it (no stray fragments).
        if absorb2 > 0.0:
            for a in range(c0, nv):
                vtx = verts[a]
                for b in range(counts[vtx]):
                    j = idx[vtx, b]
                    if used[j]:
                        continue
                    d = np.inf
                    if a > c0:
                        d = min(d, _seg_dist2(points[j], points[verts[a - 1]], points[vtx]))
                    if a + 1 < nv:
                        d = min(d, _seg_dist2(points[j], points[vtx], points[verts[a + 1]]))
                    if d <= absorb2:
                        used[j] = True
    return verts[:nv], starts[: nc + 1], closed[:nc]


def grow_curves(points: np.ndarray, radius: float, *, tau: float = 15.0, grow_angle: float = 90.0,
                absorb: float = 0.5, order: np.ndarray | None = None, max_neighbors: int = 32):
    """Connect sparse feature points of one class into polylines (paper steps 1–4).

    Seeds are taken in a deterministic order (by default: most line-like
    neighbourhood first, ties by index).  From a seed p_0 the principal line
    l_0 of its neighbourhood within ``radius`` (R of Eq. 17) is computed and
    the nearest unused neighbour p_1 whose direction from p_0 is within
    ``tau`` of l_0 starts the line.  Each end then grows to the unused
    neighbour within R with the smallest angle to the end's own principal
    line, keeping the turn angle ∠p_{k−1} p_k p_{k+1} above 90°.  Used points
    are marked.

    An end whose neighbourhood has no principal line (all its neighbours
    coincide) continues in the direction it came from.

    Filled in beyond the paper: ``grow_angle`` bounds the angle to the
    principal line for a growth step (90° = no bound, as in the paper), and
    unused points within ``absorb`` × R of a finished line are marked as used,
    because the smallest-angle rule may step over near points that would
    otherwise seed short stray fragments along the line.

    Parameters
    ----------
    points : (m, 3) float ndarray
    radius : float
        R, the growing neighbourhood radius.
    tau : float, default=15.0
        Seed angle threshold τ in degrees.
    grow_angle : float, default=90.0
    absorb : float, default=0.5
    order : (m,) int ndarray, optional
        Seed order (a permutation of ``range(m)``).

    Returns
    -------
    chains : list of (k,) int64 ndarray
        Vertex indices of each polyline, in order (at least 2 each).
    closed : (c,) bool ndarray
        True for a chain that came back to its seed, after more than 4 R,
        within R: a loop (its growth stops there).
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    if len(p) < 2:
        return [], np.zeros(0, dtype=bool)
    if not np.isfinite(p).all():
        raise InvalidParameterError("grow_curves: points must be finite")
    if not (np.isfinite(radius) and radius > 0):
        raise InvalidParameterError(f"grow_curves: radius must be > 0, got {radius!r}")
    dirs, lin, nbh = principal_directions(p, radius, max_neighbors)
    if order is None:
        order = np.lexsort((np.arange(len(p)), -lin))
    order = np.asarray(order)
    if (order.shape != (len(p),) or not np.issubdtype(order.dtype, np.integer)
            or not np.array_equal(np.sort(order), np.arange(len(p)))):
        raise InvalidParameterError(f"grow_curves: order must be a permutation of range({len(p)})")
    verts, starts, closed = _grow_kernel(
        p, nbh.idx, nbh.counts.astype(np.int64), dirs, np.asarray(order, dtype=np.int64),
        np.cos(np.radians(tau)), np.cos(np.radians(grow_angle)) if grow_angle < 90 else -1.0,
        (absorb * radius) ** 2, radius ** 2, 4.0 * radius)
    return [verts[starts[i]:starts[i + 1]] for i in range(len(starts) - 1)], closed


# ---------------------------------------------------------------- joining lines


def _end_tangent(p: np.ndarray, at_end: bool, span: float) -> np.ndarray:
    """Unit outward tangent at one end of an open polyline.

    Taken from the end vertex to the first vertex at least ``span`` away
    along the line (or the far end), so one noisy vertex does not tilt it.
    """
    q = p[::-1] if at_end else p
    arc = np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))
    k = min(int(np.searchsorted(arc, span)) + 1, len(q) - 1)
    v = q[0] - q[k]
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def link_ends(polylines: list[Polyline], max_gap: float, max_angle: float = 30.0, *,
              tangent_span: float | None = None) -> list[Polyline]:
    """Join line ends of the same kind across small gaps; close loops.

    Two open ends (of different lines, or the two ends of one line with at
    least 4 vertices; lines shorter than half ``tangent_span`` take no part)
    are joined when they lie within ``max_gap`` and the gap continues both
    lines: the angle between each end's outward tangent and the gap is
    below ``max_angle``; a gap no longer than ``tangent_span`` (one growth
    step) needs only a turn angle above 90° at both ends, as growth; ends at
    the very same position are joined whatever their angle.  Pairs are taken
    nearest first, each end at most once; chains that come back to
    themselves become closed loops.  Deterministic for a given input order.

    Parameters
    ----------
    polylines : list of Polyline
    max_gap : float
    max_angle : float, default=30.0
        Degrees.
    tangent_span : float, optional
        Length over which an end's tangent is measured; default ``max_gap / 2``.

    Returns
    -------
    list of Polyline
        Lines of the input, merged where linked (closed lines pass through).
    """
    lines = list(polylines)
    if not lines:
        return []
    span = max_gap / 2 if tangent_span is None else tangent_span
    # a line shorter than half the tangent span has no reliable direction: it is not linked
    open_ids = [i for i, pl in enumerate(lines) if not pl.closed and len(pl.points) >= 2 and pl.length() >= span / 2]
    if not open_ids:
        return lines
    link = _match_ends(lines, open_ids, max_gap, max_angle, span)
    if not (link >= 0).any():
        return lines
    return _chain_linked(lines, open_ids, link)


def _match_ends(lines: list[Polyline], open_ids: list[int], max_gap: float, max_angle: float,
                span: float) -> np.ndarray:
    """Partner of every end of the ``open_ids`` lines, or -1 (see :func:`link_ends`).

    End ``2 k`` is the first vertex of line ``open_ids[k]``, end ``2 k + 1``
    its last; ``link[x] == y`` and ``link[y] == x`` for a joined pair.
    """
    from scipy.spatial import cKDTree

    end_pt = np.array([lines[i].points[[0, -1]][s] for i in open_ids for s in (0, 1)])
    end_tan = np.array([_end_tangent(lines[i].points, bool(s), span)
                        for i in open_ids for s in (0, 1)])
    end_line = np.repeat(np.asarray(open_ids), 2)
    end_kind = np.array([lines[i].kind for i in end_line])
    cos_max = np.cos(np.radians(max_angle))
    pairs = cKDTree(end_pt).query_pairs(max_gap, output_type="ndarray")
    link = np.full(len(end_pt), -1)
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        gap = end_pt[b] - end_pt[a]
        dist = np.linalg.norm(gap, axis=1)
        g = gap / np.where(dist > 0, dist, 1.0)[:, None]
        same_line = end_line[a] == end_line[b]
        long_enough = np.array([len(lines[i].points) >= 4 for i in end_line])
        ok = (end_kind[a] == end_kind[b]) & (~same_line | long_enough[a])
        ca = np.einsum("ij,ij->i", end_tan[a], g)
        cb = np.einsum("ij,ij->i", end_tan[b], -g)
        aligned = (ca >= cos_max) & (cb >= cos_max)
        # a gap shorter than the span is one growth step: the turn rule of growth suffices
        step = (dist <= span) & (ca > 0) & (cb > 0)
        ok &= aligned | step | (dist == 0)
        sel = np.flatnonzero(ok)
        for e in sel[np.lexsort((b[sel], a[sel], dist[sel]))]:
            x, y = a[e], b[e]
            if link[x] < 0 and link[y] < 0:
                link[x], link[y] = y, x
    return link


def _chain_linked(lines: list[Polyline], open_ids: list[int], link: np.ndarray) -> list[Polyline]:
    """The lines not taking part, then the chains of linked ends (from a free end), then the loops."""
    visited = np.zeros(len(open_ids), dtype=bool)
    linkable = set(open_ids)
    out: list[Polyline] = [pl for i, pl in enumerate(lines) if i not in linkable]
    kinds = {k: lines[open_ids[k]].kind for k in range(len(open_ids))}
    for k in range(len(open_ids)):  # chains start at a free end
        if visited[k]:
            continue
        for e in (2 * k, 2 * k + 1):
            if link[e] < 0:
                pts, _ = _walk(lines, open_ids, link, visited, k, e)
                out.append(Polyline(_dedup(pts), kinds[k]))
                break
    for k in range(len(open_ids)):  # what is left are cycles
        if not visited[k]:
            pts, _ = _walk(lines, open_ids, link, visited, k, 2 * k)
            pts = _dedup(pts)
            if len(pts) > 1 and np.all(pts[0] == pts[-1]):
                pts = pts[:-1]
            out.append(Polyline(pts, kinds[k], closed=len(pts) >= 3))
    return out


def _walk(lines: list[Polyline], open_ids: list[int], link: np.ndarray, visited: np.ndarray,
          k0: int, e_in: int) -> tuple[np.ndarray, bool]:
    """Vertices of the chain entered at end ``e_in`` of line ``k0``, and whether it came back on itself.

    Marks each line of the chain in ``visited``.
    """
    parts, k, e = [], k0, e_in
    while True:
        visited[k] = True
        p = lines[open_ids[k]].points
        parts.append(p if e % 2 == 0 else p[::-1])
        e_out = e ^ 1
        nxt = link[e_out]
        if nxt < 0:
            return np.vstack(parts), False
        k, e = nxt // 2, nxt
        if visited[k]:
            return np.vstack(parts), True


def _dedup(p: np.ndarray) -> np.ndarray:
    """``p`` without vertices that repeat the one before."""
    keep = np.r_[True, np.any(np.diff(p, axis=0) != 0, axis=1)]
    return p[keep]


def join_to_boundary(polylines: list[Polyline], max_dist: float) -> list[Polyline]:
    """Extend ridge and valley ends to the nearest boundary-line vertex within ``max_dist``.

    The paper's junction rule: "At the endpoint of a ridge or valley, the
    nearest point on the boundary contour line is found.  If the distance
    between the two points is less than a certain threshold, the points are
    connected."
    """
    from scipy.spatial import cKDTree

    bpts = [pl.points for pl in polylines if pl.kind == BOUNDARY]
    if not bpts:
        return list(polylines)
    bv = np.vstack(bpts)
    tree = cKDTree(bv)
    out = []
    for pl in polylines:
        if pl.kind == BOUNDARY or pl.closed:
            out.append(pl)
            continue
        p = pl.points
        d, j = tree.query(p[[0, -1]], distance_upper_bound=max_dist)
        head = [bv[j[0]]] if np.isfinite(d[0]) and d[0] > 0 else []
        tail = [bv[j[1]]] if np.isfinite(d[1]) and d[1] > 0 else []
        if head or tail:
            p = np.vstack(head + [p] + tail)
        out.append(Polyline(p, pl.kind))
    return out


def smooth_polyline(points: np.ndarray, iterations: int = 2, closed: bool = False, lam: float = 0.5) -> np.ndarray:
    """Light Laplacian smoothing of a polyline; an open line keeps its end points.

    Each iteration moves every (interior) vertex by ``lam`` toward the mean
    of its two neighbours.
    """
    p = np.array(points, dtype=np.float64, copy=True)
    if len(p) < 3 or iterations <= 0:
        return p
    for _ in range(int(iterations)):
        if closed:
            mid = 0.5 * (np.roll(p, 1, axis=0) + np.roll(p, -1, axis=0))
            p = p + lam * (mid - p)
        else:
            mid = 0.5 * (p[:-2] + p[2:])
            p[1:-1] = p[1:-1] + lam * (mid - p[1:-1])
    return p


@nb.njit(cache=True)
def _rdp_keep(p, tol2):  # pragma: no cover - numba
    """Ramer–Douglas–Peucker: mask of the vertices to keep (iterative, explicit stack)."""
    n = p.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    stack = np.empty((n, 2), dtype=np.int64)
    stack[0, 0], stack[0, 1] = 0, n - 1
    top = 1
    while top > 0:
        top -= 1
        a, b = stack[top, 0], stack[top, 1]
        best, best_d = -1, tol2
        for i in range(a + 1, b):
            d = _seg_dist2(p[i], p[a], p[b])
            if d > best_d:
                best, best_d = i, d
        if best >= 0:
            keep[best] = True
            stack[top, 0], stack[top, 1] = a, best
            stack[top + 1, 0], stack[top + 1, 1] = best, b
            top += 2
    return keep


def simplify_polyline(points: np.ndarray, tol: float, closed: bool = False) -> np.ndarray:
    """Drop vertices that lie within ``tol`` of the simplified line (Ramer–Douglas–Peucker).

    The end points of an open line are kept; a loop is split at its vertex
    farthest from the first so that it keeps its shape.  Points are 3D or 2D
    ((m, 3) or (m, 2)).
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InvalidParameterError(f"simplify_polyline: expected (m, 2) or (m, 3) points, got {p.shape}")
    if len(p) < 3 or not tol > 0:
        return p
    q = p if p.shape[1] == 3 else np.ascontiguousarray(np.c_[p, np.zeros(len(p))])  # the kernel reads x, y, z
    if not closed:
        return p[_rdp_keep(q, tol * tol)]
    far = int(np.argmax(np.linalg.norm(q - q[0], axis=1)))
    if far == 0:
        return p[:1]
    a = _rdp_keep(q[: far + 1], tol * tol)
    b = _rdp_keep(np.vstack([q[far:], q[:1]]), tol * tol)[:-1]
    return p[np.r_[a, b[1:]]]


def simplified(line: Polyline, tol: float) -> Polyline:
    """:func:`simplify_polyline` on a :class:`Polyline`; a loop left with < 3 vertices becomes open."""
    p = simplify_polyline(line.points, tol, line.closed)
    return Polyline(p, line.kind, bool(line.closed and len(p) >= 3))
