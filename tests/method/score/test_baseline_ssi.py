"""SSI baseline (Nie 2016, Smooth Shrink Index) on synthetic shapes with known creases."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, plane, pocket_box
from scipy.stats import rankdata

from stoneline.errors import InvalidParameterError
from stoneline.method import neighbors, normals
from stoneline.method import score as baselines
from stoneline.method.score import ssi


def _prepare(pts):
    """Radius, neighbourhoods and oriented normals exactly as ``pipeline.detect_points`` builds them."""
    r = neighbors.estimate_radius(pts, 16)
    nbh = neighbors.radius_neighbors(pts, r, 32, reach=1.5)
    nrm, _, _ = normals.pca_normals(pts, nbh.idx, nbh.counts)
    nrm, _ = normals.orient_normals(pts, nrm, nbh.idx)
    return r, nbh, nrm


def _score(pts):
    r, nbh, nrm = _prepare(pts)
    return ssi.score(pts, nrm, nbh.idx, nbh.counts, r), r


def _auc(pos, neg):
    """ROC-AUC of ``pos`` scoring above ``neg`` (Mann-Whitney U / (n_pos n_neg))."""
    ranks = rankdata(np.r_[pos, neg])
    n_pos, n_neg = len(pos), len(neg)
    return (ranks[:n_pos].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg)


def test_contract_constants_and_registry():
    assert baselines.get("ssi") is ssi
    assert ssi.SIGNED is True
    assert ssi.LENGTH_UNITS is False


def test_cube_edges_score_higher_than_faces(rng):
    pts = cube(rng)
    s, r = _score(pts)
    assert s.shape == (len(pts),) and s.dtype == np.float64
    assert np.isfinite(s).all()
    a = np.sort(np.abs(pts), axis=1)
    edge = a[:, 1] > 1 - 0.5 * r  # within 0.5 r of an edge
    far = a[:, 1] < 1 - 2 * r  # face interiors
    assert edge.sum() > 200 and far.sum() > 1000
    d = np.abs(s)
    assert np.median(d[edge]) > 10 * max(np.median(d[far]), 1e-12)
    assert _auc(d[edge], d[far]) > 0.9
    # convex everywhere: the edges shrink inward, against the outward normals
    assert np.mean(s[edge] < 0) > 0.95


def test_plane_nothing_stands_out(rng):
    pts = plane(rng)
    r0 = neighbors.estimate_radius(pts, 16)
    pts[:, 2] += rng.normal(0.0, 1e-3 * r0, len(pts))
    s, _ = _score(pts)
    assert np.isfinite(s).all()
    edge_median = np.median(np.abs(_cube_edge_scores(rng)))
    assert np.abs(s).max() < 0.2 * edge_median


def _cube_edge_scores(rng):
    pts = cube(rng)
    s, r = _score(pts)
    a = np.sort(np.abs(pts), axis=1)
    return s[a[:, 1] > 1 - 0.5 * r]


def test_pocket_box_signs(rng):
    pts = pocket_box(rng)
    s, r = _score(pts)
    x, y, z = pts.T
    ax, ay = np.abs(x), np.abs(y)
    tol = 0.4 * r
    inside = (ax <= 0.5 + 1e-9) & (ay <= 0.5 + 1e-9)
    exy = np.maximum(ax, ay)
    away = (ax < 0.4) | (ay < 0.4)  # clear of the pocket's corners
    floor_edge = inside & (np.abs(z - 0.1) < tol) & (np.abs(exy - 0.5) < tol) & away
    rim = (np.abs(z - 0.5) < tol) & (np.abs(exy - 0.5) < tol) & away
    box_edge = ((np.abs(np.abs(z) - 0.5) < tol) & ((np.abs(ax - 1) < tol) | (np.abs(ay - 1) < tol))
                & (np.minimum(ax, ay) < 0.9)) | ((np.abs(ax - 1) < tol) & (np.abs(ay - 1) < tol) & (np.abs(z) < 0.4))
    assert floor_edge.sum() > 50 and rim.sum() > 50 and box_edge.sum() > 200
    assert np.mean(s[box_edge] < 0) > 0.8  # convex: ridge sign
    assert np.mean(s[rim] < 0) > 0.8
    assert np.mean(s[floor_edge] > 0) > 0.8  # concave: valley sign


def test_scale_free(rng):
    pts = cube(rng, 8000)
    r, nbh, nrm = _prepare(pts)
    s1 = ssi.score(pts, nrm, nbh.idx, nbh.counts, r)
    s2 = ssi.score(1000.0 * pts, nrm, nbh.idx, nbh.counts, 1000.0 * r)
    np.testing.assert_allclose(s2, s1, rtol=1e-9, atol=1e-12)


def test_degenerate_neighbourhoods_give_nan():
    # three points, each alone in its neighbourhood
    pts = np.array([[0.0, 0, 0], [10.0, 0, 0], [0, 10.0, 0]])
    nrm = np.tile([0.0, 0.0, 1.0], (3, 1))
    idx = np.full((3, 4), -1, dtype=np.int32)
    idx[:, 0] = np.arange(3)
    counts = np.ones(3, dtype=np.int32)
    s = ssi.score(pts, nrm, idx, counts, 1.0)
    assert s.shape == (3,) and np.isnan(s).all()
    # three coincident points: zero covariance, zero spacing
    same = np.zeros((3, 3))
    full = np.tile(np.arange(3, dtype=np.int32), (3, 1))
    assert np.isnan(ssi.score(same, nrm, full, np.full(3, 3, np.int32), 1.0)).all()
    # undefined normals
    tri = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])
    assert np.isnan(ssi.score(tri, np.full((3, 3), np.nan), full, np.full(3, 3, np.int32), 2.0)).all()
    # a well-defined triangle: flat, no shrink along the normal
    np.testing.assert_allclose(ssi.score(tri, nrm, full, np.full(3, 3, np.int32), 2.0), 0.0, atol=1e-12)
    # empty cloud
    empty = ssi.score(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4), np.int32), np.zeros(0, np.int32), 1.0)
    assert empty.shape == (0,)


def test_deterministic(rng):
    pts = pocket_box(rng, 20000)
    r, nbh, nrm = _prepare(pts)
    s1 = ssi.score(pts, nrm, nbh.idx, nbh.counts, r)
    s2 = ssi.score(pts, nrm, nbh.idx, nbh.counts, r)
    np.testing.assert_array_equal(s1, s2)


def test_smoothing_is_jacobi_and_parameters_checked(rng):
    pts = cube(rng, 4000)
    r, nbh, nrm = _prepare(pts)
    # one full step = plain neighbourhood centroid, for every point at once
    q = ssi.laplacian_smooth(pts, nbh.idx, nbh.counts, iterations=1, step=1.0)
    _, centroids, _ = normals.pca_normals(pts, nbh.idx, nbh.counts)
    np.testing.assert_allclose(q, centroids, atol=1e-12)
    # the index does not depend on point order
    perm = rng.permutation(len(pts))
    inv = np.argsort(perm)
    idx_p = np.where(nbh.idx[perm] >= 0, inv[np.maximum(nbh.idx[perm], 0)], -1).astype(np.int32)
    s = ssi.score(pts, nrm, nbh.idx, nbh.counts, r)
    s_p = ssi.score(pts[perm], nrm[perm], idx_p, nbh.counts[perm], r)
    np.testing.assert_allclose(s_p, s[perm], rtol=1e-9, atol=1e-12)
    for kw in ({"iterations": 0}, {"iterations": 2.5}, {"step": 0.0}, {"step": 1.5}):
        with pytest.raises(InvalidParameterError):
            ssi.score(pts, nrm, nbh.idx, nbh.counts, r, **kw)
