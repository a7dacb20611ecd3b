"""Edges chained into polylines: the one edge-chaining kernel.

Used by :func:`stoneline.io.read_lines_ply` (the edges of a lines file) and
:func:`stoneline.evaluate.truth_curves_from_mesh` (the sharp edges of a mesh);
:func:`longest_paths` orders scattered samples of a curve (sections, profiles).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order

__all__ = ["chain_edges", "longest_paths"]


def chain_edges(a: np.ndarray, b: np.ndarray, group: np.ndarray, n_vertices: int, *,
                stop: np.ndarray | None = None, directed: bool = True) -> list[tuple[np.ndarray, bool, int]]:
    """Decompose edges into maximal simple chains, each in order.

    A chain passes through a vertex joined to exactly two edges of its group
    (unless ``stop`` says otherwise); every other vertex ends the chains
    through it.  Self-loops and repeated edges (either direction, within a
    group) are dropped, the first of each kept.

    Parameters
    ----------
    a, b : (e,) int64 ndarray
        Edge ends, vertex indices in ``0 .. n_vertices-1`` (``a -> b`` when
        ``directed``).
    group : (e,) int64 ndarray
        Edges of different groups never join (e.g. the kind of a line).
    n_vertices : int
        Number of vertices.
    stop : (n_vertices,) bool ndarray or None, default=None
        Vertices where every chain ends even with two edges (corners).
    directed : bool, default=True
        Where a chain starts.  True: an open chain at an end with an
        outgoing edge (``a``), ties to the lower vertex index; a loop at its
        lowest vertex index, along its edge that leaves it when the other
        enters it, else along the later of its two edges.  False: an open
        chain at its end with the lower vertex index; a loop at its lowest
        vertex index, towards the lower-indexed of its two neighbours.  Ties
        between ends at the same vertex go to the earlier edge.

    Returns
    -------
    chains : list of (vertices (m,) int64 ndarray, closed bool, group int)
        In the order of the first edge (in input order) of each chain.  A
        loop is closed (first vertex not repeated); so is an open chain that
        ends where it starts.
    """
    nv = int(n_vertices)
    eidx = np.arange(len(a), dtype=np.int64)
    keep = a != b  # self-loops
    a, b, group, eidx = a[keep], b[keep], group[keep], eidx[keep]
    if len(a) == 0:
        return []
    groups, g = np.unique(group, return_inverse=True)
    g = g.reshape(-1).astype(np.int64)
    # repeated (undirected) edges within a group: keep the first
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    _, first = np.unique(np.stack([g, lo, hi], axis=1), axis=0, return_index=True)
    first.sort()
    a, b, g, eidx = a[first], b[first], g[first], eidx[first]

    node_vertex, n0, n1 = _nodes(a, b, g, nv, stop)
    n = len(node_vertex)
    ndeg = np.bincount(n0, minlength=n) + np.bincount(n1, minlength=n)  # 1 or 2
    ncomp, comp = connected_components(_graph(n0, n1, n), directed=False)
    comp_e = comp[n0]
    is_cycle = np.bincount(comp[ndeg == 1], minlength=ncomp) == 0
    start, end, cut = _starts_and_ends(n0, n1, node_vertex, ndeg, comp, comp_e, is_cycle, directed)
    # the chains in the order of their first edge
    min_edge = np.full(ncomp, np.iinfo(np.int64).max)
    np.minimum.at(min_edge, comp_e, eidx)
    comp_group = np.empty(ncomp, np.int64)
    comp_group[comp_e] = g
    corder = np.argsort(min_edge, kind="stable")
    # link the chains end-to-start into one long path and walk it once
    u = np.concatenate([n0[~cut], end[corder[:-1]]])
    v = np.concatenate([n1[~cut], start[corder[1:]]])
    walk = depth_first_order(_graph(u, v, n), int(start[corder[0]]), directed=False,
                             return_predecessors=False)
    if len(walk) != n:  # cannot happen for a consistent decomposition
        raise RuntimeError("chain_edges: internal error while chaining edges")
    cuts = np.flatnonzero(np.diff(comp[walk])) + 1
    out = []
    for c, nodes in zip(corder, np.split(walk, cuts)):
        verts = node_vertex[nodes]
        closed = bool(is_cycle[c])
        if not closed and len(verts) > 3 and verts[0] == verts[-1]:
            verts, closed = verts[:-1], True
        out.append((verts, closed, int(groups[comp_group[c]])))
    return out


def _graph(u: np.ndarray, v: np.ndarray, size: int):
    return coo_matrix((np.ones(len(u), np.int8), (u, v)), shape=(size, size)).tocsr()


def _nodes(a, b, g, nv: int, stop):
    """The cut graph: ``(node_vertex, n0, n1)``, every node of degree 1 or 2.

    A (group, vertex) pair the chains pass through is one node; any other
    gets one node per edge end.  Nodes are numbered: the pass-through ones
    by (group, vertex), then the others by edge, then end (``a`` before
    ``b``).  ``n0``, ``n1`` (e,) are the nodes of the edges' ends.
    """
    e = len(a)
    ends_v = np.concatenate([a, b])
    keys, key_of_end, deg = np.unique(np.concatenate([g, g]) * nv + ends_v, return_inverse=True,
                                      return_counts=True)
    key_of_end = key_of_end.reshape(-1)
    through = deg[key_of_end] == 2
    if stop is not None:
        through &= ~stop[ends_v]
    half = np.concatenate([2 * np.arange(e), 2 * np.arange(e) + 1])
    node_of_end = np.where(through, key_of_end, len(keys) + half)
    used, node_of_end = np.unique(node_of_end, return_inverse=True)
    node_of_end = node_of_end.reshape(-1)
    node_vertex = np.empty(len(used), np.int64)
    node_vertex[node_of_end] = ends_v
    return node_vertex, node_of_end[:e], node_of_end[e:]


def _starts_and_ends(n0, n1, node_vertex, ndeg, comp, comp_e, is_cycle, directed: bool):
    """The first and last node of each chain, and the edges cut to open the loops."""
    n, ncomp = len(node_vertex), len(is_cycle)
    cand = np.flatnonzero((ndeg == 1) | is_cycle[comp])
    if directed:  # paths from the end with an outgoing edge
        is_tail = np.zeros(n, bool)
        is_tail[n0] = True
        prio = np.where(is_cycle[comp[cand]], 0, ~is_tail[cand]).astype(np.int8)
    else:
        prio = np.zeros(len(cand), np.int8)
    order = cand[np.lexsort((cand, node_vertex[cand], prio, comp[cand]))]
    _, firsts = np.unique(comp[order], return_index=True)
    start = order[firsts]  # (ncomp,)
    # end node: the other degree-1 node of a path ...
    ends = np.flatnonzero((ndeg == 1) & (np.arange(n) != start[comp]))
    end = np.full(ncomp, -1, np.int64)
    end[comp[ends]] = ends
    # ... and a loop is cut at one edge of its start, which leaves the other to walk first
    cut = np.zeros(len(n0), bool)
    if is_cycle.any():
        ce = np.flatnonzero(is_cycle[comp_e] & ((n1 == start[comp_e]) | (n0 == start[comp_e])))
        other = np.where(n1[ce] == start[comp_e[ce]], n0[ce], n1[ce])
        if directed:  # the edge entering the start, else the first one leaving it
            ce = ce[np.lexsort((ce, (n1[ce] != start[comp_e[ce]]).astype(np.int8), comp_e[ce]))]
        else:  # the edge to the higher-numbered neighbour
            ce = ce[np.lexsort((-other, comp_e[ce]))]
        _, firsts = np.unique(comp_e[ce], return_index=True)
        chosen = ce[firsts]
        cut[chosen] = True
        end[comp_e[chosen]] = np.where(n1[chosen] == start[comp_e[chosen]], n0[chosen], n1[chosen])
    return start, end, cut


def longest_paths(points: np.ndarray, reach: float) -> list:
    """Per connected component of the points within ``reach``: the longest path of its minimum spanning tree.

    An ordered curve through scattered samples of it (a section's slab, a
    profile): the tree's diameter drops the spurs that noise leaves beside
    the curve.  Returns index arrays into ``points``, one per component of
    at least 3 points, each from one end of the path to the other.
    """
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial import cKDTree

    graph = cKDTree(points).sparse_distance_matrix(cKDTree(points), reach, output_type="coo_matrix")
    tree = minimum_spanning_tree(graph.tocsr())
    tree = tree + tree.T
    n_comp, comp = connected_components(tree, directed=False)
    paths = []
    for c in range(n_comp):
        members = np.flatnonzero(comp == c)
        if len(members) < 3:
            continue
        # the tree's diameter: the farthest vertex from any vertex, then the farthest from that one
        far = _farthest(tree, members[0])
        end, pred = _farthest(tree, far, predecessors=True)
        path = [end]
        while path[-1] != far:
            path.append(pred[path[-1]])
        paths.append(np.array(path[::-1]))
    return paths


def _farthest(tree, start: int, predecessors: bool = False):
    """The vertex farthest (by path length) from ``start`` in a tree, and the predecessors toward ``start``."""
    from scipy.sparse.csgraph import dijkstra

    dist, pred = dijkstra(tree, indices=start, return_predecessors=True)
    dist[~np.isfinite(dist)] = -1.0
    far = int(np.argmax(dist))
    return (far, pred) if predecessors else far
