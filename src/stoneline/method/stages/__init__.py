"""The method as one declared list of stages (docs/method.md), run by both runners.

The framework (:class:`~stoneline.method.framework.Stage`,
:class:`~stoneline.method.framework.Summary`, the passes and the halo) is
:mod:`stoneline.method.framework`; the stage bodies are in
:mod:`~stoneline.method.stages.points` (steps 0-1),
:mod:`~stoneline.method.stages.scores` (steps 2-7) and
:mod:`~stoneline.method.stages.lines` (steps 8-11).  This module declares
them, in order, once.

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

from stoneline.method.framework import Context, Piece, Stage, Summary, halo_width, passes
from stoneline.method.stages.lines import REFINE_TRUNCATED, SPARSE, _grow, _join, _refine, _sparse
from stoneline.method.stages.points import (
    ISOLATION,
    NEIGHBOR_COUNTS,
    OCCUPANCY,
    RADIUS,
    RADIUS_SCALE,
    REMOVED,
    SPACING,
    _isolate,
    _neighbors,
    automatic_radius,
    cloud_radius,
)
from stoneline.method.stages.scores import (
    ORIENTATION,
    SCALES,
    THRESHOLD,
    UNDEFINED_NORMALS,
    _boundary,
    _boundary_reach,
    _labels,
    _normals,
    _roughness,
    _score,
)

__all__ = ["DETECT_STAGES", "LINE_STAGES", "STAGES", "Context", "Piece", "Stage", "Summary", "automatic_radius",
           "cloud_radius", "halo_width", "passes"]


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
