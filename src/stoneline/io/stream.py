"""Streaming, chunked reading of point files larger than memory.

:func:`open_source` inspects a file (its header only, plus a small colour
probe) and returns a :class:`PointSource`; :func:`iter_chunks` then yields the
points in consecutive index ranges, holding one chunk in memory at a time, and
:func:`read_rows` reads one range.  Coordinates are *global* float64 (no
offset subtracted): a caller tiling a large cloud chooses one offset for the
whole file itself (e.g. :func:`stoneline.cloud.choose_offset` of the tiles'
bounds).

Formats
-------
``LAS`` (``.las``/``.laz``)
    Read with ``laspy.open`` + ``seek`` + ``read_points``; LAZ seeks through
    its chunk table (lazrs backend).  Coordinates ``X * scale + offset`` in
    float64, exactly as :func:`read_cloud` computes them.
``PLY`` (binary, either endianness)
    The header is parsed here; the ``vertex`` element is memory-mapped one
    chunk-sized window at a time (:class:`numpy.memmap` with a structured
    dtype), so memory, and the resident set, stay bounded by one chunk.  Any
    property order and types, other scalar properties, elements before
    ``vertex`` without list properties are fine.
``NPY``
    The ``.npy`` header is read with :mod:`numpy.lib.format`; rows are
    memory-mapped per chunk window like PLY.  Numeric ``(n, >=3)`` arrays
    (C or Fortran order; columns 0-2 are ``x y z``) and structured arrays
    with ``x y z`` fields, as :func:`read_cloud` accepts them.
``memory`` (everything else)
    E57, PCD, text, meshes, ASCII PLY, a PLY whose vertex element follows
    (or contains) a list property, a multi-dimensional Fortran-ordered
    structured ``.npy``: **not streaming**.  The file is read once with
    :func:`read_cloud` when the source is opened (the cloud is cached in the
    source) and chunks are slices of its global coordinates.  Refused with
    ``allow_memory=False``.

Colours
-------
Chunks carry ``(m, 3)`` uint8 colours when the file has them, converted with
the rules of :func:`read_cloud` (LAS: 16-bit values shifted ``>> 8`` when any
exceeds 255; other types: :func:`~stoneline.io._registry.to_uint8_colors`).
Those rules look at all values, which a stream cannot do, so the choice
(shift or not; for float channels: 0..1 scaled, 16-bit-like, or rounded) is
made **once per file when the source is opened**, from the first
:data:`COLOR_PROBE_POINTS` points, and applied to every chunk (values that
no longer fit are clipped to 0..255).  For files no larger than the probe
the colours equal :func:`read_cloud`'s exactly; uint8 channels are always
exact.

NaN coordinates are passed through unchanged.  Concatenating the chunks of a
LAS/LAZ, binary PLY or NPY file gives bitwise the global coordinates
:func:`read_cloud` computes (``cloud.xyz + cloud.offset`` before its
offset was subtracted).
"""

from __future__ import annotations

import functools
import operator
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.io._registry import checked_input, fail, native, one_line, read_cloud
from stoneline.io.las import open_las
from stoneline.io.npy import read_npy_header
from stoneline.io.ply import _COLOR_NAMES as _PLY_COLOR_NAMES
from stoneline.io.ply import read_ply_header

#: Points read when a source is opened to decide how colours are converted.
COLOR_PROBE_POINTS = 1_000_000

_STREAM_HINT = "cannot be streamed; convert to LAS/LAZ, binary PLY or NPY"

_NPY_COLOR_NAMES = (("red", "green", "blue"), ("r", "g", "b"))

Chunk = tuple[int, np.ndarray, "np.ndarray | None"]


# ----------------------------------------------------------------- layouts


@dataclass(frozen=True)
class _LasLayout:
    scales: tuple[float, float, float]
    offsets: tuple[float, float, float]
    color_shift: bool  # 16-bit colours -> >> 8


@dataclass(frozen=True)
class _MappedLayout:
    """A table of ``count`` fixed-size records at byte ``offset`` (PLY, NPY)."""

    dtype: np.dtype  # one record (structured), or one element for plain NPY
    offset: int
    # For structured records: the x/y/z field names and colour field names.
    xyz_names: tuple[str, str, str] | None = None
    color_names: tuple[str, str, str] | None = None
    color_mode: str | None = None
    # For plain numeric NPY: columns per row and whether Fortran-ordered.
    ncols: int = 0
    fortran: bool = False


class _MemoryLayout:
    """A whole cloud read into memory.  Pickled, it carries only its path: a
    worker process reads the file itself (once, :func:`_read_whole`) instead of
    receiving the cloud through the scheduler."""

    def __init__(self, path: Path, cloud=None):
        self.path = Path(path)
        self._cloud = cloud

    @property
    def cloud(self):
        if self._cloud is None:
            st = self.path.stat()
            self._cloud = _read_whole(str(self.path), st.st_mtime_ns, st.st_size)
        return self._cloud

    def __getstate__(self):
        return {"path": self.path}

    def __setstate__(self, state):
        self.path, self._cloud = state["path"], None


@functools.lru_cache(maxsize=1)
def _read_whole(path: str, mtime_ns: int, size: int):
    """The cloud of a non-streamable file, read once per process (keyed by path, time and size)."""
    from stoneline.io._registry import read_cloud

    return read_cloud(path)


@dataclass(frozen=True)
class PointSource:
    """A point file opened for chunked reading (see :func:`open_source`).

    Parameters
    ----------
    path : Path
        The file.
    count : int
        Number of points (vertices) in the file.
    format : str
        ``"LAS"`` (LAS or LAZ), ``"PLY"`` (binary), ``"NPY"``, or
        ``"memory"`` for a file read whole into memory (not streamed).
    has_colors : bool
        Whether chunks carry colours.

    Notes
    -----
    The source holds no open file: each :func:`iter_chunks` call reopens
    ``path``, so a source can be pickled and shared by worker processes
    (a ``"memory"`` source pickles as its path only: each worker process
    reads the file itself, once).  Equality and
    hashing use the four public fields only.
    """

    path: Path
    count: int
    format: str
    has_colors: bool
    _layout: Any = field(default=None, repr=False, compare=False)


# ------------------------------------------------------------ public API


def open_source(path: str | os.PathLike, *, allow_memory: bool = True) -> PointSource:
    """Open a point file for chunked reading.

    Parameters
    ----------
    path : str or path-like
        Any format :func:`~stoneline.io.read_cloud` reads; LAS/LAZ, binary
        PLY and NPY are streamed, others are read whole (``format="memory"``).
    allow_memory : bool, default=True
        When False, a file that cannot be streamed raises instead of being
        read into memory.

    Returns
    -------
    source : PointSource

    Raises
    ------
    InvalidInputError
        Unknown extension, missing/unreadable/empty file, malformed header,
        truncated data (the header promises more points than the file holds),
        zero points, or a non-streamable file with ``allow_memory=False``.
        The message is one line starting with the path.
    """
    path, ext, fmt = checked_input(path)
    opener = _OPENERS.get(ext)
    if opener is None:
        source = None
        reason = f"{fmt} file"
    else:
        source, reason = _guard(path, fmt, opener, path)
    if source is not None:
        return source
    if not allow_memory:
        raise fail(path, f"{reason} {_STREAM_HINT}")
    cloud = read_cloud(path)
    return PointSource(path, len(cloud), "memory", cloud.colors is not None,
                       _MemoryLayout(path, cloud))


#: Bytes per point assumed for a file whose header holds no point count
#: (text, meshes, E57, PCD, ASCII PLY): about one short text record.
ESTIMATE_BYTES_PER_POINT = 12


def count_points(path: str | os.PathLike) -> tuple[int, bool]:
    """How many points ``path`` holds, from its header alone (no point is read).

    Returns
    -------
    count : int
        LAS/LAZ, binary PLY and NPY: the header's count.  Other formats:
        an estimate, the file size over :data:`ESTIMATE_BYTES_PER_POINT`.
    exact : bool
        Whether ``count`` is the header's.  A header this cannot parse gives
        the estimate too: the reader then explains what is wrong with it.

    Raises
    ------
    InvalidInputError
        An unknown extension, or a file that is missing or unreadable.
    """
    path, ext, fmt = checked_input(path)
    opener = _OPENERS.get(ext)
    try:  # the header alone: no colour probe
        source = None if opener is None else _guard(path, fmt, opener, path, False)[0]
    except InvalidInputError:
        source = None
    if source is not None:
        return source.count, True
    return max(1, path.stat().st_size // ESTIMATE_BYTES_PER_POINT), False


def iter_chunks(
    source: PointSource | str | os.PathLike,
    chunk_size: int = 1_000_000,
    start: int = 0,
    stop: int | None = None,
) -> Iterator[Chunk]:
    """Yield the points of ``source`` in consecutive chunks.

    Parameters
    ----------
    source : PointSource or path
        From :func:`open_source` (a path is opened with its defaults).
    chunk_size : int, default=1_000_000
        Points per chunk (the last one may be shorter).
    start, stop : int
        The index range to read, ``0 <= start <= stop <= count``; ``stop``
        defaults to ``count``.  Chunks are ``[start + k * chunk_size, ...)``
        clipped to ``stop``; ``start`` may be any index.

    Yields
    ------
    first : int
        Index of the chunk's first point in the file.
    xyz : (m, 3) float64 ndarray
        Global coordinates (NaN kept).
    colors : (m, 3) uint8 ndarray or None
        ``None`` when the file has no colours.

    Raises
    ------
    InvalidParameterError
        ``chunk_size`` not a positive integer, ``start``/``stop`` out of range.
    InvalidInputError
        The file cannot be read (e.g. it changed or was truncated since it
        was opened); one line starting with the path.

    Notes
    -----
    Only one chunk is held at a time (for ``"memory"`` sources the whole
    cloud is already in memory).  The same file, chunk size and range give
    the same chunks every time.
    """
    if not isinstance(source, PointSource):
        source = open_source(source)
    chunk_size = _positive_int("chunk_size", chunk_size)
    start, stop = _check_range(source, start, stop)
    if start == stop:
        return iter(())
    reader = {"LAS": _las_chunks, "PLY": _mapped_chunks, "NPY": _mapped_chunks,
              "memory": _memory_chunks}[source.format]
    return _guarded_iter(source.path, source.format,
                         reader(source, chunk_size, start, stop))


def read_rows(source: PointSource | str | os.PathLike, start: int,
              stop: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Read the points ``start .. stop - 1`` of ``source`` in one piece.

    Parameters
    ----------
    source : PointSource or path
    start, stop : int
        ``0 <= start <= stop <= count``.

    Returns
    -------
    xyz : (stop - start, 3) float64 ndarray
        Global coordinates.
    colors : (stop - start, 3) uint8 ndarray or None
    """
    if not isinstance(source, PointSource):
        source = open_source(source)
    start, stop = _check_range(source, start, stop)
    n = stop - start
    chunks = list(iter_chunks(source, max(n, 1), start, stop))
    if not chunks:
        colors = np.empty((0, 3), np.uint8) if source.has_colors else None
        return np.empty((0, 3), np.float64), colors
    (_, xyz, colors), = chunks
    return xyz, colors


# ------------------------------------------------------------- helpers


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool):
        raise InvalidParameterError(f"{name} must be a positive integer, got {value!r}")
    try:
        value = operator.index(value)
    except TypeError:
        raise InvalidParameterError(
            f"{name} must be a positive integer, got {value!r}") from None
    if value <= 0:
        raise InvalidParameterError(f"{name} must be a positive integer, got {value}")
    return value


def _check_range(source: PointSource, start, stop) -> tuple[int, int]:
    def as_int(name, value):
        if isinstance(value, bool):
            value = None
        try:
            return operator.index(value)
        except TypeError:
            raise InvalidParameterError(f"{name} must be an integer, got {value!r}") from None

    start = as_int("start", start)
    stop = source.count if stop is None else as_int("stop", stop)
    if not 0 <= start <= stop <= source.count:
        raise InvalidParameterError(
            f"need 0 <= start <= stop <= {source.count} (points in {source.path}), "
            f"got start={start}, stop={stop}")
    return start, stop


def _translate(path: Path, fmt: str, exc: BaseException) -> InvalidInputError:
    """The :class:`InvalidInputError` for a library error, as read_cloud words it."""
    if isinstance(exc, PermissionError):
        return fail(path, "permission denied")
    if isinstance(exc, MemoryError):
        return fail(path, f"not a valid {fmt} file (implausible size, out of memory)")
    msg = one_line(exc) or type(exc).__name__
    if len(msg) > 300:
        msg = msg[:297] + "..."
    return fail(path, f"cannot read {fmt} file: {msg}")


def _guard(path: Path, fmt: str, func, *args):
    """Call ``func(*args)``, turning any library error into an InvalidInputError."""
    try:
        with np.errstate(all="ignore"):  # as read_cloud: values are converted, not judged
            return func(*args)
    except (InvalidInputError, KeyboardInterrupt, SystemExit, GeneratorExit):
        raise
    except BaseException as exc:  # lazrs/pyo3 panics are BaseException subclasses
        raise _translate(path, fmt, exc) from exc


def _guarded_iter(path: Path, fmt: str, gen: Iterator[Chunk]) -> Iterator[Chunk]:
    """``gen`` with library errors raised while producing a chunk translated."""
    try:
        while True:
            try:
                with np.errstate(all="ignore"):
                    item = next(gen)
            except StopIteration:
                return
            except (InvalidInputError, KeyboardInterrupt, SystemExit, GeneratorExit):
                raise
            except BaseException as exc:  # as in _guard
                raise _translate(path, fmt, exc) from exc
            yield item
    finally:
        gen.close()


def _color_mode(rgb: np.ndarray) -> str:
    """How to convert colour channels to uint8, decided from a probe.

    Mirrors :func:`~stoneline.io._registry.to_uint8_colors` (applied to the
    probe it gives the same result).
    """
    if rgb.dtype == np.uint8:
        return "uint8"
    if np.issubdtype(rgb.dtype, np.integer) or rgb.dtype == np.bool_:
        return "shift" if rgb.size and rgb.astype(np.int64).max() > 255 else "int"
    vals = np.nan_to_num(rgb.astype(np.float64), nan=0.0, posinf=255.0, neginf=0.0)
    if vals.size and vals.min() >= 0.0 and vals.max() <= 1.0:
        return "unit"
    if (vals.size and 255.0 < vals.max() <= 65535.0
            and bool(np.all(vals == np.rint(vals)))):
        return "sixteen"
    return "round"


def _apply_color_mode(rgb: np.ndarray, mode: str) -> np.ndarray:
    """Convert ``rgb`` (m, 3) to uint8 with a mode from :func:`_color_mode`."""
    if mode == "uint8":
        return np.ascontiguousarray(rgb, dtype=np.uint8)
    if mode in ("int", "shift"):
        vals = rgb.astype(np.int64)
        if mode == "shift":
            vals >>= 8
        return np.clip(vals, 0, 255).astype(np.uint8)
    vals = np.nan_to_num(rgb.astype(np.float64), nan=0.0, posinf=255.0, neginf=0.0)
    if mode == "unit":
        vals = vals * 255.0
    elif mode == "sixteen":
        vals = np.floor(vals / 256.0)
    return np.clip(np.rint(vals), 0, 255).astype(np.uint8)


def _memory_chunks(source: PointSource, chunk_size: int, start: int,
                   stop: int) -> Iterator[Chunk]:
    cloud = source._layout.cloud
    for a in range(start, stop, chunk_size):
        b = min(a + chunk_size, stop)
        colors = None if cloud.colors is None else np.array(cloud.colors[a:b], np.uint8)
        yield a, cloud.xyz[a:b] + cloud.offset, colors


# ------------------------------------------------------------------ LAS


def _open_las(path: Path, probe: bool = True) -> tuple[PointSource | None, str]:
    with open_las(path) as reader:
        hdr = reader.header
        count = int(hdr.point_count)
        dims = set(hdr.point_format.dimension_names)
        has_colors = {"red", "green", "blue"} <= dims
        shift = False
        if has_colors and probe:
            # no seek: a fresh reader is at point 0, and lazrs only notices a LAZ
            # point count overstated within the last chunk when it decompresses
            # from a chunk's start without seeking
            probe = reader.read_points(min(count, COLOR_PROBE_POINTS))
            shift = len(probe) > 0 and any(
                int(np.asarray(probe[c]).max()) > 255 for c in ("red", "green", "blue"))
            del probe
        layout = _LasLayout(
            tuple(float(s) for s in hdr.scales),
            tuple(float(o) for o in hdr.offsets),
            shift,
        )
    return PointSource(path, count, "LAS", has_colors, layout), ""


def _las_chunks(source: PointSource, chunk_size: int, start: int,
                stop: int) -> Iterator[Chunk]:
    import laspy

    lay: _LasLayout = source._layout
    scales = np.asarray(lay.scales, dtype=np.float64)
    offsets = np.asarray(lay.offsets, dtype=np.float64)
    with laspy.open(str(source.path)) as reader:
        if start:  # (reading from 0 without a seek keeps lazrs strict, see _open_las)
            reader.seek(start)
        pos = start
        while pos < stop:
            m = min(chunk_size, stop - pos)
            pts = reader.read_points(m)
            if len(pts) != m:
                raise fail(source.path, f"truncated LAS file (header says {source.count} "
                                        f"points, could read only {pos + len(pts)})")
            xyz = np.empty((m, 3), dtype=np.float64)
            xyz[:, 0] = np.asarray(pts.X, dtype=np.float64) * scales[0] + offsets[0]
            xyz[:, 1] = np.asarray(pts.Y, dtype=np.float64) * scales[1] + offsets[1]
            xyz[:, 2] = np.asarray(pts.Z, dtype=np.float64) * scales[2] + offsets[2]
            colors = None
            if source.has_colors:
                rgb = np.stack([np.asarray(pts[c]) for c in ("red", "green", "blue")], 1)
                colors = _apply_color_mode(rgb, "shift" if lay.color_shift else "int")
            del pts
            yield pos, xyz, colors
            pos += m


# ------------------------------------------------------------------ PLY


def _open_ply(path: Path, probe: bool = True) -> tuple[PointSource | None, str]:
    header = read_ply_header(path)
    if header.format == "ascii":
        return None, "ASCII PLY"
    vertex = header.element("vertex")
    if vertex is None:
        raise fail(path, "PLY file has no 'vertex' element")
    count, props = vertex.count, vertex.properties
    names = [p.name for p in props]
    missing = [c for c in ("x", "y", "z") if c not in names]
    if missing:
        raise fail(path, f"PLY 'vertex' element has no {'/'.join(missing)} property")
    if len(set(names)) != len(names):
        raise fail(path, "not a valid PLY file (bad header: duplicate vertex property)")
    if count == 0:
        raise fail(path, "PLY file holds zero points")
    offset = header.data_offset
    for el in header.elements:
        if el is vertex:
            break
        if any(p.is_list for p in el.properties):
            return None, f"binary PLY with list element {el.name!r} before 'vertex'"
        offset += el.count * sum(np.dtype(p.dtype).itemsize for p in el.properties)
    if any(p.is_list for p in props):
        return None, "binary PLY with a list property in 'vertex'"
    order = "<" if header.format == "binary_little_endian" else ">"
    dtype = np.dtype([(p.name, order + p.dtype) for p in props])
    size = path.stat().st_size
    if offset + count * dtype.itemsize > size:
        have = max(size - offset, 0) // dtype.itemsize
        raise fail(path, f"truncated binary PLY (expected {count} vertices, found {have})")
    color_names = next((t for t in _PLY_COLOR_NAMES if all(c in names for c in t)), None)
    layout = _MappedLayout(dtype, offset, ("x", "y", "z"), color_names)
    if probe:
        layout = _with_color_mode(path, count, layout)
    return PointSource(path, count, "PLY", color_names is not None, layout), ""


def _with_color_mode(path: Path, count: int, layout: _MappedLayout) -> _MappedLayout:
    """``layout`` with its colour mode decided from the first points."""
    if layout.color_names is None:
        return layout
    if all(layout.dtype[c] == np.uint8 for c in layout.color_names):
        mode = "uint8"
    else:
        block = _window(path, layout, 0, min(count, COLOR_PROBE_POINTS))
        mode = _color_mode(np.stack([native(block[c]) for c in layout.color_names], 1))
        del block
    return _MappedLayout(layout.dtype, layout.offset, layout.xyz_names,
                         layout.color_names, mode)


def _window(path: Path, layout: _MappedLayout, a: int, b: int) -> np.memmap:
    """Records ``a .. b - 1`` (C order) memory-mapped, read-only."""
    return np.memmap(path, dtype=layout.dtype, mode="r",
                     offset=layout.offset + a * layout.dtype.itemsize, shape=(b - a,))


def _mapped_chunks(source: PointSource, chunk_size: int, start: int,
                   stop: int) -> Iterator[Chunk]:
    lay: _MappedLayout = source._layout
    path = source.path
    for a in range(start, stop, chunk_size):
        b = min(a + chunk_size, stop)
        m = b - a
        xyz = np.empty((m, 3), dtype=np.float64)
        colors = None
        if lay.xyz_names is not None:  # structured records (PLY, structured NPY)
            block = _window(path, lay, a, b)
            for i, nm in enumerate(lay.xyz_names):
                xyz[:, i] = block[nm]
            if lay.color_names is not None:
                rgb = np.stack([native(block[c]) for c in lay.color_names], 1)
                colors = _apply_color_mode(rgb, lay.color_mode)
            del block
        elif lay.fortran:  # plain (n, k) Fortran order: one window per column
            isz = lay.dtype.itemsize
            for i in range(3):
                col = np.memmap(path, dtype=lay.dtype, mode="r", shape=(m,),
                                offset=lay.offset + (i * source.count + a) * isz)
                xyz[:, i] = col
                del col
        else:  # plain (n, k) C order
            rows = np.memmap(path, dtype=lay.dtype, mode="r", shape=(m, lay.ncols),
                             offset=lay.offset + a * lay.ncols * lay.dtype.itemsize)
            xyz[:] = rows[:, :3]
            del rows
        yield a, xyz, colors


# ------------------------------------------------------------------ NPY


def _open_npy(path: Path, probe: bool = True) -> tuple[PointSource | None, str]:
    shape, fortran, dtype, offset = read_npy_header(path)
    if dtype.names:
        count = int(np.prod(shape, dtype=np.int64))
        names = list(dtype.names)
        lower = {nm.lower(): nm for nm in names}
        if not all(c in lower for c in "xyz"):
            raise fail(path, f"structured .npy has no x/y/z fields (fields: {', '.join(names)})")
        if count == 0:
            raise fail(path, "NPY file holds zero points")
        if fortran and len(shape) > 1:
            return None, "multi-dimensional Fortran-ordered structured .npy"
        xyz_names = tuple(lower[c] for c in "xyz")
        for nm in xyz_names:
            if dtype[nm].shape != () or dtype[nm].kind not in "biuf":
                raise fail(path, f"structured .npy field {nm!r} is not a numeric scalar")
        color_names = None
        for triple in _NPY_COLOR_NAMES:
            if all(c in lower for c in triple):
                color_names = tuple(lower[c] for c in triple)
                break
        layout = _MappedLayout(dtype, offset, xyz_names, color_names)
        if probe:
            layout = _with_color_mode(path, count, layout)
        return PointSource(path, count, "NPY", color_names is not None, layout), ""
    if dtype.kind not in "biuf":
        raise fail(path, f".npy array has non-numeric dtype {dtype}")
    if len(shape) != 2 or shape[1] < 3:
        raise fail(path, f".npy array must be (n, 3) or (n, >=3), found shape {shape}")
    count = int(shape[0])
    if count == 0:
        raise fail(path, "NPY file holds zero points")
    layout = _MappedLayout(dtype, offset, ncols=int(shape[1]), fortran=bool(fortran))
    return PointSource(path, count, "NPY", False, layout), ""


#: The streaming opener of each extension: ``opener(path, probe=True) -> (source or None, why not)``.
#: ``probe=False`` reads the header only and leaves the colour conversion undecided (for counting).
_OPENERS = {".las": _open_las, ".laz": _open_las, ".ply": _open_ply, ".npy": _open_npy}
