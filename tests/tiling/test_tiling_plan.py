"""The tile plan: median cuts, ownership, the row sample (stoneline.tiling.plan)."""

from __future__ import annotations

import numpy as np
import pytest

from stoneline.tiling import plan as tplan


def test_plan_counts_and_ownership(rng):
    counts = rng.integers(0, 50, size=(20, 10, 4))
    counts[:, :, 3] = 0
    plan = tplan.plan_tiles(counts, np.zeros(3), 0.5, halo=0.1, n_tiles=7)
    assert len(plan.tiles) == 7
    assert sum(t.count for t in plan.tiles) == counts.sum()
    owner = plan.owner.reshape(counts.shape)
    for t in plan.tiles:  # each tile owns exactly the cells of its box
        assert np.count_nonzero(owner == t.index) * 0.125 == pytest.approx(np.prod(t.hi - t.lo))
    assert np.all(owner[counts > 0] >= 0)
    capped = tplan.plan_tiles(counts, np.zeros(3), 0.5, halo=0.1, max_points=400)
    assert max(t.count for t in capped.tiles) <= 400
    # owner_of agrees with the boxes
    pts = rng.uniform(0, [10, 5, 1.5], size=(1000, 3))
    own = plan.owner_of(pts)
    for t in plan.tiles:
        inside = np.all((pts >= t.lo) & (pts < t.hi), axis=1)
        assert np.all(own[inside] == t.index)


def test_plan_refuses_bad_arguments():
    with pytest.raises(Exception, match="^tiles must be >= 1"):
        tplan.plan_tiles(np.ones((2, 2, 2)), np.zeros(3), 1.0, 0.1, n_tiles=0)


def test_row_sample_is_uniform_and_independent_of_the_data_stream():
    n = 200_000
    x = np.random.default_rng([0, 0]).random(n)  # data made with the stream a sampler might use
    keep = tplan.row_sample(np.arange(n), 0.2)
    assert keep.mean() == pytest.approx(0.2, abs=0.005)
    assert x[keep].mean() == pytest.approx(0.5, abs=0.01)  # not a strip of small x
    assert np.array_equal(keep[1000:2000], tplan.row_sample(np.arange(1000, 2000), 0.2))
