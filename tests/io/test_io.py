"""Tests of stoneline.io: every reader round-trips a file written by the
format's own library (or by hand where there is none), errors are one-line
InvalidInputErrors naming the file, write_ply is typed and atomic, and
sample_surface samples the surface."""

from __future__ import annotations

import os

import numpy as np
import pytest

from stoneline.cloud import PointCloud
from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.io import READERS, atomic_output, read_cloud, sample_surface, write_ply

GEO = np.array([5.0e6, 4.2e6, 310.0])  # a georeferenced origin (UTM-like metres)


def _cloud(n=50, seed=1, geo=True):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-20, 20, size=(n, 3)) + (GEO if geo else 0.0)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    rgb = rng.integers(0, 256, size=(n, 3), dtype=np.uint8)
    return xyz, nrm, rgb


def _assert_one_line_naming(exc_info, path):
    msg = str(exc_info.value)
    assert os.path.basename(str(path)) in msg
    assert "\n" not in msg


# --------------------------------------------------------------------- PLY


def _plyfile_vertex(xyz, nrm, rgb, xyz_type="f8"):
    dt = [("x", xyz_type), ("y", xyz_type), ("z", xyz_type),
          ("nx", "f4"), ("ny", "f4"), ("nz", "f4"),
          ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1"),
          ("scalar_curv", "f4")]
    v = np.empty(len(xyz), dtype=dt)
    for i, c in enumerate("xyz"):
        v[c] = xyz[:, i]
    for i, c in enumerate(("nx", "ny", "nz")):
        v[c] = nrm[:, i]
    for i, c in enumerate(("red", "green", "blue")):
        v[c] = rgb[:, i]
    v["alpha"] = 255
    v["scalar_curv"] = np.arange(len(xyz), dtype=np.float32)
    return v


@pytest.mark.parametrize(("text", "byte_order"), [(False, "<"), (False, ">"), (True, "=")],
                         ids=["binary_le", "binary_be", "ascii"])
def test_ply_roundtrip_double(tmp_path, text, byte_order):
    from plyfile import PlyData, PlyElement

    xyz, nrm, rgb = _cloud()
    path = tmp_path / "cloud.ply"
    PlyData([PlyElement.describe(_plyfile_vertex(xyz, nrm, rgb), "vertex")],
            text=text, byte_order=byte_order).write(str(path))
    c = read_cloud(path)
    assert isinstance(c, PointCloud) and len(c) == len(xyz)
    assert np.abs(c.offset).max() > 1e5  # georeferenced -> an offset was chosen
    np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=1e-8)
    np.testing.assert_allclose(c.normals, nrm, atol=1e-6)
    np.testing.assert_array_equal(c.colors, rgb)
    assert c.colors.dtype == np.uint8
    assert set(c.fields) == {"alpha", "scalar_curv"}
    np.testing.assert_array_equal(c.fields["scalar_curv"], np.arange(len(xyz)))
    assert c.faces is None and c.source == str(path)


def test_ply_float32_coordinates_become_float64_exactly(tmp_path):
    from plyfile import PlyData, PlyElement

    xyz, nrm, rgb = _cloud(geo=False)
    path = tmp_path / "f32.ply"
    PlyData([PlyElement.describe(_plyfile_vertex(xyz, nrm, rgb, "f4"), "vertex")]).write(str(path))
    c = read_cloud(path)
    assert c.xyz.dtype == np.float64
    np.testing.assert_array_equal(c.global_xyz(), xyz.astype(np.float32).astype(np.float64))


def test_ply_float_colours_scaled(tmp_path):
    from plyfile import PlyData, PlyElement

    v = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"),
                           ("red", "f4"), ("green", "f4"), ("blue", "f4")])
    v["x"] = [0, 1, 2]
    v["red"] = [0.0, 0.5, 1.0]
    v["blue"] = 1.0
    path = tmp_path / "fc.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))
    c = read_cloud(path)
    np.testing.assert_array_equal(c.colors[:, 0], [0, 128, 255])
    np.testing.assert_array_equal(c.colors[:, 2], [255, 255, 255])


def test_ply_mesh_polygons_fan_triangulated(tmp_path):
    from plyfile import PlyData, PlyElement

    v = np.zeros(5, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"] = [0, 1, 1, 0, 2]
    v["y"] = [0, 0, 1, 1, 0]
    f = np.empty(2, dtype=[("vertex_indices", object)])
    f["vertex_indices"] = [np.array([0, 1, 2, 3], "i4"), np.array([1, 4, 2], "i4")]
    for text in (False, True):
        path = tmp_path / f"poly_{text}.ply"
        PlyData([PlyElement.describe(v, "vertex"),
                 PlyElement.describe(f, "face", val_types={"vertex_indices": "int32"})],
                text=text).write(str(path))
        c = read_cloud(path)
        np.testing.assert_array_equal(c.faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])


def test_ply_triangle_mesh_and_tristrips(tmp_path):
    from plyfile import PlyData, PlyElement

    v = np.zeros(6, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"] = np.arange(6)
    tri = np.empty(2, dtype=[("vertex_index", "i4", (3,))])
    tri["vertex_index"] = [[0, 1, 2], [3, 4, 5]]
    path = tmp_path / "tri.ply"
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(tri, "face")]).write(str(path))
    np.testing.assert_array_equal(read_cloud(path).faces, [[0, 1, 2], [3, 4, 5]])

    strips = np.empty(1, dtype=[("vertex_indices", object)])
    strips["vertex_indices"][0] = np.array([0, 1, 2, 3, -1, 2, 3, 4, 4, 5], "i4")
    path = tmp_path / "strips.ply"
    PlyData([PlyElement.describe(v, "vertex"),
             PlyElement.describe(strips, "tristrips", val_types={"vertex_indices": "int32"})]
            ).write(str(path))
    # strip 0 1 2 3 -> (0 1 2), (2 1 3); strip 2 3 4 4 5 -> (2 3 4), degenerate dropped
    np.testing.assert_array_equal(read_cloud(path).faces, [[0, 1, 2], [2, 1, 3], [2, 3, 4]])


def test_ply_ascii_fast_path_matches_plyfile(tmp_path):
    from plyfile import PlyData, PlyElement

    from stoneline.io.ply import _read_ascii_fast, _read_with_plyfile

    xyz, nrm, rgb = _cloud(n=30)
    tri = np.empty(10, dtype=[("vertex_indices", "i4", (3,))])
    tri["vertex_indices"] = np.arange(30).reshape(10, 3)
    path = tmp_path / "mesh_ascii.ply"
    PlyData([PlyElement.describe(_plyfile_vertex(xyz, nrm, rgb), "vertex"),
             PlyElement.describe(tri, "face")], text=True).write(str(path))
    fast = _read_ascii_fast(path)
    assert fast is not None  # the vectorised path handled it
    slow = _read_with_plyfile(path)
    assert list(fast[0]) == list(slow[0])
    for k in fast[0]:
        np.testing.assert_array_equal(fast[0][k], slow[0][k])
        assert fast[0][k].dtype.kind == slow[0][k].dtype.kind
    np.testing.assert_array_equal(fast[1], slow[1])
    c = read_cloud(path)
    np.testing.assert_array_equal(c.faces, np.arange(30).reshape(10, 3))
    np.testing.assert_array_equal(c.colors, rgb)

    # a blank line inside the body: left to plyfile, which rejects it
    text = path.read_text().replace("end_header\n", "end_header\n\n", 1)
    blank = tmp_path / "blank.ply"
    blank.write_text(text)
    assert _read_ascii_fast(blank) is None
    with pytest.raises(InvalidInputError, match="malformed ASCII PLY") as ei:
        read_cloud(blank)
    _assert_one_line_naming(ei, blank)

    lines = path.read_text().splitlines(keepends=True)
    hdr = next(i for i, ln in enumerate(lines) if ln.startswith("end_header"))
    trunc = tmp_path / "trunc_ascii.ply"
    trunc.write_text("".join(lines[: hdr + 1 + 20]))
    expected = r"truncated ASCII PLY \(expected 30 vertices, found 20\)"
    with pytest.raises(InvalidInputError, match=expected):
        read_cloud(trunc)


def test_ply_errors(tmp_path):
    from plyfile import PlyData, PlyElement

    xyz, nrm, rgb = _cloud(n=40)
    good = tmp_path / "good.ply"
    PlyData([PlyElement.describe(_plyfile_vertex(xyz, nrm, rgb), "vertex")]).write(str(good))
    raw = good.read_bytes()
    trunc = tmp_path / "lion.ply"
    trunc.write_bytes(raw[: len(raw) - 100])
    expected = r"lion.ply: truncated binary PLY \(expected 40 vertices"
    with pytest.raises(InvalidInputError, match=expected) as ei:
        read_cloud(trunc)
    _assert_one_line_naming(ei, trunc)

    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(np.random.default_rng(0).bytes(500))
    with pytest.raises(InvalidInputError) as ei:
        read_cloud(garbage)
    _assert_one_line_naming(ei, garbage)

    noxyz = tmp_path / "noxyz.ply"
    PlyData([PlyElement.describe(np.zeros(3, dtype=[("a", "f4")]), "vertex")]).write(str(noxyz))
    with pytest.raises(InvalidInputError, match="x/y/z") as ei:
        read_cloud(noxyz)

    badface = tmp_path / "badface.ply"
    tri = np.empty(1, dtype=[("vertex_indices", "i4", (3,))])
    tri["vertex_indices"] = [[0, 1, 99]]
    PlyData([PlyElement.describe(_plyfile_vertex(xyz, nrm, rgb), "vertex"),
             PlyElement.describe(tri, "face")]).write(str(badface))
    with pytest.raises(InvalidInputError, match="vertex 99") as ei:
        read_cloud(badface)

    zero = tmp_path / "zero.ply"
    PlyData([PlyElement.describe(_plyfile_vertex(xyz[:0], nrm[:0], rgb[:0]), "vertex")]
            ).write(str(zero))
    with pytest.raises(InvalidInputError, match="zero points") as ei:
        read_cloud(zero)


# --------------------------------------------------------------------- PCD


def _pcd_header(fields, sizes, types, n, data, viewpoint="0 0 0 1 0 0 0"):
    return (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(fields)}\nSIZE {' '.join(map(str, sizes))}\n"
        f"TYPE {' '.join(types)}\nCOUNT {' '.join('1' for _ in fields)}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT {viewpoint}\nPOINTS {n}\nDATA {data}\n"
    ).encode()


def _pack_rgb(rgb):
    return (rgb[:, 0].astype(np.uint32) << 16) | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2]


def test_pcd_binary_roundtrip(tmp_path):
    xyz, nrm, rgb = _cloud(geo=False)
    n = len(xyz)
    fields = ["x", "y", "z", "rgb", "normal_x", "normal_y", "normal_z", "curvature", "label"]
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<f4"),
                   ("normal_x", "<f4"), ("normal_y", "<f4"), ("normal_z", "<f4"),
                   ("curvature", "<f4"), ("label", "<u4")])
    rec = np.zeros(n, dt)
    for i, c in enumerate("xyz"):
        rec[c] = xyz[:, i]
    rec["rgb"] = _pack_rgb(rgb).view(np.float32)
    for i, c in enumerate(("normal_x", "normal_y", "normal_z")):
        rec[c] = nrm[:, i]
    rec["curvature"] = 0.25
    rec["label"] = np.arange(n)
    path = tmp_path / "cloud.pcd"
    path.write_bytes(_pcd_header(fields, [4] * 9, ["F"] * 8 + ["U"], n, "binary",
                                 viewpoint="1.5 -2 3 1 0 0 0") + rec.tobytes())
    c = read_cloud(path)
    np.testing.assert_array_equal(c.global_xyz(), xyz.astype(np.float32).astype(np.float64))
    np.testing.assert_allclose(c.normals, nrm, atol=1e-6)
    np.testing.assert_array_equal(c.colors, rgb)
    assert set(c.fields) == {"curvature", "label"}
    np.testing.assert_array_equal(c.fields["label"], np.arange(n))
    np.testing.assert_array_equal(c.viewpoint + c.offset, [1.5, -2, 3])

    trunc = tmp_path / "trunc.pcd"
    trunc.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(InvalidInputError, match="truncated binary PCD") as ei:
        read_cloud(trunc)
    _assert_one_line_naming(ei, trunc)


def test_pcd_ascii_roundtrip(tmp_path):
    xyz, _, rgb = _cloud()
    n = len(xyz)
    packed = _pack_rgb(rgb)
    # PCL writes a float rgb in ASCII as its uint32; older writers as the float.
    body_int = "".join(f"{x:.17g} {y:.17g} {z:.17g} {p}\n" for (x, y, z), p in zip(xyz, packed))
    body_flt = "".join(
        f"{x:.17g} {y:.17g} {z:.17g} {f:.9g}\n"
        for (x, y, z), f in zip(xyz, packed.view(np.float32))
    )
    for k, body in enumerate((body_int, body_flt)):
        path = tmp_path / f"ascii{k}.pcd"
        path.write_bytes(_pcd_header(["x", "y", "z", "rgb"], [4] * 4, ["F"] * 4, n, "ascii")
                         + body.encode())
        c = read_cloud(path)
        np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=1e-8)
        np.testing.assert_array_equal(c.colors, rgb)
        assert c.viewpoint is None  # default VIEWPOINT 0 0 0 1 0 0 0


def test_pcd_errors(tmp_path):
    comp = tmp_path / "comp.pcd"
    comp.write_bytes(_pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 1, "binary_compressed")
                     + b"\x00" * 20)
    with pytest.raises(InvalidInputError, match="binary_compressed.*not supported") as ei:
        read_cloud(comp)
    _assert_one_line_naming(ei, comp)

    garbage = tmp_path / "garbage.pcd"
    garbage.write_bytes(np.random.default_rng(1).bytes(400))
    with pytest.raises(InvalidInputError) as ei:
        read_cloud(garbage)
    _assert_one_line_naming(ei, garbage)

    short = tmp_path / "short.pcd"
    short.write_bytes(_pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 3, "ascii")
                      + b"1 2 3\n4 5 6\n")
    with pytest.raises(InvalidInputError, match="expected 3 points, found 2"):
        read_cloud(short)


# -------------------------------------------------------------------- text


def test_xyz_no_header_with_rgb(tmp_path):
    xyz, _, rgb = _cloud()
    path = tmp_path / "cloud.xyz"
    path.write_text("".join(f"{x:.6f} {y:.6f} {z:.6f} {r} {g} {b}\n"
                            for (x, y, z), (r, g, b) in zip(xyz, rgb)))
    c = read_cloud(path)
    np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(c.colors, rgb)
    assert c.normals is None


def test_csv_with_header(tmp_path):
    xyz, nrm, rgb = _cloud()
    path = tmp_path / "cloud.csv"
    lines = ["X,Y,Z,Nx,Ny,Nz,Red,Green,Blue,Intensity"]
    lines += [",".join([f"{v:.17g}" for v in (*p, *q)] + [str(v) for v in c] + ["7"])
              for p, q, c in zip(xyz, nrm, rgb)]
    path.write_text("\n".join(lines) + "\n")
    c = read_cloud(path)
    np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=1e-8)
    np.testing.assert_allclose(c.normals, nrm, atol=1e-12)
    np.testing.assert_array_equal(c.colors, rgb)
    np.testing.assert_array_equal(c.fields["intensity"], 7)


def test_pts_count_line_and_txt_extras(tmp_path):
    xyz, _, rgb = _cloud()
    path = tmp_path / "scan.pts"
    path.write_text(f"{len(xyz)}\n" + "".join(
        f"{x:.4f} {y:.4f} {z:.4f} -1024 {r} {g} {b}\n" for (x, y, z), (r, g, b) in zip(xyz, rgb)))
    c = read_cloud(path)
    assert len(c) == len(xyz)
    np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=1e-4)
    np.testing.assert_array_equal(c.colors, rgb)
    np.testing.assert_array_equal(c.fields["intensity"], -1024)

    path = tmp_path / "scan.txt"  # 4 columns, tab separated: extra ignored
    path.write_text("".join(f"{x:.4f}\t{y:.4f}\t{z:.4f}\t0.5\n" for x, y, z in xyz))
    c = read_cloud(path)
    np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=1e-4)
    assert c.colors is None and c.fields == {}


def test_text_errors(tmp_path):
    two = tmp_path / "two.xyz"
    two.write_text("1 2\n3 4\n")
    with pytest.raises(InvalidInputError, match="3 numeric columns") as ei:
        read_cloud(two)
    _assert_one_line_naming(ei, two)
    extras = tmp_path / "extras.csv"  # ragged extra columns: coordinates still read
    extras.write_text("1,2,3,9\n4,5,6\n")
    np.testing.assert_array_equal(read_cloud(extras).xyz, [[1, 2, 3], [4, 5, 6]])
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("1,2,3\n4,5\n")
    with pytest.raises(InvalidInputError) as ei:
        read_cloud(ragged)
    _assert_one_line_naming(ei, ragged)


# --------------------------------------------------------------------- NPY


def test_npy_plain_and_structured(tmp_path):
    xyz, nrm, rgb = _cloud()
    path = tmp_path / "a.npy"
    np.save(path, np.hstack([xyz, np.ones((len(xyz), 2))]))
    np.testing.assert_array_equal(read_cloud(path).global_xyz(), xyz)

    rec = np.zeros(len(xyz), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"),
                                    ("nx", "f4"), ("ny", "f4"), ("nz", "f4"),
                                    ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                                    ("intensity", "u2")])
    for i, c in enumerate("xyz"):
        rec[c] = xyz[:, i]
    for i, c in enumerate(("nx", "ny", "nz")):
        rec[c] = nrm[:, i]
    for i, c in enumerate(("red", "green", "blue")):
        rec[c] = rgb[:, i]
    path = tmp_path / "s.npy"
    np.save(path, rec)
    c = read_cloud(path)
    np.testing.assert_array_equal(c.global_xyz(), xyz)
    np.testing.assert_allclose(c.normals, nrm, atol=1e-6)
    np.testing.assert_array_equal(c.colors, rgb)
    assert list(c.fields) == ["intensity"]

    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((4, 2)))
    with pytest.raises(InvalidInputError, match=r"\(n, 3\)"):
        read_cloud(bad)


# ----------------------------------------------------------------- LAS/LAZ


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_roundtrip(tmp_path, ext):
    import laspy

    xyz, _, rgb = _cloud()
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([5.0e6, 4.2e6, 0.0])
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T  # 16-bit colours
    las.intensity = np.arange(len(xyz), dtype=np.uint16)
    las.classification = np.full(len(xyz), 2, dtype=np.uint8)
    path = tmp_path / f"cloud.{ext}"
    las.write(str(path))
    c = read_cloud(path)
    np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=0.0005 + 1e-9)
    np.testing.assert_array_equal(c.colors, rgb)
    assert {"intensity", "classification", "return_number"} <= set(c.fields)
    np.testing.assert_array_equal(c.fields["intensity"], np.arange(len(xyz)))
    np.testing.assert_array_equal(c.fields["classification"], 2)


def test_las_garbage(tmp_path):
    path = tmp_path / "garbage.las"
    path.write_bytes(b"LASF" + np.random.default_rng(2).bytes(300))
    with pytest.raises(InvalidInputError) as ei:
        read_cloud(path)
    _assert_one_line_naming(ei, path)


# --------------------------------------------------------------------- E57


def test_e57_two_scans_with_pose(tmp_path):
    import pye57

    rng = np.random.default_rng(3)
    local0 = rng.uniform(-5, 5, (40, 3)).astype(np.float32).astype(np.float64)
    local1 = rng.uniform(-5, 5, (30, 3)).astype(np.float32).astype(np.float64)
    rgb0 = rng.integers(0, 256, (40, 3), dtype=np.uint8)
    rgb1 = rng.integers(0, 256, (30, 3), dtype=np.uint8)
    ang = np.deg2rad(30.0)
    quat = np.array([np.cos(ang / 2), 0.0, 0.0, np.sin(ang / 2)])  # w x y z, about z
    rot = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    t0 = GEO
    t1 = GEO + np.array([10.0, 0.0, 0.0])
    path = tmp_path / "scans.e57"
    with pye57.E57(str(path), mode="w") as e57:
        identity = np.array([1.0, 0.0, 0.0, 0.0])
        for local, rgb, q, t in ((local0, rgb0, quat, t0), (local1, rgb1, identity, t1)):
            e57.write_scan_raw(
                {"cartesianX": local[:, 0], "cartesianY": local[:, 1], "cartesianZ": local[:, 2],
                 "colorRed": rgb[:, 0], "colorGreen": rgb[:, 1], "colorBlue": rgb[:, 2],
                 "intensity": np.full(len(local), 0.5, np.float32)},
                rotation=q, translation=t)
    c = read_cloud(path)
    expected = np.vstack([local0 @ rot.T + t0, local1 + t1])
    np.testing.assert_allclose(c.global_xyz(), expected, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(c.colors, np.vstack([rgb0, rgb1]))
    np.testing.assert_array_equal(c.fields["scan_index"], [0] * 40 + [1] * 30)
    np.testing.assert_allclose(c.fields["intensity"], 0.5)
    np.testing.assert_allclose(c.viewpoint + c.offset, t0, atol=1e-9)


def test_e57_garbage(tmp_path):
    path = tmp_path / "garbage.e57"
    path.write_bytes(np.random.default_rng(4).bytes(2048))
    with pytest.raises(InvalidInputError) as ei:
        read_cloud(path)
    _assert_one_line_naming(ei, path)


# ------------------------------------------------------------------ meshes


@pytest.fixture
def cube():
    import trimesh

    return trimesh.creation.box(extents=(1.0, 1.0, 1.0))


@pytest.mark.parametrize("ext", ["obj", "stl", "off"])
def test_mesh_roundtrip(tmp_path, cube, ext):
    path = tmp_path / f"cube.{ext}"
    cube.export(str(path))
    c = read_cloud(path)
    assert c.faces is not None and c.faces.shape == (12, 3)
    tri = c.global_xyz()[c.faces]
    np.testing.assert_allclose(np.sort(tri.reshape(-1, 9), axis=0),
                               np.sort(cube.triangles.reshape(-1, 9), axis=0), atol=1e-6)
    assert c.normals is None  # the file had no vertex normals: none invented
    if ext != "stl":
        np.testing.assert_allclose(c.global_xyz(), cube.vertices, atol=1e-6)
    else:  # triangle soup: the 36 vertex copies are merged back into the 8 corners
        assert len(c) == 8
        np.testing.assert_allclose(np.sort(c.global_xyz(), axis=0), np.sort(cube.vertices, axis=0), atol=1e-6)


def test_obj_vertex_normals_kept(tmp_path, cube):
    path = tmp_path / "cube_n.obj"
    cube.vertex_normals  # noqa: B018 -- computing them makes trimesh export them
    cube.export(str(path))
    c = read_cloud(path)
    np.testing.assert_allclose(c.normals, cube.vertex_normals, atol=1e-6)


def test_obj_georeferenced_point_cloud(tmp_path):
    xyz, _, _ = _cloud()
    path = tmp_path / "pts.obj"
    path.write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in xyz))
    c = read_cloud(path)
    assert c.faces is None
    np.testing.assert_allclose(c.global_xyz(), xyz, rtol=0, atol=1e-8)


def test_sample_surface_cube(tmp_path, cube):
    path = tmp_path / "cube.off"
    (cube.apply_translation(GEO)).export(str(path))
    mesh = read_cloud(path)
    s = sample_surface(mesh, 500, seed=7)
    assert len(s) == 500
    np.testing.assert_array_equal(s.offset, mesh.offset)
    local = s.global_xyz() - GEO
    on_face = np.isclose(np.abs(local), 0.5, atol=1e-9)
    assert on_face.any(axis=1).all()
    assert (np.abs(local) <= 0.5 + 1e-9).all()
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    # outward normals of the box: the normal points along the axis the sample lies on
    axis = np.argmax(np.abs(s.normals), axis=1)
    assert on_face[np.arange(500), axis].all()
    np.testing.assert_array_equal(np.sign(s.normals[np.arange(500), axis]),
                                  np.sign(local[np.arange(500), axis]))
    fi = s.fields["face_index"]
    assert fi.shape == (500,) and fi.min() >= 0 and fi.max() < 12
    assert len(np.unique(fi)) == 12  # area-uniform: every face gets samples
    again = sample_surface(mesh, 500, seed=7)
    np.testing.assert_array_equal(again.xyz, s.xyz)
    other = sample_surface(mesh, 500, seed=8)
    assert not np.array_equal(other.xyz, s.xyz)


def test_sample_surface_errors():
    pc = PointCloud(xyz=np.zeros((3, 3)), source="pts.xyz")
    with pytest.raises(InvalidInputError, match="pts.xyz: has no faces to sample"):
        sample_surface(pc, 10)
    pc.faces = np.array([[0, 1, 2]])
    with pytest.raises(InvalidParameterError):
        sample_surface(pc, 0)
    with pytest.raises(InvalidInputError, match="zero surface area"):
        sample_surface(pc, 10)


# ---------------------------------------------------------- generic errors


def test_generic_errors(tmp_path):
    missing = tmp_path / "missing.ply"
    with pytest.raises(InvalidInputError, match="no such file") as ei:
        read_cloud(missing)
    _assert_one_line_naming(ei, missing)

    folder = tmp_path / "folder.ply"
    folder.mkdir()
    with pytest.raises(InvalidInputError, match="directory") as ei:
        read_cloud(folder)
    _assert_one_line_naming(ei, folder)

    for ext in sorted(READERS):
        empty = tmp_path / f"empty{ext}"
        empty.write_bytes(b"")
        with pytest.raises(InvalidInputError, match="empty file") as ei:
            read_cloud(empty)
        _assert_one_line_naming(ei, empty)

    unknown = tmp_path / "cloud.foo"
    unknown.write_text("1 2 3\n")
    with pytest.raises(InvalidInputError, match=r"unknown extension.*\.ply") as ei:
        read_cloud(unknown)
    _assert_one_line_naming(ei, unknown)


@pytest.mark.parametrize("ext", [".ply", ".pcd", ".las", ".laz", ".e57", ".npy", ".xyz",
                                 ".obj", ".stl", ".off"])
def test_garbage_never_leaks_library_errors(tmp_path, ext):
    path = tmp_path / f"junk{ext}"
    path.write_bytes(bytes(range(256)) * 3)
    with pytest.raises(InvalidInputError) as ei:
        read_cloud(path)
    _assert_one_line_naming(ei, path)


def test_extension_case_insensitive(tmp_path):
    path = tmp_path / "UPPER.XYZ"
    path.write_text("1 2 3\n4 5 6\n")
    np.testing.assert_array_equal(read_cloud(path).xyz, [[1, 2, 3], [4, 5, 6]])


# ---------------------------------------------------------------- writers


def test_write_ply_types_and_edges(tmp_path):
    from plyfile import PlyData

    n = 7
    vertex = {
        "x": np.linspace(5e6, 5e6 + 1, n), "y": np.zeros(n), "z": np.ones(n),
        "strength": np.linspace(0, 1, n, dtype=np.float32),
        "label": np.arange(n, dtype=np.uint8), "curve": np.arange(n, dtype=np.int32) - 3,
    }
    edges = {"vertex1": np.array([0, 1], np.int32), "vertex2": np.array([1, 2], np.int32),
             "kind": np.array([1, 2], np.uint8), "polyline": np.array([0, 0], np.int32)}
    path = tmp_path / "out.ply"
    write_ply(path, vertex, comments=["stoneline test", "sigma 0.5"], edges=edges)
    assert path.read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")
    ply = PlyData.read(str(path))
    assert ply.comments == ["stoneline test", "sigma 0.5"]
    types = {p.name: p.val_dtype for p in ply["vertex"].properties}
    assert types == {"x": "f8", "y": "f8", "z": "f8", "strength": "f4",
                     "label": "u1", "curve": "i4"}
    assert [p.name for p in ply["vertex"].properties] == list(vertex)
    for k, v in vertex.items():
        np.testing.assert_array_equal(ply["vertex"][k], v)
    for k, v in edges.items():
        np.testing.assert_array_equal(ply["edge"][k], v)
    np.testing.assert_array_equal(read_cloud(path).global_xyz()[:, 0], vertex["x"])
    assert sorted(os.listdir(tmp_path)) == ["out.ply"]  # no temp file left


def test_write_ply_rejects_bad_input(tmp_path):
    path = tmp_path / "bad.ply"
    with pytest.raises(InvalidParameterError):
        write_ply(path, {"x": np.zeros(3), "y": np.zeros(2)})
    with pytest.raises(InvalidParameterError):
        write_ply(path, {"x": np.zeros((3, 2))})
    with pytest.raises(InvalidParameterError):
        write_ply(path, {"x": np.array(["a", "b"])})
    with pytest.raises(InvalidParameterError):
        write_ply(tmp_path / "no" / "dir.ply", {"x": np.zeros(3)})
    assert os.listdir(tmp_path) == []


def test_atomic_output(tmp_path):
    path = tmp_path / "result.ply"
    path.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_output(path) as tmp:
            assert tmp.parent == path.parent and tmp != path
            tmp.write_bytes(b"partial")
            raise RuntimeError("boom")
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["result.ply"]

    fresh = tmp_path / "fresh.ply"
    with pytest.raises(RuntimeError):
        with atomic_output(fresh) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("boom")
    assert not fresh.exists()

    with atomic_output(path) as tmp:
        tmp.write_bytes(b"new")
    assert path.read_bytes() == b"new"
    assert os.listdir(tmp_path) == ["result.ply"]
