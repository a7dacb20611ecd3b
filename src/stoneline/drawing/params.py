"""Parameters of the published drawing (docs/method.md, The drawing)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from stoneline.constraints import Interval, OneOf, Param, Rule, Satisfies, check
from stoneline.errors import InvalidParameterError

__all__ = ["DrawingParams", "parse_pen"]


def _view_names() -> tuple:
    from stoneline.drawing.views import VIEW_NAMES

    return VIEW_NAMES


def _distinct_views(views) -> bool:
    names = _view_names()
    return bool(views) and all(v in names for v in views) and len(set(views)) == len(views)


def _parse_views(text: str) -> tuple:
    from stoneline.drawing.views import parse_views

    return parse_views(text)


def _parse_scale(text: str) -> float:
    from stoneline.drawing.layout import parse_scale

    return parse_scale(text)


def _units() -> tuple:
    from stoneline.drawing.layout import UNITS_MM

    return tuple(UNITS_MM)


def _papers() -> tuple:
    from stoneline.drawing.layout import PAPERS

    return (*PAPERS, "fit")


def _default_weights() -> dict:
    from stoneline.drawing.sheet import DEFAULT_WEIGHTS

    return DEFAULT_WEIGHTS


def parse_pen(text: str) -> tuple:
    """``outline=0.5,valley=0.13`` -> (("OUTLINE", 0.5), ("VALLEY", 0.13)); the text of ``--pen``."""
    pairs = []
    for item in str(text).split(","):
        name, _, value = item.partition("=")
        try:
            pairs.append((name.strip().upper(), float(value)))
        except ValueError:
            raise InvalidParameterError(f"pen: expected layer=mm pairs like outline=0.35, got {item!r}",
                                        params=("pen",)) from None
    return tuple(pairs)


def _show_pens(weights) -> str:
    """The printed widths with ``weights`` applied to the sheet's defaults: outline 0.35, ridge 0.25, ..."""
    merged = {**_default_weights(), **dict(weights)}
    return ", ".join(f"{layer.lower()} {mm:g}" for layer, mm in merged.items())


class _Axis(Rule):
    """An axis like ``z`` or ``-y``; the message is :func:`~stoneline.drawing.views.parse_axis`'s."""

    def _error(self, name, value):
        from stoneline.drawing.views import parse_axis

        try:
            parse_axis(value, name)
        except InvalidParameterError as exc:
            return str(exc)
        return None

    def holds(self, value, params) -> bool:
        return self._error("", value) is None

    def message(self, name, value, params) -> str:
        return self._error(name, value)


class _NotParallelToUp(Rule):
    """--front must not be (nearly) parallel to --up."""

    def holds(self, value, params) -> bool:
        from stoneline.drawing.views import parse_axis

        return params.up is None or abs(float(parse_axis(params.up, "") @ parse_axis(value, ""))) <= 0.5

    def message(self, name, value, params) -> str:
        up = type(params).constraints["up"].name("up")
        return f"{name} {value} must not be parallel to {up} {params.up}"

    def names(self, params) -> tuple:
        return (type(params).constraints["up"].name("up"),)


class _PenWidths(Rule):
    """(layer, mm) pairs: known layers, widths in (0, 5] mm."""

    def _error(self, name, weights):
        known = _default_weights()
        for layer, mm in weights:
            if layer not in known:
                return f"{name}: unknown layer {layer!r}; expected one of {', '.join(k.lower() for k in known)}"
            if not (np.isfinite(mm) and 0 < mm <= 5):
                return f"{name}: the {layer.lower()} width must be in (0, 5] mm, got {mm!r}"
        return None

    def holds(self, value, params) -> bool:
        try:
            return self._error("", value) is None
        except (TypeError, ValueError):
            return False

    def message(self, name, value, params) -> str:
        try:
            return self._error(name, value)
        except (TypeError, ValueError):
            return f"{name} must be (layer, mm) pairs, got {value!r}"


def _shadings() -> tuple:
    from stoneline.drawing.layout import SHADINGS

    return SHADINGS


def _a_section(v) -> bool:
    from stoneline.drawing.section import parse_sections

    try:
        parse_sections(v)
    except InvalidParameterError:
        return False
    return isinstance(v, str)


def _a_text(v) -> bool:
    return isinstance(v, str) and 0 < len(v) <= 200 and v.isprintable()


_TEXT = Satisfies(_a_text, "printable text of 1-200 characters")


@dataclass(frozen=True)
class DrawingParams:
    """Parameters of the published drawing (docs/method.md, The drawing).

    Parameters
    ----------
    views : tuple of str, default=("front", "left")
        Standard views, laid out in first-angle projection.
    up, front : str or None, default=None
        Axes like ``z`` or ``-y`` in the input's coordinates.  None: up is +z
        for scans and, for meshes, the file axis closest to the longest
        principal axis; front is the horizontal side with the largest
        silhouette (see :func:`stoneline.drawing.views.object_frame`).
    units : {"mm", "cm", "m"} or None, default=None
        The input's unit; None = guessed from the extent (and warned about).
    scale : float or None, default=None
        N of 1:N; None = the largest standard scale that fits the paper.
    paper : {"A4", "A3", "A2", "fit"}, default="A4"
    weights : tuple of (layer, mm) pairs, default=()
        Printed line widths overriding the defaults (outline 0.35, ridge
        0.25, valley 0.18, boundary 0.25, hidden 0.18 mm).
    shading : {"none", "stipple", "hatch", "render"}, default="none"
        "stipple": vector dots on layer SHADING, denser where the surface is
        darker under a light from the upper left at 45 degrees; "hatch":
        strokes at 45 degrees there, doubled where darkest; "render": a grey
        raster of that light under the lines (and render_<view>.png).
    relief : {"on", "off"}, default="on"
        "on": the demarcating curves of the soft relief inside the outline
        (where the surface turns from convex to concave without a crease;
        :mod:`stoneline.drawing.relief`), on the CONTOUR pen with the
        occluding contours.
    section : str, default="auto"
        Sections drawn beside the views (:mod:`stoneline.drawing.section`):
        "auto" one vertical cut through the object's centre, parallel to the
        side view; "off" none; or ``x=0.5,y=1.2``: planes across file axes
        at those file coordinates.
    vessel : bool, default=False
        The pottery drawing (:mod:`stoneline.drawing.vessel`): the object
        stood on its axis of revolution, rim up, the profile in section on
        one side of a centre line and the exterior on the other, with the
        measurements; ``views`` and ``section`` do not apply.  An object
        that is no surface of revolution is refused.
    profile_side : {"left", "right"}, default="left"
        The profile's side of the centre line (left by the convention).
    vessel_fill : {"solid", "hatch", "none"}, default="solid"
        How the profile's section is filled.
    unroll : {"off", "auto", "cylinder", "cone"}, default="off"
        A rollout of a cylindrical or conical surface (:mod:`stoneline.drawing.rollout`):
        rollout.svg, .pdf and .dxf, unrolled at true scale.  "auto" unrolls
        what fits either within 3 % of its radius and skips the rest with a
        warning; "cylinder" or "cone" refuses what does not fit.
    seam : float or None, default=None
        Where the rollout is cut, in degrees round the axis; None: where the
        fewest lines cross.
    title, object_id, site, author, date : str or None, default=None
        The title block (title: the input's file name when None) and the
        metadata of every drawing file (SVG Dublin Core, PDF document info,
        DXF custom properties) and of report.json.
    """

    views: tuple = ("front", "left")
    up: str | None = None
    front: str | None = None
    units: str | None = None
    scale: float | None = None
    paper: str = "A4"
    weights: tuple = ()
    section: str = "auto"
    relief: str = "on"
    shading: str = "none"
    vessel: bool = False
    profile_side: str = "left"
    vessel_fill: str = "solid"
    unroll: str = "off"
    seam: float | None = None
    title: str | None = None
    object_id: str | None = None
    site: str | None = None
    author: str | None = None
    date: str | None = None

    #: The constraint table: validation, command-line options and help (:mod:`stoneline.constraints`).
    constraints: ClassVar[dict] = {
        "views": Param((Satisfies(_distinct_views, lambda: "distinct names of " + ", ".join(_view_names())),),
                       lambda: "comma list of " + ", ".join(_view_names()), parse=_parse_views),
        "up": Param((_Axis(),), "the object's up axis, e.g. z or -y",
                    none="z for scans, the principal axis for meshes"),
        "front": Param((_Axis(), _NotParallelToUp()), "axis from the object toward the front viewer",
                       none="the side with the largest silhouette"),
        "units": Param((OneOf(_units),), "the input's unit", none="guessed from the extent, with a warning"),
        "scale": Param((Interval(0, says="positive"),), "drawing scale like 1:5 or 2:1", parse=_parse_scale,
                       none="the largest that fits the paper"),
        "paper": Param((OneOf(_papers),), "sheet size"),
        "weights": Param((_PenWidths(),), "printed line widths in mm, e.g. outline=0.5,valley=0.13", flag="--pen",
                         parse=parse_pen, display=_show_pens),
        "section": Param((Satisfies(_a_section, "auto, off or AXIS=VALUE,... (x=0.5)"),),
                         "sections beside the views: auto = a vertical cut through the centre, parallel to the "
                         "side view; off; or planes across file axes, e.g. x=0.5,y=1.2"),
        "relief": Param((OneOf(("on", "off")),), "demarcating curves of the soft relief (convex turning "
                        "concave without a crease) on the CONTOUR pen"),
        "shading": Param((OneOf(_shadings),), "shading of the views under a light from the upper left: stipple = "
                         "dots, hatch = strokes, render = a grey raster under the lines"),
        "vessel": Param((Satisfies(lambda v: isinstance(v, bool), "True or False"),),
                        "the pottery drawing: stood on its axis, rim up, the profile in section beside a centre "
                        "line and the exterior on the other side, with the measurements"),
        "profile_side": Param((OneOf(("left", "right")),), "the vessel profile's side of the centre line"),
        "vessel_fill": Param((OneOf(("solid", "hatch", "none")),), "how the vessel profile's section is filled"),
        "unroll": Param((OneOf(("off", "auto", "cylinder", "cone")),),
                        "a rollout (rollout.svg, .pdf, .dxf) of a cylindrical or conical surface at true scale: "
                        "auto = where one fits"),
        "seam": Param((Interval(-360, 360, closed="both", says="degrees in [-360, 360]"),),
                      "where the rollout is cut, in degrees round the axis", none="where the fewest lines cross",
                      metavar="DEGREES"),
        "title": Param((_TEXT,), "the drawing's title (title block and metadata)", none="the input's file name"),
        "object_id": Param((_TEXT,), "the object's catalogue or inventory number", none="none"),
        "site": Param((_TEXT,), "the site or collection", none="none"),
        "author": Param((_TEXT,), "who made the drawing", none="none"),
        "date": Param((_TEXT,), "the drawing's date, e.g. 2026-12-17", none="none"),
    }

    def __post_init__(self):
        check(self)
