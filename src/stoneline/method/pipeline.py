"""The method's stages in order, their parameters and the run's provenance.

One frozen dataclass of parameters per stage group: :class:`DetectParams`
(neighbourhoods -> normals -> weighted centroid projection -> labels ->
boundary points, :func:`detect_cloud`) and :class:`LineParams` (refinement ->
sparse points -> curve growing -> junctions, :func:`lines_from_detection`);
:func:`draw_cloud` runs both on a :class:`~stoneline.cloud.PointCloud`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from stoneline.cloud import PointCloud, check_extent
from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.method import boundary, neighbors, normals
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.score import wcp as detect

#: Stage names, in order, as passed to ``on_stage`` callbacks.
DETECT_STAGES = ("neighbors", "normals", "score", "boundary")
LINE_STAGES = ("refine", "sparse", "grow", "join")
#: The angle criterion looks this many radii far (DESIGN §2.7).
BOUNDARY_REACH = 1.5



@dataclass
class Detection:
    """Result of :func:`detect_points`, aligned with the input points.

    Attributes
    ----------
    labels : (n,) uint8 ndarray
        0 none, 1 ridge, 2 valley, 3 boundary.
    score : (n,) float64 ndarray
        Signed weighted-centroid projection s_i (NaN where undefined).
    normals : (n, 3) float64 ndarray
        Oriented unit normals (NaN where undefined).
    radius : float
    threshold : float
        The threshold xi on |s|.
    info : dict
        Resolved parameters, counts and seconds per stage.
    used : (n,) bool ndarray or None
        From :func:`detect_cloud`: the points the method ran on (finite, and
        the first copy of each duplicate); None = all.
    local_spacing : (n,) float32 ndarray or None
        Distance to the 4th nearest neighbour (a local sampling scale, about
        2.3 mean spacings on an even cloud; NaN where undefined): the splat
        radius of the drawing's depth buffers.
    """

    labels: np.ndarray
    score: np.ndarray
    normals: np.ndarray
    radius: float
    threshold: float
    info: dict = field(default_factory=dict)
    used: np.ndarray | None = None
    local_spacing: np.ndarray | None = None


def _baseline_score(points, nrm, nbh, radius, params: DetectParams, info: dict):
    """A comparison method's score, signed like s_i; whether it is a length; the plain centroid depth.

    The plain centroid projection (Eq. 3 unweighted) gives the sign of an
    unsigned score, and, for a unit-free score, the depth that the
    threshold floor ``min_depth * r`` is applied to: every method then
    leaves a flat surface unlabelled, as the main method does.
    """
    from stoneline.method import score as baselines

    mod = baselines.get(params.method)
    score = np.asarray(mod.score(points, nrm, nbh.idx, nbh.counts, radius), dtype=np.float64)
    plain = None
    if not mod.SIGNED or not mod.LENGTH_UNITS:
        plain = detect.weighted_projection(points, nrm, np.zeros(len(points)), nbh.idx, nbh.counts)
    if not mod.SIGNED:  # a magnitude: the sign (ridge / valley) of the plain centroid projection
        score = np.abs(score) * np.where(plain > 0, 1.0, -1.0)
    info["score_units"] = "length" if mod.LENGTH_UNITS else "ratio"
    return score, bool(mod.LENGTH_UNITS), (None if mod.LENGTH_UNITS else plain)


def neighbour_pass(points: np.ndarray, radius: float, params: DetectParams, *, tree=None):
    """The one neighbour pass of detection: Omega(p) within r, and out to BOUNDARY_REACH r.

    Returns the :class:`~stoneline.method.neighbors.Neighborhoods`, each point's
    distance to its nearest distinct neighbour (NaN if none) and to its 4th
    neighbour (the drawing's splat radius; NaN if none).
    """
    # the angle criterion looks 1.5 r far (16 neighbours leave > 90 deg gaps on
    # ~30 % of randomly sampled interior points; ~30 neighbours on ~1 %)
    nbh = neighbors.radius_neighbors(points, radius, params.width, tree=tree, reach=BOUNDARY_REACH)
    local = nbh.dist[:, min(4, nbh.dist.shape[1] - 1)].copy()
    local[~np.isfinite(local)] = np.nan
    nn = neighbors.nearest_distinct(nbh.dist[:, 1:]) if nbh.dist.shape[1] > 1 else np.full(len(points), np.nan)
    return nbh, nn, local


def unoriented_normals(points: np.ndarray, nbh, params: DetectParams, input_normals=None):
    """PCA normals and neighbourhood centroids; the file's normals instead with ``use_normals``."""
    nrm, centroids, _ = normals.pca_normals(points, nbh.idx, nbh.counts)
    if params.use_normals:
        if input_normals is None:
            raise InvalidInputError("--use-normals was given but the input carries no normals")
        length = np.linalg.norm(input_normals, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            nrm = np.where(length > 0, input_normals / length, np.nan)
    return nrm, centroids


def roughness_terms(points, nrm, centroids, nbh, params: DetectParams) -> dict:
    """Per-point terms whose cloud means set the weights' scales (Eqs. 5, 7, 10).

    "robust": R; "paper": R, r and theta; "none" and the baselines: nothing.
    """
    if params.method != "wcp" or params.weights == "none":
        return {}
    R = detect.roughness(points, nrm, centroids)  # Eq. (5)
    if params.weights == "robust":
        return {"R": R}
    r, theta = detect.neighborhood_stats(points, nrm, R, nbh.idx, nbh.counts)
    return {"R": R, "r": r, "theta": theta}


def weight_scales(params: DetectParams, means: dict) -> dict:
    """mu_r (and mu_theta) from the cloud means of :func:`roughness_terms`."""
    tiny = np.finfo(float).tiny
    if params.method != "wcp" or params.weights == "none":
        return {}
    if params.weights == "robust":
        return {"mu_r": params.mu_r if params.mu_r is not None else means["R"]}
    r_bar, theta_bar = means["r"], means["theta"]
    mu_r = params.mu_r if params.mu_r is not None else r_bar
    # balance rule of "Parameter sensitivity analysis": r_bar/mu_r = theta_bar/mu_theta
    mu_theta = params.mu_theta if params.mu_theta is not None else theta_bar * mu_r / max(r_bar, tiny)
    return {"mu_r": mu_r, "mu_theta": mu_theta}


def feature_score(points, nrm, nbh, terms: dict, scales: dict, params: DetectParams, info: dict):
    """Signed score s_i, whether it is a length, and (unit-free scores) the plain centroid depth."""
    if params.method != "wcp":
        return _baseline_score(points, nrm, nbh, nbh.radius, params, info)
    tiny = np.finfo(float).tiny
    if params.weights == "none":
        log_w = np.zeros(len(points))
    elif params.weights == "robust":
        log_w = -terms["R"] / max(scales["mu_r"], tiny)  # log of Eq. (6) on R_j, up to a constant
    else:
        log_w = detect.log_weights(terms["r"], terms["theta"], scales["mu_r"], max(scales["mu_theta"], tiny))
    return detect.weighted_projection(points, nrm, log_w, nbh.idx, nbh.counts), True, None


def threshold_of(params: DetectParams, radius: float, abs_stats: dict, is_length: bool) -> float:
    """The threshold xi from the statistics of |s| (:func:`abs_score_stats`)."""
    if params.percentile is not None:
        xi = abs_stats["percentile"]
    else:
        n = abs_stats["count"]
        if not n:
            xi = float("nan")
        else:
            mean = abs_stats["sum"] / n
            xi = float(mean + params.sigma * np.sqrt(max(abs_stats["sumsq"] / n - mean * mean, 0.0)))
    if is_length:  # the floor is a depth
        xi = max(xi, params.min_depth * radius)
    return xi


def final_labels(score, depth, gap, xi: float, radius: float, params: DetectParams) -> np.ndarray:
    """Ridge / valley above xi (the floor on the plain depth for unit-free scores), then boundary."""
    labels = detect.labels_above(score, xi)
    if depth is not None:  # a unit-free score: the same floor, on the plain centroid depth
        with np.errstate(invalid="ignore"):
            labels[~(np.abs(depth) >= params.min_depth * radius)] = detect.NONE
    # a crease point stays a crease point; the rest of the border is boundary
    labels[boundary.boundary_mask(gap, params.boundary_angle) & (labels == detect.NONE)] = detect.BOUNDARY
    return labels


def detect_points(
    points: np.ndarray,
    params: DetectParams = DetectParams(),
    *,
    input_normals: np.ndarray | None = None,
    viewpoint: np.ndarray | None = None,
    on_stage=None,
) -> Detection:
    """Label the feature points of a cloud (DESIGN §2 steps 1-7).

    The stages run on the points in :func:`~stoneline.method.neighbors.spatial_order`; the results are
    returned in the order given.  Exact duplicates (found by the neighbour
    pass, so a cloud without any pays nothing) are merged: the method runs
    on the first copy of each, and every copy gets its result (``used``
    marks the copies kept; ``info["merged_duplicates"]`` counts the others).

    Parameters
    ----------
    points : (n, 3) float64 ndarray
        Local (offset-free) coordinates, all finite.
    params : DetectParams
    input_normals : (n, 3) float ndarray, optional
        Used as they are when ``params.use_normals``.
    viewpoint : (3,) float ndarray, optional
        Sensor position; normals are oriented toward it.
    on_stage : callable, optional
        Called with each stage's name (:data:`DETECT_STAGES`) when it starts.

    Returns
    -------
    Detection
    """
    def stage(name):
        if on_stage is not None:
            on_stage(name)
        return time.perf_counter()

    info: dict = {"seconds": {}}
    sec = info["seconds"]
    n = len(points)
    if n < 4:
        raise InvalidInputError(f"cloud has {n} points; at least 4 are needed")
    check_extent(*neighbors.bounds(points))
    t = stage("neighbors")
    order = neighbors.spatial_order(points)
    points = np.ascontiguousarray(points[order], dtype=np.float64)
    tree = neighbors.build_tree(points)
    # the radius depends on the set of points only (its sample is chosen by position), not on their order
    radius = params.radius or neighbors.estimate_radius(points, params.neighbors, tree=tree)
    nbh, nn, local = neighbour_pass(points, radius, params, tree=tree)
    n_dup = int(np.count_nonzero(nbh.dist[:, 1] == 0)) if nbh.dist.shape[1] > 1 else 0
    source = order  # row of the input behind each row worked on
    rep = None
    if n_dup:
        # exact duplicates: keep the first copy (in input order) of each, and start again without the others
        rep = _kept_copies(points, order, nbh.dist[:, 1] == 0)
        kept = np.flatnonzero(rep == np.arange(n))
        points, source = np.ascontiguousarray(points[kept]), order[kept]
        tree = neighbors.build_tree(points)
        radius = params.radius or neighbors.estimate_radius(points, params.neighbors, tree=tree)
        nbh, nn, local = neighbour_pass(points, radius, params, tree=tree)
    del tree
    if input_normals is not None:
        input_normals = input_normals[source]
    sec["neighbors"] = time.perf_counter() - t
    info["mean_neighbors"] = float(nbh.counts.mean())
    info["duplicate_points"] = n_dup
    info["merged_duplicates"] = n - len(source)
    nn = nn[np.isfinite(nn)]
    if not len(nn):
        raise InvalidInputError(f"no point has a distinct neighbour within {BOUNDARY_REACH * radius:.6g}: "
                                "the cloud is one repeated point or far too sparse for this radius")
    info["mean_spacing"] = float(nn.mean())
    info["truncated_neighborhoods"] = nbh.truncated

    t = stage("normals")
    nrm, centroids = unoriented_normals(points, nbh, params, input_normals)
    if params.use_normals:
        info["orientation"] = "input normals"
        info["components"] = None
    else:
        nrm, n_comp = normals.orient_normals(points, nrm, nbh.idx, direction=params.toward, viewpoint=viewpoint)
        info["orientation"] = "viewpoint" if viewpoint is not None else f"seed toward {tuple(float(v) for v in params.toward)}"
        info["components"] = n_comp
    sec["normals"] = time.perf_counter() - t

    t = stage("score")
    terms = roughness_terms(points, nrm, centroids, nbh, params)
    del centroids
    scales = weight_scales(params, {k: float(np.nanmean(v)) for k, v in terms.items()})
    info.update(scales)
    score, is_length, depth = feature_score(points, nrm, nbh, terms, scales, params, info)
    del terms
    xi = threshold_of(params, radius, abs_score_stats(score, params.percentile), is_length)
    sec["score"] = time.perf_counter() - t

    t = stage("boundary")
    gap = boundary.max_angle_gap(points, nrm, nbh.idx, nbh.counts_reach)
    labels = final_labels(score, depth, gap, xi, radius, params)
    sec["boundary"] = time.perf_counter() - t
    info["undefined_normals"] = int(np.count_nonzero(~np.isfinite(nrm[:, 0])))
    # back to the input's order; a merged copy gets the result of the copy kept
    back = np.empty(n, dtype=np.int64)
    used = None
    if rep is None:
        back[order] = np.arange(n)
    else:
        pos = np.full(n, -1, dtype=np.int64)
        pos[kept] = np.arange(len(kept))
        back[order] = pos[rep]
        used = np.zeros(n, dtype=bool)
        used[source] = True
    return Detection(labels=labels[back], score=score[back], normals=nrm[back], radius=float(radius), threshold=xi,
                     info=info, local_spacing=local[back], used=used)


def _kept_copies(points: np.ndarray, order: np.ndarray, dup: np.ndarray) -> np.ndarray:
    """For every row, the row of the copy kept: of exact duplicates, the one first in the input.

    ``dup`` marks the rows that have a copy (found by the neighbour pass);
    only they are sorted.  ``order`` gives each row's position in the input.
    """
    rep = np.arange(len(points))
    D = np.flatnonzero(dup)
    if len(D):
        sub = points[D]
        o = np.lexsort((order[D], sub[:, 2], sub[:, 1], sub[:, 0]))  # by coordinates, then input position
        srt = sub[o]
        new = np.r_[True, np.any(srt[1:] != srt[:-1], axis=1)]
        rep[D[o]] = D[o][new][np.cumsum(new) - 1]
    return rep


def abs_score_stats(score: np.ndarray, percentile: float | None = None) -> dict:
    """Mergeable statistics of |s| over finite scores: count, sum, sum of squares (and the percentile)."""
    D = np.abs(score[np.isfinite(score)])
    out = {"count": int(len(D)), "sum": float(D.sum()), "sumsq": float(np.dot(D, D))}
    if percentile is not None:
        out["percentile"] = float(np.percentile(D, percentile)) if len(D) else float("nan")
    return out


def _first_copies(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of the first copy of each distinct point, and each point's index among them."""
    order = np.lexsort(xyz.T[::-1])
    s = xyz[order]
    new = np.r_[True, np.any(s[1:] != s[:-1], axis=1)]
    group = np.cumsum(new) - 1
    first_sorted = order[new]
    # first copy by position in the input (stable sort keeps equal rows in input order)
    rank = np.argsort(first_sorted, kind="stable")
    inverse = np.empty(len(xyz), dtype=np.int64)
    inverse[order] = np.argsort(rank)[group]
    return first_sorted[rank], inverse


def detect_cloud(cloud: PointCloud, params: DetectParams = DetectParams(), *, on_stage=None) -> Detection:
    """:func:`detect_points` on a cloud, dropping non-finite points and merging exact duplicates.

    The result stays aligned with the cloud: dropped points get label 0,
    score and normal NaN (their count is ``info["dropped_nonfinite"]``);
    every copy of a duplicated point gets the result of its first copy
    (:func:`detect_points` merges them; ``info["merged_duplicates"]``).
    """
    xyz = cloud.xyz
    finite = np.flatnonzero(np.isfinite(xyz).all(axis=1))
    n_bad = len(xyz) - len(finite)
    if n_bad and not len(finite):
        raise InvalidInputError(f"no point has finite coordinates (all {n_bad} are NaN or infinite)")
    normals = cloud.normals
    sel = finite if n_bad else slice(None)
    det = detect_points(xyz[sel], params, input_normals=None if normals is None else normals[sel],
                        viewpoint=cloud.viewpoint, on_stage=on_stage)
    if n_bad:
        labels = np.zeros(len(xyz), np.uint8)
        labels[finite] = det.labels
        score = np.full(len(xyz), np.nan)
        score[finite] = det.score
        nrm = np.full((len(xyz), 3), np.nan)
        nrm[finite] = det.normals
        local = np.full(len(xyz), np.nan, dtype=np.float32)
        local[finite] = det.local_spacing
        used = np.zeros(len(xyz), dtype=bool)
        used[finite] = True if det.used is None else det.used
        det = replace(det, labels=labels, score=score, normals=nrm, used=used, local_spacing=local)
    det.info["dropped_nonfinite"] = int(n_bad)
    det.info["params"] = asdict(params)
    return det


# ---------------------------------------------------------------- feature lines



@dataclass
class Lines:
    """Result of :func:`lines_from_detection`.

    Attributes
    ----------
    polylines : list of Polyline
        In the coordinates of the points given (local, offset-free).
    refined : (n, 3) float64 ndarray
        The points after refinement (ridge, valley and, with
        ``refine_boundary``, boundary rows moved).
    sparse : dict of int to (m, 3) float64 ndarray
        Sparse points per kind.
    info : dict
        Counts, radii and seconds per stage.
    """

    polylines: list
    refined: np.ndarray
    sparse: dict
    info: dict = field(default_factory=dict)


def refined_points(points, labels, radius: float, params: LineParams, info: dict) -> np.ndarray:
    """Refinement (Eqs. 13-14) of the ridge, valley (and boundary) points."""
    from stoneline.method import refine

    kinds = (detect.RIDGE, detect.VALLEY) + ((detect.BOUNDARY,) if params.refine_boundary else ())
    stats: dict = {}
    refined = refine.refine_labels(points, labels, params.refine_radius * radius, params.refine_iterations,
                                   kinds=kinds, stats=stats)
    info["refine_truncated"] = info.get("refine_truncated", 0) + stats.get("truncated", 0)
    info["refine_radius"] = params.refine_radius * radius
    return refined


def sparse_points(refined, labels, spacing: float, params: LineParams, info: dict) -> dict:
    """The sparse points of each kind: voxel means of its refined points."""
    from stoneline.method import curves

    voxel = params.voxel * spacing
    info["voxel"] = voxel
    return {kind: curves.voxel_downsample(refined[labels == kind], voxel)[0]
            for kind in (detect.RIDGE, detect.VALLEY, detect.BOUNDARY)}


def grow_lines(sparse: dict, spacing: float, params: LineParams, info: dict) -> list:
    """Curve growing on the sparse points of each kind; closed where growth came back to its seed."""
    from stoneline.method import curves

    R = params.growth_n * spacing  # Eq. (17), d-bar = the cloud's mean point spacing
    lines, grown = [], []
    for kind, pts in sparse.items():
        if len(pts) < 2:
            continue
        grown.append(kind)
        chains, closed = curves.grow_curves(pts, R, tau=params.tau, grow_angle=params.grow_angle,
                                            absorb=params.absorb)
        lines.extend(curves.Polyline(pts[c], kind, bool(z) and len(c) >= 3) for c, z in zip(chains, closed))
    info["growth_radius"] = {detect.LABEL_NAMES[k]: R for k in grown}
    return lines


def finish_lines(lines: list, spacing: float, params: LineParams, info: dict) -> list:
    """End linking (per kind), pruning, smoothing, simplification and the crease-boundary junctions."""
    from stoneline.method import curves

    R = params.growth_n * spacing
    if params.link_gap > 0:
        kinds = sorted({pl.kind for pl in lines})
        lines = [pl for k in kinds for pl in curves.link_ends([q for q in lines if q.kind == k],
                                                                params.link_gap * R, params.link_angle, tangent_span=R)]
    if params.min_length > 0:  # before the junctions, so a joined end cannot lengthen a fragment past it
        lines = [pl for pl in lines if pl.length() >= params.min_length * R]
    if params.smooth > 0:
        lines = [curves.Polyline(curves.smooth_polyline(pl.points, params.smooth, pl.closed), pl.kind, pl.closed)
                 for pl in lines]
    if params.simplify > 0:
        lines = [curves.simplified(pl, params.simplify * spacing) for pl in lines]
    info["junctions"] = 0
    if params.junction > 0 and any(pl.kind == detect.BOUNDARY for pl in lines):
        # last, so that the joined end sits exactly on a vertex of the final boundary line
        before = sum(len(pl.points) for pl in lines)
        lines = curves.join_to_boundary(lines, params.junction * R)
        info["junctions"] = sum(len(pl.points) for pl in lines) - before  # ends joined to a boundary
    info["lines"] = {detect.LABEL_NAMES[k]: sum(1 for pl in lines if pl.kind == k)
                     for k in (detect.RIDGE, detect.VALLEY, detect.BOUNDARY)}
    return lines


def lines_from_detection(points: np.ndarray, labels: np.ndarray, radius: float, spacing: float, params: LineParams = LineParams(), *, on_stage=None) -> Lines:
    """Feature lines from labelled points (DESIGN §2 steps 8-11).

    Parameters
    ----------
    points : (n, 3) float64 ndarray
        Local coordinates.
    labels : (n,) uint8 ndarray
    radius : float
        Detection radius r.
    spacing : float
        Mean point spacing of the cloud.
    params : LineParams
    on_stage : callable, optional
        Called with each stage's name (:data:`LINE_STAGES`) when it starts.

    Returns
    -------
    Lines
    """
    points = np.asarray(points, dtype=np.float64)
    labels = np.asarray(labels)
    if points.ndim != 2 or points.shape[1:] != (3,) or labels.shape != (len(points),):
        raise InvalidParameterError(f"lines_from_detection: expected (n, 3) points and (n,) labels, "
                                    f"got {points.shape} and {labels.shape}")
    if not np.isfinite(points).all():
        raise InvalidParameterError("lines_from_detection: points must be finite")
    for name, v in (("radius", radius), ("spacing", spacing)):
        if not (np.isfinite(v) and v > 0):
            raise InvalidParameterError(f"lines_from_detection: {name} must be > 0, got {v!r}")
    info: dict = {"seconds": {}}
    sec = info["seconds"]

    def stage(name):
        if on_stage is not None:
            on_stage(name)
        return time.perf_counter()

    t = stage("refine")
    refined = refined_points(points, labels, radius, params, info)
    sec["refine"] = time.perf_counter() - t

    t = stage("sparse")
    sparse = sparse_points(refined, labels, spacing, params, info)
    sec["sparse"] = time.perf_counter() - t

    t = stage("grow")
    lines = grow_lines(sparse, spacing, params, info)
    sec["grow"] = time.perf_counter() - t

    t = stage("join")
    lines = finish_lines(lines, spacing, params, info)
    sec["join"] = time.perf_counter() - t
    info["sparse_points"] = {detect.LABEL_NAMES[k]: int(len(v)) for k, v in sparse.items()}
    return Lines(polylines=lines, refined=refined, sparse=sparse, info=info)


@dataclass
class Drawing3D:
    """Result of :func:`draw_cloud`: the detection and the 3D feature lines.

    ``lines.polylines`` are in the cloud's local coordinates;
    :meth:`global_polylines` gives them in the input's.
    """

    detection: Detection
    lines: Lines
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def global_polylines(self) -> list:
        """The polylines in the input's coordinates (local + the cloud's offset)."""
        from stoneline.method.curves import Polyline

        return [Polyline(pl.points + self.offset, pl.kind, pl.closed) for pl in self.lines.polylines]


def draw_cloud(cloud: PointCloud, detect_params: DetectParams = DetectParams(),
               line_params: LineParams = LineParams(), *, on_stage=None) -> Drawing3D:
    """The whole method on a cloud: :func:`detect_cloud`, then :func:`lines_from_detection`."""
    det = detect_cloud(cloud, detect_params, on_stage=on_stage)
    xyz, labels = cloud.xyz, det.labels
    if det.used is not None:  # without the non-finite points and the extra copies of duplicates
        xyz, labels = xyz[det.used], labels[det.used]
    lines = lines_from_detection(xyz, labels, det.radius, det.info["mean_spacing"], line_params,
                                 on_stage=on_stage)
    lines.info["params"] = asdict(line_params)
    return Drawing3D(detection=det, lines=lines, offset=np.asarray(cloud.offset, dtype=np.float64))
