"""Tests of stoneline.evaluate on synthetic data with analytic answers."""

from __future__ import annotations

import numpy as np
import pytest

from stoneline.errors import InvalidParameterError
from stoneline.evaluate import (
    best_f1,
    crease_scores,
    mean_spacing,
    mesh_sharp_edges,
    truth_from_colors,
    truth_from_segments,
    truth_labels_from_mesh,
)

pytestmark = pytest.mark.filterwarnings("error")


# --------------------------------------------------------------------------
# meshes built by hand, outward oriented
# --------------------------------------------------------------------------


def cube_mesh():
    v = np.array(
        [[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float
    )  # index = x + 2y + 4z
    quads = [
        (0, 2, 3, 1),  # z=0, normal -z
        (4, 5, 7, 6),  # z=1, normal +z
        (0, 1, 5, 4),  # y=0, normal -y
        (2, 6, 7, 3),  # y=1, normal +y
        (0, 4, 6, 2),  # x=0, normal -x
        (1, 3, 7, 5),  # x=1, normal +x
    ]
    f = []
    for a, b, c, d in quads:
        f += [(a, b, c), (a, c, d)]
    return v, np.array(f)


def extrude(poly):
    """Closed prism z in [0, 1] over a CCW polygon fan-triangulable from 0."""
    poly = np.asarray(poly, dtype=float)
    m = len(poly)
    v = np.vstack([np.c_[poly, np.zeros(m)], np.c_[poly, np.ones(m)]])
    f = []
    for i in range(1, m - 1):
        f.append((m + 0, m + i, m + i + 1))  # top, +z
        f.append((0, i + 1, i))  # bottom, -z
    for i in range(m):
        j = (i + 1) % m
        f += [(i, j, m + j), (i, m + j, m + i)]
    return v, np.array(f)


def signed_volume(v, f):
    return np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6


L_POLY = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]


# --------------------------------------------------------------------------
# truth_from_colors
# --------------------------------------------------------------------------


def test_truth_from_colors():
    c = np.array(
        [[255, 255, 255], [255, 196, 93], [255, 0, 0], [128, 0, 0], [0, 0, 0],
         [0, 0, 255], [255, 0, 255]],
        dtype=np.uint8,
    )
    np.testing.assert_array_equal(
        truth_from_colors(c), [False, False, True, True, False, False, True]
    )
    assert truth_from_colors(np.zeros((0, 3), np.uint8)).shape == (0,)
    with pytest.raises(InvalidParameterError, match="colors"):
        truth_from_colors(np.zeros((4, 4), np.uint8))


# --------------------------------------------------------------------------
# mesh_sharp_edges
# --------------------------------------------------------------------------


def test_cube_has_12_ridges():
    v, f = cube_mesh()
    assert signed_volume(v, f) == pytest.approx(1.0)
    edges, kind = mesh_sharp_edges(v, f)
    assert edges.shape == (12, 2) and kind.shape == (12,)
    assert kind.dtype == np.uint8
    assert np.all(kind == 1)
    # every sharp edge is an axis-parallel unit edge, not a face diagonal
    lengths = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    np.testing.assert_allclose(lengths, 1.0)
    assert np.all(edges[:, 0] < edges[:, 1])


def test_flipped_cube_has_12_valleys():
    v, f = cube_mesh()
    edges, kind = mesh_sharp_edges(v, f[:, ::-1])
    assert len(edges) == 12 and np.all(kind == 2)


def test_angle_threshold():
    v, f = cube_mesh()
    assert len(mesh_sharp_edges(v, f, angle_deg=89.0)[0]) == 12
    assert len(mesh_sharp_edges(v, f, angle_deg=91.0)[0]) == 0
    for bad in (0.0, 180.0, -5.0, float("nan")):
        with pytest.raises(InvalidParameterError, match="angle_deg"):
            mesh_sharp_edges(v, f, angle_deg=bad)


def test_l_prism_concave_edge_is_valley():
    v, f = extrude(L_POLY)
    assert signed_volume(v, f) == pytest.approx(3.0)
    edges, kind = mesh_sharp_edges(v, f)
    assert len(edges) == 18  # 6 top + 6 bottom + 6 vertical
    valleys = edges[kind == 2]
    assert len(valleys) == 1
    # the vertical edge above the reflex corner (1, 1)
    np.testing.assert_allclose(v[valleys[0]][:, :2], [[1, 1], [1, 1]])
    assert (kind == 1).sum() == 17
    # flipped orientation swaps the kinds
    e2, k2 = mesh_sharp_edges(v, f[:, ::-1])
    np.testing.assert_array_equal(e2, edges)
    np.testing.assert_array_equal(k2, 3 - kind)


def test_open_mesh_boundary_not_returned():
    v, f = cube_mesh()
    edges, kind = mesh_sharp_edges(v, f[2:])  # bottom face removed
    # the 4 bottom edges became boundary edges; 8 ridges remain
    assert len(edges) == 8 and np.all(kind == 1)


def test_inconsistent_winding_does_not_make_flat_edges_sharp():
    v, f = cube_mesh()
    f = f.copy()
    f[0] = f[0][::-1]  # one triangle of the bottom square flipped
    edges, _ = mesh_sharp_edges(v, f)
    assert len(edges) == 12  # the bottom diagonal is still flat


def test_degenerate_faces_ignored():
    v, f = cube_mesh()
    f2 = np.vstack([f, [[0, 0, 1]]])
    assert len(mesh_sharp_edges(v, f2)[0]) == 12


def test_mesh_sharp_edges_bad_faces():
    v, f = cube_mesh()
    with pytest.raises(InvalidParameterError, match="faces"):
        mesh_sharp_edges(v, f + 100)
    with pytest.raises(InvalidParameterError, match="faces"):
        mesh_sharp_edges(v, f[:, :2])
    e, k = mesh_sharp_edges(v, np.zeros((0, 3), int))
    assert e.shape == (0, 2) and k.shape == (0,)


# --------------------------------------------------------------------------
# truth_from_segments
# --------------------------------------------------------------------------


def brute_segments(points, a, b, kind, tol):
    ab = b - a
    ap = points[:, None, :] - a[None]
    t = np.clip(np.einsum("nej,ej->ne", ap, ab) / np.einsum("ej,ej->e", ab, ab), 0, 1)
    d = np.linalg.norm(ap - t[..., None] * ab[None], axis=2)
    j = np.argmin(d, axis=1)
    dmin = d[np.arange(len(points)), j]
    return np.where(dmin <= tol, kind[j], 0).astype(np.uint8), dmin


def test_segments_tolerance_boundary():
    a = np.array([[0.0, 0, 0]])
    b = np.array([[10.0, 0, 0]])
    pts = np.array(
        [
            [5, 0.0, 0],
            [5, 0.49, 0],
            [5, 0.5, 0],  # exactly tol: inside (<=)
            [5, 0.51, 0],
            [3, 0, -0.499],
            [10.3, 0.39, 0],  # beyond the end: dist 0.492
            [10.3, 0.41, 0],  # dist 0.508
            [-0.5, 0, 0],  # exactly tol beyond the start
            [-0.52, 0, 0],
        ]
    )
    lab = truth_from_segments(pts, a, b, [1], tol=0.5)
    assert lab.dtype == np.uint8
    np.testing.assert_array_equal(lab, [1, 1, 1, 0, 1, 1, 0, 1, 0])


def test_segments_nearest_kind_wins():
    a = np.array([[0.0, 0, 0], [0.0, 1, 0]])
    b = np.array([[10.0, 0, 0], [10.0, 1, 0]])
    pts = np.array([[4, 0.45, 0], [4, 0.55, 0], [4, -0.59, 0], [4, 1.61, 0]])
    lab = truth_from_segments(pts, a, b, np.array([1, 2]), tol=0.6)
    np.testing.assert_array_equal(lab, [1, 2, 1, 0])


def test_segments_match_brute_force_random():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (30, 3))
    b = a + rng.normal(0, 0.3, (30, 3))
    kind = rng.integers(1, 3, 30)
    pts = rng.uniform(-0.2, 1.2, (3000, 3))
    tol = 0.05
    expect, _ = brute_segments(pts, a, b, kind, tol)
    got = truth_from_segments(pts, a, b, kind, tol)
    np.testing.assert_array_equal(got, expect)
    assert (got > 0).sum() > 50  # the test is not vacuous


def test_segments_dense_junction_exact():
    # 60 segments from the origin: many more samples near it than the first
    # k queried, which exercises the k-doubling refinement.
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(60, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    a = np.zeros((60, 3))
    b = dirs.copy()
    kind = rng.integers(1, 4, 60)
    pts = rng.normal(0, 0.15, (2000, 3))
    tol = 0.2
    expect, _ = brute_segments(pts, a, b, kind, tol)
    got = truth_from_segments(pts, a, b, kind, tol)
    np.testing.assert_array_equal(got, expect)


def test_segments_degenerate_and_empty():
    a = np.array([[0.0, 0, 0]])
    lab = truth_from_segments([[0.1, 0, 0], [0.3, 0, 0]], a, a, [2], tol=0.2)
    np.testing.assert_array_equal(lab, [2, 0])
    assert truth_from_segments(np.zeros((0, 3)), a, a, [1], 0.1).shape == (0,)
    lab = truth_from_segments([[0, 0, 0]], np.zeros((0, 3)), np.zeros((0, 3)), [], 0.1)
    np.testing.assert_array_equal(lab, [0])


def test_segments_bad_parameters():
    a = np.zeros((2, 3))
    b = np.ones((2, 3))
    p = np.zeros((3, 3))
    for tol in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InvalidParameterError, match="tol"):
            truth_from_segments(p, a, b, [1, 2], tol)
    with pytest.raises(InvalidParameterError, match="seg_b"):
        truth_from_segments(p, a, b[:1], [1, 2], 0.1)
    with pytest.raises(InvalidParameterError, match="seg_kind"):
        truth_from_segments(p, a, b, [1], 0.1)
    with pytest.raises(InvalidParameterError, match="points"):
        truth_from_segments(np.zeros((3, 2)), a, b, [1, 2], 0.1)


# --------------------------------------------------------------------------
# truth_labels_from_mesh
# --------------------------------------------------------------------------


def test_truth_labels_from_mesh_l_prism():
    v, f = extrude(L_POLY)
    # points on the vertical mid-line plane z=0.5 near the reflex edge and a
    # convex vertical edge, plus a far flat one
    pts = np.array(
        [[1.05, 1.05, 0.5], [2.0, 0.0, 0.5], [0.5, 0.0, 0.5], [1.9, 0.5, 0.5]]
    )
    lab = truth_labels_from_mesh(pts, v, f, tol=0.1)
    np.testing.assert_array_equal(lab, [2, 1, 0, 0])


def test_truth_labels_default_tol():
    v, f = cube_mesh()
    # a grid of spacing 0.1 on the top face z=1 (x, y in 0..1)
    g = np.linspace(0, 1, 11)
    x, y = np.meshgrid(g, g)
    pts = np.c_[x.ravel(), y.ravel(), np.ones(x.size)]
    assert mean_spacing(pts) == pytest.approx(0.1)
    lab = truth_labels_from_mesh(pts, v, f)  # tol = 0.15
    near = np.minimum(np.minimum(x, 1 - x), np.minimum(y, 1 - y)).ravel()
    border = near <= 0.15
    np.testing.assert_array_equal(lab, np.where(border, 1, 0))
    with pytest.raises(InvalidParameterError, match="points"):
        truth_labels_from_mesh(pts[:1], v, f)


# --------------------------------------------------------------------------
# crease_scores
# --------------------------------------------------------------------------


def test_crease_scores_known_counts():
    pred = np.array([1, 2, 1, 0, 0, 2, 3, 0, 1], dtype=np.uint8)
    truth = np.array([1, 1, 0, 2, 0, 2, 1, 0, 2], dtype=np.uint8)
    # detected: idx 0,1,2,5,8; true: 0,1,3,5,6,8
    s = crease_scores(pred, truth)
    assert (s["tp"], s["fp"], s["fn"]) == (4, 1, 2)
    assert (s["n_pred"], s["n_true"]) == (5, 6)
    assert s["precision"] == pytest.approx(4 / 5)
    assert s["recall"] == pytest.approx(4 / 6)
    assert s["f1"] == pytest.approx(2 * 4 / (5 + 6))
    # TP idx 0 (1=1), 1 (2!=1), 5 (2=2), 8 (1!=2)
    assert s["kind_agreement"] == pytest.approx(0.5)


def test_crease_scores_bool_truth_has_no_kinds():
    pred = np.array([1, 2, 0, 0], dtype=np.uint8)
    truth = np.array([True, False, True, False])
    s = crease_scores(pred, truth)
    assert (s["tp"], s["fp"], s["fn"]) == (1, 1, 1)
    assert s["kind_agreement"] is None


def test_crease_scores_empty_prediction_no_warnings():
    pred = np.zeros(5, dtype=np.uint8)
    truth = np.array([1, 0, 2, 0, 0], dtype=np.uint8)
    s = crease_scores(pred, truth)
    assert s["precision"] == 0.0 and s["f1"] == 0.0 and s["recall"] == 0.0
    assert s["kind_agreement"] is None
    s = crease_scores(np.zeros(0, np.uint8), np.zeros(0, bool))
    assert s["f1"] == 0.0 and s["n_true"] == 0
    s = crease_scores(np.ones(3, np.uint8), np.zeros(3, np.uint8))
    assert s["precision"] == 0.0 and s["recall"] == 0.0 and s["fp"] == 3


def test_crease_scores_perfect():
    t = np.array([0, 1, 2, 3, 0], dtype=np.uint8)
    s = crease_scores(t, t)
    assert s["f1"] == 1.0 and s["kind_agreement"] == 1.0 and s["n_true"] == 2


def test_crease_scores_length_mismatch():
    with pytest.raises(InvalidParameterError, match="truth"):
        crease_scores(np.zeros(3, np.uint8), np.zeros(4, np.uint8))
    with pytest.raises(InvalidParameterError, match="truth"):
        crease_scores(np.zeros(3, np.uint8), np.zeros(3, float))


# --------------------------------------------------------------------------
# best_f1
# --------------------------------------------------------------------------


def brute_best_f1(score, truth):
    best = (0.0, np.inf)
    a = np.abs(score)
    for t in np.unique(a)[::-1]:  # descending: the first max is the largest t
        pred = (a >= t).astype(np.uint8)
        f = crease_scores(pred, truth)["f1"]
        if f > best[0]:
            best = (f, float(t))
    return best


@pytest.mark.parametrize("seed", range(5))
def test_best_f1_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = 200
    truth = rng.random(n) < 0.3
    score = np.round(rng.normal(0, 1, n) + 1.5 * truth * rng.choice([-1, 1], n), 1)
    f, t = best_f1(score, truth)
    fb, tb = brute_best_f1(score, truth)
    assert f == pytest.approx(fb, abs=1e-12)
    assert t == tb
    # labels truth works the same
    lab = np.where(truth, rng.integers(1, 3, n), 0).astype(np.uint8)
    assert best_f1(score, lab) == (f, t)


def test_best_f1_edge_cases():
    assert best_f1([0.5, 0.2], [False, False]) == (0.0, np.inf)
    assert best_f1([], np.zeros(0, bool)) == (0.0, np.inf)
    f, t = best_f1([0.9, -0.8, 0.1, np.nan], [True, True, False, True])
    assert t == pytest.approx(0.8)
    assert f == pytest.approx(2 * 2 / (2 + 3))
    with pytest.raises(InvalidParameterError, match="truth"):
        best_f1([0.1, 0.2], [True])
