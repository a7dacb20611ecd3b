"""StD baseline (Liu et al. 2023): the structure-to-detail score delta = k D."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, plane, pocket_box

from stoneline.errors import InvalidParameterError
from stoneline.method import neighbors
from stoneline.method import score as baselines
from stoneline.method.normals import orient_normals, pca_normals
from stoneline.method.score import std
from stoneline.method.threshold import crease_depth


def _prepare(points):
    """Radius, neighbourhoods and oriented normals built like ``pipeline.detect_points``."""
    r = neighbors.estimate_radius(points, 16)
    nbh = neighbors.radius_neighbors(points, r, 32, reach=1.5)
    nrm, _, _ = pca_normals(points, nbh.idx, nbh.counts)
    nrm, _ = orient_normals(points, nrm, nbh.idx)
    return r, nbh, nrm


def _score(points, **kw):
    r, nbh, nrm = _prepare(points)
    return r, std.score(points, nrm, nbh.idx, nbh.counts, r, **kw)


def _auc(pos, neg):
    """Probability that a random ``pos`` value exceeds a random ``neg`` one (ties 1/2)."""
    vals = np.r_[pos, neg]
    order = np.argsort(vals, kind="stable")
    ranks = np.empty(len(vals))
    ranks[order] = np.arange(1, len(vals) + 1)
    # average ranks over ties
    _, inv, cnt = np.unique(vals, return_inverse=True, return_counts=True)
    sums = np.bincount(inv, weights=ranks)
    ranks = (sums / cnt)[inv]
    return (ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


def _cube_edges(rng):
    pts = cube(rng)
    r, s = _score(pts)
    a = np.sort(np.abs(pts), axis=1)  # a[:, 1] near 1: close to an edge
    edge = a[:, 1] > 1 - 0.5 * r
    interior = a[:, 1] < 1 - 2 * r
    return r, s, edge, interior


def test_contract():
    assert baselines.get("std") is std
    assert std.SIGNED is True and std.LENGTH_UNITS is True


def test_cube_edges_outscore_faces(rng):
    r, s, edge, interior = _cube_edges(rng)
    assert s.dtype == np.float64 and s.shape == edge.shape
    assert np.isfinite(s).mean() > 0.999
    ok = np.isfinite(s)
    S = np.abs(s)
    assert np.median(S[edge & ok]) > 10 * np.median(S[interior & ok])
    assert _auc(S[edge & ok], S[interior & ok]) > 0.9
    # convex: the ridge sign on (almost) every edge point
    assert np.mean(s[edge & ok] < 0) > 0.9


def test_rounds_only_touch_undecided_points(rng):
    pts = cube(rng, 20000)
    r, nbh, nrm = _prepare(pts)
    s0 = std.score(pts, nrm, nbh.idx, nbh.counts, r, rounds=0)
    s3 = std.score(pts, nrm, nbh.idx, nbh.counts, r)
    ok = np.isfinite(s0)
    assert np.array_equal(ok, np.isfinite(s3))
    # the top beta share of round 0 are features and keep their delta
    top = np.argsort(-np.abs(s0[ok]), kind="stable")[: int(std.BETA * ok.sum())]
    assert np.array_equal(s3[ok][top], s0[ok][top])
    # scale = 0 is the plain centroid projection (c_i - p_i) . n_i
    plain = std.score(pts, nrm, nbh.idx, nbh.counts, r, rounds=0, scale=0.0)
    i = np.flatnonzero(ok)[:50]
    c = np.array([pts[nbh.idx[j, : nbh.counts[j]]].mean(axis=0) for j in i])
    assert np.allclose(plain[i], np.einsum("ij,ij->i", c - pts[i], nrm[i]), atol=1e-12)


def test_plane_has_nothing_that_stands_out(rng):
    r_cube, s_cube, edge, _ = _cube_edges(rng)
    edge_median = np.median(np.abs(s_cube[edge & np.isfinite(s_cube)]))
    pts = plane(rng)
    r0 = neighbors.estimate_radius(pts, 16)
    pts[:, 2] += rng.normal(scale=1e-3 * r0, size=len(pts))
    r, s = _score(pts)
    assert np.isfinite(s).mean() > 0.99
    # relative to each cloud's radius, so the two clouds compare
    assert np.nanmax(np.abs(s)) / r < 0.2 * edge_median / r_cube
    assert np.nanmax(np.abs(s)) < crease_depth(8.0, r)  # below an angle floor of 8 degrees


def test_pocket_box_signs(rng):
    pts = pocket_box(rng)
    r, s = _score(pts)
    x, y, z = pts.T
    # outer box: convex edges, a point is near one when two of its distances to the faces are small
    d = np.sort(np.c_[1 - np.abs(x), 1 - np.abs(y), 0.5 - np.abs(z)], axis=1)
    box_edge = (d[:, 0] < 1e-9) & (d[:, 1] < 0.4 * r)
    inside = (np.abs(x) <= 0.5 + 1e-9) & (np.abs(y) <= 0.5 + 1e-9)
    edge_xy = np.maximum(np.abs(x), np.abs(y))
    near_side = (np.abs(edge_xy - 0.5) < 0.4 * r) & ((np.abs(x) < 0.4) | (np.abs(y) < 0.4))
    floor_edge = inside & (np.abs(z - 0.1) < 0.4 * r) & near_side
    rim = (np.abs(z - 0.5) < 0.4 * r) & near_side
    assert box_edge.sum() > 200 and floor_edge.sum() > 50 and rim.sum() > 50
    assert np.mean(s[box_edge] < 0) > 0.8
    assert np.mean(s[rim] < 0) > 0.8
    assert np.mean(s[floor_edge] > 0) > 0.8


def test_degenerate_input_gives_nan():
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    idx = np.array([[0, 1, 2], [1, 0, 2], [2, 0, 1]], dtype=np.int32)
    counts = np.full(3, 3, dtype=np.int32)
    nrm, _, _ = pca_normals(pts, idx, counts)
    assert np.isnan(std.score(pts, nrm, idx, counts, 2.0)).all()
    # every neighbourhood of 1 point (no normals either)
    pts = np.random.default_rng(0).uniform(size=(50, 3))
    idx = np.c_[np.arange(50), np.full((50, 3), -1)].astype(np.int32)
    counts = np.ones(50, dtype=np.int32)
    nrm, _, _ = pca_normals(pts, idx, counts)
    assert np.isnan(std.score(pts, nrm, idx, counts, 0.01)).all()
    assert np.isnan(std.score(pts, np.tile([0.0, 0.0, 1.0], (50, 1)), idx, counts, 0.01)).all()
    # coincident points: zero covariance
    pts = np.zeros((6, 3))
    idx = np.array([np.r_[i, np.delete(np.arange(6), i)] for i in range(6)], dtype=np.int32)
    s = std.score(pts, np.tile([0.0, 0.0, 1.0], (6, 1)), idx, np.full(6, 6, dtype=np.int32), 1.0)
    assert np.isnan(s).all()
    empty = std.score(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4), np.int32), np.zeros(0, np.int32), 1.0)
    assert empty.shape == (0,)


def test_deterministic(rng):
    pts = pocket_box(rng, 20000)
    r, nbh, nrm = _prepare(pts)
    a = std.score(pts, nrm, nbh.idx, nbh.counts, r)
    b = std.score(pts, nrm, nbh.idx, nbh.counts, r)
    assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize("kw", [{"beta": 1.0}, {"beta": -0.1}, {"gamma": 1.0}, {"beta": 0.6, "gamma": 0.5},
                                {"rounds": -1}, {"rounds": 1.5}, {"scale": -1.0}])
def test_invalid_parameters(kw):
    pts = np.zeros((4, 3))
    idx = np.tile(np.arange(4, dtype=np.int32), (4, 1))
    with pytest.raises(InvalidParameterError):
        std.score(pts, np.zeros((4, 3)), idx, np.full(4, 4, np.int32), 1.0, **kw)
