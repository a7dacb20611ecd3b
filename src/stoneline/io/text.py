"""Delimited text readers: ``.xyz .txt .pts .csv``."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.io._registry import fail, make_cloud, register_reader, to_uint8_colors

#: Lines looked at to find the header / point-count line and the delimiter.
_PEEK_LINES = 3
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|nan|inf|infinity)$",
                     re.IGNORECASE)

_XYZ_NAMES = (("x", "y", "z"), ("//x", "y", "z"))
_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"),
                 ("normalx", "normaly", "normalz"))
_COLOR_NAMES = (("r", "g", "b"), ("red", "green", "blue"))


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return [t.strip() for t in line.split(delimiter)]


def _is_numeric(tokens: list[str]) -> bool:
    return bool(tokens) and all(_NUMBER.match(t) for t in tokens)


def _peek(path: Path) -> list[tuple[int, str]]:
    """The first few non-blank, non-comment lines with their 0-based line numbers."""
    out = []
    with open(path, "rb") as fh:
        for i, raw in enumerate(fh):
            if i > 10_000 or len(out) >= _PEEK_LINES:
                break
            line = raw.decode("utf-8", errors="replace").strip().lstrip("\ufeff")
            if not line or (line.startswith("#") and not _names_xyz(line)):
                continue  # blank or a comment (a '#' line naming x y z is a header)
            out.append((i, line))
    return out


def _names_xyz(line: str) -> bool:
    tokens = {t.strip().strip("\"'").lower() for t in re.split(r"[\s,;]+", line.lstrip("/#"))}
    return {"x", "y", "z"} <= tokens


def _delimiter(line: str) -> str | None:
    for d in (",", ";", "\t"):
        if d in line:
            return d if d != "\t" else None
    return None


@register_reader(".xyz", ".txt", ".pts", ".csv", name="text")
def read_text(path: Path) -> PointCloud:
    """Read a delimited text point file.

    Parameters
    ----------
    path : Path
        Whitespace-, comma- or semicolon-separated rows, ``x y z`` first.
        An optional header line (first line not all numeric; a leading
        ``//`` or ``#`` is stripped) names the columns; a first line holding
        a single number (the point count of ``.pts`` files) is skipped;
        ``#`` starts a comment.

    Returns
    -------
    cloud : PointCloud
        With a header: ``x y z`` (or the first three columns), ``nx ny nz``
        -> normals, ``r g b``/``red green blue`` -> colours, other named
        columns -> ``fields``.  Without: the first three columns are the
        coordinates; with exactly 6 columns whose last three are integers
        in 0..255 those are colours; with exactly 7 such columns
        (``x y z intensity r g b``, the usual ``.pts`` layout) column 4 is
        the ``intensity`` field and 5-7 the colours; other extra columns are
        ignored.

    Raises
    ------
    InvalidInputError
        Fewer than 3 numeric columns, ragged rows, non-numeric values.
    """
    _check_not_binary(path)
    skip, names, delim = _layout(path, _peek(path))
    kw = dict(dtype=np.float64, delimiter=delim, skiprows=skip, comments="#", ndmin=2,
              encoding="utf-8")
    try:
        table = np.loadtxt(path, **kw)
    except ValueError as exc:
        try:  # ragged extra columns: the coordinates alone may still be regular
            table = np.loadtxt(path, usecols=(0, 1, 2), **kw)
        except ValueError:
            raise fail(path, f"malformed text point file ({exc})") from None
        names = None if names is None else names[:3]
    if table.shape[1] < 3:
        raise fail(path, f"text file needs at least 3 numeric columns, found {table.shape[1]}")
    if names is not None:
        return _with_header(path, table, names)
    return _without_header(path, table)


def _check_not_binary(path: Path) -> None:
    """Refuse a file whose first 4 KiB hold a NUL or more than 1 % control bytes."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
    codes = np.frombuffer(head, dtype=np.uint8)
    control = np.count_nonzero((codes < 9) | ((codes > 13) & (codes < 32)))
    if (codes == 0).any() or control > len(codes) // 100:
        raise fail(path, "not a text point file (binary content)")


def _layout(path: Path, lines: list[tuple[int, str]]) -> tuple[int, list[str] | None, str | None]:
    """Lines to skip, the header's column names (or None) and the data delimiter.

    ``lines`` are the first data-like lines from :func:`_peek`: a point-count
    line is skipped, a first line that is not all numeric is the header.
    """
    if not lines:
        raise fail(path, "text file holds no data lines")
    skip = 0  # lines before the data
    names: list[str] | None = None
    first_no, first = lines[0]
    data_line = first
    delim = _delimiter(first)
    tokens = _split(first.lstrip("/#").strip(), delim)
    if len(tokens) == 1 and _is_numeric(tokens) and len(lines) > 1:
        skip = first_no + 1  # point count line
        data_line = lines[1][1]
        delim = _delimiter(data_line)
    elif not _is_numeric(_split(first, delim)):
        if len(lines) < 2:
            raise fail(path, "text file has a header line but no data")
        data_line = lines[1][1]
        delim = _delimiter(data_line)
        hdelim = _delimiter(first)
        names = [t.strip().strip("\"'").lower() for t in _split(first.lstrip("/#").strip(), hdelim)]
        skip = first_no + 1
    ncols = len(_split(data_line, delim))
    if ncols < 3 or not _is_numeric(_split(data_line, delim)[:3]):
        raise fail(
            path, f"text file needs at least 3 numeric columns, found {ascii(data_line[:60])}"
        )
    return skip, names, delim


def _without_header(path: Path, table: np.ndarray) -> PointCloud:
    """Coordinates first; colours (and ``intensity``) by the 6- and 7-column layouts."""
    colors = None
    fields = {}
    ncols = table.shape[1]
    if ncols == 6 and _looks_rgb(table[:, 3:6]):
        colors = table[:, 3:6].astype(np.uint8)
    elif ncols == 7 and _looks_rgb(table[:, 4:7]):
        colors = table[:, 4:7].astype(np.uint8)
        fields["intensity"] = table[:, 3].copy()
    return make_cloud(path, table[:, :3], colors=colors, fields=fields)


def _looks_rgb(block: np.ndarray) -> bool:
    return bool(
        np.all(np.isfinite(block)) and np.all(block == np.rint(block))
        and block.min() >= 0 and block.max() <= 255
    )


def _find(names: list[str], options: tuple[tuple[str, ...], ...]) -> list[int] | None:
    for triple in options:
        if all(t in names for t in triple):
            return [names.index(t) for t in triple]
    return None


def _with_header(path: Path, table: np.ndarray, names: list[str]) -> PointCloud:
    """Assign named columns (names beyond the table's width are ignored)."""
    names = names[: table.shape[1]]
    xyz_idx = _find(names, _XYZ_NAMES) or [0, 1, 2]
    used = set(xyz_idx)
    normals = None
    idx = _find(names, _NORMAL_NAMES)
    if idx is not None:
        normals = table[:, idx]
        used.update(idx)
    colors = None
    idx = _find(names, _COLOR_NAMES)
    if idx is not None:
        block = table[:, idx]
        if np.all(np.isfinite(block)) and np.all(block == np.rint(block)):
            block = block.astype(np.int64)
        colors = to_uint8_colors(block)
        used.update(idx)
    fields = {}
    for i, nm in enumerate(names):
        if i not in used and nm and nm not in fields:
            fields[nm] = table[:, i].copy()
    return make_cloud(path, table[:, xyz_idx], normals=normals, colors=colors, fields=fields)
