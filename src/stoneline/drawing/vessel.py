"""The pottery drawing of a vessel or a sherd (issue 24; Orton and Hughes, *Pottery in Archaeology*, ch. 7).

The vessel stands on its axis (:func:`stoneline.geometry.revolution.fit_axis`,
rim up) and is seen from the front.  A vertical centre line divides the
drawing:

- on the profile side (left by the convention): the wall in section, where
  the plane through the axis cuts it (the profile of
  :func:`stoneline.geometry.vessel.measure`, filled solid, hatched or left
  open), and behind it the interior, as the half of the vessel behind that
  plane shows it: its outline and its lines;
- on the other side: the exterior elevation, the whole object's view with
  its ridges, valleys and relief, from the same detection as every drawing;
- horizontal lines across the rim and the base, and the measurements in the
  title block.
"""

from __future__ import annotations

import numpy as np

from stoneline.errors import InvalidInputError
from stoneline.geometry.lines import Polyline

__all__ = ["MAX_RESIDUAL", "clip_side", "measure_rows", "vessel_frame", "vessel_geometry", "vessel_of", "vessel_view"]

#: A surface of revolution's normals miss its axis by at most this share of its radius (pots and sherds
#: with noise of up to a spacing: 0.003-0.06; busts, statues, boxes, an ellipsoid: 0.22-0.53).
MAX_RESIDUAL = 0.12


def vessel_of(points: np.ndarray, spacing: float, source: str = "points", revolution=None):
    """The :class:`~stoneline.geometry.vessel.Vessel` of the points, or an error naming ``source``.

    ``revolution``: the axis already fitted to the points (default: fitted here).

    Raises
    ------
    InvalidInputError
        The best axis leaves more than ``MAX_RESIDUAL`` of the radius: no surface of revolution.
    """
    from stoneline.geometry.revolution import fit_axis
    from stoneline.geometry.vessel import measure

    rev = fit_axis(points) if revolution is None else revolution
    if not rev.residual <= MAX_RESIDUAL:
        raise InvalidInputError(f"{source}: not a vessel: the best axis leaves {100 * rev.residual:.0f} % of the "
                                f"radius (a surface of revolution leaves under {100 * MAX_RESIDUAL:.0f} %)")
    return measure(points, rev, spacing)


def vessel_frame(points: np.ndarray, vessel, side: str = "left"):
    """The drawing's frame: up along the axis (rim up).

    A whole vessel shows its largest silhouette
    (:func:`~stoneline.drawing.views.object_frame` with that up).  A sherd
    is turned round the axis so that its exterior faces the viewer and lies
    wholly on the elevation's side: the end of its arc nearest the profile
    on the centre line.
    """
    from stoneline.drawing.views import Frame, object_frame
    from stoneline.geometry.revolution import axis_frame, cylindrical

    rev = vessel.revolution
    up = rev.axis
    e1, e2, _ = axis_frame(up)
    if vessel.base_present or vessel.rim_fraction is not None and vessel.rim_fraction > 0.9:
        return object_frame(points, up=up, front=e1)
    _, _, theta = cylindrical(points, rev.axis, rev.point)
    mid = np.angle(np.mean(np.exp(1j * theta)))  # the sherd's middle, round the axis
    rel = np.angle(np.exp(1j * (theta - mid)))
    start = mid + (rel.min() if side == "left" else rel.max())
    toward = np.cos(start) * e1 + np.sin(start) * e2
    return Frame(right=np.cross(up, toward), up=up, toward=toward,
                 rule="up along the vessel's axis, rim up; the sherd's exterior facing the viewer")


def clip_side(line: np.ndarray, h0: float, sign: float) -> list:
    """The runs of a 2D polyline on one side of the vertical ``h = h0`` (``sign`` +1: right, -1: left)."""
    p = np.asarray(line, dtype=np.float64)
    s = sign * (p[:, 0] - h0)
    inside = s >= 0
    if inside.all():
        return [p]
    runs, cur = [], []
    for k in range(len(p)):
        if k and inside[k] != inside[k - 1]:  # the crossing point ends or starts a run
            t = s[k - 1] / (s[k - 1] - s[k])
            x = p[k - 1] + t * (p[k] - p[k - 1])
            cur.append(x)
            if not inside[k]:
                runs.append(np.array(cur))
                cur = []
        if inside[k]:
            cur.append(p[k])
    if len(cur) >= 2:
        runs.append(np.array(cur))
    return [r for r in runs if len(r) >= 2]


def _behind(points, polylines, origin, toward):
    """Which points lie behind the plane through the axis that faces the viewer, and the lines' runs behind it."""
    keep = (points - origin) @ toward < 0
    runs = []
    for pl in polylines:
        back = (pl.points - origin) @ toward < 0
        if not back.any():
            continue
        edges = np.flatnonzero(np.diff(back.astype(np.int8)) != 0) + 1
        for part, b in zip(np.split(pl.points, edges), np.split(back, edges)):
            if b[0] and len(part) >= 2:
                runs.append(Polyline(part, pl.kind, False))
    return keep, runs


def measure_rows(vessel, units: str) -> list:
    """The title block's two rows of measurements, in the drawing's units."""
    def f(v):
        return f"{v:.1f} {units}" if v is not None else "not present"

    rim = f"Rim diam. {f(vessel.rim_diameter)}"
    if vessel.rim_fraction is not None:
        rim += f" ({100 * vessel.rim_fraction:.0f} % present)"
    rows = [f"{rim}, base diam. {f(vessel.base_diameter)}, max. diam. {f(vessel.max_diameter)}",
            f"Height {f(vessel.height)}"]
    if vessel.wall_thickness is not None:
        med, lo, hi = vessel.wall_thickness
        rows[-1] += f", wall {med:.1f} {units} ({lo:.1f}-{hi:.1f})"
    return rows


#: A sherd's rim share is drawn as a pie of this share of the rim's diameter, above the rim's end.
PIE_SHARE = 0.08
#: The dots of a sherd's missing rim: this many dashes (and as many gaps) to a radius.
DASHES_PER_RADIUS = 40


def _rim(g, h0: float, level: float, radius: float, side: float, fraction) -> None:
    """The rim's line across the whole diameter.  Of a sherd's, the part of the elevation the sherd does not
    keep is dotted (conjectural), and a pie above its end shows the share of the rim present."""
    whole = fraction is None or fraction >= 0.98
    if whole:
        g.lines.append((np.array([[h0 - radius, level], [h0 + radius, level]]), "OUTLINE"))
        return
    # the sherd stands from the centre line out (vessel_frame): its rim reaches radius sin(arc) across
    reach = radius * np.sin(min(np.pi * fraction * 2, np.pi / 2))
    g.lines.append((np.array([[h0 - side * radius, level], [h0 + side * reach, level]]), "OUTLINE"))
    dash = radius / DASHES_PER_RADIUS  # the conjectural rest of the rim: dotted, on the outline's pen
    for x in np.arange(reach + dash, radius - 0.5 * dash, 2 * dash):
        g.lines.append((np.array([[h0 + side * x, level], [h0 + side * min(x + dash, radius), level]]), "OUTLINE"))
    pie = PIE_SHARE * 2 * radius
    centre = np.array([h0 + side * (radius - pie), level + 2.5 * pie])
    t = np.linspace(0, 2 * np.pi, 73)
    g.lines.append((centre + pie * np.column_stack([np.cos(t), np.sin(t)]), "ANNOTATION"))
    a = np.pi / 2 - np.linspace(0, 2 * np.pi * fraction, max(3, int(72 * fraction) + 2))  # clockwise from the top
    g.filled.append((np.vstack([centre, centre + pie * np.column_stack([np.cos(a), np.sin(a)])]), "ANNOTATION"))
    g.marks.append((centre + [0.0, -1.9 * pie], f"rim {100 * fraction:.0f} %"))


def vessel_view(points_mm, polylines_mm, frame, vessel, spacing_mm: float, radius_mm, *, to_mm: float,
                side: str = "left", fill: str = "solid", normals=None, relief: bool = False, ids=None):
    """The vessel drawing as one :class:`~stoneline.drawing.layout.ViewGeometry` (object mm), and the
    profile in 3D (local coordinates, for sections.ply)."""
    from stoneline.drawing.layout import ViewGeometry, view_geometry

    rev = vessel.revolution
    sign = -1.0 if side == "left" else 1.0  # the profile's side of the centre line
    axis_pt = np.asarray(rev.point, dtype=np.float64) * to_mm
    h0, v0, _ = frame.in_view(frame.coordinates(axis_pt[None]), "front")[0]
    splat = float(np.median(radius_mm))
    full = view_geometry(points_mm, polylines_mm, frame, "front", spacing_mm, radius_mm, splat=splat,
                         normals=normals, relief=relief, ids=ids)
    back, back_lines = _behind(points_mm, polylines_mm, axis_pt, frame.toward)
    radius = np.broadcast_to(np.asarray(radius_mm, dtype=np.float64), (len(points_mm),))
    inside = view_geometry(points_mm[back], back_lines, frame, "front", spacing_mm, radius[back], splat=splat) \
        if np.count_nonzero(back) > 10 else ViewGeometry(name="front")
    g = ViewGeometry(name="vessel", label="profile and elevation")
    for geom, s in ((full, -sign), (inside, sign)):  # the elevation away from the profile; the interior on its side
        # the interior's own silhouette is the section's exterior and the rim: the profile draws those
        for c in geom.outline if geom is full else ():
            g.lines.extend((run, "OUTLINE") for run in clip_side(np.vstack([c, c[:1]]), h0, s))
        for c in geom.inner:
            g.inner.extend(clip_side(c, h0, s))
        for k, (ln, layer) in enumerate(geom.lines):
            for run in clip_side(ln, h0, s):
                if geom is full and k in full.sources:
                    g.sources[len(g.lines)] = full.sources[k]
                g.lines.append((run, layer))
    rz = vessel.profile.rz * to_mm
    lo, hi = v0 + rz[:, 1].min(), v0 + rz[:, 1].max()
    section = np.column_stack([h0 + sign * rz[:, 0], v0 + rz[:, 1]])
    closed = section if len(section) >= 3 else None
    if closed is not None:
        g.lines.append((np.vstack([closed, closed[:1]]), "SECTION"))
        if fill == "solid":
            g.filled.append((closed, "SECTION"))
        elif fill == "hatch":
            g.hatched.append(closed)
    g.lines.append((np.array([[h0, lo], [h0, hi]]), "ANNOTATION"))  # the centre line
    if vessel.base_diameter is not None:
        half = 0.5 * vessel.base_diameter * to_mm
        g.lines.append((np.array([[h0 - half, lo], [h0 + half, lo]]), "OUTLINE"))
    if vessel.rim_diameter is not None:
        _rim(g, h0, hi, 0.5 * vessel.rim_diameter * to_mm, -sign, vessel.rim_fraction)
    drawn = [ln for ln, _ in g.lines] + g.inner
    allpts = np.vstack(drawn)
    g.bounds = (float(allpts[:, 0].min()), float(allpts[:, 1].min()), float(allpts[:, 0].max()),
                float(allpts[:, 1].max()))
    # the profile in 3D, local coordinates: on the cut plane, on the profile's side
    right = frame.right
    prof3d = rev.point + rz[:, 1:2] / to_mm * rev.axis + (sign * rz[:, 0:1] / to_mm) * right
    return g, [Polyline(prof3d, 0, True)] if len(prof3d) >= 2 else []


def vessel_geometry(points, polylines, frame, vessel, to_mm, spacing, local_spacing, *, normals, relief, ids,
                     side, fill):
    """The vessel drawing's one geometry in object mm, and its profile in 3D (local coordinates)."""
    from stoneline.edits import line_ids

    ids = line_ids(polylines) if ids is None else ids
    pts = np.asarray(points, dtype=np.float64) * to_mm
    lines_mm = [Polyline(pl.points * to_mm, pl.kind, pl.closed) for pl in polylines]
    radius = (2.0 * spacing if local_spacing is None else np.asarray(local_spacing)) * to_mm
    g, profile = vessel_view(pts, lines_mm, frame, vessel, spacing * to_mm, radius, to_mm=to_mm, side=side, fill=fill,
                             normals=normals, relief=relief, ids=ids)
    return [g], profile
