"""Reader registry, the :func:`read_cloud` dispatcher and shared helpers.

Every reader takes a :class:`pathlib.Path` and returns a
:class:`~stoneline.cloud.PointCloud`.  Readers raise
:class:`~stoneline.errors.InvalidInputError` for problems they detect; any
other exception escaping a reader (from plyfile, laspy, pye57, trimesh,
numpy, the OS) is turned into an :class:`InvalidInputError` here, so callers
only ever see one kind of error, with a one-line message naming the file.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud, choose_offset
from stoneline.errors import InvalidInputError

#: Registered readers: lowercase extension with its dot (``".ply"``) -> reader.
READERS: dict[str, Callable[[Path], PointCloud]] = {}

#: Human-readable format name per extension, for messages.
FORMAT_NAMES: dict[str, str] = {}


def register_reader(*extensions: str, name: str | None = None):
    """Decorator registering a reader function for file extensions.

    Parameters
    ----------
    *extensions : str
        Extensions, with or without the leading dot, any case
        (``".ply"``, ``"LAZ"``).
    name : str, optional
        Format name used in error messages; defaults to the first extension
        in upper case.

    Returns
    -------
    decorator : callable
        Registers ``func`` and returns it unchanged.
    """

    def decorator(func: Callable[[Path], PointCloud]):
        for ext in extensions:
            key = ext.lower()
            if not key.startswith("."):
                key = "." + key
            READERS[key] = func
            FORMAT_NAMES[key] = name or key[1:].upper()
        return func

    return decorator


def one_line(text: object) -> str:
    """Collapse ``text`` to one line (library messages can span several)."""
    return " ".join(str(text).split())


def fail(path: Path | str, problem: str) -> InvalidInputError:
    """The error to raise for ``path``: ``"<path>: <problem>"``, one line."""
    return InvalidInputError(one_line(f"{path}: {problem}"))


def supported_extensions() -> str:
    """Comma-separated registered extensions, sorted."""
    return ", ".join(sorted(READERS))


def _check_path(path: Path) -> None:
    """Raise :class:`InvalidInputError` unless ``path`` is a readable non-empty file."""
    if not path.exists():
        raise fail(path, "no such file")
    if path.is_dir():
        raise fail(path, "is a directory, not a file")
    if not path.is_file():
        raise fail(path, "is not a regular file")
    if not os.access(path, os.R_OK):
        raise fail(path, "permission denied")
    if path.stat().st_size == 0:
        raise fail(path, "empty file")


def checked_input(path: str | os.PathLike) -> tuple[Path, str, str]:
    """The path, its lower-case extension and format name, once the extension is known and the file readable.

    Raises the one-line :class:`InvalidInputError` of :func:`read_cloud`
    for an unknown or missing extension, or a file that cannot be accessed.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in READERS:
        what = f"unknown extension {ext!r}" if ext else "no file extension"
        raise fail(path, f"{what}; supported: {supported_extensions()}")
    try:
        _check_path(path)
    except OSError as exc:
        raise fail(path, f"cannot access ({exc.strerror or exc})") from None
    return path, ext, FORMAT_NAMES.get(ext, ext[1:].upper())


def read_cloud(path: str | os.PathLike) -> PointCloud:
    """Read a point cloud (or the vertices of a mesh) from a file.

    The reader is chosen by the file's extension (see :data:`READERS`):
    ``.ply``, ``.pcd``, ``.xyz``/``.txt``/``.pts``/``.csv``, ``.npy``,
    ``.las``/``.laz``, ``.e57``, ``.obj``/``.stl``/``.off``.

    Parameters
    ----------
    path : str or path-like
        The file to read.

    Returns
    -------
    cloud : PointCloud
        Global coordinates split into local ``xyz`` and ``offset``
        (:meth:`PointCloud.from_global`); ``normals``, ``colors``,
        ``fields``, ``faces`` and ``viewpoint`` as the file provides them;
        ``source`` is ``str(path)``.  NaN coordinates are kept.

    Raises
    ------
    InvalidInputError
        Unknown extension, missing/unreadable/empty file, malformed or
        truncated content, no points.  The message is one line starting
        with the path.
    """
    path, ext, fmt = checked_input(path)
    reader = READERS[ext]
    try:
        # a reader converts what the file holds: NaN, infinities, signalling
        # NaNs (random bits in float32 fields) are kept, not reported on stderr
        with np.errstate(all="ignore"):
            cloud = reader(path)
    except InvalidInputError:
        raise
    except (KeyboardInterrupt, SystemExit, GeneratorExit):
        raise
    except PermissionError:
        raise fail(path, "permission denied") from None
    except MemoryError:
        raise fail(path, f"not a valid {fmt} file (implausible size, out of memory)") from None
    except BaseException as exc:  # pye57 raises BaseException subclasses
        msg = one_line(exc) or type(exc).__name__
        if len(msg) > 300:
            msg = msg[:297] + "..."
        raise fail(path, f"cannot read {fmt} file: {msg}") from exc
    if len(cloud) == 0:
        raise fail(path, f"{fmt} file holds zero points")
    return cloud


def make_cloud(
    path: Path,
    xyz: np.ndarray,
    *,
    normals: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    fields: dict | None = None,
    faces: np.ndarray | None = None,
    viewpoint: np.ndarray | None = None,
) -> PointCloud:
    """Build the reader's result from global coordinates.

    Parameters
    ----------
    path : Path
        The file read (becomes ``source``).
    xyz : (n, 3) float ndarray
        Global coordinates.
    normals : (n, 3) float ndarray, optional
    colors : (n, 3) uint8 ndarray, optional
    fields : dict of str to (n, ...) ndarray, optional
    faces : (m, 3) int ndarray, optional
        Checked to index existing vertices.
    viewpoint : (3,) float ndarray, optional
        Global coordinates.

    Returns
    -------
    cloud : PointCloud
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise fail(path, f"expected (n, 3) coordinates, found shape {xyz.shape}")
    n = len(xyz)
    if n == 0:
        raise fail(path, "file holds zero points")
    if faces is not None:
        faces = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3)
        if len(faces) == 0:
            faces = None
        elif faces.min() < 0 or faces.max() >= n:
            bad = faces.max() if faces.max() >= n else faces.min()
            raise fail(path, f"a face references vertex {bad} but there are {n} vertices")
    offset = choose_offset(xyz)
    with np.errstate(over="ignore", invalid="ignore"):
        local = xyz - offset
        if viewpoint is not None:
            viewpoint = np.asarray(viewpoint, dtype=np.float64) - offset
    return PointCloud(
        xyz=local,
        offset=offset,
        normals=normals,
        colors=colors,
        fields=dict(fields or {}),
        faces=faces,
        viewpoint=viewpoint,
        source=str(path),
    )


def native(a: np.ndarray) -> np.ndarray:
    """A contiguous copy of ``a`` in native byte order (detached from any mmap)."""
    a = np.asarray(a)
    return np.array(a, dtype=a.dtype.newbyteorder("="), order="C", copy=True)


def to_uint8_colors(rgb: np.ndarray) -> np.ndarray:
    """Convert colour channels of any numeric type to uint8.

    Parameters
    ----------
    rgb : (n, 3) ndarray
        uint8 values are kept; other integer types above 255 are taken as
        16-bit and shifted (``>> 8``); floats all within 0..1 are scaled by 255,
        integral floats above 255 (up to 65535) are taken as 16-bit, other
        floats are rounded and clipped to 0..255.  NaN becomes 0.

    Returns
    -------
    colors : (n, 3) uint8 ndarray
    """
    rgb = np.asarray(rgb)
    if rgb.dtype == np.uint8:
        return np.ascontiguousarray(rgb)
    if np.issubdtype(rgb.dtype, np.integer) or rgb.dtype == np.bool_:
        vals = rgb.astype(np.int64)
        if vals.size and vals.max() > 255:
            vals = vals >> 8
        return np.clip(vals, 0, 255).astype(np.uint8)
    vals = np.nan_to_num(rgb.astype(np.float64), nan=0.0, posinf=255.0, neginf=0.0)
    if vals.size and vals.min() >= 0.0 and vals.max() <= 1.0:
        vals = vals * 255.0
    elif vals.size and vals.max() > 255.0 and vals.max() <= 65535.0 and _all_integer(vals):
        vals = np.floor(vals / 256.0)
    return np.clip(np.rint(vals), 0, 255).astype(np.uint8)


def _all_integer(vals: np.ndarray) -> bool:
    return bool(np.all(vals == np.rint(vals)))
