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

from . import boundary, detect, neighbors, normals
from .cloud import PointCloud, check_extent
from .errors import InvalidInputError, InvalidParameterError

WEIGHTINGS = ("robust", "paper", "none")
#: Stage names, in order, as passed to ``on_stage`` callbacks.
DETECT_STAGES = ("neighbors", "normals", "score", "boundary")
LINE_STAGES = ("refine", "sparse", "grow", "join")
#: The angle criterion looks this many radii far (DESIGN §2.7).
BOUNDARY_REACH = 1.5


def is_whole(value) -> bool:
    """Whether ``value`` is an integer (Python or numpy), and not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclass(frozen=True)
class DetectParams:
    """Parameters of feature-point detection (DESIGN §2 steps 1-7).

    Parameters
    ----------
    neighbors : int, default=16
        Expected neighbour count the automatic radius aims at (the paper's best).
    radius : float or None, default=None
        Neighbourhood radius r in the input's units; None = automatic.
    max_neighbors : int or None, default=None
        Width of the neighbour arrays; None = 2 x ``neighbors``.
    weights : {"robust", "paper", "none"}, default="robust"
        How the centroid is weighted (see docs/accuracy.md for the measurements):
        "robust": each neighbour j weighted by the roughness weight of Eq. (6)
        (sign as its text demands) of its own roughness, W_j = exp(-R_j/mu_r);
        "paper": W_j = 1/(W_r,j W_n,j) of Eqs. (6)-(11) (DESIGN §2.5);
        "none": the plain centroid of Eq. (3).
    mu_r, mu_theta : float or None, default=None
        Scale factors of the weights in the input's units; None = unit-free:
        mu_r = the cloud's mean roughness (mean R for "robust", mean r for
        "paper"), mu_theta from the paper's balance rule r/mu_r = theta/mu_theta.
    percentile : float or None, default=None
        Threshold xi = this percentile of |s| (the paper: 80).  None = the
        automatic rule xi = mean(|s|) + ``sigma`` std(|s|).
    sigma : float, default=1.5
        Multiplier of the automatic threshold rule.
    min_depth : float, default=0.03
        Floor of the threshold as a fraction of r: xi >= min_depth * r, so a
        smooth or flat cloud gets no feature points from a relative rule
        (|s|/r ~ 0.42 sin(psi/2) at a crease of turning angle psi: 0.03 ~ 8 deg).
    boundary_angle : float, default=90.0
        Angle criterion epsilon in degrees (DESIGN §2.7).
    use_normals : bool, default=False
        Trust the normals the file carries instead of estimating them.
    toward : tuple of 3 floats, default=(0, 0, 1)
        Orientation seed direction when the file records no viewpoint.
    method : {"wcp", "curvature", "ssi", "pfr-lsv", "std"}, default="wcp"
        The feature score: "wcp" is the paper's weighted centroid projection;
        the others are its comparison methods (:mod:`stoneline.baselines`),
        with the same radius, threshold rule and boundary test.
    """

    neighbors: int = 16
    radius: float | None = None
    max_neighbors: int | None = None
    weights: str = "robust"
    mu_r: float | None = None
    mu_theta: float | None = None
    percentile: float | None = None
    sigma: float = 1.5
    min_depth: float = 0.03
    boundary_angle: float = 90.0
    use_normals: bool = False
    toward: tuple = (0.0, 0.0, 1.0)
    method: str = "wcp"

    def __post_init__(self) -> None:
        def bad(option: str, expected: str, value) -> InvalidParameterError:
            return InvalidParameterError(f"--{option} must be {expected}, got {value!r}")

        if not is_whole(self.neighbors) or self.neighbors < 3:
            raise bad("neighbors", "an integer >= 3", self.neighbors)
        if self.radius is not None and not (np.isfinite(self.radius) and self.radius > 0):
            raise bad("radius", "a positive number", self.radius)
        if self.max_neighbors is not None and self.max_neighbors < 3:
            raise bad("max-neighbors", "an integer >= 3", self.max_neighbors)
        if self.weights not in WEIGHTINGS:
            raise bad("weights", "one of " + ", ".join(WEIGHTINGS), self.weights)
        from .baselines import METHODS

        if self.method not in METHODS:
            raise bad("method", "one of " + ", ".join(METHODS), self.method)
        for name in ("mu_r", "mu_theta"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise bad(name.replace("_", "-"), "a positive number", v)
        if self.percentile is not None and not 0.0 < self.percentile < 100.0:
            raise bad("percentile", "in (0, 100)", self.percentile)
        if not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise bad("sigma", "a number >= 0", self.sigma)
        if not (np.isfinite(self.min_depth) and self.min_depth >= 0):
            raise bad("min-depth", "a number >= 0", self.min_depth)
        if not 0.0 < self.boundary_angle <= 180.0:
            raise bad("boundary-angle", "in (0, 180] degrees", self.boundary_angle)
        t = np.asarray(self.toward, dtype=float)
        if t.shape != (3,) or not np.isfinite(t).all() or not np.linalg.norm(t) > 0:
            raise bad("toward", "a non-zero direction x,y,z", self.toward)

    @property
    def width(self) -> int:
        """Width of the neighbour arrays."""
        return self.max_neighbors or 2 * self.neighbors


#: The paper's exact configuration (Methods and "Parameter sensitivity
#: analysis"): 16 neighbours, the 80th percentile, the weighted centroid of
#: Eqs. (6)-(12), mu_r = 1e-3 in the data's units.  The boundary angle stays
#: 90 deg: the paper's 20 deg flags every point (DESIGN §2.7).
PRESETS = {
    "default": DetectParams(),
    "paper": DetectParams(neighbors=16, percentile=80.0, weights="paper", mu_r=1e-3, min_depth=0.0),
}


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
    from . import baselines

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

    Returns the :class:`~stoneline.neighbors.Neighborhoods`, each point's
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

    The stages run on the points in :func:`~stoneline.neighbors.spatial_order`; the results are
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


@dataclass(frozen=True)
class LineParams:
    """Parameters of the feature-line stages (DESIGN §2 steps 8-11).

    Lengths are relative, so a drawing does not change with the units.

    Parameters
    ----------
    refine_iterations : int, default=4
        η of the refinement (the paper: 3 to 5).
    refine_radius : float, default=2.0
        r'_1 as a multiple of the detection radius r; halved every iteration.
    voxel : float, default=1.0
        Voxel edge of the sparse points as a multiple of the cloud's mean
        point spacing.
    growth_n : float, default=3.0
        R = n · d̄ (Eq. 17), d̄ the mean nearest-neighbour distance of the
        cloud.  (Measured on the sparse points of a class instead, d̄ grows
        where the class is only scattered false positives, and R with it:
        they then join into long stray lines.)
    tau : float, default=15.0
        Seed angle τ in degrees (the paper: 10 to 20).
    grow_angle : float, default=90.0
        Largest angle between a growth step and the end's principal line, in
        degrees; 90 = unbounded, as in the paper.
    absorb : float, default=0.5
        Unused sparse points within this multiple of R of a finished line
        are taken as part of it (0 = off, as in the paper).
    link_gap : float, default=5.0
        Ends of the same kind within this multiple of R that continue each
        other are joined; a line whose ends meet is closed (0 = off).
    link_angle : float, default=30.0
        Largest angle, in degrees, between an end's tangent and the gap.
    junction : float, default=1.0
        Ridge and valley ends are joined to the nearest boundary-line point
        within this multiple of R (the paper's junctions; 0 = off).
    smooth : int, default=2
        Laplacian smoothing iterations per line, end points kept (0 = off).
    min_length : float, default=4.0
        Lines shorter than this multiple of R are dropped (0 = keep all).
    refine_boundary : bool, default=True
        Refine the boundary points too, like the creases (the paper refines
        only ridges and valleys; its unrefined boundary band grows ragged,
        broken lines).
    simplify : float, default=0.1
        Vertices within this multiple of the mean spacing of the simplified
        line are dropped (Ramer-Douglas-Peucker; 0 = keep every vertex).
    """

    refine_iterations: int = 4
    refine_radius: float = 2.0
    voxel: float = 1.0
    growth_n: float = 3.0
    tau: float = 15.0
    grow_angle: float = 90.0
    absorb: float = 0.5
    link_gap: float = 5.0
    link_angle: float = 30.0
    junction: float = 1.0
    smooth: int = 2
    min_length: float = 4.0
    refine_boundary: bool = True
    simplify: float = 0.1

    def __post_init__(self):
        def bad(opt, expected, got):
            return InvalidParameterError(f"--{opt} must be {expected}, got {got!r}")

        from .refine import MAX_ITERATIONS

        if not (is_whole(self.refine_iterations) and 1 <= self.refine_iterations <= MAX_ITERATIONS):
            raise bad("refine-iterations", f"an integer in [1, {MAX_ITERATIONS}]", self.refine_iterations)
        if not (is_whole(self.smooth) and 0 <= self.smooth <= 1000):
            raise bad("smooth", "an integer in [0, 1000]", self.smooth)
        for name in ("refine_radius", "voxel", "growth_n", "tau", "grow_angle", "absorb", "link_gap", "link_angle",
                     "junction", "min_length", "simplify"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise bad(name.replace("_", "-"), "a number", v)
        if self.absorb > 1:
            raise bad("absorb", "in [0, 1] (a multiple of R)", self.absorb)
        for opt, v in (("refine-radius", self.refine_radius), ("voxel", self.voxel), ("growth-n", self.growth_n)):
            if not (np.isfinite(v) and v > 0):
                raise bad(opt, "a number > 0", v)
        for opt, v in (("absorb", self.absorb), ("link-gap", self.link_gap), ("junction", self.junction),
                       ("min-length", self.min_length), ("simplify", self.simplify)):
            if not (np.isfinite(v) and v >= 0):
                raise bad(opt, "a number >= 0", v)
        for opt, v in (("tau", self.tau), ("grow-angle", self.grow_angle), ("link-angle", self.link_angle)):
            if not (np.isfinite(v) and 0 < v <= 90):
                raise bad(opt, "in (0, 90] degrees", v)


#: Line stages as the paper describes them: no absorption, linking,
#: smoothing or pruning; junctions kept (the paper's own addition).
LINE_PRESETS = {
    "default": LineParams(),
    "paper": LineParams(absorb=0.0, link_gap=0.0, smooth=0, min_length=0.0, refine_boundary=False, simplify=0.0),
}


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
    from . import refine

    kinds = (detect.RIDGE, detect.VALLEY) + ((detect.BOUNDARY,) if params.refine_boundary else ())
    stats: dict = {}
    refined = refine.refine_labels(points, labels, params.refine_radius * radius, params.refine_iterations,
                                   kinds=kinds, stats=stats)
    info["refine_truncated"] = info.get("refine_truncated", 0) + stats.get("truncated", 0)
    info["refine_radius"] = params.refine_radius * radius
    return refined


def sparse_points(refined, labels, spacing: float, params: LineParams, info: dict) -> dict:
    """The sparse points of each kind: voxel means of its refined points."""
    from . import curves

    voxel = params.voxel * spacing
    info["voxel"] = voxel
    return {kind: curves.voxel_downsample(refined[labels == kind], voxel)[0]
            for kind in (detect.RIDGE, detect.VALLEY, detect.BOUNDARY)}


def grow_lines(sparse: dict, spacing: float, params: LineParams, info: dict) -> list:
    """Curve growing on the sparse points of each kind; closed where growth came back to its seed."""
    from . import curves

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
    from . import curves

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
        from .curves import Polyline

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


# ---------------------------------------------------------------- the 2D drawing


@dataclass(frozen=True)
class DrawingParams:
    """Parameters of the published drawing (DESIGN §3).

    Parameters
    ----------
    views : tuple of str, default=("front", "left")
        Standard views, laid out in first-angle projection.
    up, front : str or None, default=None
        Axes like ``z`` or ``-y`` in the input's coordinates.  None: up is +z
        for scans and, for meshes, the file axis closest to the longest
        principal axis; front is the horizontal side with the largest
        silhouette (see :func:`stoneline.drawing.views.object_frame`).
    units : {"mm", "cm", "m"} or None, default=None
        The input's unit; None = guessed from the extent (and warned about).
    scale : float or None, default=None
        N of 1:N; None = the largest standard scale that fits the paper.
    paper : {"A4", "A3", "A2", "fit"}, default="A4"
    weights : tuple of (layer, mm) pairs, default=()
        Printed line widths overriding the defaults (outline 0.35, ridge
        0.25, valley 0.18, boundary 0.25, hidden 0.18 mm).
    """

    views: tuple = ("front", "left")
    up: str | None = None
    front: str | None = None
    units: str | None = None
    scale: float | None = None
    paper: str = "A4"
    weights: tuple = ()

    def __post_init__(self):
        from .drawing.layout import PAPERS, UNITS_MM
        from .drawing.sheet import DEFAULT_WEIGHTS
        from .drawing.views import VIEW_NAMES, parse_axis

        if not self.views or any(v not in VIEW_NAMES for v in self.views) or len(set(self.views)) != len(self.views):
            raise InvalidParameterError(f"--views must be distinct names of {', '.join(VIEW_NAMES)}, got {self.views!r}")
        up = parse_axis(self.up, "--up") if self.up is not None else None
        fr = parse_axis(self.front, "--front") if self.front is not None else None
        if up is not None and fr is not None and abs(float(up @ fr)) > 0.5:
            raise InvalidParameterError(f"--front {self.front} must not be parallel to --up {self.up}")
        if self.units is not None and self.units not in UNITS_MM:
            raise InvalidParameterError(f"--units must be one of mm, cm, m, got {self.units!r}")
        if self.scale is not None and not (np.isfinite(self.scale) and self.scale > 0):
            raise InvalidParameterError(f"--scale must be positive, got {self.scale!r}")
        if self.paper not in PAPERS and self.paper != "fit":
            raise InvalidParameterError(f"--paper must be one of {', '.join(PAPERS)}, fit, got {self.paper!r}")
        for layer, mm in self.weights:
            if layer not in DEFAULT_WEIGHTS:
                raise InvalidParameterError(f"--pen: unknown layer {layer!r}; expected one of "
                                            f"{', '.join(k.lower() for k in DEFAULT_WEIGHTS)}")
            if not (np.isfinite(mm) and 0 < mm <= 5):
                raise InvalidParameterError(f"--pen: the {layer.lower()} width must be in (0, 5] mm, got {mm!r}")


def _from_mesh(cloud: PointCloud) -> bool:
    """A mesh, or points sampled on one (``--sample`` keeps the face of each point)."""
    return (cloud.faces is not None and len(cloud.faces) > 0) or "face_index" in cloud.fields


def make_sheet(cloud: PointCloud, result: Drawing3D, params: DrawingParams = DrawingParams(), *,
               title: str = "", metadata: dict | None = None):
    """The 2D drawing sheet of a :func:`draw_cloud` result.

    Returns
    -------
    sheet : Sheet
    info : dict
        The resolved frame rule, units (and whether they were guessed), scale.
    """
    from .drawing.layout import compose_sheet, guess_units
    from .drawing.sheet import DEFAULT_WEIGHTS
    from .drawing.views import object_frame, parse_axis

    det = result.detection
    used = det.used if det.used is not None else slice(None)
    pts = cloud.xyz[used]
    local = None if det.local_spacing is None else np.asarray(det.local_spacing[used], dtype=np.float64)
    spacing = det.info["mean_spacing"]
    if local is not None:
        local = np.where(np.isfinite(local), local, 2.0 * spacing)
    frame = object_frame(pts, up=None if params.up is None else parse_axis(params.up, "--up"),
                         front=None if params.front is None else parse_axis(params.front, "--front"),
                         normals=det.normals[used], is_mesh=_from_mesh(cloud),
                         spacing=spacing)
    extent = float(np.ptp(pts, axis=0).max())
    units = params.units or guess_units(extent)
    weights = dict(DEFAULT_WEIGHTS)
    weights.update(dict(params.weights))
    sheet = compose_sheet(pts, result.lines.polylines, frame, views=params.views, units=units, scale=params.scale,
                          paper=params.paper, spacing=spacing, local_spacing=local, weights=weights, title=title,
                          metadata=metadata)
    info = {"frame": frame.rule, "units": units, "units_guessed": params.units is None, "extent": extent,
            "scale": sheet.scale, "paper": [sheet.width, sheet.height],
            "right": frame.right.tolist(), "up": frame.up.tolist(), "toward": frame.toward.tolist()}
    return sheet, info
