"""Bad-input corpus: every case runs through the CLI with a decided behaviour.

Each input is generated here (no data files): empty, header-only, truncated,
miscounted, garbage, mislabelled, unreadable, degenerate or extreme clouds.
A case ends in one of two ways:

* exit 3, exactly one stderr line ``stoneline: error: <path>: <problem>``
  naming the file and the problem, and no output file (nor a temporary one)
  left behind; or
* exit 0 with a correct result (and, where the case asks, the count of what
  was dropped or merged in the summary).

The table in docs/robustness.md lists the cases and their decided behaviour.
Clouds are small (a few thousand points) so the whole file runs in seconds.
"""

from __future__ import annotations

import builtins
import errno
import io
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import v_groove
from conftest import xyz_ply as ply

from stoneline.cli import main
from stoneline.cloud import PointCloud
from stoneline.io import read_cloud, sample_surface
from stoneline.labels import BOUNDARY, NONE, RIDGE, VALLEY

pytestmark = pytest.mark.slow  # a slow module: pytest -m "not slow" leaves it out

ROOT = Path(__file__).resolve().parents[2]
EXTENSIONS = (".ply", ".pcd", ".xyz", ".txt", ".csv", ".pts", ".npy", ".las", ".laz", ".e57",
              ".obj", ".stl", ".off")


# ------------------------------------------------------------------ shapes


def groove(n=3000, seed=0):
    """Open square [-1, 1]^2 with a V-groove along y: ridges, a valley, a border."""
    return v_groove(np.random.default_rng(seed), n)


def box(n=2000, seed=0, extents=(1.0, 0.8, 0.6)):
    """Points sampled on the surface of a box (12 convex edges)."""
    import trimesh

    m = trimesh.creation.box(extents=extents)
    mesh = PointCloud(xyz=np.asarray(m.vertices, dtype=float), faces=np.asarray(m.faces))
    return sample_surface(mesh, n, seed=seed).xyz


def plane(n=2500, seed=0):
    """Jittered grid on z = 0 in [0, 1]^2."""
    rng = np.random.default_rng(seed)
    m = int(np.sqrt(n))
    g = (np.stack(np.meshgrid(np.arange(m), np.arange(m)), -1).reshape(-1, 2) + 0.5) / m
    g += rng.uniform(-0.2, 0.2, g.shape) / m
    return np.c_[g, np.zeros(len(g))]


# ---------------------------------------------------------------- writers


def ascii_ply(path: Path, xyz, declared=None) -> Path:
    rows = "".join(f"{x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in xyz)
    n = len(xyz) if declared is None else declared
    path.write_text(f"ply\nformat ascii 1.0\nelement vertex {n}\nproperty double x\n"
                    f"property double y\nproperty double z\nend_header\n{rows}")
    return path


def pcd_header(n, data="binary"):
    return (f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n").encode()


def las(path: Path, xyz, scale=0.001, offset=(0.0, 0.0, 0.0)) -> Path:
    """A LAS (or, by the suffix, LAZ) file of point format 3."""
    import laspy

    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([scale] * 3)
    header.offsets = np.asarray(offset, dtype=float)
    data = laspy.LasData(header)
    data.x, data.y, data.z = np.asarray(xyz, dtype=float).T
    data.write(str(path))
    return path


def e57(path: Path, scans) -> Path:
    """An E57 file, one scan per ``(local xyz, translation)``."""
    import pye57

    with pye57.E57(str(path), mode="w") as f:
        for xyz, t in scans:
            f.write_scan_raw({"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1],
                              "cartesianZ": xyz[:, 2]},
                             rotation=np.array([1.0, 0.0, 0.0, 0.0]),
                             translation=np.asarray(t, dtype=float))
    return path


def valid_bytes(ext: str, tmp: Path) -> bytes:
    """A small valid file of each format (for wrong-extension and truncation cases)."""
    xyz = box(300)
    p = tmp / f"valid{ext}"
    if ext == ".ply":
        ply(p, xyz)
    elif ext in (".las", ".laz"):
        las(p, xyz + [1000.0, 2000.0, 0.0], offset=(1000.0, 2000.0, 0.0))
    elif ext == ".npy":
        np.save(p, xyz)
    elif ext == ".pcd":
        p.write_bytes(pcd_header(len(xyz)) + xyz.astype("<f4").tobytes())
    else:
        raise AssertionError(ext)
    return p.read_bytes()


# ----------------------------------------------------------------- running


def detect(capsys, path, out, *extra, quiet=True):
    """``stoneline detect PATH -o OUT [-q]``: exit code, stdout, stderr."""
    capsys.readouterr()
    code = main(["detect", str(path), "-o", str(out), *extra] + (["-q"] if quiet else []))
    got = capsys.readouterr()
    return code, got.out, got.err


def refused(capsys, tmp_path, path, *words, command="detect", options=()):
    """Run ``command`` on ``path``; assert exit 3, one stderr line naming it, no output."""
    capsys.readouterr()
    if command == "detect":
        out = tmp_path / "out.ply"
        code = main(["detect", str(path), "-o", str(out), "-q", *options])
    else:
        out = tmp_path / "drawing"
        code = main(["draw", str(path), "-o", str(out), "-q", *options])
    got = capsys.readouterr()
    lines = got.err.splitlines()
    assert code == 3, (code, got.err)
    assert len(lines) == 1 and got.err.endswith("\n"), got.err
    line = lines[0]
    assert line.startswith("stoneline: error: "), line
    assert Path(path).name in line, line
    for w in words:
        assert w.lower() in line.lower(), (w, line)
    assert not out.exists(), "an output was written"
    assert not [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]
    return line


def result(out: Path):
    """Labels, scores and global coordinates of a detect output."""
    c = read_cloud(out)
    return (np.asarray(c.fields["label"]), np.asarray(c.fields["score"], dtype=np.float64),
            c.global_xyz())


def succeeded(capsys, path, out, *extra, quiet=True):
    code, o, e = detect(capsys, path, out, *extra, quiet=quiet)
    assert code == 0, e
    assert e == "", e
    return result(out) + (o,)


@pytest.fixture(scope="module")
def reference():
    """Labels of the groove at the origin, scale 1 (the comparison for offsets and units)."""
    from stoneline.method.run import detect_cloud

    return detect_cloud(PointCloud(xyz=groove())).labels


def same_labels(a, b) -> float:
    return float(np.mean(np.asarray(a) == np.asarray(b)))


# ------------------------------------------------------------ empty, headers


@pytest.mark.parametrize("ext", EXTENSIONS)
def test_empty_file(capsys, tmp_path, ext):
    path = tmp_path / f"empty{ext}"
    path.write_bytes(b"")
    refused(capsys, tmp_path, path, "empty file")


def test_ply_header_only(capsys, tmp_path):
    data = ply(tmp_path / "full.ply", box(500)).read_bytes()
    path = tmp_path / "header.ply"
    path.write_bytes(data[: data.index(b"end_header\n") + 11])
    refused(capsys, tmp_path, path, "truncated binary PLY", "expected 500 vertices, found 0")


def test_ascii_ply_header_only(capsys, tmp_path):
    path = ascii_ply(tmp_path / "header.ply", np.empty((0, 3)), declared=10)
    refused(capsys, tmp_path, path, "truncated ASCII PLY", "expected 10 vertices, found 0")


def test_ply_zero_vertices(capsys, tmp_path):
    path = ascii_ply(tmp_path / "zero.ply", np.empty((0, 3)))
    refused(capsys, tmp_path, path, "zero points")


def test_pcd_header_only(capsys, tmp_path):
    path = tmp_path / "header.pcd"
    path.write_bytes(pcd_header(500))
    refused(capsys, tmp_path, path, "truncated binary PCD", "expected 500 points")


# -------------------------------------------------------------- truncation


TRUNCATED = {
    ".ply": ("truncated binary PLY", "expected 300 vertices"),
    ".pcd": ("truncated binary PCD", "expected 300 points"),
    ".npy": ("truncated .npy file", "shape (300, 3)"),
    ".las": ("truncated LAS file", "header says 300 points"),
    ".laz": ("truncated LAZ file", "header says 300 points"),
}


@pytest.mark.parametrize("ext", sorted(TRUNCATED))
def test_truncated_binary(capsys, tmp_path, ext):
    data = valid_bytes(ext, tmp_path)
    path = tmp_path / f"cut{ext}"
    path.write_bytes(data[: len(data) * 2 // 3 + 1])  # not on a record boundary
    refused(capsys, tmp_path, path, *TRUNCATED[ext])


def test_ply_says_more_vertices_than_present(capsys, tmp_path):
    data = ply(tmp_path / "full.ply", box(500)).read_bytes()
    path = tmp_path / "more.ply"
    path.write_bytes(data.replace(b"element vertex 500", b"element vertex 600", 1))
    refused(capsys, tmp_path, path, "truncated binary PLY", "expected 600 vertices, found 500")


def test_ascii_ply_too_few_rows(capsys, tmp_path):
    path = ascii_ply(tmp_path / "few.ply", box(500), declared=520)
    refused(capsys, tmp_path, path, "truncated ASCII PLY", "expected 520 vertices, found 500")


def test_ascii_ply_more_rows_than_declared_reads_the_declared(capsys, tmp_path):
    xyz = box(1200)
    path = ascii_ply(tmp_path / "extra.ply", xyz, declared=1000)
    labels, _, got, _ = succeeded(capsys, path, tmp_path / "out.ply")
    assert len(labels) == 1000  # data after the declared elements is ignored
    np.testing.assert_allclose(got, xyz[:1000], rtol=1e-8)


def test_ply_with_a_corrupt_face_count_is_refused_at_once(capsys, tmp_path):
    # plyfile allocated (and filled) an object array of 2**31 faces first: minutes, gigabytes
    from plyfile import PlyData, PlyElement

    v = np.zeros(300, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"], v["y"], v["z"] = box(300).T
    f = np.zeros(10, dtype=[("vertex_indices", "i4", (3,))])
    path = tmp_path / "faces.ply"
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")]).write(str(path))
    path.write_bytes(path.read_bytes().replace(b"element face 10", b"element face 2147483648"))
    refused(capsys, tmp_path, path, "truncated binary PLY", "expected 2147483648 faces")


def test_laz_with_a_corrupt_chunk_size_is_refused(capsys, tmp_path):
    # lazrs allocated chunk size x point size bytes (61 GB here) and aborted the process
    import laspy

    data = bytearray(valid_bytes(".laz", tmp_path))
    with laspy.open(io.BytesIO(bytes(data))) as r:
        rec = bytes([v for v in r.header.vlrs if type(v).__name__ == "LasZipVlr"][0].record_data)
    at = bytes(data).index(rec) + 12  # chunk size, u32
    data[at:at + 4] = (1_795_212_112).to_bytes(4, "little")
    path = tmp_path / "chunk.laz"
    path.write_bytes(bytes(data))
    refused(capsys, tmp_path, path, "corrupt LAZ file", "a chunk of 1795212112 points")


def test_laz_with_corrupt_compression_items_is_refused(capsys, tmp_path):
    # LAZ has no checksum: lazrs decoded garbage (differently when streamed)
    import laspy

    data = bytearray(valid_bytes(".laz", tmp_path))
    with laspy.open(io.BytesIO(bytes(data))) as r:
        rec = bytes([v for v in r.header.vlrs if type(v).__name__ == "LasZipVlr"][0].record_data)
    at = bytes(data).index(rec) + 34  # the first item: POINT10 (type 6)
    data[at] = 7
    path = tmp_path / "items.laz"
    path.write_bytes(bytes(data))
    refused(capsys, tmp_path, path, "corrupt LAZ file", "do not match point format 3")


def test_ascii_pcd_too_few_rows(capsys, tmp_path):
    xyz = box(300)
    rows = "".join(f"{x:.7g} {y:.7g} {z:.7g}\n" for x, y, z in xyz)
    path = tmp_path / "few.pcd"
    path.write_bytes(pcd_header(320, "ascii") + rows.encode())
    refused(capsys, tmp_path, path, "truncated ASCII PCD", "expected 320 points, found 300")


def test_las_header_says_more_points_than_a_chunk_table_holds(capsys, tmp_path):
    data = bytearray(valid_bytes(".laz", tmp_path))
    data[107:111] = (1_000_000).to_bytes(4, "little")  # legacy point count (LAS 1.2)
    path = tmp_path / "overstated.laz"
    path.write_bytes(bytes(data))
    refused(capsys, tmp_path, path, "truncated LAZ file", "header says 1000000 points")


def test_las_with_billions_of_vlrs_is_refused_at_once(capsys, tmp_path):
    # laspy reads VLRs one by one however many the header claims: this hung for hours
    data = bytearray(valid_bytes(".las", tmp_path))
    data[100:104] = (4_000_000_000).to_bytes(4, "little")
    path = tmp_path / "vlrs.las"
    path.write_bytes(bytes(data))
    refused(capsys, tmp_path, path, "corrupt LAS header", "4000000000 VLRs")


def test_laz_with_a_corrupt_chunk_table_prints_one_line(capsys, tmp_path, monkeypatch):
    import laspy

    path = tmp_path / "table.laz"
    data = bytearray(valid_bytes(".laz", tmp_path))
    with laspy.open(io.BytesIO(bytes(data))) as r:
        start = r.header.offset_to_point_data
    table = int.from_bytes(data[start:start + 8], "little")
    data[table + 4:table + 8] = (2**31).to_bytes(4, "little")  # chunk count
    path.write_bytes(bytes(data))
    # as in a terminal: no logging configured, so library log records would
    # reach stderr through Python's last-resort handler
    monkeypatch.setattr(logging.root, "handlers", [])
    refused(capsys, tmp_path, path, "corrupt LAZ chunk table")


@pytest.mark.parametrize(("shape", "words"), [
    ("(-1, 3)", ("bad shape",)),
    ("(1000000000000, 3)", ("truncated .npy file", "needs 24000000000000 data bytes")),
], ids=["negative", "terabytes"])
def test_npy_with_an_impossible_shape(capsys, tmp_path, shape, words):
    buf = io.BytesIO()
    np.save(buf, np.zeros((300, 3)))
    raw = buf.getvalue()
    end = raw.index(b"\n")  # the header dict, padded with spaces to its fixed length
    head = raw[:end].replace(b"(300, 3)", shape.encode()).rstrip(b" ")
    path = tmp_path / "shape.npy"
    path.write_bytes(head.ljust(end) + raw[end:])
    refused(capsys, tmp_path, path, *words)


# ----------------------------------------------------------------- garbage

GARBAGE_WORDS = {
    ".ply": "not a valid PLY file", ".pcd": "not a PCD file", ".npy": "not a .npy file",
    ".las": "not a LAS/LAZ file (no 'LASF' signature", ".laz": "no 'LASF' signature",
    ".e57": "not an E57 file (no 'ASTM-E57' signature", ".obj": "not a valid OBJ file", ".off": "not a valid OFF file",
    ".stl": "not a valid STL file",
    ".xyz": "binary content", ".txt": "binary content", ".csv": "binary content",
    ".pts": "binary content",
}


@pytest.mark.parametrize("ext", EXTENSIONS)
def test_garbage_bytes(capsys, tmp_path, ext):
    path = tmp_path / f"garbage{ext}"
    path.write_bytes(np.random.default_rng(11).bytes(5000))
    refused(capsys, tmp_path, path, GARBAGE_WORDS[ext])


NOT_THE_FORMAT = [  # (file name, text, words of the message)
    ("table.ply", "x,y,z\n1,2,3\n4,5,6\n", ("not a valid PLY file", "expected 'ply'")),
    ("README.xyz", "# Stoneline\n\nReads point clouds and draws lines.\nSee the docs.\n",
     ("needs at least 3 numeric columns",)),
    ("notes.pcd", "Some notes about the scan\n", ("not a PCD file",)),
    ("points.npy", "1 2 3\n4 5 6\n", ("no NUMPY magic",)),
    ("scan.las", "1 2 3\n4 5 6\n", ("not a LAS/LAZ file", "no 'LASF' signature")),
    ("scan.e57", "1 2 3\n4 5 6\n", ("not an E57 file", "no 'ASTM-E57' signature")),
    ("mesh.stl", "1 2 3\n4 5 6\n", ("not a valid STL file",)),
    ("two_columns.csv", "x,y\n1,2\n3,4\n", ("needs at least 3 numeric columns",)),
    ("words.csv", "x,y,z\n1,2,three\n4,5,6\n", ("needs at least 3 numeric columns",)),
]


@pytest.mark.parametrize("case", NOT_THE_FORMAT, ids=[c[0] for c in NOT_THE_FORMAT])
def test_text_that_is_not_the_format(capsys, tmp_path, case):
    name, text, words = case
    path = tmp_path / name
    path.write_text(text)
    refused(capsys, tmp_path, path, *words)


# --------------------------------------------------------- wrong extension


def test_binary_ply_named_las(capsys, tmp_path):
    path = tmp_path / "cloud.las"
    path.write_bytes(valid_bytes(".ply", tmp_path))
    refused(capsys, tmp_path, path, "not a LAS/LAZ file", "no 'LASF' signature; it starts b'ply")


def test_las_named_ply(capsys, tmp_path):
    path = tmp_path / "cloud.ply"
    path.write_bytes(valid_bytes(".las", tmp_path))
    refused(capsys, tmp_path, path, "not a valid PLY file", "expected 'ply'")


def test_binary_ply_named_xyz(capsys, tmp_path):
    path = tmp_path / "cloud.xyz"
    path.write_bytes(valid_bytes(".ply", tmp_path))
    refused(capsys, tmp_path, path, "not a text point file (binary content)")


def test_laz_named_las_is_read(capsys, tmp_path):
    # laspy tells LAZ from LAS by the header, not the name: the content decides
    xyz = box(2000) + [1000.0, 2000.0, 0.0]
    path = tmp_path / "compressed.las"
    path.write_bytes(las(tmp_path / "c.laz", xyz, offset=(1000.0, 2000.0, 0.0)).read_bytes())
    labels, _, got, _ = succeeded(capsys, path, tmp_path / "out.ply")
    assert len(labels) == 2000
    np.testing.assert_allclose(got, xyz, atol=0.0005 + 1e-9)


# -------------------------------------------------------------- the path


def test_unknown_extension(capsys, tmp_path):
    path = ply(tmp_path / "scan.foo", box(300))
    line = refused(capsys, tmp_path, path, "unknown extension '.foo'", "supported: .csv")
    assert ".ply" in line and ".e57" in line


def test_no_extension(capsys, tmp_path):
    path = ply(tmp_path / "scan", box(300))
    refused(capsys, tmp_path, path, "no file extension", "supported:")


def test_directory_as_input(capsys, tmp_path):
    path = tmp_path / "scans.ply"
    path.mkdir()
    refused(capsys, tmp_path, path, "is a directory")


def test_missing_path(capsys, tmp_path):
    refused(capsys, tmp_path, tmp_path / "missing.ply", "no such file")


def test_no_read_permission(capsys, tmp_path, monkeypatch):
    path = ply(tmp_path / "secret.ply", box(300))
    if os.geteuid() != 0:
        path.chmod(0)
    else:  # root reads anything: make the reader's open fail as it would
        real_open = builtins.open

        def guarded_open(file, *args, **kwargs):
            if isinstance(file, (str, os.PathLike)) and os.fspath(file) == str(path):
                raise PermissionError(errno.EACCES, "Permission denied", str(path))
            return real_open(file, *args, **kwargs)

        monkeypatch.setattr(builtins, "open", guarded_open)
    try:
        refused(capsys, tmp_path, path, "permission denied")
    finally:
        path.chmod(0o644)


# ----------------------------------------------------- degenerate clouds

TOO_SMALL = {
    "one point": (np.zeros((1, 3)), "1 points; at least 4 are needed"),
    "three points": (np.eye(3), "3 points; at least 4 are needed"),
    "all identical": (np.ones((200, 3)), "all points are identical"),
    "all NaN": (np.full((50, 3), np.nan), "no point has finite coordinates (all 50 are NaN"),
}


@pytest.mark.parametrize("case", sorted(TOO_SMALL))
def test_too_few_distinct_points_is_refused(capsys, tmp_path, case):
    xyz, words = TOO_SMALL[case]
    path = ply(tmp_path / "tiny.ply", xyz)
    code, _, err = detect(capsys, path, tmp_path / "out.ply")
    assert code == 3 and len(err.splitlines()) == 1, err
    assert err.startswith("stoneline: error: ") and words in err, err
    assert not (tmp_path / "out.ply").exists()


@pytest.mark.parametrize("case", sorted(TOO_SMALL))
def test_too_few_distinct_points_message_names_the_file(capsys, tmp_path, case):
    xyz, words = TOO_SMALL[case]
    refused(capsys, tmp_path, ply(tmp_path / "tiny.ply", xyz), words)


def test_collinear_points_are_all_boundary(capsys, tmp_path):
    t = np.linspace(0.0, 1.0, 1000)
    labels, score, _, _ = succeeded(capsys, ply(tmp_path / "line.ply", np.c_[t, 2 * t, 3 * t]),
                                    tmp_path / "out.ply")
    # a curve has no surface to crease: no ridge or valley; every point is on its border
    assert not np.isin(labels, (RIDGE, VALLEY)).any()
    assert (labels == BOUNDARY).all()


def test_flat_plane_has_no_creases_and_a_boundary_on_its_border(capsys, tmp_path):
    xyz = plane()
    labels, _, _, _ = succeeded(capsys, ply(tmp_path / "plane.ply", xyz), tmp_path / "out.ply")
    assert not np.isin(labels, (RIDGE, VALLEY)).any()
    edge = np.minimum.reduce([xyz[:, 0], 1 - xyz[:, 0], xyz[:, 1], 1 - xyz[:, 1]])
    spacing = 1.0 / np.sqrt(len(xyz))
    b = labels == BOUNDARY
    assert b.any() and edge[b].max() < 3 * spacing  # on the border only ...
    for side in (xyz[:, 0] < spacing, xyz[:, 0] > 1 - spacing, xyz[:, 1] < spacing,
                 xyz[:, 1] > 1 - spacing):
        assert b[side].mean() > 0.5  # ... and along all four sides


def test_nan_and_inf_coordinates_are_dropped_and_counted(capsys, tmp_path, reference):
    xyz = groove()
    bad = [5, 50, 500, 2999]
    xyz[5] = np.nan
    xyz[50, 1] = np.inf
    xyz[500, 2] = -np.inf
    xyz[2999, 0] = np.nan
    labels, score, _, out = succeeded(capsys, ply(tmp_path / "holes.ply", xyz),
                                      tmp_path / "out.ply", quiet=False)
    assert "4 non-finite dropped" in out
    assert (labels[bad] == NONE).all() and np.isnan(score[bad]).all()
    keep = np.setdiff1d(np.arange(len(xyz)), bad)
    assert np.isfinite(score[keep]).mean() > 0.99
    assert same_labels(labels[keep], reference[keep]) >= 0.99


def test_huge_offsets(capsys, tmp_path, reference):
    xyz = groove() + [5.0e6, 5.0e6, 5.0e6]
    labels, _, got, _ = succeeded(capsys, ply(tmp_path / "utm.ply", xyz), tmp_path / "out.ply")
    assert same_labels(labels, reference) >= 0.99
    np.testing.assert_array_equal(got, xyz)  # written back exactly, offset restored


@pytest.mark.parametrize("scale", [1e-4, 1e5], ids=["tiny_units", "huge_units"])
def test_tiny_and_huge_units(capsys, tmp_path, reference, scale):
    xyz = groove() * scale
    labels, _, got, _ = succeeded(capsys, ply(tmp_path / "scaled.ply", xyz), tmp_path / "out.ply")
    assert same_labels(labels, reference) >= 0.99
    np.testing.assert_allclose(got, xyz, rtol=1e-12, atol=1e-12 * scale)


def test_heavy_duplication_is_merged_and_counted(capsys, tmp_path, reference):
    xyz = np.repeat(groove(), 5, axis=0)  # every point 5 times, copies adjacent
    labels, score, _, out = succeeded(capsys, ply(tmp_path / "dup.ply", xyz),
                                      tmp_path / "out.ply", quiet=False)
    assert "12000 duplicate points merged" in out
    copies = labels.reshape(-1, 5)
    assert (copies == copies[:, :1]).all()
    s = score.reshape(-1, 5)
    np.testing.assert_array_equal(s, np.repeat(s[:, :1], 5, axis=1))
    assert same_labels(copies[:, 0], reference) >= 0.99


def test_two_clusters_far_apart(capsys, tmp_path):
    a = box(2000, seed=1)
    xyz = np.r_[a, a + [1.0e4, 0.0, 0.0]]
    labels, _, got, _ = succeeded(capsys, ply(tmp_path / "two.ply", xyz), tmp_path / "out.ply")
    first, second = labels[:2000], labels[2000:]
    for part in (first, second):
        assert (part == RIDGE).sum() > 50  # the box edges, in both clusters
    assert same_labels(first, second) >= 0.99
    np.testing.assert_allclose(got, xyz, rtol=0, atol=1e-9)


@pytest.mark.parametrize("where", [7, 0])
def test_absurd_coordinate_in_a_cloud_is_refused(capsys, tmp_path, where):
    xyz = groove()
    xyz[where] = [1.0e300, 0.0, 0.0]  # a corrupt record: finite, but no geometry survives it
    path = ply(tmp_path / "corrupt.ply", xyz)
    refused(capsys, tmp_path, path, "1e+300", "span")
    refused(capsys, tmp_path, path, "1e+300", command="draw", options=("--tiles", "2", "--scheduler", "inline"))


def test_a_far_outlier_within_the_extent_limit_is_kept(capsys, tmp_path):
    xyz = groove()
    xyz[7] = [1.0e9, 0.0, 0.0]  # far, but a length float64 can still work with
    labels, _, got, _ = succeeded(capsys, ply(tmp_path / "far.ply", xyz), tmp_path / "out.ply")
    clean, *_ = succeeded(capsys, ply(tmp_path / "clean.ply", np.delete(xyz, 7, axis=0)), tmp_path / "c.ply")
    assert same_labels(np.delete(labels, 7), clean) >= 0.99
    assert got[7, 0] == 1.0e9


# ----------------------------------------------------------- LAS, E57, OBJ


def test_las_scale_and_offset_round_trip_exactly(capsys, tmp_path):
    import laspy

    xyz = groove() * 10 + [512_345.0, 5_123_456.0, 310.0]
    path = las(tmp_path / "geo.las", xyz, scale=0.001, offset=(512_000.0, 5_123_000.0, 300.0))
    labels, _, got, _ = succeeded(capsys, path, tmp_path / "out.ply")
    f = laspy.read(str(path))
    expected = np.stack([np.asarray(getattr(f, c), dtype=np.float64) * s + o
                         for c, s, o in zip("XYZ", f.header.scales, f.header.offsets)], axis=1)
    np.testing.assert_array_equal(got, expected)  # bit for bit
    assert np.abs(got - xyz).max() <= 0.0005 + 1e-9
    assert np.isin(labels, (RIDGE, VALLEY)).any()


def test_e57_with_two_scans(capsys, tmp_path):
    # two grooved panels, each scanned from 3 units above (points in the scanner's frame)
    a, b = groove(1500, seed=2) - [0, 0, 3.0], groove(1000, seed=3) - [0, 0, 3.0]
    t0, t1 = np.array([100.0, 0.0, 3.0]), np.array([103.0, 0.0, 3.0])
    path = e57(tmp_path / "scans.e57", [(a, t0), (b, t1)])
    labels, _, got, _ = succeeded(capsys, path, tmp_path / "out.ply")
    assert len(labels) == 1500 + 1000  # both scans, concatenated in order
    # float32 storage, each scan moved by its pose
    np.testing.assert_allclose(got, np.r_[a + t0, b + t1], rtol=0, atol=1e-4)
    for scan in (labels[:1500], labels[1500:]):
        assert (scan == RIDGE).sum() > 20 and (scan == VALLEY).sum() > 10


def test_obj_without_faces_is_a_point_cloud(capsys, tmp_path):
    xyz = box(2000)
    path = tmp_path / "points.obj"
    path.write_text("# vertices only\n" + "".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in xyz))
    labels, _, got, _ = succeeded(capsys, path, tmp_path / "out.ply")
    assert len(labels) == 2000
    np.testing.assert_allclose(got, xyz, rtol=1e-8, atol=1e-9)
    assert (labels == RIDGE).sum() > 50


def test_obj_face_with_a_corrupt_index_is_refused_at_once(capsys, tmp_path):
    # trimesh sized its arrays by the index: tens of gigabytes for one bad face
    xyz = box(500)
    text = "".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in xyz)
    path = tmp_path / "bad_face.obj"
    path.write_text(text + "vn 0 0 1\nf 1//1 2//1 3//1\nf 2147483648//1 4//1 1//1\n")
    refused(capsys, tmp_path, path, "not a valid OBJ file",
            "a face references vertex 2147483648 but there are 500 vertices")


def test_latin1_obj_is_read(capsys, tmp_path):
    # trimesh needs the optional charset_normalizer for non-UTF-8 text; this failed
    xyz = box(2000)
    text = "# Löwe, Kalkstein (Übersicht)\n" + "".join(
        f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in xyz)
    path = tmp_path / "latin1.obj"
    path.write_bytes(text.encode("latin-1"))
    labels, _, got, _ = succeeded(capsys, path, tmp_path / "out.ply")
    assert len(labels) == 2000


def test_stl_whose_binary_header_starts_with_solid(capsys, tmp_path):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3)
    data = bytearray(trimesh.exchange.stl.export_stl(m))
    data[:12] = b"solid binary"  # some writers do this
    path = tmp_path / "sphere.stl"
    path.write_bytes(bytes(data))
    labels, _, _, _ = succeeded(capsys, path, tmp_path / "out.ply")
    assert len(labels) == len(m.vertices)


def test_corrupt_binary_stl_with_solid_header(capsys, tmp_path):
    import trimesh

    data = bytearray(trimesh.exchange.stl.export_stl(trimesh.creation.box()))
    data[:5] = b"solid"
    data[80:84] = (10**9).to_bytes(4, "little")
    path = tmp_path / "corrupt.stl"
    path.write_bytes(bytes(data))
    refused(capsys, tmp_path, path, "not a valid STL file", "1000000000 triangles")


def test_library_log_records_stay_off_stderr(capsys, tmp_path, monkeypatch):
    # trimesh logs a malformed facet normal with a traceback; with logging not
    # configured Python's last-resort handler printed it beside the summary
    import trimesh

    text = trimesh.exchange.stl.export_stl_ascii(trimesh.creation.icosphere(subdivisions=3))
    path = tmp_path / "normal.stl"
    path.write_text(text.replace("facet normal ", "facet normal x ", 1))
    monkeypatch.setattr(logging.root, "handlers", [])
    code, _, err = detect(capsys, path, tmp_path / "out.ply")
    assert code == 0 and err == "", err


# ------------------------------------------------------------- text details


def test_csv_with_bom_and_crlf(capsys, tmp_path):
    xyz = box(2000)
    text = "x,y,z\r\n" + "".join(f"{x:.9g},{y:.9g},{z:.9g}\r\n" for x, y, z in xyz)
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    labels, _, got, _ = succeeded(capsys, path, tmp_path / "out.ply")
    np.testing.assert_allclose(got, xyz, rtol=1e-8, atol=1e-9)


def test_binary_compressed_pcd_is_refused_with_a_hint(capsys, tmp_path):
    path = tmp_path / "packed.pcd"
    path.write_bytes(pcd_header(10, "binary_compressed") + b"\x00" * 64)
    refused(capsys, tmp_path, path, "binary_compressed", "not supported")


# ------------------------------------------------------------ non-ASCII names

NAME = "löwe_石.ply"


def test_non_ascii_name_in_an_error_message(capsys, tmp_path):
    path = tmp_path / NAME
    path.write_bytes(b"\x00\x01 not a ply")
    refused(capsys, tmp_path, path, "not a valid PLY file")


def test_non_ascii_name_error_prints_on_an_ascii_terminal(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(b"\x00\x01 not a ply")
    env = dict(os.environ, PYTHONIOENCODING="ascii", LC_ALL="C", LANG="C")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    res = subprocess.run([sys.executable, "-m", "stoneline", "detect", str(path), "-o",
                          str(tmp_path / "out.ply"), "-q"], capture_output=True, env=env)
    err = res.stderr.decode("ascii")
    assert res.returncode == 3 and len(err.splitlines()) == 1, err
    assert "l\\xf6we_\\u77f3.ply" in err  # escaped, not a UnicodeEncodeError


def test_non_ascii_name_works(capsys, tmp_path):
    path = ply(tmp_path / NAME, groove())
    succeeded(capsys, path, tmp_path / "out.ply")


# ------------------------------------------------------------------- draw


def test_draw_refuses_garbage_and_creates_no_directory(capsys, tmp_path):
    path = tmp_path / "garbage.las"
    path.write_bytes(np.random.default_rng(5).bytes(3000))
    refused(capsys, tmp_path, path, "not a LAS/LAZ file", command="draw")


def test_draw_refuses_a_truncated_file(capsys, tmp_path):
    data = valid_bytes(".ply", tmp_path)
    path = tmp_path / "cut.ply"
    path.write_bytes(data[:-7])
    refused(capsys, tmp_path, path, "truncated binary PLY", command="draw")


def test_draw_counts_dropped_points_in_its_report(capsys, tmp_path):
    xyz = groove()
    xyz[[3, 30, 300]] = np.nan
    out = tmp_path / "drawing"
    capsys.readouterr()
    code = main(["draw", str(ply(tmp_path / "holes.ply", xyz)), "-o", str(out), "-q",
                 "--units", "m"])
    err = capsys.readouterr().err
    assert code == 0 and err == "", err
    report = json.loads((out / "report.json").read_text())
    assert report["counts"]["dropped_nonfinite"] == 3
    assert report["points"] == len(xyz)
    assert report["counts"]["lines"]["valley"] >= 1 and report["counts"]["lines"]["ridge"] >= 1


def test_draw_with_a_non_ascii_name(capsys, tmp_path):
    out = tmp_path / "drawing"
    code = main(["draw", str(ply(tmp_path / NAME, groove())), "-o", str(out), "-q", "--units", "m"])
    assert code == 0 and (out / "report.json").exists()
