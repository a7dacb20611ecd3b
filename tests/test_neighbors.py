"""Automatic radius and neighbourhood arrays."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import plane, sphere

from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.neighbors import estimate_radius, mean_spacing, radius_neighbors


@pytest.mark.parametrize("k", [8, 16, 24])
def test_radius_reaches_expected_count(rng, k):
    pts = sphere(rng, 20000)
    r = estimate_radius(pts, k)
    nbh = radius_neighbors(pts, r, 4 * k)
    assert abs(nbh.counts.mean() - k) / k < 0.06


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
    with pytest.raises(InvalidParameterError, match="--radius"):
        radius_neighbors(plane(rng, 100), 0.0, 8)
    with pytest.raises(InvalidInputError, match="identical"):
        estimate_radius(np.zeros((50, 3)), 16)
    with pytest.raises(InvalidInputError, match="fewer"):
        estimate_radius(np.zeros((5, 3)), 16)


def test_mean_spacing_of_grid():
    g = np.stack(np.meshgrid(np.arange(30.0), np.arange(30.0)), -1).reshape(-1, 2)
    assert np.isclose(mean_spacing(np.c_[g, np.zeros(len(g))]), 1.0)
