"""The point cloud container shared by every stage.

Coordinates are float64.  Georeferenced data (coordinates of 10^5-10^7) lose
precision in any geometry done at that magnitude, so a cloud stores *local*
coordinates ``xyz`` and the ``offset`` that was subtracted; writers add it
back (:meth:`PointCloud.global_xyz`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stoneline.errors import InvalidInputError

#: Coordinates whose magnitude exceeds this (in the file's units) get an offset.
OFFSET_THRESHOLD = 1.0e4
#: Largest extent (in the file's units) a cloud may span.  Real scans span at
#: most ~1e10 (a country in millimetres); past 1e15 float64 keeps no
#: millimetre, and squared distances overflow from ~1e154: a corrupt record.
MAX_EXTENT = 1.0e15


def choose_offset(xyz: np.ndarray) -> np.ndarray:
    """Offset to subtract from global coordinates before any geometry.

    Parameters
    ----------
    xyz : (n, 3) float ndarray
        Global coordinates (finite rows only are considered).

    Returns
    -------
    offset : (3,) float64 ndarray
        Zero when the coordinates are small; otherwise the bounding-box centre
        rounded to whole units, so that it prints and round-trips exactly.
        The centre is ``0.5 * lo + 0.5 * hi`` (the same value): ``lo + hi``
        would overflow to infinity beyond ~9e307 (a corrupt file).
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    finite = np.isfinite(xyz).all(axis=1)
    if not finite.any():
        return np.zeros(3)
    pts = xyz[finite]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if max(np.abs(lo).max(), np.abs(hi).max()) <= OFFSET_THRESHOLD:
        return np.zeros(3)
    return np.round(0.5 * lo + 0.5 * hi)


def check_extent(lo: np.ndarray, hi: np.ndarray) -> None:
    """Refuse a cloud whose bounding box ``lo``..``hi`` (finite points) spans more than :data:`MAX_EXTENT`.

    Raises
    ------
    InvalidInputError
        Naming the coordinate farthest out, e.g. ``a coordinate of 1e+300``.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        span = float(np.max(hi - lo))
    if span <= MAX_EXTENT:
        return
    worst = max(np.r_[lo, hi], key=abs)
    raise InvalidInputError(f"the points span {span:.3g} units (a coordinate of {worst:.6g}), more than "
                            f"{MAX_EXTENT:.0e}: a corrupt record, or coordinates that are not lengths")


@dataclass
class PointCloud:
    """Points with optional per-point attributes.

    Parameters
    ----------
    xyz : (n, 3) float64 ndarray
        Local coordinates (global minus ``offset``).
    offset : (3,) float64 ndarray, default=zeros
        Added back to ``xyz`` on output.
    normals : (n, 3) float ndarray or None
        Normals the file carried (not necessarily unit, not trusted unless
        the user says so).
    colors : (n, 3) uint8 ndarray or None
        RGB colours the file carried.
    fields : dict of str to (n, ...) ndarray
        Any other per-point attribute, aligned with ``xyz``.
    faces : (m, 3) int ndarray or None
        Triangles, when the source was a mesh (used for surface sampling).
    viewpoint : (3,) float64 ndarray or None
        Sensor position in *local* coordinates, when the file records one.
    source : str
        Where the cloud came from (a path), for messages.
    """

    xyz: np.ndarray
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    fields: dict = field(default_factory=dict)
    faces: np.ndarray | None = None
    viewpoint: np.ndarray | None = None
    source: str = "<memory>"

    def __post_init__(self) -> None:
        self.xyz = np.ascontiguousarray(self.xyz, dtype=np.float64)
        if self.xyz.ndim != 2 or self.xyz.shape[1] != 3:
            raise InvalidInputError(
                f"{self.source}: expected (n, 3) coordinates, found shape {self.xyz.shape}"
            )
        self.offset = np.asarray(self.offset, dtype=np.float64).reshape(3)
        n = len(self.xyz)
        if self.normals is not None:
            self.normals = np.asarray(self.normals, dtype=np.float64)
            if self.normals.shape != (n, 3):
                raise InvalidInputError(
                    f"{self.source}: {n} points but normals of shape {self.normals.shape}"
                )
        if self.colors is not None:
            self.colors = np.asarray(self.colors)
            if self.colors.shape != (n, 3):
                raise InvalidInputError(
                    f"{self.source}: {n} points but colours of shape {self.colors.shape}"
                )
        for name, values in self.fields.items():
            if len(values) != n:
                raise InvalidInputError(
                    f"{self.source}: field {name!r} has {len(values)} values for {n} points"
                )

    @classmethod
    def from_global(cls, xyz: np.ndarray, **kwargs) -> PointCloud:
        """Build a cloud from global coordinates, choosing the offset.

        ``viewpoint``, if given, is in global coordinates too.
        """
        xyz = np.asarray(xyz, dtype=np.float64)
        offset = choose_offset(xyz)
        vp = kwargs.pop("viewpoint", None)
        if vp is not None:
            vp = np.asarray(vp, dtype=np.float64) - offset
        return cls(xyz=xyz - offset, offset=offset, viewpoint=vp, **kwargs)

    def __len__(self) -> int:
        return len(self.xyz)

    def global_xyz(self) -> np.ndarray:
        """Coordinates in the input's frame, (n, 3) float64."""
        return self.xyz + self.offset

    def subset(self, mask: np.ndarray) -> PointCloud:
        """The cloud restricted to ``mask`` (bool (n,) or index array); faces dropped."""
        return PointCloud(
            xyz=self.xyz[mask],
            offset=self.offset.copy(),
            normals=None if self.normals is None else self.normals[mask],
            colors=None if self.colors is None else self.colors[mask],
            fields={k: v[mask] for k, v in self.fields.items()},
            faces=None,
            viewpoint=self.viewpoint,
            source=self.source,
        )
