"""Spatial tiles: the plan, the per-tile passes, and stitching the tiles back together.

A cloud too large for one pass (or spread over a cluster) is split into
axis-aligned tiles.  Each tile owns the points in its core box and also
reads a *halo*: every point within ``halo`` of the core.  The halo is wide
enough (see :func:`halo_width`) that every neighbourhood, score and
refinement of an owned point sees exactly the points it sees untiled.

The method has four cloud-wide quantities; the tiles compute them in
passes, each returning only small mergeable summaries:

1. :func:`pass_geometry`: neighbourhoods, normals oriented inside the
   tile, roughness terms.  Summaries: the sums behind mu_r and the mean
   spacing, and the normals of the points near the core's border, from
   which :func:`solve_orientation` makes the orientation consistent across
   tiles (the untiled run grows one spanning tree over the whole cloud).
2. :func:`pass_score`: the score with the global weight scales and the
   angle gaps.  Summary: the statistics of |s| (:func:`score_histogram`),
   giving the global threshold.
3. :func:`pass_lines`: labels, refinement, sparse points and curve growing;
   the lines are cut to the core box (:func:`clip_polyline`) and then
   joined across tile borders by :func:`stitch`.

Every pass reads its tile again through the ``read`` callable it is given:
nothing but summaries and the per-tile state goes back and forth.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.method import neighbors, normals
from stoneline.method.curves import Polyline

#: Cells of the planning grid along the cloud's longest side.
PLAN_CELLS = 128
#: Bins of the log-|s| histogram of :func:`score_histogram`, and its range.
HIST_BINS = 1 << 18
HIST_RANGE = (-40.0, 10.0)  # log2 |s|
#: Points within this many radii either side of a core border vote on orientation.
ORIENTATION_BAND = 2.0


# ---------------------------------------------------------------- the plan


@dataclass(frozen=True)
class Tile:
    """One tile: its core box ``[lo, hi)`` (local coordinates) and how many points it owns."""

    index: int
    lo: np.ndarray
    hi: np.ndarray
    count: int

    def in_box(self, xyz: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Rows of ``xyz`` inside the core box grown by ``margin``."""
        return np.all((xyz >= self.lo - margin) & (xyz <= self.hi + margin), axis=1)


@dataclass(frozen=True)
class TilePlan:
    """Tiles over a planning grid: every grid cell belongs to one tile.

    Attributes
    ----------
    origin : (3,) float ndarray
        Lower corner of the grid (local coordinates).
    cell : float
        Edge of a (cubic) grid cell.
    dims : (3,) int ndarray
    owner : (prod(dims),) int32 ndarray
        Tile of each cell (-1 where no tile covers it; empty cells).
    tiles : list of Tile
    halo : float
    """

    origin: np.ndarray
    cell: float
    dims: np.ndarray
    owner: np.ndarray
    tiles: list
    halo: float

    def cell_of(self, xyz: np.ndarray) -> np.ndarray:
        """Flat grid cell of each point (points outside are clipped to the border cells)."""
        c = np.floor((xyz - self.origin) / self.cell)
        c = np.clip(c, 0, self.dims - 1).astype(np.int64)
        return np.ravel_multi_index(c.T, self.dims)

    def owner_of(self, xyz: np.ndarray) -> np.ndarray:
        """Tile index owning each point."""
        return self.owner[self.cell_of(xyz)]


def planning_grid(lo: np.ndarray, hi: np.ndarray, cells: int = PLAN_CELLS):
    """(origin, cell, dims) of a grid of cubic cells with ``cells`` along the longest side."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    span = float(np.max(hi - lo))
    if not (np.isfinite(span) and span > 0):
        raise InvalidInputError("the cloud has no extent to split into tiles")
    cell = span / cells * (1.0 + 1e-9)
    dims = np.maximum(np.ceil((hi - lo) / cell).astype(np.int64), 1)
    return lo.copy(), cell, dims


def plan_tiles(counts: np.ndarray, origin, cell: float, halo: float, *, n_tiles: int | None = None,
               max_points: int | None = None, keep_empty: bool = False) -> TilePlan:
    """Split the planning grid into boxes by repeated median cuts of the fullest box.

    Parameters
    ----------
    counts : (nx, ny, nz) int ndarray
        Points per planning cell.
    origin, cell
        The grid (:func:`planning_grid`).
    halo : float
    n_tiles : int, optional
        Make this many tiles (fewer if the grid cannot be cut further).
    max_points : int, optional
        Cut until no tile owns more (``n_tiles`` or ``max_points`` is required).
    keep_empty : bool, default=False
        Keep boxes with a zero count (when the counts are estimated from a
        sample, so that every cell still has an owner).

    Returns
    -------
    TilePlan
        Tiles in a fixed order (by their lower corner); empty boxes dropped.
    """
    counts = np.asarray(counts, dtype=np.int64)
    if (n_tiles is None) == (max_points is None):
        raise InvalidParameterError("plan_tiles: give n_tiles or max_points")
    if n_tiles is not None and n_tiles < 1:
        raise InvalidParameterError(f"--tiles must be >= 1, got {n_tiles}")
    if max_points is not None and max_points < 1:
        raise InvalidParameterError(f"plan_tiles: max_points must be >= 1, got {max_points}")
    dims = np.array(counts.shape)
    # prefix sums give any box's count in O(1)
    P = np.zeros(tuple(dims + 1), dtype=np.int64)
    P[1:, 1:, 1:] = counts.cumsum(0).cumsum(1).cumsum(2)

    def total(a, b):
        (x0, y0, z0), (x1, y1, z1) = a, b
        return int(P[x1, y1, z1] - P[x0, y1, z1] - P[x1, y0, z1] - P[x1, y1, z0]
                   + P[x0, y0, z1] + P[x0, y1, z0] + P[x1, y0, z0] - P[x0, y0, z0])

    boxes = [(-total((0, 0, 0), tuple(dims)), 0, (0, 0, 0), tuple(int(d) for d in dims))]
    done = []
    serial = 1

    def want_more():
        if n_tiles is not None:
            return len(boxes) + len(done) < n_tiles
        return True

    while boxes and want_more():
        neg, _, a, b = heapq.heappop(boxes)
        c = -neg
        if max_points is not None and c <= max_points:
            done.append((a, b, c))
            continue
        size = np.subtract(b, a)
        cut = None
        for axis in np.argsort(-size, kind="stable"):  # longest side first
            if size[axis] < 2:
                continue
            # the cut nearest the median along this axis
            sums = np.array([total(a, tuple(b[:axis]) + (a[axis] + k,) + tuple(b[axis + 1:]))
                             for k in range(1, size[axis])])
            k = int(np.argmin(np.abs(sums - c / 2.0))) + 1
            cut = (axis, a[axis] + k)
            break
        if cut is None:  # a single cell: cannot be cut
            done.append((a, b, c))
            continue
        axis, at = cut
        b1 = tuple(at if i == axis else b[i] for i in range(3))
        a2 = tuple(at if i == axis else a[i] for i in range(3))
        for lo_, hi_ in ((a, b1), (a2, b)):
            heapq.heappush(boxes, (-total(lo_, hi_), serial, lo_, hi_))
            serial += 1
    done.extend((a, b, -neg) for neg, _, a, b in boxes)
    done = sorted((d for d in done if d[2] > 0 or keep_empty), key=lambda d: (d[0], d[1]))
    origin = np.asarray(origin, dtype=np.float64)
    owner = np.full(tuple(dims), -1, dtype=np.int32)
    tiles = []
    for t, (a, b, c) in enumerate(done):
        owner[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = t
        tiles.append(Tile(index=t, lo=origin + np.array(a) * cell, hi=origin + np.array(b) * cell, count=int(c)))
    return TilePlan(origin=origin, cell=float(cell), dims=dims, owner=owner.ravel(), tiles=tiles, halo=float(halo))


def halo_width(radius: float, refine_radius: float = 2.0, growth: float | None = None) -> float:
    """Halo that keeps every owned point's result as untiled.

    Score of a point: its neighbours' roughness, so 2 r.  Refinement: a
    point moves with its neighbours within r'_1, r'_1/2, ... (at most
    2 r'_1 in all), and their labels need the 2 r above.  Curve growing
    and the cut at the border: a few growth radii more (``growth``,
    default 3 r).
    """
    return float(2.0 * radius + 2.0 * refine_radius * radius + (3.0 * radius if growth is None else growth))


# ---------------------------------------------------------------- per-tile passes


@dataclass
class TilePoints:
    """The points a tile reads: local coordinates, file row of each, whether the tile owns it."""

    xyz: np.ndarray
    ids: np.ndarray
    core: np.ndarray
    colors: np.ndarray | None = None


def prepare(tp: TilePoints, radius: float, params):
    """Sort a tile's points spatially, merge exact duplicates (first file row kept), one neighbour pass.

    Returns the prepared points, the neighbourhoods, the nearest-distinct and
    4th-neighbour distances, and the merged owned copies as (their ids,
    the id of the copy kept).
    """
    from stoneline.method.pipeline import _kept_copies, neighbour_pass

    order = neighbors.spatial_order(tp.xyz)
    tp = _take(tp, order)
    nbh, nn, local = neighbour_pass(tp.xyz, radius, params)
    copies = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if nbh.dist.shape[1] > 1 and np.any(nbh.dist[:, 1] == 0):
        # the first copy by file row is kept, as untiled
        rep = _kept_copies(tp.xyz, tp.ids, nbh.dist[:, 1] == 0)
        gone = (rep != np.arange(len(rep))) & tp.core
        copies = (tp.ids[gone], tp.ids[rep[gone]])
        tp = _take(tp, np.flatnonzero(rep == np.arange(len(rep))))
        nbh, nn, local = neighbour_pass(tp.xyz, radius, params)
    return tp, nbh, nn, local, copies


def _take(tp: TilePoints, rows) -> TilePoints:
    return TilePoints(xyz=np.ascontiguousarray(tp.xyz[rows]), ids=tp.ids[rows], core=tp.core[rows],
                      colors=None if tp.colors is None else tp.colors[rows])


def _distance_outside(xyz, lo, hi):
    """Distance of each point to the box (0 inside)."""
    d = np.maximum(np.maximum(lo - xyz, xyz - hi), 0.0)
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def _distance_inside(xyz, lo, hi):
    """Distance of each point inside the box to its border."""
    return np.minimum(xyz - lo, hi - xyz).min(axis=1)


def pass_geometry(tp: TilePoints, tile: Tile, radius: float, params, viewpoint=None):
    """Pass 1: neighbourhoods, normals oriented within the tile, roughness terms.

    Returns
    -------
    state : dict
        ``ids``, ``normals``, ``components``, ``terms``: what pass 2 needs.
    summary : dict
        Sums over the owned points (roughness terms, spacing, neighbour
        counts, truncated neighbourhoods, merged duplicates, undefined
        normals), per component its highest owned point, and the band
        records for :func:`solve_orientation`.
    """
    from stoneline.method.pipeline import roughness_terms, unoriented_normals

    read = len(tp.ids)
    if read == 0:  # a box planned from a sample can turn out empty
        none = np.zeros(0, np.int64)
        return ({"ids": none, "normals": np.zeros((0, 3)), "components": np.zeros(0, np.int32), "terms": {}},
                {"owned": 0, "read": 0, "copies": (none, none), "terms": {}, "nn": (0.0, 0), "neighbors": 0,
                 "truncated": 0, "undefined": 0, "seeds": {}, "components": 0,
                 "band": {"ids": none, "core": np.zeros(0, bool), "comp": np.zeros(0, np.int32),
                          "normals": np.zeros((0, 3), np.float32)}})
    tp, nbh, nn, _, copies = prepare(tp, radius, params)
    core = tp.core
    nrm, centroids = unoriented_normals(tp.xyz, nbh, params)
    d = np.asarray(params.toward, dtype=np.float64)
    d = d / np.linalg.norm(d)
    nrm, _, comp = normals.orient_normals(tp.xyz, nrm, nbh.idx, direction=d, viewpoint=viewpoint,
                                          return_components=True)
    terms = roughness_terms(tp.xyz, nrm, centroids, nbh, params)
    del centroids
    summary = {
        "owned": int(np.count_nonzero(core)), "read": read, "copies": copies,
        "terms": {k: (float(np.nansum(v[core])), int(np.count_nonzero(np.isfinite(v[core])))) for k, v in terms.items()},
        "nn": (float(np.nansum(nn[core])), int(np.count_nonzero(np.isfinite(nn[core])))),
        "neighbors": int(nbh.counts[core].sum()),
        "truncated": int(np.count_nonzero(core & (nbh.dist[:, -1] < radius))) if nbh.idx.shape[1] == params.width else 0,
        "undefined": int(np.count_nonzero(core & ~np.isfinite(nrm[:, 0]))),
    }
    # per component: the owned point highest along the seed direction, and how its normal faces
    ok = core & (comp >= 0)
    height = tp.xyz @ d
    seeds = {}
    if ok.any():
        rows = np.flatnonzero(ok)
        order = np.lexsort((height[rows], comp[rows]))
        rows = rows[order]
        last = np.r_[np.flatnonzero(np.diff(comp[rows])), len(rows) - 1]
        for i in rows[last]:
            toward = d if viewpoint is None else np.asarray(viewpoint, dtype=np.float64) - tp.xyz[i]
            seeds[int(comp[i])] = (float(height[i]), float(nrm[i] @ toward))
    summary["seeds"] = seeds
    summary["components"] = int(comp.max()) + 1 if len(comp) else 0
    # band: owned points near the core's border and read points just outside it, with complete neighbourhoods
    band = ORIENTATION_BAND * radius
    inside = core & (_distance_inside(tp.xyz, tile.lo, tile.hi) <= band)
    outside = ~core & (_distance_outside(tp.xyz, tile.lo, tile.hi) <= band)
    sel = (inside | outside) & (comp >= 0)
    summary["band"] = {"ids": tp.ids[sel], "core": core[sel], "comp": comp[sel],
                       "normals": nrm[sel].astype(np.float32)}
    state = {"ids": tp.ids, "normals": nrm, "components": comp, "terms": terms}
    return state, summary


def solve_orientation(summaries: list) -> tuple[list, int]:
    """Flip (+1/-1) per tile component so that orientations agree across tiles.

    A point read by two tiles (owned by one, in the other's halo) votes on
    whether their components agree.  Components linked by votes form the
    cloud's components; each is seeded, as untiled, at its highest point,
    whose normal must face the seed direction, and the flips spread along
    a maximum-agreement spanning tree.

    Returns
    -------
    flips : list of dict
        Per tile, component -> +1 or -1.
    n_components : int
        Components of the whole cloud.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

    # node numbering: tile-major, component-minor
    base, n_nodes = [], 0
    for s in summaries:
        base.append(n_nodes)
        n_nodes += s["components"]
    if n_nodes == 0:
        return [{} for _ in summaries], 0
    ids = np.concatenate([s["band"]["ids"] for s in summaries])
    node = np.concatenate([base[t] + s["band"]["comp"].astype(np.int64) for t, s in enumerate(summaries)])
    core = np.concatenate([s["band"]["core"] for s in summaries])
    nrm = np.concatenate([s["band"]["normals"] for s in summaries]).astype(np.float64)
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
    ea, eb, votes = ea[keep], eb[keep], votes[keep]
    agree = np.where(votes >= 0, 1.0, -1.0)
    # strongest agreement first: a minimum spanning tree on 1 / (1 + |votes|)
    g = coo_matrix((1.0 / (1.0 + np.abs(votes)), (ea, eb)), shape=(n_nodes, n_nodes)).tocsr()
    mst = minimum_spanning_tree(g)
    mst = mst + mst.T
    n_comp, label = connected_components(mst, directed=False)
    # seed per cloud component: the highest owned point of its nodes
    best = {}
    for t, s in enumerate(summaries):
        for c, (height, facing) in s["seeds"].items():
            k = int(label[base[t] + c])
            if k not in best or height > best[k][0]:
                best[k] = (height, base[t] + c, facing)
    # one breadth-first pass from a virtual root above every seed; a node's flip is its parent's
    # times their agreement, a seed's is how its highest point faces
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
    for i in inner:  # parents come first in breadth-first order
        flip[i] = flip[parent[i]] * step_of[i]
    used_components = len(best)
    out = []
    for t, s in enumerate(summaries):
        top = (base[t + 1] if t + 1 < len(base) else n_nodes) - base[t]
        out.append({c: float(flip[base[t] + c]) for c in range(top)})
    return out, used_components


def pass_score(tp: TilePoints, tile: Tile, radius: float, params, state: dict, flips: dict, scales: dict):
    """Pass 2: the score with the global weight scales, and the angle gaps.

    Returns the state for pass 3 (``ids``, ``normals``, ``score``,
    ``depth``, ``gap``, ``local``) and the |s| statistics of the owned
    points with whether the score is a length.
    """
    from stoneline.method import boundary
    from stoneline.method.pipeline import feature_score

    if len(tp.ids) == 0:
        return ({"ids": tp.ids, "normals": np.zeros((0, 3)), "score": np.zeros(0), "depth": None, "gap": np.zeros(0),
                 "local": np.zeros(0, np.float32)},
                {"hist": score_histogram(np.zeros(0)), "is_length": None, "score_units": None})
    tp, nbh, _, local, _ = prepare(tp, radius, params)
    if not np.array_equal(tp.ids, state["ids"]):
        raise InvalidInputError(f"tile {tile.index}: the input changed between passes")
    comp = state["components"]
    sign = np.ones(len(comp))
    lut = np.ones(int(comp.max()) + 1 if len(comp) else 0)
    for c, f in flips.items():
        lut[c] = f
    sign[comp >= 0] = lut[comp[comp >= 0]]
    nrm = state["normals"] * sign[:, None]
    info: dict = {}
    score, is_length, depth = feature_score(tp.xyz, nrm, nbh, state["terms"], scales, params, info)
    gap = boundary.max_angle_gap(tp.xyz, nrm, nbh.idx, nbh.counts_reach)
    summary = {"hist": score_histogram(score[tp.core]), "is_length": bool(is_length),
               "score_units": info.get("score_units")}
    new_state = {"ids": tp.ids, "normals": nrm, "score": score, "depth": depth, "gap": gap,
                 "local": local.astype(np.float32)}
    return new_state, summary


def score_histogram(score: np.ndarray) -> dict:
    """Mergeable |s| statistics: count, sum, sum of squares, and a fine log2 histogram for percentiles."""
    D = np.abs(score[np.isfinite(score)])
    pos = D[D > 0]
    lo, hi = HIST_RANGE
    b = np.clip(((np.log2(pos) - lo) / (hi - lo) * HIST_BINS).astype(np.int64), 0, HIST_BINS - 1)
    hist = np.bincount(b, minlength=HIST_BINS)
    return {"count": int(len(D)), "zeros": int(len(D) - len(pos)), "sum": float(D.sum()),
            "sumsq": float(np.dot(D, D)), "hist": hist.astype(np.int64)}


def merge_histograms(parts: list) -> dict:
    """Sum of :func:`score_histogram` results."""
    out = {"count": 0, "zeros": 0, "sum": 0.0, "sumsq": 0.0, "hist": np.zeros(HIST_BINS, dtype=np.int64)}
    for p in parts:
        for k in ("count", "zeros", "sum", "sumsq"):
            out[k] += p[k]
        out["hist"] += p["hist"]
    return out


def histogram_percentile(h: dict, percentile: float) -> float:
    """The ``percentile`` of |s| from a merged histogram (to 1 part in 2^13 of the value)."""
    n = h["count"]
    if not n:
        return float("nan")
    rank = percentile / 100.0 * (n - 1)  # numpy's linear rule, on the sorted values
    if rank < h["zeros"]:
        return 0.0
    cum = h["zeros"] + np.cumsum(h["hist"])
    k = int(np.searchsorted(cum, rank, side="right"))
    k = min(k, HIST_BINS - 1)
    before = cum[k - 1] if k > 0 else h["zeros"]
    frac = (rank - before + 0.5) / max(h["hist"][k], 1)
    lo, hi = HIST_RANGE
    return float(2.0 ** (lo + (k + min(max(frac, 0.0), 1.0)) * (hi - lo) / HIST_BINS))


def pass_lines(tp: TilePoints, tile: Tile, radius: float, spacing: float, xi: float, dparams, lparams,
               state: dict, draw_rate: float = 1.0, seed: int = 0):
    """Pass 3: labels, refinement, sparse points, curve growing; lines cut to the core box.

    Returns
    -------
    dict
        ``lines``: list of (Polyline, cut_start, cut_end) inside the core;
        ``ids``, ``labels``, ``score``, ``normals``: the owned points' results;
        ``draw``: a ``draw_rate`` sample of the owned points (``xyz``, ``local``,
        ``labels``, ``normals``, ``colors``) for the drawing's depth buffers;
        ``info``: counts of the line stages.
    """
    from stoneline.method.pipeline import final_labels, grow_lines, refined_points, sparse_points

    if len(tp.ids) == 0:
        return {"lines": [], "ids": tp.ids, "labels": np.zeros(0, np.uint8), "score": np.zeros(0, np.float32),
                "normals": np.zeros((0, 3), np.float32), "info": {"refine_truncated": 0, "sparse": {}},
                "draw": {"xyz": np.zeros((0, 3)), "local": np.zeros(0, np.float32), "labels": np.zeros(0, np.uint8),
                         "normals": np.zeros((0, 3), np.float32), "colors": tp.colors}}

    # the rows of pass 2, in its order (a tile is read in file order: ids ascend)
    rows = np.minimum(np.searchsorted(tp.ids, state["ids"]), max(len(tp.ids) - 1, 0))
    tp = _take(tp, rows)
    if not np.array_equal(tp.ids, state["ids"]):
        raise InvalidInputError(f"tile {tile.index}: the input changed between passes")
    labels = final_labels(state["score"], state["depth"], state["gap"], xi, radius, dparams)
    info: dict = {}
    refined = refined_points(tp.xyz, labels, radius, lparams, info)
    sparse = sparse_points(refined, labels, spacing, lparams, info)
    lines = grow_lines(sparse, spacing, lparams, info)
    cut = []
    for pl in lines:
        cut.extend(clip_polyline(pl, tile.lo, tile.hi))
    core = tp.core
    out = {"lines": cut, "ids": tp.ids[core], "labels": labels[core],
           "score": state["score"][core].astype(np.float32), "normals": state["normals"][core].astype(np.float32),
           "info": {"refine_truncated": info.get("refine_truncated", 0),
                    "sparse": {k: int(np.count_nonzero(tile.in_box(v))) for k, v in sparse.items()}}}
    rows = np.flatnonzero(core)
    if draw_rate < 1.0:
        rows = rows[row_sample(tp.ids[rows], draw_rate, seed)]
    out["draw"] = {"xyz": tp.xyz[rows], "local": state["local"][rows], "labels": labels[rows],
                   "normals": state["normals"][rows].astype(np.float32),
                   "colors": None if tp.colors is None else tp.colors[rows]}
    return out


def row_sample(rows: np.ndarray, rate: float, seed: int = 0) -> np.ndarray:
    """Whether each file row is in a uniform sample of ``rate``: a hash of the row number.

    The same row is chosen whatever tile or chunk reads it, and the choice
    is independent of any random stream the data itself was made with (a
    sampler seeded like a generator of the file picks a spatial strip).
    """
    x = np.asarray(rows, dtype=np.uint64) + np.uint64(0x9E3779B97F4A7C15) * np.uint64(seed + 1)
    with np.errstate(over="ignore"):  # splitmix64
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        x = x ^ (x >> np.uint64(31))
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53) < rate


# ---------------------------------------------------------------- lines across borders


def clip_polyline(pl: Polyline, lo: np.ndarray, hi: np.ndarray) -> list:
    """The pieces of a polyline inside the box ``[lo, hi]``, cut exactly on the box's faces.

    Returns a list of ``(Polyline, cut_start, cut_end)``: whether each end
    was made by a cut (and may continue in a neighbouring tile).
    """
    p = pl.points
    if pl.closed:
        p = np.vstack([p, p[:1]])
    inside = np.all((p >= lo) & (p <= hi), axis=1)
    if inside.all():
        return [(pl, False, False)]
    pieces = []
    cur: list = []
    start_cut = False
    for i in range(len(p)):
        if inside[i]:
            if not cur and i > 0:  # entering: the crossing point first
                cur.append(_crossing(p[i - 1], p[i], lo, hi))
                start_cut = True
            elif not cur:
                start_cut = False
            cur.append(p[i])
        elif cur:  # leaving
            cur.append(_crossing(p[i], p[i - 1], lo, hi))
            pieces.append((np.array(cur), start_cut, True))
            cur = []
    if cur:
        pieces.append((np.array(cur), start_cut, False))
    if pl.closed and len(pieces) > 1 and inside[0] and not pieces[0][1]:
        # a loop cut open: its first and last pieces are one
        first, last = pieces[0], pieces[-1]
        pieces = [(np.vstack([last[0], first[0][1:]]), last[1], first[2])] + pieces[1:-1]
    out = []
    for pts, a, b in pieces:
        if len(pts) >= 2 and np.ptp(pts, axis=0).max() > 0:
            out.append((Polyline(pts, pl.kind, False), a, b))
    return out


def _crossing(outside_pt, inside_pt, lo, hi):
    """The point where the segment from an inside point to an outside point leaves the box."""
    d = outside_pt - inside_pt
    t = 1.0
    for ax in range(3):
        if d[ax] > 0 and outside_pt[ax] > hi[ax]:
            t = min(t, (hi[ax] - inside_pt[ax]) / d[ax])
        elif d[ax] < 0 and outside_pt[ax] < lo[ax]:
            t = min(t, (lo[ax] - inside_pt[ax]) / d[ax])
    return inside_pt + max(t, 0.0) * d


def stitch(pieces: list, tol: float) -> list:
    """Join cut ends of lines from neighbouring tiles into whole lines.

    Parameters
    ----------
    pieces : list of (tile, Polyline, cut_start, cut_end)
    tol : float
        Cut ends of the same kind, from different tiles, closer than this
        are the two sides of one cut (mutual nearest ends are joined).

    Returns
    -------
    list of Polyline
        Joined lines; a chain of pieces that comes back to itself is closed.
    """
    from scipy.spatial import cKDTree

    n = len(pieces)
    if n == 0:
        return []
    # end e = 2 * piece + (0 start, 1 end)
    ends, end_pts, end_tile, end_kind = [], [], [], []
    for i, (t, pl, a, b) in enumerate(pieces):
        for side, flag in ((0, a), (1, b)):
            if flag:
                ends.append(2 * i + side)
                end_pts.append(pl.points[0] if side == 0 else pl.points[-1])
                end_tile.append(t)
                end_kind.append(pl.kind)
    partner = np.full(2 * n, -1, dtype=np.int64)
    if ends:
        ends = np.array(ends)
        end_pts = np.array(end_pts)
        end_tile = np.array(end_tile)
        end_kind = np.array(end_kind)
        tree = cKDTree(end_pts)
        k = min(8, len(ends))
        dist, nb = tree.query(end_pts, k=k, distance_upper_bound=tol)
        if k == 1:
            dist, nb = dist[:, None], nb[:, None]
        best = np.full(len(ends), -1)
        for e in range(len(ends)):
            for d, j in zip(dist[e], nb[e]):
                if j >= len(ends) or not np.isfinite(d):
                    break
                if end_tile[j] != end_tile[e] and end_kind[j] == end_kind[e]:
                    best[e] = j
                    break
        for e in range(len(ends)):
            j = best[e]
            if j >= 0 and best[j] == e:
                partner[ends[e]] = ends[j]
    out = []
    seen = np.zeros(n, dtype=bool)

    def walk(i, enter_side):
        """Follow pieces from piece i entered at enter_side; return the list of (piece, reversed)."""
        chain = []
        while True:
            seen[i] = True
            chain.append((i, enter_side == 1))
            exit_end = 2 * i + (1 - enter_side)
            nxt = partner[exit_end]
            if nxt < 0:
                return chain, False
            j, side = divmod(int(nxt), 2)
            if seen[j]:
                return chain, j == chain[0][0]
            i, enter_side = j, side

    def points_of(chain):
        parts = []
        for i, rev in chain:
            p = pieces[i][1].points
            parts.append(p[::-1] if rev else p)
        pts = parts[0]
        for q in parts[1:]:
            pts = np.vstack([pts, q[1:] if np.allclose(pts[-1], q[0]) else q])
        return pts

    for i in range(n):  # open chains: start at a piece with a free end
        if seen[i]:
            continue
        if partner[2 * i] < 0:
            chain, _ = walk(i, 0)
        elif partner[2 * i + 1] < 0:
            chain, _ = walk(i, 1)
        else:
            continue
        out.append(Polyline(points_of(chain), pieces[i][1].kind, False))
    for i in range(n):  # what is left are loops
        if seen[i]:
            continue
        chain, closed = walk(i, 0)
        pts = points_of(chain)
        if closed and len(pts) > 3 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]
        out.append(Polyline(pts, pieces[i][1].kind, bool(closed and len(pts) >= 3)))
    return out
