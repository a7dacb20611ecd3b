"""PNG pictures of labelled points, seen from three sides."""

from __future__ import annotations

import numpy as np

#: Display colours per label (0 none, 1 ridge, 2 valley, 3 boundary), 0-255 RGB.
LABEL_COLORS = np.array(
    [[200, 200, 200], [220, 30, 30], [30, 70, 220], [20, 160, 60]], dtype=np.uint8
)

#: (name, horizontal axis, vertical axis, depth axis, s) of each view, z up:
#: front seen from -y, side from +x, top from +z; sorting by s * depth
#: puts the far points first.
VIEWS = (("front", 0, 2, 1, -1.0), ("side", 1, 2, 0, 1.0), ("top", 0, 1, 2, 1.0))


def label_colors(labels: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 viewer colours of (n,) labels."""
    return LABEL_COLORS[np.minimum(labels, len(LABEL_COLORS) - 1)]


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
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    finite = np.isfinite(points).all(axis=1)
    pts, lab = points[finite], labels[finite]
    if len(pts) > max_points:
        keep = np.random.default_rng(0).choice(len(pts), max_points, replace=False)
        pts, lab = pts[keep], lab[keep]
    colors = label_colors(lab) / 255.0
    ext = np.ptp(pts, axis=0) if len(pts) else np.ones(3)
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.5), dpi=110)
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
        plt.Line2D([], [], marker="o", ls="", color=LABEL_COLORS[i] / 255.0, label=name)
        for i, name in ((1, "ridge"), (2, "valley"), (3, "boundary"))
    ]
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, format="png")
    plt.close(fig)
