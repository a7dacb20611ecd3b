"""Stages 8 to 11: refinement, sparse points, curve growing, joining and finishing the lines."""

from __future__ import annotations

import numpy as np

from stoneline.geometry.lines import Polyline
from stoneline.labels import BOUNDARY, LINE_KINDS, RIDGE, VALLEY
from stoneline.method.framework import Context, Summary
from stoneline.method.params import LineParams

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
