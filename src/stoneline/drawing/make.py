"""The 2D drawing sheet of a run: the object's frame, units, views and strokes."""

from __future__ import annotations

import numpy as np

from stoneline.drawing.params import DrawingParams
from stoneline.labels import CREASES
from stoneline.method.results import DrawPoints


def make_sheet(points: DrawPoints, polylines: list, params: DrawingParams = DrawingParams(), *,
               title: str = "", metadata: dict | None = None):
    """The 2D drawing sheet of a run: its :class:`~stoneline.method.results.DrawPoints` and 3D lines.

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
    frame = object_frame(pts, up=None if params.up is None else parse_axis(params.up, "--up"),
                         front=None if params.front is None else parse_axis(params.front, "--front"),
                         normals=points.normals, is_mesh=points.from_mesh, spacing=spacing,
                         relief=np.isin(points.labels, CREASES))
    extent = float(np.ptp(pts, axis=0).max())
    units = params.units or guess_units(extent)
    weights = dict(DEFAULT_WEIGHTS)
    weights.update(dict(params.weights))
    block = {k: getattr(params, k) for k in TITLE_FIELDS}
    block["title"] = block["title"] or title
    metadata = {**(metadata or {}), "title_block": {k: v for k, v in block.items() if v}}
    sheet = compose_sheet(pts, polylines, frame, views=params.views, units=units, scale=params.scale,
                          paper=params.paper, spacing=spacing, local_spacing=local, weights=weights, title=title,
                          metadata=metadata, title_block=block)
    info = {"frame": frame.rule, "units": units, "units_guessed": params.units is None, "extent": extent,
            "scale": sheet.scale, "paper": [sheet.width, sheet.height],
            "right": frame.right.tolist(), "up": frame.up.tolist(), "toward": frame.toward.tolist(),
            "front": frame.toward.tolist(), "title_block": {k: v for k, v in block.items() if v}}
    return sheet, info
