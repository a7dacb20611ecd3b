"""PNG pictures of labelled points and of feature lines, seen from three sides."""

from __future__ import annotations

import numpy as np

from stoneline.labels import KIND_NAMES, LABEL_COLORS, label_colors

#: (name, horizontal axis, vertical axis, depth axis, s) of each view, z up:
#: front seen from -y, side from +x, top from +z; sorting by s * depth
#: puts the far points first.
VIEWS = (("front", 0, 2, 1, -1.0), ("side", 1, 2, 0, 1.0), ("top", 0, 1, 2, 1.0))


def _figure(size: tuple, dpi: float):
    """A matplotlib Figure on its own Agg canvas.

    No pyplot: its import alone costs about half a second, and it keeps
    every figure alive until closed; the pictures are the same.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def plot_labels(points: np.ndarray, labels: np.ndarray, path, *, title: str = "", max_points: int = 400_000) -> None:
    """Save a PNG of the labelled points from the front, the side and the top.

    Feature points are drawn over the grey ones, nearest last, so that the
    picture reads like a render.

    Parameters
    ----------
    points : (n, 3) float ndarray
    labels : (n,) uint8 ndarray
    path : str or path-like
        Output PNG (written as given; the caller makes it atomic).
    title : str, default=""
    max_points : int, default=400000
        Larger clouds are subsampled (deterministically) for the picture.
    """
    from matplotlib.lines import Line2D

    finite = np.isfinite(points).all(axis=1)
    pts, lab = points[finite], labels[finite]
    if len(pts) > max_points:
        keep = np.random.default_rng(0).choice(len(pts), max_points, replace=False)
        pts, lab = pts[keep], lab[keep]
    colors = label_colors(lab) / 255.0
    ext = np.ptp(pts, axis=0) if len(pts) else np.ones(3)
    fig = _figure((15, 5.5), 110)
    axes = fig.subplots(1, 3)
    size = float(np.clip(4.0e4 / max(len(pts), 1), 0.4, 6.0))
    for ax, (name, h, v, d, sign) in zip(axes, VIEWS):
        # grey points first, then features; within each, far to near
        order = np.lexsort((sign * pts[:, d], lab > 0))
        sizes = np.where(lab[order] > 0, 3.0 * size, size)
        ax.scatter(pts[order, h], pts[order, v], c=colors[order], s=sizes, marker="o", linewidths=0)
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
        pad = 0.03 * max(ext[h], ext[v], 1e-12)
        if len(pts):
            ax.set_xlim(pts[:, h].min() - pad, pts[:, h].max() + pad)
            ax.set_ylim(pts[:, v].min() - pad, pts[:, v].max() + pad)
    handles = [
        Line2D([], [], marker="o", ls="", color=LABEL_COLORS[i] / 255.0, label=name)
        for i, name in KIND_NAMES.items()
    ]
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, format="png")


def plot_lines(points: np.ndarray, polylines, path, *, title: str = "", max_points: int = 100_000,
               views=("front", "side", "top")) -> None:
    """Save a PNG of feature lines over their point cloud, from up to three sides.

    The cloud is drawn as small light-grey dots, the lines on top coloured
    by kind (:data:`stoneline.labels.LABEL_COLORS`: ridge red, valley blue, boundary green),
    with the projections of :data:`VIEWS`, so that the picture matches
    :func:`plot_labels`.

    Parameters
    ----------
    points : (n, 3) float ndarray
        The cloud, in the same (local) coordinates as the polylines; may be
        empty.  Non-finite rows are skipped.
    polylines : sequence of Polyline
        The lines (kinds outside 1..3 are drawn grey).
    path : str or path-like
        Output PNG, written atomically.
    title : str, default=""
    max_points : int, default=100000
        Larger clouds are subsampled (random, fixed seed) for the picture.
    views : sequence of {'front', 'side', 'top'}, default=all three
        Which views to draw, in this order.

    Raises
    ------
    InvalidParameterError
        Bad ``points`` shape, a non-Polyline, an unknown view, or an
        unwritable path.
    """
    from matplotlib.lines import Line2D

    from stoneline.errors import InvalidParameterError
    from stoneline.io.writers import atomic_output

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InvalidParameterError(f"plot_lines: points must have shape (n, 3), found {pts.shape}")
    views = _check_views(views)
    if not isinstance(max_points, (int, np.integer)) or max_points < 1:
        raise InvalidParameterError(f"plot_lines: max_points must be a positive integer, found {max_points!r}")
    segs, seg_kind = _finite_segments(polylines)
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        pts = pts[finite]
    if len(pts) > max_points:
        keep = np.random.default_rng(0).choice(len(pts), int(max_points), replace=False)
        pts = pts[np.sort(keep)]

    fig = _figure((5 * len(views), 5.5), 110)
    axes = fig.subplots(1, len(views), squeeze=False)
    _draw_lines_over_points(axes[0], views, pts, segs, seg_kind)
    handles = [
        Line2D([], [], ls="-", lw=1.5, color=LABEL_COLORS[i] / 255.0, label=name)
        for i, name in KIND_NAMES.items()
    ]
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 0.95 if title else 1))
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, format="png")
    except OSError as exc:
        raise InvalidParameterError(f"{path}: cannot write output ({exc.strerror or exc})") from None


def _check_views(views) -> tuple:
    """``views`` as a non-empty tuple of names of :data:`VIEWS`, or an error naming plot_lines."""
    from stoneline.errors import InvalidParameterError

    names = [v[0] for v in VIEWS]
    if isinstance(views, str):
        views = (views,)
    views = tuple(views)
    unknown = [v for v in views if v not in names]
    if unknown or not views:
        raise InvalidParameterError(
            f"plot_lines: views must be a non-empty selection of {', '.join(names)}, found {views!r}"
        )
    return views


def _finite_segments(polylines) -> tuple[np.ndarray, np.ndarray]:
    """The segments ((s, 2, 3) float64) of the polylines and their kinds ((s,) int64), finite ones only."""
    from stoneline.errors import InvalidParameterError
    from stoneline.geometry.lines import Polyline

    starts, ends, kinds = [], [], []
    for i, pl in enumerate(polylines):
        if not isinstance(pl, Polyline):
            raise InvalidParameterError(
                f"plot_lines: polylines[{i}] must be a Polyline, found {type(pl).__name__}"
            )
        a, b = pl.segments()
        starts.append(np.asarray(a, np.float64).reshape(-1, 3))
        ends.append(np.asarray(b, np.float64).reshape(-1, 3))
        kinds.append(np.full(len(starts[-1]), int(pl.kind), np.int64))
    if not starts:
        return np.zeros((0, 2, 3)), np.zeros(0, np.int64)
    segs = np.stack([np.concatenate(starts), np.concatenate(ends)], axis=1)  # (s, 2, 3)
    seg_kind = np.concatenate(kinds)
    ok = np.isfinite(segs).all(axis=(1, 2))
    return segs[ok], seg_kind[ok]


def _draw_lines_over_points(axes, views, pts: np.ndarray, segs: np.ndarray, seg_kind: np.ndarray) -> None:
    """One panel per view: the points as grey dots, the segments on top in their kind's colour."""
    from matplotlib.collections import LineCollection

    by_name = {v[0]: v for v in VIEWS}
    seg_colors = LABEL_COLORS[np.clip(seg_kind, 0, len(LABEL_COLORS) - 1)] / 255.0
    everything = np.concatenate([pts, segs.reshape(-1, 3)])
    ext = np.ptp(everything, axis=0) if len(everything) else np.ones(3)
    size = float(np.clip(4.0e4 / max(len(pts), 1), 0.4, 6.0))
    grey = LABEL_COLORS[0] / 255.0
    for ax, name in zip(axes, views):
        _, h, v, _, _ = by_name[name]
        if len(pts):
            ax.scatter(pts[:, h], pts[:, v], color=grey, s=size, marker="o", linewidths=0, zorder=1)
        if len(segs):
            ax.add_collection(LineCollection(segs[:, :, [h, v]], colors=seg_colors, linewidths=0.8,
                                             zorder=2))
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
        pad = 0.03 * max(ext[h], ext[v], 1e-12)
        if len(everything):
            ax.set_xlim(everything[:, h].min() - pad, everything[:, h].max() + pad)
            ax.set_ylim(everything[:, v].min() - pad, everything[:, v].max() + pad)


def plot_methods(points: np.ndarray, labels_by_method: dict, path, *, title: str = "", truth=None,
                 max_points: int = 200_000) -> None:
    """Save a PNG comparing the feature points of several methods side by side (the paper's Figs. 9–14).

    One panel per method (and first the truth, when given), all from the
    front view (``VIEWS[0]``), feature points over the grey cloud.

    Parameters
    ----------
    points : (n, 3) float ndarray
    labels_by_method : dict of str to (n,) uint8 ndarray
    path : str or path-like
        Output PNG (written as given; the caller makes it atomic).
    truth : (n,) uint8 or bool ndarray, optional
        Drawn as the first panel (bool: feature points in red).
    """

    panels = []
    if truth is not None:
        t = np.asarray(truth)
        panels.append(("truth", t.astype(np.uint8) if t.dtype != np.bool_ else np.where(t, 1, 0).astype(np.uint8)))
    panels += list(labels_by_method.items())
    finite = np.isfinite(points).all(axis=1)
    keep = np.flatnonzero(finite)
    if len(keep) > max_points:
        keep = np.sort(np.random.default_rng(0).choice(keep, max_points, replace=False))
    pts = points[keep]
    _, h, v, d, sign = VIEWS[0]
    size = float(np.clip(3.0e4 / max(len(pts), 1), 0.3, 5.0))
    fig = _figure((3.6 * len(panels), 4.2), 110)
    axes = fig.subplots(1, len(panels), squeeze=False)
    for ax, (name, labels) in zip(axes[0], panels):
        lab = np.asarray(labels)[keep]
        order = np.lexsort((sign * pts[:, d], lab > 0))
        ax.scatter(pts[order, h], pts[order, v], c=label_colors(lab[order]) / 255.0,
                   s=np.where(lab[order] > 0, 2.5 * size, size), marker="o", linewidths=0)
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, format="png")


def plot_series(series: dict, path, *, xlabel: str, ylabel: str = "F1", title: str = "", logx: bool = False) -> None:
    """Save a PNG line plot: ``series`` maps a name to (x values, y values)."""

    fig = _figure((6.4, 4.2), 110)
    ax = fig.subplots()
    for name, (x, y) in series.items():
        ax.plot(x, y, marker="o", label=name)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format="png")
