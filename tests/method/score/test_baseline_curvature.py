"""Baseline "Curvature" (Voronoi covariance measure, paper ref. 50; docs/method.md, The comparison methods)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import cube, plane, sphere
from scipy.spatial import ConvexHull, Voronoi

from stoneline.method import neighbors, normals
from stoneline.method import score as baselines
from stoneline.method.score import curvature


def _inputs(points):
    """idx / counts / normals exactly as ``pipeline.detect_points`` builds them."""
    r = neighbors.estimate_radius(points, 16)
    nbh = neighbors.radius_neighbors(points, r, 32, reach=1.5)
    nrm, _, _ = normals.pca_normals(points, nbh.idx, nbh.counts)
    nrm, _ = normals.orient_normals(points, nrm, nbh.idx)
    return nrm, nbh.idx, nbh.counts, r


def _auc(pos, neg):
    """P(score of a positive > score of a negative), ties half."""
    x = np.r_[pos, neg]
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(1, len(x) + 1)
    # average ranks of ties
    _, inv, cnt = np.unique(x, return_inverse=True, return_counts=True)
    ranks = np.bincount(inv, weights=ranks)[inv] / cnt[inv]
    return (ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


@functools.cache
def _cube_case():
    pts = cube(np.random.default_rng(12345), 30000)
    nrm, idx, counts, r = _inputs(pts)
    s = curvature.score(pts, nrm, idx, counts, r)
    a = np.sort(np.abs(pts), axis=1)
    to_edge = 1.0 - a[:, 1]  # distance to the nearest cube edge
    return s, to_edge, r


def _moments6(m):
    return np.array([m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[0, 2], m[1, 2]])


def test_contract():
    assert baselines.get("curvature") is curvature
    assert curvature.SIGNED is False and curvature.LENGTH_UNITS is False


@pytest.mark.slow
def test_cube_edges_score_higher_than_faces():
    s, to_edge, r = _cube_case()
    edge, face = to_edge < 0.5 * r, to_edge > 2 * r
    assert edge.sum() > 500 and face.sum() > 10000
    assert np.isfinite(s).all()
    assert np.all((s >= 0) & (s <= 0.5 + 1e-12))
    assert np.median(s[edge]) > 5 * np.median(s[face])
    assert _auc(s[edge], s[face]) > 0.9


def test_plane_nothing_stands_out(rng):
    pts = plane(rng)
    nrm, idx, counts, r = _inputs(pts)
    pts[:, 2] += rng.normal(0.0, 1e-3 * r, len(pts))
    s = curvature.score(pts, nrm, idx, counts, r)
    # the sheet's border is a boundary (the pipeline's boundary test takes it):
    # its cells open into the plane; look at the interior
    to_border = np.minimum(pts[:, :2].min(axis=1), 1.0 - pts[:, :2].max(axis=1))
    inner = to_border > 2 * r
    assert inner.sum() > 1000
    edge_median = np.median(_cube_case()[0][_cube_case()[1] < 0.5 * _cube_case()[2]])
    assert np.nanmax(s[inner]) < 0.2 * edge_median


def test_sphere_is_uniform(rng):
    pts = sphere(rng, 8000)
    nrm, idx, counts, r = _inputs(pts)
    s = curvature.score(pts, nrm, idx, counts, r)
    edge_median = np.median(_cube_case()[0][_cube_case()[1] < 0.5 * _cube_case()[2]])
    assert np.isfinite(s).all()
    assert s.max() < 0.2 * edge_median


def test_voronoi_covariance_matches_exact_bounded_cells(rng):
    """With a ball larger than every cell the moments are those of the whole Voronoi cells."""
    pts = rng.uniform(0.0, 1.0, (200, 3))
    cov = curvature.voronoi_covariance(pts, 10.0)
    vor = Voronoi(pts)
    checked = 0
    for i in range(len(pts)):
        region = vor.regions[vor.point_region[i]]
        if not region or -1 in region:
            continue
        v = vor.vertices[region] - pts[i]
        if np.abs(v).max() > 0.5:
            continue
        hull = ConvexHull(v)
        g = v.mean(axis=0)
        m = np.zeros((3, 3))
        for tri in hull.simplices:  # tetrahedra (g, a, b, c): second moment about p_i
            verts = np.vstack([v[tri], g])
            vol = abs(np.linalg.det(v[tri] - g)) / 6.0
            ssum = verts.sum(axis=0)
            m += vol / 20.0 * (verts.T @ verts + np.outer(ssum, ssum))
        ref = _moments6(m)
        np.testing.assert_allclose(cov[i], ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
        checked += 1
    assert checked > 50


@pytest.mark.parametrize("R_over_h", [0.4, 0.6, 1.0])
def test_voronoi_covariance_lattice_cells_clipped(R_over_h):
    """Cubic lattice: cells are cubes of side h; ball inside, cutting, and containing the cell."""
    h = 0.1
    g = np.arange(7) * h
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    R = R_over_h * h
    cov = curvature.voronoi_covariance(pts, R, jitter=1e-9)
    inner = np.all((pts > 1.5 * h) & (pts < 4.5 * h), axis=1)
    # reference: (1/3) integral of |x|^2 over cube ∩ ball, midpoint rule
    m = 160
    x = (np.arange(m) + 0.5) / m * h - h / 2
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    q = X**2 + Y**2 + Z**2
    ref = np.sum(q * (q <= R * R)) * (h / m) ** 3 / 3.0
    np.testing.assert_allclose(cov[inner, :3], ref, rtol=2e-3)
    assert np.abs(cov[inner, 3:]).max() < 1e-3 * ref
    if R_over_h == 0.4:
        np.testing.assert_allclose(cov[inner, :3], 4 * np.pi / 15 * R**5, rtol=1e-6)
    if R_over_h == 1.0:
        np.testing.assert_allclose(cov[inner, :3], h**5 / 12, rtol=1e-6)


def test_degenerate_inputs_give_nan():
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    idx = np.array([[0, 1, 2], [1, 0, 2], [2, 0, 1]], dtype=np.int32)
    counts = np.full(3, 3, dtype=np.int32)
    s = curvature.score(pts, np.full((3, 3), np.nan), idx, counts, 2.0)
    assert s.shape == (3,) and np.isnan(s).all()
    # neighbourhoods of one point each
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1, (200, 3))
    idx = np.full((200, 4), -1, dtype=np.int32)
    idx[:, 0] = np.arange(200)
    s = curvature.score(pts, np.full((200, 3), np.nan), idx, np.ones(200, np.int32), 1e-6)
    assert np.isnan(s).all()
    # a flat cloud triangulates (thanks to the jitter) and scores
    pts = plane(np.random.default_rng(1), 900)
    nrm, idx, counts, r = _inputs(pts)
    s = curvature.score(pts, nrm, idx, counts, r)
    assert np.isfinite(s).all()


def test_deterministic(rng):
    pts = cube(rng, 6000)
    nrm, idx, counts, r = _inputs(pts)
    a = curvature.score(pts, nrm, idx, counts, r)
    b = curvature.score(pts.copy(), nrm, idx, counts, r)
    np.testing.assert_array_equal(a, b)
