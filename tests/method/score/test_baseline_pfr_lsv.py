"""PFR-LSV baseline (Chen et al. 2022) on synthetic shapes with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, plane, sphere

from stoneline.errors import InvalidParameterError
from stoneline.method import neighbors, normals
from stoneline.method.score import get, pfr_lsv


def _build(pts, radius=None):
    """Neighbourhoods and oriented normals exactly as pipeline.detect_points builds them."""
    r = radius or neighbors.estimate_radius(pts, 16)
    nbh = neighbors.radius_neighbors(pts, r, 32, reach=1.5)
    nrm, _, _ = normals.pca_normals(pts, nbh.idx, nbh.counts)
    nrm, _ = normals.orient_normals(pts, nrm, nbh.idx)
    return r, nbh, nrm


def _auc(pos, neg):
    """ROC-AUC of pos vs neg (Mann-Whitney U / (n_pos n_neg)), ties counted half."""
    pos, neg = np.sort(pos), np.sort(neg)
    below = np.searchsorted(neg, pos, side="left")
    ties = np.searchsorted(neg, pos, side="right") - below
    return float((below + 0.5 * ties).sum() / (len(pos) * len(neg)))


def _cube_case(rng, noise=0.0):
    pts = cube(rng)
    if noise:
        r0 = neighbors.estimate_radius(pts, 16)
        pts = pts + rng.normal(0.0, noise * r0, pts.shape)
    r, nbh, nrm = _build(pts)
    a = np.sort(np.abs(pts), axis=1)
    dist_edge = 1.0 - a[:, 1]  # distance to the nearest edge (faces at |x| = 1)
    return pts, r, nbh, nrm, dist_edge


def test_module_contract():
    mod = get("pfr-lsv")
    assert mod is pfr_lsv
    assert mod.SIGNED is False
    assert mod.LENGTH_UNITS is True


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_cube_edges_score_higher_than_faces(rng, noise):
    pts, r, nbh, nrm, dist_edge = _cube_case(rng, noise)
    s = pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)
    assert s.shape == (len(pts),) and s.dtype == np.float64
    ok = np.isfinite(s)
    assert np.array_equal(ok, nbh.counts >= pfr_lsv.MIN_POINTS)  # NaN only where the ball is too small
    assert ok.mean() > 0.999
    assert (s[ok] >= 0).all()  # unsigned
    s = np.where(ok, s, 0.0)
    edge, far = dist_edge < 0.5 * r, dist_edge > 2 * r
    assert np.median(np.abs(s[edge])) > 3 * np.median(np.abs(s[far]))
    assert _auc(np.abs(s[edge]), np.abs(s[far])) > 0.9


def test_terms_on_cube(rng):
    pts, r, nbh, nrm, dist_edge = _cube_case(rng)
    s, lsv, pfr = pfr_lsv.terms(pts, nrm, nbh.idx, nbh.counts, r)
    ok = np.isfinite(s)
    assert np.all((pfr[ok] > 0) & (pfr[ok] <= 1 + 1e-12))
    np.testing.assert_allclose(s[ok], lsv[ok] / pfr[ok] ** pfr_lsv.ETA)
    s, lsv, pfr, dist_edge = s[ok], lsv[ok], pfr[ok], dist_edge[ok]
    far = dist_edge > 2 * r
    # a noise-free face: the tangent plane holds the whole ball, the robust plane the whole reach
    assert np.median(lsv[far]) < 1e-9 * r and np.median(pfr[far]) > 0.999
    # a point on a 90-degree edge: the neighbour a distance r across lies ~r sin 45 deg off its plane,
    # and about half of the reach is off the best single face
    edge = dist_edge < 0.1 * r
    assert 0.5 * r < np.median(lsv[edge]) < r
    assert 0.4 < np.median(pfr[edge]) < 0.8
    # eta = 0 is the plain LSV
    np.testing.assert_allclose(pfr_lsv.terms(pts, nrm, nbh.idx, nbh.counts, r, eta=0.0)[0][ok], lsv)


def test_points_near_deep_crease_are_flagged_too(rng):
    """The limitation the paper reports: D_i is a max over the ball, so a band ~r wide scores high."""
    pts, r, nbh, nrm, dist_edge = _cube_case(rng)
    s = pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)
    band = (dist_edge > 0.5 * r) & (dist_edge < 0.9 * r)
    far = dist_edge > 2 * r
    assert np.nanmedian(s[band]) > 0.2 * r > 100 * np.nanmedian(s[far])


def test_plane_nothing_stands_out(rng):
    pts = plane(rng)
    r0 = neighbors.estimate_radius(pts, 16)
    pts[:, 2] += rng.normal(0.0, 1e-3 * r0, len(pts))
    r, nbh, nrm = _build(pts)
    s, _, pfr = pfr_lsv.terms(pts, nrm, nbh.idx, nbh.counts, r)
    ok = np.isfinite(s)
    assert ok.mean() > 0.99  # the corners of the sheet may have < 4 points within r
    cpts, cr, cnbh, cnrm, dist_edge = _cube_case(rng)
    cs = pfr_lsv.score(cpts, cnrm, cnbh.idx, cnbh.counts, cr)
    edge_median = np.nanmedian(cs[dist_edge < 0.5 * cr]) / cr
    assert np.max(s[ok]) / r < 0.2 * edge_median
    assert np.min(pfr[ok]) > 0.99


def test_sphere_is_smooth(rng):
    pts = sphere(rng)
    r, nbh, nrm = _build(pts)
    s = pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)
    # D ~ r^2 / (2 R) on a sphere of radius R = 1: far below a crease's ~0.8 r
    assert np.isfinite(s).all() and np.max(s) < 0.15 * r


def test_scales_like_a_length_and_ignores_normal_sign(rng):
    pts, r, nbh, nrm, _ = _cube_case(rng)
    s = pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)
    s2 = pfr_lsv.score(3.0 * pts + 5.0, nrm, nbh.idx, nbh.counts, 3.0 * r)
    assert np.array_equal(np.isnan(s2), np.isnan(s))
    np.testing.assert_allclose(s2, 3.0 * s, rtol=1e-6, atol=1e-9 * r)
    flip = np.where(rng.uniform(size=(len(pts), 1)) < 0.5, -1.0, 1.0)
    np.testing.assert_allclose(pfr_lsv.score(pts, nrm * flip, nbh.idx, nbh.counts, r), s,
                               rtol=1e-9, atol=1e-12 * r)


def test_deterministic(rng):
    pts, r, nbh, nrm, _ = _cube_case(rng, noise=0.05)
    a = pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)
    b = pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)
    np.testing.assert_array_equal(a, b)


def test_degenerate_inputs_give_nan():
    # three points: the plane through them fits exactly, nothing to measure
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.2]])
    r, nbh, nrm = _build(pts, radius=10.0)
    assert np.isnan(pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)).all()
    # every neighbourhood is the point alone
    pts = np.c_[np.arange(20.0), np.zeros(20), np.zeros(20)] * np.array([1.0, 0.0, 0.0]) + np.c_[
        np.zeros(20), np.arange(20.0) % 2, np.zeros(20)]
    r, nbh, nrm = _build(pts, radius=0.1)
    assert (nbh.counts == 1).all()
    assert np.isnan(pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)).all()
    # collinear and coincident points: no surface
    line = np.c_[np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)]
    r, nbh, nrm = _build(line, radius=5.0)
    assert np.isnan(pfr_lsv.score(line, nrm, nbh.idx, nbh.counts, r)).all()
    same = np.ones((6, 3))
    idx = np.tile(np.arange(6, dtype=np.int32), (6, 1))
    nrm = np.tile([0.0, 0.0, 1.0], (6, 1))
    assert np.isnan(pfr_lsv.score(same, nrm, idx, np.full(6, 6, np.int32), 1.0)).all()
    # undefined normals
    pts = cube(np.random.default_rng(0), 2000)
    r, nbh, nrm = _build(pts)
    nrm[::2] = np.nan
    s = pfr_lsv.score(pts, nrm, nbh.idx, nbh.counts, r)
    assert np.isnan(s[::2]).all()
    assert np.array_equal(np.isfinite(s[1::2]), nbh.counts[1::2] >= pfr_lsv.MIN_POINTS)


@pytest.mark.parametrize("kw", [{"sigma_f": 0.0}, {"eta": -1.0}, {"refine": -1}])
def test_bad_parameters(kw):
    pts = cube(np.random.default_rng(0), 500)
    r, nbh, nrm = _build(pts)
    with pytest.raises(InvalidParameterError):
        pfr_lsv.terms(pts, nrm, nbh.idx, nbh.counts, r, **kw)
    with pytest.raises(InvalidParameterError):
        pfr_lsv.terms(pts, nrm, nbh.idx, nbh.counts, 0.0)
