"""The 2D drawing sheet of a run: the object's frame, units, views and strokes."""

from __future__ import annotations

import numpy as np

from stoneline.drawing.params import DrawingParams
from stoneline.labels import CREASES
from stoneline.method.results import DrawPoints


def section_cuts(pts: np.ndarray, frame, spec: str, offset, spacing: float) -> list:
    """The sections of ``--section`` as (name, view, origin, normal, profiles) in local coordinates.

    "auto": the plane through the centre of the object's bounding box,
    across its right axis, seen like the side view; a plane across a file
    axis is seen in the standard view that looks along it.
    """
    from stoneline.drawing.section import cut_profiles, parse_sections

    out = []
    for cut in parse_sections(spec):
        if cut == "auto":
            origin = (pts.min(axis=0) + pts.max(axis=0)) / 2
            normal, name = frame.right, "A"
        else:
            normal = np.asarray(cut.normal, dtype=np.float64)
            origin = normal * cut.value - (normal @ np.asarray(offset, dtype=np.float64)) * normal
            name = cut.name
        view = max(("left", "front", "top"), key=lambda v: abs(frame.axes(v)[2] @ normal))
        profiles = cut_profiles(pts, origin, normal, spacing)
        out.append((name, view, origin, normal, profiles))
    return out


def _sheet_inputs(points: DrawPoints, params: DrawingParams, title: str) -> tuple:
    """What every sheet of a run is laid out with: each point's splat radius (2 spacings where it has none),
    the pens (the defaults under ``params.weights``) and the title block's fields (the title defaulting to
    ``title``)."""
    from stoneline.drawing.layout import TITLE_FIELDS
    from stoneline.drawing.sheet import DEFAULT_WEIGHTS

    local = np.asarray(points.local_spacing, dtype=np.float64)
    local = np.where(np.isfinite(local), local, 2.0 * points.mean_spacing)
    weights = {**DEFAULT_WEIGHTS, **dict(params.weights)}
    block = {k: getattr(params, k) for k in TITLE_FIELDS}
    block["title"] = block["title"] or title
    return local, weights, block


def make_sheet(points: DrawPoints, polylines: list, params: DrawingParams = DrawingParams(), *,
               title: str = "", metadata: dict | None = None, ids=None, source: str = "points", revolution=None):
    """The 2D drawing sheet of a run: its :class:`~stoneline.method.results.DrawPoints` and 3D lines.

    ``ids``: the id each stroke of a line names (default: the lines' own,
    :func:`stoneline.edits.line_ids`; an edited run gives the ids its lines
    had before they were re-typed).  ``source`` names the input in errors
    (a vessel refused); ``revolution`` is the axis already fitted to the
    points for a vessel (default: fitted here).

    Returns
    -------
    sheet : Sheet
    info : dict
        The resolved frame rule, units (and whether they were guessed), scale.
    """
    from stoneline.drawing.layout import compose_sheet, guess_units
    from stoneline.drawing.views import object_frame, parse_axis

    pts, spacing = points.xyz, points.mean_spacing
    local, weights, block = _sheet_inputs(points, params, title)
    vessel = None
    if params.vessel:
        from stoneline.drawing.vessel import vessel_frame, vessel_of

        vessel = vessel_of(pts, spacing, source, revolution)
        frame = vessel_frame(pts, vessel, params.profile_side)
    else:
        frame = object_frame(pts, up=None if params.up is None else parse_axis(params.up, "up"),
                             front=None if params.front is None else parse_axis(params.front, "front"),
                             normals=points.normals, is_mesh=points.from_mesh, spacing=spacing,
                             relief=np.isin(points.labels, CREASES))
    extent = float(np.ptp(pts, axis=0).max())
    units = params.units or guess_units(extent)
    metadata = {**(metadata or {}), "title_block": {k: v for k, v in block.items() if v}}
    cuts = [] if vessel is not None else section_cuts(pts, frame, params.section, points.offset, spacing)
    sheet = compose_sheet(pts, polylines, frame, views=params.views, units=units, scale=params.scale,
                          paper=params.paper, spacing=spacing, local_spacing=local, weights=weights, title=title,
                          metadata=metadata, title_block=block, sections=cuts, shading=params.shading,
                          relief=params.relief == "on", normals=points.normals, line_ids=ids, vessel=vessel,
                          vessel_side=params.profile_side, vessel_fill=params.vessel_fill)
    if vessel is None:
        sheet.sections = [pl for cut in cuts for pl in cut[4]]
    info = {"frame": frame.rule, "units": units, "units_guessed": params.units is None, "extent": extent,
            "scale": sheet.scale, "paper": [sheet.width, sheet.height],
            "right": frame.right.tolist(), "up": frame.up.tolist(), "toward": frame.toward.tolist(),
            "front": frame.toward.tolist(), "title_block": {k: v for k, v in block.items() if v},
            "sections": [{"name": c[0], "view": c[1], "origin": (np.asarray(c[2]) + points.offset).tolist(),
                          "normal": np.asarray(c[3]).tolist(), "profiles": len(c[4]),
                          "closed": int(sum(bool(pl.closed) for pl in c[4]))} for c in cuts]}
    if vessel is not None:
        entry = vessel.report()
        entry["axis_point"] = (np.asarray(vessel.revolution.point) + points.offset).tolist()
        info["vessel"] = {**entry, "units": units}
    return sheet, info


def make_rollout(points: DrawPoints, polylines: list, params: DrawingParams, *, units: str, title: str = "",
                 metadata: dict | None = None, ids=None, source: str = "points", revolution=None):
    """The rollout's sheet (:mod:`stoneline.drawing.rollout`) and its report entry; ``(None, entry)`` where
    ``unroll="auto"`` finds no cylinder or cone (the entry says why).

    ``units`` is the drawing's (the main sheet's); ``revolution`` an axis
    already fitted to the points (a vessel's), else it is fitted here.
    """
    from dataclasses import replace

    from stoneline.drawing.layout import compose_sheet
    from stoneline.drawing.rollout import MAX_UNROLL_RESIDUAL, fit_surface, seam_angle, unroll_lines, unroll_points
    from stoneline.drawing.views import Frame
    from stoneline.edits import line_ids
    from stoneline.geometry.revolution import fit_axis

    pts, spacing = points.xyz, points.mean_spacing
    rev = fit_axis(pts) if revolution is None else revolution
    surface = fit_surface(pts, rev, params.unroll, source, normals=points.normals)
    if not surface.fits:
        return None, {"skipped": f"the best {surface.kind} leaves {100 * surface.residual:.0f} % of the radius "
                                 f"(unrolled under {100 * MAX_UNROLL_RESIDUAL:.0f} %)"}
    seam = float(params.seam) % 360.0 if params.seam is not None else seam_angle(polylines, surface)
    uvd, nrm, keep = unroll_points(pts, points.normals, surface, seam)
    ids = line_ids(polylines) if ids is None else ids
    lines, line_of = [], []
    for pl, i in zip(polylines, ids):
        parts = unroll_lines([pl], surface, seam)
        lines += parts
        line_of += [i] * len(parts)
    local, weights, block = _sheet_inputs(points, params, title)
    block["title"] += " (rollout)"
    frame = Frame(right=np.array([1.0, 0.0, 0.0]), up=np.array([0.0, 1.0, 0.0]), toward=np.array([0.0, 0.0, 1.0]),
                  rule=f"the development of the {surface.kind}: u round the circumference, v along the "
                       f"{'axis' if surface.kind == 'cylinder' else 'slant'}")
    sheet = compose_sheet(uvd, lines, frame, views=("front",), units=units, scale=params.scale, paper=params.paper,
                          spacing=spacing, local_spacing=local[keep], weights=weights, title=title,
                          metadata={**(metadata or {}), "rollout": True}, title_block=block, shading=params.shading,
                          relief=params.relief == "on", normals=nrm, line_ids=line_of)
    sheet.labels = [replace(lab, text=f"rollout of the {surface.kind}, seam at {seam:.0f} deg")
                    if lab.text == "front" else lab for lab in sheet.labels]
    return sheet, surface.report(points.offset, seam)
