"""The one edge-chaining kernel (stoneline.geometry.chains.chain_edges)."""

from __future__ import annotations

import numpy as np

from stoneline.geometry.chains import chain_edges


def _chain(a, b, group=None, nv=None, **kw):
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    group = np.zeros(len(a), np.int64) if group is None else np.asarray(group, np.int64)
    nv = int(max(a.max(), b.max())) + 1 if nv is None else nv
    return [(v.tolist(), closed, g) for v, closed, g in chain_edges(a, b, group, nv, **kw)]


def test_a_path_follows_its_edges_from_the_end_with_an_outgoing_edge():
    # 3 -> 1 -> 2 -> 0, edges in scrambled order
    assert _chain([1, 3, 2], [2, 1, 0]) == [([3, 1, 2, 0], False, 0)]
    # undirected: from the lower-numbered end
    assert _chain([1, 3, 2], [2, 1, 0], directed=False) == [([0, 2, 1, 3], False, 0)]


def test_a_loop_starts_at_its_lowest_vertex():
    a, b = [2, 5, 1, 4], [5, 1, 4, 2]  # 2 -> 5 -> 1 -> 4 -> 2
    assert _chain(a, b) == [([1, 4, 2, 5], True, 0)]
    assert _chain(a, b, directed=False) == [([1, 4, 2, 5], True, 0)]
    assert _chain(b, a, directed=False) == [([1, 4, 2, 5], True, 0)]  # the direction of the edges does not matter
    assert _chain(b, a) == [([1, 5, 2, 4], True, 0)]


def test_chains_split_at_junctions_groups_and_stops():
    # a star: 0 joined to 1, 2, 3 gives three chains, in the order of their first edge
    assert _chain([0, 0, 0], [1, 2, 3]) == [([0, 1], False, 0), ([0, 2], False, 0), ([0, 3], False, 0)]
    # two groups never join
    assert _chain([0, 1], [1, 2], group=[7, 9]) == [([0, 1], False, 7), ([1, 2], False, 9)]
    # a stop vertex ends the chains through it
    stop = np.array([False, True, False])
    assert _chain([0, 1], [1, 2], nv=3, stop=stop) == [([0, 1], False, 0), ([1, 2], False, 0)]


def test_self_loops_and_repeated_edges_are_dropped_and_a_lasso_closes():
    assert _chain([0, 1, 1, 2], [1, 1, 0, 2]) == [([0, 1], False, 0)]
    # 0 -> 1 -> 2 -> 0 with a tail 0 -> 3: the loop through the junction 0 is closed
    out = _chain([0, 1, 2, 0], [1, 2, 0, 3])
    assert out == [([0, 1, 2], True, 0), ([0, 3], False, 0)]
    assert _chain(np.zeros(0), np.zeros(0), nv=2) == []
