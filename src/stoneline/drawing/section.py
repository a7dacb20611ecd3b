"""Sections: where a plane cuts the object, as profile polylines, from the points (issue 15).

A section is what an illustrator draws beside the view of a pot or a
moulding: the object's wall where a plane cuts it. Here the cut is taken
from the points. The slab of points within ``SLAB`` mean spacings of the
plane is projected onto it and thinned to one point per ``THIN`` spacings.
The thinned points are joined to those within ``GROW`` spacings, and the
minimum spanning tree of that graph is taken. Each component is reduced to
its longest path, which drops the spurs that noise leaves beside the
curve. A path whose ends lie within ``CLOSE`` spacings is closed, so a wall
cut through comes out as a closed profile. Closed profiles are hatched at
45 degrees, as the convention is for a cut.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidParameterError
from stoneline.geometry.chains import longest_paths
from stoneline.geometry.lines import Polyline
from stoneline.method.curves import voxel_downsample

__all__ = ["Cut", "cut_profiles", "hatch", "parse_sections"]

#: Half thickness of the slab of points taken, in mean spacings.
SLAB = 2.0
#: The slab's points are thinned to one per this many spacings before they are ordered.
THIN = 0.75
#: Growing radius, in spacings.
GROW = 8.0
#: Ends this close (spacings) are joined: a closed profile.
CLOSE = 12.0
#: A profile shorter than this many spacings is a scrap of noise, not a wall.
MIN_LENGTH = 8.0


@dataclass(frozen=True)
class Cut:
    """A cutting plane: ``normal`` (unit, file axes) and the plane's offset along it (file coordinates)."""

    normal: tuple
    value: float
    name: str = "A"


def parse_sections(text: str) -> tuple:
    """``auto``, ``off`` or ``x=0.5,y=1.2`` (planes across file axes, at those coordinates) -> what to cut.

    Returns ``("auto",)``, ``()`` or a tuple of :class:`Cut` named A, B, C, ...
    """
    t = str(text).strip().lower()
    if t == "auto":
        return ("auto",)
    if t in ("off", "none", ""):
        return ()
    cuts = []
    for k, part in enumerate(t.split(",")):
        axis, sep, value = part.partition("=")
        axis = axis.strip()
        try:
            v = float(value)
        except ValueError:
            v = float("nan")
        if sep != "=" or axis not in ("x", "y", "z") or not np.isfinite(v):
            raise InvalidParameterError(f"section must be auto, off or AXIS=VALUE,... (x=0.5), got {text!r}",
                                        params=("section",))
        cuts.append(Cut(tuple(np.eye(3)["xyz".index(axis)]), v, chr(ord("A") + k)))
    return tuple(cuts)


def cut_profiles(points: np.ndarray, origin: np.ndarray, normal: np.ndarray, spacing: float) -> list:
    """The profile polylines (3D, on the plane) where the plane through ``origin`` with ``normal`` cuts the points.

    Parameters
    ----------
    points : (n, 3) float ndarray
    origin, normal : (3,) float ndarray
        A point of the plane and its normal (need not be unit).
    spacing : float
        The cloud's mean point spacing.

    Returns
    -------
    list of Polyline
        Kind 0, closed where the profile closes on itself; at least
        ``MIN_LENGTH`` spacings long each.
    """
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    p = np.asarray(points, dtype=np.float64)
    h = (p - origin) @ n
    slab = p[np.abs(h) <= SLAB * spacing]
    if len(slab) < 3:
        return []
    on = slab - ((slab - origin) @ n)[:, None] * n
    thin, _, _ = voxel_downsample(on, THIN * spacing)
    if len(thin) < 3:
        return []
    out = []
    for path in longest_paths(thin, GROW * spacing):
        pts = thin[path]
        closed = bool(len(pts) >= 3 and np.linalg.norm(pts[0] - pts[-1]) <= CLOSE * spacing)
        if Polyline(pts, 0, closed).length() >= MIN_LENGTH * spacing:
            out.append(Polyline(pts, 0, closed))
    return out


def hatch(polygon: np.ndarray, step: float, angle: float = 45.0) -> list:
    """Hatch lines (2D segments) inside a closed polygon, ``step`` apart at ``angle`` degrees (even-odd rule)."""
    poly = np.asarray(polygon, dtype=np.float64)
    if len(poly) < 3 or not step > 0:
        return []
    t = np.radians(angle)
    d = np.array([np.cos(t), np.sin(t)])  # along the hatch
    m = np.array([-d[1], d[0]])  # across it
    a, b = poly, np.roll(poly, -1, axis=0)
    sa, sb = a @ m, b @ m
    out = []
    for c in np.arange(np.floor(min(sa.min(), sb.min()) / step) * step + step / 2, max(sa.max(), sb.max()), step):
        cross = (sa - c) * (sb - c) < 0
        if not cross.any():
            continue
        f = (c - sa[cross]) / (sb[cross] - sa[cross])
        pts = a[cross] + f[:, None] * (b[cross] - a[cross])
        along = np.sort(pts @ d)
        for u0, u1 in zip(along[0::2], along[1::2]):
            out.append(np.array([u0 * d + c * m, u1 * d + c * m]))
    return out
