"""A self-contained HTML viewer of a point cloud and its feature lines.

:func:`viewer_html` returns, and :func:`write_viewer` writes, ONE ``.html``
page that opens in any browser with WebGL 1, offline: no network access,
no library, no external font.  The cloud (a random subsample of at most
``max_points``) is drawn as points, the feature lines on top of it
coloured by kind (:data:`~stoneline.labels.LABEL_COLORS`: ridge red,
valley blue, boundary green).

This module builds the page and its data.  The page's code and style are
real files, ``viewer/viewer.js`` and ``viewer/viewer.css``, inlined by
:mod:`stoneline.drawing.viewer_assets`; docs/viewer.md describes the
page's API (``window.stonelineViewer``) and the inlining.

Layout of the file (for tools that want the data back)::

    <script type="application/json" id="stoneline-header">      counts, centre, buffers
    <script type="application/octet-stream" id="stoneline-points">  base64, float32 LE (m, 3)
    <script type="application/octet-stream" id="stoneline-colors">  base64, uint8 (m, 3), only with colours
    <script type="application/octet-stream" id="stoneline-lines">   base64, float32 LE (2 s, 3)

Coordinates are stored relative to ``header["center"]`` (the bounding-box
centre of the input points, float64): input = stored + center.  Line
segments are stored as vertex pairs, the ridges first, then the valleys,
then the boundaries (``header["lines"][kind]["first"]`` / ``["segments"]``).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from stoneline.drawing.viewer_assets import script, style
from stoneline.errors import InvalidParameterError
from stoneline.labels import KIND_NAMES, LABEL_COLORS

__all__ = ["viewer_html", "write_viewer"]

_FUNC = "write_viewer"


# ------------------------------------------------------------------ helpers


def _json_for_script(obj) -> str:
    """Strict JSON that is safe inside ``<script>``: no ``<``, ``>`` or ``&`` left raw."""
    s = json.dumps(obj, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
    return s.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _jsonable(obj, depth: int = 0):
    """A strict-JSON copy of ``obj`` (numpy values unwrapped, NaN/inf as strings)."""
    if depth > 64:
        raise InvalidParameterError(f"{_FUNC}: metadata is nested too deeply (or holds a cycle)")
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.generic):
        return _jsonable(obj.item(), depth + 1)
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else str(obj)
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v, depth + 1) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist(), depth + 1)
    if isinstance(obj, (set, frozenset)):
        return [_jsonable(v, depth + 1) for v in sorted(obj, key=repr)]
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v, depth + 1) for v in obj]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return str(obj)


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")


def _check_points(points) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{_FUNC}: points must be an (n, 3) array of numbers") from None
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1:
        raise InvalidParameterError(f"{_FUNC}: points must have shape (n >= 1, 3), found {pts.shape}")
    if not np.isfinite(pts).all():
        raise InvalidParameterError(f"{_FUNC}: points holds NaN or infinite values")
    return pts


def _check_colors(colors, n: int) -> np.ndarray | None:
    if colors is None:
        return None
    c = np.asarray(colors)
    if c.shape != (n, 3):
        raise InvalidParameterError(f"{_FUNC}: colors must have shape ({n}, 3) like points, found {c.shape}")
    if c.dtype == np.uint8:
        return c
    if c.dtype.kind not in "iu":
        raise InvalidParameterError(f"{_FUNC}: colors must be uint8 (0-255), found dtype {c.dtype}")
    if c.size and (c.min() < 0 or c.max() > 255):
        raise InvalidParameterError(f"{_FUNC}: colors must be 0-255, found values in [{c.min()}, {c.max()}]")
    return c.astype(np.uint8)


#: Swatch of the "points" layer when the points have their own colours.
_RGB_SWATCH = '<span class="sw" style="background:linear-gradient(90deg,#c33,#3a3,#33c)"></span>'


def _default_point_size(m: int) -> float:
    """Point size (CSS px) so that dense clouds do not clog and sparse ones show."""
    return float(np.clip(round(4.0 * (3.0e5 / max(m, 1)) ** 0.25) / 2.0, 1.0, 8.0))


# ------------------------------------------------------------------ writer


def write_viewer(path, points, polylines, *, colors=None, title: str = "", max_points: int = 300_000,
                 seed: int = 0, metadata=None) -> None:
    """Write :func:`viewer_html`'s page to ``path`` (UTF-8, ``\\n`` line ends), replaced atomically.

    The parameters other than ``path`` are :func:`viewer_html`'s; an
    unwritable ``path`` is an :class:`~stoneline.errors.InvalidParameterError`
    naming ``write_viewer``, like every bad parameter.
    """
    text = viewer_html(points, polylines, colors=colors, title=title, max_points=max_points, seed=seed,
                       metadata=metadata)
    _write_text(Path(path), text)


def viewer_html(points, polylines, *, colors=None, title: str = "", max_points: int = 300_000,
                seed: int = 0, metadata=None) -> str:
    """A self-contained interactive 3D viewer: the text of one HTML page (WebGL 1).

    The page shows the cloud as points (grey, or ``colors``) and the
    feature lines on top of them, ridge red, valley blue, boundary green;
    left drag orbits (turntable around the cloud's centre, z up by
    default), right or shift drag pans, the wheel zooms, a double-click or
    the "reset view" button resets the view.  Checkboxes switch the points
    and each kind of line on and off; a slider sets the point size.  It
    needs no network access at all.

    Parameters
    ----------
    points : (n, 3) float ndarray
        The cloud, n >= 1, finite, in the same coordinates as the lines.
    polylines : sequence of Polyline
        Feature lines (each >= 2 finite points, kind 1, 2 or 3); may be empty.
    colors : (n, 3) uint8 ndarray, optional
        Per-point colours (any integer dtype with values 0-255 is accepted);
        without them the points are light grey.
    title : str, default=""
        Shown as the page title and heading (escaped).
    max_points : int, default=300000
        At most this many points are embedded: a larger cloud is
        subsampled at random (``seed``), the kept points in input order.
        About 16 bytes of HTML per point (22 with colours).
    seed : int, default=0
        Seed of the subsample; the same inputs give a byte-identical page.
    metadata : dict, optional
        Shown as pretty JSON in a collapsible section and stored in the
        header (numpy values unwrapped, non-finite floats as strings, other
        objects as ``str``).

    Raises
    ------
    InvalidParameterError
        Bad ``points``, ``polylines``, ``colors``, ``title``, ``max_points``,
        ``seed`` or ``metadata``; the message names ``write_viewer`` (for
        both functions, so that callers see one name).

    Notes
    -----
    Coordinates are centred on the bounding-box centre of ``points`` in
    float64 and only then stored as float32, so georeferenced clouds keep
    their precision; the centre is in the header.
    """
    from stoneline.io.lines import _check_polylines

    pts = _check_points(points)
    n = len(pts)
    items = _check_polylines(_FUNC, polylines)
    cols = _check_colors(colors, n)
    meta = _check_options(title, max_points, seed, metadata)

    sub, sub_cols = _subsample(pts, cols, max_points, seed)
    m = len(sub)
    center = _center(pts)
    sub_local = sub - center
    line_local, layers = _line_segments(items, center)
    data, buffers = _encode(sub_local, line_local, sub_cols)
    point_size = _default_point_size(m)
    header = {
        "format": "stoneline-viewer",
        "version": 1,
        "title": title,
        "center": [float(v) for v in center],
        "radius": _radius(sub_local, line_local),
        "points": {"total": n, "count": m, "seed": int(seed), "colors": "colors" in data},
        "lines": layers,
        "colors": _layer_colors(),
        "point_size": point_size,
        "buffers": buffers,
        "metadata": meta,
    }
    rows = _panel_rows(layers, cols is not None, m, n)
    return _page(title, rows, point_size, meta, header, data)


def _check_options(title, max_points, seed, metadata):
    """The JSON-ready ``metadata`` (or None), once ``title``, ``max_points`` and ``seed`` are checked."""
    if not isinstance(title, str):
        raise InvalidParameterError(f"{_FUNC}: title must be a str, found {type(title).__name__}")
    if isinstance(max_points, (bool, np.bool_)) or not isinstance(max_points, (int, np.integer)) or max_points < 1:
        raise InvalidParameterError(f"{_FUNC}: max_points must be a positive integer, found {max_points!r}")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(f"{_FUNC}: seed must be a non-negative integer, found {seed!r}")
    if metadata is not None and not isinstance(metadata, Mapping):
        raise InvalidParameterError(f"{_FUNC}: metadata must be a dict, found {type(metadata).__name__}")
    return None if metadata is None else _jsonable(metadata)


def _center(pts: np.ndarray) -> np.ndarray:
    """The bounding-box centre of the points (float64)."""
    # column by column: the same extremes as min(axis=0), a few times faster on (n, 3)
    return (np.array([pts[:, k].min() for k in range(3)]) + np.array([pts[:, k].max() for k in range(3)])) / 2.0


def _layer_colors() -> dict:
    """RGB (0-255) of the points layer and of each kind of line (:data:`stoneline.labels.LABEL_COLORS`)."""
    return {"points": [int(v) for v in LABEL_COLORS[0]],
            **{name: [int(v) for v in LABEL_COLORS[code]] for code, name in KIND_NAMES.items()}}


def _subsample(pts: np.ndarray, cols, max_points: int, seed: int):
    """At most ``max_points`` of the points (and their colours), at random, in input order."""
    n = len(pts)
    if n <= max_points:
        return pts, cols
    keep = np.sort(np.random.default_rng(int(seed)).choice(n, int(max_points), replace=False))
    return pts[keep], None if cols is None else cols[keep]


def _line_segments(items, center: np.ndarray):
    """The lines' segments as vertex pairs relative to ``center``, grouped by kind.

    Returns ``(vertices (2 s, 3) float64, layers)``: ``layers[name]`` counts the
    polylines, vertices and segments of a kind and gives the index of its first vertex.
    """
    layers = {}
    seg_parts = []
    first = 0
    for code, name in KIND_NAMES.items():
        mine = [(p, c) for p, k, c in items if k == code]
        segs = []
        for p, closed in mine:
            a, b = p[:-1], p[1:]
            if closed:
                a, b = np.vstack([a, p[-1:]]), np.vstack([b, p[:1]])
            segs.append(np.stack([a, b], axis=1))
        s = np.concatenate(segs) if segs else np.zeros((0, 2, 3))
        seg_parts.append(s.reshape(-1, 3) - center)
        layers[name] = {"polylines": len(mine), "vertices": int(sum(len(p) for p, _ in mine)),
                        "segments": len(s), "first": first}
        first += 2 * len(s)
    return np.concatenate(seg_parts), layers


def _radius(sub_local: np.ndarray, line_local: np.ndarray) -> float:
    """Distance from the centre to the farthest point or line vertex (1.0 if none is away from it)."""
    radius = float(np.sqrt((sub_local ** 2).sum(axis=1).max()))
    if len(line_local):
        radius = max(radius, float(np.sqrt((line_local ** 2).sum(axis=1).max())))
    if not (radius > 0 and math.isfinite(radius)):
        radius = 1.0
    return radius


def _encode(sub_local: np.ndarray, line_local: np.ndarray, sub_cols):
    """The base64 buffers (``points``, ``lines``, ``colors`` when there are colours) and their header entries."""
    p32 = sub_local.astype("<f4")
    l32 = line_local.astype("<f4")
    data = {"points": _b64(p32), "lines": _b64(l32)}
    buffers = {
        "points": {"dtype": "<f4", "shape": [len(p32), 3], "bytes": p32.nbytes, "base64_chars": len(data["points"])},
        "lines": {"dtype": "<f4", "shape": [len(l32), 3], "bytes": l32.nbytes, "base64_chars": len(data["lines"])},
    }
    if sub_cols is not None:
        data["colors"] = _b64(sub_cols.astype(np.uint8))
        m = len(sub_cols)
        buffers["colors"] = {"dtype": "u1", "shape": [m, 3], "bytes": 3 * m, "base64_chars": len(data["colors"])}
    return data, buffers


def _swatch(rgb) -> str:
    return f'<span class="sw" style="background:rgb({int(rgb[0])},{int(rgb[1])},{int(rgb[2])})"></span>'


def _panel_rows(layers: dict, has_colors: bool, m: int, n: int) -> list[str]:
    """The panel's rows: a checkbox, swatch and count for the points and for each kind of line."""
    pts_count = f"{m:,}" if m == n else f"{m:,} of {n:,}"
    rows = [
        f'<div class="row"><label><input type="checkbox" id="show-points" checked>'
        f'{_RGB_SWATCH if has_colors else _swatch(LABEL_COLORS[0])}points</label>'
        f'<span class="n" id="count-points">{pts_count}</span></div>'
    ]
    for code, name in KIND_NAMES.items():
        lay = layers[name]
        word = "line" if lay["polylines"] == 1 else "lines"
        rows.append(
            f'<div class="row"><label><input type="checkbox" id="show-{name}" checked>'
            f'{_swatch(LABEL_COLORS[code])}{name}</label>'
            f'<span class="n" id="count-{name}">{lay["polylines"]:,} {word}, {lay["vertices"]:,} vertices</span></div>'
        )
    return rows


def _page(title: str, rows: list[str], point_size: float, meta, header: dict, data: dict) -> str:
    """The HTML text: head, panel, the header and base64 buffers, the script."""
    esc_title = html.escape(title if title.strip() else "stoneline viewer", quote=True)
    meta_html = ""
    if meta is not None:
        pretty = json.dumps(meta, indent=2, ensure_ascii=False)
        meta_html = (f'<details id="meta"><summary>metadata</summary><pre>{html.escape(pretty, quote=False)}'
                     '</pre></details>\n')
    parts = [
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n",
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; script-src 'unsafe-inline'; "
        "style-src 'unsafe-inline'; img-src data:\">\n",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n",
        "<meta name=\"generator\" content=\"stoneline\">\n",
        "<link rel=\"icon\" href=\"data:,\">\n",
        f"<title>{esc_title}</title>\n<style>\n{style()}</style>\n</head>\n<body>\n",
        "<canvas id=\"view\"></canvas>\n<div id=\"panel\">\n",
        f"<h1 id=\"title\">{esc_title}</h1>\n",
        "\n".join(rows), "\n",
        f"<div class=\"row\"><label for=\"size\">point size</label>"
        f"<input type=\"range\" id=\"size\" min=\"0.5\" max=\"12\" step=\"0.5\" value=\"{point_size:g}\">"
        f"<output id=\"size-out\">{point_size:g}</output></div>\n",
        "<div class=\"row\"><label for=\"up\">up axis</label><select id=\"up\">"
        "<option value=\"z\" selected>z</option><option value=\"y\">y</option><option value=\"x\">x</option>"
        "</select><label><input type=\"checkbox\" id=\"show-shade\" checked>depth shading</label></div>\n",
        "<div class=\"row\"><button id=\"reset\" type=\"button\">reset view</button></div>\n",
        "<p class=\"hint\">left drag: orbit &middot; right or shift drag: pan &middot; wheel: zoom &middot; "
        "double-click: reset</p>\n",
        meta_html,
        "</div>\n<div id=\"message\" hidden></div>\n",
        f"<script type=\"application/json\" id=\"stoneline-header\">{_json_for_script(header)}</script>\n",
        f"<script type=\"application/octet-stream\" id=\"stoneline-points\">{data['points']}</script>\n",
    ]
    if "colors" in data:
        parts.append(f"<script type=\"application/octet-stream\" id=\"stoneline-colors\">{data['colors']}</script>\n")
    parts += [
        f"<script type=\"application/octet-stream\" id=\"stoneline-lines\">{data['lines']}</script>\n",
        f"<script>\n{script()}</script>\n</body>\n</html>\n",
    ]
    return "".join(parts)


def _write_text(path: Path, text: str) -> None:
    from stoneline.io.writers import atomic_output

    try:
        with atomic_output(path) as tmp:
            with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
    except OSError as exc:
        raise InvalidParameterError(f"{_FUNC}: {path}: cannot write output ({exc.strerror or exc})") from None

