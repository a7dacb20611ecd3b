"""PLY writer and the atomic-output helpers (one file, or a set of files, or bytes made in memory)."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from stoneline.errors import InvalidParameterError

#: numpy dtypes PLY can store as they are (the PLY type follows the dtype).
_PLY_KINDS = {
    np.dtype(np.int8): "char", np.dtype(np.uint8): "uchar",
    np.dtype(np.int16): "short", np.dtype(np.uint16): "ushort",
    np.dtype(np.int32): "int", np.dtype(np.uint32): "uint",
    np.dtype(np.float32): "float", np.dtype(np.float64): "double",
}


@contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Write a file atomically.

    Yields a temporary path in the same directory as ``path``
    (``.<name>.tmp-<pid>-<random>``); when the ``with`` block ends normally
    the temporary file is renamed onto ``path`` (``os.replace``, atomic on
    POSIX and Windows); on any exception it is deleted and ``path`` is left
    untouched.

    Parameters
    ----------
    path : str or path-like
        The final output file.

    Yields
    ------
    tmp : Path
        Where to write.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise


def write_error(path: Path, exc: OSError) -> InvalidParameterError:
    """The one-line error for an output that cannot be written: it names the file."""
    return InvalidParameterError(f"{path}: cannot write output ({exc.strerror or exc})")


def write_output(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` (str as UTF-8, newlines as they are) to ``path`` atomically (:func:`atomic_output`).

    The file writers of the drawing, the viewer and the DXF lines are this
    over the function that makes their bytes in memory.

    Raises
    ------
    InvalidParameterError
        ``path`` cannot be written (the message names it).
    """
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        with atomic_output(path) as tmp:
            tmp.write_bytes(raw)
    except OSError as exc:
        raise write_error(path, exc) from None


def mapped_array(path: str | os.PathLike, shape: tuple, dtype) -> np.ndarray:
    """A new .npy file at ``path`` opened as a writable memory map, its disk space reserved at once.

    A sparse file would fail later, on the first write to a page that a full
    disk cannot hold, with a bus error instead of an exception; reserving
    it here raises :class:`OSError` now (where the platform can reserve).
    """
    arr = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
    if hasattr(os, "posix_fallocate") and arr.nbytes:
        with open(path, "r+b") as fh:
            os.posix_fallocate(fh.fileno(), 0, os.fstat(fh.fileno()).st_size)
    return arr


@contextmanager
def staged_outputs(outdir: str | os.PathLike, names: Sequence[str]) -> Iterator[Path]:
    """Write a set of files into ``outdir`` all together, or not at all.

    Yields a fresh hidden directory inside ``outdir`` (created, with its
    parents, if needed).  When the ``with`` block ends normally every file
    of ``names`` written there is moved onto ``outdir / name``
    (``os.replace``); other files of ``outdir`` are never touched.  On any
    exception nothing in ``outdir`` changes, the staging directory is
    removed, and so is ``outdir`` itself if this call created it.

    Raises
    ------
    InvalidParameterError
        ``outdir`` cannot be created or written (one line, naming it).
    """
    import shutil
    import tempfile

    outdir = Path(outdir)
    created = not outdir.exists()
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".stoneline-", dir=outdir))
    except OSError as exc:
        raise InvalidParameterError(
            f"output {str(outdir)!r}: cannot write there ({exc.strerror or exc})", params=("output",)) from None
    try:
        try:
            yield stage
        except OSError as exc:
            raise InvalidParameterError(
                f"output {str(outdir)!r}: cannot write output ({exc.strerror or exc})",
                params=("output",)) from None
        for name in names:
            if (stage / name).exists():
                os.replace(stage / name, outdir / name)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if created:
            shutil.rmtree(outdir, ignore_errors=True)
        raise
    shutil.rmtree(stage, ignore_errors=True)


def _structured(kind: str, columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """Pack named 1-D columns into a little-endian structured array."""
    if not columns:
        raise InvalidParameterError(f"write_ply: {kind!r} element has no properties")
    arrays = {}
    n = None
    for name, values in columns.items():
        a = np.asarray(values)
        if a.ndim != 1:
            raise InvalidParameterError(
                f"write_ply: {kind}.{name} must be 1-D, found shape {a.shape}"
            )
        if n is None:
            n = len(a)
        elif len(a) != n:
            raise InvalidParameterError(
                f"write_ply: {kind}.{name} has {len(a)} values, expected {n}"
            )
        a = a.astype(a.dtype.newbyteorder("="), copy=False)
        if a.dtype == np.bool_:
            a = a.astype(np.uint8)
        elif a.dtype in (np.dtype(np.int64), np.dtype(np.uint64)):
            # PLY has no 64-bit integers: narrow to int32 when the values fit.
            if a.size and (a.min() < np.iinfo(np.int32).min or a.max() > np.iinfo(np.int32).max):
                raise InvalidParameterError(
                    f"write_ply: {kind}.{name} holds values beyond the int32 range of PLY"
                )
            a = a.astype(np.int32)
        elif a.dtype not in _PLY_KINDS:
            raise InvalidParameterError(
                f"write_ply: {kind}.{name} has dtype {a.dtype}, which PLY cannot store "
                f"(use one of: {', '.join(str(d) for d in _PLY_KINDS)})"
            )
        arrays[str(name)] = a
    rec = np.empty(n, dtype=[(nm, a.dtype.newbyteorder("<")) for nm, a in arrays.items()])
    for nm, a in arrays.items():
        rec[nm] = a
    return rec


def write_ply(
    path: str | os.PathLike,
    vertex: Mapping[str, np.ndarray],
    comments: Sequence[str] = (),
    edges: Mapping[str, np.ndarray] | None = None,
) -> None:
    """Write a binary little-endian PLY file, atomically.

    Parameters
    ----------
    path : str or path-like
        Output file (replaced if it exists).
    vertex : dict of str to (n,) ndarray
        The ``vertex`` element's properties, in order.  The dtype picks the
        PLY type: float64 -> double, float32 -> float, uint8 -> uchar,
        int32 -> int (also int8/int16/uint16/uint32; bool -> uchar;
        int64/uint64 -> int when the values fit).
    comments : sequence of str, default=()
        Header comment lines (one line each).
    edges : dict of str to (e,) ndarray, optional
        A second element ``edge`` (e.g. ``vertex1``, ``vertex2``, ``kind``,
        ``polyline``), same dtype rules.

    Raises
    ------
    InvalidParameterError
        Ragged or multi-dimensional columns, unsupported dtypes, a comment
        with a line break, or an output path that cannot be written.
    """
    from plyfile import PlyData, PlyElement

    comments = [str(c) for c in comments]
    for c in comments:
        if "\n" in c or "\r" in c:
            raise InvalidParameterError(f"write_ply: comment {c[:40]!r} holds a line break")
    elements = [PlyElement.describe(_structured("vertex", vertex), "vertex")]
    if edges is not None:
        elements.append(PlyElement.describe(_structured("edge", edges), "edge"))
    ply = PlyData(elements, text=False, byte_order="<", comments=comments)
    path = Path(path)
    try:
        with atomic_output(path) as tmp:
            with open(tmp, "wb") as fh:
                ply.write(fh)
    except OSError as exc:
        raise InvalidParameterError(
            f"{path}: cannot write output ({exc.strerror or exc})"
        ) from None


def write_ply_chunks(path: str | os.PathLike, count: int, chunks: Iterable[Mapping[str, np.ndarray]],
                     comments: Sequence[str] = ()) -> None:
    """Write a binary little-endian PLY ``vertex`` element chunk by chunk, atomically.

    For clouds too large to pack at once: memory is one chunk.

    Parameters
    ----------
    path : str or path-like
    count : int
        Total rows; the chunks must add up to it.
    chunks : iterable of dict of str to (m,) ndarray
        Columns as for :func:`write_ply`, the same names and dtypes in every chunk.
    comments : sequence of str, default=()
    """
    comments = [str(c) for c in comments]
    for c in comments:
        if "\n" in c or "\r" in c:
            raise InvalidParameterError(f"write_ply: comment {c[:40]!r} holds a line break")
    path = Path(path)
    written = 0
    dtype = None
    try:
        with atomic_output(path) as tmp:
            with open(tmp, "wb") as fh:
                for cols in chunks:
                    rec = _structured("vertex", cols)
                    if dtype is None:
                        dtype = rec.dtype
                        fh.write(_ply_header(dtype, count, comments))
                    elif rec.dtype != dtype:
                        raise InvalidParameterError("write_ply_chunks: every chunk must have the same columns")
                    rec.tofile(fh)
                    written += len(rec)
                if dtype is None:
                    raise InvalidParameterError("write_ply_chunks: no chunks")
            if written != count:
                raise InvalidParameterError(f"write_ply_chunks: {written} rows written, {count} announced")
    except OSError as exc:
        raise InvalidParameterError(f"{path}: cannot write output ({exc.strerror or exc})") from None


def _ply_header(dtype: np.dtype, count: int, comments: Sequence[str]) -> bytes:
    """The header of a binary little-endian PLY with one ``vertex`` element of ``dtype``'s fields."""
    lines = ["ply", "format binary_little_endian 1.0"]
    lines += [f"comment {c}" for c in comments]
    lines.append(f"element vertex {int(count)}")
    for name in dtype.names:
        lines.append(f"property {_PLY_KINDS[dtype[name].newbyteorder('=')]} {name}")
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii")
