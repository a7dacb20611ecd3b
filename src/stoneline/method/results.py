"""Typed results of the method, the same whether it ran in memory or over tiles.

:class:`Detection` (per input row) and :class:`Lines` (the 3D feature
lines) are what :mod:`stoneline.method.run` and
:mod:`stoneline.tiling.driver` return, inside a :class:`Result` with the
:class:`DrawPoints` the drawing is made from.  The cloud-wide figures are
typed fields (:class:`DetectionInfo`, :class:`LinesInfo`), not free keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stoneline.geometry.lines import Polyline
from stoneline.labels import LABEL_NAMES, LINE_KINDS
from stoneline.method.params import DetectParams, LineParams


@dataclass(frozen=True)
class TilingInfo:
    """How a tiled run was split (absent from an in-memory run).

    ``count`` tiles on ``workers`` workers, each reading its core and a halo
    ``halo`` wide; ``largest_tile`` points owned by the largest, ``points_read``
    by all (halo included); ``radius_exact``: the radius came from the whole
    cloud, not a sample; ``drawing_sample``: the share of points the drawing
    is made from.
    """

    count: int
    workers: int
    halo: float
    largest_tile: int
    points_read: int
    radius_exact: bool
    drawing_sample: float

    def as_dict(self) -> dict:
        return {"count": self.count, "workers": self.workers, "halo": self.halo, "largest_tile": self.largest_tile,
                "points_read": self.points_read, "radius_exact": self.radius_exact,
                "drawing_sample": self.drawing_sample}


@dataclass
class DetectionInfo:
    """The cloud-wide figures of a detection.

    Attributes
    ----------
    params : DetectParams
    mean_spacing : float
        Mean distance of a point to its nearest distinct neighbour.
    mean_neighbors : float
        Mean neighbour count within the radius.
    merged_duplicates : int
        Exact copies merged into the copy kept.
    truncated_neighborhoods : int
        Points whose neighbourhood filled every slot within the radius.
    orientation : str
        The rule that oriented the normals.
    components : int or None
        Components the orientation was seeded in (None: input normals).
    undefined_normals : int
    dropped_nonfinite : int
    noise : float or None
        The noise measured for the automatic radius, nu = median |residual| / r
        of a local quadric fit (None: a given radius, or no noise rule).
    radius_scale : float
        How much the noise rule grew the automatic radius (1: not at all).
    mu_r, mu_theta : float or None
        The weight scales used (None where the score has no weights).
    score_units : {"length", "ratio"} or None
        For a comparison method: whether its score is a length.
    removed : dict of str to int
        Points removed as not the object, by reason (:mod:`~stoneline.method.isolate`;
        empty when isolation is off).
    ground : float or None
        Height (z, local coordinates) of the ground removed (None: none was).
    decisions : dict of str to str
        What each rule took from the data, in words (the noise and the
        radius it grew, what set the threshold and the crease angle it
        passes, how the normals were oriented): report.json's ``decisions``.
    seconds : dict of str to float
    tiles : TilingInfo or None
    """

    params: DetectParams
    mean_spacing: float
    mean_neighbors: float
    merged_duplicates: int
    truncated_neighborhoods: int
    orientation: str
    components: int | None
    undefined_normals: int
    dropped_nonfinite: int = 0
    noise: float | None = None
    radius_scale: float = 1.0
    mu_r: float | None = None
    mu_theta: float | None = None
    score_units: str | None = None
    removed: dict = field(default_factory=dict)
    ground: float | None = None
    decisions: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    tiles: TilingInfo | None = None


@dataclass
class Detection:
    """Labelled points, aligned with the input rows.

    Attributes
    ----------
    labels : (n,) uint8 ndarray
        0 none, 1 ridge, 2 valley, 3 boundary.
    score : (n,) float ndarray
        Signed score s_i (NaN where undefined; float32 over tiles).
    normals : (n, 3) float ndarray
        Oriented unit normals (NaN where undefined; float32 over tiles).
    radius : float
    threshold : float
        The threshold xi on |s|.
    info : DetectionInfo
    used : (n,) bool ndarray or None
        The rows the method ran on (finite, and the first copy of each
        duplicate); None = all.
    local_spacing : (n,) float32 ndarray or None
        Distance to the 4th nearest neighbour (NaN where undefined): the
        splat radius of the drawing's depth buffers.
    band : (n,) uint8 ndarray or None
        The crease band the lines grow from: the labels, and the points
        above the threshold that non-maximum suppression left out (None = the labels).
    """

    labels: np.ndarray
    score: np.ndarray
    normals: np.ndarray
    radius: float
    threshold: float
    info: DetectionInfo
    used: np.ndarray | None = None
    local_spacing: np.ndarray | None = None
    band: np.ndarray | None = None

    def label_counts(self) -> dict:
        """Points per label name."""
        counts = np.bincount(self.labels, minlength=len(LABEL_NAMES))
        return {name: int(counts[k]) for k, name in LABEL_NAMES.items()}


@dataclass
class LinesInfo:
    """The figures of the line stages.

    ``refine_radius`` r'_1 and ``voxel`` in the input's units;
    ``growth_radius`` R per kind that had sparse points to grow;
    ``sparse_points`` per kind; ``refine_truncated`` refinement
    neighbourhoods that filled every slot; ``junctions`` ends joined to a
    boundary line.
    """

    params: LineParams
    refine_radius: float
    voxel: float
    growth_radius: dict
    sparse_points: dict
    refine_truncated: int
    junctions: int
    seconds: dict = field(default_factory=dict)


@dataclass
class Lines:
    """The 3D feature lines, in the local (offset-free) coordinates of the points given."""

    polylines: list
    info: LinesInfo

    def counts(self) -> dict:
        """Lines per kind name."""
        return {LABEL_NAMES[k]: sum(1 for pl in self.polylines if pl.kind == k) for k in LINE_KINDS}

    def lengths(self) -> dict:
        """Total line length per kind name."""
        return {LABEL_NAMES[k]: float(sum(pl.length() for pl in self.polylines if pl.kind == k)) for k in LINE_KINDS}


@dataclass
class DrawPoints:
    """The points a drawing is made from: every point the method ran on, or a uniform sample.

    ``xyz`` local coordinates (add ``offset`` for the input's);
    ``local_spacing`` the splat radius per point (float32, NaN where
    undefined) and ``mean_spacing`` the cloud's, both widened for a
    sample; ``from_mesh``: the points are a mesh's vertices or samples.
    """

    xyz: np.ndarray
    normals: np.ndarray
    labels: np.ndarray
    local_spacing: np.ndarray
    mean_spacing: float
    offset: np.ndarray
    colors: np.ndarray | None = None
    from_mesh: bool = False


@dataclass
class Result:
    """A whole run of the method: the detection per input row, the lines, the drawing's points."""

    detection: Detection
    lines: Lines
    points: DrawPoints
    count: int
    #: A tiled run's copy of the input's points as read ((count, 3) global, memory-mapped), so that
    #: per-row files are written without decoding the input again; None in memory.
    input_xyz: np.ndarray | None = None

    @property
    def offset(self) -> np.ndarray:
        return self.points.offset

    def global_polylines(self) -> list:
        """The polylines in the input's coordinates (local + the cloud's offset)."""
        return [Polyline(pl.points + self.offset, pl.kind, pl.closed) for pl in self.lines.polylines]
