"""PLY reader (ASCII and binary, point clouds and meshes) via plyfile."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cloud import PointCloud
from ._registry import fail, make_cloud, native, register_reader, to_uint8_colors

_XYZ = ("x", "y", "z")
_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))
_COLOR_NAMES = (
    ("red", "green", "blue"),
    ("r", "g", "b"),
    ("diffuse_red", "diffuse_green", "diffuse_blue"),
)
_FACE_PROPS = ("vertex_indices", "vertex_index")


def _read_plydata(path: Path):
    """Parse the file with plyfile, memory-mapping fixed-length face lists when possible."""
    from plyfile import PlyData, PlyElementParseError

    # Triangles (then quads) first: those lists can be memory-mapped, which
    # avoids plyfile's per-face Python loop.  Other polygons (or a wrong
    # guess) take plyfile's general path, which also reports real truncation;
    # elements without list properties are memory-mapped on every path.
    for k in (3, 4):
        known = {"face": {p: k for p in _FACE_PROPS}}
        try:
            return PlyData.read(str(path), mmap="c", known_list_len=known)
        except PlyElementParseError as exc:
            if exc.element is None or exc.element.name != "face":
                raise
    return PlyData.read(str(path), mmap="c")


def _element(ply, name: str):
    for el in ply.elements:
        if el.name == name:
            return el
    return None


def _fan_triangulate(polys: np.ndarray) -> np.ndarray:
    """Triangulate polygons as fans.

    Parameters
    ----------
    polys : (m, k) int ndarray or (m,) object ndarray of 1-D int arrays
        Vertex indices of each polygon.

    Returns
    -------
    triangles : (t, 3) int64 ndarray
        ``(v0, v_j, v_j+1)`` for ``j = 1 .. k-2`` of every polygon; polygons
        with fewer than three vertices are dropped.
    """
    if polys.dtype != object:
        polys = np.asarray(polys, dtype=np.int64).reshape(len(polys), -1)
        k = polys.shape[1]
        if k < 3:
            return np.empty((0, 3), np.int64)
        j = np.arange(1, k - 1)
        return np.stack(
            [np.repeat(polys[:, :1], k - 2, axis=1), polys[:, j], polys[:, j + 1]], axis=-1
        ).reshape(-1, 3)
    if len(polys) == 0:
        return np.empty((0, 3), np.int64)
    lengths = np.fromiter(map(len, polys), dtype=np.int64, count=len(polys))
    flat = np.concatenate(polys).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    ntri = np.maximum(lengths - 2, 0)
    owner = np.repeat(np.arange(len(polys)), ntri)
    first_tri = np.concatenate([[0], np.cumsum(ntri)[:-1]])
    j = np.arange(ntri.sum()) - first_tri[owner] + 1
    s = starts[owner]
    return np.stack([flat[s], flat[s + j], flat[s + j + 1]], axis=-1)


def _strips_to_triangles(strips: np.ndarray) -> np.ndarray:
    """Convert triangle strips (``-1`` restarts a strip) to triangles.

    Parameters
    ----------
    strips : (m,) object ndarray of 1-D int arrays, or (m, k) int ndarray
        Each row one or more strips separated by ``-1``.

    Returns
    -------
    triangles : (t, 3) int64 ndarray
        Orientation alternates along a strip as the convention requires;
        degenerate triangles (a repeated index) are dropped.
    """
    rows = list(strips) if strips.dtype == object else list(np.asarray(strips))
    if not rows:
        return np.empty((0, 3), np.int64)
    sep = np.array([-1], np.int64)
    s = np.concatenate([np.concatenate([np.asarray(r, np.int64), sep]) for r in rows])
    if len(s) < 3:
        return np.empty((0, 3), np.int64)
    idx = np.arange(len(s))
    last_sep = np.maximum.accumulate(np.where(s < 0, idx, -1))
    pos = idx - last_sep - 1  # position inside the current strip
    a, b, c = s[:-2], s[1:-1], s[2:]
    ok = (a >= 0) & (b >= 0) & (c >= 0) & (a != b) & (b != c) & (a != c)
    odd = (pos[:-2] % 2) == 1
    tri = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=-1)
    return tri[ok]


@register_reader(".ply", name="PLY")
def read_ply(path: Path) -> PointCloud:
    """Read the ``vertex`` element (and faces) of a PLY file.

    Parameters
    ----------
    path : Path
        ASCII or binary (either endianness) PLY.

    Returns
    -------
    cloud : PointCloud
        ``x y z`` as float64; ``nx ny nz`` -> normals; ``red green blue``
        -> colours (floats in 0..1 scaled to 0..255); every other scalar
        vertex property -> ``fields``; ``face`` (``vertex_indices`` or
        ``vertex_index``, fan-triangulated) or ``tristrips`` -> ``faces``.
    """
    from plyfile import PlyElementParseError, PlyHeaderParseError, PlyListProperty

    try:
        ply = _read_plydata(path)
    except PlyHeaderParseError as exc:
        raise fail(path, f"not a valid PLY file (bad header: {exc})") from None
    except PlyElementParseError as exc:
        kind = "ASCII" if _is_text_ply(path) else "binary"
        if "end-of-file" in exc.message:
            what = _plural(exc.element.name)
            raise fail(
                path,
                f"truncated {kind} PLY (expected {exc.element.count} {what}, found {exc.row})",
            ) from None
        where = f"element {exc.element.name!r} row {exc.row}"
        if exc.prop is not None:
            where += f" property {exc.prop.name!r}"
        raise fail(path, f"malformed {kind} PLY ({exc.message} at {where})") from None
    vertex = _element(ply, "vertex")
    if vertex is None:
        raise fail(path, "PLY file has no 'vertex' element")
    data = vertex.data
    names = [p.name for p in vertex.properties]
    missing = [c for c in _XYZ if c not in names]
    if missing:
        raise fail(path, f"PLY 'vertex' element has no {'/'.join(missing)} property")
    xyz = np.empty((len(data), 3), dtype=np.float64)
    for i, c in enumerate(_XYZ):
        xyz[:, i] = data[c]
    used = set(_XYZ)

    normals = None
    for triple in _NORMAL_NAMES:
        if all(t in names for t in triple):
            normals = np.stack([np.asarray(data[t], dtype=np.float64) for t in triple], axis=1)
            used.update(triple)
            break
    colors = None
    for triple in _COLOR_NAMES:
        if all(t in names for t in triple):
            colors = to_uint8_colors(np.stack([native(data[t]) for t in triple], axis=1))
            used.update(triple)
            break
    scalar_names = {p.name for p in vertex.properties if not isinstance(p, PlyListProperty)}
    fields = {nm: native(data[nm]) for nm in names if nm not in used and nm in scalar_names}

    faces = None
    face_el = _element(ply, "face")
    if face_el is not None and face_el.count > 0:
        prop = next((p for p in _FACE_PROPS if p in face_el.data.dtype.names), None)
        if prop is not None:
            faces = _fan_triangulate(face_el.data[prop])
    else:
        strips = _element(ply, "tristrips")
        if strips is not None and strips.count > 0:
            prop = next((p for p in _FACE_PROPS if p in strips.data.dtype.names), None)
            if prop is not None:
                faces = _strips_to_triangles(strips.data[prop])
    return make_cloud(path, xyz, normals=normals, colors=colors, fields=fields, faces=faces)


def _is_text_ply(path: Path) -> bool:
    with open(path, "rb") as fh:
        head = fh.read(512)
    return b"format ascii" in head


def _plural(element_name: str) -> str:
    return {"vertex": "vertices", "face": "faces"}.get(element_name, f"{element_name!r} elements")
