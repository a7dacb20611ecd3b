"""Writing a :class:`~stoneline.drawing.sheet.Sheet` as SVG, PDF, PNG (and, in :mod:`~stoneline.drawing.dxf`, DXF).

The writers only translate the sheet; none of them decides geometry.
Each format has one function that makes the file in memory
(:func:`sheet_svg` str, :func:`sheet_pdf`, :func:`sheet_png` and
:func:`sheet_dxf` bytes) and a ``write_*`` that writes it to a path
atomically (:func:`~stoneline.io.writers.write_output`).  All validate the
sheet first (:class:`InvalidParameterError`, one line, naming the
function) and are deterministic: the same sheet gives byte-identical SVG,
DXF, PDF and PNG (for the same versions of matplotlib and ezdxf).

* SVG: user unit = 1 mm (``width="{W}mm"``, ``viewBox="0 0 W H"``), one
  Inkscape layer per :data:`~stoneline.drawing.sheet.LAYERS` entry, real
  (scaling) stroke widths, coordinates rounded to 0.001 mm.
* PDF/PNG: one matplotlib renderer (``Figure`` without pyplot), vector
  ``LineCollection`` per layer, white background.
* DXF: R2010, model space in the object's real millimetres
  (``x = sheet_x * scale``, ``y = (height - sheet_y) * scale``).

The ``HIDDEN`` layer is off by default in every format (``show_hidden``).
"""

from __future__ import annotations

import json
import math
import os
import re
import threading
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from stoneline.drawing.sheet import DASHES, LAYER_COLORS, LAYERS, Label, Sheet, Stroke, scale_text
from stoneline.errors import InvalidParameterError
from stoneline.io.writers import write_output

__all__ = ["png_bytes", "sheet_pdf", "sheet_png", "sheet_svg", "write_pdf", "write_png", "write_svg"]

#: Cap height / font size of the fonts we draw with (font-size = size / CAP_RATIO).
CAP_RATIO = 0.7

#: Points per sheet millimetre.
PT_PER_MM = 72.0 / 25.4

#: Namespace of the ``<stoneline:run>`` metadata element in the SVG.
SVG_NS_STONELINE = "urn:stoneline:run:1"

_ANCHORS = ("start", "middle", "end")

#: The title block's fields in the standard metadata of each format: (Dublin Core element, DXF / PNG key).
_BLOCK_KEYS = {"title": ("title", "Title"), "object_id": ("identifier", "Object"), "site": ("coverage", "Site"),
               "author": ("creator", "Author"), "date": ("date", "Date")}


def _title_block(sheet: Sheet) -> dict:
    """The title block's fields given (``sheet.metadata["title_block"]``), printable strings only."""
    block = sheet.metadata.get("title_block") if isinstance(sheet.metadata, dict) else None
    if not isinstance(block, dict):
        return {}
    return {k: str(v) for k, v in block.items() if k in _BLOCK_KEYS and v}


def _dublin_core(sheet: Sheet) -> str:
    """The RDF / Dublin Core block of an SVG's metadata (Inkscape's Document Metadata reads it)."""
    block = _title_block(sheet)
    parts = ['<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" '
             'xmlns:dc="http://purl.org/dc/elements/1.1/" xmlns:cc="http://creativecommons.org/ns#">',
             '<cc:Work rdf:about=""><dc:format>image/svg+xml</dc:format>']
    for key, value in block.items():
        element = _BLOCK_KEYS[key][0]
        if element == "creator":
            parts.append(f"<dc:creator><cc:Agent><dc:title>{escape(value)}</dc:title></cc:Agent></dc:creator>")
        else:
            parts.append(f"<dc:{element}>{escape(value)}</dc:{element}>")
    source = sheet.metadata.get("input") if isinstance(sheet.metadata, dict) else None
    if source:
        parts.append(f"<dc:source>{escape(str(source))}</dc:source>")
    parts.append("</cc:Work></rdf:RDF>")
    return "".join(parts)
_INKSCAPE = "http://www.inkscape.org/namespaces/inkscape"
_SODIPODI = "http://sodipodi.sourceforge.net/DTD/sodipodi-0.dtd"
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")

# rcParams (and so matplotlib drawing) are process-global: one render at a time.
_MPL_LOCK = threading.Lock()


# --------------------------------------------------------------- validation


def _finite(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_)) \
        and math.isfinite(float(x))


def _json_default(obj):
    """``json.dumps`` fallback: numpy scalars and arrays, paths."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _check_sheet(func: str, sheet) -> tuple[list, str]:
    """Validate a sheet; return ``(strokes, metadata_json)``.

    ``strokes`` holds ``(points (m, 2) float64, layer, closed)`` with
    ``closed`` normalised to ``closed and m > 2``.
    """
    if not isinstance(sheet, Sheet):
        raise InvalidParameterError(f"{func}: sheet must be a Sheet, found {type(sheet).__name__}")
    for name in ("width", "height", "scale"):
        v = getattr(sheet, name)
        if not _finite(v) or float(v) <= 0:
            raise InvalidParameterError(f"{func}: sheet.{name} must be a finite number > 0, found {v!r}")
    w = sheet.weights
    if not isinstance(w, dict):
        raise InvalidParameterError(f"{func}: sheet.weights must be a dict, found {type(w).__name__}")
    unknown = [k for k in w if k not in LAYERS]
    if unknown:
        raise InvalidParameterError(
            f"{func}: sheet.weights has unknown layer {unknown[0]!r} (layers: {', '.join(LAYERS)})")
    for layer in LAYERS:
        if layer not in w:
            raise InvalidParameterError(f"{func}: sheet.weights has no width for layer {layer!r}")
        if not _finite(w[layer]) or float(w[layer]) <= 0:
            raise InvalidParameterError(
                f"{func}: sheet.weights[{layer!r}] must be a finite width > 0 mm, found {w[layer]!r}")
    strokes = []
    for i, s in enumerate(sheet.strokes):
        if not isinstance(s, Stroke):
            raise InvalidParameterError(f"{func}: sheet.strokes[{i}] must be a Stroke, found {type(s).__name__}")
        if s.layer not in LAYERS:
            raise InvalidParameterError(
                f"{func}: sheet.strokes[{i}].layer must be one of {', '.join(LAYERS)}, found {s.layer!r}")
        try:
            p = np.asarray(s.points, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{func}: sheet.strokes[{i}].points is not numeric") from None
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
            raise InvalidParameterError(
                f"{func}: sheet.strokes[{i}].points must have shape (m >= 2, 2), found {p.shape}")
        if not np.isfinite(p).all():
            raise InvalidParameterError(f"{func}: sheet.strokes[{i}].points holds NaN or infinite values")
        strokes.append((p, s.layer, bool(s.closed) and len(p) > 2))
    for i, lab in enumerate(sheet.labels):
        if not isinstance(lab, Label):
            raise InvalidParameterError(f"{func}: sheet.labels[{i}] must be a Label, found {type(lab).__name__}")
        if lab.layer not in LAYERS:
            raise InvalidParameterError(
                f"{func}: sheet.labels[{i}].layer must be one of {', '.join(LAYERS)}, found {lab.layer!r}")
        if not (_finite(lab.x) and _finite(lab.y)):
            raise InvalidParameterError(
                f"{func}: sheet.labels[{i}] position must be finite, found ({lab.x!r}, {lab.y!r})")
        if not _finite(lab.size) or float(lab.size) <= 0:
            raise InvalidParameterError(
                f"{func}: sheet.labels[{i}].size must be a finite cap height > 0 mm, found {lab.size!r}")
        if lab.anchor not in _ANCHORS:
            raise InvalidParameterError(
                f"{func}: sheet.labels[{i}].anchor must be 'start', 'middle' or 'end', found {lab.anchor!r}")
        if not isinstance(lab.text, str):
            raise InvalidParameterError(
                f"{func}: sheet.labels[{i}].text must be a str, found {type(lab.text).__name__}")
        if _CONTROL.search(lab.text):
            raise InvalidParameterError(
                f"{func}: sheet.labels[{i}].text {lab.text[:40]!r} holds a line break or control character")
    if not isinstance(sheet.metadata, dict):
        raise InvalidParameterError(
            f"{func}: sheet.metadata must be a dict, found {type(sheet.metadata).__name__}")
    try:
        meta = json.dumps(sheet.metadata, ensure_ascii=True, allow_nan=False,
                          separators=(",", ":"), default=_json_default)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{func}: sheet.metadata is not JSON serialisable ({exc})") from None
    return strokes, meta


def _check_path(func: str, path) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidParameterError(f"{func}: path must be a str or path-like, found {type(path).__name__}")
    return Path(path)


# --------------------------------------------------------------------- SVG

_TRIM_FRAC = re.compile(r"(\.\d*[1-9])0+(?=\D|$)")
_TRIM_ZERO = re.compile(r"\.0+(?=\D|$)")


def _trim(s: str) -> str:
    """Drop trailing zeros of fixed-point numbers in ``s`` (``1.500`` -> ``1.5``, ``2.000`` -> ``2``)."""
    return _TRIM_ZERO.sub("", _TRIM_FRAC.sub(r"\1", s))


def _num(v: float, digits: int = 3) -> str:
    """A fixed-point number rounded to ``digits`` decimals, no exponent, no ``-0``."""
    return _trim(f"{round(float(v), digits) + 0.0:.{digits}f}")


def _path_d(p: np.ndarray, closed: bool) -> str:
    """SVG path data ``M x,y L x,y x,y ...`` (``Z`` when closed), 0.001 mm."""
    q = np.round(p, 3) + 0.0  # + 0.0 turns -0.0 into 0.0
    flat = tuple(q.ravel().tolist())
    d = ("M %.3f,%.3f L" % flat[:2]) + (" %.3f,%.3f" * (len(q) - 1)) % flat[2:]  # noqa: UP031 - one format call
    return d + " Z" if closed else d


def sheet_svg(sheet: Sheet, *, show_hidden: bool = False) -> str:
    """A sheet as an SVG drawing (Inkscape layers, 1 user unit = 1 mm): the file's text.

    Layout::

        <svg width="{W}mm" height="{H}mm" viewBox="0 0 W H" ...>
          <sodipodi:namedview inkscape:document-units="mm"/>
          <metadata><stoneline:run>{sheet.metadata as JSON}</stoneline:run></metadata>
          <g id="layer-HIDDEN" inkscape:groupmode="layer" inkscape:label="HIDDEN"
             fill="none" stroke="#777777" stroke-width="0.18" stroke-dasharray="1.5,1"
             stroke-linecap="round" stroke-linejoin="round" style="display:none">
            <path d="M x,y L x,y ..."/> ...  <text ...>...</text> ...
          </g>
          ... one group per layer of LAYERS, bottom to top
        </svg>

    Stroke widths are ``sheet.weights`` in mm as real user units (they scale
    with the drawing, no ``non-scaling-stroke``); dashed layers
    (:data:`DASHES`) carry ``stroke-dasharray`` in mm.  Within a layer the
    strokes come in sheet order, then the labels.  Coordinates are rounded
    to 0.001 mm, written in fixed point (no exponent, trailing zeros
    dropped).  A closed stroke of only two points is drawn open (its closing
    segment would repeat it), in every format.  A label is a ``<text>`` with its
    baseline through ``(x, y)``, ``font-size = size / 0.7`` (so that the cap
    height is about ``size``), ``font-family="sans-serif"``, the layer's
    colour as ``fill`` and ``text-anchor`` from its anchor.

    Parameters
    ----------
    sheet : Sheet
    show_hidden : bool, default=False
        Show the ``HIDDEN`` layer; by default its group has
        ``style="display:none"`` (a hidden layer in Inkscape).

    Raises
    ------
    InvalidParameterError
        An invalid sheet (unknown layer, stroke of < 2 points, non-finite
        coordinates, width/height/scale <= 0, bad label or weights,
        metadata that is not JSON serialisable).
    """
    return _svg("sheet_svg", sheet, show_hidden)


def _svg(func: str, sheet: Sheet, show_hidden: bool) -> str:
    strokes, meta = _check_sheet(func, sheet)
    W, H = _num(sheet.width), _num(sheet.height)
    out = [
        '<?xml version="1.0" encoding="UTF-8" standalone="no"?>\n',
        f'<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="{_INKSCAPE}" '
        f'xmlns:sodipodi="{_SODIPODI}" xmlns:stoneline="{SVG_NS_STONELINE}" version="1.1" '
        f'width="{W}mm" height="{H}mm" viewBox="0 0 {W} {H}">\n',
        '<sodipodi:namedview id="namedview" pagecolor="#ffffff" inkscape:document-units="mm"/>\n',
        f'<metadata id="metadata">{_dublin_core(sheet)}<stoneline:run scale="{scale_text(sheet.scale)}">'
        f'{escape(meta)}</stoneline:run></metadata>\n',
    ]
    out.extend(_svg_images(sheet))
    by_layer = {layer: [] for layer in LAYERS}
    for (p, layer, closed), s in zip(strokes, sheet.strokes):
        by_layer[layer].append((p, closed, s.line))
    for layer in LAYERS:
        out.extend(_svg_layer(sheet, layer, by_layer[layer], show_hidden))
    out.append("</svg>\n")
    return "".join(out)


def write_svg(sheet: Sheet, path: str | os.PathLike, *, show_hidden: bool = False) -> None:
    """Write :func:`sheet_svg` to ``path`` (UTF-8, replaced atomically if it exists).

    Raises
    ------
    InvalidParameterError
        An invalid sheet (see :func:`sheet_svg`) or an unwritable path.
    """
    path = _check_path("write_svg", path)
    write_output(path, _svg("write_svg", sheet, show_hidden))


def png_bytes(rgba: np.ndarray) -> bytes:
    """An (h, w, 4) uint8 raster as PNG bytes, with no timestamp (the same raster, the same bytes)."""
    import io

    import matplotlib.image

    buf = io.BytesIO()
    matplotlib.image.imsave(buf, rgba, format="png", metadata={"Software": None})
    return buf.getvalue()


def _svg_images(sheet: Sheet) -> list[str]:
    """The RENDER layer (under every line): each of ``sheet.images`` as an embedded PNG."""
    import base64

    if not sheet.images:
        return []
    out = ['<g id="layer-RENDER" inkscape:groupmode="layer" inkscape:label="RENDER">\n']
    for im in sheet.images:
        x0, y0, x1, y1 = im.box
        data = base64.b64encode(png_bytes(im.rgba)).decode("ascii")
        out.append(f'<image x="{_num(x0)}" y="{_num(y0)}" width="{_num(x1 - x0)}" height="{_num(y1 - y0)}" '
                   f'preserveAspectRatio="none" href="data:image/png;base64,{data}"/>\n')
    out.append("</g>\n")
    return out


def _svg_layer(sheet: Sheet, layer: str, items: list, show_hidden: bool) -> list[str]:
    """The ``<g>`` of one layer: its pen, then its strokes ``items`` ((p, closed, line id) in sheet order), then
    its labels.  A stroke of a 3D feature line names it: ``stoneline:line="L..."``."""
    attrs = (f'id="layer-{layer}" inkscape:groupmode="layer" inkscape:label="{layer}" '
             f'fill="none" stroke="{LAYER_COLORS[layer]}" '
             f'stroke-width="{_num(sheet.weights[layer], 6)}" '
             f'stroke-linecap="round" stroke-linejoin="round"')
    if layer in DASHES:
        attrs += f' stroke-dasharray="{",".join(_num(d, 6) for d in DASHES[layer])}"'
    if layer == "HIDDEN" and not show_hidden:
        attrs += ' style="display:none"'
    out = [f"<g {attrs}>\n"]
    for f in sheet.fills:
        if f.layer == layer:
            out.append(f'<path d="{_trim(_path_d(np.asarray(f.points, dtype=np.float64), True))}" '
                       f'fill="{LAYER_COLORS[layer]}" stroke="none"/>\n')
    if items:
        ds = _trim("\n".join(_path_d(p, closed) for p, closed, _ in items)).split("\n")
        out.extend(f'<path d="{d}" stoneline:line="{line}"/>\n' if line else f'<path d="{d}"/>\n'
                   for d, (_, _, line) in zip(ds, items))
    for lab in sheet.labels:
        if lab.layer != layer:
            continue
        out.append(
            f'<text x="{_num(lab.x)}" y="{_num(lab.y)}" '
            f'font-size="{_num(float(lab.size) / CAP_RATIO)}" font-family="sans-serif" '
            f'text-anchor="{lab.anchor}" fill="{LAYER_COLORS[layer]}" stroke="none" '
            f'xml:space="preserve">{escape(lab.text)}</text>\n')
    out.append("</g>\n")
    return out


# ----------------------------------------------------------------- PDF, PNG

#: rcParams of the PDF/PNG renderer, over matplotlib's defaults (the user's
#: matplotlibrc does not change the output).
_RC = {
    "path.simplify": False,      # every vertex, as in the SVG and DXF
    "lines.scale_dashes": False,  # dash lengths in points, not in line widths
    "pdf.fonttype": 42,          # embedded TrueType: editable, selectable text
    "savefig.bbox": "standard",
    "font.family": "sans-serif",
}


def _render(func: str, sheet: Sheet, fmt: str, dpi: float, show_hidden: bool) -> bytes:
    """Draw the sheet with matplotlib: the bytes of a ``fmt`` ('pdf' or 'png') file."""
    import io

    strokes, meta = _check_sheet(func, sheet)
    if not _finite(dpi) or float(dpi) <= 0:
        raise InvalidParameterError(f"{func}: dpi must be a finite number > 0, found {dpi!r}")
    dpi = float(dpi)
    W, H = float(sheet.width), float(sheet.height)
    if fmt == "png":
        px = max(W, H) / 25.4 * dpi
        if px >= 2 ** 23:
            raise InvalidParameterError(
                f"{func}: dpi={dpi:g} gives a {px:.0f}-pixel side, more than the renderer's 2^23")
    import matplotlib
    import matplotlib.style
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure

    block = _title_block(sheet)
    title = f"{block['title']}, scale {scale_text(sheet.scale)}" if "title" in block else \
        f"stoneline drawing, scale {scale_text(sheet.scale)}"
    keywords = "; ".join(f"{_BLOCK_KEYS[k][1]}: {block[k]}" for k in ("object_id", "site", "date") if k in block)
    if fmt == "pdf":
        # CreationDate None: no timestamp, so the same sheet gives the same bytes.
        metadata = {"CreationDate": None, "Creator": "stoneline", "Title": title, "Subject": meta,
                    **({"Author": block["author"]} if "author" in block else {}),
                    **({"Keywords": keywords} if keywords else {})}
    else:
        metadata = {"Software": None, "Title": title, "stoneline": meta,
                    **({"Author": block["author"]} if "author" in block else {}),
                    **({"Description": keywords} if keywords else {})}
    ha = {"start": "left", "middle": "center", "end": "right"}
    with _MPL_LOCK, matplotlib.style.context(["default", _RC]):
        fig = Figure(figsize=(W / 25.4, H / 25.4), dpi=dpi, facecolor="white")
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        ax.set_xlim(0.0, W)
        ax.set_ylim(H, 0.0)
        for im in sheet.images:  # the renders, under every line
            x0, y0, x1, y1 = im.box
            ax.imshow(im.rgba, extent=(x0, x1, y1, y0), interpolation="bilinear", zorder=0.5)
        z = 1
        for layer in LAYERS:
            if layer == "HIDDEN" and not show_hidden:
                continue
            lw = float(sheet.weights[layer]) * PT_PER_MM
            polys = [np.asarray(f.points, dtype=np.float64) for f in sheet.fills if f.layer == layer]
            if polys:
                ax.add_collection(PolyCollection(polys, facecolors=LAYER_COLORS[layer], edgecolors="none",
                                                 zorder=z - 0.25), autolim=False)
            segs = [np.vstack([p, p[:1]]) if closed else p for p, lay, closed in strokes if lay == layer]
            if segs:
                style = "solid"
                if layer in DASHES:
                    style = (0.0, tuple(float(d) * PT_PER_MM for d in DASHES[layer]))
                lc = LineCollection(segs, colors=LAYER_COLORS[layer], linewidths=lw,
                                    linestyles=style, capstyle="round", joinstyle="round",
                                    antialiaseds=True, zorder=z)
                ax.add_collection(lc, autolim=False)
            for lab in sheet.labels:
                if lab.layer == layer:
                    ax.text(float(lab.x), float(lab.y), lab.text,
                            fontsize=float(lab.size) / CAP_RATIO * PT_PER_MM,
                            ha=ha[lab.anchor], va="baseline", color=LAYER_COLORS[layer],
                            family="sans-serif", parse_math=False, usetex=False,
                            zorder=z + 0.5)
            z += 1
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=dpi, facecolor="white", transparent=False, metadata=metadata)
    return buf.getvalue()


def sheet_pdf(sheet: Sheet, *, show_hidden: bool = False) -> bytes:
    """A sheet as a vector PDF page of the sheet's size: the file's bytes.

    Drawn with matplotlib (a ``Figure``, no pyplot state): an axes filling
    the page with x in 0..width and y in height..0 (y down), one
    ``LineCollection`` per layer of :data:`LAYERS` (bottom to top) with
    line widths ``sheet.weights`` (mm -> points), round caps and joins,
    dashes of :data:`DASHES` in points; labels as text with the baseline
    through their anchor and a cap height of about ``size`` (font size
    ``size / 0.7`` mm), embedded as TrueType (``pdf.fonttype`` 42).  The
    page is white.  The info dictionary holds no creation date (the same
    sheet gives the same bytes), ``Creator`` "stoneline", a ``Title`` with
    the scale and ``sheet.metadata`` as JSON in ``Subject``.  The user's
    matplotlibrc does not change the output.

    Parameters
    ----------
    sheet : Sheet
    show_hidden : bool, default=False
        Draw the ``HIDDEN`` layer (off by default, as in the SVG).

    Raises
    ------
    InvalidParameterError
        An invalid sheet (see :func:`sheet_svg`).
    """
    return _render("sheet_pdf", sheet, "pdf", 72.0, show_hidden)


def write_pdf(sheet: Sheet, path: str | os.PathLike, *, show_hidden: bool = False) -> None:
    """Write :func:`sheet_pdf` to ``path`` (replaced atomically if it exists).

    Raises
    ------
    InvalidParameterError
        An invalid sheet (see :func:`sheet_svg`) or an unwritable path.
    """
    path = _check_path("write_pdf", path)
    write_output(path, _render("write_pdf", sheet, "pdf", 72.0, show_hidden))


def sheet_png(sheet: Sheet, dpi: float = 300, *, show_hidden: bool = False) -> bytes:
    """A sheet as a PNG raster of the sheet's size at ``dpi``: the file's bytes.

    The same renderer as :func:`write_pdf` (Agg, antialiased, white
    background); the image is ``width / 25.4 * dpi`` by
    ``height / 25.4 * dpi`` pixels (RGBA, fractions truncated, as matplotlib
    does) and records ``dpi`` (pHYs).  Text
    chunks: ``Title`` (with the scale) and ``stoneline`` (``sheet.metadata``
    as JSON); no ``Software`` chunk, so that the bytes do not depend on the
    matplotlib version string.

    Parameters
    ----------
    sheet : Sheet
    dpi : float, default=300
        Pixels per inch of paper.
    show_hidden : bool, default=False
        Draw the ``HIDDEN`` layer (off by default, as in the SVG).

    Raises
    ------
    InvalidParameterError
        An invalid sheet (see :func:`sheet_svg`), or dpi <= 0 or too large.
    """
    return _render("sheet_png", sheet, "png", dpi, show_hidden)


def write_png(sheet: Sheet, path: str | os.PathLike, dpi: float = 300, *,
              show_hidden: bool = False) -> None:
    """Write :func:`sheet_png` to ``path`` (replaced atomically if it exists).

    Raises
    ------
    InvalidParameterError
        As :func:`sheet_png`, or an unwritable path.
    """
    path = _check_path("write_png", path)
    write_output(path, _render("write_png", sheet, "png", dpi, show_hidden))
