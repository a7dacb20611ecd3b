"""Exact nearest segment of query points, searched through samples of the segments.

Shared by the per-point truth (:func:`stoneline.evaluate.truth.truth_from_segments`)
and the curve scores (:func:`stoneline.evaluate.curves.curve_scores`).
"""

from __future__ import annotations

import numpy as np

#: :func:`~stoneline.evaluate.truth.truth_from_segments` and
#: :func:`~stoneline.evaluate.curves.curve_scores` refuse to build more samples than this.
MAX_SEGMENT_SAMPLES = 50_000_000


def point_segment_dist2(p, a, ab, ab2):
    """Squared distance of points ``p`` to segments ``a + t ab``, t in [0, 1]."""
    ap = p - a
    t = np.einsum("...j,...j->...", ap, ab) / np.where(ab2 > 0.0, ab2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.einsum("...j,...j->...", d, d)


def exact_nearest(q, tree, seg_of, a, ab, ab2, tol: float, bound: float, *, k0: int, margin: float = 0.0):
    """Exact nearest segment of each query point, searched through segment samples.

    ``tree`` holds samples of the segments ``a + t ab`` (sample ``i`` lies on
    segment ``seg_of[i]``) such that every point of a segment is within
    ``bound`` of one of its samples.  Candidates are the segments of the
    ``k`` nearest samples, ``k`` doubling from ``k0`` until no nearer segment
    within ``tol`` can be hidden beyond the ``k``-th sample.

    Returns
    -------
    cand : (c,) int64 ndarray
        Rows of ``q`` with a sample within ``tol + bound``.
    best_d2, best_seg : (c,) ndarrays
        Squared distance to, and index of, the nearest segment of each
        candidate (it may still lie beyond ``tol``).
    """
    total = tree.n
    r = (tol + bound) * (1.0 + margin)
    ds, _ = tree.query(q, k=1, distance_upper_bound=r)
    cand = np.flatnonzero(np.isfinite(ds))
    best_d2 = np.full(cand.size, np.inf)
    best_seg = np.full(cand.size, -1, dtype=np.int64)
    todo = np.arange(cand.size)
    k = k0
    while todo.size:
        kk = min(k, total)
        pts = q[cand[todo]]
        dk, ik = tree.query(pts, k=kk, distance_upper_bound=r)
        if kk == 1:
            dk, ik = dk[:, None], ik[:, None]
        valid = np.isfinite(dk)
        sg = seg_of[np.where(valid, ik, 0)]                     # (m, kk)
        d2 = point_segment_dist2(pts[:, None, :], a[sg], ab[sg], ab2[sg])
        d2 = np.where(valid, d2, np.inf)
        col = np.argmin(d2, axis=1)
        rows = np.arange(todo.size)
        best_d2[todo] = d2[rows, col]
        best_seg[todo] = sg[rows, col]
        if kk >= total:
            break
        # a segment nearer than the best found (and within tol) has a sample within
        # min(best, tol) + bound: unresolved while the k-th sample is that close
        need = np.minimum(np.sqrt(best_d2[todo]), tol) + bound
        todo = todo[valid[:, -1] & (dk[:, -1] <= need)]
        k *= 2
    return cand, best_d2, best_seg
