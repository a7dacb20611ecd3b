"""ASTM E57 reader via pye57 (every scan, transformed by its pose)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.io._registry import fail, make_cloud, register_reader

_RGB = ("colorRed", "colorGreen", "colorBlue")


@register_reader(".e57", name="E57")
def read_e57(path: Path) -> PointCloud:
    """Read every scan of an E57 file into one cloud.

    Parameters
    ----------
    path : Path

    Returns
    -------
    cloud : PointCloud
        Points of all scans (cartesian or spherical, invalid points dropped
        by pye57), each moved by its pose (rotation quaternion, then
        translation) into the file's common frame and concatenated in scan
        order.  Colours when every scan has them; ``intensity`` -> ``fields``
        when every scan has it; field ``scan_index`` (int32) tells the scans
        apart.  The first scan's pose translation -> ``viewpoint``.
    """
    import pye57

    with open(path, "rb") as fh:
        magic = fh.read(8)
    if magic != b"ASTM-E57":  # libE57 words this as an "inconsistent internal state"
        raise fail(path, f"not an E57 file (no 'ASTM-E57' signature; it starts {magic!r})")
    try:
        e57 = pye57.E57(str(path), mode="r")
    except pye57.libe57.E57Exception as exc:
        raise fail(path, f"not a valid E57 file ({_short(exc)})") from None
    with e57:
        nscan = e57.scan_count
        if nscan == 0:
            raise fail(path, "E57 file holds no scans")
        parts: list[dict] = []
        viewpoint = None
        for i in range(nscan):
            data = e57.read_scan(i, intensity=True, colors=True, transform=True,
                                 ignore_missing_fields=True)
            parts.append(data)
            if i == 0:
                header = e57.get_header(0)
                if header.has_pose():
                    viewpoint = np.asarray(header.translation, dtype=np.float64).reshape(3)
    xyz = np.concatenate([
        np.stack([np.asarray(d[c], dtype=np.float64)
                  for c in ("cartesianX", "cartesianY", "cartesianZ")], axis=1)
        for d in parts
    ])
    colors = None
    if all(all(c in d for c in _RGB) for d in parts):
        colors = np.concatenate([
            np.stack([np.asarray(d[c]) for c in _RGB], axis=1) for d in parts
        ]).astype(np.uint8)
    fields = {
        "scan_index": np.repeat(np.arange(nscan, dtype=np.int32),
                                [len(d["cartesianX"]) for d in parts]),
    }
    if all("intensity" in d for d in parts):
        fields["intensity"] = np.concatenate([np.asarray(d["intensity"]) for d in parts])
    return make_cloud(path, xyz, colors=colors, fields=fields, viewpoint=viewpoint)


def _short(exc: BaseException) -> str:
    """libE57's message without its multi-line debug dump."""
    return str(exc).split("****")[0].strip() or type(exc).__name__
