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
from scipy.spatial import cKDTree

from .errors import InvalidParameterError

__all__ = [
    "NONE",
    "RIDGE",
    "VALLEY",
    "BOUNDARY",
    "truth_from_colors",
    "mesh_sharp_edges",
    "truth_from_segments",
    "crease_scores",
    "best_f1",
    "truth_labels_from_mesh",
]

from .detect import BOUNDARY, NONE, RIDGE, VALLEY  # noqa: E402,F401 - the one label convention
from .neighbors import mean_spacing as _mean_spacing  # noqa: E402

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

    # 2. candidates
    r = tol + 0.5 * h
    ds, _ = tree.query(p, k=1, distance_upper_bound=r)
    cand = np.flatnonzero(np.isfinite(ds))
    if cand.size == 0:
        return out

    # 3. exact distances over the k nearest samples, k doubling as needed.
    best_d2 = np.full(cand.size, np.inf)
    best_seg = np.zeros(cand.size, dtype=np.int64)
    todo = np.arange(cand.size)
    k = 16
    while todo.size:
        kk = min(k, total)
        pts = p[cand[todo]]
        dk, ik = tree.query(pts, k=kk, distance_upper_bound=r)
        if kk == 1:
            dk, ik = dk[:, None], ik[:, None]
        valid = np.isfinite(dk)
        ik = np.where(valid, ik, 0)
        sg = seg_of[ik]                                         # (m, kk)
        d2 = _point_segment_dist2(pts[:, None, :], sa[sg], ab[sg], ab2[sg])
        d2 = np.where(valid, d2, np.inf)
        col = np.argmin(d2, axis=1)
        rows = np.arange(todo.size)
        best_d2[todo] = d2[rows, col]
        best_seg[todo] = sg[rows, col]
        if kk >= total:
            break
        # A segment nearer than the best found (and within tol) has a sample
        # within min(best, tol) + h/2; unresolved if the k-th sample is that
        # close (more samples may lie beyond it).
        need = np.minimum(np.sqrt(best_d2[todo]), tol) + 0.5 * h
        unresolved = valid[:, -1] & (dk[:, -1] <= need)
        todo = todo[unresolved]
        k *= 2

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
