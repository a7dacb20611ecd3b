"""Fuzzing the readers: random bytes and mutated valid files never crash them.

For every reader extension a small valid file is generated (once per
session), then hypothesis feeds ``read_cloud`` (and, for the streamable
formats, ``open_source`` + ``iter_chunks``) with

(a) random bytes (also behind the format's magic, so the parser gets past its
    first check), and
(b) the valid bytes mutated: byte flips, truncation, insertion, deletion,
    overwriting, duplicated or deleted header lines, numbers in the header
    replaced.

Every example must end in one of two ways: an
:class:`~stoneline.errors.InvalidInputError` whose message is one line that
starts with the path, or a valid :class:`~stoneline.cloud.PointCloud`
(float64 ``(n, 3)`` coordinates, ``n >= 1``, a finite offset).  Any other
exception, a hang (an alarm stops an example after :data:`HANG_S` seconds),
a multi-line message, a warning or a log record that would reach stderr
beside the one-line error, or (for the streamable formats) chunks that
disagree with ``read_cloud``, is a bug.  A native crash (an abort in lazrs,
a segfault in libE57) takes the process with it: see ``KEEP_LAST`` below.

E57 has a CRC-32C per 1 KiB page, so nearly every mutation stops at libE57's
checksum test; the ``e57_checksummed`` seed recomputes the checksums after
mutating, to reach the XML and the binary sections behind them.

CI runs a bounded, derandomized number of examples.  A long campaign::

    STONELINE_FUZZ_EXAMPLES=20000 .venv/bin/pytest tests/io/test_fuzz_readers.py -q

sets ``max_examples`` per test (and draws fresh random examples instead of
the derandomized ones; ``STONELINE_FUZZ_DERANDOMIZE=1`` keeps them fixed).
``STONELINE_FUZZ_KEEP_LAST=/tmp/last`` writes each input to ``/tmp/last.<ext>``
before reading it, so that a native crash leaves the input that caused it.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import logging
import os
import shutil
import signal
import tempfile
import threading
import warnings
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from stoneline.cloud import PointCloud  # noqa: E402
from stoneline.errors import InvalidInputError  # noqa: E402
from stoneline.io import count_points, iter_chunks, open_source, read_cloud  # noqa: E402

pytestmark = pytest.mark.slow  # a slow module: pytest -m "not slow" leaves it out

_LONG = os.environ.get("STONELINE_FUZZ_EXAMPLES")
MAX_EXAMPLES = int(_LONG) if _LONG else 120
DERANDOMIZE = not _LONG or os.environ.get("STONELINE_FUZZ_DERANDOMIZE") == "1"
#: Write every input here first (its suffix set to the format's), so that the one
#: a native crash (abort, segfault) stopped on is left behind.
KEEP_LAST = os.environ.get("STONELINE_FUZZ_KEEP_LAST")
#: An example running longer than this is a hang.
HANG_S = 10

FUZZ = settings(
    max_examples=MAX_EXAMPLES,
    deadline=timedelta(seconds=5),
    derandomize=DERANDOMIZE,
    database=None,
    suppress_health_check=list(HealthCheck),
    print_blob=True,
)

#: Formats streamed chunk by chunk (others are read whole by open_source).
STREAMABLE = {".ply", ".npy", ".las", ".laz"}


# ------------------------------------------------------------- valid seeds


def _points(n=24, seed=7):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-2.0, 2.0, (n, 3))
    rgb = rng.integers(0, 256, (n, 3), dtype=np.uint8)
    return xyz, rgb


def _ply(binary: bool, byte_order: str = "<", faces: bool = True) -> bytes:
    from plyfile import PlyData, PlyElement

    xyz, rgb = _points()
    v = np.empty(len(xyz), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("nx", "f4"),
                                  ("ny", "f4"), ("nz", "f4"), ("red", "u1"), ("green", "u1"),
                                  ("blue", "u1"), ("quality", "f4")])
    for i, c in enumerate("xyz"):
        v[c] = xyz[:, i]
    v["nx"], v["ny"], v["nz"] = 0.0, 0.0, 1.0
    v["red"], v["green"], v["blue"] = rgb.T
    v["quality"] = np.arange(len(xyz))
    els = [PlyElement.describe(v, "vertex")]
    if faces:
        f = np.empty(6, dtype=[("vertex_indices", "i4", (3,))])
        f["vertex_indices"] = np.arange(18).reshape(6, 3)
        els.append(PlyElement.describe(f, "face"))
    buf = io.BytesIO()
    PlyData(els, text=not binary, byte_order=byte_order,
            comments=["fuzz seed"]).write(buf)
    return buf.getvalue()


def _pcd(binary: bool) -> bytes:
    xyz, rgb = _points()
    n = len(xyz)
    packed = (rgb[:, 0].astype(np.uint32) << 16) | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2]
    head = (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb intensity\n"
            f"SIZE 4 4 4 4 2\nTYPE F F F U U\nCOUNT 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {'binary' if binary else 'ascii'}\n")
    if binary:
        rec = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4"),
                                 ("intensity", "<u2")])
        rec["x"], rec["y"], rec["z"] = xyz.T
        rec["rgb"] = packed
        rec["intensity"] = np.arange(n)
        return head.encode() + rec.tobytes()
    rows = "".join(f"{x:.6f} {y:.6f} {z:.6f} {p} {i}\n" for (x, y, z), p, i in
                   zip(xyz, packed, range(n)))
    return (head + rows).encode()


def _text(kind: str) -> bytes:
    xyz, rgb = _points()
    if kind == "xyz":
        return "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in xyz).encode()
    if kind == "txt":
        return ("# a comment\nx y z r g b\n" + "".join(
            f"{x:.6f}\t{y:.6f}\t{z:.6f}\t{r}\t{g}\t{b}\n"
            for (x, y, z), (r, g, b) in zip(xyz, rgb))).encode()
    if kind == "csv":
        return ("x,y,z,nx,ny,nz,intensity\n" + "".join(
            f"{x:.6f},{y:.6f},{z:.6f},0,0,1,{i}\n" for i, (x, y, z) in enumerate(xyz))).encode()
    assert kind == "pts"
    return (f"{len(xyz)}\n" + "".join(
        f"{x:.6f} {y:.6f} {z:.6f} {i} {r} {g} {b}\n"
        for i, ((x, y, z), (r, g, b)) in enumerate(zip(xyz, rgb)))).encode()


def _npy(structured: bool) -> bytes:
    xyz, rgb = _points()
    if structured:
        arr = np.empty(len(xyz), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f4"),
                                        ("red", "u1"), ("green", "u1"), ("blue", "u1")])
        arr["x"], arr["y"], arr["z"] = xyz.T
        arr["red"], arr["green"], arr["blue"] = rgb.T
    else:
        arr = xyz
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _las(compressed: bool, workdir: Path) -> bytes:
    import laspy

    xyz, rgb = _points()
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([1000.0, 2000.0, 0.0])
    las = laspy.LasData(header)
    las.x, las.y, las.z = (xyz + [1000.0, 2000.0, 0.0]).T
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T
    las.intensity = np.arange(len(xyz), dtype=np.uint16)
    path = workdir / ("seed.laz" if compressed else "seed.las")
    las.write(str(path))
    return path.read_bytes()


def _e57(workdir: Path) -> bytes:
    import pye57

    xyz, rgb = _points()
    path = workdir / "seed.e57"
    with pye57.E57(str(path), mode="w") as e57:
        for part in (slice(0, 12), slice(12, None)):
            e57.write_scan_raw({"cartesianX": xyz[part, 0], "cartesianY": xyz[part, 1],
                                "cartesianZ": xyz[part, 2], "colorRed": rgb[part, 0],
                                "colorGreen": rgb[part, 1], "colorBlue": rgb[part, 2],
                                "intensity": np.full(len(xyz[part]), 0.5)})
    return path.read_bytes()


def _mesh(kind: str) -> bytes:
    import trimesh

    m = trimesh.creation.box(extents=(1.0, 2.0, 0.5))
    if kind == "obj":
        return trimesh.exchange.obj.export_obj(m, include_normals=True).encode()
    if kind == "off":
        return trimesh.exchange.off.export_off(m).encode()
    if kind == "stl_ascii":
        return trimesh.exchange.stl.export_stl_ascii(m).encode()
    assert kind == "stl_binary"
    return trimesh.exchange.stl.export_stl(m)


#: seed name -> (extension, builder(workdir) -> bytes)
SEEDS = {
    "ply_ascii": (".ply", lambda d: _ply(binary=False)),
    "ply_binary_le": (".ply", lambda d: _ply(binary=True, byte_order="<")),
    "ply_binary_be": (".ply", lambda d: _ply(binary=True, byte_order=">", faces=False)),
    "pcd_ascii": (".pcd", lambda d: _pcd(binary=False)),
    "pcd_binary": (".pcd", lambda d: _pcd(binary=True)),
    "xyz": (".xyz", lambda d: _text("xyz")),
    "txt": (".txt", lambda d: _text("txt")),
    "csv": (".csv", lambda d: _text("csv")),
    "pts": (".pts", lambda d: _text("pts")),
    "npy": (".npy", lambda d: _npy(structured=False)),
    "npy_structured": (".npy", lambda d: _npy(structured=True)),
    "las": (".las", lambda d: _las(False, d)),
    "laz": (".laz", lambda d: _las(True, d)),
    "e57": (".e57", _e57),
    # the same bytes, but every mutation gets valid page checksums: past libE57's
    # CRC check, into its XML and binary sections
    "e57_checksummed": (".e57", _e57),
    "obj": (".obj", lambda d: _mesh("obj")),
    "stl_ascii": (".stl", lambda d: _mesh("stl_ascii")),
    "stl_binary": (".stl", lambda d: _mesh("stl_binary")),
    "off": (".off", lambda d: _mesh("off")),
}

_WORKDIR: list[Path] = []
_SEED_BYTES: dict[str, bytes] = {}
_COUNTER = [0]


def workdir() -> Path:
    """A scratch directory for this process, made on first use, removed at exit."""
    if not _WORKDIR:
        _WORKDIR.append(Path(tempfile.mkdtemp(prefix="stoneline-fuzz-")))
        atexit.register(shutil.rmtree, _WORKDIR[0], ignore_errors=True)
    return _WORKDIR[0]


def seed_bytes(name: str) -> bytes:
    if name not in _SEED_BYTES:
        _SEED_BYTES[name] = SEEDS[name][1](workdir())
    return _SEED_BYTES[name]


# ---------------------------------------------------------------- oracle


class ReaderHang(BaseException):
    """A reader ran past :data:`HANG_S`.  Not an ``Exception``: hypothesis stops
    at once instead of shrinking (every shrink step would hang again)."""


@contextlib.contextmanager
def _hang_alarm(seconds: int, data: bytes, ext: str):
    """Stop an example that runs longer than ``seconds`` (Unix main thread only).

    The alarm's exception escapes a Python-level loop; read_cloud turns it into
    an InvalidInputError, so a flag tells that it fired.  The input is saved
    for the report.
    """
    usable = hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()
    if not usable:
        yield
        return
    hung = []

    def on_alarm(signum, frame):
        hung.append(True)
        raise TimeoutError(f"reader hung for more than {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    except TimeoutError:
        if not hung:
            raise
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
        if hung:
            keep = Path(tempfile.mkdtemp(prefix="stoneline-hang-")) / f"hang{ext}"
            keep.write_bytes(data)
            raise ReaderHang(f"a reader ran for more than {seconds} s on {keep} "
                             f"(first bytes {data[:120]!r})")


def _check_error(exc: InvalidInputError, path: Path) -> None:
    msg = str(exc)
    assert "\n" not in msg and "\r" not in msg, f"multi-line message: {msg!r}"
    assert msg.startswith(f"{path}: "), f"message does not start with the path: {msg!r}"
    assert len(msg) > len(str(path)) + 3, f"empty problem: {msg!r}"


def _check_cloud(cloud: PointCloud) -> None:
    assert isinstance(cloud, PointCloud)
    assert cloud.xyz.dtype == np.float64 and cloud.xyz.ndim == 2 and cloud.xyz.shape[1] == 3
    assert len(cloud) >= 1
    assert cloud.offset.shape == (3,) and np.isfinite(cloud.offset).all(), cloud.offset
    if cloud.colors is not None:
        assert cloud.colors.dtype == np.uint8 and cloud.colors.shape == cloud.xyz.shape
    if cloud.normals is not None:
        assert cloud.normals.shape == cloud.xyz.shape
    if cloud.faces is not None:
        assert cloud.faces.ndim == 2 and cloud.faces.shape[1] == 3
        assert cloud.faces.min() >= 0 and cloud.faces.max() < len(cloud)


def _read(path: Path):
    """read_cloud's outcome: the cloud, or None after a well-formed InvalidInputError."""
    try:
        cloud = read_cloud(path)
    except InvalidInputError as exc:
        _check_error(exc, path)
        return None
    _check_cloud(cloud)
    return cloud


#: Formats whose stream reads everything read_cloud reads (a PLY stream maps
#: the vertex element only, so a broken later element fails read_cloud alone).
SAME_VERDICT = {".npy", ".las", ".laz"}


def _stream(path: Path, cloud: PointCloud | None) -> None:
    """open_source + iter_chunks: well-formed error, or chunks as read_cloud reads them."""
    try:
        src = open_source(path)
        step = max(7, -(-src.count // 16))  # several chunks, a bounded number of them
        chunks = list(iter_chunks(src, chunk_size=step))
    except InvalidInputError as exc:
        _check_error(exc, path)
        if path.suffix in SAME_VERDICT:
            assert cloud is None, f"read_cloud reads it but the stream fails: {exc}"
        return
    assert src.count >= 1
    if path.suffix in SAME_VERDICT:
        assert cloud is not None, "the stream reads a file read_cloud rejects"
    xyz = np.concatenate([c[1] for c in chunks])
    assert xyz.dtype == np.float64 and xyz.shape == (src.count, 3)
    assert [c[0] for c in chunks] == list(range(0, src.count, step))
    for _, x, col in chunks:
        assert (col is None) == (not src.has_colors)
        assert col is None or (col.dtype == np.uint8 and col.shape == x.shape)
    if cloud is not None and src.format != "memory":
        # the same file read two ways gives the same points
        assert src.count == len(cloud), (src.count, len(cloud))
        # (read_cloud subtracted its offset from the same float64 values)
        with np.errstate(all="ignore"):
            np.testing.assert_array_equal(xyz - cloud.offset, cloud.xyz)


def _count(path: Path, cloud: PointCloud | None) -> None:
    """count_points (the memory check before reading): the reader's own refusal of an empty file, else a
    count (the reader's, when it says it is exact)."""
    try:
        n, exact = count_points(path)
    except InvalidInputError as exc:
        _check_error(exc, path)
        assert cloud is None, f"read_cloud reads it but count_points fails: {exc}"
        return
    assert isinstance(n, int) and n >= 1
    if exact and cloud is not None and path.suffix in SAME_VERDICT:
        assert n == len(cloud), (n, len(cloud))


class _StrayLogRecords(logging.Handler):
    """Collects WARNING+ records no handler below the root would take.

    With logging not configured (the CLI), Python's last-resort handler
    prints those to stderr, beside the one-line error.  (Under pytest the
    root logger has handlers, so the last-resort handler never shows them.)
    """

    def __init__(self):
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record):
        lg = logging.getLogger(record.name)
        while lg is not None and lg is not logging.root:
            if lg.handlers or not lg.propagate:
                return
            lg = lg.parent
        self.records.append(record)


def check_file(data: bytes, ext: str) -> None:
    """Write ``data`` with extension ``ext`` and run the oracle on it."""
    _COUNTER[0] += 1
    # a fresh name every time: nothing can be cached by path, size and mtime
    path = workdir() / f"case{_COUNTER[0]}{ext}"
    path.write_bytes(data)
    if KEEP_LAST:  # a native crash (abort, segfault) takes the process: keep its input
        Path(KEEP_LAST).with_suffix(ext).write_bytes(data)
    try:
        stray = _StrayLogRecords()
        logging.root.addHandler(stray)
        try:
            with _hang_alarm(HANG_S, data, ext), warnings.catch_warnings(record=True) as caught:
                # a reader's warning would reach the user's terminal as more lines
                # beside the one-line error (or a successful read): a bug too
                warnings.simplefilter("always")
                cloud = _read(path)
                _count(path, cloud)
                if ext in STREAMABLE:
                    _stream(path, cloud)
        finally:
            logging.root.removeHandler(stray)
        assert not caught, "reader warnings: " + "; ".join(
            f"{w.category.__name__}: {w.message} ({Path(w.filename).name}:{w.lineno})"
            for w in caught)
        assert not stray.records, "log records that would reach stderr: " + "; ".join(
            f"{r.name}: {r.getMessage()}" for r in stray.records)
    finally:
        path.unlink(missing_ok=True)


# ------------------------------------------------------------- mutations


def _header_end(data: bytes) -> int:
    """Bytes of the (text) header: up to the first body marker, or 1 KiB."""
    for marker in (b"end_header", b"\nDATA ", b"\x00"):
        at = data.find(marker)
        if at > 0:
            nl = data.find(b"\n", at)
            return nl + 1 if nl > 0 else at
    return min(len(data), 1024)


_NUMBERS = [b"0", b"1", b"-1", b"2", b"3", b"7", b"255", b"256", b"65535", b"4294967295",
            b"4294967296", b"2147483648", b"99999999999999999999", b"1e308", b"-1e308", b"nan",
            b"inf", b"1.5", b"", b"x"]


def _crc32c_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_CRC32C = _crc32c_table()


def with_e57_checksums(data: bytes) -> bytes:
    """``data`` padded to whole 1024-byte E57 pages, each with its CRC-32C (big-endian)."""
    data = bytearray(data)
    data += b"\0" * (-len(data) % 1024)
    for at in range(0, len(data), 1024):
        crc = 0xFFFFFFFF
        for b in data[at:at + 1020]:
            crc = _CRC32C[(crc ^ b) & 0xFF] ^ (crc >> 8)
        data[at + 1020:at + 1024] = (crc ^ 0xFFFFFFFF).to_bytes(4, "big")
    return bytes(data)


def _finish(name: str, data: bytes) -> bytes:
    return with_e57_checksums(data) if name == "e57_checksummed" else data


@st.composite
def mutated(draw, name: str):
    data = bytearray(seed_bytes(name))
    lo, head = 0, _header_end(bytes(data))
    if name.startswith("e57"):  # the XML section, at the end, says what the binary holds
        lo, head = max(bytes(data).find(b"<?xml"), 0), len(data)
    for _ in range(draw(st.integers(1, 4))):
        n = len(data)
        where = draw(st.sampled_from(["head", "any"]))
        if where == "head" and lo < min(head, n):
            pos = draw(st.integers(lo, min(head, n) - 1))
        else:
            pos = draw(st.integers(0, max(n, 1) - 1))
        op = draw(st.sampled_from(["flip", "byte", "truncate", "insert", "delete", "overwrite",
                                   "dup_line", "drop_line", "number", "repeat_tail"]))
        if op == "flip" and n:
            data[pos % n] ^= 1 << draw(st.integers(0, 7))
        elif op == "byte" and n:
            data[pos % n] = draw(st.sampled_from([0, 10, 13, 32, 45, 46, 48, 57, 101, 127, 255]))
        elif op == "truncate":
            del data[pos:]
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 64))]
        elif op == "overwrite":
            chunk = draw(st.binary(min_size=1, max_size=16))
            data[pos:pos + len(chunk)] = chunk
        elif op in ("dup_line", "drop_line"):
            start = data.rfind(b"\n", 0, pos) + 1
            end = data.find(b"\n", pos)
            end = n if end < 0 else end + 1
            line = bytes(data[start:end])
            if op == "dup_line":
                data[start:start] = line * draw(st.integers(1, 3))
            else:
                del data[start:end]
        elif op == "number":
            # replace the run of digits at or after pos (header counts, sizes, ...)
            i = pos
            while i < n and not chr(data[i]).isdigit():
                i += 1
            j = i
            while j < n and (chr(data[j]).isdigit() or data[j] in b".-+e"):
                j += 1
            data[i:j] = draw(st.sampled_from(_NUMBERS))
        elif op == "repeat_tail":
            data += data[pos:]
    return _finish(name, bytes(data))


@st.composite
def random_after_magic(draw, name: str):
    """Random bytes, bare or behind the first line / bytes of the valid file."""
    junk = draw(st.binary(max_size=2048))
    valid = seed_bytes(name)
    keep = draw(st.sampled_from([0, 4, 8, 16, "line", "head"]))
    if keep == "line":
        prefix = valid[: valid.find(b"\n") + 1] if b"\n" in valid[:200] else valid[:8]
    elif keep == "head":
        prefix = valid[:_header_end(valid)]
    else:
        prefix = valid[:keep]
    return _finish(name, prefix + junk)


# ----------------------------------------------------------------- tests


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_seed_is_valid(name):
    """Every seed file reads as it should: the mutations start from valid bytes."""
    ext = SEEDS[name][0]
    path = workdir() / f"seed_{name}{ext}"
    path.write_bytes(seed_bytes(name))
    cloud = read_cloud(path)
    _check_cloud(cloud)
    expected = 8 if ext in (".obj", ".stl", ".off") else 24
    assert len(cloud) == expected
    if ext in STREAMABLE:
        _stream(path, cloud)


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_random_bytes(name):
    @FUZZ
    @given(data=random_after_magic(name))
    def run(data):
        check_file(data, SEEDS[name][0])

    run()


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_mutated_valid_file(name):
    @FUZZ
    @given(data=mutated(name))
    def run(data):
        check_file(data, SEEDS[name][0])

    run()
