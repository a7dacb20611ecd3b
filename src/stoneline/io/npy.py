"""NumPy ``.npy`` reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cloud import PointCloud
from ._registry import fail, make_cloud, native, register_reader, to_uint8_colors


@register_reader(".npy", name="NPY")
def read_npy(path: Path) -> PointCloud:
    """Read a ``.npy`` array of points.

    Parameters
    ----------
    path : Path
        A numeric (n, k >= 3) array (the first three columns are ``x y z``,
        the rest ignored), or a structured (n,) array with ``x y z`` fields
        (optionally ``nx ny nz``, ``red green blue``/``r g b``; other scalar
        fields go to ``fields``).  Pickled object arrays are refused.

    Returns
    -------
    cloud : PointCloud
    """
    with open(path, "rb") as fh:
        if fh.read(6) != b"\x93NUMPY":
            raise fail(path, "not a .npy file (no NUMPY magic)")
    try:
        arr = np.load(path, allow_pickle=False, mmap_mode=None)
    except ValueError as exc:
        raise fail(path, f"not a valid .npy file ({exc})") from None
    if not isinstance(arr, np.ndarray):
        raise fail(path, "not a .npy array")
    if arr.dtype.names:
        arr = arr.reshape(-1)
        names = list(arr.dtype.names)
        lower = {nm.lower(): nm for nm in names}
        if not all(c in lower for c in ("x", "y", "z")):
            raise fail(path, f"structured .npy has no x/y/z fields (fields: {', '.join(names)})")
        xyz = np.stack([np.asarray(arr[lower[c]], dtype=np.float64) for c in "xyz"], axis=1)
        used = {lower[c] for c in "xyz"}
        normals = None
        if all(c in lower for c in ("nx", "ny", "nz")):
            normals = np.stack(
                [np.asarray(arr[lower[c]], np.float64) for c in ("nx", "ny", "nz")], axis=1
            )
            used.update(lower[c] for c in ("nx", "ny", "nz"))
        colors = None
        for triple in (("red", "green", "blue"), ("r", "g", "b")):
            if all(c in lower for c in triple):
                colors = to_uint8_colors(np.stack([native(arr[lower[c]]) for c in triple], 1))
                used.update(lower[c] for c in triple)
                break
        fields = {
            nm: native(arr[nm]) for nm in names
            if nm not in used and arr.dtype[nm].kind in "biuf"
        }
        return make_cloud(path, xyz, normals=normals, colors=colors, fields=fields)
    if arr.dtype.kind not in "biuf":
        raise fail(path, f".npy array has non-numeric dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise fail(path, f".npy array must be (n, 3) or (n, >=3), found shape {arr.shape}")
    return make_cloud(path, arr[:, :3].astype(np.float64))
