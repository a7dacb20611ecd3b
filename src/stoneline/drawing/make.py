"""The 2D drawing sheet of a run: the object's frame, units, views and strokes."""

from __future__ import annotations

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.drawing.params import DrawingParams
from stoneline.method.pipeline import Drawing3D


def _from_mesh(cloud: PointCloud) -> bool:
    """A mesh, or points sampled on one (``--sample`` keeps the face of each point)."""
    return (cloud.faces is not None and len(cloud.faces) > 0) or "face_index" in cloud.fields


def make_sheet(cloud: PointCloud, result: Drawing3D, params: DrawingParams = DrawingParams(), *,
               title: str = "", metadata: dict | None = None):
    """The 2D drawing sheet of a :func:`draw_cloud` result.

    Returns
    -------
    sheet : Sheet
    info : dict
        The resolved frame rule, units (and whether they were guessed), scale.
    """
    from stoneline.drawing.layout import compose_sheet, guess_units
    from stoneline.drawing.sheet import DEFAULT_WEIGHTS
    from stoneline.drawing.views import object_frame, parse_axis

    det = result.detection
    used = det.used if det.used is not None else slice(None)
    pts = cloud.xyz[used]
    local = None if det.local_spacing is None else np.asarray(det.local_spacing[used], dtype=np.float64)
    spacing = det.info["mean_spacing"]
    if local is not None:
        local = np.where(np.isfinite(local), local, 2.0 * spacing)
    frame = object_frame(pts, up=None if params.up is None else parse_axis(params.up, "--up"),
                         front=None if params.front is None else parse_axis(params.front, "--front"),
                         normals=det.normals[used], is_mesh=_from_mesh(cloud),
                         spacing=spacing)
    extent = float(np.ptp(pts, axis=0).max())
    units = params.units or guess_units(extent)
    weights = dict(DEFAULT_WEIGHTS)
    weights.update(dict(params.weights))
    sheet = compose_sheet(pts, result.lines.polylines, frame, views=params.views, units=units, scale=params.scale,
                          paper=params.paper, spacing=spacing, local_spacing=local, weights=weights, title=title,
                          metadata=metadata)
    info = {"frame": frame.rule, "units": units, "units_guessed": params.units is None, "extent": extent,
            "scale": sheet.scale, "paper": [sheet.width, sheet.height],
            "right": frame.right.tolist(), "up": frame.up.tolist(), "toward": frame.toward.tolist()}
    return sheet, info
