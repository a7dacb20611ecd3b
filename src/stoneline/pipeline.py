"""The method's stages in order, their parameters and the run's provenance.

One frozen dataclass of parameters per stage (only detection exists so far);
:func:`detect_cloud` runs neighbourhoods -> normals -> weighted centroid
projection -> labels -> boundary points on a :class:`~stoneline.cloud.PointCloud`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from . import boundary, detect, neighbors, normals
from .cloud import PointCloud
from .errors import InvalidInputError, InvalidParameterError

WEIGHTINGS = ("robust", "paper", "none")
#: The angle criterion looks this many radii far (DESIGN §2.7).
BOUNDARY_REACH = 1.5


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

    def __post_init__(self) -> None:
        def bad(option: str, expected: str, value) -> InvalidParameterError:
            return InvalidParameterError(f"--{option} must be {expected}, got {value!r}")

        if not isinstance(self.neighbors, (int, np.integer)) or self.neighbors < 3:
            raise bad("neighbors", "an integer >= 3", self.neighbors)
        if self.radius is not None and not (np.isfinite(self.radius) and self.radius > 0):
            raise bad("radius", "a positive number", self.radius)
        if self.max_neighbors is not None and self.max_neighbors < 3:
            raise bad("max-neighbors", "an integer >= 3", self.max_neighbors)
        if self.weights not in WEIGHTINGS:
            raise bad("weights", "one of " + ", ".join(WEIGHTINGS), self.weights)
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
    """

    labels: np.ndarray
    score: np.ndarray
    normals: np.ndarray
    radius: float
    threshold: float
    info: dict = field(default_factory=dict)


def _score(points, nrm, nbh, R, params: DetectParams, info: dict) -> np.ndarray:
    """Signed score s_i for the chosen weighting (Eqs. 3-12)."""
    if params.weights == "none":
        log_w = np.zeros(len(points))
    elif params.weights == "robust":
        mu_r = params.mu_r if params.mu_r is not None else float(np.nanmean(R))
        info["mu_r"] = mu_r
        log_w = -R / max(mu_r, np.finfo(float).tiny)  # log of Eq. (6) on R_j, up to a constant
    else:  # "paper"
        r, theta = detect.neighborhood_stats(points, nrm, R, nbh.idx, nbh.counts)
        r_bar, theta_bar = float(np.nanmean(r)), float(np.nanmean(theta))
        mu_r = params.mu_r if params.mu_r is not None else r_bar
        # balance rule of "Parameter sensitivity analysis": r_bar/mu_r = theta_bar/mu_theta
        mu_theta = params.mu_theta if params.mu_theta is not None else theta_bar * mu_r / max(r_bar, np.finfo(float).tiny)
        info["mu_r"], info["mu_theta"] = mu_r, mu_theta
        log_w = detect.log_weights(r, theta, mu_r, max(mu_theta, np.finfo(float).tiny))
    return detect.weighted_projection(points, nrm, log_w, nbh.idx, nbh.counts)


def detect_points(
    points: np.ndarray,
    params: DetectParams = DetectParams(),
    *,
    input_normals: np.ndarray | None = None,
    viewpoint: np.ndarray | None = None,
) -> Detection:
    """Label the feature points of a cloud (DESIGN §2 steps 1-7).

    Parameters
    ----------
    points : (n, 3) float64 ndarray
        Local (offset-free) coordinates, all finite.
    params : DetectParams
    input_normals : (n, 3) float ndarray, optional
        Used as they are when ``params.use_normals``.
    viewpoint : (3,) float ndarray, optional
        Sensor position; normals are oriented toward it.

    Returns
    -------
    Detection
    """
    info: dict = {"seconds": {}}
    sec = info["seconds"]
    n = len(points)
    if n < 4:
        raise InvalidInputError(f"cloud has {n} points; at least 4 are needed")
    t = time.perf_counter()
    tree = neighbors.build_tree(points)
    radius = params.radius or neighbors.estimate_radius(points, params.neighbors, tree=tree)
    # one pass: Omega(p) within r for the method, out to BOUNDARY_REACH r for
    # the angle criterion (16 neighbours leave > 90 deg gaps on ~30 % of
    # randomly sampled interior points; ~30 neighbours on ~1 %)
    nbh = neighbors.radius_neighbors(points, radius, params.width, tree=tree, reach=BOUNDARY_REACH)
    del tree
    sec["neighbors"] = time.perf_counter() - t
    info["mean_neighbors"] = float(nbh.counts.mean())
    info["truncated_neighborhoods"] = nbh.truncated

    t = time.perf_counter()
    nrm, centroids, _ = normals.pca_normals(points, nbh.idx, nbh.counts)
    if params.use_normals:
        if input_normals is None:
            raise InvalidInputError("--use-normals was given but the input carries no normals")
        length = np.linalg.norm(input_normals, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            nrm = np.where(length > 0, input_normals / length, np.nan)
        info["orientation"] = "input normals"
        info["components"] = None
    else:
        nrm, n_comp = normals.orient_normals(
            points, nrm, nbh.idx, direction=params.toward, viewpoint=viewpoint
        )
        info["orientation"] = "viewpoint" if viewpoint is not None else f"seed toward {tuple(float(v) for v in params.toward)}"
        info["components"] = n_comp
    sec["normals"] = time.perf_counter() - t

    t = time.perf_counter()
    R = detect.roughness(points, nrm, centroids)  # Eq. (5)
    del centroids
    score = _score(points, nrm, nbh, R, params, info)
    if params.percentile is not None:
        xi = detect.percentile_threshold(score, params.percentile)
    else:
        xi = detect.sigma_threshold(score, params.sigma)
    xi = max(xi, params.min_depth * radius)
    labels = detect.labels_above(score, xi)
    sec["score"] = time.perf_counter() - t

    t = time.perf_counter()
    gap = boundary.max_angle_gap(points, nrm, nbh.idx, nbh.counts_reach)
    # a crease point stays a crease point; the rest of the border is boundary
    labels[boundary.boundary_mask(gap, params.boundary_angle) & (labels == detect.NONE)] = detect.BOUNDARY
    sec["boundary"] = time.perf_counter() - t
    info["undefined_normals"] = int(np.count_nonzero(~np.isfinite(nrm[:, 0])))
    return Detection(labels=labels, score=score, normals=nrm, radius=float(radius), threshold=xi, info=info)


def detect_cloud(cloud: PointCloud, params: DetectParams = DetectParams()) -> Detection:
    """:func:`detect_points` on a cloud, dropping non-finite points first.

    The result stays aligned with the cloud: dropped points get label 0,
    score and normal NaN; their count is ``info["dropped_nonfinite"]``.
    """
    finite = np.isfinite(cloud.xyz).all(axis=1)
    n_bad = int(len(finite) - np.count_nonzero(finite))
    if n_bad == 0:
        det = detect_points(cloud.xyz, params, input_normals=cloud.normals, viewpoint=cloud.viewpoint)
    else:
        sub = cloud.subset(finite)
        det = detect_points(sub.xyz, params, input_normals=sub.normals, viewpoint=cloud.viewpoint)
        labels = np.zeros(len(cloud), np.uint8)
        labels[finite] = det.labels
        score = np.full(len(cloud), np.nan)
        score[finite] = det.score
        nrm = np.full((len(cloud), 3), np.nan)
        nrm[finite] = det.normals
        det = replace(det, labels=labels, score=score, normals=nrm)
    det.info["dropped_nonfinite"] = n_bad
    det.info["params"] = asdict(params)
    return det
