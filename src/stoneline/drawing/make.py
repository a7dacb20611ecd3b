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


def make_sheet(points: DrawPoints, polylines: list, params: DrawingParams = DrawingParams(), *,
               title: str = "", metadata: dict | None = None, ids=None, source: str = "points"):
    """The 2D drawing sheet of a run: its :class:`~stoneline.method.results.DrawPoints` and 3D lines.

    ``ids``: the id each stroke of a line names (default: the lines' own,
    :func:`stoneline.edits.line_ids`; an edited run gives the ids its lines
    had before they were re-typed).  ``source`` names the input in errors
    (a vessel refused).

    Returns
    -------
    sheet : Sheet
    info : dict
        The resolved frame rule, units (and whether they were guessed), scale.
    """
    from stoneline.drawing.layout import TITLE_FIELDS, compose_sheet, guess_units
    from stoneline.drawing.sheet import DEFAULT_WEIGHTS
    from stoneline.drawing.views import object_frame, parse_axis

    pts, spacing = points.xyz, points.mean_spacing
    local = np.asarray(points.local_spacing, dtype=np.float64)
    local = np.where(np.isfinite(local), local, 2.0 * spacing)
    vessel = None
    if params.vessel:
        from stoneline.drawing.vessel import vessel_frame, vessel_of

        vessel = vessel_of(pts, spacing, source)
        frame = vessel_frame(pts, vessel, params.profile_side)
    else:
        frame = object_frame(pts, up=None if params.up is None else parse_axis(params.up, "up"),
                             front=None if params.front is None else parse_axis(params.front, "front"),
                             normals=points.normals, is_mesh=points.from_mesh, spacing=spacing,
                             relief=np.isin(points.labels, CREASES))
    extent = float(np.ptp(pts, axis=0).max())
    units = params.units or guess_units(extent)
    weights = dict(DEFAULT_WEIGHTS)
    weights.update(dict(params.weights))
    block = {k: getattr(params, k) for k in TITLE_FIELDS}
    block["title"] = block["title"] or title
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
        info["_revolution"] = vessel.revolution  # the rollout's axis (taken out of the info by the caller)
    return sheet, info


def make_rollout(points: DrawPoints, polylines: list, params: DrawingParams, *, units: str, title: str = "",
                 metadata: dict | None = None, ids=None, source: str = "points", revolution=None):
    """The rollout's sheet (:mod:`stoneline.drawing.rollout`) and its report entry; ``(None, entry)`` where
    ``unroll="auto"`` finds no cylinder or cone (the entry says why).

    ``units`` is the drawing's (the main sheet's); ``revolution`` an axis
    already fitted to the points (a vessel's), else it is fitted here.
    """
    from dataclasses import replace

    from stoneline.drawing.layout import TITLE_FIELDS, compose_sheet
    from stoneline.drawing.rollout import MAX_UNROLL_RESIDUAL, fit_surface, seam_angle, unroll_lines, unroll_points
    from stoneline.drawing.sheet import DEFAULT_WEIGHTS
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
    local = np.asarray(points.local_spacing, dtype=np.float64)[keep]
    local = np.where(np.isfinite(local), local, 2.0 * spacing)
    frame = Frame(right=np.array([1.0, 0.0, 0.0]), up=np.array([0.0, 1.0, 0.0]), toward=np.array([0.0, 0.0, 1.0]),
                  rule=f"the development of the {surface.kind}: u round the circumference, v along the "
                       f"{'axis' if surface.kind == 'cylinder' else 'slant'}")
    weights = dict(DEFAULT_WEIGHTS)
    weights.update(dict(params.weights))
    block = {k: getattr(params, k) for k in TITLE_FIELDS}
    block["title"] = f"{block['title'] or title} (rollout)"
    sheet = compose_sheet(uvd, lines, frame, views=("front",), units=units, scale=params.scale, paper=params.paper,
                          spacing=spacing, local_spacing=local, weights=weights, title=title,
                          metadata={**(metadata or {}), "rollout": True}, title_block=block, shading=params.shading,
                          relief=params.relief == "on", normals=nrm, line_ids=line_of)
    sheet.labels = [replace(lab, text=f"rollout of the {surface.kind}, seam at {seam:.0f} deg")
                    if lab.text == "front" else lab for lab in sheet.labels]
    return sheet, surface.report(points.offset, seam)
