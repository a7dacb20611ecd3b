"""LAS / LAZ reader via laspy (LAZ through the lazrs backend)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.errors import InvalidInputError
from stoneline.io._registry import fail, make_cloud, register_reader

#: Extra dimensions copied to ``fields`` when the point format has them.
LAS_FIELDS = ("intensity", "classification", "return_number")

# laspy logs some failures (a LAZ backend that cannot start, a short read)
# before it raises; with logging not configured, Python's last-resort handler
# would print them to stderr beside the one-line error.  A NullHandler keeps
# them for applications that configure logging and away from the terminal.
logging.getLogger("laspy").addHandler(logging.NullHandler())


#: Bytes of a VLR header and of an extended VLR header (LAS 1.4).
_VLR_HEADER, _EVLR_HEADER = 54, 60


def check_las_header(path: Path) -> None:
    """Refuse a file without the LAS signature, or VLR / EVLR counts it cannot hold.

    laspy reads the records one by one, however many the header claims:
    a corrupt count (up to 2**32 - 1) would keep it busy for hours.  A file
    without the ``LASF`` signature is refused here; one too short for a
    header is left to laspy, which words that error.
    """
    with open(path, "rb") as fh:
        head = fh.read(247)
    if head[:4] != b"LASF":
        raise fail(path, f"not a LAS/LAZ file (no 'LASF' signature; it starts {head[:4]!r})")
    if len(head) < 104:
        return
    size = path.stat().st_size
    header_size = int.from_bytes(head[94:96], "little")
    to_points = int.from_bytes(head[96:100], "little")
    n_vlr = int.from_bytes(head[100:104], "little")
    if header_size + n_vlr * _VLR_HEADER > min(to_points, size):
        raise fail(path, f"corrupt LAS header ({n_vlr} VLRs cannot fit between the "
                         f"{header_size}-byte header and the point data at byte {to_points})")
    if head[25] >= 4 and len(head) >= 247:
        first = int.from_bytes(head[235:243], "little")
        n_evlr = int.from_bytes(head[243:247], "little")
        if n_evlr and first + n_evlr * _EVLR_HEADER > size:
            raise fail(path, f"corrupt LAS header ({n_evlr} extended VLRs from byte {first} "
                             f"cannot fit in the {size}-byte file)")


#: LASzip items (type, size) of each point format, extra bytes (types 0, 14) aside.
_LAZ_ITEMS = {
    0: ((6, 20),), 1: ((6, 20), (7, 8)), 2: ((6, 20), (8, 6)), 3: ((6, 20), (7, 8), (8, 6)),
    4: ((6, 20), (7, 8), (9, 29)), 5: ((6, 20), (7, 8), (8, 6), (9, 29)),
    6: ((10, 30),), 7: ((10, 30), (11, 6)), 8: ((10, 30), (12, 8)), 9: ((10, 30), (13, 29)),
    10: ((10, 30), (12, 8), (13, 29)),
}


def _laszip_record(header) -> bytes | None:
    names = [type(v).__name__ for v in header.vlrs]
    if "LasZipVlr" not in names:
        return None
    return bytes(header.vlrs[names.index("LasZipVlr")].record_data)


def _check_laz_items(path: Path, header) -> None:
    """The LASzip VLR must describe the point format's fields.

    LAZ data carries no checksum: with a corrupt item list, lazrs decodes
    garbage without an error (and differently when read in pieces).
    """
    rec = _laszip_record(header)
    if rec is None:
        return
    n = int.from_bytes(rec[32:34], "little") if len(rec) >= 34 else -1
    if n < 0 or len(rec) < 34 + 6 * n:
        raise fail(path, "corrupt LAZ file (truncated LASzip VLR)")
    items = [(int.from_bytes(rec[34 + 6 * i:36 + 6 * i], "little"),
              int.from_bytes(rec[36 + 6 * i:38 + 6 * i], "little")) for i in range(n)]
    core = tuple(it for it in items if it[0] not in (0, 14))  # 0, 14: extra bytes
    fmt = int(header.point_format.id)
    expected = _LAZ_ITEMS.get(fmt)
    if expected is not None and core != expected:
        raise fail(path, f"corrupt LAZ file (its LASzip items {list(core)} do not match "
                         f"point format {fmt})")


#: lazrs allocates a whole chunk (chunk size x point size bytes) before it
#: decodes one, and aborts the process when that fails.  A chunk may take
#: more than this only if the file's compressed data could plausibly expand
#: to it (:data:`_MAX_RATIO` times its size; LAZ reaches ~10x, constant
#: points a few hundred).
_MAX_CHUNK_BYTES, _MAX_RATIO = 64 << 20, 10_000
_VARIABLE_CHUNKS = 0xFFFFFFFF


def _check_chunk_bytes(path: Path, points: int, item: int, data_bytes: int) -> None:
    if points * item > _MAX_CHUNK_BYTES + _MAX_RATIO * data_bytes:
        raise fail(path, f"corrupt LAZ file (a chunk of {points} points cannot come from "
                         f"{data_bytes} bytes of compressed data)")


def _laz_capacity(path: Path, header, table_at: int) -> int | None:
    """Most points the chunk table of a LAZ file makes room for; None if unknown.

    Variable-size chunks: each chunk's point count is checked against its bytes.
    """
    try:
        import lazrs
    except ImportError:  # another LAZ backend: no check
        return None
    rec = _laszip_record(header)
    if rec is None:
        return None
    vlr = lazrs.LazVlr(rec)
    with open(path, "rb") as fh:
        fh.seek(int(header.offset_to_point_data))
        table = lazrs.read_chunk_table(fh, vlr)
    if vlr.uses_variable_size_chunks():
        item = int(header.point_format.size)
        for points, nbytes in table:
            _check_chunk_bytes(path, int(points), item, int(nbytes))
        return int(sum(points for points, _ in table))
    return len(table) * int(vlr.chunk_size())


def check_las_size(path: Path, header) -> None:
    """Raise :class:`InvalidInputError` if the file cannot hold the points its header promises.

    LAS: the point records must fit in the file.  LAZ: the LASzip items
    must match the point format, a chunk must not be larger than the data
    could expand to, and the chunk table (located by the int64 at the start
    of the point data, written last) must lie inside the file and make room
    for the point count; a point count overstated by less than one chunk is
    not detected here (lazrs reports it when the last chunk is decompressed
    from its start).  Checked before lazrs sees the file: it aborts the
    process when an allocation fails.
    """
    count = int(header.point_count)
    size = path.stat().st_size
    start = int(header.offset_to_point_data)
    if header.are_points_compressed:
        _check_laz_items(path, header)
        rec = _laszip_record(header) or b""
        chunk = int.from_bytes(rec[12:16], "little") if len(rec) >= 16 else _VARIABLE_CHUNKS
        if chunk != _VARIABLE_CHUNKS:
            _check_chunk_bytes(path, chunk, int(header.point_format.size), max(size - start, 0))
        with open(path, "rb") as fh:
            fh.seek(start)
            raw = fh.read(8)
        table = int(np.frombuffer(raw, "<i8")[0]) if len(raw) == 8 else size
        if table == -1:  # no chunk table (a streamed writer): nothing to check
            return
        if table + 8 > size:
            raise fail(path, f"truncated LAZ file (header says {count} points; its chunk "
                             f"table at byte {table} is past the end of the {size}-byte file)")
        if table < start:
            raise fail(path, f"corrupt LAZ file (its chunk table offset {table} points "
                             f"before the point data at byte {start})")
        with open(path, "rb") as fh:
            fh.seek(table)
            raw = fh.read(8)
        n_chunks = int.from_bytes(raw[4:8], "little")
        # lazrs allocates the table for the count it reads (and aborts the process
        # when that fails): every chunk takes at least one byte of the point data
        if len(raw) < 8 or n_chunks > table - start - 8:
            raise fail(path, f"corrupt LAZ chunk table ({n_chunks} chunks in "
                             f"{table - start - 8} bytes of point data)")
        try:
            capacity = _laz_capacity(path, header, table)
        except InvalidInputError:
            raise
        except Exception as exc:  # noqa: BLE001 - lazrs, OS: all mean a bad table
            raise fail(path, f"corrupt LAZ chunk table ({exc})") from None
        if capacity is not None and count > capacity:
            raise fail(path, f"truncated LAZ file (header says {count} points, its chunk "
                             f"table holds at most {capacity})")
    else:
        record = int(header.point_format.size)
        if start + count * record > size:
            have = max(size - start, 0) // max(record, 1)
            raise fail(path, f"truncated LAS file (header says {count} points, "
                             f"the file holds {have})")


def open_las(path: Path):
    """A laspy reader of ``path`` once its header has passed every check; close it (``with``).

    Checked: the signature and VLR counts (:func:`check_las_header`), that
    laspy can parse the header, that the file can hold the points
    (:func:`check_las_size`) and that there is at least one.

    Raises
    ------
    InvalidInputError
        One line naming the file.
    """
    import laspy

    check_las_header(path)
    try:
        reader = laspy.open(str(path))
    except laspy.errors.LaspyException as exc:
        raise fail(path, f"not a valid LAS/LAZ file ({exc})") from None
    try:
        check_las_size(path, reader.header)
        if int(reader.header.point_count) == 0:
            raise fail(path, "LAS file holds zero points")
    except BaseException:
        reader.close()
        raise
    return reader


@register_reader(".las", ".laz", name="LAS")
def read_las(path: Path) -> PointCloud:
    """Read a LAS or LAZ file.

    Parameters
    ----------
    path : Path

    Returns
    -------
    cloud : PointCloud
        Global coordinates ``X * scale + offset`` in float64 (then the usual
        offset rule); ``red green blue`` -> colours (16-bit values shifted to
        8 bits when any exceeds 255); ``intensity``, ``classification``,
        ``return_number`` -> ``fields`` when present.
    """
    with open_las(path) as reader:
        try:
            las = reader.read()
        except Exception as exc:  # noqa: BLE001 - laspy and lazrs errors
            if getattr(reader.header, "are_points_compressed", False):
                raise fail(path, f"corrupt or truncated LAZ point data ({exc})") from None
            raise
    hdr = las.header
    n = len(las.points)
    if n == 0:
        raise fail(path, "LAS file holds zero points")
    scales = np.asarray(hdr.scales, dtype=np.float64)
    offsets = np.asarray(hdr.offsets, dtype=np.float64)
    xyz = np.empty((n, 3), dtype=np.float64)
    xyz[:, 0] = np.asarray(las.X, dtype=np.float64) * scales[0] + offsets[0]
    xyz[:, 1] = np.asarray(las.Y, dtype=np.float64) * scales[1] + offsets[1]
    xyz[:, 2] = np.asarray(las.Z, dtype=np.float64) * scales[2] + offsets[2]
    dims = set(las.point_format.dimension_names)
    colors = None
    if {"red", "green", "blue"} <= dims:
        rgb = np.stack([np.asarray(las[c]) for c in ("red", "green", "blue")], axis=1)
        rgb = rgb.astype(np.uint16)
        if rgb.size and rgb.max() > 255:
            rgb = rgb >> 8
        colors = rgb.astype(np.uint8)
    fields = {d: np.array(las[d]) for d in LAS_FIELDS if d in dims}
    return make_cloud(path, xyz, colors=colors, fields=fields)
