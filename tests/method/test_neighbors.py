"""Automatic radius and neighbourhood arrays."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import plane, sphere

from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.method.neighbors import estimate_radius, mean_spacing, position_sample, radius_neighbors


@pytest.mark.parametrize("k", [8, 16, 24])
def test_radius_reaches_expected_count(rng, k):
    pts = sphere(rng, 20000)
    r = estimate_radius(pts, k)
    nbh = radius_neighbors(pts, r, 4 * k)
    assert abs(nbh.counts.mean() - k) / k < 0.06


def test_radius_depends_on_the_set_of_points_only(rng):
    pts = sphere(rng, 30000)
    r = estimate_radius(pts, 16)
    perm = rng.permutation(len(pts))
    assert estimate_radius(pts[perm], 16) == r  # the sample is chosen by position, not by row
    turn = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    # another bounding box to start from: converged within 0.2 % of the count, r within ~0.1 %
    assert estimate_radius(pts @ turn.T, 16) == pytest.approx(r, rel=3e-3)
    assert estimate_radius(pts + [1e3, -2e3, 5e2], 16) == pytest.approx(r, rel=1e-9)


def test_position_sample_is_order_free_and_sized(rng):
    pts = rng.uniform(size=(100_000, 3))
    rows = position_sample(pts, 4000)
    assert abs(len(rows) - 4000) < 4 * np.sqrt(4000) and np.all(np.diff(rows) > 0)
    perm = rng.permutation(len(pts))
    assert np.array_equal(np.sort(perm[position_sample(pts[perm], 4000)]), rows)
    assert not np.array_equal(position_sample(pts, 4000, seed=1), rows)
    assert len(position_sample(pts[:100], 4000)) == 100  # fewer points than asked: all


def test_neighbor_arrays_are_sorted_padded_and_self_first(rng):
    pts = plane(rng, 2500)
    nbh = radius_neighbors(pts, 0.05, 40)
    assert np.all(nbh.idx[:, 0] == np.arange(len(pts)))
    valid = nbh.idx >= 0
    assert np.array_equal(valid.sum(1), nbh.counts)
    d_sorted = np.where(valid, nbh.dist.astype(np.float64), 1e300)
    assert np.all(np.diff(d_sorted, axis=1)[valid[:, 1:]] >= 0)
    d = np.linalg.norm(pts[np.maximum(nbh.idx, 0)] - pts[:, None], axis=2)
    assert np.all(d[valid] < 0.05)


def test_duplicates_keep_self_in_column_zero():
    pts = np.repeat(np.random.default_rng(0).uniform(size=(300, 3)), 2, axis=0)
    nbh = radius_neighbors(pts, 0.2, 16)
    assert np.all(nbh.idx[:, 0] == np.arange(len(pts)))


def test_radius_errors(rng):
    with pytest.raises(InvalidParameterError, match="^radius must be > 0"):
        radius_neighbors(plane(rng, 100), 0.0, 8)
    with pytest.raises(InvalidInputError, match="identical"):
        estimate_radius(np.zeros((50, 3)), 16)
    with pytest.raises(InvalidInputError, match="fewer"):
        estimate_radius(np.zeros((5, 3)), 16)


def test_mean_spacing_of_grid():
    g = np.stack(np.meshgrid(np.arange(30.0), np.arange(30.0)), -1).reshape(-1, 2)
    assert np.isclose(mean_spacing(np.c_[g, np.zeros(len(g))]), 1.0)


# ---------------------------------------------------------------- grid search vs KD-tree


def _clouds():
    rng = np.random.default_rng(7)
    yield "random 3D", rng.uniform(size=(6000, 3)), 0.05
    yield "plane", plane(rng, 6000), 0.03
    yield "sphere", sphere(rng, 6000), 0.06
    yield "duplicates", np.repeat(rng.uniform(size=(1500, 3)), 3, axis=0), 0.1
    yield "line", np.c_[np.linspace(0.0, 1.0, 3000), np.zeros((3000, 2))], 0.002
    yield "clusters", np.concatenate([rng.normal(size=(3000, 3)) * 1e-3, rng.uniform(size=(3000, 3))]), 0.02
    yield "integer grid", np.stack(np.meshgrid(*[np.arange(12.0)] * 3), -1).reshape(-1, 3), 1.5


def _assert_same_neighbourhoods(pts, a, b):
    """Equal counts, distances and truncation; the sets differ only by ties at the row's last distance."""
    assert a.idx.shape == b.idx.shape and a.idx.dtype == b.idx.dtype == np.int32
    assert a.dist.dtype == b.dist.dtype == np.float32
    assert np.array_equal(a.counts, b.counts)
    assert np.array_equal(a.counts_reach, b.counts_reach)
    assert a.truncated == b.truncated
    assert np.array_equal(a.dist, b.dist)
    assert np.all(a.idx[:, 0] == np.arange(len(pts)))  # the grid always lists the point itself first
    has_self = (b.idx == np.arange(len(pts))[:, None]).any(1)  # the KD-tree may drop it for k duplicates
    assert np.all(b.idx[has_self, 0] == np.nonzero(has_self)[0])
    for nbh in (a, b):
        valid = nbh.idx >= 0
        assert np.array_equal(valid.sum(1), nbh.counts_reach)
        d = np.linalg.norm(pts[np.maximum(nbh.idx, 0)] - pts[:, None], axis=2).astype(np.float32)
        assert np.array_equal(np.where(valid, d, np.inf), nbh.dist)  # each index at its listed distance
    for i in np.nonzero((np.sort(a.idx, 1) != np.sort(b.idx, 1)).any(1))[0]:
        assert a.counts_reach[i] == a.idx.shape[1]  # only a full row can drop a tied point
        diff = np.setxor1d(a.idx[i], b.idx[i])
        d = np.linalg.norm(pts[diff] - pts[i], axis=1).astype(np.float32)
        assert np.all(d == a.dist[i, -1])


@pytest.mark.slow
@pytest.mark.parametrize("reach", [1.0, 1.5])
@pytest.mark.parametrize("k", [1, 8, 32])
def test_grid_search_matches_kdtree(reach, k):
    for _, pts, r in _clouds():
        a = radius_neighbors(pts, r, k, reach=reach, method="grid")
        b = radius_neighbors(pts, r, k, reach=reach, method="kdtree")
        _assert_same_neighbourhoods(pts, a, b)


def test_grid_search_small_cloud_and_wide_rows():
    pts = np.random.default_rng(3).uniform(size=(5, 3))
    a = radius_neighbors(pts, 10.0, 32, method="grid")
    b = radius_neighbors(pts, 10.0, 32, method="kdtree")
    assert a.idx.shape == (5, 5)
    _assert_same_neighbourhoods(pts, a, b)
    assert a.truncated == 0  # fewer points than max_neighbors: k = n, nothing dropped


def test_grid_falls_back_on_huge_extent_and_crowds(monkeypatch):
    import stoneline.method.neighbors as nbr

    rng = np.random.default_rng(5)
    # two patches 1e7 radii apart: more than _GRID_MAX_AXIS cells per axis
    far = np.concatenate([plane(rng, 2000) * 0.05, plane(rng, 2000) * 0.05 + 1e5])
    assert nbr._grid_neighbors(far, 0.005, 16, 1.5) is None
    _assert_same_neighbourhoods(far, radius_neighbors(far, 0.005, 16, reach=1.5),
                                radius_neighbors(far, 0.005, 16, reach=1.5, method="kdtree"))
    # wide but still gridded: 1e5 radii along each axis, few points per cell
    sparse = rng.uniform(size=(3000, 3)) * 1e5
    assert nbr._grid_neighbors(sparse, 1.0, 8, 1.5) is not None
    # a crowd far above the candidate budget goes to the KD-tree
    crowd = np.concatenate([np.zeros((3000, 3)), rng.uniform(size=(100, 3))])
    assert nbr._grid_neighbors(crowd, 0.5, 16, 1.0) is None
    _assert_same_neighbourhoods(crowd, radius_neighbors(crowd, 0.5, 16, method="grid"),
                                radius_neighbors(crowd, 0.5, 16, method="kdtree"))
    # every path of radius_neighbors with the grid switched off is the KD-tree's
    monkeypatch.setattr(nbr, "_GRID_MAX_AXIS", 0)
    pts = sphere(rng, 3000)
    _assert_same_neighbourhoods(pts, radius_neighbors(pts, 0.08, 32, reach=1.5),
                                radius_neighbors(pts, 0.08, 32, reach=1.5, method="kdtree"))


def test_flat_and_degenerate_extents():
    rng = np.random.default_rng(11)
    xy = rng.uniform(size=(4000, 2))
    for pts in (np.c_[xy, np.zeros(4000)], np.c_[xy[:, 0], np.zeros(4000), xy[:, 1]],
                np.c_[np.zeros(4000), np.zeros(4000), xy[:, 0]], np.zeros((50, 3))):
        a = radius_neighbors(pts, 0.02, 24, reach=1.5, method="grid")
        b = radius_neighbors(pts, 0.02, 24, reach=1.5, method="kdtree")
        _assert_same_neighbourhoods(pts, a, b)


def test_method_is_checked(rng):
    with pytest.raises(InvalidParameterError, match="method"):
        radius_neighbors(plane(rng, 100), 0.1, 8, method="octree")


def test_nearest_distinct_skips_duplicates_and_padding():
    from stoneline.method.neighbors import nearest_distinct

    d = np.array([[0.0, 0.0, 2.0], [1.0, 3.0, np.inf], [0.0, np.inf, np.inf], [0.0, 0.0, 0.0]], dtype=np.float32)
    assert np.array_equal(nearest_distinct(d), [2.0, 1.0, np.nan, np.nan], equal_nan=True)
    assert nearest_distinct(d[:, 1:]).dtype == np.float64
    assert np.array_equal(nearest_distinct(d.astype(np.float64)), [2.0, 1.0, np.nan, np.nan], equal_nan=True)


def test_spatial_order_is_a_stable_morton_permutation(rng):
    from stoneline.method.neighbors import spatial_order

    p = rng.uniform(0, 1, (5000, 3))
    o = spatial_order(p)
    assert np.array_equal(np.sort(o), np.arange(5000))
    # consecutive points are close: far closer than in random order
    step = np.linalg.norm(np.diff(p[o], axis=0), axis=1).mean()
    assert step < 0.25 * np.linalg.norm(np.diff(p, axis=0), axis=1).mean()
    q = np.vstack([p, p])  # equal points keep their input order
    oq = spatial_order(q)
    first = {}
    for i in oq:
        first.setdefault(i % 5000, []).append(i)
    assert all(v[0] < v[1] for v in first.values())
    assert len(spatial_order(np.zeros((3, 3)))) == 3


def test_noise_level_measures_noise_not_curvature():
    """nu of a quadric fit: ~0 on a clean sphere of radius 6 r, ~0.5-0.7 sigma / r with noise of sigma."""
    from stoneline.method.neighbors import estimate_radius, noise_level, noise_scale

    rng = np.random.default_rng(0)
    v = rng.normal(size=(3000, 3))
    ball = v / np.linalg.norm(v, axis=1, keepdims=True)
    r = estimate_radius(ball, 16)
    assert noise_level(ball, r) < 1e-3
    sigma = 0.05 * r
    nu = noise_level(ball + rng.normal(0, sigma, ball.shape), r)
    assert 0.4 * sigma / r < nu < 0.8 * sigma / r
    assert noise_scale(0.01, 0.025) == 1.0 and noise_scale(0.1, 0.025) == pytest.approx(2.0)
    assert noise_scale(10.0, 0.025) == 2.0 and noise_scale(0.1, None) == 1.0 and noise_scale(np.nan, 0.025) == 1.0


@pytest.mark.parametrize("method", ["grid", "kdtree"])
def test_row_summaries_match_the_distances_and_need_no_distance_array(method):
    """nearest / fourth / duplicate / full are the distance array's row figures; distances=False drops the array."""
    rng = np.random.default_rng(11)
    base = rng.uniform(size=(3000, 3))
    pts = np.concatenate([base, base[:200]])  # 200 exact copies
    r, k = 0.08, 16
    a = radius_neighbors(pts, r, k, reach=1.5, method=method)
    b = radius_neighbors(pts, r, k, reach=1.5, method=method, distances=False)
    assert b.dist is None
    for name in ("idx", "counts", "counts_reach", "nearest", "fourth", "duplicate", "full"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=name in ("nearest", "fourth")), name
    from stoneline.method.neighbors import nearest_distinct

    assert np.array_equal(a.nearest, nearest_distinct(a.dist[:, 1:]).astype(np.float32), equal_nan=True)
    assert np.array_equal(a.fourth, np.where(np.isfinite(a.dist[:, 4]), a.dist[:, 4], np.nan), equal_nan=True)
    assert a.duplicate.sum() == 400 and np.array_equal(a.duplicate, a.dist[:, 1] == 0)
    assert np.array_equal(a.full, a.dist[:, -1] < r) and a.truncated == a.full.sum() > 0
