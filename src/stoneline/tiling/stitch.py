"""Lines across tile borders: each tile's lines are cut to its core box, then joined across the cuts."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from stoneline.method.curves import Polyline


def clip_polyline(pl: Polyline, lo: np.ndarray, hi: np.ndarray) -> list:
    """The pieces of a polyline inside the box ``[lo, hi]``, cut exactly on the box's faces.

    Returns a list of ``(Polyline, cut_start, cut_end)``: whether each end
    was made by a cut (and may continue in a neighbouring tile).
    """
    p = pl.points
    if pl.closed:
        p = np.vstack([p, p[:1]])
    inside = np.all((p >= lo) & (p <= hi), axis=1)
    if inside.all():
        return [(pl, False, False)]
    pieces = []
    cur: list = []
    start_cut = False
    for i in range(len(p)):
        if inside[i]:
            if not cur and i > 0:  # entering: the crossing point first
                cur.append(_crossing(p[i - 1], p[i], lo, hi))
                start_cut = True
            elif not cur:
                start_cut = False
            cur.append(p[i])
        elif cur:  # leaving
            cur.append(_crossing(p[i], p[i - 1], lo, hi))
            pieces.append((np.array(cur), start_cut, True))
            cur = []
    if cur:
        pieces.append((np.array(cur), start_cut, False))
    if pl.closed and len(pieces) > 1 and inside[0] and not pieces[0][1]:
        # a loop cut open: its first and last pieces are one
        first, last = pieces[0], pieces[-1]
        pieces = [(np.vstack([last[0], first[0][1:]]), last[1], first[2])] + pieces[1:-1]
    out = []
    for pts, a, b in pieces:
        if len(pts) >= 2 and np.ptp(pts, axis=0).max() > 0:
            out.append((Polyline(pts, pl.kind, False), a, b))
    return out


def _crossing(outside_pt, inside_pt, lo, hi):
    """The point where the segment from an inside point to an outside point leaves the box."""
    d = outside_pt - inside_pt
    t = 1.0
    for ax in range(3):
        if d[ax] > 0 and outside_pt[ax] > hi[ax]:
            t = min(t, (hi[ax] - inside_pt[ax]) / d[ax])
        elif d[ax] < 0 and outside_pt[ax] < lo[ax]:
            t = min(t, (lo[ax] - inside_pt[ax]) / d[ax])
    return inside_pt + max(t, 0.0) * d


def stitch(pieces: list, tol: float) -> list:
    """Join cut ends of lines from neighbouring tiles into whole lines.

    Parameters
    ----------
    pieces : list of (tile, Polyline, cut_start, cut_end)
    tol : float
        Cut ends of the same kind, from different tiles, closer than this
        are the two sides of one cut (mutual nearest ends are joined).

    Returns
    -------
    list of Polyline
        Joined lines; a chain of pieces that comes back to itself is closed.
    """
    n = len(pieces)
    if n == 0:
        return []
    # end e = 2 * piece + (0 start, 1 end)
    ends, end_pts, end_tile, end_kind = [], [], [], []
    for i, (t, pl, a, b) in enumerate(pieces):
        for side, flag in ((0, a), (1, b)):
            if flag:
                ends.append(2 * i + side)
                end_pts.append(pl.points[0] if side == 0 else pl.points[-1])
                end_tile.append(t)
                end_kind.append(pl.kind)
    partner = np.full(2 * n, -1, dtype=np.int64)
    if ends:
        ends = np.array(ends)
        end_pts = np.array(end_pts)
        end_tile = np.array(end_tile)
        end_kind = np.array(end_kind)
        tree = cKDTree(end_pts)
        k = min(8, len(ends))
        dist, nb = tree.query(end_pts, k=k, distance_upper_bound=tol)
        if k == 1:
            dist, nb = dist[:, None], nb[:, None]
        best = np.full(len(ends), -1)
        for e in range(len(ends)):
            for d, j in zip(dist[e], nb[e]):
                if j >= len(ends) or not np.isfinite(d):
                    break
                if end_tile[j] != end_tile[e] and end_kind[j] == end_kind[e]:
                    best[e] = j
                    break
        for e in range(len(ends)):
            j = best[e]
            if j >= 0 and best[j] == e:
                partner[ends[e]] = ends[j]
    out = []
    seen = np.zeros(n, dtype=bool)

    def walk(i, enter_side):
        """Follow pieces from piece i entered at enter_side; return the list of (piece, reversed)."""
        chain = []
        while True:
            seen[i] = True
            chain.append((i, enter_side == 1))
            exit_end = 2 * i + (1 - enter_side)
            nxt = partner[exit_end]
            if nxt < 0:
                return chain, False
            j, side = divmod(int(nxt), 2)
            if seen[j]:
                return chain, j == chain[0][0]
            i, enter_side = j, side

    def points_of(chain):
        parts = []
        for i, rev in chain:
            p = pieces[i][1].points
            parts.append(p[::-1] if rev else p)
        pts = parts[0]
        for q in parts[1:]:
            pts = np.vstack([pts, q[1:] if np.allclose(pts[-1], q[0]) else q])
        return pts

    for i in range(n):  # open chains: start at a piece with a free end
        if seen[i]:
            continue
        if partner[2 * i] < 0:
            chain, _ = walk(i, 0)
        elif partner[2 * i + 1] < 0:
            chain, _ = walk(i, 1)
        else:
            continue
        out.append(Polyline(points_of(chain), pieces[i][1].kind, False))
    for i in range(n):  # what is left are loops
        if seen[i]:
            continue
        chain, closed = walk(i, 0)
        pts = points_of(chain)
        if closed and len(pts) > 3 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]
        out.append(Polyline(pts, pieces[i][1].kind, bool(closed and len(pts) >= 3)))
    return out
