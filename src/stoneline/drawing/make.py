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
    return sheet, info
