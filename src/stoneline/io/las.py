"""LAS / LAZ reader via laspy (LAZ through the lazrs backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cloud import PointCloud
from ._registry import fail, make_cloud, register_reader

#: Extra dimensions copied to ``fields`` when the point format has them.
LAS_FIELDS = ("intensity", "classification", "return_number")


@register_reader(".las", ".laz", name="LAS")
def read_las(path: Path) -> PointCloud:
    """Read a LAS or LAZ file.

    Parameters
    ----------
    path : Path

    Returns
    -------
    cloud : PointCloud
        Global coordinates ``X * scale + offset`` in float64 (then the usual
        offset rule); ``red green blue`` -> colours (16-bit values shifted to
        8 bits when any exceeds 255); ``intensity``, ``classification``,
        ``return_number`` -> ``fields`` when present.
    """
    import laspy

    try:
        las = laspy.read(str(path))
    except laspy.errors.LaspyException as exc:
        raise fail(path, f"not a valid LAS/LAZ file ({exc})") from None
    hdr = las.header
    n = len(las.points)
    if n == 0:
        raise fail(path, "LAS file holds zero points")
    scales = np.asarray(hdr.scales, dtype=np.float64)
    offsets = np.asarray(hdr.offsets, dtype=np.float64)
    xyz = np.empty((n, 3), dtype=np.float64)
    xyz[:, 0] = np.asarray(las.X, dtype=np.float64) * scales[0] + offsets[0]
    xyz[:, 1] = np.asarray(las.Y, dtype=np.float64) * scales[1] + offsets[1]
    xyz[:, 2] = np.asarray(las.Z, dtype=np.float64) * scales[2] + offsets[2]
    dims = set(las.point_format.dimension_names)
    colors = None
    if {"red", "green", "blue"} <= dims:
        rgb = np.stack([np.asarray(las[c]) for c in ("red", "green", "blue")], axis=1)
        rgb = rgb.astype(np.uint16)
        if rgb.size and rgb.max() > 255:
            rgb = rgb >> 8
        colors = rgb.astype(np.uint8)
    fields = {d: np.array(las[d]) for d in LAS_FIELDS if d in dims}
    return make_cloud(path, xyz, colors=colors, fields=fields)
