"""Mesh readers (``.obj .stl .off``) via trimesh: vertices become points."""

from __future__ import annotations

import io
import logging
import re
import warnings
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.io._registry import fail, make_cloud, register_reader

# trimesh logs parse problems (with tracebacks) at WARNING level; with logging
# not configured, Python's last-resort handler would print them to stderr
# beside stoneline's one-line error.  A NullHandler keeps them for
# applications that configure logging and away from the terminal.
logging.getLogger("trimesh").addHandler(logging.NullHandler())

def _load(source, file_type: str | None = None):
    """``trimesh.load`` without reordering, its numeric warnings kept off stderr."""
    import trimesh

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # e.g. NaN texture coordinates
        # maintain_order keeps every OBJ vertex, in file order (also unreferenced ones)
        return trimesh.load(source, file_type=file_type, process=False, maintain_order=True)


_OBJ_VERTEX = re.compile(rb"^[ \t]*v[ \t]", re.M)
_OBJ_FACE = re.compile(rb"^[ \t]*f[ \t]+([^\r\n]*)", re.M)
_TOKEN_START = re.compile(rb"(?:^|[ \t\n])([-+]?\d+)")


def _check_obj_faces(path: Path) -> None:
    """Refuse OBJ faces that reference vertices the file does not have.

    trimesh sizes arrays by the largest index a face references (with
    ``maintain_order`` an index mask and a float table of three times that):
    one corrupt index (``f 2147483648 2 3``) asks for tens of gigabytes.
    OBJ indices are 1-based, negative ones count back from the last vertex.
    """
    data = path.read_bytes()
    faces = b"\n".join(_OBJ_FACE.findall(data))
    if not faces:
        return
    n_vertices = len(_OBJ_VERTEX.findall(data))
    tokens = _TOKEN_START.findall(faces)
    if not tokens:
        return  # faces without indices: trimesh words that
    longest = max(tokens, key=len)
    if len(longest) > 18:  # beyond int64: corrupt
        bad = longest
    else:
        idx = np.array(tokens).astype(np.int64)
        wrong = np.flatnonzero((idx == 0) | (np.abs(idx) > n_vertices))
        bad = tokens[wrong[0]] if len(wrong) else None
    if bad is not None:
        raise fail(path, f"not a valid OBJ file (a face references vertex "
                         f"{bad.decode('ascii')} but there are {n_vertices} vertices)")


def _geometries(loaded) -> list:
    """Flatten what ``trimesh.load`` returned into a list of geometries."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        return list(loaded.dump())
    if isinstance(loaded, (list, tuple)):
        return [g for item in loaded for g in _geometries(item)]
    return [loaded]


@register_reader(".obj", ".stl", ".off", name="mesh")
def read_mesh(path: Path) -> PointCloud:
    """Read a mesh; its vertices are the points and its triangles ``faces``.

    Parameters
    ----------
    path : Path
        OBJ, STL (ASCII or binary) or OFF.  Loaded with ``process=False`` so
        OBJ and OFF vertices are neither merged nor reordered.  STL stores
        triangle soup (three vertex copies per triangle): its identical
        vertices are merged, in order of first appearance, or every point
        would come six times over.

    Returns
    -------
    cloud : PointCloud
        ``faces`` (m, 3); normals only when the file stored vertex normals
        (OBJ ``vn``), never computed; per-vertex colours when present.
        A file of vertices only (an OBJ point cloud) gives ``faces=None``.
    """
    import trimesh

    fmt = path.suffix[1:].upper()
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if fmt in ("OBJ", "OFF") and b"\x00" in head:
        raise fail(path, f"not a valid {fmt} file (binary content in a text format)")
    solid = head.lstrip().lower().startswith(b"solid")
    if fmt == "STL" and (not solid or b"\x00" in head):
        # binary (some writers start a binary STL's 80-byte header with "solid" too):
        # the size must be that of its triangle count
        size = path.stat().st_size
        count = int.from_bytes(head[80:84], "little") if len(head) >= 84 else -1
        if size != 84 + 50 * count:
            what = f" of {count} triangles" if count >= 0 else ""
            why = "binary content after a 'solid' header" if solid else "no ASCII 'solid' header"
            raise fail(path, f"not a valid STL file ({why}, and its "
                             f"{size} bytes do not make a binary STL{what})")
    if fmt == "OBJ":
        _check_obj_faces(path)
    try:
        try:
            loaded = _load(str(path))
        except ImportError:
            # trimesh guesses the encoding of non-UTF-8 text with charset_normalizer,
            # an optional package: read such text (numbers are ASCII) ourselves
            text = path.read_bytes().decode("utf-8", errors="replace").encode("utf-8")
            loaded = _load(io.BytesIO(text), file_type=fmt.lower())
    except (ValueError, KeyError, IndexError, TypeError, ImportError) as exc:
        raise fail(path, f"not a valid {fmt} file ({type(exc).__name__}: {exc})") from None
    geoms = [g for g in _geometries(loaded) if hasattr(g, "vertices") and len(g.vertices)]
    if not geoms:
        raise fail(path, "mesh file holds zero vertices")
    xyz_parts, face_parts, normal_parts, color_parts = [], [], [], []
    base = 0
    for g in geoms:
        v = np.asarray(g.vertices, dtype=np.float64)
        xyz_parts.append(v)
        f = getattr(g, "faces", None)
        if f is not None and len(f):
            face_parts.append(np.asarray(f, dtype=np.int64) + base)
        cache = getattr(getattr(g, "_cache", None), "cache", {})
        vn = cache.get("vertex_normals") if isinstance(g, trimesh.Trimesh) else None
        normal_parts.append(None if vn is None or np.shape(vn) != v.shape else np.asarray(vn))
        color_parts.append(_vertex_colors(g, len(v)))
        base += len(v)
    xyz = np.concatenate(xyz_parts)
    faces = np.concatenate(face_parts) if face_parts else None
    normals = None
    if all(nv is not None for nv in normal_parts):
        normals = np.concatenate(normal_parts).astype(np.float64)
    colors = None
    if all(c is not None for c in color_parts):
        colors = np.concatenate(color_parts)
    if fmt == "STL":
        xyz, faces, keep = _merge_identical(xyz, faces)
        normals = None if normals is None else normals[keep]
        colors = None if colors is None else colors[keep]
    return make_cloud(path, xyz, normals=normals, colors=colors, faces=faces)


def _merge_identical(xyz: np.ndarray, faces):
    """Merge bit-identical vertices (first appearance kept, in order); remap the faces."""
    _, first, inverse = np.unique(xyz, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    keep = first[order]
    new_faces = None if faces is None else rank[inverse.reshape(-1)][faces]
    return xyz[keep], new_faces, keep


def _vertex_colors(geom, n: int) -> np.ndarray | None:
    """(n, 3) uint8 per-vertex colours the file defined, else None."""
    import trimesh

    if isinstance(geom, trimesh.PointCloud):
        c = geom.colors if len(getattr(geom, "colors", ())) == n else None
    else:
        visual = getattr(geom, "visual", None)
        if visual is None or getattr(visual, "kind", None) != "vertex":
            return None
        c = visual.vertex_colors
    if c is None or len(c) != n:
        return None
    return np.ascontiguousarray(np.asarray(c)[:, :3], dtype=np.uint8)
