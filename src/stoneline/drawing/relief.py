"""Demarcating curves of a view: the soft relief that has no crease.

Kolomenkin, Shimshoni & Tal, "Demarcating curves for shape illustration"
(SIGGRAPH Asia 2008), made for archaeological reliefs: where a surface
bends from convex to concave, the normal curvature in the direction g in
which curvature changes fastest is zero,

    kappa(g) = II(g, g) = 0,   g = argmax_{|v| = 1} |C(v, v, v)|,

II the second fundamental form and C its derivative (the cubic form).
The curve is drawn where its strength |C(g, g, g)| is high.

Re-implemented from that description on a view's visible surface rather
than on a mesh.  What was filled in:

- The surface is the view's height field z(h, v) (d toward the viewer).
  The points in front (the depth buffer's hidden-line rule, as for every
  line of the drawing) give its gradient through their normals,
  grad z = -(n_h, n_v) / n_d, averaged onto a grid with a Gaussian of
  width ``sigma`` (normalised convolution: gaps between samples are
  bridged, and the edge of the surface does not pull the mean to zero).
- II is the Hessian of z and C its third derivatives, finite differences
  of the smoothed gradient.  The normal curvature of the surface in the
  tangent direction over v is II(v, v) divided by a positive metric
  factor, so its zero crossing is exact; g is taken on the height field.
- Masked: the surface steeper than ``max_slope`` (seen at a slant, near
  the outline, where the occluding contours take over), and the border of
  the surface within ``sigma``.
- Strength is made dimensionless as |C(g)| sigma^2: the change in slope
  across one sigma that the change of curvature makes.  A curve is kept
  where it exceeds ``floor`` (0.1: about 6 degrees), and not within
  ``near`` sigma of a crease line already drawn (a ridge and its valley
  have a demarcating curve between them, which would draw the crease
  three times).  Curves shorter than 4 sigma are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

#: The steepest surface (|grad z|, 56 degrees) the curves are looked for on.
MAX_SLOPE = 1.5

#: Most cells along a side of the finest grid: about 20 float32 fields of it are alive at once.
MAX_SIDE = 2048

#: Directions sampled for g over half a turn (C is odd: |C| has period pi), then refined.
N_ANGLES = 24


@nb.njit(cache=True)
def _cubic(a, b, c, d, co, si):  # pragma: no cover - numba
    return a * co ** 3 + 3.0 * b * co * co * si + 3.0 * c * co * si * si + d * si ** 3


@nb.njit(cache=True)
def _demarcating(hh, hv, vv, a, b, c, d, valid):  # pragma: no cover - numba
    """kappa(g) (NaN where not valid) and |C(g, g, g)| per cell, g the direction of largest |C|.

    g: the best of N_ANGLES directions, refined by the parabola through it
    and its two neighbours.
    """
    ny, nx = hh.shape
    kap = np.full((ny, nx), np.nan)
    strength = np.zeros((ny, nx))
    step = np.pi / N_ANGLES
    vals = np.empty(N_ANGLES)
    cos_k = np.cos(np.arange(N_ANGLES) * step)
    sin_k = np.sin(np.arange(N_ANGLES) * step)
    for i in range(ny):
        for j in range(nx):
            if not valid[i, j]:
                continue
            best, kbest = -1.0, 0
            for k in range(N_ANGLES):
                vals[k] = abs(_cubic(a[i, j], b[i, j], c[i, j], d[i, j], cos_k[k], sin_k[k]))
                if vals[k] > best:
                    best, kbest = vals[k], k
            y0, y1, y2 = vals[(kbest - 1) % N_ANGLES], vals[kbest], vals[(kbest + 1) % N_ANGLES]
            den = y0 - 2.0 * y1 + y2
            t = (kbest + (0.5 * (y0 - y2) / den if den < 0 else 0.0)) * step
            co, si = np.cos(t), np.sin(t)
            kap[i, j] = hh[i, j] * co * co + 2.0 * hv[i, j] * co * si + vv[i, j] * si * si
            strength[i, j] = abs(_cubic(a[i, j], b[i, j], c[i, j], d[i, j], co, si))
    return kap, strength


@dataclass(frozen=True)
class _Grid:
    """A view's visible surface binned on a grid: per cell the points in front, their summed slopes
    (dz/dh, dz/dv) and the share of the cell the depth buffer covers.  Cell (i, j) is centred at
    (h0 + (j + 0.5) cell, v0 + (i + 0.5) cell)."""

    count: np.ndarray
    p: np.ndarray
    q: np.ndarray
    share: np.ndarray
    h0: float
    v0: float
    cell: float

    def coarser(self) -> _Grid:
        """The grid of cells twice as wide: sums of 2 x 2 cells (the share their mean)."""
        def summed(a):
            ny, nx = a.shape
            a = np.pad(a, ((0, ny % 2), (0, nx % 2)))
            return a.reshape(a.shape[0] // 2, 2, a.shape[1] // 2, 2).sum(axis=(1, 3))

        return _Grid(summed(self.count), summed(self.p), summed(self.q), summed(self.share) / 4.0,
                     self.h0, self.v0, 2.0 * self.cell)


def _grid(hvd: np.ndarray, normals_hvd: np.ndarray, buf, tol: float, cell: float, max_slope: float) -> _Grid:
    """The points in front (the buffer's hidden-line rule), their normals turned toward the viewer, binned."""
    from stoneline.drawing.visibility import front_normals

    ok, n, _ = front_normals(hvd, normals_hvd, buf, tol)
    # a point seen nearly edge-on carries no slope worth averaging
    keep = n[:, 2] > 1.0 / np.sqrt(1.0 + (4.0 * max_slope) ** 2)
    n, hv = n[keep], hvd[ok, :2][keep]
    ny = int(np.ceil(buf.depth.shape[0] * buf.cell / cell))
    nx = int(np.ceil(buf.depth.shape[1] * buf.cell / cell))
    flat = (np.minimum(((hv[:, 1] - buf.v0) / cell).astype(np.int64), ny - 1) * nx
            + np.minimum(((hv[:, 0] - buf.h0) / cell).astype(np.int64), nx - 1))
    bi, bj = np.nonzero(buf.covered)
    ratio = buf.cell / cell
    covered = (np.minimum(((bi + 0.5) * ratio).astype(np.int64), ny - 1) * nx
               + np.minimum(((bj + 0.5) * ratio).astype(np.int64), nx - 1))

    def binned(at, weights=None):
        return np.bincount(at, weights=weights, minlength=ny * nx).reshape(ny, nx).astype(np.float32)

    share = np.minimum(binned(covered) * ratio ** 2, 1.0)
    return _Grid(binned(flat), binned(flat, -n[:, 0] / n[:, 2]), binned(flat, -n[:, 1] / n[:, 2]), share,
                 buf.h0, buf.v0, cell)


def _finest(buf, sigma: float) -> float:
    """The finest grid's cell: half the width, no finer than the buffer's, at most MAX_SIDE cells a side."""
    return max(buf.cell, sigma / 2.0, max(buf.depth.shape) * buf.cell / MAX_SIDE)


def demarcating_fields(hvd: np.ndarray, normals_hvd: np.ndarray, buf, tol: float, sigma: float, *,
                       max_slope: float = MAX_SLOPE) -> tuple:
    """kappa(g) and the strength |C(g)| sigma^2 on a grid over a view's visible surface.

    Parameters
    ----------
    hvd, normals_hvd : (n, 3) float ndarray
        The points and their normals in view coordinates (d toward the viewer).
    buf : DepthBuffer
        The view's depth buffer: its covered cells are the surface, and the
        points within ``tol`` of its nearest depth are the ones in front.
    tol : float
    sigma : float
        The Gaussian's width (view units).
    max_slope : float, default=MAX_SLOPE
        Cells whose surface is steeper than this (|grad z|) are masked.

    Returns
    -------
    (kappa, strength, h0, v0, cell)
        (ny, nx) fields on a grid of cells of at least ``sigma`` / 2, kappa
        NaN where masked; cell (i, j) is centred at (h0 + (j + 0.5) cell,
        v0 + (i + 0.5) cell).
    """
    grid = _grid(hvd, normals_hvd, buf, tol, _finest(buf, sigma), max_slope)
    return _fields(grid, sigma, max_slope) + (grid.h0, grid.v0, grid.cell)


def _fields(grid: _Grid, sigma: float, max_slope: float) -> tuple:
    """(kappa, strength) of a binned surface at width sigma."""
    from scipy import ndimage

    cell, s = grid.cell, sigma / grid.cell

    def smoothed(a):
        return ndimage.gaussian_filter(a, s, mode="constant")

    w = smoothed(grid.count)
    with np.errstate(invalid="ignore", divide="ignore"):
        gp, gq = smoothed(grid.p) / w, smoothed(grid.q) / w
    # the surface a sigma inside its border: where three quarters of the Gaussian's window is
    # surface (a sampling's pinholes leave more)
    inside = (smoothed(grid.share) >= 0.75) & (w > 0)
    gp, gq = np.where(inside, gp, 0.0), np.where(inside, gq, 0.0)
    # derivatives reach two cells further: those beside the border are not to be trusted
    valid = ndimage.binary_erosion(inside, iterations=2) & (np.hypot(gp, gq) <= max_slope)
    p_v, p_h = np.gradient(gp, cell)
    q_v, q_h = np.gradient(gq, cell)
    hh, vv, hvm = p_h, q_v, 0.5 * (p_v + q_h)
    p_hv, p_hh = np.gradient(p_h, cell)
    p_vv = np.gradient(p_v, cell, axis=0)
    q_vv, q_vh = np.gradient(q_v, cell)
    q_hh = np.gradient(q_h, cell, axis=1)
    # z_hhh, z_hhv, z_hvv, z_vvv: each mixed one the mean of its two estimates
    kap, strength = _demarcating(hh, hvm, vv, p_hh, 0.5 * (p_hv + q_hh), 0.5 * (p_vv + q_vh), q_vv, valid)
    return kap, strength * sigma ** 2


def demarcating_curves(hvd: np.ndarray, normals_hvd: np.ndarray, buf, tol: float, sigma: float, *,
                       floor: float = 0.1, creases=(), near: float = 1.5, min_length: float = 4.0,
                       octaves: int = 4) -> list:
    """The demarcating curves (k, 2) of a view: zero crossings of kappa(g) where the strength is high.

    The relief is looked for at widths ``sigma`` x 1, 2, 4, ... (``octaves``
    of them, up to a sixteenth of the surface's extent), each on a grid
    half as fine as the one before: a broad form reaches the floor only at
    its own width, a fine one at the finest.  A curve is kept at the finest
    width it is found at: a coarser one within ``near`` of it is the same
    relief.

    Parameters
    ----------
    hvd, normals_hvd, buf, tol, sigma
        As for :func:`demarcating_fields`; ``sigma`` the finest width.
    floor : float, default=0.1
        Least strength |C(g)| sigma^2 along a drawn curve.
    creases : list of (k, 2) float ndarray
        The view's visible crease lines (h, v): no curve within ``near``
        widths of them.
    near : float, default=1.5
    min_length : float, default=4
        Shorter curves (times their width) are dropped.
    octaves : int, default=4
    """
    from contourpy import contour_generator

    rows, cols = np.flatnonzero(buf.covered.any(axis=1)), np.flatnonzero(buf.covered.any(axis=0))
    extent = (max(np.ptp(rows), np.ptp(cols)) + 1) * buf.cell if len(rows) else 0.0
    grid = _grid(hvd, normals_hvd, buf, tol, _finest(buf, sigma), MAX_SLOPE)
    drawn = _Samples(creases, 0.5 * grid.cell)
    out: list = []
    for k in range(octaves):
        width = sigma * 2.0 ** k
        if k and width > extent / 16.0:
            break
        if k:
            grid = grid.coarser()
        kap, strength = _fields(grid, width, MAX_SLOPE)
        keep = np.isfinite(kap) & (strength >= floor)
        if keep.any():
            at = np.nonzero(keep)
            keep[at] = ~drawn.near(np.c_[grid.h0 + (at[1] + 0.5) * grid.cell, grid.v0 + (at[0] + 0.5) * grid.cell],
                                   near * width)
        if not keep.any():
            continue
        ny, nx = kap.shape
        gen = contour_generator(x=grid.h0 + (np.arange(nx) + 0.5) * grid.cell,
                                y=grid.v0 + (np.arange(ny) + 0.5) * grid.cell,
                                z=np.ma.masked_array(np.where(keep, kap, 0.0), mask=~keep), line_type="Separate")
        found = [c_ for c_ in map(np.asarray, gen.lines(0.0))
                 if len(c_) >= 2 and np.linalg.norm(np.diff(c_, axis=0), axis=1).sum() >= min_length * width]
        drawn.add(found)
        out += found
    return out


class _Samples:
    """Points every ``step`` along polylines, to ask which positions lie near them."""

    def __init__(self, lines, step: float):
        self.step = step
        self.trees: list = []
        self.add(lines)

    def add(self, lines) -> None:
        from scipy.spatial import cKDTree

        lines = [np.asarray(ln, dtype=np.float64) for ln in lines if len(ln) >= 2]
        if not lines:
            return
        a = np.vstack([ln[:-1] for ln in lines])
        b = np.vstack([ln[1:] for ln in lines])
        steps = np.ceil(np.linalg.norm(b - a, axis=1) / self.step).astype(np.int64) + 1
        seg = np.repeat(np.arange(len(a)), steps)
        t = (np.arange(len(seg)) - np.repeat(np.cumsum(steps) - steps, steps)) / np.repeat(steps, steps)
        self.trees.append(cKDTree(a[seg] + t[:, None] * (b[seg] - a[seg])))

    def near(self, hv: np.ndarray, dist: float) -> np.ndarray:
        """Whether each (h, v) lies within ``dist`` of a sample."""
        out = np.zeros(len(hv), dtype=bool)
        for tree in self.trees:
            out |= tree.query(hv, distance_upper_bound=dist, workers=-1)[0] <= dist
        return out
