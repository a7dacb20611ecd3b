"""The drawing sheet: one source of truth for the geometry of every 2D output.

A :class:`Sheet` holds what is printed, in millimetres *on the paper*, with
the origin at the sheet's top-left corner and y pointing down (as in SVG).
The SVG, PDF, PNG and DXF writers only translate it; none of them decides
geometry.  The DXF is in the object's real millimetres (1:1, as CAD users
expect): sheet millimetres times the scale denominator, y flipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stoneline.labels import KIND_ACI, KIND_LAYERS, LINE_KINDS

#: Layers, bottom to top, as they are stacked in the SVG and listed in the DXF.
LAYERS = ("SHADING", "HIDDEN", "CONTOUR", "VALLEY", "BOUNDARY", "RIDGE", "OUTLINE", "SECTION", "ANNOTATION")

#: Printed line widths in mm per layer (docs/method.md, The drawing; the issue's defaults).
DEFAULT_WEIGHTS = {
    "OUTLINE": 0.35,
    "RIDGE": 0.25,
    "VALLEY": 0.18,
    "BOUNDARY": 0.25,
    "HIDDEN": 0.18,
    "SHADING": 0.2,
    "CONTOUR": 0.18,
    "SECTION": 0.35,
    "ANNOTATION": 0.18,
}

#: Stroke colours per layer (sRGB hex) for SVG/PDF/PNG: black lines, valleys a
#: dark grey tone (a lighter line than the ridges, as illustrators draw them).
LAYER_COLORS = {
    "OUTLINE": "#000000",
    "RIDGE": "#000000",
    "VALLEY": "#555555",
    "BOUNDARY": "#000000",
    "HIDDEN": "#777777",
    "SHADING": "#000000",
    "CONTOUR": "#333333",
    "SECTION": "#000000",
    "ANNOTATION": "#000000",
}

#: AutoCAD colour index per layer for the DXF (the line kinds' from :data:`stoneline.labels.KIND_ACI`).
LAYER_ACI = {"OUTLINE": 7, **{KIND_LAYERS[k]: KIND_ACI[k] for k in LINE_KINDS}, "HIDDEN": 8, "SHADING": 7,
             "CONTOUR": 7, "SECTION": 7, "ANNOTATION": 7}

#: Dash pattern (mm on paper) of layers drawn dashed; others are continuous.
DASHES = {"HIDDEN": (1.5, 1.0)}


def scale_text(n: float) -> str:
    """The scale ``n`` (object length per paper length) as drawings write it.

    A reduction is ``1:N`` (5.0 → ``1:5``), an enlargement ``N:1`` (0.5 →
    ``2:1``); N is written as an integer when it is one (``1:1000000``), else
    with six significant digits (2.5 → ``1:2.5``).  The sheet's label and the
    SVG, PDF and DXF metadata all use this.
    """
    n = float(n)
    return f"1:{_number(n)}" if n >= 1 else f"{_number(1.0 / n)}:1"


def _number(x: float) -> str:
    return f"{int(x)}" if x.is_integer() else f"{x:.6g}"


@dataclass(frozen=True)
class SheetImage:
    """A raster on the sheet, under the lines: ``rgba`` (h, w, 4) uint8 over the box (x0, y0, x1, y1) in sheet mm.

    ``name``: the view it shades (the file render_<name>.png holds it too).
    """

    name: str
    box: tuple
    rgba: np.ndarray


@dataclass(frozen=True)
class Stroke:
    """A polyline on the sheet.

    Attributes
    ----------
    points : (m, 2) float64 ndarray
        Sheet millimetres, origin top-left, y down; m >= 2.
    layer : str
        One of :data:`LAYERS`.
    closed : bool, default=False
    line : str, default=""
        The id of the 3D feature line it draws (:func:`stoneline.edits.line_id`), if any.
    """

    points: np.ndarray
    layer: str
    closed: bool = False
    line: str = ""


@dataclass(frozen=True)
class Fill:
    """A filled polygon on the sheet, under its layer's strokes (a pottery section's solid black).

    Attributes
    ----------
    points : (m, 2) float64 ndarray
        Sheet millimetres, origin top-left, y down; m >= 3, closed implicitly.
    layer : str
        One of :data:`LAYERS`; filled in the layer's colour.
    """

    points: np.ndarray
    layer: str


@dataclass(frozen=True)
class Label:
    """A line of text on the sheet.

    Attributes
    ----------
    x, y : float
        Anchor in sheet mm (y down); the text's baseline passes through it.
    text : str
    size : float
        Cap height in mm.
    anchor : {"start", "middle", "end"}
        Horizontal alignment at the anchor.
    layer : str, default="ANNOTATION"
    """

    x: float
    y: float
    text: str
    size: float
    anchor: str = "start"
    layer: str = "ANNOTATION"


@dataclass(frozen=True)
class ViewBox:
    """Where one view sits on the sheet (for captions, tests and the DXF).

    ``sheet = origin + (u, -v) / scale`` for view-plane coordinates (u right,
    v up) in millimetres of the object; ``origin`` is the sheet position of
    the view's u = v = 0.
    """

    name: str
    origin: tuple
    bounds: tuple  # (x0, y0, x1, y1) on the sheet, mm


@dataclass
class Sheet:
    """A drawing sheet.

    Attributes
    ----------
    width, height : float
        Paper size in mm.
    scale : float
        The scale denominator N of 1:N (object mm per sheet mm).
    strokes : list of Stroke
    labels : list of Label
    views : list of ViewBox
    weights : dict of str to float
        Printed line width in mm per layer.
    metadata : dict
        Provenance (input, parameters, versions) written into the files.
    sections : list of Polyline
        The section profiles in 3D (local coordinates, kind 0), for sections.ply;
        the sheet's SECTION strokes are drawn from them.
    images : list of SheetImage
        Rasters under every line (``--shading render``): one per view.
    fills : list of Fill
        Filled polygons, each under its layer's strokes.
    """

    width: float
    height: float
    scale: float
    strokes: list = field(default_factory=list)
    labels: list = field(default_factory=list)
    views: list = field(default_factory=list)
    weights: dict = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))
    metadata: dict = field(default_factory=dict)
    sections: list = field(default_factory=list)
    images: list = field(default_factory=list)
    fills: list = field(default_factory=list)

    def layer_strokes(self, layer: str) -> list:
        """The strokes of one layer, in order."""
        return [s for s in self.strokes if s.layer == layer]
