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

from stoneline.method import normals as _normals
from stoneline.method import rays as _rays
from stoneline.method.normals import SEED_DIRECTIONS, SEED_POINTS

#: Points within this many radii either side of a core border vote on orientation.
ORIENTATION_BAND = 2.0


@dataclass(frozen=True)
class OrientationPart:
    """What one piece tells about its orientation.

    ``components``: the piece's components; ``seeds``: per row, (component,
    direction, height along it, +1 or -1 as the normal faces it or the
    viewpoint, 0 square to it) of each component's SEED_POINTS owned points highest along
    each of the SEED_DIRECTIONS; ``ids``, ``core``,
    ``comp``, ``normals``: the band records (input row, owned, component,
    float32 normal) of the points near the core's border; ``rays``:
    component -> (sum, count) of its side votes.
    """

    components: int
    seeds: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    core: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    comp: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    rays: dict = field(default_factory=dict)
    facing: dict = field(default_factory=dict)


def component_facing(face: np.ndarray, comp: np.ndarray, mask: np.ndarray) -> dict:
    """Per component (``comp`` >= 0, rows of ``mask``): (sum of ``face``, sum of its magnitudes)."""
    use = mask & (comp >= 0)
    c = comp[use]
    if not len(c):
        return {}
    top = int(c.max()) + 1
    total = np.bincount(c, weights=face[use], minlength=top)
    absolute = np.bincount(c, weights=np.abs(face[use]), minlength=top)
    return {int(k): (float(total[k]), float(absolute[k])) for k in np.flatnonzero(absolute)}


def orientation_part(xyz, normals, comp, core, ids, lo, hi, radius: float,
                     viewpoint=None) -> OrientationPart:
    """The :class:`OrientationPart` of a tile with core box ``[lo, hi]`` (local coordinates)."""
    owned = np.where(core & (comp >= 0), comp, -1).astype(np.int64)
    n_comp = int(comp.max()) + 1 if len(comp) else 0
    first, rows = _normals.extreme_rows(np.ascontiguousarray(xyz, dtype=np.float64), owned, n_comp, SEED_POINTS)
    slot_comp = np.repeat(np.arange(n_comp), np.diff(first))
    seeds = []
    for dd, u in enumerate(SEED_DIRECTIONS):
        r = rows[dd]
        toward = u if viewpoint is None else np.asarray(viewpoint, dtype=np.float64) - xyz[r]
        f = np.sign(np.einsum("ij,ij->i", normals[r], np.broadcast_to(toward, (len(r), 3))))
        seeds.append(np.c_[slot_comp, np.full(len(r), dd), xyz[r] @ u, f])
    seeds = np.concatenate(seeds) if seeds else np.zeros((0, 4))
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
    """The flips of a cloud oriented as one piece: its components whose ray votes say they face inward.

    A component whose summed facing is decisive keeps it (the spanning tree
    gave it that sign); ``report`` (a dict) receives how many components
    faced so, and how many the votes decided and turned.
    """
    flips, decided = {}, 0
    faced = {c for c, v in part.facing.items() if _normals.facing_decisive(*v) != 0}
    for c, (total, count) in sorted(part.rays.items()):
        if c in faced:
            continue
        side = _rays.decisive(total, count)
        decided += side != 0
        if side < 0:
            flips[c] = -1.0
    if report is not None:
        report.update(faced=len(faced), decided=decided, turned=len(flips))
    return [flips]


def solve_orientation(parts: list, report: dict | None = None) -> tuple[list, int]:
    """Flip (+1/-1) per tile component so that orientations agree across tiles.

    A point read by two tiles (owned by one, in the other's halo) votes on
    whether their components agree.  Components linked by votes form the
    cloud's components; the flips spread along a maximum-agreement spanning
    tree from each one's highest point, and, as untiled, a component whose
    summed facing (:func:`~stoneline.method.normals.facing_decisive`) or,
    where that does not decide, whose extreme points along the
    SEED_DIRECTIONS (each tile's SEED_POINTS, merged) mostly face inward
    (:func:`~stoneline.method.normals.seed_sign`) is turned over.

    Then, as untiled, a component whose ray votes (:mod:`~stoneline.method.rays`,
    summed over its tile components as the flips turn them) are decisive is
    turned to face the way they say, unless its facing decided it;
    ``report`` (a dict) receives how many components the facing decided,
    and how many the votes decided and turned.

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
    best, vote = _cloud_seeds(parts, base, label, n_nodes)
    flip = _spread(mst, ea, eb, np.where(votes >= 0, 1.0, -1.0), best, n_nodes)
    lab = label[:n_nodes]
    f_total, f_abs = _summed(parts, base, flip, lab, "facing")
    # as untiled: the summed facing where it decides, else the extreme points' votes
    seed_vote = np.zeros((int(lab.max()) + 1, len(SEED_DIRECTIONS)))
    np.add.at(seed_vote, lab, vote * flip[:n_nodes, None])
    faced = 0
    for k in best:
        side = _normals.facing_decisive(f_total[k], f_abs[k])
        faced += side != 0
        if (side < 0) if side != 0 else (_normals.seed_sign(seed_vote[k]) < 0):
            flip[:n_nodes][lab == k] *= -1.0
    decided = turned = 0
    ray_total, ray_count = _summed(parts, base, flip, lab, "rays")
    for k in np.flatnonzero(ray_count):
        if _normals.facing_decisive(f_total[k], f_abs[k]) != 0:
            continue
        side = _rays.decisive(int(round(ray_total[k])), int(ray_count[k]))
        decided += side != 0
        if side < 0:
            flip[:n_nodes][lab == k] *= -1.0
            turned += 1
    if report is not None:
        report.update(faced=faced, decided=decided, turned=turned)
    out = []
    for t in range(len(parts)):
        top = (base[t + 1] if t + 1 < len(base) else n_nodes) - base[t]
        out.append({c: float(flip[base[t] + c]) for c in range(top)})
    return out, len(best)


def _summed(parts: list, base: list, flip: np.ndarray, lab: np.ndarray, attr: str):
    """Per cloud component (``lab`` per node): the parts' ``attr`` pairs (a sum, turned as the flips turn
    its tile component; a count or magnitude) summed."""
    signed, magnitude = np.zeros(len(lab)), np.zeros(len(lab))
    for t, s in enumerate(parts):
        for c, (v, m) in getattr(s, attr).items():
            signed[base[t] + c] += v * flip[base[t] + c]
            magnitude[base[t] + c] += m
    top = int(lab.max()) + 1
    return np.bincount(lab, signed, top), np.bincount(lab, magnitude, top)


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


def _cloud_seeds(parts: list, base: list, label: np.ndarray, n_nodes: int) -> tuple[dict, np.ndarray]:
    """Per cloud component, its seed: (height, node, facing) of its point highest along the first of the
    SEED_DIRECTIONS; and per node and direction, the votes of its points among the cloud component's
    SEED_POINTS highest along it (as the node's normals face now)."""
    rows = [np.c_[label[base[t] + s.seeds[:, 0].astype(np.int64)], base[t] + s.seeds[:, 0], s.seeds[:, 1:]]
            for t, s in enumerate(parts) if len(s.seeds)]
    vote = np.zeros((n_nodes, len(SEED_DIRECTIONS)))
    if not rows:
        return {}, vote
    cand = np.concatenate(rows)  # cloud component, node, direction, height, facing; in tile order
    order = np.lexsort((-cand[:, 3], cand[:, 2], cand[:, 0]))  # stable: equal heights keep the tile order
    cand = cand[order]
    key = cand[:, 0] * len(SEED_DIRECTIONS) + cand[:, 2]
    start = np.r_[0, np.flatnonzero(np.diff(key)) + 1]
    rank = np.arange(len(cand)) - np.repeat(start, np.diff(np.r_[start, len(cand)]))
    top = cand[rank < SEED_POINTS]
    np.add.at(vote, (top[:, 1].astype(np.int64), top[:, 2].astype(np.int64)), top[:, 4])
    firsts = cand[start][cand[start][:, 2] == 0]
    best = {int(c[0]): (float(c[3]), int(c[1]), float(c[4])) for c in firsts}
    return best, vote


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
