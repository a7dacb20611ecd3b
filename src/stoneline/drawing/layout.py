"""Compose the drawing sheet: views, visibility, outlines, scale, scale bar.

:func:`compose_sheet` takes the cloud and its 3D feature lines and returns a
:class:`~stoneline.drawing.sheet.Sheet` in printed millimetres; the writers
in :mod:`stoneline.drawing.render` only translate it.

Views are placed in first-angle projection (the European convention of
archaeological drawings): the view from the left is drawn to the right of
the front view, the view from the right to its left, the top view below it,
the bottom view above it, and the back view at the far right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stoneline.drawing.relief import demarcating_curves
from stoneline.drawing.section import hatch
from stoneline.drawing.shading import hatch_shade, render_image, stipple
from stoneline.drawing.sheet import DEFAULT_WEIGHTS, Fill, Label, Sheet, Stroke, ViewBox, scale_text
from stoneline.drawing.views import Frame
from stoneline.drawing.visibility import depth_buffer, outline_contours, shade_map, split_visible_lines
from stoneline.errors import InvalidParameterError
from stoneline.geometry.lines import Polyline
from stoneline.labels import KIND_LAYERS, RIDGE, VALLEY
from stoneline.method.curves import simplify_polyline, smooth_polyline

#: Millimetres per input unit.
UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
#: Paper sizes (portrait width, height) in mm.
PAPERS = {"A4": (210.0, 297.0), "A3": (297.0, 420.0), "A2": (420.0, 594.0)}
#: Standard scale denominators, largest scale first (0.1 = 10:1 enlargement).
STANDARD_SCALES = (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000, 2000, 2500, 5000, 10000)
#: Grid cell (column, row) of each view in the first-angle arrangement.
FIRST_ANGLE = {"bottom": (1, 0), "right": (0, 1), "front": (1, 1), "left": (2, 1), "back": (3, 1), "top": (1, 2)}

MARGIN = 12.0  # mm of paper around the drawing
HATCH_STEP = 1.2  # mm of paper between a section's hatch lines
SHADINGS = ("none", "stipple", "hatch", "render")
GAP = 15.0  # mm of paper between views
FOOTER = 24.0  # mm of paper under the views for the scale bar and the title
MIN_FIT_WIDTH = 130.0  # mm: a "fit" sheet still holds the footer side by side
MAX_FIT_SIDE = 5000.0  # mm: larger "fit" sheets are refused (no printer or viewer takes them)


def guess_units(extent: float) -> str:
    """The input's likely unit from its largest extent: sculptures are 5 cm to 20 m."""
    return "m" if extent < 20.0 else "mm"


def parse_scale(text: str) -> float:
    """``1:5`` → 5.0, ``2:1`` → 0.5; an error naming ``scale`` otherwise."""
    try:
        a, b = (float(x) for x in str(text).split(":"))
    except ValueError:
        raise InvalidParameterError(f"scale must look like 1:5 or 2:1, got {text!r}", params=("scale",)) from None
    if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
        raise InvalidParameterError(f"scale must look like 1:5 or 2:1, got {text!r}", params=("scale",))
    return b / a


@dataclass
class ViewGeometry:
    """One view in object millimetres (h right, v up), before placement."""

    name: str
    outline: list = field(default_factory=list)  # (k, 2) closed contours
    inner: list = field(default_factory=list)  # (k, 2) open chains
    lines: list = field(default_factory=list)  # ((k, 2), layer)
    sources: dict = field(default_factory=dict)  # index in lines -> the id of the 3D line it is a run of
    bounds: tuple = (0.0, 0.0, 0.0, 0.0)  # h0, v0, h1, v1
    hatched: list = field(default_factory=list)  # (k, 2) closed profiles hatched on the sheet (a section's)
    filled: list = field(default_factory=list)  # ((k, 2) closed polygon, layer) filled solid: a pottery section
    marks: list = field(default_factory=list)  # ((2,) position, text): a cut line's letters
    shade: tuple | None = None  # (intensity (ny, nx), h0, v0, cell): the light on the view's surface
    label: str = ""  # the name printed under the view (default: its name)


def view_geometry(points_mm: np.ndarray, polylines_mm: list, frame: Frame, view: str, spacing_mm: float,
                  radius_mm, *, coords: np.ndarray | None = None, line_coords: list | None = None,
                  splat: float | None = None, normals: np.ndarray | None = None,
                  shading: bool = False, relief: bool = False, ids=None) -> ViewGeometry:
    """Project, splat, outline and split the lines of one view (object mm).

    ``coords`` (``frame.coordinates(points_mm)``), ``line_coords`` (the same
    of each polyline, closed ones with their first vertex repeated at the
    end) and ``splat`` (the median of ``radius_mm``) may be given when
    several views are drawn: they are the same for all.  ``normals`` with
    ``shading``: the points' normals, for the light on the view
    (:func:`~stoneline.drawing.visibility.shade_map`); with ``relief``, for
    the demarcating curves of its soft relief
    (:func:`~stoneline.drawing.relief.demarcating_curves`, on the CONTOUR
    pen beside the occluding contours), at a width of two splat radii.
    ``ids``: the polylines' ids, which the runs of each keep (``sources``).
    """
    hvd = frame.project(points_mm, view) if coords is None else frame.in_view(coords, view)
    cell = 0.75 * spacing_mm
    buf = depth_buffer(hvd, radius_mm, cell)
    # holes smaller than a disc of 4 spacings are gaps of the sampling, not of the object
    splat = float(np.median(radius_mm)) if splat is None else float(splat)
    outer, inner = outline_contours(buf, jump=10.0 * spacing_mm, close=2, splat=splat,
                                    min_cells=int(np.pi * (4.0 * spacing_mm / buf.cell) ** 2))
    smooth = [simplify_polyline(smooth_polyline(c, 3, closed=True), 0.25 * buf.cell, closed=True) for c in outer]
    inner = [simplify_polyline(smooth_polyline(c, 2), 0.25 * buf.cell) for c in inner]
    tol = 4.0 * spacing_mm  # with the slope allowance of split_visible (docs/drawing.md)
    if line_coords is None:
        line_hvd = [frame.project(pl.points if not pl.closed else np.vstack([pl.points, pl.points[:1]]), view)
                    for pl in polylines_mm]
    else:
        line_hvd = [frame.in_view(c, view) for c in line_coords]
    lines, sources = [], {}
    # the runs keep the line's vertices and their ends: the samples between lie on its segments
    for k, (pl, runs) in enumerate(zip(polylines_mm, split_visible_lines(line_hvd, buf, tol, splat=splat,
                                                                          compact=True))):
        for run, visible in runs:
            if ids is not None:
                sources[len(lines)] = ids[k]
            lines.append((run, KIND_LAYERS[pl.kind] if visible else "HIDDEN"))
    # the drawn geometry sets the view's extent (stray points dropped from the outline do not)
    drawn = smooth + inner + [ln for ln, _ in lines]
    allpts = np.vstack(drawn) if drawn else hvd[:, :2]
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    shade = shade_map(hvd, frame.project(normals, view), buf, tol) if shading and normals is not None else None
    if relief and normals is not None:  # the soft relief: demarcating curves on the CONTOUR pen
        creases = [ln for ln, layer in lines if layer in (KIND_LAYERS[RIDGE], KIND_LAYERS[VALLEY])]
        inner += [simplify_polyline(smooth_polyline(c_, 2), 0.25 * buf.cell)
                  for c_ in demarcating_curves(hvd, frame.project(normals, view), buf, tol, 2.0 * splat,
                                               creases=creases)]
    return ViewGeometry(name=view, outline=smooth, inner=inner, lines=lines, sources=sources, shade=shade,
                        bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))


def section_geometry(frame: Frame, name: str, view: str, origin, normal, profiles: list, *,
                     to_mm: float = 1.0) -> ViewGeometry:
    """A section's geometry in object mm: its profiles seen in ``view``, the closed ones hatched."""
    lines, hatched = [], []
    for pl in profiles:
        hv = frame.project(np.asarray(pl.points, dtype=np.float64) * to_mm, view)[:, :2]
        lines.append((np.vstack([hv, hv[:1]]) if pl.closed else hv, "SECTION"))
        if pl.closed:
            hatched.append(hv)
    allpts = np.vstack([ln for ln, _ in lines]) if lines else np.zeros((1, 2))
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    return ViewGeometry(name=f"section {name}", lines=lines, hatched=hatched,
                        bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
                        label=f"section {name}-{name}")


def _mark_cut(geoms: list, frame: Frame, cut: tuple, to_mm: float) -> None:
    """The cut's trace on the front view (where it crosses it): a line past the view, a letter at each end."""
    name, _, origin, normal, _ = cut
    front = next((g for g in geoms if g.name == "front"), None)
    if front is None:
        return
    h, v, _ = frame.axes("front")
    n = np.asarray(normal, dtype=np.float64)
    across = np.array([n @ h, n @ v])
    if not np.linalg.norm(across) > 0.5:  # the plane is (nearly) the view's own: no trace
        return
    across /= np.linalg.norm(across)
    along = np.array([-across[1], across[0]])
    o = np.asarray(origin, dtype=np.float64) * to_mm
    c = np.array([o @ h, o @ v])
    h0, v0, h1, v1 = front.bounds
    reach = 0.54 * (abs(along[0]) * (h1 - h0) + abs(along[1]) * (v1 - v0))  # just past the view
    centre = np.array([(h0 + h1) / 2, (v0 + v1) / 2])
    mid = c + along * ((centre - c) @ along)
    ends = np.array([mid - reach * along, mid + reach * along])
    front.lines.append((ends, "ANNOTATION"))
    front.marks.extend([(ends[0] - 0.04 * reach * along, name), (ends[1] + 0.04 * reach * along, name)])


def _grid(views: list) -> tuple[dict, dict, dict]:
    """Column widths and row heights (object mm) and each view's (col, row), compacted."""
    place = {g.name: FIRST_ANGLE.get(g.name) for g in views}
    extra = [g.name for g in views if place[g.name] is None]  # sections: beside the views, in the front's row
    for k, name in enumerate(extra):
        place[name] = (max(c for c, _ in FIRST_ANGLE.values()) + 1 + k, FIRST_ANGLE["front"][1])
    cols = sorted({place[g.name][0] for g in views})
    rows = sorted({place[g.name][1] for g in views})
    cell = {g.name: (cols.index(place[g.name][0]), rows.index(place[g.name][1])) for g in views}
    width = {c: 0.0 for c in range(len(cols))}
    height = {r: 0.0 for r in range(len(rows))}
    for g in views:
        c, r = cell[g.name]
        width[c] = max(width[c], g.bounds[2] - g.bounds[0])
        height[r] = max(height[r], g.bounds[3] - g.bounds[1])
    return width, height, cell


def _content_size(width: dict, height: dict, n: float) -> tuple[float, float]:
    """Paper size of the views at 1:n, gaps included (mm)."""
    return (sum(width.values()) / n + GAP * (len(width) - 1),
            sum(height.values()) / n + GAP * (len(height) - 1))


def choose_scale(width: dict, height: dict, paper: str) -> tuple[float, float, float]:
    """The largest standard scale at which the views fit on ``paper`` (either orientation).

    Returns (n, sheet width, sheet height).
    """
    pw, ph = PAPERS[paper]
    for n in STANDARD_SCALES:
        cw, ch = _content_size(width, height, n)
        for W, H in ((ph, pw), (pw, ph)):  # landscape first
            if cw <= W - 2 * MARGIN and ch <= H - 2 * MARGIN - FOOTER:
                return float(n), W, H
    raise InvalidParameterError(f"paper {paper}: the object does not fit even at 1:{STANDARD_SCALES[-1]}",
                                params=("paper",))


def _nice_length(limit: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``limit`` (> 0)."""
    limit = max(float(limit), 1e-9)
    k = math.floor(math.log10(limit))
    for m in (5, 2, 1):
        if m * 10 ** k <= limit:
            return m * 10.0 ** k
    return 10.0 ** k


def _length_label(mm: float) -> tuple[float, str]:
    """A length in mm as (value, unit) in the unit a reader expects."""
    if mm >= 1000:
        return mm / 1000, "m"
    if mm >= 10:
        return mm / 10, "cm"
    return mm, "mm"


def scale_bar(x: float, y: float, n: float, max_paper: float) -> tuple[list, list, float]:
    """Strokes and labels of a scale bar starting at (x, y) on the sheet.

    The bar is a round length L of the object (1, 2 or 5 x 10^k mm) whose
    printed length L / n is at most ``max_paper`` mm, cut in 5 (or 4, 2)
    segments with ticks, labelled 0 and L in cm, m or mm.

    Returns (strokes, labels, printed length in mm).
    """
    L = _nice_length(max_paper * n)
    paper = L / n
    lead = int(str(f"{L:e}")[0])
    parts = {1: 5, 2: 4, 5: 5}.get(lead, 5)
    strokes = [Stroke(np.array([[x, y], [x + paper, y]]), "ANNOTATION")]
    for k in range(parts + 1):
        xx = x + paper * k / parts
        tick = 2.0 if k in (0, parts) else 1.2
        strokes.append(Stroke(np.array([[xx, y], [xx, y - tick]]), "ANNOTATION"))
    # alternate thick segments make the bar readable at a glance
    for k in range(0, parts, 2):
        a, b = x + paper * k / parts, x + paper * (k + 1) / parts
        for off in (-0.4, -0.8):
            strokes.append(Stroke(np.array([[a, y + off], [b, y + off]]), "ANNOTATION"))
    value, unit = _length_label(L)
    labels = [Label(x, y + 4.5, "0", 2.5, "middle"),
              Label(x + paper, y + 4.5, f"{value:g} {unit}", 2.5, "middle")]
    return strokes, labels, paper


def compose_sheet(points: np.ndarray, polylines: list, frame: Frame, *, views=("front", "left"),
                  units: str = "mm", scale: float | None = None, paper: str = "A4", spacing: float,
                  local_spacing=None, weights: dict | None = None, title: str = "",
                  metadata: dict | None = None, title_block: dict | None = None,
                  sections: list | None = None, shading: str = "none", relief: bool = False,
                  normals=None, line_ids=None, vessel=None, vessel_side: str = "left",
                  vessel_fill: str = "solid") -> Sheet:
    """Lay the requested views out on one sheet at a standard scale.

    Parameters
    ----------
    points : (n, 3) float ndarray
        The cloud (finite), in the input's units and local coordinates.
    polylines : list of Polyline
        3D feature lines in the same coordinates.
    frame : Frame
    views : sequence of str, default=("front", "left")
    units : {"mm", "cm", "m"}
        The input's unit.
    scale : float or None
        Denominator N of 1:N; None = the largest standard scale that fits.
    paper : {"A4", "A3", "A2", "fit"}
        "fit": a sheet just large enough for the views at ``scale``
        (default 1:1 in that case).
    spacing : float
        Mean point spacing (input units).
    local_spacing : (n,) float ndarray, optional
        Per-point splat radius (input units); default 2 x ``spacing``.
    weights : dict, optional
        Printed line widths in mm per layer (defaults: DEFAULT_WEIGHTS).
    title : str
        The block's title when ``title_block`` gives none (the input's name).
    metadata : dict, optional
    title_block : dict, optional
        The title block's fields: title, object_id, site, author, date.
    sections : list of (name, view, origin, normal, profiles), optional
        Cuts drawn beside the views (:func:`section_geometry`): the view
        they are seen in, a point of the plane and its normal (to mark the
        cut on the front view), and the profile polylines (local coordinates).
    shading : {"none", "stipple", "hatch", "render"}, default="none"
        "stipple": dots on layer SHADING, denser where the surface is darker
        under a light from the upper left at 45 degrees (``normals`` needed);
        "hatch": strokes at 45 degrees there instead, doubled where darkest;
        "render": a grey raster of that light under the lines of each view
        (``sheet.images``).
    relief : bool, default=False
        Draw the demarcating curves of the soft relief (``normals`` needed)
        on the CONTOUR pen (:mod:`stoneline.drawing.relief`).
    normals : (n, 3) float ndarray, optional
        The points' normals, for the shading and the relief.
    line_ids : list of str, optional
        The id each polyline's strokes name (default: :func:`stoneline.edits.line_ids`).
    vessel : Vessel, optional
        Draw the pottery drawing of this vessel (:mod:`stoneline.drawing.vessel`)
        instead of ``views``; its profile becomes ``sheet.sections`` and its
        measurements rows of the title block.
    vessel_side : {"left", "right"}, default="left"
        The profile's side of the centre line.
    vessel_fill : {"solid", "hatch", "none"}, default="solid"
        How the profile's section is filled.

    Returns
    -------
    Sheet
    """
    if units not in UNITS_MM:
        raise InvalidParameterError(f"units must be one of mm, cm, m, got {units!r}", params=("units",))
    if paper not in PAPERS and paper != "fit":
        raise InvalidParameterError(f"paper must be one of {', '.join(PAPERS)}, fit, got {paper!r}",
                                    params=("paper",))
    if shading not in SHADINGS:
        raise InvalidParameterError(f"shading must be one of {', '.join(SHADINGS)}, got {shading!r}",
                                    params=("shading",))
    profile = []
    if vessel is not None:
        from stoneline.drawing.vessel import vessel_geometry

        geoms, profile = vessel_geometry(points, polylines, frame, vessel, UNITS_MM[units], spacing, local_spacing,
                                         normals=normals, relief=relief, ids=line_ids, side=vessel_side,
                                         fill=vessel_fill)
        views = ("vessel",)
    else:
        geoms = _view_geometries(points, polylines, frame, views, UNITS_MM[units], spacing, local_spacing,
                                 normals=normals, shading=shading != "none", relief=relief, ids=line_ids)
    for cut in sections or ():
        geoms.append(section_geometry(frame, *cut, to_mm=UNITS_MM[units]))
        _mark_cut(geoms, frame, cut, UNITS_MM[units])
    width, height, cell = _grid(geoms)
    n, W, H = _sheet_size(width, height, scale, paper)
    cw, ch = _content_size(width, height, n)
    x0 = (W - cw) / 2
    y0 = MARGIN + (H - 2 * MARGIN - FOOTER - ch) / 2
    col_x = np.r_[0.0, np.cumsum([width[c] / n + GAP for c in sorted(width)])] + x0
    row_y = np.r_[0.0, np.cumsum([height[r] / n + GAP for r in sorted(height)])] + y0
    sheet = Sheet(width=float(W), height=float(H), scale=n, weights=dict(weights or DEFAULT_WEIGHTS),
                  metadata=dict(metadata or {}))
    for g in geoms:
        c, r = cell[g.name]
        _place_view(sheet, g, col_x[c], row_y[r], width[c] / n, height[r] / n, shading)
    rows = []
    if vessel is not None:
        from stoneline.drawing.vessel import measure_rows

        sheet.sections = profile
        rows = measure_rows(vessel, units)
    _add_footer(sheet, title, title_block, views, rows)
    return sheet


def _view_geometries(points, polylines, frame: Frame, views, to_mm: float, spacing: float,
                     local_spacing, normals=None, shading: bool = False,
                     relief: bool = False, ids=None) -> list[ViewGeometry]:
    """Each view's geometry in object millimetres; every run of a line keeps the line's id (``ids``)."""
    from stoneline.edits import line_ids

    ids = line_ids(polylines) if ids is None else ids
    pts = np.asarray(points, dtype=np.float64) * to_mm
    lines_mm = [Polyline(pl.points * to_mm, pl.kind, pl.closed) for pl in polylines]
    radius = (2.0 * spacing if local_spacing is None else np.asarray(local_spacing)) * to_mm
    # one projection onto the frame serves every view (each view permutes and signs its columns)
    coords = frame.coordinates(pts)
    line_coords = [frame.coordinates(pl.points if not pl.closed else np.vstack([pl.points, pl.points[:1]]))
                   for pl in lines_mm]
    splat = float(np.median(radius))
    return [view_geometry(pts, lines_mm, frame, v, spacing * to_mm, radius, coords=coords, line_coords=line_coords,
                          splat=splat, normals=normals, shading=shading, relief=relief, ids=ids) for v in views]


def _sheet_size(width: dict, height: dict, scale: float | None, paper: str) -> tuple[float, float, float]:
    """``(n, W, H)``: the scale denominator and the sheet's size in mm (the views fit, or an error says why not)."""
    if paper == "fit":
        n = float(scale) if scale is not None else 1.0
        cw, ch = _content_size(width, height, n)
        # never narrower than the footer needs (scale bar, scale, title)
        W, H = max(cw + 2 * MARGIN, MIN_FIT_WIDTH), max(ch, 10.0) + 2 * MARGIN + FOOTER
        if max(W, H) > MAX_FIT_SIDE:
            raise InvalidParameterError(
                f"scale {scale_text(n)} with paper fit needs a {W:.0f} x {H:.0f} mm sheet "
                f"(more than {MAX_FIT_SIDE:.0f} mm a side); choose a smaller scale", params=("scale", "paper"))
        return n, W, H
    if scale is None:
        return choose_scale(width, height, paper)
    n = float(scale)
    cw, ch = _content_size(width, height, n)
    pw, ph = PAPERS[paper]
    fits = [(W_, H_) for W_, H_ in ((ph, pw), (pw, ph))
            if cw <= W_ - 2 * MARGIN and ch <= H_ - 2 * MARGIN - FOOTER]
    if not fits:
        raise InvalidParameterError(
            f"scale {scale_text(n)}: the views need {cw:.0f} x {ch:.0f} mm, more than the {paper} sheet; "
            "choose a smaller scale, a larger paper or paper fit", params=("scale", "paper", "paper"))
    return (n, *fits[0])


def _place_view(sheet: Sheet, g: ViewGeometry, cell_x: float, cell_y: float, cell_w: float, cell_h: float,
                shading: str = "none") -> None:
    """Add view ``g`` to the sheet, centred in its grid cell (top-left ``cell_x, cell_y``, size in mm on paper).

    Strokes go hidden lines first, then visible lines, the outline and the
    inner contours; then the view's box and its name under it.
    """
    n = sheet.scale
    gw, gh = (g.bounds[2] - g.bounds[0]) / n, (g.bounds[3] - g.bounds[1]) / n
    left = cell_x + (cell_w - gw) / 2
    top = cell_y + (cell_h - gh) / 2
    ox = left - g.bounds[0] / n
    oy = top + g.bounds[3] / n

    def to_sheet(hv):
        out = np.empty((len(hv), 2))
        np.add(ox, hv[:, 0] / n, out=out[:, 0])
        np.subtract(oy, hv[:, 1] / n, out=out[:, 1])
        return out

    for k, (ln, layer) in enumerate(g.lines):
        if layer == "HIDDEN":
            sheet.strokes.append(Stroke(to_sheet(ln), layer, line=g.sources.get(k, "")))
    for k, (ln, layer) in enumerate(g.lines):
        if layer != "HIDDEN":
            sheet.strokes.append(Stroke(to_sheet(ln), layer, line=g.sources.get(k, "")))
    for c_ in g.outline:
        sheet.strokes.append(Stroke(to_sheet(c_), "OUTLINE", closed=True))
    for c_ in g.inner:  # occluding contours inside the outline (depth jumps): the CONTOUR pen
        sheet.strokes.append(Stroke(to_sheet(c_), "CONTOUR"))
    if g.shade is not None and shading == "stipple":
        sheet.strokes.extend(stipple(g, to_sheet, (left, top, left + gw, top + gh), n))
    if g.shade is not None and shading == "hatch":
        sheet.strokes.extend(hatch_shade(g, to_sheet, (left, top, left + gw, top + gh), n))
    if g.shade is not None and shading == "render":
        sheet.images.append(render_image(g, to_sheet, (left, top, left + gw, top + gh), n))
    for poly, layer in g.filled:  # a pottery section: solid
        sheet.fills.append(Fill(to_sheet(poly), layer))
    for poly in g.hatched:  # the cut's conventional 45 degree hatching, 1.2 mm apart on paper
        sheet.strokes.extend(Stroke(seg, "SECTION") for seg in hatch(to_sheet(poly), HATCH_STEP))
    caption = top + gh + 6.0
    for where, text in g.marks:
        xy = to_sheet(np.asarray(where, dtype=np.float64).reshape(1, 2))[0]
        sheet.labels.append(Label(float(xy[0]), float(xy[1]), text, 3.0, "middle"))
        caption = max(caption, float(xy[1]) + 4.5)  # clear of a cut line's letter (3 mm text)
    sheet.views.append(ViewBox(g.name, (float(ox), float(oy)), (left, top, left + gw, top + gh)))
    sheet.labels.append(Label(left + gw / 2, caption, g.label or g.name, 3.0, "middle"))


TITLE_FIELDS = ("title", "object_id", "site", "author", "date")


def _block_rows(block: dict) -> list:
    """The rows under the title: the catalogue number, the site, who drew it and when (those given)."""
    rows = [f"{caption}: {block[key]}" for key, caption in (("object_id", "Object"), ("site", "Site"))
            if block.get(key)]
    who = ", ".join(v for v in (block.get("author"), block.get("date")) if v)
    if who:
        rows.append(("Drawn by: " if block.get("author") else "Date: ") + who)
    return rows


def _text_width(text: str, size: float) -> float:
    """About how wide a line of text is on paper (mm), for sizing the block: 0.85 cap heights a character."""
    return 0.85 * size * len(text)


def _add_footer(sheet: Sheet, title: str, block: dict | None = None, views=(), extra=()) -> None:
    """The footer: a scale bar (left) and the title block (right).

    The block holds the title, the fields of ``block`` that are given
    (:data:`TITLE_FIELDS`: catalogue number, site, author and date), the
    scale, the views and the software, in a frame on the ANNOTATION layer;
    ``extra`` rows (a vessel's measurements) follow the fields.
    """
    from stoneline import __version__

    W, H, n = sheet.width, sheet.height, sheet.scale
    fy = H - MARGIN - 8.0
    bar_strokes, bar_labels, _ = scale_bar(MARGIN + 2.0, fy, n, min(60.0, (W - 2 * MARGIN) / 3))
    sheet.strokes.extend(bar_strokes)
    sheet.labels.extend(bar_labels)
    block = block or {}
    rows = [(text, 2.2) for text in [*_block_rows(block), *extra]]
    head = (block.get("title") or title, 3.2)
    scale_row = f"Scale {scale_text(n)}"
    tail = f"views: {', '.join(views)}   stoneline {__version__}" if views else f"stoneline {__version__}"
    texts = [head] + rows
    width = max([_text_width(t, s) for t, s in texts] + [_text_width(scale_row, 3.5) + _text_width(tail, 2.0) + 4.0,
                                                         60.0]) + 4.0
    width = min(width, W - 2 * MARGIN - 70.0) if W - 2 * MARGIN > 140.0 else width
    # rows of 3.4 mm under a 4.4 mm title, a rule, then the scale (5.5 mm): at most 21.6 mm, within FOOTER
    pitch, x1, bottom = 3.4, W - MARGIN, H - MARGIN
    height = 4.4 + pitch * len(rows) + 1.5 + 5.5
    x0, top = x1 - width, bottom - height
    rule = top + 4.4 + pitch * len(rows) + 1.5
    sheet.strokes.append(Stroke(np.array([[x0, top], [x1, top], [x1, bottom], [x0, bottom], [x0, top]]),
                                "ANNOTATION"))
    sheet.strokes.append(Stroke(np.array([[x0, rule], [x1, rule]]), "ANNOTATION"))
    if head[0]:
        sheet.labels.append(Label(x0 + 2.0, top + 4.4, head[0], head[1], "start"))
    for k, (text, size) in enumerate(rows):
        sheet.labels.append(Label(x0 + 2.0, top + 4.4 + pitch * (k + 1), text, size, "start"))
    sheet.labels.append(Label(x0 + 2.0, bottom - 1.2, scale_row, 3.5, "start"))
    sheet.labels.append(Label(x1 - 2.0, bottom - 1.2, tail, 2.0, "end"))
