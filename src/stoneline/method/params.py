"""Parameters of the method: one frozen dataclass per stage group, checked when built.

:class:`DetectParams` (neighbourhoods -> normals -> score -> labels ->
boundary points) and :class:`LineParams` (refinement -> sparse points ->
curve growing -> junctions), with their presets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidParameterError

WEIGHTINGS = ("robust", "paper", "none")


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
        the others are its comparison methods (:mod:`stoneline.method.score`),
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
        from stoneline.method.score import METHODS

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

        from stoneline.method.refine import MAX_ITERATIONS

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
