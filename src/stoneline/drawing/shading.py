"""The shading of a view on the sheet: stipple, hatch and render, from the light on its surface.

The light (:func:`~stoneline.drawing.visibility.shade_map`, from the upper
left at 45 degrees) is sampled at sheet positions; ``stipple`` puts dots
where it is dark, ``hatch_shade`` strokes at 45 degrees (doubled where
darkest), ``render_image`` a grey raster under the lines.
"""

from __future__ import annotations

import numpy as np

from stoneline.drawing.sheet import SheetImage, Stroke

__all__ = ["hatch_shade", "render_image", "stipple"]

HATCH_SHADE_STEP = 0.8  # mm of paper between the shading's hatch lines (a second set between them where dark)
RENDER_PX_PER_MM = 8.0  # the render's resolution on paper: 203 dpi
STIPPLE_PITCH = 0.7  # mm of paper: at most one dot per cell this wide
STIPPLE_WHITE = 0.7  # light at and above which no dot is drawn: about that of a surface facing the viewer
DOT_RADIUS = 0.12  # mm of paper: a dot is a hexagon this wide drawn with the SHADING pen (0.2 mm): 0.44 mm across


def _light_at(g, to_sheet, px: np.ndarray, py: np.ndarray, n: float) -> np.ndarray:
    """The light (:func:`~stoneline.drawing.visibility.shade_map`) at sheet positions ``px, py`` (NaN: no surface)."""
    light, h0, v0, cell = g.shade
    origin = to_sheet(np.zeros((1, 2)))[0]  # paper -> the view's object mm, the inverse of to_sheet
    j = np.floor(((px - origin[0]) * n - h0) / cell).astype(np.int64)
    i = np.floor(((origin[1] - py) * n - v0) / cell).astype(np.int64)
    ny, nx = light.shape
    inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
    out = np.full(np.shape(px), np.nan)
    out[inside] = light[i[inside], j[inside]]
    return out


def render_image(g, to_sheet, box: tuple, n: float) -> SheetImage:
    """The view's light as a grey raster over its box, RENDER_PX_PER_MM on paper; transparent off the surface.

    Grey from 35 % (in shadow) to white (fully lit), so the lines stay legible on it.
    """
    x0, y0, x1, y1 = box
    w = max(int(np.ceil((x1 - x0) * RENDER_PX_PER_MM)), 1)
    h = max(int(np.ceil((y1 - y0) * RENDER_PX_PER_MM)), 1)
    px, py = np.meshgrid(x0 + (np.arange(w) + 0.5) / RENDER_PX_PER_MM, y0 + (np.arange(h) + 0.5) / RENDER_PX_PER_MM)
    lit = _light_at(g, to_sheet, px, py, n)
    rgba = np.zeros((h, w, 4), np.uint8)
    grey = np.clip(np.rint(255 * (0.35 + 0.65 * np.nan_to_num(lit))), 0, 255).astype(np.uint8)
    rgba[..., 0] = rgba[..., 1] = rgba[..., 2] = grey
    rgba[..., 3] = np.where(np.isfinite(lit), 255, 0)
    return SheetImage(g.name, (float(x0), float(y0), float(x0 + w / RENDER_PX_PER_MM),
                               float(y0 + h / RENDER_PX_PER_MM)), rgba)


def _darkness(lit: np.ndarray) -> np.ndarray:
    """(STIPPLE_WHITE - light) / STIPPLE_WHITE in [0, 1]: 0 on a surface facing the viewer or brighter.

    NaN stays NaN."""
    return np.clip((STIPPLE_WHITE - lit) / STIPPLE_WHITE, 0.0, 1.0)


def stipple(g, to_sheet, box: tuple, n: float) -> list:
    """Dots on a paper grid of STIPPLE_PITCH over the view: a cell gets one with probability darkness^1.5.

    Darkness is :func:`_darkness` of the light of
    :func:`~stoneline.drawing.visibility.shade_map`: a surface facing the
    viewer (light 0.71) and anything brighter stays white, one turned away
    from the light is densest.  Seeded by the view's name: the same drawing
    gives the same dots.
    """
    import zlib

    x0, y0, x1, y1 = box
    xs = np.arange(x0, x1, STIPPLE_PITCH)
    ys = np.arange(y0, y1, STIPPLE_PITCH)
    if not len(xs) or not len(ys):
        return []
    rng = np.random.default_rng(zlib.crc32(g.name.encode()))
    gx, gy = np.meshgrid(xs, ys)
    px = gx.ravel() + rng.uniform(0, STIPPLE_PITCH, gx.size)
    py = gy.ravel() + rng.uniform(0, STIPPLE_PITCH, gx.size)
    lit = _light_at(g, to_sheet, px, py, n)
    dark = _darkness(lit) ** 1.5
    keep = np.isfinite(lit) & (rng.uniform(0, 1, len(px)) < dark)
    ring = DOT_RADIUS * np.c_[np.cos(np.arange(6) * np.pi / 3), np.sin(np.arange(6) * np.pi / 3)]
    return [Stroke(ring + [x, y], "SHADING", closed=True) for x, y in zip(px[keep], py[keep])]


def hatch_shade(g, to_sheet, box: tuple, n: float) -> list:
    """Strokes on layer SHADING along the light's direction (upper left to lower right is across it).

    Lines at 45 degrees, down from the upper left as the light falls, every
    2 HATCH_SHADE_STEP where the darkness (as for the stipple) exceeds 0.25,
    and the lines between them (every HATCH_SHADE_STEP) where it exceeds
    0.6: the shade doubles its strokes.  Each line is sampled every 0.2 mm
    and drawn in its runs of 1 mm or more.
    """
    x0, y0, x1, y1 = box
    d = np.array([np.sqrt(0.5), np.sqrt(0.5)])  # on the sheet (y down): toward the lower right
    m = np.array([-d[1], d[0]])
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    across, along = corners @ m, corners @ d
    out = []
    for k, c in enumerate(np.arange(np.floor(across.min() / HATCH_SHADE_STEP) * HATCH_SHADE_STEP, across.max(),
                                    HATCH_SHADE_STEP)):
        level = 0.25 if k % 2 == 0 else 0.6
        u = np.arange(along.min(), along.max(), 0.2)
        pts = u[:, None] * d + c * m
        inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
        lit = _light_at(g, to_sheet, pts[:, 0], pts[:, 1], n)
        dark = _darkness(lit)
        on = inside & np.isfinite(lit) & (dark > level)
        edges = np.flatnonzero(np.diff(np.r_[0, on.astype(np.int8), 0]))
        for a, b in zip(edges[0::2], edges[1::2]):
            if b - a >= 5:  # 1 mm
                out.append(Stroke(pts[a:b][[0, -1]], "SHADING"))
    return out


#: The title block's fields, as the CLI names them (--title, --object-id, --site, --author, --date).
