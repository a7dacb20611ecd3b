"""The method as one declared list of stages (docs/method.md), run by both runners.

Each :class:`Stage` names the per-point arrays it requires and provides,
the cloud-wide summaries it needs, the summaries its results feed, and its
reach: how far from a point the inputs it reads lie (the halo a tile needs
is the sum of the reaches).  A :class:`Summary` is computed in two steps,
like a dask reduction: ``part`` on the owned points of one piece of the
cloud, ``merge`` over the parts of all pieces.

The in-memory runner (:mod:`stoneline.method.run`) walks :data:`STAGES` on
one piece, the whole cloud; the tiled runner (:mod:`stoneline.tiling`) on
every tile, cutting the list into passes wherever a stage needs a summary
that the pass itself feeds.  Neither knows a stage by name.

Per-point state (the keys of the dict a stage reads and returns):

=============  ==============================================================
xyz, ids       local coordinates (n, 3) and input row of each point
core           (n,) bool: the piece owns the point (all, in memory)
colors         (n, 3) uint8 or None; input_normals (n, 3) or None
removed        input rows of the owned points removed as not the object (label 4)
radius         the neighbourhood radius r (a scalar); radius_scale: the noise rule's part in it
width          the width of the neighbour arrays (grown with the radius)
nbh            :class:`~stoneline.method.neighbors.Neighborhoods` (without the distances)
full           (n,) bool: every slot of the row is within r (farther neighbours may be missing)
nn, local      distance to the nearest distinct and to the 4th neighbour
copies         (gone, kept): input rows of merged duplicates and of their copy kept
normals        (n, 3) unit normals; components (n,) int32 or None; ray_votes: component -> votes on its side
centroids      neighbourhood centroids; terms: roughness terms (dict)
score, depth   signed score s_i; plain centroid depth of a unit-free score or None
is_length      whether the score is a length; score_units: "length"/"ratio"/None
boundary       (n,) bool: the boundary test passed (``boundary_test``: robust, or the angle criterion);
               boundary_band: and the band the boundary lines grow from; rim: the rims of thin parts (ridges)
labels, band   (n,) uint8: the labels, and the band the lines grow from
refined        points after refinement; sparse: kind -> sparse points
lines          polylines grown in the piece
=============  ==============================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from stoneline.errors import InvalidInputError
from stoneline.geometry.lines import Polyline
from stoneline.labels import BOUNDARY, LINE_KINDS, NONE, RIDGE, VALLEY
from stoneline.method import boundary, isolate, neighbors, normals, orientation, rays, threshold
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.score import wcp

#: The angle criterion looks this many radii far (docs/method.md step 7): 16 neighbours leave > 90 deg
#: gaps on ~30 % of randomly sampled interior points; the ~30 within 1.5 r on ~1 %.
BOUNDARY_REACH = 1.5


@dataclass(frozen=True)
class Piece:
    """The part of the cloud a run of the stages owns: the whole cloud, or a tile's core box [lo, hi]."""

    index: int = 0
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    plan: object = None

    @property
    def whole(self) -> bool:
        return self.lo is None

    def owns(self, xyz: np.ndarray) -> np.ndarray:
        """Rows of ``xyz`` this piece owns (all for the whole cloud; by the tile plan's cells otherwise)."""
        if self.whole:
            return np.ones(len(xyz), dtype=bool)
        return self.plan.owner_of(xyz) == self.index


@dataclass
class Context:
    """What a stage reads besides the per-point state.

    ``radius``: given (``--radius``, or fixed for all tiles) or None (the
    neighbours stage estimates it); ``offset``: added to the local
    coordinates gives the file's (for ``--crop``; None: zero); ``scale``: how the noise rule scaled a
    radius fixed for all tiles (None: not scaled); ``summaries``: the merged cloud-wide
    summaries so far, by name.
    """

    detect: DetectParams
    lines: LineParams
    piece: Piece = Piece()
    radius: float | None = None
    offset: np.ndarray | None = None
    scale: RadiusScale | None = None
    viewpoint: np.ndarray | None = None
    summaries: dict | None = None

    def summary(self, name: str):
        return self.summaries[name]


@dataclass(frozen=True)
class Summary:
    """A cloud-wide quantity: ``part(state, ctx)`` on one piece's owned points, ``merge(parts, ctx)`` over all.

    ``empty(ctx)`` is the part of a piece that holds no point (a tile planned
    from a sample can turn out empty): what ``merge`` adds as nothing.
    """

    name: str
    requires: tuple
    part: Callable
    merge: Callable
    empty: Callable


@dataclass(frozen=True)
class Stage:
    """One step of the method.

    ``run(state, ctx)`` returns the ``provides`` entries; ``needs`` are the
    merged summaries it reads; ``feeds`` the summaries made from its
    results; ``reach(ctx, r)`` how far from a point, beyond what the stages
    before it read, the inputs of its result lie; ``cloud``: it runs once,
    on merged summaries, not on every piece; ``params``: the fields of
    :class:`~stoneline.method.params.DetectParams` and
    :class:`~stoneline.method.params.LineParams` it (and its summaries)
    read, so a change of one of them reruns it and what follows.
    """

    name: str
    requires: tuple
    provides: tuple
    run: Callable
    needs: tuple = ()
    feeds: tuple = ()
    reach: Callable = None
    cloud: bool = False
    params: tuple = ()

    def reach_of(self, ctx: Context, radius: float) -> float:
        return 0.0 if self.reach is None else float(self.reach(ctx, radius))


def _take(state: dict, rows, keys=("xyz", "ids", "core", "colors", "input_normals")) -> dict:
    out = {}
    for k in keys:
        v = state.get(k)
        out[k] = None if v is None else (np.ascontiguousarray(v[rows]) if k == "xyz" else v[rows])
    return out


# ---------------------------------------------------------------- 0. the object alone


def isolating(ctx: Context) -> bool:
    """Whether the run removes what is not the object.

    "auto" is resolved by the caller ("off" for meshes); the voxels need the
    radius before any stage runs, which both runners fix (a context without
    one, as a caller may build to run the stages, isolates nothing).
    """
    return ctx.detect.isolate != "off" and ctx.radius is not None


def _cropped(xyz: np.ndarray, ctx: Context) -> np.ndarray:
    """The points outside ``--crop`` (none without a box)."""
    if ctx.detect.crop is None:
        return np.zeros(len(xyz), dtype=bool)
    return isolate.outside_box(xyz, ctx.detect.crop, ctx.offset)


def _voxel_part(state: dict, ctx: Context):
    if not isolating(ctx):
        return None
    own = state["core"] & ~_cropped(state["xyz"], ctx)
    return isolate.voxel_stats(state["xyz"][own], isolate.CELL * ctx.radius)


def _isolation_merge(parts: list, ctx: Context) -> isolate.Isolation:
    if not isolating(ctx):
        return isolate.decide(isolate.voxel_stats(np.zeros((0, 3)), 1.0), 1.0)
    cell = isolate.CELL * ctx.radius
    return isolate.decide(isolate.merge_stats(parts), cell)


ISOLATION = Summary("isolation", ("xyz", "core"), _voxel_part, _isolation_merge,
                    lambda ctx: isolate.voxel_stats(np.zeros((0, 3)), 1.0) if isolating(ctx) else None)


def _occupancy_part(state: dict, ctx: Context) -> np.ndarray:
    if ctx.radius is None or ctx.detect.use_normals or ctx.viewpoint is not None:
        return np.zeros(0, np.int64)
    own = state["core"] & ~_cropped(state["xyz"], ctx)
    return isolate.voxel_codes(state["xyz"][own], isolate.CELL * ctx.radius)


def _occupancy_merge(parts: list, ctx: Context) -> rays.Occupancy:
    """The cloud's occupied voxels (cell r), less those isolation removed: what the orientation's rays meet."""
    if ctx.radius is None:
        return rays.occupancy(np.zeros((0, 3), np.int64), 1.0)
    codes = np.unique(np.concatenate(parts)) if len(parts) > 1 else parts[0]
    iso = ctx.summaries.get("isolation")
    if iso is not None and iso.any and len(codes):
        gone = iso.codes[np.isin(iso.reason, (isolate.FLOATER, isolate.GROUND))]
        codes = codes[~np.isin(codes, gone)]
    return rays.occupancy(isolate.voxel_keys(codes), isolate.CELL * ctx.radius)


#: The occupied voxels of the whole cloud (after isolation) for the orientation's ray votes.
OCCUPANCY = Summary("occupancy", ("xyz", "core"), _occupancy_part, _occupancy_merge,
                    lambda ctx: np.zeros(0, np.int64))


def _removed_part(state: dict, ctx: Context) -> np.ndarray:
    return np.bincount(state["removed_reasons"], minlength=len(isolate.REASONS) + 1)


#: The owned points removed, by reason name.
REMOVED = Summary("removed", ("removed_reasons",), _removed_part,
                  lambda parts, ctx: {name: int(sum(p[code] for p in parts)) for code, name in isolate.REASONS.items()},
                  lambda ctx: np.zeros(len(isolate.REASONS) + 1, np.int64))


def first_copies(xyz: np.ndarray) -> np.ndarray:
    """Rows of the first copy of each distinct point (the points the automatic radius is measured on)."""
    order = np.lexsort(xyz.T[::-1])
    s = xyz[order]
    new = np.r_[True, np.any(s[1:] != s[:-1], axis=1)]
    return np.sort(order[new])


def _isolate(state: dict, ctx: Context) -> dict:
    """Drop the points that are not the object (the voxels :func:`~stoneline.method.isolate.decide` removed)."""
    reasons = isolate.point_reasons(state["xyz"], ctx.summary("isolation"))
    reasons[_cropped(state["xyz"], ctx)] = isolate.CROP
    gone = reasons > 0
    if ctx.piece.whole and np.count_nonzero(~gone) < 4:
        what = "--crop" if ctx.detect.crop is not None and (reasons == isolate.CROP).any() else "--isolate"
        raise InvalidInputError(f"{what} leaves {np.count_nonzero(~gone)} of {len(gone)} points; at least 4 are "
                                "needed" + (" (check the box's coordinates)" if what == "--crop" else
                                            " (try --isolate off)"))
    out = {"removed": state["ids"][gone & state["core"]],
           "removed_reasons": reasons[gone & state["core"]]}
    if gone.any():
        out.update(_take(state, np.flatnonzero(~gone)))
    return out


# ---------------------------------------------------------------- 1. neighbourhoods


@dataclass(frozen=True)
class RadiusScale:
    """The noise rule's part in the automatic radius: the noise nu measured at the radius of ``neighbors``, the scale.

    ``sigma``: the noise as a length (:func:`~stoneline.method.neighbors.noise_levels`), NaN if not measured.
    """

    noise: float
    factor: float
    sigma: float = float("nan")


def automatic_radius(points: np.ndarray, params: DetectParams, *, tree=None,
                     expected: float | None = None) -> tuple[float, RadiusScale]:
    """The radius of ``expected`` (default ``params.neighbors``) neighbours, grown by the noise rule.

    The noise is measured at that radius (:func:`~stoneline.method.neighbors.noise_levels`)
    and scales it by :func:`~stoneline.method.neighbors.noise_scale`; with no noise rule
    (``noise_tolerance`` None) it is still measured for the threshold's noise floor.  A
    sample of the cloud (``expected`` below ``neighbors``) measures the noise
    at its own, wider radius: nu is rescaled to the cloud's radius (the
    sample's curvature sag then counts a little more).
    """
    r = float(neighbors.estimate_radius(points, params.neighbors if expected is None else expected, tree=tree))
    if params.noise_tolerance is None and params.noise_floor <= 0:
        return r, RadiusScale(float("nan"), 1.0)
    if expected is None or expected >= params.neighbors:
        nu, sigma = neighbors.noise_levels(points, r, tree=tree)
    else:  # measured where the sample has ``neighbors`` neighbours:
        # sigma / r_cloud = (sigma / r_sample) r_sample / r_cloud
        widen = float(np.sqrt(params.neighbors / expected))
        nu, sigma = neighbors.noise_levels(points, r * widen, tree=tree)
        nu *= widen
    if params.noise_tolerance is None:  # no growth: the noise is measured for the threshold's floor alone
        return r, RadiusScale(float("nan"), 1.0, sigma)
    factor = neighbors.noise_scale(nu, params.noise_tolerance)
    return r * factor, RadiusScale(nu, factor, sigma)


def cloud_radius(points: np.ndarray, params: DetectParams) -> tuple[float, RadiusScale]:
    """:func:`automatic_radius` of a whole cloud, measured on the first copy of each point (copies are merged).

    The one radius both runners fix before the stages run; it depends on the
    set of points only (its sample is chosen by position), not on their order.
    """
    first = first_copies(points)
    if len(first) == 1:
        raise InvalidInputError("all points are identical: no extent to measure")
    return automatic_radius(points if len(first) == len(points) else points[first], params)


def neighbour_pass(points: np.ndarray, radius: float, params: DetectParams, *, tree=None, width: int | None = None):
    """The one neighbour search: Omega(p) within r, and out to BOUNDARY_REACH r.

    ``width``: of the neighbour arrays (default ``params.width``).  Returns
    the neighbourhoods, each point's distance to its nearest distinct
    neighbour (NaN if none) and to its 4th neighbour (NaN if none).
    """
    # no later stage reads the distances, only their row summaries: the grid search never holds them
    nbh = neighbors.radius_neighbors(points, radius, width or params.width, tree=tree, reach=BOUNDARY_REACH,
                                     distances=False)
    return nbh, nbh.nearest.astype(np.float64), nbh.fourth


def kept_copies(points: np.ndarray, rows: np.ndarray, dup: np.ndarray) -> np.ndarray:
    """For every point, the point kept of its exact copies: the one first in the input (smallest row).

    ``dup`` marks the points that have a copy (found by the neighbour
    search); only they are sorted.
    """
    rep = np.arange(len(points))
    D = np.flatnonzero(dup)
    if len(D):
        sub = points[D]
        o = np.lexsort((rows[D], sub[:, 2], sub[:, 1], sub[:, 0]))  # by coordinates, then input row
        srt = sub[o]
        new = np.r_[True, np.any(srt[1:] != srt[:-1], axis=1)]
        rep[D[o]] = D[o][new][np.cumsum(new) - 1]
    return rep


def _search(xyz, ctx: Context):
    radius, scale = ctx.radius, ctx.scale or RadiusScale(float("nan"), 1.0)
    if radius is None:  # a context built without one (both runners fix it before the stages)
        radius, scale = cloud_radius(xyz, ctx.detect)
    width = ctx.detect.width_at(scale.factor)
    return (radius, scale, width) + neighbour_pass(xyz, radius, ctx.detect, width=width)


def _neighbors(state: dict, ctx: Context) -> dict:
    """Spatial order, exact duplicates merged (the first input row kept), the neighbour search."""
    out = _take(state, neighbors.spatial_order(state["xyz"]))
    radius, scale, width, nbh, nn, local = _search(out["xyz"], ctx)
    gone = np.zeros(0, np.int64)
    kept = gone
    if np.any(nbh.duplicate):
        # exact duplicates: keep the first copy of each, and search again without the others
        rep = kept_copies(out["xyz"], out["ids"], nbh.duplicate)
        copy = (rep != np.arange(len(rep))) & out["core"]
        gone, kept = out["ids"][copy], out["ids"][rep[copy]]
        out = _take(out, np.flatnonzero(rep == np.arange(len(rep))))
        radius, scale, width, nbh, nn, local = _search(out["xyz"], ctx)
    out.update(radius=radius, radius_scale=scale, width=width, nbh=nbh, full=nbh.full, nn=nn,
               local=local, copies=(gone, kept))
    return out


@dataclass(frozen=True)
class NeighborCounts:
    """Sums over the owned points of the neighbour search."""

    owned: int
    read: int
    neighbors: int
    truncated: int
    gone: np.ndarray
    kept: np.ndarray

    @property
    def mean_neighbors(self) -> float:
        return self.neighbors / max(self.owned, 1)


def _neighbor_part(state: dict, ctx: Context) -> NeighborCounts:
    nbh, core = state["nbh"], state["core"]
    return NeighborCounts(
        owned=int(np.count_nonzero(core)), read=len(core), neighbors=int(nbh.counts[core].sum()),
        truncated=int(np.count_nonzero(core & state["full"])), gone=state["copies"][0], kept=state["copies"][1])


def _neighbor_merge(parts: list, ctx: Context) -> NeighborCounts:
    if len(parts) == 1:
        return parts[0]
    return NeighborCounts(
        owned=sum(p.owned for p in parts), read=sum(p.read for p in parts), neighbors=sum(p.neighbors for p in parts),
        truncated=sum(p.truncated for p in parts), gone=np.concatenate([p.gone for p in parts]),
        kept=np.concatenate([p.kept for p in parts]))


def _radius_merge(parts: list, ctx: Context) -> float:
    return float(parts[0]) if parts else float("nan")


def _spacing_part(state: dict, ctx: Context) -> tuple:
    nn = state["nn"][state["core"]]
    nn = nn[np.isfinite(nn)]
    return float(nn.sum()), len(nn)


def _spacing_merge(parts: list, ctx: Context) -> float:
    """d-bar: the mean distance of a point to its nearest distinct neighbour."""
    total, count = sum(p[0] for p in parts), sum(p[1] for p in parts)
    if not count:
        raise InvalidInputError(f"no point has a distinct neighbour within {BOUNDARY_REACH * ctx.summary('radius'):.6g}"
                                ": the cloud is one repeated point or far too sparse for this radius")
    return total / count


_NO_ROWS = np.zeros(0, np.int64)
NEIGHBOR_COUNTS = Summary("neighbor_counts", ("nbh", "core", "copies", "full"), _neighbor_part, _neighbor_merge,
                          lambda ctx: NeighborCounts(0, 0, 0, 0, _NO_ROWS, _NO_ROWS))
SPACING = Summary("spacing", ("nn", "core"), _spacing_part, _spacing_merge, lambda ctx: (0.0, 0))
RADIUS = Summary("radius", ("radius",), lambda s, ctx: float(s["radius"]), _radius_merge, lambda ctx: ctx.radius)
RADIUS_SCALE = Summary("radius_scale", ("radius_scale",), lambda s, ctx: s["radius_scale"],
                       lambda parts, ctx: parts[0] if parts else ctx.scale, lambda ctx: ctx.scale)


# ---------------------------------------------------------------- 2. normals


def unoriented_normals(points: np.ndarray, nbh, params: DetectParams, input_normals=None):
    """PCA normals, neighbourhood centroids and surface variation; the file's normals instead with ``use_normals``.

    The surface variation is lambda_0 / (lambda_0 + lambda_1 + lambda_2) of the neighbourhood
    (0 on a plane, 1/3 on a scatter).
    """
    nrm, centroids, evals = normals.pca_normals(points, nbh.idx, nbh.counts)
    with np.errstate(invalid="ignore", divide="ignore"):
        variation = evals[:, 0] / evals.sum(axis=1)
    if params.use_normals:
        if input_normals is None:
            raise InvalidInputError("--use-normals was given but the input carries no normals")
        length = np.linalg.norm(input_normals, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            nrm = np.where(length > 0, input_normals / length, np.nan)
    return nrm, centroids, variation


#: The orientation allows for noise from this many radii of ``neighbors`` (about 0.65 spacings) up: a
#: sheet 2-3 spacings thick fakes 0.36 spacings (neighbors.noise_levels), and allowing for that much
#: would read a fifth of the edges across it as along it.
NOISE_GATE = 0.15


def noise_sigma(radius: float, scale: RadiusScale | None) -> float:
    """The cloud's noise sigma as a length, for the orientation; 0 below NOISE_GATE or not measured."""
    if scale is None or not np.isfinite(scale.sigma) or scale.sigma < NOISE_GATE * radius / scale.factor:
        return 0.0
    return float(scale.sigma)


def _normals(state: dict, ctx: Context) -> dict:
    """PCA normals (Eq. 2), oriented by one spanning tree over the piece (docs/method.md step 2).

    The ray votes (:mod:`~stoneline.method.rays`), cast on the unoriented
    normals, link each patch they decide to the outside inside the tree
    (``orient_normals``'s ``side``), and are summed per component for the
    merge.
    """
    p = ctx.detect
    nrm, centroids, variation = unoriented_normals(state["xyz"], state["nbh"], p, state.get("input_normals"))
    comp, n_comp, votes, facing = None, None, {}, {}
    if not p.use_normals:
        occ = ctx.summaries.get("occupancy") if ctx.summaries else None
        side = voter = None
        if occ is not None and ctx.viewpoint is None and not occ.empty:
            # the voters: points of a surface (a shrub's leaves, joined to the object, scatter)
            voter = rays.voters(state["xyz"], state["radius"]) & state["core"] & (variation < rays.MAX_VARIATION)
            side = rays.ray_votes(state["xyz"], nrm, occ, voter)
        given = nrm
        nrm, n_comp, comp = normals.orient_normals(state["xyz"], nrm, state["nbh"].idx, direction=p.toward,
                                                   viewpoint=ctx.viewpoint, return_components=True,
                                                   noise=noise_sigma(state["radius"], state["radius_scale"]),
                                                   side=side)
        if side is not None:
            turned = np.einsum("ij,ij->i", given, nrm) < 0  # the votes as the oriented normals face
            votes = rays.component_votes(np.where(turned, -side, side).astype(np.int8), comp, voter)
        # the owned points' facing per component, for the merge
        face = normals.facing(state["xyz"], nrm, state["nbh"].idx, direction=p.toward, viewpoint=ctx.viewpoint)
        facing = orientation.component_facing(face, comp, state["core"])
    return {"normals": nrm, "centroids": centroids, "components": comp, "n_components": n_comp,
            "ray_votes": votes, "facing": facing}


@dataclass(frozen=True)
class Orientation:
    """The merged orientation: its rule, the cloud's components, and per piece the component flips."""

    rule: str
    components: int | None
    flips: tuple


def _orientation_rule(ctx: Context) -> str:
    if ctx.detect.use_normals:
        return "input normals"
    if ctx.viewpoint is not None:
        return "viewpoint"
    return f"seed toward {tuple(float(v) for v in ctx.detect.toward)}"


def _orientation_part(state: dict, ctx: Context):
    if ctx.piece.whole or ctx.detect.use_normals:
        return orientation.OrientationPart(components=state["n_components"] or 0, rays=state.get("ray_votes") or {},
                                           facing=state.get("facing") or {})
    part = orientation.orientation_part(state["xyz"], state["normals"], state["components"], state["core"],
                                        state["ids"], ctx.piece.lo, ctx.piece.hi, state["radius"],
                                        ctx.viewpoint)
    return replace(part, rays=state.get("ray_votes") or {}, facing=state.get("facing") or {})


def _orientation_merge(parts: list, ctx: Context) -> Orientation:
    rule = _orientation_rule(ctx)
    if ctx.detect.use_normals:
        return Orientation(rule, None, tuple({} for _ in parts))
    report: dict = {}
    if len(parts) == 1 and not len(parts[0].ids):  # one piece: oriented as a whole already, but for the rays
        flips, n_comp = orientation.ray_flips(parts[0], report), parts[0].components
    else:
        flips, n_comp = orientation.solve_orientation(parts, report=report)
    if report.get("faced"):
        rule += f"; {report['faced']} of {n_comp} components face it as seen from one side"
    if report.get("decided"):
        rule += f"; ray votes decided {report['decided']} of {n_comp} components, turned {report['turned']}"
    return Orientation(rule, n_comp, tuple(flips))


def _undefined_part(state: dict, ctx: Context) -> int:
    return int(np.count_nonzero(state["core"] & ~np.isfinite(state["normals"][:, 0])))


ORIENTATION = Summary("orientation", ("xyz", "normals", "components", "core", "ids", "radius", "ray_votes",
                                     "facing"),
                      _orientation_part, _orientation_merge, lambda ctx: orientation.OrientationPart(components=0))
UNDEFINED_NORMALS = Summary("undefined_normals", ("normals", "core"), _undefined_part, lambda parts, ctx: sum(parts),
                            lambda ctx: 0)


# ---------------------------------------------------------------- 3. roughness and weight scales


def roughness_terms(points, nrm, centroids, nbh, params: DetectParams) -> dict:
    """Per-point terms whose cloud means set the weights' scales (Eqs. 5, 7, 10).

    "robust": R; "paper": R, r and theta; "none" and the baselines: nothing.
    """
    if params.method != "wcp" or params.weights == "none":
        return {}
    R = wcp.roughness(points, nrm, centroids)  # Eq. (5)
    if params.weights == "robust":
        return {"R": R}
    r, theta = wcp.neighborhood_stats(points, nrm, R, nbh.idx, nbh.counts)
    return {"R": R, "r": r, "theta": theta}


def weight_scales(params: DetectParams, means: dict) -> dict:
    """mu_r (and mu_theta) from the cloud means of :func:`roughness_terms`."""
    tiny = np.finfo(float).tiny
    if params.method != "wcp" or params.weights == "none":
        return {}
    if params.weights == "robust":
        return {"mu_r": params.mu_r if params.mu_r is not None else means["R"]}
    r_bar, theta_bar = means["r"], means["theta"]
    mu_r = params.mu_r if params.mu_r is not None else r_bar
    # balance rule of "Parameter sensitivity analysis": r_bar/mu_r = theta_bar/mu_theta
    mu_theta = params.mu_theta if params.mu_theta is not None else theta_bar * mu_r / max(r_bar, tiny)
    return {"mu_r": mu_r, "mu_theta": mu_theta}


def _roughness(state: dict, ctx: Context) -> dict:
    return {"terms": roughness_terms(state["xyz"], state["normals"], state["centroids"], state["nbh"], ctx.detect)}


def _scales_part(state: dict, ctx: Context) -> dict:
    core = state["core"]
    return {k: (float(np.nansum(v[core])), int(np.count_nonzero(np.isfinite(v[core]))))
            for k, v in state["terms"].items()}


def _scales_merge(parts: list, ctx: Context) -> dict:
    sums: dict = {}
    for part in parts:
        for k, (v, c) in part.items():
            a = sums.setdefault(k, [0.0, 0])
            a[0] += v
            a[1] += c
    return weight_scales(ctx.detect, {k: (v / c if c else float("nan")) for k, (v, c) in sums.items()})


SCALES = Summary("scales", ("terms", "core"), _scales_part, _scales_merge, lambda ctx: {})


# ---------------------------------------------------------------- 4. score


def _baseline_score(points, nrm, nbh, params: DetectParams):
    """A comparison method's score, signed like s_i; whether it is a length; the plain centroid depth.

    The plain centroid projection (Eq. 3 unweighted) gives the sign of an
    unsigned score, and, for a unit-free score, the depth that the
    threshold's angle floor (``min_angle``) is applied to: every method then
    leaves a flat surface unlabelled, as the main method does.
    """
    from stoneline.method import score as scores

    mod = scores.get(params.method)
    score = np.asarray(mod.score(points, nrm, nbh.idx, nbh.counts, nbh.radius), dtype=np.float64)
    plain = None
    if not mod.SIGNED or not mod.LENGTH_UNITS:
        plain = wcp.weighted_projection(points, nrm, np.zeros(len(points)), nbh.idx, nbh.counts)
    if not mod.SIGNED:  # a magnitude: the sign (ridge / valley) of the plain centroid projection
        score = np.abs(score) * np.where(plain > 0, 1.0, -1.0)
    return score, bool(mod.LENGTH_UNITS), (None if mod.LENGTH_UNITS else plain)


def feature_score(points, nrm, nbh, terms: dict, scales: dict, params: DetectParams):
    """Signed score s_i (Eq. 12, or a comparison method's), whether it is a length, the plain depth or None."""
    if params.method != "wcp":
        return _baseline_score(points, nrm, nbh, params)
    tiny = np.finfo(float).tiny
    if params.weights == "none":
        log_w = np.zeros(len(points))
    elif params.weights == "robust":
        log_w = -terms["R"] / max(scales["mu_r"], tiny)  # log of Eq. (6) on R_j, up to a constant
    else:
        log_w = wcp.log_weights(terms["r"], terms["theta"], scales["mu_r"], max(scales["mu_theta"], tiny))
    return wcp.weighted_projection(points, nrm, log_w, nbh.idx, nbh.counts), True, None


def _flipped(nrm: np.ndarray, comp, flips: dict) -> np.ndarray:
    """The normals with each component's flip of the merged orientation applied."""
    if not flips:
        return nrm
    lut = np.ones(int(comp.max()) + 1 if len(comp) else 0)
    for c, f in flips.items():
        lut[c] = f
    sign = np.ones(len(comp))
    sign[comp >= 0] = lut[comp[comp >= 0]]
    return nrm * sign[:, None]


def _score(state: dict, ctx: Context) -> dict:
    """The weighted centroid projection s_i = (c_i^w - p_i) . n_i (Eqs. 6-12, docs/method.md steps 5-6)."""
    nrm = _flipped(state["normals"], state["components"], ctx.summary("orientation").flips[ctx.piece.index])
    score, is_length, depth = feature_score(state["xyz"], nrm, state["nbh"], state["terms"], ctx.summary("scales"),
                                            ctx.detect)
    units = None if ctx.detect.method == "wcp" else ("length" if is_length else "ratio")
    return {"normals": nrm, "score": score, "depth": depth, "is_length": is_length, "score_units": units}


@dataclass(frozen=True)
class Threshold:
    """The merged threshold xi, what set it, whether the score is a length, and its units (comparison methods)."""

    xi: float
    is_length: bool
    score_units: str | None
    decision: threshold.Decision | None = None


def _threshold_part(state: dict, ctx: Context):
    stats = threshold.score_stats(state["score"][state["core"]], ctx.detect.percentile, whole=ctx.piece.whole)
    return stats, state["is_length"], state["score_units"]


def _threshold_merge(parts: list, ctx: Context) -> Threshold:
    stats = threshold.merge_stats([p[0] for p in parts])
    is_length = next((p[1] for p in parts if p[1] is not None), True)
    units = next((p[2] for p in parts if p[2] is not None), None)
    p = ctx.detect
    floor = threshold.crease_depth(p.min_angle, ctx.summary("radius")) if is_length else 0.0  # a depth
    scale = ctx.summaries.get("radius_scale")
    noise = scale.sigma if is_length and scale is not None else float("nan")  # the floor is a length
    sigma = p.sigma if p.sigma is not None or is_length else threshold.UNIT_FREE_SIGMA
    decision = threshold.decide(stats, percentile=p.percentile, sigma=sigma, floor=floor, contrast=p.min_contrast,
                                noise_floor=p.noise_floor, noise=noise, band_share=p.band_share)
    return Threshold(decision.xi, bool(is_length), units, decision)


THRESHOLD = Summary("threshold", ("score", "core", "is_length", "score_units"), _threshold_part, _threshold_merge,
                    lambda ctx: (threshold.score_stats(np.zeros(0), whole=False), None, None))


# ---------------------------------------------------------------- 5. boundary and labels


def _boundary(state: dict, ctx: Context) -> dict:
    """The boundary test (docs/method.md step 7) within 1.5 r: robust, or the angle criterion alone."""
    nbh, p = state["nbh"], ctx.detect
    if p.boundary_test == "angle":
        gap = boundary.max_angle_gap(state["xyz"], state["normals"], nbh.idx, nbh.counts_reach)
        mask = boundary.boundary_mask(gap, p.boundary_angle)
        return {"boundary": mask, "boundary_band": mask, "rim": None}
    mask, band = boundary.robust_boundary(state["xyz"], state["normals"], nbh.idx, nbh.counts_reach, p.boundary_angle)
    # the rims of thin parts: border points with the far face in their neighbourhood are creases
    rim = band & (boundary.other_sheet(state["normals"], nbh.idx, nbh.counts) >= boundary.RIM_SUPPORT)
    return {"boundary": mask & ~rim, "boundary_band": band & ~rim, "rim": rim}


def _boundary_reach(ctx: Context, r: float) -> float:
    # the angle criterion reads the points within 1.5 r: inside the 2 r the stages before it read; the
    # robust test also reads its neighbours' evidence (within 1.5 r), each from the points within 1.5 r
    # of it: 3 r in all; its band the robust test of the neighbours within 1.5 r: 4.5 r, 2.5 r beyond 2 r
    return 2.5 * r if ctx.detect.boundary_test == "robust" else 0.0


def final_labels(score, depth, is_boundary, xi: float, radius: float, params: DetectParams, nbh=None,
                 *, band: bool = False, weak: float | None = None, boundary_band=None, rim=None):
    """Ridge / valley near the maxima above xi (the floor on the plain depth for unit-free scores), then boundary.

    ``nbh`` (the neighbourhoods within r) is needed when ``params.nms`` > 0
    or ``band``.  With ``band``, also return the band the lines grow from:
    the labels, every other point with |s| > ``weak`` (default xi) beside a
    label of its kind (hysteresis, :func:`threshold.band_labels`), and the
    rest of ``boundary_band`` (default ``is_boundary``) as boundary.  The
    suppression keeps the crest of a crease, which on an unevenly sampled
    edge leaves gaps along it (one point in four on a randomly sampled
    cube's edges); refinement
    pulls the whole band onto the crest anyway, so the lines stay whole.
    ``rim``: the rims of thin parts (border points facing the far face),
    ridges where the score did not already label them.
    """
    def finish(labels, border):
        if depth is not None:  # a unit-free score: the same floor, on the plain centroid depth
            with np.errstate(invalid="ignore"):
                labels[~(np.abs(depth) >= threshold.crease_depth(params.min_angle, radius))] = NONE
        if rim is not None:
            labels[rim & (labels == NONE)] = RIDGE
        # a crease point stays a crease point; the rest of the border is boundary
        labels[border & (labels == NONE)] = BOUNDARY
        return labels

    labels = threshold.labels_above(score, xi) if params.nms <= 0 else \
        threshold.labels_near_maxima(score, xi, nbh.idx, nbh.counts, params.nms)
    if not band:
        return finish(labels, is_boundary)
    grow = threshold.band_labels(score, labels, xi if weak is None else weak, nbh.idx, nbh.counts)
    return finish(labels, is_boundary), finish(grow, is_boundary if boundary_band is None else boundary_band)


def _labels(state: dict, ctx: Context) -> dict:
    """Ridge / valley / boundary labels (Eqs. 15-16), and the band the lines grow from."""
    t = ctx.summary("threshold")
    labels, band = final_labels(state["score"], state["depth"], state["boundary"], t.xi, state["radius"], ctx.detect,
                                state["nbh"], band=True, weak=t.decision.weak if t.decision else None,
                                boundary_band=state["boundary_band"], rim=state.get("rim"))
    return {"labels": labels, "band": band}


# ---------------------------------------------------------------- 6. lines


def _refine(state: dict, ctx: Context) -> dict:
    """Refinement (Eqs. 13-14) of the ridge, valley (and boundary) points."""
    from stoneline.method import refine

    lp = ctx.lines
    kinds = (RIDGE, VALLEY) + ((BOUNDARY,) if lp.refine_boundary else ())
    stats: dict = {}
    refined = refine.refine_labels(state["xyz"], state["band"], lp.refine_radius * state["radius"],
                                   lp.refine_iterations, kinds=kinds, stats=stats)
    return {"refined": refined, "refine_truncated": int(stats.get("truncated", 0))}


def _sparse(state: dict, ctx: Context) -> dict:
    """The sparse points of each kind: voxel means of its refined points (a grid anchored at the origin).

    The points of a kind are taken in input order (``ids``), so a voxel's
    mean is summed in the same order whether the piece is the whole cloud
    or a tile, and it comes out the same to the last bit.
    """
    from stoneline.method import curves

    voxel = ctx.lines.voxel * ctx.summary("spacing")
    refined, labels, ids = state["refined"], state["band"], state["ids"]
    out = {}
    for k in LINE_KINDS:
        rows = np.flatnonzero(labels == k)
        rows = rows[np.argsort(ids[rows], kind="stable")]
        centres, inverse, _ = curves.voxel_downsample(refined[rows], voxel)
        cells = np.zeros((len(centres), 3), np.int64)
        cells[inverse] = np.floor(refined[rows] / voxel).astype(np.int64)
        out[k] = (centres, cells)
    return {"sparse": out}


def growth_radius(ctx: Context) -> float:
    """R = n d-bar (Eq. 17), d-bar the cloud's mean point spacing."""
    return ctx.lines.growth_n * ctx.summary("spacing")


def _sparse_part(state: dict, ctx: Context) -> dict:
    """The sparse points of the voxels whose mean the piece owns."""
    out = {}
    for k, (centres, cells) in state["sparse"].items():
        own = ctx.piece.owns(centres)
        out[k] = (centres[own], cells[own])
    return out


def _sparse_merge(parts: list, ctx: Context) -> dict:
    """Every piece's sparse points of a kind, in the voxels' key order (the order a whole cloud gives them)."""
    out = {}
    for k in LINE_KINDS:
        centres = np.concatenate([p[k][0] for p in parts])
        cells = np.concatenate([p[k][1] for p in parts])
        out[k] = centres[np.lexsort(cells.T[::-1])] if len(parts) > 1 else centres
    return out


def _grow(state: dict, ctx: Context) -> dict:
    """Curve growing on the sparse points of each kind; closed where growth came back to its seed."""
    from stoneline.method import curves

    R, lp = growth_radius(ctx), ctx.lines
    lines = []
    for kind, pts in ctx.summary("sparse").items():
        if len(pts) < 2:
            continue
        chains, closed = curves.grow_curves(pts, R, tau=lp.tau, grow_angle=lp.grow_angle, absorb=lp.absorb)
        lines.extend(Polyline(pts[c], kind, bool(z) and len(c) >= 3) for c, z in zip(chains, closed))
    return {"lines": lines}


def finish_lines(lines: list, spacing: float, params: LineParams) -> tuple[list, int]:
    """End linking (per kind), pruning, smoothing, simplification and the crease-boundary junctions.

    Returns the lines and how many ends were joined to a boundary line.
    """
    from stoneline.method import curves

    R = params.growth_n * spacing
    if params.link_gap > 0:
        kinds = sorted({pl.kind for pl in lines})
        lines = [pl for k in kinds for pl in curves.link_ends([q for q in lines if q.kind == k],
                                                                params.link_gap * R, params.link_angle, tangent_span=R)]
    if params.min_length > 0:  # before the junctions, so a joined end cannot lengthen a fragment past it
        lines = [pl for pl in lines if pl.length() >= params.min_length * R]
    if params.smooth > 0:
        lines = [Polyline(curves.smooth_polyline(pl.points, params.smooth, pl.closed), pl.kind, pl.closed)
                 for pl in lines]
    if params.simplify > 0:
        lines = [curves.simplified(pl, params.simplify * spacing) for pl in lines]
    junctions = 0
    if params.junction > 0 and any(pl.kind == BOUNDARY for pl in lines):
        # last, so that the joined end sits exactly on a vertex of the final boundary line
        before = sum(len(pl.points) for pl in lines)
        lines = curves.join_to_boundary(lines, params.junction * R)
        junctions = sum(len(pl.points) for pl in lines) - before
    return lines, junctions


def _join(state: dict, ctx: Context) -> dict:
    lines, junctions = finish_lines(state["lines"], ctx.summary("spacing"), ctx.lines)
    return {"polylines": lines, "junctions": junctions}


SPARSE = Summary("sparse", ("sparse",), _sparse_part, _sparse_merge,
                 lambda ctx: {k: (np.zeros((0, 3)), np.zeros((0, 3), np.int64)) for k in LINE_KINDS})
REFINE_TRUNCATED = Summary("refine_truncated", ("refine_truncated",), lambda s, ctx: s["refine_truncated"],
                           lambda parts, ctx: sum(parts), lambda ctx: 0)


# ---------------------------------------------------------------- the list


def _halo_refine(ctx: Context, r: float) -> float:
    # a point moves with its neighbours within r'_1, r'_1/2, ...: at most 2 r'_1 in all
    return 2.0 * ctx.lines.refine_radius * r


def _halo_sparse(ctx: Context, r: float) -> float:
    # all the refined points of a voxel: voxel x d-bar, and d-bar < r (~0.22 r at 16 neighbours)
    return ctx.lines.voxel * r


#: Detection, in order (docs/method.md steps 1-7): labelled points.
DETECT_STAGES = (
    # the object alone: the voxels of the whole cloud decide, so the stage reads nothing beyond a point
    Stage("voxels", ("xyz", "core"), (), lambda state, ctx: {}, feeds=(ISOLATION, OCCUPANCY),
          params=("isolate", "crop", "radius", "neighbors", "noise_tolerance", "use_normals")),
    Stage("isolate", ("xyz", "ids", "core"),
          ("xyz", "ids", "core", "colors", "input_normals", "removed", "removed_reasons"), _isolate,
          needs=("isolation",), feeds=(REMOVED,),
          params=("isolate", "crop")),
    Stage("neighbors", ("xyz",), ("xyz", "ids", "core", "colors", "input_normals", "radius", "radius_scale", "width",
                                  "nbh", "full", "nn", "local", "copies"),
          _neighbors, feeds=(RADIUS, RADIUS_SCALE, SPACING, NEIGHBOR_COUNTS),
          params=("neighbors", "radius", "noise_tolerance", "noise_floor", "max_neighbors"),
          reach=lambda ctx, r: r),  # normals and roughness read the points within r
    Stage("normals", ("xyz", "nbh", "input_normals", "radius", "radius_scale", "core"),
          ("normals", "centroids", "components", "n_components", "ray_votes", "facing"),
          _normals, needs=("occupancy",), feeds=(ORIENTATION, UNDEFINED_NORMALS), params=("use_normals", "toward")),
    Stage("roughness", ("xyz", "normals", "centroids", "nbh"), ("terms",), _roughness, feeds=(SCALES,),
          params=("method", "weights", "mu_r", "mu_theta")),
    Stage("score", ("xyz", "normals", "components", "nbh", "terms"), ("normals", "score", "depth", "is_length",
                                                                      "score_units"),
          _score, needs=("orientation", "scales"), feeds=(THRESHOLD,),
          params=("method", "weights", "percentile", "sigma", "min_angle", "min_contrast", "noise_floor",
                  "band_share"),
          reach=lambda ctx, r: r),  # each neighbour's roughness
    Stage("boundary", ("xyz", "normals", "nbh"), ("boundary", "boundary_band", "rim"), _boundary,
          params=("boundary_angle", "boundary_test"),
          reach=_boundary_reach),
    Stage("labels", ("score", "depth", "boundary", "boundary_band", "rim", "radius", "nbh"), ("labels", "band"),
          _labels,
          needs=("threshold",),
          params=("min_angle", "nms"),
          # the band reads the labels within r, and each label the scores within r of it when suppressing
          reach=lambda ctx, r: 2.0 * r if ctx.detect.nms > 0 else r),
)
#: The feature lines, in order (docs/method.md steps 8-11): from labelled points to polylines.
LINE_STAGES = (
    Stage("refine", ("xyz", "band", "radius"), ("refined", "refine_truncated"), _refine, feeds=(REFINE_TRUNCATED,),
          reach=_halo_refine, params=("refine_iterations", "refine_radius", "refine_boundary")),
    Stage("sparse", ("refined", "band", "ids"), ("sparse",), _sparse, needs=("spacing",), feeds=(SPARSE,),
          reach=_halo_sparse, params=("voxel",)),
    # the lines grow on the sparse points of the whole cloud (a few % of its points): a line that
    # crosses tiles grows as one, exactly as in memory
    Stage("grow", (), ("lines",), _grow, needs=("sparse", "spacing"), cloud=True,
          params=("growth_n", "tau", "grow_angle", "absorb")),
    Stage("join", ("lines",), ("polylines", "junctions"), _join, needs=("spacing",), cloud=True,
          params=("growth_n", "link_gap", "link_angle", "min_length", "smooth", "simplify", "junction")),
)
#: The whole method.
STAGES = DETECT_STAGES + LINE_STAGES


def halo_width(stages, ctx: Context, radius: float) -> float:
    """The halo a tile reads so that every owned point's result is as untiled: the sum of the stages' reaches."""
    return float(sum(s.reach_of(ctx, radius) for s in stages))


def passes(stages) -> list:
    """The stages cut into passes: a pass ends before a stage that needs a summary the pass itself feeds.

    Cloud stages (run once, on merged summaries) come last, as a pass of their own.
    """
    out, current, fed = [], [], set()
    for s in stages:
        if s.cloud:
            continue
        if fed & set(s.needs):
            out.append(tuple(current))
            current, fed = [], set()
        current.append(s)
        fed |= {f.name for f in s.feeds}
    if current:
        out.append(tuple(current))
    cloud = tuple(s for s in stages if s.cloud)
    return out + ([cloud] if cloud else [])
