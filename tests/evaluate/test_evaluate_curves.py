"""Tests of the curve-level evaluation: truth curves of a mesh, curve scores."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from stoneline.errors import InvalidParameterError
from stoneline.evaluate import curve_scores, filter_curves, mesh_sharp_edges, truth_curves_from_mesh
from stoneline.evaluate.truth import _chain_edges
from stoneline.geometry.lines import Polyline

pytestmark = pytest.mark.filterwarnings("error")

TOL = 0.02


# --------------------------------------------------------------------------
# shapes
# --------------------------------------------------------------------------


def unit_cube():
    """trimesh's box moved to [0, 1]^3 (outward wound)."""
    m = trimesh.creation.box()
    return np.asarray(m.vertices) + 0.5, np.asarray(m.faces)


def cube_edges():
    """The 12 edges of [0, 1]^3 as ridge Polylines."""
    out = []
    for axis in range(3):
        u, w = [a for a in range(3) if a != axis]
        for cu in (0.0, 1.0):
            for cw in (0.0, 1.0):
                p = np.zeros((2, 3))
                p[:, u], p[:, w] = cu, cw
                p[1, axis] = 1.0
                out.append(Polyline(p, 1))
    return out


def extrude(poly):
    """Closed prism z in [0, 1] over a convex CCW polygon (fan from vertex 0)."""
    poly = np.asarray(poly, dtype=float)
    m = len(poly)
    v = np.vstack([np.c_[poly, np.zeros(m)], np.c_[poly, np.ones(m)]])
    f = []
    for i in range(1, m - 1):
        f.append((m + 0, m + i, m + i + 1))
        f.append((0, i + 1, i))
    for i in range(m):
        j = (i + 1) % m
        f += [(i, j, m + j), (i, m + j, m + i)]
    return v, np.array(f)


def teardrop(n_arc=25):
    """Convex teardrop: tip (2, 0), tangent arc of the unit circle (60..300 deg)."""
    ang = np.radians(np.linspace(60.0, 300.0, n_arc))
    return np.vstack([[2.0, 0.0], np.c_[np.cos(ang), np.sin(ang)]])


def square_ring(kind=1, closed=True):
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    return Polyline(p, kind, closed)


def split(line: Polyline, n: int) -> list[Polyline]:
    """An open 2-point line cut into n equal pieces."""
    a, b = line.points
    t = np.linspace(0.0, 1.0, n + 1)
    pts = a + t[:, None] * (b - a)
    return [Polyline(pts[i:i + 2].copy(), line.kind) for i in range(n)]


def shifted(lines, d):
    return [Polyline(c.points + d, c.kind, c.closed) for c in lines]


# --------------------------------------------------------------------------
# truth_curves_from_mesh
# --------------------------------------------------------------------------


def test_cube_gives_12_unit_ridges():
    v, f = unit_cube()
    edges, kind = mesh_sharp_edges(v, f)
    assert len(edges) == 12 and (kind == 1).all()
    curves = truth_curves_from_mesh(v, f)
    assert len(curves) == 12
    for c in curves:
        assert c.kind == 1 and not c.closed
        assert c.points.shape == (2, 3) and c.points.dtype == np.float64
        assert c.length() == pytest.approx(1.0)
    assert len(truth_curves_from_mesh(v, f, corner_deg=None)) == 12


def test_cube_curves_deterministic_order():
    v, f = unit_cube()
    a = truth_curves_from_mesh(v, f)
    b = truth_curves_from_mesh(v, f)
    assert [c.points.tolist() for c in a] == [c.points.tolist() for c in b]
    idx = {tuple(p): i for i, p in enumerate(v)}
    keys = [(idx[tuple(c.points[0])], idx[tuple(c.points[1])]) for c in a]
    assert keys == sorted(keys)
    assert all(k[0] < k[1] for k in keys)          # open chains start at lower end


def test_cylinder_rims_are_closed_loops():
    m = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=32)
    curves = truth_curves_from_mesh(m.vertices, m.faces)
    perimeter = 2 * 32 * math.sin(math.pi / 32)
    assert len(curves) == 2
    for c in curves:
        assert c.closed and c.kind == 1 and len(c.points) == 32
        assert c.length() == pytest.approx(perimeter)
    # Turning 11.25 deg per vertex: a 10 deg corner limit splits every vertex.
    fine = truth_curves_from_mesh(m.vertices, m.faces, corner_deg=10.0)
    assert len(fine) == 64 and not any(c.closed for c in fine)
    assert sum(c.length() for c in fine) == pytest.approx(2 * perimeter)


def test_loop_through_a_junction_is_closed():
    v, f = extrude(teardrop())
    curves = truth_curves_from_mesh(v, f)
    closed = [c for c in curves if c.closed]
    opened = [c for c in curves if not c.closed]
    assert len(closed) == 2 and len(opened) == 1    # two rims, the tip edge
    assert opened[0].length() == pytest.approx(1.0)
    for c in closed:
        assert len(np.unique(c.points, axis=0)) == len(c.points)   # no repeat
        assert {tuple(c.points[0][:2])} == {(2.0, 0.0)}            # starts at tip


def test_chain_splits_at_kind_change_turn_and_junction():
    # A straight line 0-1-2-3-4 (kinds 1 1 2 2), then 4-5 turning 90 degrees
    # (valley); last, a branch 2-6 makes vertex 2 a junction.
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0],
                  [4, 1, 0], [2, 1, 0]], dtype=float)
    e = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])
    k = np.array([1, 1, 2, 2, 2], dtype=np.uint8)
    c = _chain_edges(v, e, k, 60.0)
    assert [(x.kind, len(x.points)) for x in c] == [(1, 3), (2, 3), (2, 2)]
    c = _chain_edges(v, e, k, None)
    assert [(x.kind, len(x.points)) for x in c] == [(1, 3), (2, 4)]
    e2 = np.vstack([e, [[2, 6]]])
    k2 = np.r_[k, 1].astype(np.uint8)
    c = _chain_edges(v, e2, k2, None)
    assert sorted(len(x.points) for x in c) == [2, 3, 4]


def test_truth_curves_empty_and_bad_parameters():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    assert truth_curves_from_mesh(v, [[0, 1, 2]]) == []
    vc, fc = unit_cube()
    for bad in (0, 180, -5, "x", float("nan")):
        with pytest.raises(InvalidParameterError, match="corner_deg"):
            truth_curves_from_mesh(vc, fc, corner_deg=bad)
    with pytest.raises(InvalidParameterError, match="angle_deg"):
        truth_curves_from_mesh(vc, fc, angle_deg=0)


def test_filter_curves():
    cs = [square_ring(1), square_ring(2), square_ring(3)]
    assert [c.kind for c in filter_curves(cs)] == [1, 2]
    assert filter_curves(cs, kinds=(3,))[0] is cs[2]


# --------------------------------------------------------------------------
# curve_scores
# --------------------------------------------------------------------------


@pytest.fixture
def cube_truth():
    v, f = unit_cube()
    return truth_curves_from_mesh(v, f)


def test_perfect_prediction(cube_truth):
    s = curve_scores(cube_edges(), cube_truth, TOL)
    assert s["completeness"] == pytest.approx(1.0)
    assert s["precision"] == pytest.approx(1.0)
    assert s["f1"] == pytest.approx(1.0)
    assert s["pieces"] == 1.0 and s["n_covered"] == 12
    assert s["kind_agreement"] == pytest.approx(1.0)
    assert s["n_truth"] == 12 and s["n_pred"] == 12
    assert s["truth_length"] == pytest.approx(12.0)
    assert s["pred_length"] == pytest.approx(12.0)
    assert s["step"] == pytest.approx(TOL / 4)
    assert set(s["by_kind"]) == {"ridge"}
    r = s["by_kind"]["ridge"]
    assert r["completeness"] == pytest.approx(1.0) and r["precision"] == pytest.approx(1.0)
    assert r["pieces"] == 1.0 and r["n_truth"] == 12 and r["n_pred"] == 12


def test_each_edge_in_three_pieces(cube_truth):
    pred = [p for c in cube_edges() for p in split(c, 3)]
    s = curve_scores(pred, cube_truth, TOL)
    assert s["pieces"] == 3.0
    assert s["completeness"] == pytest.approx(1.0)
    assert s["precision"] == pytest.approx(1.0)
    assert s["by_kind"]["ridge"]["pieces"] == 3.0


def test_neighbour_ends_are_not_pieces(cube_truth):
    # One edge predicted only from 0.3 on: near the bare corner the truth
    # samples are nearest to the two neighbouring edges' lines (< tol of it).
    pred = cube_edges()
    p = pred[0].points.copy()
    p[0] = p[0] + 0.3 * (p[1] - p[0])
    pred[0] = Polyline(p, 1)
    s = curve_scores(pred, cube_truth, TOL)
    assert s["pieces"] == 1.0
    assert s["completeness"] == pytest.approx((12 - 0.3 + TOL * 2) / 12, abs=2e-3)


def test_shift_beyond_and_within_tol(cube_truth):
    d = np.ones(3) / math.sqrt(3)
    far = curve_scores(shifted(cube_edges(), 2 * TOL * d), cube_truth, TOL)
    assert far["completeness"] == 0.0 and far["precision"] == 0.0
    assert far["pieces"] is None and far["n_covered"] == 0
    assert far["kind_agreement"] is None
    near = curve_scores(shifted(cube_edges(), 0.5 * TOL * d), cube_truth, TOL)
    assert near["completeness"] == pytest.approx(1.0)
    assert near["precision"] == pytest.approx(1.0)
    assert near["pieces"] == 1.0


def test_spurious_line_lowers_precision(cube_truth):
    extra = 0.7
    junk = Polyline(np.array([[3.0, 3.0, 3.0], [3.0 + extra, 3.0, 3.0]]), 2)
    s = curve_scores(cube_edges() + [junk], cube_truth, TOL)
    assert s["precision"] == pytest.approx(12.0 / (12.0 + extra), rel=0.01)
    assert s["completeness"] == pytest.approx(1.0)
    assert s["pieces"] == 1.0
    assert s["by_kind"]["valley"]["precision"] == 0.0
    assert s["by_kind"]["valley"]["completeness"] is None


def test_kind_mismatch():
    truth = [Polyline(np.array([[0.0, 0, 0], [1, 0, 0]]), 2)]
    pred = [Polyline(np.array([[0.0, 0, 0], [1, 0, 0]]), 1)]
    s = curve_scores(pred, truth, TOL)
    assert s["completeness"] == pytest.approx(1.0)
    assert s["precision"] == pytest.approx(1.0)
    assert s["kind_agreement"] == 0.0
    bk = s["by_kind"]
    assert set(bk) == {"ridge", "valley"}
    assert bk["valley"]["completeness"] == 0.0 and bk["valley"]["precision"] is None
    assert bk["valley"]["pieces"] is None
    assert bk["ridge"]["precision"] == 0.0 and bk["ridge"]["completeness"] is None


def test_closed_loop_truth():
    truth = [square_ring(closed=True)]
    s = curve_scores([square_ring(closed=True)], truth, TOL)
    assert s["truth_length"] == pytest.approx(4.0)
    assert s["completeness"] == pytest.approx(1.0)
    assert s["precision"] == pytest.approx(1.0)
    assert s["pieces"] == 1.0
    # The open ring misses the closing side (minus the tol next to its ends).
    s = curve_scores([square_ring(closed=False)], truth, TOL)
    assert s["completeness"] == pytest.approx((3.0 + 2 * TOL) / 4.0, abs=2e-3)
    assert s["pieces"] == 1.0
    sides = [Polyline(np.array([a, b]), 1) for a, b in zip(*square_ring().segments())]
    s = curve_scores(sides, truth, TOL)
    assert s["completeness"] == pytest.approx(1.0) and s["pieces"] == 4.0


def test_matches_brute_force(rng):
    def walk(n):
        p = np.cumsum(rng.normal(0.0, 0.05, (n, 3)), axis=0)
        return p + rng.uniform(-0.3, 0.3, 3)

    truth = [Polyline(walk(int(rng.integers(2, 15))), int(rng.integers(1, 4)))
             for _ in range(6)]
    pred = [Polyline(walk(int(rng.integers(2, 15))), int(rng.integers(1, 4)),
                     bool(rng.integers(0, 2))) for _ in range(8)]
    tol, step = 0.04, 0.013

    def samples(curves):
        pts, w, kinds = [], [], []
        for c in curves:
            for a, b in zip(*c.segments()):
                n = max(1, math.ceil(np.linalg.norm(b - a) / step))
                t = (np.arange(n) + 0.5) / n
                pts.append(a + t[:, None] * (b - a))
                w.append(np.full(n, np.linalg.norm(b - a) / n))
                kinds.append(np.full(n, c.kind))
        return np.concatenate(pts), np.concatenate(w), np.concatenate(kinds)

    def dist(q, curves, kind=None):
        a = np.concatenate([c.segments()[0] for c in curves if kind in (None, c.kind)])
        b = np.concatenate([c.segments()[1] for c in curves if kind in (None, c.kind)])
        ab = b - a
        t = np.einsum("ijk,jk->ij", q[:, None, :] - a[None], ab) / (ab * ab).sum(1)
        t = np.clip(t, 0, 1)
        d = q[:, None, :] - (a[None] + t[..., None] * ab[None])
        return np.sqrt((d * d).sum(-1)).min(axis=1)

    tq, tw, tk = samples(truth)
    pq, pw, pk = samples(pred)
    s = curve_scores(pred, truth, tol, step=step)
    assert s["completeness"] == pytest.approx(tw[dist(tq, pred) <= tol].sum() / tw.sum())
    assert s["precision"] == pytest.approx(pw[dist(pq, truth) <= tol].sum() / pw.sum())
    for kind, name in ((1, "ridge"), (2, "valley"), (3, "boundary")):
        m = tk == kind
        if m.any() and any(c.kind == kind for c in pred):
            got = s["by_kind"][name]["completeness"]
            ref = tw[m][dist(tq[m], pred, kind) <= tol].sum() / tw[m].sum()
            assert got == pytest.approx(ref)


def test_empty_inputs(cube_truth):
    s = curve_scores([], cube_truth, TOL)
    assert s["completeness"] == 0.0 and s["precision"] is None and s["f1"] is None
    assert s["pieces"] is None and s["n_pred"] == 0 and s["pred_length"] == 0.0
    assert s["by_kind"]["ridge"]["completeness"] == 0.0
    s = curve_scores(cube_edges(), [], TOL)
    assert s["completeness"] is None and s["precision"] == 0.0
    assert s["pieces"] is None and s["kind_agreement"] is None
    s = curve_scores([], [], TOL)
    assert s["completeness"] is None and s["precision"] is None and s["by_kind"] == {}


def test_zero_length_pred_covers_nothing():
    truth = [Polyline(np.array([[0.0, 0, 0], [1, 0, 0]]), 1)]
    dot = Polyline(np.array([[0.5, 0, 0], [0.5, 0, 0]]), 1)
    s = curve_scores([dot], truth, TOL)
    assert s["completeness"] == 0.0 and s["precision"] is None
    assert s["n_pred"] == 1


def test_bad_parameters(cube_truth):
    pred = cube_edges()
    for bad in (0, -1.0, float("nan"), float("inf"), "a", None):
        with pytest.raises(InvalidParameterError, match="tol"):
            curve_scores(pred, cube_truth, bad)
    for bad in (0, -1.0, float("inf")):
        with pytest.raises(InvalidParameterError, match="step"):
            curve_scores(pred, cube_truth, TOL, step=bad)
    with pytest.raises(InvalidParameterError, match="step"):
        curve_scores(pred, cube_truth, TOL, step=1e-9)
    with pytest.raises(InvalidParameterError, match=r"pred\[1\]"):
        curve_scores([pred[0], np.zeros((2, 3))], cube_truth, TOL)
    with pytest.raises(InvalidParameterError, match=r"truth\[0\]\.kind"):
        curve_scores(pred, [Polyline(np.zeros((2, 3)), 0)], TOL)
    with pytest.raises(InvalidParameterError, match=r"pred\[0\]\.points"):
        curve_scores([Polyline(np.zeros((2, 2)), 1)], cube_truth, TOL)
    with pytest.raises(InvalidParameterError, match="pred"):
        curve_scores(pred[0], cube_truth, TOL)
