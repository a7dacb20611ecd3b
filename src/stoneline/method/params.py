"""Parameters of the method: one frozen dataclass per stage group, checked when built.

:class:`DetectParams` (neighbourhoods -> normals -> score -> labels ->
boundary points) and :class:`LineParams` (refinement -> sparse points ->
curve growing -> junctions), with their presets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from stoneline.constraints import (
    Interval,
    Number,
    OneOf,
    Param,
    Satisfies,
    check,
    is_whole,
    show,
)
from stoneline.errors import InvalidParameterError

__all__ = ["LINE_PRESETS", "PRESETS", "WEIGHTINGS", "DetectParams", "LineParams", "is_whole", "parse_box",
           "parse_direction"]

WEIGHTINGS = ("robust", "paper", "none")

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def parse_direction(text: str) -> tuple:
    """``+z``, ``-x`` or ``x,y,z`` -> a direction (3 floats); the text of ``--toward``."""
    t = text.strip().lower()
    if t.lstrip("+-") in _AXES:
        v = np.array(_AXES[t.lstrip("+-")], float) * (-1 if t.startswith("-") else 1)
        return tuple(v)
    try:
        v = tuple(float(c) for c in t.split(","))
    except ValueError:
        raise InvalidParameterError(f"expected an axis like +z or x,y,z, got {text!r}") from None
    if len(v) != 3:
        raise InvalidParameterError(f"expected an axis like +z or x,y,z, got {text!r}")
    return v


def parse_box(text: str) -> tuple:
    """``xmin,ymin,zmin,xmax,ymax,zmax`` -> 6 floats; the text of ``--crop``."""
    try:
        v = tuple(float(c) for c in str(text).split(","))
    except ValueError:
        raise InvalidParameterError(f"expected xmin,ymin,zmin,xmax,ymax,zmax, got {text!r}") from None
    if len(v) != 6:
        raise InvalidParameterError(f"expected xmin,ymin,zmin,xmax,ymax,zmax (6 numbers), got {text!r}")
    return v


def _a_box(v) -> bool:
    t = np.asarray(v, dtype=float)
    return t.shape == (6,) and bool(np.isfinite(t).all()) and bool(np.all(t[:3] < t[3:]))


def _show_direction(v) -> str:
    """(0, 0, 1) -> "+z"; any other direction as x,y,z."""
    for key, axis in _AXES.items():
        for sign in (1, -1):
            if tuple(sign * c for c in axis) == tuple(v):
                return ("+" if sign > 0 else "-") + key
    return show(tuple(v))


def _a_direction(v) -> bool:
    t = np.asarray(v, dtype=float)
    return t.shape == (3,) and bool(np.isfinite(t).all()) and bool(np.linalg.norm(t) > 0)


def _methods() -> tuple:
    from stoneline.method.score import METHODS

    return METHODS


def _max_iterations() -> int:
    from stoneline.method.refine import MAX_ITERATIONS

    return MAX_ITERATIONS


_POSITIVE = Interval(0, says="a positive number")
_AT_LEAST_0 = Interval(0, closed="left")
_ANGLE = Interval(0, 90, closed="right", unit="degrees")


@dataclass(frozen=True)
class DetectParams:
    """Parameters of feature-point detection (docs/method.md steps 1-7).

    Parameters
    ----------
    neighbors : int, default=16
        Expected neighbour count the automatic radius aims at (the paper's best).
    radius : float or None, default=None
        Neighbourhood radius r in the input's units; None = automatic.
    noise_tolerance : float or None, default=0.015
        The automatic radius grows with the cloud's noise: when nu, the median
        residual of local quadric fits over r (:func:`~stoneline.method.neighbors.noise_level`),
        exceeds this, r is scaled by
        sqrt(nu / noise_tolerance) (at most 2; :func:`~stoneline.method.neighbors.noise_scale`).
        None = the radius of ``neighbors`` alone.
    max_neighbors : int or None, default=None
        Width of the neighbour arrays; None = 2 x ``neighbors``.
    weights : {"robust", "paper", "none"}, default="robust"
        How the centroid is weighted (see docs/accuracy.md for the measurements):
        "robust": each neighbour j weighted by the roughness weight of Eq. (6)
        (sign as its text demands) of its own roughness, W_j = exp(-R_j/mu_r);
        "paper": W_j = 1/(W_r,j W_n,j) of Eqs. (6)-(11) (docs/method.md step 5);
        "none": the plain centroid of Eq. (3).
    mu_r, mu_theta : float or None, default=None
        Scale factors of the weights in the input's units; None = unit-free:
        mu_r = the cloud's mean roughness (mean R for "robust", mean r for
        "paper"), mu_theta from the paper's balance rule r/mu_r = theta/mu_theta.
    percentile : float or None, default=None
        Threshold xi = this percentile of |s| (the paper: 80).  None = the
        floors below decide (``min_angle``, ``noise_floor``), with the
        relative rule when ``sigma`` is given.
    sigma : float or None, default=None
        The relative rule xi >= mean(|s|) + ``sigma`` std(|s|).  None = no
        relative rule for a score that is a length (the paper's and most
        comparison methods'): the angle and noise floors then say what a
        crease is on any part, where a relative rule passes a fixed share of
        the points whatever they are; a unit-free score (which no angle
        converts) keeps mean + ``UNIT_FREE_SIGMA`` std.
    min_contrast : float, default=0.0
        xi is at least this multiple of the median |s|, the response of the
        cloud's typical surface.  0 = off (the default: on a sculpture's
        soft forms it took the carving with the curvature).
    min_angle : float, default=30.0
        The weakest crease drawn, as its turning angle in degrees: xi is at
        least the depth of its apex, |s| = 4 r / (3 pi) sin(min_angle / 2)
        (the plain centroid of a disc of radius r folded along a diameter);
        for a unit-free score the same depth bounds the plain centroid
        projection of every feature point.  Chosen on the generated set's
        tune split (docs/accuracy.md); 0 = off.
    noise_floor : float, default=3.0
        xi is at least this many sigmas of the cloud's noise, measured
        with the automatic radius (:func:`~stoneline.method.neighbors.noise_levels`;
        none with a given ``radius``): a noisy smooth surface then gets no
        feature point.  0 = off.  Chosen on the generated set's tune split
        (docs/accuracy.md).
    nms : float, default=0.65
        Non-maximum suppression across the feature: a point is a feature point
        where the largest |s| within r exceeds xi and its own |s| is at least
        ``nms`` times that largest |s|, so the band keeps about the same width
        on strong and weak creases.  0 = the plain rule |s| > xi (Eqs. 15-16).
    band_share : float, default=0.5
        The band the lines grow from (not the labels): the feature points,
        and the points above ``band_share`` x xi (never below the noise
        floor) with a feature point of their kind within r, hysteresis as in
        Canny's edge linking, so a crease scoring near xi still grows whole
        lines.  1 = the points above xi only (the paper).  Chosen on the
        generated set's tune split (docs/accuracy.md).
    boundary_angle : float, default=90.0
        Angle criterion epsilon in degrees (docs/method.md step 7).
    boundary_test : {"robust", "angle"}, default="robust"
        "angle": the paper's angle criterion alone (theta_max > epsilon);
        "robust": the angle criterion (at least 120 deg), the half-disc
        centroid shift and the support of neighbours that pass too, so that
        uneven sampling gives no interior "border"
        (:mod:`stoneline.method.boundary`).
    use_normals : bool, default=False
        Trust the normals the file carries instead of estimating them.
    toward : tuple of 3 floats, default=(0, 0, 1)
        Orientation seed direction when the file records no viewpoint.
    crop : tuple of 6 floats or None, default=None
        A box (xmin, ymin, zmin, xmax, ymax, zmax) in the file's
        coordinates: the points outside it are removed (label 4, reason
        "crop") before anything else, with or without ``isolate``.
    isolate : {"auto", "on", "off"}, default="auto"
        Remove what is not the object before detection
        (:mod:`~stoneline.method.isolate`): floaters and far clusters, and
        in a cloud that carries them the ground it stands on.  The points
        removed get label 4 "removed".  "auto": on for point clouds, off for
        meshes and their samples (they are clean); "on" and "off" force it.
    method : {"wcp", "curvature", "ssi", "pfr-lsv", "std"}, default="wcp"
        The feature score: "wcp" is the paper's weighted centroid projection;
        the others are its comparison methods (:mod:`stoneline.method.score`),
        with the same radius, threshold rule and boundary test.
    """

    neighbors: int = 16
    radius: float | None = None
    noise_tolerance: float | None = 0.015
    max_neighbors: int | None = None
    weights: str = "robust"
    mu_r: float | None = None
    mu_theta: float | None = None
    percentile: float | None = None
    sigma: float | None = None
    min_contrast: float = 0.0
    noise_floor: float = 3.0
    nms: float = 0.65
    min_angle: float = 30.0
    band_share: float = 0.5
    boundary_angle: float = 90.0
    boundary_test: str = "robust"
    use_normals: bool = False
    toward: tuple = (0.0, 0.0, 1.0)
    isolate: str = "auto"
    crop: tuple | None = None
    method: str = "wcp"

    #: The constraint table: validation, command-line options and help (:mod:`stoneline.constraints`).
    constraints: ClassVar[dict] = {
        "method": Param((OneOf(_methods),), "feature score: wcp = the paper's weighted centroid projection, "
                                              "the others its comparison methods"),
        "neighbors": Param((Interval(3, closed="left", integer=True),),
                           "expected neighbour count for the automatic radius"),
        "radius": Param((_POSITIVE,), "neighbourhood radius in the input's units", none="automatic"),
        "noise_tolerance": Param((_POSITIVE,), "noise ratio (median quadric-fit residual / r) above which the "
                                 "automatic radius grows", none="no growth"),
        "max_neighbors": Param((Interval(3, closed="left", integer=True),), "width of the neighbour arrays",
                               none="2 x neighbors", cli=False),
        "weights": Param((OneOf(WEIGHTINGS),), "centroid weighting"),
        "mu_r": Param((_POSITIVE,), "roughness weight scale, in the input's units",
                      none="unit-free, the cloud's mean roughness"),
        "mu_theta": Param((_POSITIVE,), "normal-difference weight scale", none="the balance rule"),
        "percentile": Param((Interval(0, 100),), "feature threshold as a percentile of |s|",
                            none="the floors (--min-angle, --noise-floor) and --sigma"),
        "sigma": Param((_AT_LEAST_0,), "relative threshold floor mean + SIGMA x std of |s|",
                       none="none for length scores, 1.5 for unit-free ones"),
        "min_contrast": Param((_AT_LEAST_0,), "threshold floor as a multiple of the median |s|"),
        "noise_floor": Param((_AT_LEAST_0,), "threshold floor in sigmas of the measured noise (0 = off)"),
        "nms": Param((Interval(0, 1, closed="both"),), "non-maximum suppression: keep points whose |s| is at "
                     "least this share of the largest |s| within r (0 = off)"),
        "min_angle": Param((Interval(0, 180, closed="both", unit="degrees"),),
                           "threshold floor: the weakest crease drawn, as its turning angle in degrees (0 = off)"),
        "band_share": Param((Interval(0, 1, closed="right"),), "the lines' band takes points above BAND_SHARE x "
                            "the threshold beside a feature point (1 = above the threshold only)"),
        "boundary_angle": Param((Interval(0, 180, closed="right", unit="degrees"),), "angle criterion in degrees"),
        "boundary_test": Param((OneOf(("robust", "angle")),), "boundary points: robust = angle criterion, "
                                                                "centroid shift and neighbour support; "
                                                                "angle = the paper's angle criterion alone"),
        "use_normals": Param((), "trust the input's normals"),
        "isolate": Param((OneOf(("auto", "on", "off")),), "remove what is not the object (floaters, far "
                                                             "clusters, the ground of a scan): auto = on for "
                                                             "point clouds, off for meshes"),
        "crop": Param((Satisfies(_a_box, "a box xmin,ymin,zmin,xmax,ymax,zmax with each min < max"),),
                      "keep only the points in this box (file coordinates)", none="no box", type=parse_box,
                      display=lambda v: ",".join(f"{c:g}" for c in v)),
        "toward": Param((Satisfies(_a_direction, "a non-zero direction x,y,z"),),
                        "orientation seed direction when the file records no viewpoint",
                        type=parse_direction, display=_show_direction),
    }

    def __post_init__(self) -> None:
        check(self)

    @property
    def width(self) -> int:
        """Width of the neighbour arrays."""
        return self.max_neighbors or 2 * self.neighbors

    def width_at(self, scale: float) -> int:
        """Width of the neighbour arrays for a radius ``scale`` times that of ``neighbors`` (counts grow like r^2)."""
        return int(np.ceil(self.width * scale * scale - 1e-9))


#: The paper's exact configuration (Methods and "Parameter sensitivity
#: analysis"): 16 neighbours, the 80th percentile, the weighted centroid of
#: Eqs. (6)-(12), mu_r = 1e-3 in the data's units, the angle criterion alone
#: for the boundary.  The boundary angle stays 90 deg: the paper's 20 deg flags
#: every point (docs/method.md step 7).
PRESETS = {
    "default": DetectParams(),
    "paper": DetectParams(neighbors=16, percentile=80.0, weights="paper", mu_r=1e-3, min_angle=0.0, band_share=1.0,
                          noise_tolerance=None, nms=0.0, min_contrast=0.0, noise_floor=0.0, boundary_test="angle",
                          isolate="off"),
}


@dataclass(frozen=True)
class LineParams:
    """Parameters of the feature-line stages (docs/method.md steps 8-11).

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

    #: The constraint table: validation, command-line options and help (:mod:`stoneline.constraints`).
    constraints: ClassVar[dict] = {
        "refine_iterations": Param((Interval(1, _max_iterations, closed="both", integer=True),),
                                   "refinement iterations eta"),
        "refine_radius": Param((Number(), Interval(0)), "first refinement radius, a multiple of r"),
        "voxel": Param((Number(), Interval(0)), "sparse-point voxel, a multiple of the mean spacing"),
        "growth_n": Param((Number(), Interval(0)), "growth radius R = n x mean spacing, Eq. 17"),
        "tau": Param((Number(), _ANGLE), "seed angle threshold in degrees"),
        "grow_angle": Param((Number(), _ANGLE), "largest growth-step angle in degrees, 90 = unbounded"),
        "absorb": Param((Number(), Satisfies(lambda v: not v > 1, "in [0, 1] (a multiple of R)"), _AT_LEAST_0),
                        "points within this x R of a line join it, 0 = off"),
        "link_gap": Param((Number(), _AT_LEAST_0), "join line ends within this x R, 0 = off"),
        "link_angle": Param((Number(), _ANGLE), "largest end-to-gap angle when joining, in degrees"),
        "junction": Param((Number(), _AT_LEAST_0), "join crease ends to boundaries within this x R, 0 = off"),
        "smooth": Param((Interval(0, 1000, closed="both", integer=True),), "smoothing iterations per line, 0 = off"),
        "min_length": Param((Number(), _AT_LEAST_0), "drop lines shorter than this x R, 0 = keep all"),
        "refine_boundary": Param((), "refine the boundary points too", cli=False),
        "simplify": Param((Number(), _AT_LEAST_0), "vertex tolerance, a multiple of the mean spacing, 0 = off"),
    }

    def __post_init__(self):
        check(self)


#: Line stages as the paper describes them: no absorption, linking,
#: smoothing or pruning; junctions kept (the paper's own addition).
LINE_PRESETS = {
    "default": LineParams(),
    "paper": LineParams(absorb=0.0, link_gap=0.0, smooth=0, min_length=0.0, refine_boundary=False, simplify=0.0),
}
