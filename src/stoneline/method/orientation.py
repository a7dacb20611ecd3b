"""Normal orientation across pieces of a cloud: each piece orients its own, the pieces agree by votes.

Within a piece the normals are oriented by one spanning tree
(:func:`stoneline.method.normals.orient_normals`).  Over tiles, each tile's
components may come out flipped against its neighbours'.  Every tile
reports, in an :class:`OrientationPart`, the normals of the points near its
core's border (owned or in its halo) and each component's highest owned
point; :func:`solve_orientation` makes them agree.  A whole cloud has no
border: its part is empty and nothing is flipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

from stoneline.method import rays as _rays
from stoneline.method.normals import SEED_POINTS

#: Points within this many radii either side of a core border vote on orientation.
ORIENTATION_BAND = 2.0


@dataclass(frozen=True)
class OrientationPart:
    """What one piece tells about its orientation.

    ``components``: the piece's components; ``seeds``: component -> the
    (height along the seed direction, how the normal faces the seed
    direction or viewpoint) of its SEED_POINTS highest owned points; ``ids``, ``core``,
    ``comp``, ``normals``: the band records (input row, owned, component,
    float32 normal) of the points near the core's border; ``rays``:
    component -> (sum, count) of its side votes.
    """

    components: int
    seeds: dict = field(default_factory=dict)
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    core: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    comp: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    rays: dict = field(default_factory=dict)


def orientation_part(xyz, normals, comp, core, ids, lo, hi, radius: float, direction,
                     viewpoint=None) -> OrientationPart:
    """The :class:`OrientationPart` of a tile with core box ``[lo, hi]`` (local coordinates)."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    ok = core & (comp >= 0)
    height = xyz @ d
    seeds = {}
    if ok.any():
        rows = np.flatnonzero(ok)
        rows = rows[np.lexsort((-height[rows], comp[rows]))]  # by component, highest first
        start = np.r_[0, np.flatnonzero(np.diff(comp[rows])) + 1]
        rank = np.arange(len(rows)) - np.repeat(start, np.diff(np.r_[start, len(rows)]))
        for i in rows[rank < SEED_POINTS]:
            toward = d if viewpoint is None else np.asarray(viewpoint, dtype=np.float64) - xyz[i]
            seeds.setdefault(int(comp[i]), []).append((float(height[i]), float(normals[i] @ toward)))
    # band: owned points near the core's border and read points just outside it
    band = ORIENTATION_BAND * radius
    inside = core & (_distance_inside(xyz, lo, hi) <= band)
    outside = ~core & (_distance_outside(xyz, lo, hi) <= band)
    sel = (inside | outside) & (comp >= 0)
    return OrientationPart(components=int(comp.max()) + 1 if len(comp) else 0, seeds=seeds, ids=ids[sel],
                           core=core[sel], comp=comp[sel], normals=normals[sel].astype(np.float32))


def _distance_outside(xyz, lo, hi):
    """Distance of each point to the box (0 inside)."""
    d = np.maximum(np.maximum(lo - xyz, xyz - hi), 0.0)
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def _distance_inside(xyz, lo, hi):
    """Distance of each point inside the box to its border."""
    return np.minimum(xyz - lo, hi - xyz).min(axis=1)


def ray_flips(part: OrientationPart, report: dict | None = None) -> list:
    """The flips of a cloud oriented as one piece: its components whose ray votes say they face inward."""
    flips, decided = {}, 0
    for c, (total, count) in sorted(part.rays.items()):
        side = _rays.decisive(total, count)
        decided += side != 0
        if side < 0:
            flips[c] = -1.0
    if report is not None:
        report.update(decided=decided, turned=len(flips))
    return [flips]


def solve_orientation(parts: list, report: dict | None = None) -> tuple[list, int]:
    """Flip (+1/-1) per tile component so that orientations agree across tiles.

    A point read by two tiles (owned by one, in the other's halo) votes on
    whether their components agree.  Components linked by votes form the
    cloud's components; the flips spread along a maximum-agreement spanning
    tree from each one's highest point, and, as untiled, a component whose
    SEED_POINTS highest points mostly face away from the seed direction is
    turned over.

    Then, as untiled, a component whose ray votes (:mod:`~stoneline.method.rays`,
    summed over its tile components as the flips turn them) are decisive is
    turned to face the way they say; ``report`` (a dict) receives how many
    components the votes decided and turned.

    Returns
    -------
    flips : list of dict
        Per tile, component -> +1 or -1.
    n_components : int
        Components of the whole cloud.
    """
    # node numbering: tile-major, component-minor
    base, n_nodes = [], 0
    for s in parts:
        base.append(n_nodes)
        n_nodes += s.components
    if n_nodes == 0:
        return [{} for _ in parts], 0
    ea, eb, votes = _votes(parts, base, n_nodes)
    # strongest agreement first: a minimum spanning tree on 1 / (1 + |votes|)
    g = coo_matrix((1.0 / (1.0 + np.abs(votes)), (ea, eb)), shape=(n_nodes, n_nodes)).tocsr()
    mst = minimum_spanning_tree(g)
    mst = mst + mst.T
    _, label = connected_components(mst, directed=False)
    best, candidates = _cloud_seeds(parts, base, label)
    flip = _spread(mst, ea, eb, np.where(votes >= 0, 1.0, -1.0), best, n_nodes)
    for k, cand in candidates.items():
        # as untiled: the majority of the component's SEED_POINTS highest points (a tie: the highest's facing)
        if sum((-1.0 if f < 0 else 1.0) * flip[node] for _, node, f in cand[:SEED_POINTS]) < 0:
            flip[:n_nodes][label == k] *= -1.0
    total = np.zeros(n_nodes)
    count = np.zeros(n_nodes, np.int64)
    for t, s in enumerate(parts):
        for c, (v, m) in s.rays.items():
            total[base[t] + c] += v * flip[base[t] + c]
            count[base[t] + c] += m
    decided = turned = 0
    lab = label[:n_nodes]
    top = int(lab.max()) + 1
    ray_total = np.bincount(lab, weights=total, minlength=top)
    ray_count = np.bincount(lab, weights=count, minlength=top)
    for k in np.flatnonzero(ray_count):
        side = _rays.decisive(int(round(ray_total[k])), int(ray_count[k]))
        decided += side != 0
        if side < 0:
            flip[:n_nodes][lab == k] *= -1.0
            turned += 1
    if report is not None:
        report.update(decided=decided, turned=turned)
    out = []
    for t, s in enumerate(parts):
        top = (base[t + 1] if t + 1 < len(base) else n_nodes) - base[t]
        out.append({c: float(flip[base[t] + c]) for c in range(top)})
    return out, len(best)


def _votes(parts: list, base: list, n_nodes: int):
    """Edges between tile components, and their votes: + where a point read by both faces the same way."""
    ids = np.concatenate([s.ids for s in parts])
    node = np.concatenate([base[t] + s.comp.astype(np.int64) for t, s in enumerate(parts)])
    core = np.concatenate([s.core for s in parts])
    nrm = np.concatenate([s.normals for s in parts]).astype(np.float64)
    own_ids, own_node, own_nrm = ids[core], node[core], nrm[core]
    order = np.argsort(own_ids, kind="stable")
    own_ids, own_node, own_nrm = own_ids[order], own_node[order], own_nrm[order]
    h = np.flatnonzero(~core)
    if len(own_ids):
        pos = np.minimum(np.searchsorted(own_ids, ids[h]), len(own_ids) - 1)
        hit = own_ids[pos] == ids[h]
        h, pos = h[hit], pos[hit]
    else:
        h, pos = h[:0], h[:0]
    a, b = node[h], own_node[pos]
    vote = np.where(np.einsum("ij,ij->i", nrm[h], own_nrm[pos]) >= 0, 1.0, -1.0)
    lo_, hi_ = np.minimum(a, b), np.maximum(a, b)
    pair = lo_ * n_nodes + hi_
    upair, inv = np.unique(pair, return_inverse=True)
    votes = np.bincount(inv, weights=vote, minlength=len(upair))
    ea, eb = upair // n_nodes, upair % n_nodes
    keep = ea != eb
    return ea[keep], eb[keep], votes[keep]


def _cloud_seeds(parts: list, base: list, label: np.ndarray) -> tuple[dict, dict]:
    """Per cloud component: its candidates (height, node, facing), highest first, and the highest of them."""
    candidates: dict = {}
    for t, s in enumerate(parts):
        for c, points in s.seeds.items():
            k = int(label[base[t] + c])
            candidates.setdefault(k, []).extend((height, base[t] + c, facing) for height, facing in points)
    for cand in candidates.values():
        cand.sort(key=lambda c: -c[0])  # stable: equal heights keep the tile order
    return {k: cand[0] for k, cand in candidates.items()}, candidates


def _spread(mst, ea, eb, agree, best: dict, n_nodes: int) -> np.ndarray:
    """Each node's flip: one breadth-first pass from a virtual root above every seed.

    A seed's flip is how its highest point faces; any other node's is its
    parent's times their agreement.
    """
    seeds = np.array([v[1] for v in best.values()], dtype=np.int64)
    facing = np.array([-1.0 if v[2] < 0 else 1.0 for v in best.values()])
    root = n_nodes
    tree = mst.tocoo()
    rows = np.r_[tree.row, np.full(len(seeds), root)]
    cols = np.r_[tree.col, seeds]
    full = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_nodes + 1, n_nodes + 1)).tocsr()
    order, parent = breadth_first_order(full, root, directed=False, return_predecessors=True)
    agree_m = coo_matrix((np.r_[agree, agree], (np.r_[ea, eb], np.r_[eb, ea])), shape=(n_nodes, n_nodes)).tocsr()
    flip = np.ones(n_nodes + 1)
    flip[seeds] = facing
    inner = order[1:]
    inner = inner[parent[inner] != root]
    step = np.asarray(agree_m[parent[inner], inner]).ravel() if len(inner) else np.zeros(0)
    step_of = np.ones(n_nodes + 1)
    step_of[inner] = step
    for i in inner:  # parents come first in breadth-first order (one step per tile component, not per point)
        flip[i] = flip[parent[i]] * step_of[i]
    return flip
