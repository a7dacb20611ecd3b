"""PCD (Point Cloud Library) reader, ASCII and binary; a small numpy parser."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.io._registry import fail, make_cloud, native, register_reader, to_uint8_colors

#: The header must end (``DATA`` line) within this many bytes.
_MAX_HEADER = 1 << 16
_KEYWORDS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT",
             "VIEWPOINT", "POINTS", "DATA")
_NORMALS = ("normal_x", "normal_y", "normal_z")


def _parse_header(path: Path, raw: bytes) -> tuple[dict, int]:
    """Parse the PCD header.

    Returns
    -------
    header : dict of str to list of str
        Upper-case keyword -> its tokens.
    data_start : int
        Byte offset of the first data byte (just after the ``DATA`` line).
    """
    header: dict[str, list[str]] = {}
    pos = 0
    limit = min(len(raw), _MAX_HEADER)
    while pos < limit:
        end = raw.find(b"\n", pos)
        if end < 0:
            end = len(raw)
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        tokens = line.split()
        key = tokens[0].upper()
        if key not in _KEYWORDS:
            if not header:
                raise fail(path, "not a PCD file (no PCD header)")
            raise fail(path, f"malformed PCD header line {line[:60]!r}")
        header[key] = tokens[1:]
        if key == "DATA":
            return header, min(pos, len(raw))
    raise fail(path, "not a PCD file (no DATA line in the header)")


def _field_dtype(path: Path, header: dict) -> tuple[np.dtype, list[str], list[int]]:
    """The structured dtype of one binary point, the field names and counts."""
    names = header.get("FIELDS")
    if not names:
        raise fail(path, "PCD header has no FIELDS")
    sizes = header.get("SIZE", ["4"] * len(names))
    types = header.get("TYPE", ["F"] * len(names))
    counts = header.get("COUNT", ["1"] * len(names))
    if not (len(sizes) == len(types) == len(counts) == len(names)):
        raise fail(
            path,
            f"PCD header has {len(names)} FIELDS but {len(sizes)} SIZE, "
            f"{len(types)} TYPE and {len(counts)} COUNT entries",
        )
    kind = {"F": "f", "I": "i", "U": "u"}
    spec = []
    out_names = []
    out_counts = []
    for i, (nm, sz, tp, ct) in enumerate(zip(names, sizes, types, counts)):
        try:
            sz_i, ct_i = int(sz), int(ct)
        except ValueError:
            raise fail(path, f"PCD field {nm!r}: bad SIZE {sz!r} or COUNT {ct!r}") from None
        tp = tp.upper()
        if tp not in kind or (tp == "F" and sz_i not in (4, 8)) or sz_i not in (1, 2, 4, 8):
            raise fail(path, f"PCD field {nm!r}: unsupported TYPE {tp} SIZE {sz_i}")
        if ct_i < 1:
            raise fail(path, f"PCD field {nm!r}: bad COUNT {ct_i}")
        key = nm if nm != "_" and nm not in out_names else f"_pad{i}"
        base = np.dtype(f"<{kind[tp]}{sz_i}")
        spec.append((key, base, (ct_i,)) if ct_i > 1 else (key, base))
        out_names.append(key)
        out_counts.append(ct_i)
    return np.dtype(spec), out_names, out_counts


def _int(path: Path, header: dict, key: str, default: int | None = None) -> int | None:
    vals = header.get(key)
    if not vals:
        return default
    try:
        return int(vals[0])
    except ValueError:
        raise fail(path, f"PCD header {key} is not an integer: {vals[0]!r}") from None


def _unpack_rgb(values: np.ndarray, declared_float: bool, from_text: bool) -> np.ndarray:
    """Unpack packed ``0x00RRGGBB`` (or ``0xAARRGGBB``) values to (n, 3) uint8.

    Parameters
    ----------
    values : (n,) ndarray
        The field as read: float32 (binary), integer, or float64 (ASCII).
    declared_float : bool
        The header's TYPE is ``F``: the bits of a float32 hold the colour.
    from_text : bool
        Values come from an ASCII body.  PCL writes a float ``rgb`` there as
        the uint32 integer, older writers as the float; integral values >= 1
        are taken as the former, anything else as float32 bit patterns.
    """
    if declared_float and from_text:
        v = np.nan_to_num(np.asarray(values, dtype=np.float64), nan=0.0)
        as_int = (v >= 1.0) & (v == np.rint(v)) & (v < 2.0**32)
        bits = v.astype(np.float32).view(np.uint32)
        packed = np.where(as_int, np.clip(v, 0, 2.0**32 - 1).astype(np.uint64), bits)
    elif declared_float:
        packed = np.asarray(values).astype(np.float32).view(np.uint32)
    else:
        packed = np.rint(np.asarray(values, dtype=np.float64)).astype(np.uint64)
    packed = packed.astype(np.uint64)
    rgb = np.stack([(packed >> 16) & 0xFF, (packed >> 8) & 0xFF, packed & 0xFF], axis=1)
    return rgb.astype(np.uint8)


@register_reader(".pcd", name="PCD")
def read_pcd(path: Path) -> PointCloud:
    """Read a PCD file (``DATA ascii`` or ``DATA binary``).

    Parameters
    ----------
    path : Path

    Returns
    -------
    cloud : PointCloud
        ``x y z`` -> coordinates (float64); ``normal_x normal_y normal_z`` ->
        normals; packed ``rgb``/``rgba`` (float or integer) or separate
        ``r g b`` -> colours; other fields (not ``_`` padding) -> ``fields``;
        a ``VIEWPOINT`` with non-zero translation -> ``viewpoint``.

    Raises
    ------
    InvalidInputError
        ``binary_compressed`` data (unsupported), malformed header, too few
        data bytes or rows.
    """
    raw = path.read_bytes()
    header, start = _parse_header(path, raw)
    dtype, names, counts = _field_dtype(path, header)
    npts = _point_count(path, header)
    mode = (header["DATA"] or ["?"])[0].lower()
    for c in ("x", "y", "z"):
        if c not in names:
            raise fail(path, f"PCD file has no {c!r} field")
    if mode == "binary_compressed":
        raise fail(path, "PCD 'DATA binary_compressed' is not supported; "
                   "re-save as binary or ascii (e.g. pcl_convert_pcd_ascii_binary)")
    if npts == 0:
        raise fail(path, "PCD file holds zero points")
    cols, ascii_rgb = _read_columns(path, raw, start, mode, dtype, names, counts, npts)

    xyz = np.stack([np.asarray(cols[c], dtype=np.float64) for c in ("x", "y", "z")], axis=1)
    used = {"x", "y", "z"}
    normals = None
    if all(c in cols for c in _NORMALS):
        normals = np.stack([np.asarray(cols[c], dtype=np.float64) for c in _NORMALS], axis=1)
        used.update(_NORMALS)
    colors = _colors(cols, dtype, ascii_rgb, used)
    fields = {
        nm: native(cols[nm]) for nm in names if nm not in used and not nm.startswith("_pad")
    }
    return make_cloud(path, xyz, normals=normals, colors=colors, fields=fields,
                      viewpoint=_viewpoint(path, header))


def _point_count(path: Path, header: dict) -> int:
    """``POINTS`` (or ``WIDTH`` x ``HEIGHT``), checked against ``WIDTH`` x ``HEIGHT``."""
    width = _int(path, header, "WIDTH")
    height = _int(path, header, "HEIGHT", 1)
    npts = _int(path, header, "POINTS")
    if npts is None:
        if width is None:
            raise fail(path, "PCD header has neither POINTS nor WIDTH")
        npts = width * height
    if npts < 0 or (width is not None and width * height != npts):
        raise fail(path, f"PCD header: WIDTH {width} x HEIGHT {height} != POINTS {npts}")
    return npts


def _read_columns(path: Path, raw: bytes, start: int, mode: str, dtype: np.dtype,
                  names: list[str], counts: list[int], npts: int) -> tuple[dict, bool]:
    """The data body as columns by field name, and whether it was ASCII."""
    if mode == "binary":
        need = npts * dtype.itemsize
        have = len(raw) - start
        if have < need:
            raise fail(
                path,
                f"truncated binary PCD (expected {npts} points = {need} bytes, "
                f"found {have} bytes)",
            )
        rec = np.frombuffer(raw, dtype=dtype, count=npts, offset=start)
        return {nm: rec[nm] for nm in names}, False
    if mode == "ascii":
        return _read_ascii(path, raw[start:], dtype, names, counts, npts), True
    raise fail(path, f"unknown PCD DATA mode {mode!r}")


def _colors(cols: dict, dtype: np.dtype, ascii_rgb: bool, used: set) -> np.ndarray | None:
    """Packed ``rgb``/``rgba`` or separate ``r g b`` as (n, 3) uint8; adds the fields to ``used``."""
    for packed in ("rgb", "rgba"):
        if packed in cols and np.ndim(cols[packed]) == 1:
            used.add(packed)
            return _unpack_rgb(cols[packed], _is_float(dtype, packed), from_text=ascii_rgb)
    if all(c in cols for c in ("r", "g", "b")):
        used.update(("r", "g", "b"))
        return to_uint8_colors(np.stack([cols[c] for c in ("r", "g", "b")], axis=1))
    return None


def _viewpoint(path: Path, header: dict) -> np.ndarray | None:
    """The ``VIEWPOINT`` translation, or None when absent or zero."""
    vp = header.get("VIEWPOINT")
    if not vp:
        return None
    try:
        t = np.array([float(v) for v in vp[:3]])
    except ValueError:
        raise fail(path, f"PCD VIEWPOINT is not numeric: {' '.join(vp)!r}") from None
    if len(t) == 3 and np.any(t != 0.0):
        return t
    return None


def _is_float(dtype: np.dtype, name: str) -> bool:
    return dtype[name].base.kind == "f"


def _read_ascii(path: Path, body: bytes, dtype: np.dtype, names: list[str],
                counts: list[int], npts: int) -> dict[str, np.ndarray]:
    """Parse the ASCII body into columns.

    Float fields stay float64 (text may hold more digits than the declared
    float32); integer fields get their declared type, except packed
    ``rgb``/``rgba`` which stay float64 for :func:`_unpack_rgb`.
    """
    ncol = int(sum(counts))
    lines = body.decode("ascii", errors="replace").splitlines()
    try:
        with warnings.catch_warnings():
            # blank lines are skipped (not counted in max_rows): no need to say so
            warnings.filterwarnings("ignore", message="Input line", category=UserWarning)
            warnings.filterwarnings("ignore", message="loadtxt: input contained no data")
            table = np.loadtxt(lines, dtype=np.float64, ndmin=2, comments="#",
                               max_rows=npts if npts > 0 else None)
    except ValueError as exc:
        raise fail(path, f"malformed ASCII PCD data ({exc})") from None
    if table.size == 0:
        table = np.empty((0, ncol))
    if table.shape[1] != ncol:
        raise fail(path, f"ASCII PCD rows have {table.shape[1]} values, header declares {ncol}")
    if len(table) < npts:
        raise fail(path, f"truncated ASCII PCD (expected {npts} points, found {len(table)})")
    cols = {}
    at = 0
    for nm, ct in zip(names, counts):
        block = table[:, at:at + ct]
        col = block[:, 0] if ct == 1 else block
        base = dtype[nm].base
        if base.kind in "iu" and nm not in ("rgb", "rgba"):
            col = np.rint(col).astype(base.newbyteorder("="))
        cols[nm] = np.ascontiguousarray(col)
        at += ct
    return cols
