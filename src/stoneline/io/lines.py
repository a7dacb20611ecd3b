"""Writing feature lines (PLY edges, Wavefront OBJ, 3D DXF) and reading PLY lines.

Every writer takes the same arguments: a list of :class:`~stoneline.method.curves.Polyline`
in local coordinates, the ``offset`` that turns them into global ones
(``global = points + offset``, e.g. :attr:`PointCloud.offset`) and header
comment lines.  Files are written atomically (:func:`atomic_output`).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from stoneline.errors import InvalidParameterError
from stoneline.geometry.chains import chain_edges
from stoneline.geometry.lines import Polyline
from stoneline.io._registry import _check_path, fail
from stoneline.io.writers import atomic_output, write_error, write_output, write_ply
from stoneline.labels import KIND_ACI, KIND_LAYERS, KIND_NAMES

__all__ = ["lines_dxf3d", "read_lines_ply", "write_lines_dxf3d", "write_lines_obj", "write_lines_ply"]

_KIND_CHOICES = [f"{k} ({name})" for k, name in KIND_NAMES.items()]
#: "1 (ridge), 2 (valley) or 3 (boundary)", for messages.
_KINDS_TEXT = ", ".join(_KIND_CHOICES[:-1]) + " or " + _KIND_CHOICES[-1]

#: ``units`` keyword of :func:`write_lines_dxf3d` -> ``$INSUNITS`` code.
DXF_UNITS = {"mm": 4, "cm": 5, "m": 6}

# ezdxf's "fixed metadata" switch is process-global: serialise our toggling.
_EZDXF_LOCK = threading.Lock()


@contextlib.contextmanager
def fixed_dxf_metadata(reproducible: bool = True):
    """Build and save DXF documents with fixed timestamps and GUIDs (or, False, the current ones).

    ezdxf stamps the time and fresh GUIDs both when it creates and when it
    saves a document; its switch is process-global, hence the lock.
    """
    import ezdxf

    with _EZDXF_LOCK:
        saved = ezdxf.options.write_fixed_meta_data_for_testing
        ezdxf.options.write_fixed_meta_data_for_testing = bool(reproducible)
        try:
            yield
        finally:
            ezdxf.options.write_fixed_meta_data_for_testing = saved


def dxf_bytes(doc) -> bytes:
    """The bytes ``doc.saveas`` would write, with the CLASSES section in a fixed order.

    When it saves, ezdxf registers the CLASS entries its DXF version
    requires, then one for each entity type in use by iterating a set,
    whose order changes with Python's string hashing from one process to
    the next.  Registered here first, in ezdxf's order and then sorted,
    they come out the same in every process (a class is registered once).
    The text is encoded as ``saveas`` encodes it (the document's output
    encoding, unknown characters escaped).
    """
    import io

    try:
        from ezdxf.sections.classes import REQ_R2004, REQUIRED_CLASSES

        first = list(REQUIRED_CLASSES.get(doc.dxfversion, REQ_R2004))
    except ImportError:  # pragma: no cover - another ezdxf layout
        first = []
    for name in first + sorted(doc.entitydb.dxf_types_in_use()):
        doc.classes.add_class(name)
    buf = io.StringIO(newline="")
    doc.write(buf)
    return buf.getvalue().replace("\n", os.linesep).encode(doc.output_encoding, errors="dxfreplace")


# --------------------------------------------------------------- validation


def _check_polylines(func: str, polylines, kinds=None) -> list[tuple[np.ndarray, int, bool]]:
    """Validate writer input; return ``(points (m, 3) float64, kind, closed)`` triples.

    ``kinds``: the kind codes allowed (default: the line kinds).

    ``closed`` is normalised to ``closed and m > 2`` (a two-point "loop" has
    no closing segment, as in :meth:`Polyline.segments`).
    """
    if isinstance(polylines, (Polyline, str, bytes, np.ndarray)) or not isinstance(polylines, Iterable):
        raise InvalidParameterError(
            f"{func}: polylines must be a list of Polyline, found {type(polylines).__name__}"
        )
    out = []
    for i, pl in enumerate(list(polylines)):
        if not isinstance(pl, Polyline):
            raise InvalidParameterError(
                f"{func}: polylines[{i}] must be a Polyline, found {type(pl).__name__}"
            )
        try:
            p = np.asarray(pl.points, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"{func}: polylines[{i}].points is not numeric"
            ) from None
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
            raise InvalidParameterError(
                f"{func}: polylines[{i}].points must have shape (m >= 2, 3), found {p.shape}"
            )
        if not np.isfinite(p).all():
            raise InvalidParameterError(f"{func}: polylines[{i}].points holds NaN or infinite values")
        kind = pl.kind
        allowed = KIND_NAMES if kinds is None else kinds
        if isinstance(kind, (bool, np.bool_)) or not isinstance(kind, (int, np.integer)) or int(kind) not in allowed:
            raise InvalidParameterError(
                f"{func}: polylines[{i}].kind must be "
                f"{_KINDS_TEXT if kinds is None else ' or '.join(map(str, kinds))}, found {kind!r}"
            )
        out.append((p, int(kind), bool(pl.closed) and len(p) > 2))
    return out


def _check_offset(func: str, offset) -> np.ndarray:
    """(3,) float64 finite offset, or InvalidParameterError."""
    try:
        off = np.asarray(offset, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{func}: offset must be 3 numbers, found {offset!r}") from None
    if off.shape != (3,) or not np.isfinite(off).all():
        raise InvalidParameterError(f"{func}: offset must be 3 finite numbers, found {offset!r}")
    return off


def _check_comments(func: str, comments) -> list[str]:
    if isinstance(comments, str):
        comments = [comments]
    comments = [str(c) for c in comments]
    for c in comments:
        if "\n" in c or "\r" in c:
            raise InvalidParameterError(f"{func}: comment {c[:40]!r} holds a line break")
    return comments


# --------------------------------------------------------------------- PLY


def write_lines_ply(path: str | os.PathLike, polylines: Sequence[Polyline],
                    offset=(0.0, 0.0, 0.0), comments: Sequence[str] = (), kinds=None) -> None:
    """Write polylines as a binary little-endian PLY of vertices and edges.

    Layout (standard names, opens in MeshLab and CloudCompare)::

        element vertex n     property double x, y, z    (global coordinates)
        element edge e       property int vertex1, vertex2
                             property uchar kind         (1 ridge, 2 valley, 3 boundary)
                             property int polyline       (index in ``polylines``)

    The vertices of each polyline are contiguous and in order; its edges
    join consecutive vertices (``vertex1 -> vertex2`` along the line) and a
    closed polyline's last edge joins its last vertex to its first.

    Parameters
    ----------
    path : str or path-like
        Output file (replaced atomically if it exists).
    polylines : sequence of Polyline
        Each with >= 2 finite points (local coordinates) and kind 1, 2 or 3.
        An empty list writes a file with 0 vertices and 0 edges.
    offset : (3,) float, default=(0, 0, 0)
        Added to every point: the file holds ``points + offset``.
    comments : sequence of str, default=()
        Header comment lines.
    kinds : sequence of int, optional
        The kind codes allowed instead of the line kinds (sections.ply: 0).

    Raises
    ------
    InvalidParameterError
        Invalid polylines, offset or comments, or an unwritable path.

    Notes
    -----
    A closed polyline of only two points gets no closing edge (it would
    repeat the first), so it reads back as open, like
    :meth:`Polyline.segments`.
    """
    func = "write_lines_ply"
    items = _check_polylines(func, polylines, kinds)
    off = _check_offset(func, offset)
    comments = _check_comments(func, comments)
    if items:
        counts = np.array([len(p) for p, _, _ in items], dtype=np.int64)
        closed = np.array([c for _, _, c in items], dtype=bool)
        kinds = np.array([k for _, k, _ in items], dtype=np.uint8)
        xyz = np.concatenate([p for p, _, _ in items]) + off
    else:
        counts = np.zeros(0, np.int64)
        closed = np.zeros(0, bool)
        kinds = np.zeros(0, np.uint8)
        xyz = np.zeros((0, 3))
    n = int(counts.sum())
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    owner = np.repeat(np.arange(len(items), dtype=np.int64), counts)
    # open edges i -> i+1 within a polyline: every vertex but each line's last
    not_last = np.ones(n, dtype=bool)
    not_last[starts + counts - 1] = False
    a = np.flatnonzero(not_last)
    v1, v2, pid = a, a + 1, owner[a]
    if closed.any():
        c = np.flatnonzero(closed)
        v1 = np.concatenate([v1, starts[c] + counts[c] - 1])
        v2 = np.concatenate([v2, starts[c]])
        pid = np.concatenate([pid, c])
        order = np.argsort(pid, kind="stable")  # closing edge last within its polyline
        v1, v2, pid = v1[order], v2[order], pid[order]
    if n >= np.iinfo(np.int32).max:
        raise InvalidParameterError(f"{func}: {n} vertices exceed the int32 indices of PLY")
    edges = {
        "vertex1": v1.astype(np.int32),
        "vertex2": v2.astype(np.int32),
        "kind": kinds[pid],
        "polyline": pid.astype(np.int32),
    }
    vertex = {"x": xyz[:, 0].copy(), "y": xyz[:, 1].copy(), "z": xyz[:, 2].copy()}
    write_ply(path, vertex, comments=comments, edges=edges)


def read_lines_ply(path: str | os.PathLike) -> list[Polyline]:
    """Read polylines from the ``edge`` element of a PLY file.

    Parameters
    ----------
    path : str or path-like
        A PLY (ASCII or binary) with a ``vertex`` element (``x y z``) and an
        ``edge`` element (``vertex1 vertex2``, optionally ``kind`` and
        ``polyline``), e.g. one written by :func:`write_lines_ply`.

    Returns
    -------
    polylines : list of Polyline
        Points in the file's (global) coordinates, float64; no offset is
        subtracted.  With a ``polyline`` property the edges are grouped by
        its value (and by ``kind``) and the list is ordered by it; without,
        edges of the same ``kind`` are chained by connectivity.  Either way
        the order of the vertices along each line comes from the edges (not
        from the vertex order), starting from the end that has an outgoing
        ``vertex1 -> vertex2`` edge (the lowest-numbered vertex for loops),
        lines are split at vertices joined to other than two edges, a chain
        that closes on itself becomes a closed polyline, and self-loops and
        repeated edges are dropped.  ``kind`` is 0 when the file has none.

    Raises
    ------
    InvalidInputError
        Missing, unreadable or malformed file, no ``vertex``/``edge``
        element, missing properties, or edge indices out of range.
    """
    path = Path(path)
    vertex, edge = _line_elements(path)
    xyz, a, b, kind, pid = _line_columns(path, vertex, edge)
    groups, g = np.unique(np.stack([pid, kind], axis=1), axis=0, return_inverse=True)
    chains = chain_edges(a, b, g.reshape(-1), len(xyz))
    chains.sort(key=lambda c: groups[c[2], 0])  # by polyline id, then first edge in the file
    return [Polyline(points=xyz[verts], kind=int(groups[gi, 1]), closed=closed) for verts, closed, gi in chains]


def _line_elements(path: Path):
    """The ``vertex`` and ``edge`` elements of a lines PLY, or one InvalidInputError naming the file."""
    from plyfile import PlyData, PlyElementParseError, PlyHeaderParseError

    try:
        _check_path(path)
    except OSError as exc:
        raise fail(path, f"cannot access ({exc.strerror or exc})") from None
    try:
        ply = PlyData.read(str(path))
    except PlyHeaderParseError as exc:
        raise fail(path, f"not a valid PLY file (bad header: {exc})") from None
    except UnicodeDecodeError:
        raise fail(path, "not a valid PLY file (header is not ASCII text)") from None
    except PlyElementParseError as exc:
        el = exc.element
        if el is not None and "end-of-file" in exc.message:
            raise fail(path, f"truncated PLY (expected {el.count} {el.name} rows, "
                             f"found {exc.row})") from None
        where = f" in element {el.name!r}" if el is not None else ""
        raise fail(path, f"malformed PLY ({exc.message}{where})") from None
    except (OSError, ValueError) as exc:
        raise fail(path, f"cannot read PLY ({exc})") from None
    els = {el.name: el for el in ply.elements}
    if "vertex" not in els:
        raise fail(path, "PLY file has no 'vertex' element")
    if "edge" not in els:
        raise fail(path, "PLY file has no 'edge' element (not a line file)")
    return els["vertex"], els["edge"]


def _line_columns(path: Path, vertex, edge):
    """xyz (float64) and the edges' vertex1, vertex2, kind, polyline (int64; kind and polyline 0 when absent)."""
    from plyfile import PlyListProperty

    def scalar(el, name):
        for p in el.properties:
            if p.name == name:
                if isinstance(p, PlyListProperty):
                    raise fail(path, f"PLY property {el.name}.{name} is a list, expected a scalar")
                return np.asarray(el.data[name])
        return None

    cols = {c: scalar(vertex, c) for c in "xyz"}
    missing = [c for c, v in cols.items() if v is None]
    if missing:
        raise fail(path, f"PLY 'vertex' element has no {'/'.join(missing)} property")
    a, b = scalar(edge, "vertex1"), scalar(edge, "vertex2")
    if a is None or b is None:
        raise fail(path, "PLY 'edge' element has no vertex1/vertex2 properties")
    kind, pid = scalar(edge, "kind"), scalar(edge, "polyline")
    for name, col in (("vertex1", a), ("vertex2", b), ("kind", kind), ("polyline", pid)):
        if col is not None and not np.issubdtype(col.dtype, np.integer):
            raise fail(path, f"PLY property edge.{name} has type {col.dtype}, expected an integer")
    nv = vertex.count
    a, b = a.astype(np.int64), b.astype(np.int64)
    bad = (a < 0) | (a >= nv) | (b < 0) | (b >= nv)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise fail(path, f"edge {i} refers to vertex {int(a[i]) if not 0 <= a[i] < nv else int(b[i])}, "
                         f"but the file has {nv} vertices (indices 0..{nv - 1})")
    xyz = np.stack([np.asarray(cols[c], dtype=np.float64) for c in "xyz"], axis=1)
    kind = np.zeros(len(a), np.int64) if kind is None else kind.astype(np.int64)
    pid = np.zeros(len(a), np.int64) if pid is None else pid.astype(np.int64)
    return xyz, a, b, kind, pid


# --------------------------------------------------------------------- OBJ


def write_lines_obj(path: str | os.PathLike, polylines: Sequence[Polyline],
                    offset=(0.0, 0.0, 0.0), comments: Sequence[str] = ()) -> None:
    """Write polylines as a Wavefront OBJ of ``v`` and ``l`` records.

    Comments come first as ``# ...`` lines; then one object per kind present
    (``o ridge``, ``o valley``, ``o boundary``, in that order), each with
    the ``v x y z`` records (global coordinates, ``%.17g`` so that every
    float64 reads back exactly) and one ``l i j k ...`` record per
    polyline (1-based indices over the whole file; a closed polyline
    repeats its first index at the end).  Within a kind the polylines keep
    their order in the list.

    Parameters
    ----------
    path : str or path-like
        Output file (UTF-8 text, replaced atomically if it exists).
    polylines : sequence of Polyline
        Each with >= 2 finite points (local coordinates) and kind 1, 2 or 3.
        An empty list writes only the comments.
    offset : (3,) float, default=(0, 0, 0)
        Added to every point.
    comments : sequence of str, default=()
        One ``#`` line each.

    Raises
    ------
    InvalidParameterError
        Invalid polylines, offset or comments, or an unwritable path.
    """
    func = "write_lines_obj"
    items = _check_polylines(func, polylines)
    off = _check_offset(func, offset)
    comments = _check_comments(func, comments)
    path = Path(path)
    try:
        with atomic_output(path) as tmp:
            with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                for c in comments:
                    fh.write(f"# {c}\n" if c else "#\n")
                base = 1
                for kind, name in KIND_NAMES.items():
                    mine = [(p, closed) for p, k, closed in items if k == kind]
                    if not mine:
                        continue
                    fh.write(f"o {name}\n")
                    xyz = np.concatenate([p for p, _ in mine]) + off
                    np.savetxt(fh, xyz, fmt="v %.17g %.17g %.17g")
                    for p, closed in mine:
                        idx = range(base, base + len(p))
                        line = " ".join(map(str, idx))
                        fh.write(f"l {line} {base}\n" if closed else f"l {line}\n")
                        base += len(p)
    except OSError as exc:
        raise write_error(path, exc) from None


# --------------------------------------------------------------------- DXF


def lines_dxf3d(polylines: Sequence[Polyline],
                offset=(0.0, 0.0, 0.0), comments: Sequence[str] = (), *,
                units: str | None = None, reproducible: bool = True) -> bytes:
    """Polylines as 3D POLYLINE entities of a DXF R2010 drawing (ezdxf): the file's bytes.

    Layers ``RIDGE`` (red, ACI 1), ``VALLEY`` (blue, ACI 5) and ``BOUNDARY``
    (green, ACI 3) always exist; each polyline becomes one 3D POLYLINE on
    its kind's layer, in list order, with the closed flag set for loops.
    Coordinates are global (``points + offset``), written exactly.

    Parameters
    ----------
    polylines : sequence of Polyline
        Each with >= 2 finite points (local coordinates) and kind 1, 2 or 3.
        An empty list writes a drawing with the three empty layers.
    offset : (3,) float, default=(0, 0, 0)
        Added to every point.
    comments : sequence of str, default=()
        Stored as DXF custom drawing properties ``comment1``, ``comment2``,
        ... (header ``$CUSTOMPROPERTYTAG``/``$CUSTOMPROPERTY``, shown by
        AutoCAD under Drawing Properties > Custom).
    units : {'mm', 'cm', 'm'}, optional
        Sets ``$INSUNITS`` (4, 5, 6); by default the drawing is unitless (0).
    reproducible : bool, default=True
        Write fixed timestamps (2000-01-01) and GUIDs in the header, so that
        the same input gives a byte-identical file.  False writes the
        current time and fresh GUIDs, as CAD programs do.

    Raises
    ------
    InvalidParameterError
        Invalid polylines, offset, comments or units.
    """
    return _lines_dxf3d("lines_dxf3d", polylines, offset, comments, units, reproducible)


def _lines_dxf3d(func, polylines, offset, comments, units, reproducible) -> bytes:
    items = _check_polylines(func, polylines)
    off = _check_offset(func, offset)
    comments = _check_comments(func, comments)
    if units is not None and units not in DXF_UNITS:
        raise InvalidParameterError(
            f"{func}: units must be one of {', '.join(map(repr, DXF_UNITS))} or None, found {units!r}"
        )
    with fixed_dxf_metadata(reproducible):
        import ezdxf

        code = DXF_UNITS[units] if units is not None else 0
        doc = ezdxf.new("R2010", setup=False, units=code)
        for kind, layer in KIND_LAYERS.items():
            doc.layers.add(layer, color=KIND_ACI[kind])
        for i, c in enumerate(comments, start=1):
            doc.header.custom_vars.append(f"comment{i}", c)
        msp = doc.modelspace()
        for p, kind, closed in items:
            msp.add_polyline3d((p + off).tolist(), close=closed, dxfattribs={"layer": KIND_LAYERS[kind]})
        return dxf_bytes(doc)


def write_lines_dxf3d(path: str | os.PathLike, polylines: Sequence[Polyline],
                      offset=(0.0, 0.0, 0.0), comments: Sequence[str] = (), *,
                      units: str | None = None, reproducible: bool = True) -> None:
    """Write :func:`lines_dxf3d` of the polylines to ``path`` (replaced atomically if it exists).

    Raises
    ------
    InvalidParameterError
        As :func:`lines_dxf3d`, or an unwritable path.
    """
    write_output(path, _lines_dxf3d("write_lines_dxf3d", polylines, offset, comments, units, reproducible))
