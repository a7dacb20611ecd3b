"""Stages 0 and 1: the object alone (crop, isolation) and the neighbourhoods (radius, spacing, duplicates)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidInputError
from stoneline.method import isolate, neighbors, rays
from stoneline.method.framework import Context, Summary
from stoneline.method.params import DetectParams

#: The angle criterion looks this many radii far (docs/method.md step 7): 16 neighbours leave > 90 deg
#: gaps on ~30 % of randomly sampled interior points; the ~30 within 1.5 r on ~1 %.
BOUNDARY_REACH = 1.5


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
    """Rows of the first copy of each distinct point (the points the automatic radius is measured on).

    One sort on x finds the rows whose x is shared; only those can be
    copies, and only they are sorted on all three coordinates.
    """
    order = np.argsort(xyz[:, 0], kind="stable")
    x = xyz[order, 0]
    tied = np.zeros(len(xyz), dtype=bool)
    same = x[1:] == x[:-1]
    tied[1:] |= same
    tied[:-1] |= same
    if not tied.any():
        return np.arange(len(xyz))
    rows = np.sort(order[tied])
    sub = np.lexsort(xyz[rows].T[::-1])
    s = xyz[rows[sub]]
    new = np.r_[True, np.any(s[1:] != s[:-1], axis=1)]
    return np.sort(np.concatenate([order[~tied], rows[sub][new]]))


def _isolate(state: dict, ctx: Context) -> dict:
    """Drop the points that are not the object (the voxels :func:`~stoneline.method.isolate.decide` removed)."""
    reasons = isolate.point_reasons(state["xyz"], ctx.summary("isolation"))
    reasons[_cropped(state["xyz"], ctx)] = isolate.CROP
    gone = reasons > 0
    if ctx.piece.whole and np.count_nonzero(~gone) < 4:
        what = "crop" if ctx.detect.crop is not None and (reasons == isolate.CROP).any() else "isolate"
        raise InvalidInputError(f"{what} leaves {np.count_nonzero(~gone)} of {len(gone)} points; at least 4 are "
                                "needed" + (" (check the box's coordinates)" if what == "crop" else
                                            " (try isolate off)"), params=(what,) if what == "crop" else (what, what))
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
    if tree is None:  # one tree for the radius and the noise
        tree = neighbors.build_tree(points)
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
