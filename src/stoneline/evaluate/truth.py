"""Ground truth: per-point labels and feature curves, from meshes, colours and segments, and from files.

A truth is a mesh (its sharp edges, dihedral > 30 deg, convex = ridge,
concave = valley), a cloud with a ``label`` property (1 ridge, 2 valley) or
the PCEDNet ground-truth colour code (same points, same order), or, for
lines, a lines PLY (an ``edge`` element).  The functions up to
:func:`truth_curves_from_mesh` are pure kernels (arrays in, arrays out); the
``load_*`` functions read the files.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from stoneline.cloud import PointCloud
from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.evaluate._checks import as_1d, as_points, check_angle, check_same_length, check_tol, rows_of_three
from stoneline.evaluate._nearest import MAX_SEGMENT_SAMPLES, exact_nearest
from stoneline.geometry.chains import chain_edges
from stoneline.geometry.lines import Polyline
from stoneline.labels import RIDGE, VALLEY
from stoneline.method.neighbors import mean_spacing as _mean_spacing

__all__ = [
    "DEFAULT_CORNER_DEG",
    "DEFAULT_TOL_FACTOR",
    "cloud_truth",
    "load_truth",
    "load_truth_curves",
    "mean_spacing",
    "mesh_sharp_edges",
    "truth_curves_from_mesh",
    "truth_from_colors",
    "truth_from_segments",
    "truth_labels_from_mesh",
]


#: Default ``tol`` of :func:`truth_labels_from_mesh`, in units of the mean
#: nearest-neighbour spacing of the points.
DEFAULT_TOL_FACTOR = 1.5


#: Default ``corner_deg`` of :func:`truth_curves_from_mesh`: a chain of sharp
#: edges that turns by more than this at a vertex is split there.
DEFAULT_CORNER_DEG = 60.0


# --------------------------------------------------------------------------
# per-point truth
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
    c = rows_of_three("colors", colors)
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
    ang = check_angle(angle_deg)
    v = as_points("vertices", vertices)
    f = _check_faces(faces, v.shape[0])
    empty = (np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.uint8))
    if f.shape[0] == 0:
        return empty
    n, good_face = _face_normals(v, f)
    pairs = _two_face_edges(f, good_face)
    if pairs is None:
        return empty
    edges, ha, hb, a, o, fi = pairs
    na = n[fi[ha]]
    nb = n[fi[hb]]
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


def _check_faces(faces, nv: int) -> np.ndarray:
    """``faces`` as an (f, 3) int64 array of vertex indices in [0, nv), or InvalidParameterError."""
    f = rows_of_three("faces", faces, rows="f")
    if f.size and not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.equal(np.mod(f, 1), 0)):
            raise InvalidParameterError("faces: expected integer vertex indices")
    f = f.astype(np.int64, copy=False)
    if f.size and (f.min() < 0 or f.max() >= nv):
        raise InvalidParameterError(
            f"faces: vertex indices must lie in [0, {nv}), "
            f"found range [{int(f.min())}, {int(f.max())}]"
        )
    return f


def _face_normals(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (f, 3) of the faces (right-hand rule) and which faces have a non-zero area (f,)."""
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    nlen = np.linalg.norm(n, axis=1)
    scale = np.abs(v).max() if v.size else 1.0
    good_face = nlen > 1e-14 * max(scale, 1e-300) ** 2
    return n / np.where(good_face, nlen, 1.0)[:, None], good_face


def _two_face_edges(f: np.ndarray, good_face: np.ndarray):
    """The edges shared by exactly two distinct faces of non-zero area, or None when there is none.

    Returns ``(edges, ha, hb, a, o, fi)``: the edges ((e, 2), each row sorted,
    rows in lexicographic order), the two half-edges of each (indices into
    the half-edge arrays) and, per half-edge ``a -> b``, its first vertex
    ``a``, the opposite vertex ``o`` of its face and that face ``fi``.
    """
    # Half-edges: (a -> b) in face fi, with opposite vertex o.
    a = f.reshape(-1)                                  # f0 f1 f2 per face
    b = f[:, [1, 2, 0]].reshape(-1)
    o = f[:, [2, 0, 1]].reshape(-1)
    fi = np.repeat(np.arange(f.shape[0], dtype=np.int64), 3)
    keep = (a != b) & good_face[fi]
    a, b, o, fi = a[keep], b[keep], o[keep], fi[keep]
    if a.size == 0:
        return None
    key = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    uniq, inv, counts = np.unique(
        key, axis=0, return_inverse=True, return_counts=True
    )
    inv = inv.reshape(-1)
    # Group half-edges by undirected edge: manifold interior edges have 2.
    order = np.argsort(inv, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    two = counts == 2
    if not two.any():
        return None
    ha = order[starts[two]]          # first half-edge of each 2-face edge
    hb = order[starts[two] + 1]      # second half-edge
    distinct = fi[ha] != fi[hb]
    return uniq[two][distinct], ha[distinct], hb[distinct], a, o, fi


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
    tol = check_tol(tol)
    p = as_points("points", points)
    sa, sb, sk = _check_segments(seg_a, seg_b, seg_kind)
    out = np.zeros(p.shape[0], dtype=np.uint8)
    if p.shape[0] == 0 or sa.shape[0] == 0:
        return out
    # 1. samples
    h = tol / 4.0
    ab = sb - sa
    ab2 = np.einsum("ij,ij->i", ab, ab)
    samples, seg_of = _segment_samples(sa, ab, np.sqrt(ab2), h, tol)
    tree = cKDTree(samples)

    # 2.-3. exact nearest segment of every point within tol
    cand, best_d2, best_seg = exact_nearest(p, tree, seg_of, sa, ab, ab2, tol, 0.5 * h, k0=16)
    if cand.size == 0:
        return out

    hit = best_d2 <= tol * tol
    out[cand[hit]] = sk[best_seg[hit]]
    return out


def _check_segments(seg_a, seg_b, seg_kind) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segments' ends ((e, 3) float64 each) and kinds ((e,) uint8), or InvalidParameterError."""
    sa = as_points("seg_a", seg_a)
    sb = as_points("seg_b", seg_b)
    check_same_length("seg_a", sa, "seg_b", sb)
    sk = as_1d("seg_kind", seg_kind)
    check_same_length("seg_a", sa, "seg_kind", sk)
    if sk.size and (
        not np.issubdtype(sk.dtype, np.integer) and sk.dtype != np.bool_
    ):
        raise InvalidParameterError(
            f"seg_kind: expected integer labels, got dtype {sk.dtype}"
        )
    if sk.size and (sk.min() < 0 or sk.max() > 255):
        raise InvalidParameterError("seg_kind: labels must lie in 0..255")
    return sa, sb, sk.astype(np.uint8)


def _segment_samples(sa: np.ndarray, ab: np.ndarray, length: np.ndarray, h: float, tol: float):
    """Samples every ``h`` at most along each segment ``sa + t ab``, ends included, and the segment of each."""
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
    return sa[seg_of] + t[:, None] * ab[seg_of], seg_of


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
    p = as_points("points", points)
    edges, kind = mesh_sharp_edges(vertices, faces, angle_deg)
    if tol is None:
        if p.shape[0] == 0:
            return np.zeros(0, dtype=np.uint8)
        tol = DEFAULT_TOL_FACTOR * mean_spacing(p)
    tol = check_tol(tol)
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
    p = as_points("points", points)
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
# truth curves
# --------------------------------------------------------------------------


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
    v = as_points("vertices", vertices)
    return _chain_edges(v, edges, kind, None if corner_deg is None else cd)


def _chain_edges(v, edges, kind, corner_deg) -> list[Polyline]:
    """Chain edges ((e, 2) sorted, unique) of kinds (e,) into Polylines.

    The rules and the order are those of :func:`truth_curves_from_mesh`.
    """
    if edges.shape[0] == 0:
        return []
    stop = ~_passes(v, edges, kind, corner_deg)
    chains = chain_edges(edges[:, 0], edges[:, 1], kind.astype(np.int64), v.shape[0], stop=stop, directed=False)
    chains.sort(key=lambda c: (int(c[0][0]), int(c[0][1])))
    return [Polyline(points=v[idx].copy(), kind=k, closed=loop) for idx, loop, k in chains]


def _passes(v, edges, kind, corner_deg) -> np.ndarray:
    """(nv,) bool: the vertices a chain passes through (two edges, one kind, a turn of at most ``corner_deg``)."""
    nv = v.shape[0]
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
    return passes


# --------------------------------------------------------------------------
# from files
# --------------------------------------------------------------------------


def cloud_truth(cloud: PointCloud) -> np.ndarray | None:
    """The per-point truth a labelled cloud carries, or None when it carries none.

    Parameters
    ----------
    cloud : PointCloud
        A cloud read from a truth file.

    Returns
    -------
    truth : (n,) uint8 ndarray or None
        Its ``label`` property, else the labels of its PCEDNet ground-truth
        colours, else None.
    """
    if "label" in cloud.fields:
        return np.asarray(cloud.fields["label"]).astype(np.uint8)
    if cloud.colors is not None:
        return truth_from_colors(cloud.colors)
    return None


def load_truth(path: Path, points: np.ndarray) -> np.ndarray:
    """Per-point truth for ``points`` ((n, 3) global coordinates) from ``path``.

    A PLY with a ``label`` property or the ground-truth colour code of the
    PCEDNet data (same points, same order); or a mesh, whose sharp edges
    (dihedral > 30 deg, convex = ridge, concave = valley) give the truth.
    """
    from stoneline.io import read_cloud

    truth = read_cloud(path)
    if truth.faces is not None and len(truth.faces):
        return truth_labels_from_mesh(points, truth.global_xyz(), truth.faces)
    if len(truth) != len(points):
        raise InvalidInputError(f"{path.name}: {len(truth)} points, but the features have {len(points)}")
    labels = cloud_truth(truth)
    if labels is None:
        raise InvalidInputError(f"{path.name}: no labels, colours or faces to take the truth from")
    return labels


def load_truth_curves(path: Path) -> list:
    """Truth curves from a lines PLY, or from a mesh's sharp edges (dihedral > 30 deg)."""
    from stoneline.io import read_cloud, read_lines_ply
    from stoneline.io.ply import ply_has_edges

    if ply_has_edges(path):
        return read_lines_ply(path)
    mesh = read_cloud(path)
    if mesh.faces is None or not len(mesh.faces):
        raise InvalidInputError(f"{path.name}: neither a lines PLY (edge element) nor a mesh with faces")
    return truth_curves_from_mesh(mesh.global_xyz(), mesh.faces)
