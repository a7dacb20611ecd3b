"""Tests of stoneline.io.stream: chunked reading gives bitwise the coordinates
read_cloud computes (LAS, LAZ, binary PLY, NPY), ranges and chunk sizes are
honoured, memory stays bounded by one chunk, other formats fall back to
memory, and every problem is a one-line InvalidInputError naming the file."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.io import PointSource, iter_chunks, open_source, read_cloud, read_rows

GEO = np.array([5.0e6, 4.2e6, 310.0])
ROOT = Path(__file__).resolve().parents[2]


def _xyz(rng, n, geo=True):
    return rng.uniform(-20, 20, size=(n, 3)) + (GEO if geo else 0.0)


def _concat(source, chunk_size, start=0, stop=None):
    chunks = list(iter_chunks(source, chunk_size, start, stop))
    firsts = [c[0] for c in chunks]
    xyz = np.concatenate([c[1] for c in chunks]) if chunks else np.empty((0, 3))
    cols = [c[2] for c in chunks]
    colors = None if not chunks or cols[0] is None else np.concatenate(cols)
    return firsts, xyz, colors, chunks


def _assert_same_as_read_cloud(path, chunk_size):
    """Chunks concatenated equal read_cloud's coordinates bit for bit (and colours)."""
    src = open_source(path)
    cloud = read_cloud(path)
    assert src.count == len(cloud)
    firsts, xyz, colors, chunks = _concat(src, chunk_size)
    assert firsts == list(range(0, src.count, chunk_size))
    for _, x, c in chunks:
        assert x.dtype == np.float64 and x.shape[1] == 3 and x.flags.c_contiguous
        assert c is None or (c.dtype == np.uint8 and c.shape == x.shape)
    # read_cloud subtracted its offset from the same float64 values ...
    np.testing.assert_array_equal(xyz - cloud.offset, cloud.xyz)
    # ... and adding it back is exact for these (Sterbenz-range) coordinates.
    np.testing.assert_array_equal(xyz, cloud.global_xyz())
    assert src.has_colors == (cloud.colors is not None)
    if cloud.colors is None:
        assert colors is None
    else:
        np.testing.assert_array_equal(colors, cloud.colors)
    return src, xyz, colors


def _one_line_naming(exc_info, path):
    msg = str(exc_info.value)
    assert os.path.basename(str(path)) in msg
    assert "\n" not in msg
    assert msg.startswith(str(path))
    return msg


# ------------------------------------------------------------------ LAS


def _write_las(path, xyz, rgb=None, point_format=3, version="1.2"):
    import laspy

    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([5.0e6, 4.2e6, 0.0])
    las = laspy.LasData(header)
    if len(xyz):
        las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if rgb is not None:
        las.red, las.green, las.blue = rgb.T
    las.write(str(path))


@pytest.mark.parametrize("ext", ["las", "laz"])
@pytest.mark.parametrize("bits", [16, 8])
def test_las_chunks_equal_read_cloud(tmp_path, rng, ext, bits):
    n = 1000
    rgb8 = rng.integers(0, 256, size=(n, 3)).astype(np.uint16)
    rgb = rgb8 * 257 if bits == 16 else rgb8
    path = tmp_path / f"cloud.{ext}"
    _write_las(path, _xyz(rng, n), rgb)
    src, _, colors = _assert_same_as_read_cloud(path, 137)
    assert src.format == "LAS" and src.has_colors and src.count == n
    np.testing.assert_array_equal(colors, rgb8)  # 16-bit shifted, 8-bit kept


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_without_colours(tmp_path, rng, ext):
    path = tmp_path / f"plain.{ext}"
    _write_las(path, _xyz(rng, 300), point_format=1)
    src, _, colors = _assert_same_as_read_cloud(path, 64)
    assert not src.has_colors and colors is None


def test_laz_is_read_in_bounded_chunks(tmp_path, rng, monkeypatch):
    import laspy

    n = 300_000
    path = tmp_path / "big.laz"
    _write_las(path, _xyz(rng, n), rng.integers(0, 65536, size=(n, 3)).astype(np.uint16))
    cloud = read_cloud(path)

    asked = []
    real = laspy.LasReader.read_points

    def spy(self, k):
        asked.append(k)
        return real(self, k)

    def no_full_read(*a, **k):
        raise AssertionError("laspy.read must not be used for streaming")

    monkeypatch.setattr(laspy.LasReader, "read_points", spy)
    monkeypatch.setattr(laspy, "read", no_full_read)
    src = open_source(path)
    asked.clear()  # the colour probe at open time is bounded too, checked below
    chunks = list(iter_chunks(src, 50_000))
    assert [c[0] for c in chunks] == list(range(0, n, 50_000))
    assert [len(c[1]) for c in chunks] == [50_000] * 6
    assert max(asked) == 50_000 and len(asked) == 6
    xyz = np.concatenate([c[1] for c in chunks])
    np.testing.assert_array_equal(xyz - cloud.offset, cloud.xyz)
    np.testing.assert_array_equal(np.concatenate([c[2] for c in chunks]), cloud.colors)


def test_laz_seek_to_any_start(tmp_path, rng):
    n = 120_000  # more than one LAZ chunk (50 000 points each)
    path = tmp_path / "seek.laz"
    _write_las(path, _xyz(rng, n), point_format=1)
    glob = read_cloud(path).global_xyz()
    src = open_source(path)
    firsts, xyz, _, chunks = _concat(src, 20_001, start=49_999, stop=109_000)
    assert firsts == [49_999, 70_000, 90_001]
    assert [len(c[1]) for c in chunks] == [20_001, 20_001, 18_999]
    np.testing.assert_array_equal(xyz, glob[49_999:109_000])
    xyz, colors = read_rows(src, 99_998, 100_003)
    np.testing.assert_array_equal(xyz, glob[99_998:100_003])
    assert colors is None


def test_las_probe_decides_colour_shift_for_whole_file(tmp_path, rng, monkeypatch):
    import stoneline.io.stream as stream

    n = 400
    rgb = rng.integers(0, 256, size=(n, 3)).astype(np.uint16)
    rgb[300] = 40000  # a 16-bit value beyond the probe
    path = tmp_path / "late.las"
    _write_las(path, _xyz(rng, n), rgb)
    monkeypatch.setattr(stream, "COLOR_PROBE_POINTS", 100)
    src = open_source(path)
    a = np.concatenate([c[2] for c in iter_chunks(src, 50)])
    b = np.concatenate([c[2] for c in iter_chunks(src, 400)])
    np.testing.assert_array_equal(a, b)  # the same rule for every chunk size
    np.testing.assert_array_equal(a[:300], rgb[:300])  # not shifted (probe saw <= 255)
    assert (a[300] == 255).all()  # clipped


# ------------------------------------------------------------------ PLY


def _ply_vertex(rng, n, xyz_type, colour_type="u1"):
    xyz = _xyz(rng, n)
    # Property order: an extra scalar first, colours between coordinates.
    dt = [("quality", "f4"), ("x", xyz_type), ("red", colour_type), ("y", xyz_type),
          ("green", colour_type), ("blue", colour_type), ("nx", "f4"), ("z", xyz_type),
          ("ny", "f4"), ("nz", "f4"), ("label", "i2")]
    v = np.zeros(n, dtype=dt)
    for i, c in enumerate("xyz"):
        v[c] = xyz[:, i]
    top = {"u1": 256, "u2": 65536}.get(colour_type, 1)
    for c in ("red", "green", "blue"):
        v[c] = rng.integers(0, top, n) if top > 1 else rng.uniform(0, 1, n)
    v["quality"] = rng.uniform(size=n)
    v["label"] = np.arange(n) % 7
    return v


@pytest.mark.parametrize("byte_order", ["<", ">"], ids=["le", "be"])
@pytest.mark.parametrize("xyz_type", ["f4", "f8"])
def test_binary_ply_chunks_equal_read_cloud(tmp_path, rng, byte_order, xyz_type):
    from plyfile import PlyData, PlyElement

    n = 777
    v = _ply_vertex(rng, n, xyz_type)
    path = tmp_path / "cloud.ply"
    PlyData([PlyElement.describe(v, "vertex")], byte_order=byte_order).write(str(path))
    src, _, colors = _assert_same_as_read_cloud(path, 100)
    assert src.format == "PLY" and src.has_colors and src.count == n
    np.testing.assert_array_equal(colors, np.stack([v["red"], v["green"], v["blue"]], 1))


@pytest.mark.parametrize("colour_type", ["u2", "f4"])
def test_binary_ply_wide_colours(tmp_path, rng, colour_type):
    from plyfile import PlyData, PlyElement

    v = _ply_vertex(rng, 500, "f8", colour_type)
    path = tmp_path / "wide.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))
    _assert_same_as_read_cloud(path, 64)  # colours as read_cloud converts them


def test_binary_ply_elements_before_and_after_vertex(tmp_path, rng):
    from plyfile import PlyData, PlyElement

    cam = np.zeros(3, dtype=[("view_x", "f4"), ("view_y", "f8"), ("id", "u1")])
    v = np.zeros(60, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    for i, c in enumerate("xyz"):
        v[c] = _xyz(rng, 60)[:, i]
    faces = np.zeros(2, dtype=[("vertex_indices", "i4", (3,))])
    faces["vertex_indices"] = [[0, 1, 2], [2, 3, 4]]
    path = tmp_path / "mesh.ply"
    PlyData([PlyElement.describe(cam, "camera"), PlyElement.describe(v, "vertex"),
             PlyElement.describe(faces, "face")]).write(str(path))
    src, _, colors = _assert_same_as_read_cloud(path, 7)
    assert src.format == "PLY" and not src.has_colors and colors is None


def test_ply_list_element_before_vertex_falls_back_to_memory(tmp_path, rng):
    from plyfile import PlyData, PlyElement

    v = np.zeros(20, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    v["x"] = np.arange(20)
    faces = np.zeros(1, dtype=[("vertex_indices", "i4", (3,))])
    path = tmp_path / "facefirst.ply"
    PlyData([PlyElement.describe(faces, "face"), PlyElement.describe(v, "vertex")]).write(
        str(path))
    src = open_source(path)
    assert src.format == "memory" and src.count == 20
    np.testing.assert_array_equal(_concat(src, 6)[1], read_cloud(path).global_xyz())
    with pytest.raises(InvalidInputError, match="cannot be streamed") as ei:
        open_source(path, allow_memory=False)
    _one_line_naming(ei, path)


def test_ascii_ply_falls_back_to_memory(tmp_path, rng):
    from plyfile import PlyData, PlyElement

    v = np.zeros(30, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    v["y"] = np.linspace(0, 1, 30)
    path = tmp_path / "text.ply"
    PlyData([PlyElement.describe(v, "vertex")], text=True).write(str(path))
    src = open_source(path)
    assert src.format == "memory"
    np.testing.assert_array_equal(_concat(src, 8)[1], read_cloud(path).global_xyz())
    with pytest.raises(InvalidInputError, match="ASCII PLY cannot be streamed") as ei:
        open_source(path, allow_memory=False)
    _one_line_naming(ei, path)


def test_nan_coordinates_pass_through(tmp_path, rng):
    from plyfile import PlyData, PlyElement

    v = np.zeros(10, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"] = np.arange(10)
    v["z"][3] = np.nan
    path = tmp_path / "nan.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))
    xyz, _ = read_rows(open_source(path), 0, 10)
    assert np.isnan(xyz[3, 2]) and np.isfinite(np.delete(xyz, 3, 0)).all()
    np.save(tmp_path / "nan.npy", np.array([[1.0, np.nan, 2.0], [3, 4, 5]]))
    xyz, _ = read_rows(tmp_path / "nan.npy", 0, 2)
    assert np.isnan(xyz[0, 1])


# ------------------------------------------------------------------ NPY


@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("dtype", ["<f8", ">f4", "<i4"])
def test_npy_plain_chunks_equal_read_cloud(tmp_path, rng, order, dtype):
    arr = np.asarray(np.c_[_xyz(rng, 500, geo=dtype != ">f4"), rng.uniform(size=500)],
                     dtype=dtype, order=order)
    path = tmp_path / "plain.npy"
    np.save(path, arr)
    src, _, colors = _assert_same_as_read_cloud(path, 33)
    assert src.format == "NPY" and not src.has_colors and colors is None


@pytest.mark.parametrize("byte_order", ["<", ">"])
def test_npy_structured_chunks_equal_read_cloud(tmp_path, rng, byte_order):
    n = 300
    dt = np.dtype([("intensity", "f4"), ("X", "f8"), ("Y", "f8"), ("Z", "f4"),
                   ("red", "u1"), ("green", "u1"), ("blue", "u1")]).newbyteorder(byte_order)
    arr = np.zeros(n, dtype=dt)
    xyz = _xyz(rng, n)
    arr["X"], arr["Y"], arr["Z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2] - GEO[2]
    rgb = rng.integers(0, 256, size=(n, 3), dtype=np.uint8)
    arr["red"], arr["green"], arr["blue"] = rgb.T
    path = tmp_path / "struct.npy"
    np.save(path, arr)
    src, _, colors = _assert_same_as_read_cloud(path, 41)
    assert src.format == "NPY" and src.has_colors
    np.testing.assert_array_equal(colors, rgb)


# ------------------------------------------------------ ranges and API


def test_start_stop_ranges_and_read_rows(tmp_path, rng):
    arr = _xyz(rng, 100)
    path = tmp_path / "r.npy"
    np.save(path, arr)
    src = open_source(path)
    firsts, xyz, _, chunks = _concat(src, 7, start=13, stop=50)
    assert firsts == list(range(13, 50, 7))
    assert [len(c[1]) for c in chunks] == [7] * 5 + [2]
    np.testing.assert_array_equal(xyz, arr[13:50])
    assert list(iter_chunks(src, 10, start=40, stop=40)) == []
    assert [c[0] for c in iter_chunks(src, 1000, start=99)] == [99]
    xyz, colors = read_rows(src, 5, 9)
    np.testing.assert_array_equal(xyz, arr[5:9])
    assert colors is None
    xyz, _ = read_rows(src, 100, 100)
    assert xyz.shape == (0, 3) and xyz.dtype == np.float64
    # A path works in place of a source, chunks are deterministic.
    again = [c[1] for c in iter_chunks(path, 7, 13, 50)]
    for (_, a, _), b in zip(chunks, again):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"chunk_size": 0}, "chunk_size"), ({"chunk_size": 2.5}, "chunk_size"),
    ({"chunk_size": True}, "chunk_size"), ({"start": -1}, "start"),
    ({"start": 5, "stop": 4}, "start"), ({"stop": 11}, "stop"), ({"start": 1.0}, "start"),
])
def test_bad_parameters(tmp_path, kwargs, match):
    path = tmp_path / "p.npy"
    np.save(path, np.zeros((10, 3)))
    with pytest.raises(InvalidParameterError, match=match):
        iter_chunks(open_source(path), **kwargs)


def test_source_is_a_small_value(tmp_path, rng):
    path = tmp_path / "v.npy"
    np.save(path, _xyz(rng, 50))
    a, b = open_source(path), open_source(str(path))
    assert isinstance(a, PointSource) and a == b and hash(a) == hash(b)
    assert a.path == path and a.count == 50
    c = pickle.loads(pickle.dumps(a))
    np.testing.assert_array_equal(read_rows(c, 0, 50)[0], read_rows(a, 0, 50)[0])


def test_memory_fallback_for_text(tmp_path, rng, monkeypatch):
    import stoneline.io.stream as stream

    arr = np.round(_xyz(rng, 40), 3)
    rgb = rng.integers(0, 256, size=(40, 3))
    path = tmp_path / "scan.xyz"
    np.savetxt(path, np.c_[arr, rgb], fmt=["%.3f"] * 3 + ["%d"] * 3)
    calls = []
    real = stream.read_cloud
    monkeypatch.setattr(stream, "read_cloud", lambda p: calls.append(p) or real(p))
    src = open_source(path)
    assert src.format == "memory" and src.count == 40 and src.has_colors
    assert "PointCloud" not in repr(src)
    cloud = real(path)
    for _ in range(2):
        _, xyz, colors, _ = _concat(src, 9)
        np.testing.assert_array_equal(xyz, cloud.global_xyz())
        np.testing.assert_array_equal(colors, cloud.colors)
    assert len(calls) == 1  # read once, cached in the source
    with pytest.raises(InvalidInputError, match="cannot be streamed; convert to LAS/LAZ") as ei:
        open_source(path, allow_memory=False)
    _one_line_naming(ei, path)


# --------------------------------------------------------------- errors


def _ply_bytes(n=10, claim=None, fmt="binary_little_endian"):
    head = (f"ply\nformat {fmt} 1.0\nelement vertex {claim if claim is not None else n}\n"
            "property float x\nproperty float y\nproperty float z\nend_header\n").encode()
    return head + np.arange(3 * n, dtype="<f4").tobytes()


def _error_cases(tmp_path, rng):
    cases = {}
    cases["missing.ply"] = None
    (tmp_path / "unknown.foo").write_text("1 2 3\n")
    cases["unknown.foo"] = "unknown extension"
    (tmp_path / "empty.las").write_bytes(b"")
    cases["empty.las"] = "empty file"
    (tmp_path / "trunc.ply").write_bytes(_ply_bytes(10, claim=11))
    cases["trunc.ply"] = r"truncated binary PLY \(expected 11 vertices, found 10\)"
    (tmp_path / "garbage.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\n"
                                            + rng.bytes(300))
    cases["garbage.ply"] = "not a valid PLY"
    (tmp_path / "nomagic.ply").write_bytes(rng.bytes(300))
    cases["nomagic.ply"] = "not a valid PLY"
    (tmp_path / "noz.ply").write_bytes(_ply_bytes(3).replace(b"property float z\n", b""))
    cases["noz.ply"] = "no z property"
    (tmp_path / "zero.ply").write_bytes(_ply_bytes(0))
    cases["zero.ply"] = "zero points"
    np.save(tmp_path / "trunc.npy", np.zeros((100, 3)))
    with open(tmp_path / "trunc.npy", "r+b") as fh:
        fh.truncate(os.path.getsize(tmp_path / "trunc.npy") - 8)
    cases["trunc.npy"] = "truncated .npy"
    np.save(tmp_path / "zero.npy", np.zeros((0, 3)))
    cases["zero.npy"] = "zero points"
    np.save(tmp_path / "narrow.npy", np.zeros((5, 2)))
    cases["narrow.npy"] = r"\(n, 3\)"
    np.save(tmp_path / "objects.npy", np.array([1, "a"], dtype=object), allow_pickle=True)
    cases["objects.npy"] = "pickled arrays are refused"
    (tmp_path / "garbage.npy").write_bytes(b"\x93NUMPY" + rng.bytes(200))
    cases["garbage.npy"] = "not a valid .npy"
    (tmp_path / "garbage.las").write_bytes(b"LASF" + rng.bytes(300))
    cases["garbage.las"] = ""
    _write_las(tmp_path / "zero.las", np.empty((0, 3)))
    cases["zero.las"] = "zero points"
    for ext in ("las", "laz"):
        full = tmp_path / f"full.{ext}"
        _write_las(full, _xyz(rng, 2000))
        data = full.read_bytes()
        (tmp_path / f"trunc.{ext}").write_bytes(data[: len(data) - 100])
        cases[f"trunc.{ext}"] = f"truncated {ext.upper()} file"
    return cases


def test_errors_are_one_line_naming_the_file(tmp_path, rng):
    for name, match in _error_cases(tmp_path, rng).items():
        path = tmp_path / name
        with pytest.raises(InvalidInputError) as ei:
            open_source(path)
        msg = _one_line_naming(ei, path)
        if match:
            assert __import__("re").search(match, msg), (name, msg)
        elif match is None:
            assert "no such file" in msg
        # read_cloud also rejects every one of them.
        with pytest.raises(InvalidInputError):
            read_cloud(path)


def test_file_truncated_after_open(tmp_path, rng):
    from plyfile import PlyData, PlyElement

    v = np.zeros(1000, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    path = tmp_path / "shrinks.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))
    src = open_source(path)
    with open(path, "r+b") as fh:
        fh.truncate(os.path.getsize(path) - 4000)
    with pytest.raises(InvalidInputError) as ei:
        list(iter_chunks(src, 100))
    _one_line_naming(ei, path)


# ------------------------------------------------------------ benchmark


def test_make_carved_laz_script_streams_back(tmp_path):
    out = tmp_path / "panel.laz"
    res = subprocess.run(
        [sys.executable, "-W", "error", str(ROOT / "benchmarks" / "make_carved_laz.py"),
         str(out), "--points", "30000", "--chunk", "7000", "--seed", "3"],
        capture_output=True, text=True, check=True)
    assert "30000 points" in res.stdout
    src = open_source(out)
    assert src.count == 30000 and src.format == "LAS"
    _, xyz, _, chunks = _concat(src, 10_000)
    assert len(chunks) == 3
    lo, hi = xyz.min(0), xyz.max(0)
    assert np.all(lo[:2] >= [500000.0, 5000000.0]) and np.all(hi[:2] <= [500004.0, 5000003.0])
    assert 99.9 < lo[2] < hi[2] < 100.1
    # Row strips bottom to top: y grows along the file, chunk by chunk.
    ys = [c[1][:, 1].mean() for c in chunks]
    assert ys[0] < ys[1] < ys[2]
