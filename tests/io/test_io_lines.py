"""Tests of the feature-line writers (PLY, OBJ, DXF), read_lines_ply and plot_lines:
round trips are exact in global coordinates, files are standard (plyfile, a
tiny OBJ parser, ezdxf with audit), bad input raises one-line errors."""

from __future__ import annotations

import os

import numpy as np
import pytest

from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.geometry.lines import Polyline
from stoneline.io import read_lines_ply, write_lines_dxf3d, write_lines_obj, write_lines_ply

OFFSET = np.array([5.0e6, 4.2e6, 310.0])  # a georeferenced origin


def _lines(seed=3):
    """Open and closed lines of every kind, local coordinates."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 25, endpoint=False)
    return [
        Polyline(rng.uniform(-2, 2, (7, 3)), 1),
        Polyline(np.c_[np.cos(t), np.sin(t), 0.1 * t], 2, closed=True),
        Polyline(rng.uniform(-2, 2, (2, 3)), 3),
        Polyline(rng.uniform(-2, 2, (4, 3)), 1, closed=True),
        Polyline(rng.uniform(-2, 2, (12, 3)), 3),
    ]


def _same(got, want, offset=OFFSET):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.kind == w.kind and g.closed == w.closed
        assert g.points.dtype == np.float64 and g.points.shape == w.points.shape
        np.testing.assert_allclose(g.points, w.points + offset, rtol=0, atol=1e-12)


def _assert_one_line_naming(exc_info, name):
    msg = str(exc_info.value)
    assert name in msg
    assert "\n" not in msg


# --------------------------------------------------------------------- PLY


def test_ply_roundtrip_with_offset(tmp_path):
    from plyfile import PlyData

    lines = _lines()
    path = tmp_path / "lines.ply"
    write_lines_ply(path, lines, offset=OFFSET, comments=["stoneline lines", "kinds 1 2 3"])
    ply = PlyData.read(str(path))
    assert ply.header.splitlines()[1] == "format binary_little_endian 1.0"
    assert ply.comments == ["stoneline lines", "kinds 1 2 3"]
    v, e = ply["vertex"], ply["edge"]
    assert [p.name for p in v.properties] == ["x", "y", "z"]
    assert all(v.data.dtype[c] == np.dtype("<f8") for c in "xyz")
    assert [p.name for p in e.properties] == ["vertex1", "vertex2", "kind", "polyline"]
    assert [e.data.dtype[c].str for c in ("vertex1", "vertex2", "kind", "polyline")] == \
        ["<i4", "<i4", "|u1", "<i4"]
    # vertices contiguous, in order, global coordinates; exact doubles
    xyz = np.stack([v.data[c] for c in "xyz"], axis=1)
    np.testing.assert_array_equal(xyz, np.concatenate([p.points for p in lines]) + OFFSET)
    # one edge per segment, closing edge last -> first
    n_edges = sum(len(p.points) - 1 + p.closed for p in lines)
    assert e.count == n_edges
    pid = np.asarray(e.data["polyline"])
    assert np.all(np.diff(pid) >= 0)
    np.testing.assert_array_equal(np.bincount(pid), [len(p.points) - 1 + p.closed for p in lines])
    np.testing.assert_array_equal(e.data["kind"], [lines[i].kind for i in pid])
    loop = np.flatnonzero(pid == 1)
    assert (e.data["vertex1"][loop[-1]], e.data["vertex2"][loop[-1]]) == (7 + 24, 7)
    _same(read_lines_ply(path), lines)


def test_ply_empty_list(tmp_path):
    from plyfile import PlyData

    path = tmp_path / "none.ply"
    write_lines_ply(path, [])
    ply = PlyData.read(str(path))
    assert ply["vertex"].count == 0 and ply["edge"].count == 0
    assert read_lines_ply(path) == []


def test_ply_two_point_closed_line_has_no_closing_edge(tmp_path):
    path = tmp_path / "two.ply"
    write_lines_ply(path, [Polyline(np.array([[0.0, 0, 0], [1, 0, 0]]), 1, closed=True)])
    (got,) = read_lines_ply(path)
    assert not got.closed and len(got.points) == 2


def _foreign_ply(path, xyz, edges, props, text=True):
    from plyfile import PlyData, PlyElement

    v = np.empty(len(xyz), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    for i, c in enumerate("xyz"):
        v[c] = xyz[:, i]
    e = np.array([tuple(r) for r in edges], dtype=props)
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(e, "edge")], text=text).write(str(path))


def test_read_orders_from_edges_not_vertex_order(tmp_path):
    # vertex order is shuffled and edges are listed out of order
    rng = np.random.default_rng(0)
    chain = rng.uniform(-1, 1, (6, 3))
    loop = rng.uniform(-1, 1, (5, 3))
    pts = np.concatenate([chain, loop])
    perm = rng.permutation(len(pts))
    where = np.argsort(perm)  # new index of old vertex i
    xyz = pts[perm]
    edges = [(where[i], where[i + 1], 2, 0) for i in range(5)]
    edges += [(where[6 + i], where[6 + (i + 1) % 5], 3, 1) for i in range(5)]
    edges = [edges[i] for i in rng.permutation(len(edges))]
    path = tmp_path / "shuffled.ply"
    _foreign_ply(path, xyz, edges,
                 [("vertex1", "i4"), ("vertex2", "i4"), ("kind", "u1"), ("polyline", "i4")],
                 text=False)
    got = read_lines_ply(path)
    assert [(p.kind, p.closed, len(p.points)) for p in got] == [(2, False, 6), (3, True, 5)]
    np.testing.assert_array_equal(got[0].points, chain)  # follows vertex1 -> vertex2
    # a loop starts at its lowest-numbered vertex and follows the edge direction
    start = int(np.argmin(where[6:]))
    np.testing.assert_array_equal(got[1].points, np.roll(loop, -start, axis=0))


def test_read_without_polyline_property_chains_by_connectivity(tmp_path):
    xyz = np.arange(30, dtype=float).reshape(10, 3)
    # a T at vertex 2 (0-1-2-3 and 2-4-5), a loop 6-7-8 given backwards and
    # shuffled, a self-loop and a repeated edge
    edges = [(0, 1), (1, 2), (2, 3), (2, 4), (4, 5), (7, 6), (8, 7), (6, 8), (9, 9), (1, 0)]
    path = tmp_path / "graph.ply"
    _foreign_ply(path, xyz, edges, [("vertex1", "u4"), ("vertex2", "u4")])
    got = read_lines_ply(path)
    ids = [tuple((p.points[:, 0] / 3).astype(int)) for p in got]
    assert ids == [(0, 1, 2), (2, 3), (2, 4, 5), (6, 8, 7)]
    assert [p.closed for p in got] == [False, False, False, True]
    assert {p.kind for p in got} == {0}


def test_read_loop_through_a_junction_is_closed(tmp_path):
    xyz = np.arange(15, dtype=float).reshape(5, 3)
    edges = [(0, 1), (1, 2), (2, 0), (0, 3), (3, 4), (4, 0)]  # figure of eight at 0
    path = tmp_path / "eight.ply"
    _foreign_ply(path, xyz, edges, [("vertex1", "i4"), ("vertex2", "i4")])
    got = read_lines_ply(path)
    assert [tuple((p.points[:, 0] / 3).astype(int)) for p in got] == [(0, 1, 2), (0, 3, 4)]
    assert all(p.closed for p in got)


def test_read_kinds_split_without_polyline_property(tmp_path):
    xyz = np.arange(15, dtype=float).reshape(5, 3)
    edges = [(0, 1, 1), (1, 2, 1), (2, 3, 2), (3, 4, 2)]
    path = tmp_path / "kinds.ply"
    _foreign_ply(path, xyz, edges, [("vertex1", "i4"), ("vertex2", "i4"), ("kind", "u1")])
    got = read_lines_ply(path)
    assert [(p.kind, len(p.points)) for p in got] == [(1, 3), (2, 3)]


def test_read_many_lines_exactly(tmp_path):
    rng = np.random.default_rng(7)
    lines = [Polyline(rng.uniform(-5, 5, (int(rng.integers(2, 40)), 3)), int(rng.integers(1, 4)),
                      closed=bool(rng.integers(0, 2)))
             for _ in range(2000)]
    lines = [Polyline(p.points, p.kind, p.closed and len(p.points) > 2) for p in lines]
    path = tmp_path / "many.ply"
    write_lines_ply(path, lines, offset=OFFSET)
    got = read_lines_ply(path)
    assert len(got) == len(lines)
    for g, w in zip(got, lines):
        assert g.kind == w.kind and g.closed == w.closed
        np.testing.assert_array_equal(g.points, w.points + OFFSET)


def test_read_lines_ply_errors(tmp_path):
    from plyfile import PlyData, PlyElement

    # no edge element: a point cloud
    v = np.zeros(3, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    cloud = tmp_path / "cloud.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(cloud))
    with pytest.raises(InvalidInputError, match="no 'edge' element") as ei:
        read_lines_ply(cloud)
    _assert_one_line_naming(ei, "cloud.ply")
    # index out of range
    bad = tmp_path / "bad_index.ply"
    _foreign_ply(bad, np.zeros((3, 3)), [(0, 1), (1, 3)], [("vertex1", "i4"), ("vertex2", "i4")])
    with pytest.raises(InvalidInputError, match="vertex 3") as ei:
        read_lines_ply(bad)
    _assert_one_line_naming(ei, "bad_index.ply")
    negative = tmp_path / "negative.ply"
    _foreign_ply(negative, np.zeros((3, 3)), [(-1, 1)], [("vertex1", "i4"), ("vertex2", "i4")])
    with pytest.raises(InvalidInputError, match="vertex -1"):
        read_lines_ply(negative)
    # edge without vertex1/vertex2
    noidx = tmp_path / "noidx.ply"
    _foreign_ply(noidx, np.zeros((3, 3)), [(0, 1)], [("a", "i4"), ("b", "i4")])
    with pytest.raises(InvalidInputError, match="vertex1/vertex2"):
        read_lines_ply(noidx)
    # float indices
    fidx = tmp_path / "fidx.ply"
    _foreign_ply(fidx, np.zeros((3, 3)), [(0, 1)], [("vertex1", "f4"), ("vertex2", "f4")])
    with pytest.raises(InvalidInputError, match="integer"):
        read_lines_ply(fidx)
    # truncated binary, garbage, missing
    good = tmp_path / "good.ply"
    write_lines_ply(good, _lines())
    trunc = tmp_path / "trunc.ply"
    trunc.write_bytes(good.read_bytes()[:-10])
    with pytest.raises(InvalidInputError) as ei:
        read_lines_ply(trunc)
    _assert_one_line_naming(ei, "trunc.ply")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a ply at all\n")
    with pytest.raises(InvalidInputError) as ei:
        read_lines_ply(junk)
    _assert_one_line_naming(ei, "junk.ply")
    with pytest.raises(InvalidInputError, match="no such file"):
        read_lines_ply(tmp_path / "missing.ply")


# --------------------------------------------------------------------- OBJ


def _parse_obj(path):
    """Tiny OBJ parser: comments, objects in order, vertices, l records."""
    comments, objects, verts, lines = [], [], [], []
    for raw in path.read_text(encoding="utf-8").splitlines():
        tok = raw.split()
        if not tok:
            continue
        if tok[0] == "#":
            comments.append(raw[2:])
        elif tok[0] == "o":
            objects.append(tok[1])
        elif tok[0] == "v":
            verts.append([float(t) for t in tok[1:]])
        elif tok[0] == "l":
            lines.append((objects[-1], [int(t) for t in tok[1:]]))
        else:
            raise AssertionError(f"unexpected record {raw!r}")
    return comments, objects, np.array(verts).reshape(-1, 3), lines


def test_obj_roundtrip(tmp_path):
    lines = _lines()
    path = tmp_path / "lines.obj"
    write_lines_obj(path, lines, offset=OFFSET, comments=["stoneline lines", ""])
    comments, objects, verts, records = _parse_obj(path)
    assert comments == ["stoneline lines", ""]
    assert objects == ["ridge", "valley", "boundary"]
    assert len(verts) == sum(len(p.points) for p in lines)
    assert len(records) == len(lines)
    # polylines grouped by kind, list order within a kind
    want = [p for k in (1, 2, 3) for p in lines if p.kind == k]
    names = {1: "ridge", 2: "valley", 3: "boundary"}
    for (obj, idx), w in zip(records, want):
        assert obj == names[w.kind]
        if w.closed:
            assert idx[-1] == idx[0]
            idx = idx[:-1]
        assert len(idx) == len(w.points)
        np.testing.assert_array_equal(verts[np.array(idx) - 1], w.points + OFFSET)  # exact


def test_obj_only_present_kinds_and_empty(tmp_path):
    path = tmp_path / "valley.obj"
    write_lines_obj(path, [Polyline(np.zeros((2, 3)) + [[0, 0, 0], [1, 2, 3]], 2)])
    _, objects, verts, records = _parse_obj(path)
    assert objects == ["valley"] and len(verts) == 2 and records == [("valley", [1, 2])]
    empty = tmp_path / "empty.obj"
    write_lines_obj(empty, [], comments=["nothing"])
    assert _parse_obj(empty)[:2] == (["nothing"], [])


# --------------------------------------------------------------------- DXF


def test_dxf_roundtrip_layers_and_audit(tmp_path):
    import ezdxf

    lines = _lines()
    path = tmp_path / "lines.dxf"
    write_lines_dxf3d(path, lines, offset=OFFSET, comments=["stoneline lines", "second"])
    doc = ezdxf.readfile(str(path))
    assert doc.dxfversion == "AC1024"  # R2010
    auditor = doc.audit()
    assert not auditor.has_errors, [str(e) for e in auditor.errors]
    assert doc.header["$INSUNITS"] == 0
    colors = {name: doc.layers.get(name).color for name in ("RIDGE", "VALLEY", "BOUNDARY")}
    assert colors == {"RIDGE": 1, "VALLEY": 5, "BOUNDARY": 3}
    assert list(doc.header.custom_vars) == [("comment1", "stoneline lines"), ("comment2", "second")]
    ents = list(doc.modelspace())
    assert len(ents) == len(lines)
    layer = {1: "RIDGE", 2: "VALLEY", 3: "BOUNDARY"}
    for e, w in zip(ents, lines):
        assert e.dxftype() == "POLYLINE" and e.is_3d_polyline
        assert e.dxf.layer == layer[w.kind]
        assert e.is_closed == w.closed
        got = np.array([tuple(v.dxf.location) for v in e.vertices])
        np.testing.assert_array_equal(got, w.points + OFFSET)  # exact


def test_dxf_units_empty_and_reproducible(tmp_path):
    import ezdxf

    a, b = tmp_path / "a.dxf", tmp_path / "b.dxf"
    write_lines_dxf3d(a, _lines(), units="mm")
    write_lines_dxf3d(b, _lines(), units="mm")
    assert a.read_bytes() == b.read_bytes()
    assert ezdxf.readfile(str(a)).header["$INSUNITS"] == 4
    assert ezdxf.options.write_fixed_meta_data_for_testing is False  # restored
    empty = tmp_path / "empty.dxf"
    write_lines_dxf3d(empty, [], units="m")
    doc = ezdxf.readfile(str(empty))
    assert not doc.audit().has_errors
    assert len(doc.modelspace()) == 0 and doc.header["$INSUNITS"] == 6
    assert {"RIDGE", "VALLEY", "BOUNDARY"} <= {layer.dxf.name for layer in doc.layers}


@pytest.mark.slow
def test_dxf_files_are_the_same_in_every_process(tmp_path):
    """ezdxf orders its CLASS entries by iterating a set: not by the hash seed of the process."""
    import subprocess
    import sys

    script = (
        "import sys, numpy as np\n"
        "from stoneline.geometry.lines import Polyline\n"
        "from stoneline.io import write_lines_dxf3d\n"
        "from stoneline.drawing.dxf import write_dxf\n"
        "from stoneline.drawing.sheet import Label, Sheet, Stroke\n"
        "pl = [Polyline(np.random.default_rng(0).random((5, 3)), 1, False)]\n"
        "write_lines_dxf3d(sys.argv[1] + '_3d.dxf', pl)\n"
        "s = Sheet(100.0, 50.0, 2.0, strokes=[Stroke(np.array([[1.0, 2.0], [30.0, 4.0]]), 'HIDDEN')],\n"
        "          labels=[Label(5.0, 5.0, 'x', 2.0)])\n"
        "write_dxf(s, sys.argv[1] + '_2d.dxf')\n"
    )
    for seed in ("1", "4"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        subprocess.run([sys.executable, "-c", script, str(tmp_path / seed)], check=True, env=env)
    for kind in ("_3d.dxf", "_2d.dxf"):
        assert (tmp_path / ("1" + kind)).read_bytes() == (tmp_path / ("4" + kind)).read_bytes()


# --------------------------------------------------------------- validation


@pytest.mark.parametrize("writer", [write_lines_ply, write_lines_obj, write_lines_dxf3d])
def test_writers_reject_bad_input(tmp_path, writer):
    name = writer.__name__
    path = tmp_path / "out.x"
    ok = np.zeros((2, 3))
    bad_inputs = [
        [Polyline(np.zeros((1, 3)), 1)],                      # too few points
        [Polyline(np.zeros((3, 2)), 1)],                      # wrong shape
        [Polyline(np.array([[0.0, 0, 0], [np.nan, 0, 0]]), 1)],  # NaN
        [Polyline(ok, 0)],                                    # kind out of range
        [Polyline(ok, 4)],
        [Polyline(ok, 1.0)],                                  # kind not an int
        [ok],                                                 # not a Polyline
        Polyline(ok, 1),                                      # not a list
    ]
    for bad in bad_inputs:
        with pytest.raises(InvalidParameterError) as ei:
            writer(path, bad)
        _assert_one_line_naming(ei, name)
    with pytest.raises(InvalidParameterError, match="offset"):
        writer(path, [Polyline(ok, 1)], offset=(0, 0))
    with pytest.raises(InvalidParameterError, match="offset"):
        writer(path, [Polyline(ok, 1)], offset=(0, np.inf, 0))
    with pytest.raises(InvalidParameterError, match="line break"):
        writer(path, [Polyline(ok, 1)], comments=["two\nlines"])
    assert not path.exists()
    with pytest.raises(InvalidParameterError, match="cannot write"):
        writer(tmp_path / "no_such_dir" / "out.x", [Polyline(ok, 1)])
    assert os.listdir(tmp_path) == []  # nothing left behind


def test_dxf_rejects_unknown_units(tmp_path):
    with pytest.raises(InvalidParameterError, match="units"):
        write_lines_dxf3d(tmp_path / "u.dxf", [], units="inch")


# --------------------------------------------------------------- plot_lines


def test_plot_lines_writes_png(tmp_path):
    from stoneline.drawing.preview import plot_lines

    rng = np.random.default_rng(0)
    pts = rng.uniform(-2, 2, (5000, 3))
    pts[::97] = np.nan  # skipped
    path = tmp_path / "lines.png"
    plot_lines(pts, _lines(), path, title="lines", max_points=1000)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    one = tmp_path / "top.png"
    plot_lines(np.zeros((0, 3)), [], one, views=("top",))
    assert one.read_bytes()[:4] == b"\x89PNG"
    assert sorted(os.listdir(tmp_path)) == ["lines.png", "top.png"]  # no temporaries


def test_plot_lines_rejects_bad_input(tmp_path):
    from stoneline.drawing.preview import plot_lines

    path = tmp_path / "x.png"
    with pytest.raises(InvalidParameterError, match="points"):
        plot_lines(np.zeros((4, 2)), [], path)
    with pytest.raises(InvalidParameterError, match="views"):
        plot_lines(np.zeros((4, 3)), [], path, views=("back",))
    with pytest.raises(InvalidParameterError, match="Polyline"):
        plot_lines(np.zeros((4, 3)), [np.zeros((2, 3))], path)
    assert not path.exists()


def test_plot_lines_does_not_need_pyplot(tmp_path):
    """The preview is drawn on a Figure with its own Agg canvas: pyplot is never imported."""
    import subprocess
    import sys

    script = (
        "import sys, numpy as np\n"
        "from stoneline.geometry.lines import Polyline\n"
        "from stoneline.drawing.preview import plot_lines\n"
        "plot_lines(np.random.default_rng(0).random((500, 3)), [Polyline(np.eye(3), 1)], sys.argv[1])\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", script, str(tmp_path / "p.png")], check=True)
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
