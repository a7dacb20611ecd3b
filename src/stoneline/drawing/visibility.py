"""Visibility from the cloud's own depth, and the outline of each view.

The points of a view, (h, v, d) with d toward the viewer, are splatted into a
depth buffer: each point covers the cells within its local spacing and the
buffer keeps the nearest depth.  A line sample is visible when it is not
behind the buffer by more than a tolerance.  The covered cells give the
view's silhouette (the outline: outer contour and holes), and cells where the
depth jumps give the inner contours where one part of the object passes in
front of another.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError

#: Most cells along one side of a depth buffer (memory: 4 bytes per cell).
MAX_SIDE = 4096


@dataclass(frozen=True)
class DepthBuffer:
    """Nearest depth per cell (-inf = empty) over a regular grid.

    Cell (i, j) covers h in [h0 + j·cell, h0 + (j+1)·cell), v likewise from v0
    (row i = v increasing).
    """

    depth: np.ndarray
    h0: float
    v0: float
    cell: float

    def cells(self, hv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of (n, 2) positions (clipped into the grid)."""
        ny, nx = self.depth.shape
        j = np.clip(np.floor((hv[:, 0] - self.h0) / self.cell).astype(np.int64), 0, nx - 1)
        i = np.clip(np.floor((hv[:, 1] - self.v0) / self.cell).astype(np.int64), 0, ny - 1)
        return i, j

    @property
    def covered(self) -> np.ndarray:
        return np.isfinite(self.depth)


@nb.njit(cache=True)
def _splat(h, v, d, rad, h0, v0, cell, ny, nx):  # pragma: no cover - numba
    """Nearest depth per cell over the discs of the points.

    ``z = max(z, float32(d))`` inside the disc is the same as "``z = d``
    where ``d > z``" (rounding to float32 is monotonic), and without a
    branch per cell.
    """
    z = np.full((ny, nx), -np.inf, dtype=np.float32)
    ninf = np.float32(-np.inf)
    cx = np.empty(nx)  # cell centres
    for j in range(nx):
        cx[j] = h0 + (j + 0.5) * cell
    cy = np.empty(ny)
    for i in range(ny):
        cy[i] = v0 + (i + 0.5) * cell
    for k in range(h.shape[0]):
        r = rad[k]
        rc = int(r / cell) + 1
        hk = h[k]
        vk = v[k]
        cj = int((hk - h0) / cell)
        ci = int((vk - v0) / cell)
        r2 = r * r
        dk = np.float32(d[k])
        j0 = max(0, cj - rc)
        j1 = min(nx, cj + rc + 1)
        for i in range(max(0, ci - rc), min(ny, ci + rc + 1)):
            dv = cy[i] - vk
            dv2 = dv * dv
            row = z[i]
            for j in range(j0, j1):
                dh = cx[j] - hk
                row[j] = max(row[j], dk if dh * dh + dv2 <= r2 else ninf)
    return z


@nb.njit(cache=True)
def _extent(p):  # pragma: no cover - numba
    """(all finite, (min h, min v), (max h, max v)) of (n, 3) points, in one pass."""
    lo = np.full(2, np.inf)
    hi = np.full(2, -np.inf)
    finite = True
    for k in range(p.shape[0]):
        for c in range(2):
            x = p[k, c]
            lo[c] = min(lo[c], x)
            hi[c] = max(hi[c], x)
        finite = finite and np.isfinite(p[k, 0]) and np.isfinite(p[k, 1]) and np.isfinite(p[k, 2])
    return finite, lo, hi


def depth_buffer(hvd: np.ndarray, radius, cell: float) -> DepthBuffer:
    """Splat (n, 3) view coordinates into a depth buffer.

    Parameters
    ----------
    hvd : (n, 3) float ndarray
        Points in view coordinates (h, v, d).
    radius : float or (n,) float ndarray
        Splat radius per point (its local spacing).
    cell : float
        Cell size; raised if the grid would exceed :data:`MAX_SIDE` cells a side.
    """
    p = np.asarray(hvd, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise InvalidParameterError("depth_buffer: expected a non-empty finite (n, 3) array")
    finite, lo, hi = _extent(p)
    if not finite:
        raise InvalidParameterError("depth_buffer: expected a non-empty finite (n, 3) array")
    rad = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(p),)).copy()
    pad = float(rad.max()) + cell
    lo = lo - pad
    hi = hi + pad
    cell = max(float(cell), float((hi - lo).max()) / MAX_SIDE)
    nx, ny = (np.ceil((hi - lo) / cell).astype(np.int64) + 1).tolist()
    rad = np.maximum(rad, 0.5 * cell)  # every point covers at least its own cell
    z = _splat(p[:, 0], p[:, 1], p[:, 2], rad, lo[0], lo[1], cell, ny, nx)
    return DepthBuffer(depth=z, h0=float(lo[0]), v0=float(lo[1]), cell=cell)


def _resample(points: np.ndarray, step: float) -> np.ndarray:
    """Vertices of a polyline plus points every ``step`` along each segment."""
    a, b = points[:-1], points[1:]
    n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(np.int64))
    seg = np.repeat(np.arange(len(a)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    out = a[seg] + t[:, None] * (b - a)[seg]
    return np.vstack([out, points[-1:]])


@nb.njit(cache=True)
def _visible_at(s, k, depth, h0, v0, cell, two_cell, tol, splat, max_slope):  # pragma: no cover - numba
    """Whether sample ``s[k]`` = (h, v, d) is visible against the buffer (see :func:`split_visible`)."""
    ny, nx = depth.shape
    j = min(max(int(np.floor((s[k, 0] - h0) / cell)), 0), nx - 1)
    i = min(max(int(np.floor((s[k, 1] - v0) / cell)), 0), ny - 1)
    own = np.float64(depth[i, j])
    hi = -np.inf
    lo = np.inf
    for di in range(-1, 2):
        ii = min(max(i + di, 0), ny - 1)
        for dj in range(-1, 2):
            z = np.float64(depth[ii, min(max(j + dj, 0), nx - 1)])
            if np.isfinite(z):
                hi = max(hi, z)
                lo = min(lo, z)
    slope = (hi - lo) / two_cell if np.isfinite(hi) and np.isfinite(lo) else 0.0
    slope = min(slope, max_slope)
    surface = own if np.isfinite(own) else hi  # an empty own cell: the nearest around it
    return not (s[k, 2] < surface - (tol + slope * splat))


@nb.njit(cache=True)
def _split_lines(p, line_start, nseg, depth, h0, v0, cell, tol, splat, max_slope, min_run,
                 compact):  # pragma: no cover - numba
    """Resample, classify and cut every line (see :func:`split_visible_lines`).

    ``p`` holds the lines' vertices one line after the other (line ``l`` is
    ``p[line_start[l]:line_start[l + 1]]``), ``nseg[q]`` the samples of the
    segment from vertex q to q + 1.  Returns the runs' (h, v) points, each
    run's first point, its visibility and each line's first run.
    """
    nlines = line_start.shape[0] - 1
    total = 0
    longest = 0
    for ln in range(nlines):
        m = 1
        for q in range(line_start[ln], line_start[ln + 1] - 1):
            m += nseg[q]
        total += m
        longest = max(longest, m)
    s = np.empty((longest, 3))
    vertex = np.empty(longest, dtype=np.bool_)
    vis = np.empty(longest, dtype=np.bool_)
    bounds = np.empty(longest + 1, dtype=np.int64)
    flip = np.empty(longest, dtype=np.bool_)
    out = np.empty((2 * total + 1, 2))  # a run repeats the last sample of the one before
    run_start = np.empty(total + 1, dtype=np.int64)
    run_vis = np.empty(total + 1, dtype=np.bool_)
    line_run = np.empty(nlines + 1, dtype=np.int64)
    two_cell = 2.0 * cell
    npt = 0
    nrun = 0
    for ln in range(nlines):
        line_run[ln] = nrun
        if line_start[ln + 1] == line_start[ln]:
            continue
        # resample (as _resample): the vertices and points every cell along each segment
        m = 0
        for q in range(line_start[ln], line_start[ln + 1] - 1):
            nq = nseg[q]
            for t_ in range(nq):
                t = t_ / nq
                for c in range(3):
                    s[m, c] = p[q, c] + t * (p[q + 1, c] - p[q, c])
                vertex[m] = t_ == 0
                m += 1
        last = line_start[ln + 1] - 1
        for c in range(3):
            s[m, c] = p[last, c]
        vertex[m] = True
        m += 1
        for k in range(m):
            vis[k] = _visible_at(s, k, depth, h0, v0, cell, two_cell, tol, splat, max_slope)
        # inner runs shorter than min_run flip to their neighbours' state, each
        # pass over the runs of the one before (at most 4 passes)
        if min_run > 1 and m > 1:
            for _ in range(4):
                nb_ = 0
                bounds[nb_] = 0
                nb_ += 1
                for k in range(1, m):
                    if vis[k] != vis[k - 1]:
                        bounds[nb_] = k
                        nb_ += 1
                bounds[nb_] = m
                nb_ += 1
                any_short = False
                for r in range(1, nb_ - 2):
                    flip[r] = bounds[r + 1] - bounds[r] < min_run
                    any_short = any_short or flip[r]
                if not any_short:
                    break
                for r in range(1, nb_ - 2):
                    if flip[r]:
                        state = not vis[bounds[r]]
                        for k in range(bounds[r], bounds[r + 1]):
                            vis[k] = state
        # cut into runs; consecutive runs share their end sample
        a = 0
        while a < m:
            b = a + 1
            while b < m and vis[b] == vis[a]:
                b += 1
            a0 = max(a - 1, 0)
            if b - a0 >= 2:
                run_start[nrun] = npt
                run_vis[nrun] = vis[a]
                nrun += 1
                for k in range(a0, b):
                    if not compact or vertex[k] or k == a0 or k == b - 1:
                        out[npt, 0] = s[k, 0]
                        out[npt, 1] = s[k, 1]
                        npt += 1
            a = b
    line_run[nlines] = nrun
    run_start[nrun] = npt
    return out[:npt], run_start[:nrun + 1], run_vis[:nrun], line_run


def split_visible_lines(lines_hvd, buf: DepthBuffer, tol: float, min_run: int = 3, *, splat: float = 0.0,
                        max_slope: float = 5.0, compact: bool = False) -> list:
    """:func:`split_visible` of many lines at once.

    Parameters
    ----------
    lines_hvd : sequence of (m, 3) float ndarray
        Each line's vertices in view coordinates (m >= 1).
    buf, tol, min_run, splat, max_slope
        As for :func:`split_visible`.
    compact : bool, default=False
        Keep of each run only its end samples and the line's own vertices:
        the samples between lie on the line's straight segments, so the run
        draws the very same path with far fewer points.

    Returns
    -------
    list of list of ((k, 2) float ndarray, bool)
        The runs of each line, as :func:`split_visible` returns them.
    """
    lines = [np.asarray(x, dtype=np.float64).reshape(-1, 3) for x in lines_hvd]
    if not lines:
        return []
    p = np.concatenate(lines)
    sizes = np.array([len(x) for x in lines], dtype=np.int64)
    line_start = np.r_[0, np.cumsum(sizes)]
    # samples per segment, as _resample counts them (the segments that join two lines unused)
    nseg = np.maximum(1, np.ceil(np.linalg.norm(p[1:] - p[:-1], axis=1) / buf.cell).astype(np.int64))
    nseg = np.r_[nseg, 1]
    pts, run_start, run_vis, line_run = _split_lines(
        p, line_start, nseg, buf.depth, float(buf.h0), float(buf.v0), float(buf.cell), float(tol), float(splat),
        float(max_slope), int(min_run), bool(compact))
    runs = [(pts[run_start[r]:run_start[r + 1]], bool(run_vis[r])) for r in range(len(run_vis))]
    return [runs[line_run[ln]:line_run[ln + 1]] for ln in range(len(lines))]


def split_visible(hvd_line: np.ndarray, buf: DepthBuffer, tol: float, min_run: int = 3, *, splat: float = 0.0,
                  max_slope: float = 5.0):
    """Cut one projected line into visible and hidden runs.

    Parameters
    ----------
    hvd_line : (m, 3) float ndarray
        The line's vertices in view coordinates.
    buf : DepthBuffer
    tol : float
        A sample is visible when its depth >= the buffer's depth at its cell
        minus ``tol + slope * splat``.  A splat of radius r on a surface
        sloping by ``slope`` (depth per unit across the view) lies up to
        ``slope * r`` in front of the surface under a sample, so the
        allowance grows where the surface turns away from the viewer; the
        slope is measured on the buffer (3 x 3 cells) and capped at
        ``max_slope``, so depth jumps (occlusions) still hide.
    min_run : int, default=3
        Runs of fewer samples take the state of their neighbours (no
        flicker along a line that grazes the surface).
    splat : float, default=0
        The buffer's splat radius.
    max_slope : float, default=5.0
        About 79 degrees.  Measured (docs/drawing.md): lines on a sphere
        classified right on 98 % of their length (none hidden shown), back
        lines of a slab 4 spacings thick hidden on 94 %.

    Returns
    -------
    list of ((k, 2) float ndarray, bool)
        (h, v) runs in order, with True for visible.  Consecutive runs share
        their end sample, so the drawn line stays continuous.
    """
    return split_visible_lines([hvd_line], buf, tol, min_run, splat=splat, max_slope=max_slope)[0]


@nb.njit(cache=True)
def _edt(mask):  # pragma: no cover - numba
    """Euclidean distance of each True cell to the nearest False cell (0 on False cells).

    The same values as ``scipy.ndimage.distance_transform_edt``: the squared
    distances are exact integers (a column pass, then the lower envelope of
    parabolas along the rows, Felzenszwalb & Huttenlocher 2012), and their
    square roots are rounded once.  Cells with no False cell in the whole
    grid get a distance larger than the grid.
    """
    ny, nx = mask.shape
    big = 2 * (ny + nx) + 2
    g = np.empty((ny, nx), dtype=np.int64)  # distance to the nearest False cell of the column
    for j in range(nx):
        g[0, j] = 0 if not mask[0, j] else big
    for i in range(1, ny):
        for j in range(nx):
            g[i, j] = 0 if not mask[i, j] else min(g[i - 1, j] + 1, big)
    for i in range(ny - 2, -1, -1):
        for j in range(nx):
            g[i, j] = min(g[i, j], g[i + 1, j] + 1)
    out = np.empty((ny, nx), dtype=np.float64)
    f = np.empty(nx, dtype=np.int64)
    v = np.empty(nx, dtype=np.int64)
    zb = np.empty(nx + 1, dtype=np.float64)
    for i in range(ny):
        for q in range(nx):
            f[q] = g[i, q] * g[i, q]
        k = 0
        v[0] = 0
        zb[0] = -np.inf
        zb[1] = np.inf
        for q in range(1, nx):
            while True:
                p = v[k]
                s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
                if s <= zb[k] and k > 0:
                    k -= 1
                else:
                    break
            k += 1
            v[k] = q
            zb[k] = s
            zb[k + 1] = np.inf
        k = 0
        for q in range(nx):
            while zb[k + 1] < q:
                k += 1
            p = v[k]
            out[i, q] = np.sqrt(float((q - p) * (q - p) + f[p]))
    return out


@nb.njit(cache=True)
def _label_max(values, labels, n):  # pragma: no cover - numba
    """Largest value per label 1..n (as ``scipy.ndimage.maximum``; -inf for an absent label)."""
    out = np.full(n + 1, -np.inf)
    for i in range(labels.shape[0]):
        for j in range(labels.shape[1]):
            lab = labels[i, j]
            if lab > 0 and values[i, j] > out[lab]:
                out[lab] = values[i, j]
    return out[1:]


@nb.njit(cache=True)
def _depth_steps(depth, cov, jump):  # pragma: no cover - numba
    """Covered cells on the nearer side of a depth step larger than ``jump`` to a neighbour below or right."""
    ny, nx = depth.shape
    edge = np.zeros((ny, nx), dtype=np.bool_)
    for i in range(ny):
        for j in range(nx):
            a = np.float64(depth[i, j])
            if not np.isfinite(a):
                continue
            if i + 1 < ny:
                b = np.float64(depth[i + 1, j])
                if np.isfinite(b):
                    step = a - b
                    if step > jump:
                        edge[i, j] = True
                    elif step < -jump:
                        edge[i + 1, j] = True
            if j + 1 < nx:
                b = np.float64(depth[i, j + 1])
                if np.isfinite(b):
                    step = a - b
                    if step > jump:
                        edge[i, j] = True
                    elif step < -jump:
                        edge[i, j + 1] = True
    for i in range(ny):
        for j in range(nx):
            edge[i, j] = edge[i, j] and cov[i, j]
    return edge


def outline_contours(buf: DepthBuffer, jump: float, *, splat: float = 0.0, close: int = 1,
                     min_cells: int = 8) -> tuple[list, list]:
    """The silhouette and the inner depth-jump contours of a view.

    Parameters
    ----------
    buf : DepthBuffer
    jump : float
        A depth step larger than this between neighbouring cells is an
        occluding contour.
    splat : float, default=0
        The splat radius the buffer was made with.  The covered region is
        eroded by it (dilation by the splats, then erosion: a morphological
        closing of the points), so the silhouette runs along the outermost
        points, not a splat radius outside them.
    close : int, default=1
        Further closing iterations that seal gaps between splats.
    min_cells : int, default=8
        Silhouette components and holes smaller than this many cells are
        dropped (specks of noise, pinholes).

    Returns
    -------
    outer : list of (k, 2) float ndarray
        Closed contours (h, v) of the covered region, holes included.
    inner : list of (k, 2) float ndarray
        Open or closed chains (h, v) along the nearer side of depth jumps.
    """
    cov, lab, n, same = _cleaned_coverage(buf.covered, close, min_cells)
    outer = _silhouette(buf, cov, lab if same else None, n, splat)
    inner = _inner_contours(buf, cov, float(jump), min_cells)
    return outer, inner


def _cleaned_coverage(cov: np.ndarray, close: int, min_cells: int):
    """The covered cells, closed ``close`` times, without specks or pinholes under ``min_cells``.

    Returns ``(cov, lab, n, same)``: the labels ``lab`` of the ``n``
    components of the closed coverage, and whether ``cov`` is still as
    labelled there (no speck or pinhole was removed).
    """
    from scipy import ndimage

    if close > 0:
        cov = ndimage.binary_closing(cov, iterations=close, border_value=0)
    lab, n = ndimage.label(cov)
    same = True  # cov still as labelled in lab
    if n:
        sizes = np.bincount(lab.ravel())
        if (sizes[1:] < min_cells).any():  # else every component stays: cov as it is
            cov = (sizes >= min_cells)[lab] & (lab > 0)
            same = False
    holes, nh = ndimage.label(~cov)
    if nh:
        hs = np.bincount(holes.ravel())
        border = np.unique(np.r_[holes[0], holes[-1], holes[:, 0], holes[:, -1]])
        small = hs < min_cells
        small[border] = False
        small[0] = False
        if small.any():
            cov = cov | small[holes]
            same = False
    return cov, lab, n, same


def _silhouette(buf: DepthBuffer, cov: np.ndarray, lab, n: int, splat: float) -> list:
    """Closed contours (h, v) of the covered region ``cov``, a splat radius inside the splats' edge.

    ``lab`` (with ``n`` components) are the labels of ``cov`` when known, else None.
    """
    from contourpy import contour_generator
    from scipy import ndimage

    ny, nx = cov.shape
    padded = np.zeros((ny + 2, nx + 2), dtype=bool)
    padded[1:-1, 1:-1] = cov
    # distance (cells) of each covered cell to the uncovered region: its level set at
    # the splat radius is the erosion of the splats, i.e. the outermost points
    field_ = _edt(padded)
    level = splat / buf.cell + 0.5 if splat > 0 else 0.5
    # a part thinner than two splat radii (an edge-on sheet, a rod) never reaches that
    # level: stretch its field so that its outline runs around its middle instead
    if lab is not None:  # the labels of the padded grid are those of cov (the same scan order)
        comp = np.zeros((ny + 2, nx + 2), dtype=lab.dtype)
        comp[1:-1, 1:-1] = lab
        nc = n
    else:
        comp, nc = ndimage.label(padded)
    if nc:
        peak = _label_max(field_, comp, nc)
        stretch = np.where(peak < level + 0.25, (level + 0.5) / np.maximum(peak, 1e-9), 1.0)
        if (stretch != 1.0).any():  # else the field times 1.0 is the field
            field_ = np.where(comp > 0, field_ * np.r_[1.0, stretch][comp], field_)
    x = buf.h0 + (np.arange(nx + 2) - 0.5) * buf.cell
    y = buf.v0 + (np.arange(ny + 2) - 0.5) * buf.cell
    gen = contour_generator(x=x, y=y, z=field_, line_type="Separate")
    outer = [np.asarray(c)[:-1] if np.allclose(c[0], c[-1]) else np.asarray(c) for c in gen.lines(level)]
    return [c for c in outer if len(c) >= 3]


def _inner_contours(buf: DepthBuffer, cov: np.ndarray, jump: float, min_cells: int) -> list:
    """Chains (h, v) along the nearer cell of each depth step larger than ``jump`` inside ``cov``."""
    edge = _depth_steps(buf.depth, cov, jump)
    if not edge.any():
        return []
    from stoneline.geometry.lines import Polyline
    from stoneline.method.curves import grow_curves, link_ends

    ii, jj = np.nonzero(edge)
    # grown in cell units, where distances are exact: the chains do not depend on the units
    pts = np.c_[jj + 0.5, ii + 0.5, np.zeros(len(ii))]
    chains, closed = grow_curves(pts, 2.5, absorb=0.6)
    lines = [Polyline(pts[c], 1, bool(z_) and len(c) >= 3) for c, z_ in zip(chains, closed)]
    lines = link_ends(lines, 4.0, 35.0, tangent_span=2.5)
    origin = np.array([buf.h0, buf.v0])
    return [origin + pl.points[:, :2] * buf.cell for pl in lines if pl.length() >= min_cells]


#: The light of the shading: from the upper left at 45 degrees, and 45 degrees toward the viewer.
LIGHT = np.array([-0.5, 0.5, np.sqrt(0.5)])


def front_normals(hvd: np.ndarray, normals_hvd: np.ndarray, buf: DepthBuffer, tol: float) -> tuple:
    """The points a view sees and their normals as seen: ``(ok, normals, (rows, columns))``.

    ``ok``: the points within ``tol`` of their cell's nearest depth (the
    hidden-line rule) with a finite normal; ``normals`` theirs, turned toward
    the viewer where they point away (a surface seen faces its viewer,
    whatever the orientation gave); the buffer cell of every point.
    """
    i, j = buf.cells(hvd[:, :2])
    n = np.asarray(normals_hvd, dtype=np.float64)
    ok = (hvd[:, 2] >= buf.depth[i, j] - tol) & np.isfinite(n).all(axis=1)
    return ok, n[ok] * np.where(n[ok, 2] < 0, -1.0, 1.0)[:, None], (i, j)


def shade_map(hvd: np.ndarray, normals_hvd: np.ndarray, buf: DepthBuffer, tol: float) -> tuple:
    """The light on the visible surface of a view: (ny, nx) intensity in [0, 1] (NaN: no surface), its grid.

    Each point in front (within ``tol`` of the buffer's nearest depth) adds
    max(0, n . LIGHT) to its cell (n turned toward the viewer where it points
    away: a surface seen faces its viewer, whatever the orientation gave) of a grid twice as coarse as the buffer's;
    a cell's intensity is the mean, and a covered cell without a point takes
    the Gaussian mean of its neighbours'.  Returns ``(intensity, h0, v0, cell)``.
    """
    ok, n, (i, j) = front_normals(hvd, normals_hvd, buf, tol)
    lit = np.clip(n @ LIGHT, 0.0, 1.0)
    ny, nx = (buf.depth.shape[0] + 1) // 2, (buf.depth.shape[1] + 1) // 2
    flat = (i[ok] // 2) * nx + j[ok] // 2
    total = np.bincount(flat, weights=lit, minlength=ny * nx)
    count = np.bincount(flat, minlength=ny * nx)
    from scipy import ndimage

    total, count = total.reshape(ny, nx), count.reshape(ny, nx).astype(np.float64)
    # cells of the surface without a point of their own (gaps between the samples) take their neighbours' light
    near_t, near_c = ndimage.gaussian_filter(total, 1.0), ndimage.gaussian_filter(count, 1.0)
    cov = np.zeros((2 * ny, 2 * nx), dtype=bool)
    cov[:buf.depth.shape[0], :buf.depth.shape[1]] = buf.covered
    surface = cov.reshape(ny, 2, nx, 2).any(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(count > 0, total / np.maximum(count, 1), np.where(surface & (near_c > 1e-3),
                                                                           near_t / near_c, np.nan))
    return out, buf.h0, buf.v0, 2.0 * buf.cell
