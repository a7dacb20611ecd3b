"""A self-contained HTML viewer of a point cloud and its feature lines.

:func:`write_viewer` writes ONE ``.html`` file that opens in any browser
with WebGL 1, offline: no network access, no library, no external font.
The cloud (a random subsample of at most ``max_points``) is drawn as
points, the feature lines on top of it coloured by kind
(:data:`~stoneline.labels.LABEL_COLORS`: ridge red, valley blue,
boundary green).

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

from stoneline.errors import InvalidParameterError
from stoneline.labels import KIND_NAMES, LABEL_COLORS

__all__ = ["write_viewer"]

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
    """Write a self-contained interactive 3D viewer (one HTML file, WebGL 1).

    The page shows the cloud as points (grey, or ``colors``) and the
    feature lines on top of them, ridge red, valley blue, boundary green;
    left drag orbits (turntable around the cloud's centre, z up by
    default), right or shift drag pans, the wheel zooms, a double-click or
    the "reset view" button resets the view.  Checkboxes switch the points
    and each kind of line on and off; a slider sets the point size.  It
    needs no network access at all.

    Parameters
    ----------
    path : str or path-like
        Output ``.html`` file, replaced atomically.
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
        Seed of the subsample; the same inputs give a byte-identical file.
    metadata : dict, optional
        Shown as pretty JSON in a collapsible section and stored in the
        header (numpy values unwrapped, non-finite floats as strings, other
        objects as ``str``).

    Raises
    ------
    InvalidParameterError
        Bad ``points``, ``polylines``, ``colors``, ``title``, ``max_points``,
        ``seed`` or ``metadata``, or an unwritable ``path``; the message
        names ``write_viewer``.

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
    _write_text(Path(path), _page(title, rows, point_size, meta, header, data))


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
        meta_html = f'<details id="meta"><summary>metadata</summary><pre>{html.escape(pretty, quote=False)}</pre></details>\n'
    parts = [
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n",
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; script-src 'unsafe-inline'; "
        "style-src 'unsafe-inline'; img-src data:\">\n",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n",
        "<meta name=\"generator\" content=\"stoneline\">\n",
        "<link rel=\"icon\" href=\"data:,\">\n",
        f"<title>{esc_title}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n",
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
        f"<script>{_JS}</script>\n</body>\n</html>\n",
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


# ------------------------------------------------------------------ page assets

_CSS = """
html,body{margin:0;height:100%;overflow:hidden;background:#fafaf8;color:#222;
  font:13px/1.35 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif}
#view{position:fixed;left:0;top:0;width:100%;height:100%;display:block;touch-action:none;cursor:grab}
#view:active{cursor:grabbing}
#panel{position:fixed;top:8px;left:8px;width:300px;max-width:calc(100% - 34px);max-height:calc(100% - 34px);
  overflow:auto;background:rgba(255,255,255,.92);border:1px solid #ccc;border-radius:6px;padding:8px 10px;
  box-shadow:0 1px 4px rgba(0,0,0,.15)}
h1{font-size:15px;margin:0 0 6px;overflow-wrap:anywhere}
.row{display:flex;align-items:center;gap:6px;margin:3px 0}
.row label{flex:0 0 auto;display:flex;align-items:center;gap:4px;min-width:5.5em}
.n{margin-left:auto;color:#555;font-variant-numeric:tabular-nums;text-align:right}
.sw{display:inline-block;width:12px;height:12px;border:1px solid #888;border-radius:2px}
input[type=range]{flex:1 1 auto;min-width:60px}
output{min-width:2.2em;text-align:right}
.hint{color:#666;margin:6px 0 2px;font-size:12px}
details{margin-top:4px}
pre{margin:4px 0 0;font-size:11px;max-height:40vh;overflow:auto;background:#f2f2f0;padding:4px;
  white-space:pre-wrap;overflow-wrap:anywhere}
#message{position:fixed;left:50%;top:50%;transform:translate(-50%,-50%);max-width:30em;padding:16px 20px;
  background:#fff;border:2px solid #c33;border-radius:6px;font-size:15px;color:#222}
"""

# Plain WebGL 1, no library.  Must never contain "</script" or "<!--".
_JS = r"""
(function () {
"use strict";
var header = JSON.parse(document.getElementById("stoneline-header").textContent);
window.stonelineHeader = header;

function showMessage(text) {
  var m = document.getElementById("message");
  m.textContent = text;
  m.hidden = false;
}
function fail(text) {
  showMessage(text);
  window.stonelineError = text;
  document.documentElement.setAttribute("data-stoneline-error", text);
  window.stonelineReady = true;
}
function bytesOf(id) {
  var el = document.getElementById(id);
  if (!el) { return new Uint8Array(0); }
  var s = atob(el.textContent.replace(/\s+/g, ""));
  var n = s.length, u = new Uint8Array(n);
  for (var i = 0; i < n; i++) { u[i] = s.charCodeAt(i); }
  return u;
}

if (new Uint8Array(new Uint16Array([1]).buffer)[0] !== 1) {
  fail("This viewer needs a little-endian machine; the data cannot be shown here.");
  return;
}
var canvas = document.getElementById("view");
var gl = null;
try {
  var opts = {antialias: true, alpha: false, preserveDrawingBuffer: true};
  gl = canvas.getContext("webgl", opts) || canvas.getContext("experimental-webgl", opts);
} catch (e) { gl = null; }
if (!gl) {
  fail("WebGL is not available in this browser (or it is switched off), so the 3D view " +
       "cannot be drawn. Try another browser, or enable hardware acceleration / WebGL. " +
       "The file holds " + header.points.count.toLocaleString("en") + " points and " +
       (header.lines.ridge.polylines + header.lines.valley.polylines +
        header.lines.boundary.polylines).toLocaleString("en") +
       " feature lines.");
  return;
}

var pts = new Float32Array(bytesOf("stoneline-points").buffer);
var cols = header.points.colors ? bytesOf("stoneline-colors") : null;
var segs = new Float32Array(bytesOf("stoneline-lines").buffer);
var nPts = header.points.count;
if (pts.length !== 3 * nPts || segs.length !== 3 * header.buffers.lines.shape[0] ||
    (cols && cols.length !== 3 * nPts)) {
  fail("The data embedded in this file are damaged (buffer sizes do not match the header).");
  return;
}

// ---------------------------------------------------------------- GL setup
var VS = [
  "attribute vec3 a_pos;",
  "attribute vec3 a_col;",
  "uniform mat4 u_view;",
  "uniform mat4 u_proj;",
  "uniform float u_size;",
  "uniform float u_pull;",
  "uniform vec3 u_shade;",  // (depth of the cloud's front, 1 / its depth range, strength)
  "varying vec3 v_col;",
  "void main() {",
  "  vec4 p = u_view * vec4(a_pos, 1.0);",
  "  float L = length(p.xyz);",
  // pull toward the eye along the viewing ray: same pixel, nearer depth
  "  if (u_pull > 0.0 && L > 0.0) { p.xyz *= max(L - u_pull, 0.5 * L) / L; }",
  "  gl_Position = u_proj * p;",
  "  gl_PointSize = u_size;",
  "  float t = clamp((-p.z - u_shade.x) * u_shade.y, 0.0, 1.0);",
  "  v_col = min(a_col * (1.0 - u_shade.z * (1.0 - t)), vec3(1.0));",
  "}"
].join("\n");
var FS = [
  "precision mediump float;",
  "varying vec3 v_col;",
  "uniform float u_round;",
  "void main() {",
  "  if (u_round > 0.5) {",
  "    vec2 d = gl_PointCoord - vec2(0.5);",
  "    if (dot(d, d) > 0.25) { discard; }",
  "  }",
  "  gl_FragColor = vec4(v_col, 1.0);",
  "}"
].join("\n");

function compile(type, src) {
  var s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) { throw new Error(gl.getShaderInfoLog(s)); }
  return s;
}
var prog;
try {
  prog = gl.createProgram();
  gl.attachShader(prog, compile(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, compile(gl.FRAGMENT_SHADER, FS));
  gl.bindAttribLocation(prog, 0, "a_pos");
  gl.bindAttribLocation(prog, 1, "a_col");
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) { throw new Error(gl.getProgramInfoLog(prog)); }
} catch (e) {
  fail("WebGL could not compile the viewer's shaders: " + e.message);
  return;
}
var U = {};
["u_view", "u_proj", "u_size", "u_pull", "u_round", "u_shade"].forEach(function (k) { U[k] = gl.getUniformLocation(prog, k); });

function makeBuffer(data) {
  var b = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, b);
  gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
  return b;
}
var ptBuf = makeBuffer(pts);
var colBuf = cols ? makeBuffer(cols) : null;
var segBuf = segs.length ? makeBuffer(segs) : null;
var sizeRange = gl.getParameter(gl.ALIASED_POINT_SIZE_RANGE) || [1, 64];

function rgb(c) { return [c[0] / 255, c[1] / 255, c[2] / 255]; }
var COLORS = {points: rgb(header.colors.points), ridge: rgb(header.colors.ridge),
              valley: rgb(header.colors.valley), boundary: rgb(header.colors.boundary)};
var KINDS = ["ridge", "valley", "boundary"];

// ---------------------------------------------------------------- camera
var R = header.radius > 0 ? header.radius : 1;
var FOV = 35 * Math.PI / 180;
var UPS = {  // right, forward, up (right-handed: right x forward = up)
  z: [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
  y: [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
  x: [[0, 1, 0], [0, 0, 1], [1, 0, 0]]
};
var cam = {yaw: 0, pitch: 0, dist: 1, target: [0, 0, 0], up: "z", right: [1, 0, 0], camUp: [0, 0, 1]};

function sub3(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function dot3(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross3(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm3(a) { var l = Math.sqrt(dot3(a, a)) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }

function aspect() { return canvas.width / Math.max(canvas.height, 1); }
function resetView() {
  resize();
  cam.yaw = 0.45;
  cam.pitch = 0.3;
  cam.target = [0, 0, 0];
  var half = Math.min(FOV, 2 * Math.atan(Math.tan(FOV / 2) * aspect())) / 2;
  cam.dist = 1.08 * R / Math.sin(half);
  requestDraw();
}
function eye() {
  var B = UPS[cam.up], cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
  var a = Math.sin(cam.yaw) * cp, b = -Math.cos(cam.yaw) * cp;
  return [0, 1, 2].map(function (i) {
    return cam.target[i] + cam.dist * (a * B[0][i] + b * B[1][i] + sp * B[2][i]);
  });
}
function lookAt(e, t, up) {
  var f = norm3(sub3(t, e));
  var s = norm3(cross3(f, up));
  var u = cross3(s, f);
  cam.right = s;
  cam.camUp = u;
  return new Float32Array([s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
                           -dot3(s, e), -dot3(u, e), dot3(f, e), 1]);
}
function perspective(fovy, asp, near, far) {
  var f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
  return new Float32Array([f / asp, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1,
                           0, 0, 2 * far * near * nf, 0]);
}

// ---------------------------------------------------------------- drawing
var show = {points: true, ridge: true, valley: true, boundary: true, shade: true};
var sizeInput = document.getElementById("size");
var sizeOut = document.getElementById("size-out");
var pointSize = parseFloat(sizeInput.value) || header.point_size;

function resize() {
  var dpr = window.devicePixelRatio || 1;
  var w = Math.max(1, Math.round((canvas.clientWidth || window.innerWidth) * dpr));
  var h = Math.max(1, Math.round((canvas.clientHeight || window.innerHeight) * dpr));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
}

var overlay = null;  // {buf, count, color}: segments drawn over everything (a page embedding this one sets them)
var last = {view: null, proj: null};
function draw() {
  pending = false;
  resize();
  var e = eye();
  var view = lookAt(e, cam.target, UPS[cam.up][2]);
  var de = Math.sqrt(dot3(e, e));           // eye to the cloud's centre (the origin)
  var near = Math.max(de - 1.5 * R, 1e-3 * R), far = de + 1.5 * R;
  var proj = perspective(FOV, aspect(), near, far);
  last.view = view;
  last.proj = proj;

  gl.viewport(0, 0, canvas.width, canvas.height);
  gl.clearColor(0.98, 0.98, 0.973, 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  gl.enable(gl.DEPTH_TEST);
  gl.depthFunc(gl.LEQUAL);
  gl.useProgram(prog);
  gl.uniformMatrix4fv(U.u_view, false, view);
  gl.uniformMatrix4fv(U.u_proj, false, proj);
  gl.enableVertexAttribArray(0);

  if (show.points && nPts > 0) {
    var dpr = window.devicePixelRatio || 1;
    var px = Math.min(Math.max(pointSize * dpr, sizeRange[0]), sizeRange[1]);
    gl.bindBuffer(gl.ARRAY_BUFFER, ptBuf);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    if (colBuf) {
      gl.bindBuffer(gl.ARRAY_BUFFER, colBuf);
      gl.enableVertexAttribArray(1);
      gl.vertexAttribPointer(1, 3, gl.UNSIGNED_BYTE, true, 0, 0);
    } else {
      gl.disableVertexAttribArray(1);
      gl.vertexAttrib3f(1, COLORS.points[0], COLORS.points[1], COLORS.points[2]);
    }
    gl.uniform1f(U.u_size, px);
    gl.uniform1f(U.u_pull, 0);
    gl.uniform1f(U.u_round, px >= 3 ? 1 : 0);
    // depth cue: the nearest points up to 35 % darker, the farthest as given
    gl.uniform3f(U.u_shade, de - R, 1 / (2 * R), show.shade ? 0.35 : 0);
    gl.drawArrays(gl.POINTS, 0, nPts);
  }
  if (segBuf) {
    gl.bindBuffer(gl.ARRAY_BUFFER, segBuf);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.disableVertexAttribArray(1);
    gl.uniform1f(U.u_size, 1);
    gl.uniform1f(U.u_pull, 0.005 * R);
    gl.uniform1f(U.u_round, 0);
    gl.uniform3f(U.u_shade, 0, 0, 0);
    KINDS.forEach(function (k) {
      var lay = header.lines[k];
      if (!show[k] || lay.segments === 0) { return; }
      var c = COLORS[k];
      gl.vertexAttrib3f(1, c[0], c[1], c[2]);
      gl.drawArrays(gl.LINES, lay.first, 2 * lay.segments);
    });
  }
  if (overlay && overlay.count > 0) {
    gl.disable(gl.DEPTH_TEST);
    gl.bindBuffer(gl.ARRAY_BUFFER, overlay.buf);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.disableVertexAttribArray(1);
    gl.uniform1f(U.u_pull, 0);
    gl.uniform3f(U.u_shade, 0, 0, 0);
    gl.vertexAttrib3f(1, overlay.color[0], overlay.color[1], overlay.color[2]);
    gl.drawArrays(gl.LINES, 0, overlay.count);
    gl.enable(gl.DEPTH_TEST);
  }
}
// For a page that embeds this viewer (stoneline studio): replace the lines (segment vertex pairs relative
// to header.center, grouped by kind as in the file), draw segments over everything, and project a point
// to the canvas's CSS pixels.
function setLines(data, layers) {
  if (segBuf) { gl.deleteBuffer(segBuf); }
  segBuf = data.length ? makeBuffer(data) : null;
  KINDS.forEach(function (k) {
    var lay = header.lines[k] = layers[k] || {first: 0, segments: 0, polylines: 0, vertices: 0};
    var el = document.getElementById("count-" + k);
    if (el && lay.vertices !== undefined) {
      el.textContent = lay.polylines.toLocaleString("en") + (lay.polylines === 1 ? " line, " : " lines, ") +
        lay.vertices.toLocaleString("en") + " vertices";
    }
  });
  requestDraw();
}
function setOverlay(data, color) {
  if (overlay) { gl.deleteBuffer(overlay.buf); }
  overlay = data && data.length ? {buf: makeBuffer(data), count: data.length / 3, color: color || [1, 0.6, 0]} : null;
  requestDraw();
}
function project(p) {
  if (!last.view) { return null; }
  var v = last.view, q = last.proj, c = [0, 0, 0, 0], o = [0, 0, 0, 0];
  for (var i = 0; i < 4; i++) { c[i] = v[i] * p[0] + v[4 + i] * p[1] + v[8 + i] * p[2] + v[12 + i]; }
  for (i = 0; i < 4; i++) { o[i] = q[i] * c[0] + q[4 + i] * c[1] + q[8 + i] * c[2] + q[12 + i] * c[3]; }
  if (o[3] <= 0) { return null; }
  return [(o[0] / o[3] + 1) / 2 * canvas.clientWidth, (1 - o[1] / o[3]) / 2 * canvas.clientHeight];
}
var pending = false;
function requestDraw() {
  if (pending) { return; }
  pending = true;
  window.requestAnimationFrame(draw);
}

// ---------------------------------------------------------------- controls
["points", "shade"].concat(KINDS).forEach(function (k) {
  var box = document.getElementById("show-" + k);
  box.addEventListener("change", function () { show[k] = box.checked; requestDraw(); });
  show[k] = box.checked;
});
sizeInput.addEventListener("input", function () {
  pointSize = parseFloat(sizeInput.value) || 1;
  sizeOut.textContent = sizeInput.value;
  requestDraw();
});
var upSelect = document.getElementById("up");
upSelect.addEventListener("change", function () { cam.up = upSelect.value; resetView(); });
cam.up = upSelect.value in UPS ? upSelect.value : "z";
document.getElementById("reset").addEventListener("click", resetView);
canvas.addEventListener("dblclick", function (ev) { ev.preventDefault(); resetView(); });
canvas.addEventListener("contextmenu", function (ev) { ev.preventDefault(); });

var pointers = {};
var mode = null;
function pointerList() { return Object.keys(pointers).map(function (k) { return pointers[k]; }); }
function pan(dx, dy) {
  var k = 2 * cam.dist * Math.tan(FOV / 2) / Math.max(canvas.clientHeight || canvas.height, 1);
  for (var i = 0; i < 3; i++) { cam.target[i] += (-dx * cam.right[i] + dy * cam.camUp[i]) * k; }
}
function zoom(factor) { cam.dist = Math.min(Math.max(cam.dist * factor, 1e-3 * R), 1e3 * R); }
function pinchState() {
  var p = pointerList();
  var dx = p[1].x - p[0].x, dy = p[1].y - p[0].y;
  return {d: Math.sqrt(dx * dx + dy * dy) || 1, x: (p[0].x + p[1].x) / 2, y: (p[0].y + p[1].y) / 2};
}
var pinch = null;
canvas.addEventListener("pointerdown", function (ev) {
  try { canvas.setPointerCapture(ev.pointerId); } catch (e) { /* ignore */ }
  pointers[ev.pointerId] = {x: ev.clientX, y: ev.clientY};
  var n = pointerList().length;
  if (n >= 2) { mode = "pinch"; pinch = pinchState(); }
  else { mode = (ev.button === 1 || ev.button === 2 || ev.shiftKey) ? "pan" : "orbit"; }
  ev.preventDefault();
});
canvas.addEventListener("pointermove", function (ev) {
  var p = pointers[ev.pointerId];
  if (!p) { return; }
  var dx = ev.clientX - p.x, dy = ev.clientY - p.y;
  p.x = ev.clientX; p.y = ev.clientY;
  if (mode === "orbit") {
    cam.yaw -= dx * 0.008;
    cam.pitch = Math.min(Math.max(cam.pitch + dy * 0.008, -1.5697), 1.5697);
  } else if (mode === "pan") {
    pan(dx, dy);
  } else if (mode === "pinch" && pointerList().length >= 2) {
    var s = pinchState();
    zoom(pinch.d / s.d);
    pan(s.x - pinch.x, s.y - pinch.y);
    pinch = s;
  }
  requestDraw();
});
function pointerEnd(ev) {
  delete pointers[ev.pointerId];
  var n = pointerList().length;
  if (n === 0) { mode = null; } else if (n === 1) { mode = "orbit"; } else { pinch = pinchState(); }
}
canvas.addEventListener("pointerup", pointerEnd);
canvas.addEventListener("pointercancel", pointerEnd);
canvas.addEventListener("wheel", function (ev) {
  ev.preventDefault();
  var unit = ev.deltaMode === 1 ? 0.05 : (ev.deltaMode === 2 ? 1 : 0.0015);
  zoom(Math.exp(Math.max(Math.min(ev.deltaY * unit, 1), -1)));
  requestDraw();
}, {passive: false});
window.addEventListener("resize", requestDraw);
canvas.addEventListener("webglcontextlost", function (ev) {
  ev.preventDefault();
  showMessage("The WebGL context was lost; reload the page to see the view again.");
});

window.stonelineViewer = {header: header, camera: cam, resetView: resetView, draw: draw, show: show,
                          setLines: setLines, setOverlay: setOverlay, project: project, canvas: canvas};
resetView();
draw();              // one frame right away, so that a screenshot catches it
window.stonelineReady = true;
document.documentElement.setAttribute("data-stoneline-ready", "1");
})();
"""
