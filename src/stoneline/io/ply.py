"""PLY reader (ASCII and binary, point clouds and meshes) via plyfile."""

from __future__ import annotations

import io as _io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.errors import InvalidInputError
from stoneline.io._registry import fail, make_cloud, native, register_reader, to_uint8_colors

_XYZ = ("x", "y", "z")
_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))
_COLOR_NAMES = (
    ("red", "green", "blue"),
    ("r", "g", "b"),
    ("diffuse_red", "diffuse_green", "diffuse_blue"),
)
_FACE_PROPS = ("vertex_indices", "vertex_index")

_PLY_DTYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}

_PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")

#: Largest PLY header accepted (bytes).
MAX_HEADER = 1 << 20


@dataclass(frozen=True)
class PlyProperty:
    """One property of a PLY element.

    ``dtype`` is the numpy code of a scalar (``"f4"``) or of a list's items;
    ``count_dtype`` is the numpy code of a list's length, None for a scalar.
    """

    name: str
    dtype: str
    count_dtype: str | None = None

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None


@dataclass(frozen=True)
class PlyElement:
    """One element of a PLY header: its name, row count and properties (in file order)."""

    name: str
    count: int
    properties: tuple[PlyProperty, ...]


@dataclass(frozen=True)
class PlyHeader:
    """A parsed PLY header: the format, the elements and the byte where the data starts."""

    format: str  # "ascii", "binary_little_endian" or "binary_big_endian"
    elements: tuple[PlyElement, ...]
    data_offset: int

    def element(self, name: str) -> PlyElement | None:
        """The first element called ``name``, or None."""
        return next((el for el in self.elements if el.name == name), None)


def read_ply_header(path: Path) -> PlyHeader:
    """Parse the header of the PLY file ``path`` (the one PLY header parser).

    Raises
    ------
    InvalidInputError
        "not a valid PLY file (bad header: ...)" naming what is wrong, or
        "(header is not ASCII text)".
    """
    def bad(why: str):
        return fail(path, f"not a valid PLY file (bad header: {why})")

    with open(path, "rb") as fh:
        magic = fh.readline(16)
        if magic.rstrip(b"\r\n") != b"ply":
            raise bad("no 'ply' magic line")
        fmt = None
        elements: list[tuple[str, int, list[PlyProperty]]] = []
        while True:
            raw = fh.readline(MAX_HEADER)
            if not raw:
                raise bad("no end_header line")
            if fh.tell() > MAX_HEADER:
                raise bad(f"header longer than {MAX_HEADER} bytes")
            try:
                line = raw.decode("ascii").strip()
            except UnicodeDecodeError:
                raise fail(path, "not a valid PLY file (header is not ASCII text)") from None
            tok = line.split()
            if not tok or tok[0] in ("comment", "obj_info"):
                continue
            if tok[0] == "end_header":
                break
            if tok[0] == "format":
                if len(tok) != 3 or tok[1] not in _PLY_FORMATS:
                    raise bad(f"unknown format line {line!r}")
                fmt = tok[1]
            elif tok[0] == "element":
                if len(tok) != 3 or not tok[2].isdigit():
                    raise bad(f"malformed element line {line!r}")
                elements.append((tok[1], int(tok[2]), []))
            elif tok[0] == "property":
                if not elements:
                    raise bad("property before any element")
                elements[-1][2].append(_property(tok, line, bad))
            else:
                raise bad(f"unexpected line {line!r}")
        data_offset = fh.tell()
    if fmt is None:
        raise bad("no format line")
    return PlyHeader(fmt, tuple(PlyElement(n, c, tuple(p)) for n, c, p in elements), data_offset)


def _property(tok: list[str], line: str, bad) -> PlyProperty:
    """The property of a header line split into ``tok``."""
    if len(tok) == 3 and tok[1] in _PLY_DTYPES:
        return PlyProperty(tok[2], _PLY_DTYPES[tok[1]])
    if len(tok) == 5 and tok[1] == "list" and tok[2] in _PLY_DTYPES and tok[3] in _PLY_DTYPES:
        return PlyProperty(tok[4], _PLY_DTYPES[tok[3]], _PLY_DTYPES[tok[2]])
    raise bad(f"malformed property line {line!r}")


def _header_or_none(path: Path) -> PlyHeader | None:
    """The header of ``path``, or None when it does not parse (left to plyfile to word)."""
    try:
        return read_ply_header(path)
    except InvalidInputError:
        return None


def ply_has_edges(path: Path) -> bool:
    """Whether ``path`` is a PLY whose header declares an ``edge`` element (a lines file)."""
    path = Path(path)
    if path.suffix.lower() != ".ply" or not path.is_file():
        return False
    header = _header_or_none(path)
    return header is not None and header.element("edge") is not None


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
    got = _read_ascii_fast(path)
    if got is None:
        got = _read_with_plyfile(path)
    cols, faces = got
    missing = [c for c in _XYZ if c not in cols]
    if missing:
        raise fail(path, f"PLY 'vertex' element has no {'/'.join(missing)} property")
    xyz = np.stack([np.asarray(cols[c], dtype=np.float64) for c in _XYZ], axis=1)
    used = set(_XYZ)
    normals = None
    for triple in _NORMAL_NAMES:
        if all(t in cols for t in triple):
            normals = np.stack([np.asarray(cols[t], dtype=np.float64) for t in triple], axis=1)
            used.update(triple)
            break
    colors = None
    for triple in _COLOR_NAMES:
        if all(t in cols for t in triple):
            colors = to_uint8_colors(np.stack([native(cols[t]) for t in triple], axis=1))
            used.update(triple)
            break
    fields = {nm: native(col) for nm, col in cols.items() if nm not in used}
    return make_cloud(path, xyz, normals=normals, colors=colors, fields=fields, faces=faces)


def _check_element_sizes(path: Path) -> None:
    """Refuse element counts the file is too short to hold, before plyfile allocates them.

    plyfile allocates every element before it reads a row: for an element
    with a list property an object array of ``count`` entries, filled with
    None, which for a corrupt count (2**31 faces in a 1 KiB file) takes
    minutes and gigabytes.  Each row takes at least the bytes of its scalars
    and list counts (binary) or two characters per property (ASCII).  Other
    elements, and a header this cannot parse, are left to plyfile, which
    counts exactly and words the error.
    """
    header = _header_or_none(path)
    if header is None:
        return
    remaining = path.stat().st_size - header.data_offset
    kind = "ASCII" if header.format == "ascii" else "binary"
    for el in header.elements:
        row_bytes = sum(np.dtype(p.count_dtype or p.dtype).itemsize for p in el.properties)
        least = 2 * len(el.properties) if header.format == "ascii" else row_bytes
        if least and el.count * least > remaining + 1:  # (+1: a last line without newline)
            if not any(p.is_list for p in el.properties):
                return  # no list property: plyfile allocates lazily and counts exactly
            room = max(remaining + 1, 0) // least
            found = "found 0" if room == 0 else f"the rest of the file holds at most {room}"
            raise fail(path, f"truncated {kind} PLY (expected {el.count} {_plural(el.name)}, {found})")
        remaining -= el.count * least


def _read_with_plyfile(path: Path) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Vertex columns (scalar properties, in file order) and triangles, via plyfile."""
    from plyfile import PlyElementParseError, PlyHeaderParseError, PlyListProperty

    _check_element_sizes(path)
    try:
        with warnings.catch_warnings():
            # plyfile parses each ASCII row with np.loadtxt, which warns about an
            # empty row before plyfile reports the problem (as an exception)
            warnings.filterwarnings("ignore", message="loadtxt: input contained no data")
            ply = _read_plydata(path)
    except PlyHeaderParseError as exc:
        raise fail(path, f"not a valid PLY file (bad header: {exc})") from None
    except UnicodeDecodeError:
        raise fail(path, "not a valid PLY file (header is not ASCII text)") from None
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
    cols = {
        p.name: vertex.data[p.name]
        for p in vertex.properties
        if not isinstance(p, PlyListProperty)
    }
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
    return cols, faces


def _read_ascii_fast(path: Path) -> tuple[dict[str, np.ndarray], np.ndarray | None] | None:
    """Vectorised reader for the common ASCII PLY layout, or None to use plyfile.

    plyfile parses ASCII bodies line by line in Python (several seconds per
    million points).  This handles, with ``np.loadtxt``, an ASCII file whose
    first element is ``vertex`` with scalar properties only, optionally
    followed by a ``face`` element with one list property whose rows all
    have the same length.  Anything else, and any parse problem, returns
    None so that plyfile reads the file (and reports errors precisely).
    Float properties are kept as float64 text values.
    """
    header = _header_or_none(path)
    if header is None or header.format != "ascii" or not header.elements:
        return None
    vertex, *rest = header.elements
    if vertex.name != "vertex" or vertex.count <= 0 or any(p.is_list for p in vertex.properties):
        return None
    vprops = [(p.name, p.dtype) for p in vertex.properties]
    if len({n for n, _ in vprops}) != len(vprops):
        return None
    nv = vertex.count
    face = None
    if len(rest) == 1 and rest[0].name == "face" and len(rest[0].properties) == 1:
        face = rest[0]
        if face.properties[0].name not in _FACE_PROPS or not face.properties[0].is_list:
            return None
    elif rest:
        return None
    with open(path, "rb") as fh:
        fh.seek(header.data_offset)
        body = fh.read()
    # Split the body after the nv-th line, without a Python loop over lines.
    newlines = np.flatnonzero(np.frombuffer(body, dtype=np.uint8) == 10)
    if len(newlines) < nv:
        if len(newlines) == nv - 1 and body and not body.endswith(b"\n"):
            newlines = np.append(newlines, len(body))
        else:
            return None  # truncated: plyfile reports it
    line_len = np.diff(np.concatenate([[-1], newlines[:nv]])) - 1
    if (line_len < 3).any():
        return None  # blank lines: leave the counting to plyfile
    cut = int(newlines[nv - 1]) + 1
    try:
        with warnings.catch_warnings():
            # np.loadtxt warns about blank or empty input (not counted in max_rows):
            # an odd layout, left to plyfile like any other
            warnings.simplefilter("error", UserWarning)
            table, faces = _ascii_tables(body, cut, nv, vprops, face)
    except (ValueError, UnicodeDecodeError, UserWarning):
        return None
    if table is None:
        return None
    cols = {}
    for i, (name, dt) in enumerate(vprops):
        col = table[:, i]
        if np.dtype(dt).kind != "f":
            col = col.astype(dt)
        cols[name] = col
    return cols, faces


def _ascii_tables(body: bytes, cut: int, nv: int, vprops: list, face):
    """The vertex table and triangles of :func:`_read_ascii_fast`; ``(None, None)`` if irregular."""
    table = np.loadtxt(_io.StringIO(body[:cut].decode("ascii")), dtype=np.float64,
                       ndmin=2, comments=None)
    if table.shape != (nv, len(vprops)):
        return None, None
    faces = None
    if face is not None and face.count > 0:
        ftab = np.loadtxt(_io.StringIO(body[cut:].decode("ascii")), dtype=np.int64,
                          max_rows=face.count, ndmin=2, comments=None)
        if len(ftab) != face.count or ftab.shape[1] < 1:
            return None, None
        if not (ftab[:, 0] == ftab.shape[1] - 1).all():
            return None, None
        faces = _fan_triangulate(ftab[:, 1:])
    return table, faces


def _is_text_ply(path: Path) -> bool:
    header = _header_or_none(path)
    return header is not None and header.format == "ascii"


def _plural(element_name: str) -> str:
    return {"vertex": "vertices", "face": "faces"}.get(element_name, f"{element_name!r} elements")
