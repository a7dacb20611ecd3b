"""Evaluation against ground truth: truth labels and detection scores.

This module implements the paper's *quantitative evaluation*: it derives a
per-point ground truth (from the PCEDNet colour code, or from the sharp edges
of a reference mesh) and scores a per-point prediction against it.

Label convention (per point, ``uint8``): ``0`` none, ``1`` ridge (convex
crease), ``2`` valley (concave crease), ``3`` boundary.

All functions are pure kernels: arrays in, arrays out, no file I/O.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order
from scipy.spatial import cKDTree

from stoneline.errors import InvalidParameterError

__all__ = [
    "truth_from_colors",
    "mesh_sharp_edges",
    "truth_from_segments",
    "crease_scores",
    "best_f1",
    "truth_labels_from_mesh",
    "truth_curves_from_mesh",
    "curve_scores",
    "filter_curves",
]

from stoneline.labels import BOUNDARY, KIND_NAMES, NONE, RIDGE, VALLEY  # noqa: E402
from stoneline.method.curves import Polyline  # noqa: E402
from stoneline.method.neighbors import mean_spacing as _mean_spacing  # noqa: E402

#: Default ``tol`` of :func:`truth_labels_from_mesh`, in units of the mean
#: nearest-neighbour spacing of the points.
DEFAULT_TOL_FACTOR = 1.5

#: :func:`truth_from_segments` refuses to build more samples than this.
MAX_SEGMENT_SAMPLES = 50_000_000


# --------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------


def _as_points(name: str, arr, allow_empty: bool = True) -> np.ndarray:
    """``arr`` as a finite (n, 3) float64 array, or InvalidParameterError."""
    a = np.asarray(arr, dtype=np.float64)
    if a.ndim == 1 and a.size == 0:
        a = a.reshape(0, 3)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidParameterError(
            f"{name}: expected an (n, 3) array, got shape {np.shape(arr)}"
        )
    if not allow_empty and a.shape[0] == 0:
        raise InvalidParameterError(f"{name}: expected at least one row, got 0")
    if not np.isfinite(a).all():
        bad = int((~np.isfinite(a).all(axis=1)).sum())
        raise InvalidParameterError(f"{name}: {bad} row(s) contain NaN or inf")
    return a


def _as_1d(name: str, arr) -> np.ndarray:
    a = np.asarray(arr)
    if a.ndim != 1:
        raise InvalidParameterError(
            f"{name}: expected a 1-d array, got shape {a.shape}"
        )
    return a


def _check_same_length(name_a: str, a: np.ndarray, name_b: str, b: np.ndarray):
    if a.shape[0] != b.shape[0]:
        raise InvalidParameterError(
            f"{name_b}: length {b.shape[0]} does not match {name_a} "
            f"(length {a.shape[0]})"
        )


def _check_angle(angle_deg) -> float:
    try:
        ang = float(angle_deg)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"angle_deg: expected a number in (0, 180), got {angle_deg!r}"
        ) from None
    if not (0.0 < ang < 180.0):
        raise InvalidParameterError(
            f"angle_deg: expected a number in (0, 180), got {angle_deg!r}"
        )
    return ang


def _check_tol(tol) -> float:
    try:
        t = float(tol)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"tol: expected a finite number > 0, got {tol!r}"
        ) from None
    if not (math.isfinite(t) and t > 0.0):
        raise InvalidParameterError(f"tol: expected a finite number > 0, got {tol!r}")
    return t


def _truth_mask(truth) -> tuple[np.ndarray, bool]:
    """(is_true mask, truth_has_kinds) of a bool or label truth array."""
    t = _as_1d("truth", truth)
    if t.dtype == np.bool_:
        return t, False
    if not (np.issubdtype(t.dtype, np.integer)):
        raise InvalidParameterError(
            f"truth: expected a bool or integer label array, got dtype {t.dtype}"
        )
    return (t == RIDGE) | (t == VALLEY), True


# --------------------------------------------------------------------------
# ground truth
# --------------------------------------------------------------------------


def truth_from_colors(colors) -> np.ndarray:
    """Ground-truth sharp features from the PCEDNet colour code.

    In the PCEDNet data sets a point is a sharp feature when its colour has
    green == 0 and red > 0 (red / dark red).  White ``(255, 255, 255)``
    (flat) and orange ``(255, 196, 93)`` (smooth) are not features.  The
    files carry no ridge / valley distinction, hence a boolean result.

    Parameters
    ----------
    colors : (n, 3) uint8 ndarray
        RGB colours of the points.

    Returns
    -------
    is_feature : (n,) bool ndarray
        True where the point is a sharp feature.

    Raises
    ------
    InvalidParameterError
        If ``colors`` is not an (n, 3) array.
    """
    c = np.asarray(colors)
    if c.ndim == 1 and c.size == 0:
        c = c.reshape(0, 3)
    if c.ndim != 2 or c.shape[1] != 3:
        raise InvalidParameterError(
            f"colors: expected an (n, 3) array, got shape {np.shape(colors)}"
        )
    return (c[:, 1] == 0) & (c[:, 0] > 0)


def mesh_sharp_edges(vertices, faces, angle_deg: float = 30.0):
    """Sharp interior edges of a triangle mesh, classified convex / concave.

    An edge is *sharp* when it is shared by exactly two faces and the angle
    between their unit normals exceeds ``angle_deg`` (a flat edge has angle
    0).  It is a ridge (convex) when the vertex of face B opposite the edge
    lies below the plane of face A, ``(v_oppB - v_edge) . n_A < 0``, and a
    valley (concave) otherwise.

    Normals come from the winding of the faces (right-hand rule), so the
    classification is relative to the given orientation: with outward
    oriented faces convex edges are ridges; flipping every face turns every
    ridge into a valley and vice versa.  Where the two faces of an edge are
    inconsistently wound (both traverse the edge in the same direction) the
    normal of face B is flipped locally to agree with face A, so that the
    dihedral angle is geometric and the convexity is relative to face A.

    Boundary edges (one face), non-manifold edges (more than two faces),
    degenerate edges (repeated vertex) and edges of zero-area faces are never
    returned.

    Parameters
    ----------
    vertices : (v, 3) float ndarray
        Vertex coordinates.
    faces : (f, 3) int ndarray
        Vertex indices of the triangles.
    angle_deg : float, default=30.0
        Dihedral threshold in degrees, in (0, 180).

    Returns
    -------
    edges : (e, 2) int64 ndarray
        Vertex index pairs of the sharp edges, each row sorted ascending,
        rows in lexicographic order.
    kind : (e,) uint8 ndarray
        ``1`` (ridge, convex) or ``2`` (valley, concave) per edge.

    Raises
    ------
    InvalidParameterError
        If the arrays are malformed, a face index is out of range, or
        ``angle_deg`` is outside (0, 180).
    """
    ang = _check_angle(angle_deg)
    v = _as_points("vertices", vertices)
    f = np.asarray(faces)
    if f.ndim == 1 and f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InvalidParameterError(
            f"faces: expected an (f, 3) array, got shape {np.shape(faces)}"
        )
    if f.size and not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.equal(np.mod(f, 1), 0)):
            raise InvalidParameterError("faces: expected integer vertex indices")
    f = f.astype(np.int64, copy=False)
    if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
        raise InvalidParameterError(
            f"faces: vertex indices must lie in [0, {v.shape[0]}), "
            f"found range [{int(f.min())}, {int(f.max())}]"
        )
    empty = (np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.uint8))
    nf = f.shape[0]
    if nf == 0:
        return empty

    # Face normals (unit; zero-area faces flagged).
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    nlen = np.linalg.norm(n, axis=1)
    scale = np.abs(v).max() if v.size else 1.0
    good_face = nlen > 1e-14 * max(scale, 1e-300) ** 2
    n = n / np.where(good_face, nlen, 1.0)[:, None]

    # Half-edges: (a -> b) in face fi, with opposite vertex o.
    a = f.reshape(-1)                                  # f0 f1 f2 per face
    b = f[:, [1, 2, 0]].reshape(-1)
    o = f[:, [2, 0, 1]].reshape(-1)
    fi = np.repeat(np.arange(nf, dtype=np.int64), 3)
    keep = (a != b) & good_face[fi]
    a, b, o, fi = a[keep], b[keep], o[keep], fi[keep]
    if a.size == 0:
        return empty
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)

    key = np.stack([lo, hi], axis=1)
    uniq, inv, counts = np.unique(
        key, axis=0, return_inverse=True, return_counts=True
    )
    inv = inv.reshape(-1)
    # Group half-edges by undirected edge: manifold interior edges have 2.
    order = np.argsort(inv, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    two = counts == 2
    if not two.any():
        return empty
    ha = order[starts[two]]          # first half-edge of each 2-face edge
    hb = order[starts[two] + 1]      # second half-edge
    edges = uniq[two]
    fa, fb = fi[ha], fi[hb]
    distinct = fa != fb
    ha, hb, edges = ha[distinct], hb[distinct], edges[distinct]
    fa, fb = fa[distinct], fb[distinct]

    na = n[fa]
    nb = n[fb]
    # Consistent winding: the two faces traverse the edge in opposite
    # directions.  Otherwise flip n_B locally (see docstring).
    same_dir = a[ha] == a[hb]
    nb = np.where(same_dir[:, None], -nb, nb)

    cosang = np.clip(np.einsum("ij,ij->i", na, nb), -1.0, 1.0)
    sharp = cosang < math.cos(math.radians(ang))

    edges = edges[sharp]
    na = na[sharp]
    v_edge = v[edges[:, 0]]
    v_opp_b = v[o[hb[sharp]]]
    side = np.einsum("ij,ij->i", v_opp_b - v_edge, na)
    kind = np.where(side < 0.0, RIDGE, VALLEY).astype(np.uint8)
    return edges.astype(np.int64, copy=False), kind


def _point_segment_dist2(p, a, ab, ab2):
    """Squared distance of points ``p`` to segments ``a + t ab``, t in [0, 1]."""
    ap = p - a
    t = np.einsum("...j,...j->...", ap, ab) / np.where(ab2 > 0.0, ab2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.einsum("...j,...j->...", d, d)


def _exact_nearest(q, tree, seg_of, a, ab, ab2, tol: float, bound: float, *, k0: int, margin: float = 0.0):
    """Exact nearest segment of each query point, searched through segment samples.

    ``tree`` holds samples of the segments ``a + t ab`` (sample ``i`` lies on
    segment ``seg_of[i]``) such that every point of a segment is within
    ``bound`` of one of its samples.  Candidates are the segments of the
    ``k`` nearest samples, ``k`` doubling from ``k0`` until no nearer segment
    within ``tol`` can be hidden beyond the ``k``-th sample.

    Returns
    -------
    cand : (c,) int64 ndarray
        Rows of ``q`` with a sample within ``tol + bound``.
    best_d2, best_seg : (c,) ndarrays
        Squared distance to, and index of, the nearest segment of each
        candidate (it may still lie beyond ``tol``).
    """
    total = tree.n
    r = (tol + bound) * (1.0 + margin)
    ds, _ = tree.query(q, k=1, distance_upper_bound=r)
    cand = np.flatnonzero(np.isfinite(ds))
    best_d2 = np.full(cand.size, np.inf)
    best_seg = np.full(cand.size, -1, dtype=np.int64)
    todo = np.arange(cand.size)
    k = k0
    while todo.size:
        kk = min(k, total)
        pts = q[cand[todo]]
        dk, ik = tree.query(pts, k=kk, distance_upper_bound=r)
        if kk == 1:
            dk, ik = dk[:, None], ik[:, None]
        valid = np.isfinite(dk)
        sg = seg_of[np.where(valid, ik, 0)]                     # (m, kk)
        d2 = _point_segment_dist2(pts[:, None, :], a[sg], ab[sg], ab2[sg])
        d2 = np.where(valid, d2, np.inf)
        col = np.argmin(d2, axis=1)
        rows = np.arange(todo.size)
        best_d2[todo] = d2[rows, col]
        best_seg[todo] = sg[rows, col]
        if kk >= total:
            break
        # a segment nearer than the best found (and within tol) has a sample within
        # min(best, tol) + bound: unresolved while the k-th sample is that close
        need = np.minimum(np.sqrt(best_d2[todo]), tol) + bound
        todo = todo[valid[:, -1] & (dk[:, -1] <= need)]
        k *= 2
    return cand, best_d2, best_seg


def truth_from_segments(points, seg_a, seg_b, seg_kind, tol: float) -> np.ndarray:
    """Label points by the kind of their nearest segment within ``tol``.

    Each point gets ``seg_kind`` of the segment nearest to it when that
    distance is ``<= tol``, else ``0``.  Distances are *exact* point-segment
    distances (no sampling error):

    1. every segment is sampled evenly, endpoints included, at a spacing
       ``h <= tol / 4``, and a :class:`scipy.spatial.cKDTree` is built on the
       samples;
    2. any segment within ``tol`` of a point has a sample within
       ``tol + h / 2`` of it, so only points with a sample that close are
       candidates;
    3. for each candidate the ``k`` nearest samples give candidate segments
       whose exact distances are computed; ``k`` doubles for the points whose
       ``k``-th sample is still close enough to hide a nearer segment, until
       none is left.

    Ties (a point equidistant from two segments) go to the segment of the
    nearer sample, then to the lower segment index.

    Parameters
    ----------
    points : (n, 3) float ndarray
        Points to label.
    seg_a : (e, 3) float ndarray
        First endpoints of the segments.
    seg_b : (e, 3) float ndarray
        Second endpoints of the segments.
    seg_kind : (e,) int ndarray
        Label of each segment (``1`` ridge, ``2`` valley, ``3`` boundary, ...),
        in 0..255.
    tol : float
        Distance tolerance, > 0, in the units of the coordinates.

    Returns
    -------
    labels : (n,) uint8 ndarray
        Kind of the nearest segment, or 0 where no segment is within ``tol``.

    Raises
    ------
    InvalidParameterError
        If shapes mismatch, ``tol <= 0`` or the sampling would exceed
        :data:`MAX_SEGMENT_SAMPLES` (``tol`` tiny against the segments).
    """
    tol = _check_tol(tol)
    p = _as_points("points", points)
    sa = _as_points("seg_a", seg_a)
    sb = _as_points("seg_b", seg_b)
    _check_same_length("seg_a", sa, "seg_b", sb)
    sk = _as_1d("seg_kind", seg_kind)
    _check_same_length("seg_a", sa, "seg_kind", sk)
    if sk.size and (
        not np.issubdtype(sk.dtype, np.integer) and sk.dtype != np.bool_
    ):
        raise InvalidParameterError(
            f"seg_kind: expected integer labels, got dtype {sk.dtype}"
        )
    if sk.size and (sk.min() < 0 or sk.max() > 255):
        raise InvalidParameterError("seg_kind: labels must lie in 0..255")
    sk = sk.astype(np.uint8)
    out = np.zeros(p.shape[0], dtype=np.uint8)
    if p.shape[0] == 0 or sa.shape[0] == 0:
        return out

    # 1. samples
    h = tol / 4.0
    ab = sb - sa
    ab2 = np.einsum("ij,ij->i", ab, ab)
    length = np.sqrt(ab2)
    n_int = np.maximum(1, np.ceil(length / h)).astype(np.int64)   # intervals
    n_samp = n_int + 1
    total = int(n_samp.sum())
    if total > MAX_SEGMENT_SAMPLES:
        raise InvalidParameterError(
            f"tol: {tol!r} is too small for these segments "
            f"({total} samples needed, limit {MAX_SEGMENT_SAMPLES})"
        )
    seg_of = np.repeat(np.arange(sa.shape[0], dtype=np.int64), n_samp)
    first = np.concatenate([[0], np.cumsum(n_samp)[:-1]])
    j = np.arange(total, dtype=np.int64) - first[seg_of]
    t = j / n_int[seg_of]
    samples = sa[seg_of] + t[:, None] * ab[seg_of]
    tree = cKDTree(samples)

    # 2.-3. exact nearest segment of every point within tol
    cand, best_d2, best_seg = _exact_nearest(p, tree, seg_of, sa, ab, ab2, tol, 0.5 * h, k0=16)
    if cand.size == 0:
        return out

    hit = best_d2 <= tol * tol
    out[cand[hit]] = sk[best_seg[hit]]
    return out


def truth_labels_from_mesh(
    points, vertices, faces, angle_deg: float = 30.0, tol: float | None = None
) -> np.ndarray:
    """Ridge / valley ground truth of points sampled near a reference mesh.

    Combines :func:`mesh_sharp_edges` and :func:`truth_from_segments`: a
    point is a ridge (valley) when the nearest sharp mesh edge is convex
    (concave) and within ``tol``.  Mesh boundary edges are not labelled.

    Parameters
    ----------
    points : (n, 3) float ndarray
        Points to label (same coordinate frame as ``vertices``).
    vertices : (v, 3) float ndarray
        Mesh vertex coordinates.
    faces : (f, 3) int ndarray
        Mesh triangles, consistently (outward) oriented.
    angle_deg : float, default=30.0
        Dihedral threshold of a sharp edge, in degrees, in (0, 180).
    tol : float or None, default=None
        Distance tolerance.  ``None`` means 1.5 times the mean
        nearest-neighbour spacing of ``points``: with that width the band
        around an edge holds about the one or two rows of samples nearest to
        it on each side, which is what a detector working at the sampling
        resolution can be asked to mark.

    Returns
    -------
    labels : (n,) uint8 ndarray
        ``0`` none, ``1`` ridge, ``2`` valley.

    Raises
    ------
    InvalidParameterError
        For malformed arrays, a bad ``angle_deg`` or ``tol``, or ``tol=None``
        with fewer than two distinct points.
    """
    p = _as_points("points", points)
    edges, kind = mesh_sharp_edges(vertices, faces, angle_deg)
    if tol is None:
        if p.shape[0] == 0:
            return np.zeros(0, dtype=np.uint8)
        tol = DEFAULT_TOL_FACTOR * mean_spacing(p)
    tol = _check_tol(tol)
    v = np.asarray(vertices, dtype=np.float64)
    return truth_from_segments(p, v[edges[:, 0]], v[edges[:, 1]], kind, tol)


def mean_spacing(points) -> float:
    """Mean distance of each point to its nearest other point.

    Parameters
    ----------
    points : (n, 3) float ndarray
        At least two points.

    Returns
    -------
    spacing : float
        Mean nearest-neighbour distance (> 0).

    Raises
    ------
    InvalidParameterError
        With fewer than two points, or if every point has a duplicate.
    """
    p = _as_points("points", points)
    if p.shape[0] < 2:
        raise InvalidParameterError(
            f"points: need at least 2 points to derive a spacing, got {p.shape[0]}"
        )
    s = _mean_spacing(p)
    if not s > 0.0:
        raise InvalidParameterError(
            "points: all points coincide with another; the spacing is 0, pass tol"
        )
    return s


# --------------------------------------------------------------------------
# scores
# --------------------------------------------------------------------------


def crease_scores(pred, truth) -> dict:
    """Precision, recall and F1 of crease detection (paper's evaluation).

    The detected set is ``pred`` in {1, 2}; the true set is ``truth`` in
    {1, 2}, or ``truth`` itself when it is boolean.  Boundary labels (3) are
    in neither set.

    Parameters
    ----------
    pred : (n,) uint8 ndarray
        Predicted labels.
    truth : (n,) uint8 or bool ndarray
        True labels, or a boolean feature mask (no kinds).

    Returns
    -------
    scores : dict
        ``tp``, ``fp``, ``fn``, ``n_pred``, ``n_true`` (int);
        ``precision`` = TP / (TP + FP), ``recall`` = TP / (TP + FN),
        ``f1`` (float; 0.0 where the ratio is undefined);
        ``kind_agreement`` (float or None): share of the true positives whose
        predicted label equals the true label, None when ``truth`` is boolean
        (no kinds) or there is no true positive.

    Raises
    ------
    InvalidParameterError
        If the arrays are not 1-d, differ in length, or ``truth`` is neither
        bool nor integer.
    """
    pr = _as_1d("pred", pred)
    is_true, has_kinds = _truth_mask(truth)
    _check_same_length("pred", pr, "truth", is_true)
    is_pred = (pr == RIDGE) | (pr == VALLEY)
    tp_mask = is_pred & is_true
    tp = int(tp_mask.sum())
    n_pred = int(is_pred.sum())
    n_true = int(is_true.sum())
    fp = n_pred - tp
    fn = n_true - tp
    precision = tp / n_pred if n_pred else 0.0
    recall = tp / n_true if n_true else 0.0
    f1 = 2.0 * tp / (n_pred + n_true) if tp else 0.0
    kind_agreement = None
    if has_kinds and tp:
        t = np.asarray(truth)
        kind_agreement = float((pr[tp_mask] == t[tp_mask]).sum()) / tp
    return {
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "precision": float(precision),
        "recall": float(recall),
        "f1": float(f1),
        "kind_agreement": kind_agreement,
        "n_pred": n_pred,
        "n_true": n_true,
    }


def best_f1(score, truth) -> tuple[float, float]:
    """Best F1 over all thresholds on ``|score|`` (threshold-free F1).

    A point is detected when ``|score| >= threshold``; every distinct value
    of ``|score|`` is tried (one sort, cumulative sums).  NaN scores are
    never detected (they still count as false negatives when true).

    Parameters
    ----------
    score : (n,) float ndarray
        Per-point feature score; only its magnitude matters.
    truth : (n,) uint8 or bool ndarray
        True labels (feature = 1 or 2) or a boolean feature mask.

    Returns
    -------
    f1 : float
        The best F1 (0.0 when there is no true point or no finite score).
    threshold : float
        The largest threshold reaching it; ``inf`` when ``f1`` is 0 (detect
        nothing).

    Raises
    ------
    InvalidParameterError
        If the arrays are not 1-d or differ in length.
    """
    s = _as_1d("score", score)
    is_true, _ = _truth_mask(truth)
    _check_same_length("score", s, "truth", is_true)
    s = np.abs(s.astype(np.float64))
    n_true = int(is_true.sum())
    ok = ~np.isnan(s)
    s, y = s[ok], is_true[ok]
    if n_true == 0 or s.size == 0 or not y.any():
        return 0.0, math.inf
    order = np.argsort(-s, kind="stable")
    s_sorted = s[order]
    tp = np.cumsum(y[order])
    # Only the last position of each run of equal scores is a valid cut.
    last = np.flatnonzero(np.r_[s_sorted[1:] != s_sorted[:-1], True])
    n_det = last + 1
    f1 = 2.0 * tp[last] / (n_det + n_true)
    i = int(np.argmax(f1))
    return float(f1[i]), float(s_sorted[last[i]])


# --------------------------------------------------------------------------
# feature curves: truth curves of a mesh, curve-level scores
# --------------------------------------------------------------------------

#: Default ``corner_deg`` of :func:`truth_curves_from_mesh`: a chain of sharp
#: edges that turns by more than this at a vertex is split there.
DEFAULT_CORNER_DEG = 60.0

#: :func:`curve_scores`: a predicted polyline counts as a piece of a truth
#: curve when it is nearest on more than ``min(PIECE_MIN_FACTOR * tol,
#: 0.5 * its own length)`` of that curve (see the rule there).
PIECE_MIN_FACTOR = 1.5


def truth_curves_from_mesh(
    vertices,
    faces,
    angle_deg: float = 30.0,
    *,
    corner_deg: float | None = DEFAULT_CORNER_DEG,
) -> list[Polyline]:
    """Ground-truth feature curves: the sharp edges of a mesh, chained.

    The sharp edges of :func:`mesh_sharp_edges` are joined into maximal
    chains.  A chain passes through a vertex only when that vertex has
    exactly two sharp edges, both of the same kind, and the chain turns there
    by at most ``corner_deg`` (the angle between the directions of the
    incoming and the outgoing edge; 0 is straight on).  Every other vertex
    with sharp edges (an end, a junction of three or more, a ridge meeting a
    valley, a corner) ends the chains through it.  So each curve is one kind
    and runs between corners or ends, as a person would count the lines of a
    drawing.

    A chain of which every vertex is a pass-through vertex is a loop
    (``closed=True``, first vertex not repeated); so is a chain that leaves
    and comes back to the same ending vertex.  Mesh boundary edges (one face)
    are not sharp edges and give no curves.

    Parameters
    ----------
    vertices : (v, 3) float ndarray
        Mesh vertex coordinates.
    faces : (f, 3) int ndarray
        Mesh triangles, consistently (outward) oriented.
    angle_deg : float, default=30.0
        Dihedral threshold of a sharp edge, in degrees, in (0, 180).
    corner_deg : float or None, default=60.0
        Turn angle, in degrees in (0, 180), above which a chain is split at a
        vertex; ``None`` never splits on the turn (only at ends, junctions
        and kind changes).

    Returns
    -------
    curves : list of Polyline
        One per chain, ``kind`` ``1`` (ridge) or ``2`` (valley), ``points``
        the chain's vertex coordinates (float64) in order.  An open chain
        starts at its end with the lower vertex index; a loop starts at its
        lowest vertex index and goes on towards the lower-indexed of that
        vertex's two neighbours.  Curves are sorted by (first vertex index,
        second vertex index).

    Raises
    ------
    InvalidParameterError
        For malformed arrays or an ``angle_deg`` or ``corner_deg`` outside
        (0, 180).
    """
    if corner_deg is not None:
        try:
            cd = float(corner_deg)
        except (TypeError, ValueError):
            cd = math.nan
        if not (0.0 < cd < 180.0):
            raise InvalidParameterError(
                f"corner_deg: expected None or a number in (0, 180), got {corner_deg!r}"
            )
    edges, kind = mesh_sharp_edges(vertices, faces, angle_deg)
    v = _as_points("vertices", vertices)
    return _chain_edges(v, edges, kind, None if corner_deg is None else cd)


def _chain_edges(v, edges, kind, corner_deg) -> list[Polyline]:
    """Chain edges ((e, 2) sorted, unique) of kinds (e,) into Polylines.

    The rules and the order are those of :func:`truth_curves_from_mesh`.
    """
    ne = edges.shape[0]
    if ne == 0:
        return []
    nv = v.shape[0]

    # Pass-through vertices: degree 2, one kind, small turn.
    ends = edges.reshape(-1)                      # half h: edge h // 2, end h % 2
    deg = np.bincount(ends, minlength=nv)
    by_vertex = np.argsort(ends, kind="stable")
    first = np.concatenate([[0], np.cumsum(deg)[:-1]])
    d2v = np.flatnonzero(deg == 2)
    e1 = by_vertex[first[d2v]] // 2
    e2 = by_vertex[first[d2v] + 1] // 2
    through = kind[e1] == kind[e2]
    if corner_deg is not None:
        u = edges[e1].sum(axis=1) - d2v           # the other end of each edge
        w = edges[e2].sum(axis=1) - d2v
        din = v[d2v] - v[u]
        dout = v[w] - v[d2v]
        norm = np.linalg.norm(din, axis=1) * np.linalg.norm(dout, axis=1)
        dot = np.einsum("ij,ij->i", din, dout)
        cos_turn = np.where(norm > 0.0, dot / np.where(norm > 0.0, norm, 1.0), 1.0)
        through &= cos_turn >= math.cos(math.radians(corner_deg))
    passes = np.zeros(nv, dtype=bool)
    passes[d2v[through]] = True

    # Cut graph: a pass-through vertex is one node; an ending vertex gets one
    # node per incident edge end (node nv + half-edge index).  Every node then
    # has degree <= 2 and each component is one chain.
    node = np.where(passes[ends], ends, nv + np.arange(2 * ne))
    orig = np.concatenate([np.arange(nv), ends])   # node -> vertex
    nn = nv + 2 * ne
    na, nb = node[0::2], node[1::2]
    adj = csr_matrix(
        (np.ones(2 * ne, dtype=np.int8), (np.r_[na, nb], np.r_[nb, na])), shape=(nn, nn)
    )
    used = np.zeros(nn, dtype=bool)
    used[node] = True
    _, comp = connected_components(adj, directed=False)
    ndeg = np.diff(adj.indptr)
    # Start of each chain: an end node (degree 1) with the lowest vertex, or
    # for a loop its lowest vertex.
    cand = np.flatnonzero(used)
    o = np.lexsort((cand, orig[cand], ndeg[cand] != 1, comp[cand]))
    cand = cand[o]
    is_first = np.r_[True, comp[cand][1:] != comp[cand][:-1]]
    starts = cand[is_first]
    n_curves = starts.size

    # One depth-first walk from a virtual root linked to every start visits
    # the chains one after the other, each in order.
    root = nn
    rows = np.r_[np.full(n_curves, root), starts]
    cols = np.r_[starts, np.full(n_curves, root)]
    adj = adj.tocoo()
    big = csr_matrix(
        (np.ones(adj.nnz + 2 * n_curves, dtype=np.int8),
         (np.r_[adj.row, rows], np.r_[adj.col, cols])),
        shape=(nn + 1, nn + 1),
    )
    big.sort_indices()
    walk = depth_first_order(big, root, directed=True, return_predecessors=False)[1:]
    walk = walk[np.argsort(comp[walk], kind="stable")]
    wc = comp[walk]
    cuts = np.flatnonzero(np.r_[True, wc[1:] != wc[:-1], True])
    edge_comp = comp[na]
    comp_kind = np.zeros(nn, dtype=np.int64)
    comp_kind[edge_comp] = kind

    curves = []
    for s0, s1 in zip(cuts[:-1], cuts[1:]):
        idx = orig[walk[s0:s1]]
        c = wc[s0]
        is_loop = not (ndeg[walk[s0]] == 1)
        if not is_loop and idx[0] == idx[-1]:
            idx, is_loop = idx[:-1], True
        curves.append((int(idx[0]), int(idx[1]), idx, int(comp_kind[c]), is_loop))
    curves.sort(key=lambda t: (t[0], t[1]))
    return [
        Polyline(points=v[idx].copy(), kind=k, closed=loop)
        for _, _, idx, k, loop in curves
    ]


def filter_curves(curves, kinds=(RIDGE, VALLEY)) -> list[Polyline]:
    """The curves of the given kinds, in their order.

    Parameters
    ----------
    curves : iterable of Polyline
        Feature lines.
    kinds : iterable of int, default=(1, 2)
        Kinds to keep; the default keeps creases (ridges and valleys) and
        drops boundaries, to compare with a mesh truth, which has none.

    Returns
    -------
    kept : list of Polyline
        The same objects, not copies.
    """
    keep = {int(k) for k in kinds}
    return [c for c in curves if int(c.kind) in keep]


def _check_positive(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x > 0.0):
        raise InvalidParameterError(
            f"{name}: expected a finite number > 0, got {value!r}"
        )
    return x


class _Sampled:
    """Segments of a list of polylines and midpoint samples along them.

    Attributes (s segments, q samples, c curves): ``a``, ``ab`` (s, 3) and
    ``ab2`` (s,) the segments; ``seg_poly``, ``seg_kind`` (s,); ``pts``
    (q, 3) the samples; ``s_seg``, ``s_poly``, ``s_kind`` (q,); ``w`` (q,)
    the length each sample stands for; ``poly_len``, ``poly_kind`` (c,).
    """

    def __init__(self, name: str, curves, step: float):
        if isinstance(curves, Polyline):
            raise InvalidParameterError(
                f"{name}: expected a list of Polyline, got a single Polyline"
            )
        try:
            curves = list(curves)
        except TypeError:
            raise InvalidParameterError(
                f"{name}: expected a list of Polyline, got {type(curves).__name__}"
            ) from None
        a_parts, b_parts, kinds = [], [], []
        for i, c in enumerate(curves):
            if not isinstance(c, Polyline):
                raise InvalidParameterError(
                    f"{name}[{i}]: expected a Polyline, got {type(c).__name__}"
                )
            p = _as_points(f"{name}[{i}].points", c.points)
            k = c.kind
            if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) \
                    or int(k) not in KIND_NAMES:
                raise InvalidParameterError(
                    f"{name}[{i}].kind: expected 1 (ridge), 2 (valley) or "
                    f"3 (boundary), got {k!r}"
                )
            sa, sb = Polyline(points=p, kind=int(k), closed=bool(c.closed)).segments()
            a_parts.append(sa)
            b_parts.append(sb)
            kinds.append(int(k))
        nc = len(curves)
        counts = np.array([x.shape[0] for x in a_parts], dtype=np.int64)
        self.n = nc
        self.poly_kind = np.array(kinds, dtype=np.int64)
        a = np.concatenate(a_parts) if nc else np.zeros((0, 3))
        b = np.concatenate(b_parts) if nc else np.zeros((0, 3))
        seg_poly = np.repeat(np.arange(nc, dtype=np.int64), counts)
        ab = b - a
        ab2 = np.einsum("ij,ij->i", ab, ab)
        keep = ab2 > 0.0                         # zero-length segments: no samples
        self.a, self.ab, self.ab2 = a[keep], ab[keep], ab2[keep]
        self.seg_poly = seg_poly[keep]
        self.seg_kind = self.poly_kind[self.seg_poly]
        length = np.sqrt(self.ab2)
        self.poly_len = np.bincount(self.seg_poly, weights=length, minlength=nc)
        n_float = np.maximum(1.0, np.ceil(length / step))
        if float(n_float.sum()) > MAX_SEGMENT_SAMPLES:  # checked before the cast: may be huge or inf
            raise InvalidParameterError(
                f"step: {step!r} is too small for these {name} curves "
                f"({float(n_float.sum()):.3g} samples needed, limit {MAX_SEGMENT_SAMPLES})"
            )
        n_int = n_float.astype(np.int64)
        total = int(n_int.sum())
        if total > MAX_SEGMENT_SAMPLES:
            raise InvalidParameterError(
                f"step: {step!r} is too small for these {name} curves "
                f"({total} samples needed, limit {MAX_SEGMENT_SAMPLES})"
            )
        s_seg = np.repeat(np.arange(length.size, dtype=np.int64), n_int)
        start = np.concatenate([[0], np.cumsum(n_int)[:-1]]).astype(np.int64)
        j = np.arange(total, dtype=np.int64) - start[s_seg]
        t = (j + 0.5) / n_int[s_seg]
        self.pts = self.a[s_seg] + t[:, None] * self.ab[s_seg]
        self.w = (length / n_int)[s_seg]
        self.s_seg = s_seg
        self.s_poly = self.seg_poly[s_seg]
        self.s_kind = self.seg_kind[s_seg]
        self.total = float(self.poly_len.sum())


def _nearest_in(q_pts, s: _Sampled, sel, tol: float, h: float):
    """Exact nearest segment of ``s`` (among the segments of samples ``sel``).

    For each point of ``q_pts`` (n, 3): ``(d2, seg)``, the squared distance
    to and the index of the nearest segment of ``s`` whose samples are
    ``s.pts[sel]``, when some is within ``tol``; ``inf`` / ``-1`` otherwise.
    ``h`` bounds the distance of any point of a segment to its nearest sample
    (half the sampling interval).  The search is :func:`_exact_nearest`;
    ties go to the nearer sample.
    """
    n = q_pts.shape[0]
    d2_out = np.full(n, np.inf)
    seg_out = np.full(n, -1, dtype=np.int64)
    if n == 0 or sel.size == 0:
        return d2_out, seg_out
    cand, best_d2, best_seg = _exact_nearest(q_pts, cKDTree(s.pts[sel]), s.s_seg[sel], s.a, s.ab, s.ab2,
                                             tol, h, k0=8, margin=1e-9)
    hit = best_d2 <= tol * tol
    d2_out[cand[hit]] = best_d2[hit]
    seg_out[cand[hit]] = best_seg[hit]
    return d2_out, seg_out


def _nearest_segments(q: _Sampled, s: _Sampled, tol: float, step: float):
    """Nearest segments of ``s`` to the samples of ``q``, within ``tol``.

    Returns ``(d2_any, seg_any, d2_same, seg_same)``, each (q,): squared
    distance to and index of the nearest segment of any kind, and of the
    nearest segment of the sample's own kind; ``inf`` / ``-1`` where none
    is within ``tol``.
    """
    h = 0.5 * step
    everything = np.arange(s.pts.shape[0])
    d2_any, seg_any = _nearest_in(q.pts, s, everything, tol, h)
    d2_same = np.full(q.pts.shape[0], np.inf)
    seg_same = np.full(q.pts.shape[0], -1, dtype=np.int64)
    for k in KIND_NAMES:
        qi = np.flatnonzero(q.s_kind == k)
        if qi.size:
            d2_same[qi], seg_same[qi] = _nearest_in(
                q.pts[qi], s, np.flatnonzero(s.s_kind == k), tol, h
            )
    return d2_any, seg_any, d2_same, seg_same


def _pieces(t: _Sampled, p: _Sampled, covered, seg_near, sel, tol: float):
    """(mean pieces per >= 50 %-covered truth curve or None, number of such curves)."""
    m = covered & sel
    cov_len = np.bincount(t.s_poly[m], weights=t.w[m], minlength=t.n)
    curve_sel = np.zeros(t.n, dtype=bool)
    curve_sel[t.s_poly[sel]] = True
    eligible = curve_sel & (t.poly_len > 0.0) & (cov_len >= 0.5 * t.poly_len)
    n_eligible = int(eligible.sum())
    if n_eligible == 0:
        return None, 0
    m &= eligible[t.s_poly]
    c = t.s_poly[m]
    pp = p.seg_poly[seg_near[m]]
    key, inv = np.unique(c * p.n + pp, return_inverse=True)
    att = np.bincount(inv.reshape(-1), weights=t.w[m], minlength=key.size)
    kc, kp = key // p.n, key % p.n
    counted = att > np.minimum(PIECE_MIN_FACTOR * tol, 0.5 * p.poly_len[kp])
    n_pieces = np.bincount(kc[counted], minlength=t.n)
    return float(np.maximum(n_pieces[eligible], 1).mean()), n_eligible


def _ratio(num: float, den: float):
    return float(num / den) if den > 0.0 else None


def _f1(precision, completeness):
    if precision is None or completeness is None:
        return None
    s = precision + completeness
    return float(2.0 * precision * completeness / s) if s > 0.0 else 0.0


def curve_scores(pred, truth, tol: float, *, step: float | None = None) -> dict:
    """Curve-level scores of predicted feature lines against truth curves.

    Every segment of every polyline (the closing segment of a loop included;
    zero-length segments dropped) is cut into ``ceil(length / step)`` equal
    intervals and sampled at their midpoints, each sample standing for its
    interval's length.  A sample *matches* when the exact point-to-segment
    distance to the other side's nearest segment is ``<= tol``.  Candidate
    segments are those of the nearest samples in a
    :class:`scipy.spatial.cKDTree` (every point of a segment lies within
    ``step / 2`` of one of its samples, so the search widens until no nearer
    segment can be missed, as in :func:`truth_from_segments`).  Lengths are
    thus measured with a midpoint rule at spacing ``step``; distances have no
    sampling error.

    Scores (``None`` where undefined, see below):

    ``completeness``
        Share of the truth length matched by some predicted line (recall).
    ``precision``
        Share of the predicted length matched by some truth curve.
    ``f1``
        Harmonic mean of the two (0.0 when both are 0).
    ``pieces``
        Fragmentation: the mean, over the truth curves at least 50 % matched
        (``n_covered`` of them), of the number of predicted polylines that
        make up the curve.  Each matched truth sample is attributed to the
        polyline of its nearest predicted segment; a predicted polyline
        counts for a curve when the length attributed to it exceeds
        ``min(1.5 * tol, 0.5 * its own length)`` (:data:`PIECE_MIN_FACTOR`),
        so the end of a line of a neighbouring curve, which reaches at most
        about ``tol`` into this one around a shared corner, is not a piece
        of it, while short fragments lying along it are.  A curve counts at
        least 1.  1.0 is perfect.
    ``kind_agreement``
        Share of the matched predicted length whose nearest truth segment
        has the predicted line's kind.

    The top-level numbers ignore kinds (any predicted line near any truth
    curve matches).  ``by_kind[name]`` compares only the predicted and the
    truth curves of one kind.

    Parameters
    ----------
    pred : list of Polyline
        Predicted feature lines.
    truth : list of Polyline
        Truth curves (e.g. from :func:`truth_curves_from_mesh`).
    tol : float
        Distance tolerance, > 0, in the units of the coordinates.
    step : float or None, default=None
        Sample spacing along the curves, > 0; ``None`` means ``tol / 4``.

    Returns
    -------
    scores : dict
        ``completeness``, ``precision``, ``f1``, ``pieces``,
        ``kind_agreement`` (float or None); ``n_covered``, ``n_truth``,
        ``n_pred`` (int; the last two count polylines); ``truth_length``,
        ``pred_length``, ``tol``, ``step`` (float); ``by_kind``: a dict
        from ``"ridge"``, ``"valley"``, ``"boundary"`` (only the kinds with
        at least one predicted or truth polyline) to a dict with
        ``completeness``, ``precision``, ``f1``, ``pieces``, ``n_covered``,
        ``n_truth``, ``n_pred``, ``truth_length``, ``pred_length``.
        ``completeness`` is None when the truth (of that kind) has zero
        length, ``precision`` when the prediction (of that kind) has;
        ``pieces`` when no truth curve is 50 % matched; ``kind_agreement``
        when no predicted length is matched.  An empty prediction gives
        completeness 0.0 against a non-empty truth.

    Raises
    ------
    InvalidParameterError
        If ``tol`` or ``step`` is not a finite number > 0, an item is not a
        :class:`Polyline` with (m, 3) finite points and kind 1, 2 or 3, or
        the sampling would exceed :data:`MAX_SEGMENT_SAMPLES` samples.
    """
    tol = _check_tol(tol)
    step = tol / 4.0 if step is None else _check_positive("step", step)
    t = _Sampled("truth", truth, step)
    p = _Sampled("pred", pred, step)
    tol2 = tol * tol
    td_any, tseg_any, td_same, tseg_same = _nearest_segments(t, p, tol, step)
    pd_any, pseg_any, pd_same, _ = _nearest_segments(p, t, tol, step)
    t_hit, t_hit_same = td_any <= tol2, td_same <= tol2
    p_hit, p_hit_same = pd_any <= tol2, pd_same <= tol2

    completeness = _ratio(t.w[t_hit].sum(), t.total)
    precision = _ratio(p.w[p_hit].sum(), p.total)
    pieces, n_cov = _pieces(t, p, t_hit, tseg_any, np.ones(t.pts.shape[0], bool), tol)
    agree = p_hit.copy()
    agree[p_hit] = t.seg_kind[pseg_any[p_hit]] == p.s_kind[p_hit]
    kind_agreement = _ratio(p.w[agree].sum(), p.w[p_hit].sum())

    by_kind = {}
    for k, name in KIND_NAMES.items():
        nt = int((t.poly_kind == k).sum())
        npr = int((p.poly_kind == k).sum())
        if nt == 0 and npr == 0:
            continue
        ts, ps = t.s_kind == k, p.s_kind == k
        tl = float(t.poly_len[t.poly_kind == k].sum())
        pl = float(p.poly_len[p.poly_kind == k].sum())
        c_k = _ratio(t.w[ts & t_hit_same].sum(), tl)
        p_k = _ratio(p.w[ps & p_hit_same].sum(), pl)
        pc_k, ncov_k = _pieces(t, p, t_hit_same, tseg_same, ts, tol)
        by_kind[name] = {
            "completeness": c_k,
            "precision": p_k,
            "f1": _f1(p_k, c_k),
            "pieces": pc_k,
            "n_covered": ncov_k,
            "n_truth": nt,
            "n_pred": npr,
            "truth_length": tl,
            "pred_length": pl,
        }
    return {
        "completeness": completeness,
        "precision": precision,
        "f1": _f1(precision, completeness),
        "pieces": pieces,
        "n_covered": n_cov,
        "kind_agreement": kind_agreement,
        "n_truth": t.n,
        "n_pred": p.n,
        "truth_length": t.total,
        "pred_length": p.total,
        "tol": tol,
        "step": step,
        "by_kind": by_kind,
    }
