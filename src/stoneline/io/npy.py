"""NumPy ``.npy`` reader."""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.io._registry import fail, make_cloud, native, register_reader, to_uint8_colors


@contextlib.contextmanager
def _quiet_header():
    """Keep numpy's header-parsing warnings off stderr.

    numpy re-parses a header it takes for a Python 2 one (say, a newline in its
    padding) and warns, and its ``ast.literal_eval`` of the header dict warns
    about odd escapes (SyntaxWarning from Python 3.12): the header is read (or
    refused) all the same, nothing to tell the user.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Reading `.npy` or `.npz` file required")
        warnings.simplefilter("ignore", SyntaxWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


def read_npy_header(path: Path) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    """Parse and check the header of a ``.npy`` file.

    Returns
    -------
    shape, fortran_order, dtype, data_offset

    Raises
    ------
    InvalidInputError
        No ``NUMPY`` magic, an unreadable header, a shape that is not a tuple
        of non-negative integers, Python objects (pickles are refused), or
        fewer data bytes than the shape needs (checked before anything is
        allocated: a corrupt shape must not ask for terabytes).
    """
    from numpy.lib import format as npformat

    with open(path, "rb") as fh:
        if fh.read(6) != b"\x93NUMPY":
            raise fail(path, "not a .npy file (no NUMPY magic)")
        fh.seek(0)
        try:
            with _quiet_header():
                version = npformat.read_magic(fh)
                if version == (1, 0):
                    shape, fortran, dtype = npformat.read_array_header_1_0(fh)
                elif version in ((2, 0), (3, 0)):
                    shape, fortran, dtype = npformat.read_array_header_2_0(fh)
                else:
                    raise ValueError(f"unsupported .npy version {version}")
        except (ValueError, SyntaxError, TypeError, UnicodeDecodeError, EOFError) as exc:
            raise fail(path, f"not a valid .npy file ({exc})") from None
        offset = fh.tell()
    if not isinstance(shape, tuple) or not all(
            isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape):
        raise fail(path, f"not a valid .npy file (bad shape {shape!r})")
    if dtype.hasobject:
        raise fail(path, "not a valid .npy file (it holds Python objects; "
                         "pickled arrays are refused)")
    size = path.stat().st_size
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if offset + need > size:
        raise fail(path, f"truncated .npy file (shape {shape} needs {need} data bytes, "
                         f"the file holds {max(size - offset, 0)})")
    return shape, bool(fortran), dtype, offset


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
    read_npy_header(path)
    try:
        with _quiet_header():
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
