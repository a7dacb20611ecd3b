"""Curve scores: predicted feature lines against truth curves (completeness, precision, pieces).

How lines are compared
----------------------
Every segment of every polyline (the closing segment of a loop included;
zero-length segments dropped) is cut into ``ceil(length / step)`` equal
intervals and sampled at their midpoints, each sample standing for its
interval's length.  A sample *matches* when the exact point-to-segment
distance to the other side's nearest segment is ``<= tol``.  Candidate
segments are those of the nearest samples in a
:class:`scipy.spatial.cKDTree` (every point of a segment lies within
``step / 2`` of one of its samples, so the search widens until no nearer
segment can be missed, as in :func:`~stoneline.evaluate.truth.truth_from_segments`).
Lengths are thus measured with a midpoint rule at spacing ``step``;
distances have no sampling error.

The scores of :func:`curve_scores`
----------------------------------
``completeness``
    Share of the truth length matched by some predicted line (recall).
``precision``
    Share of the predicted length matched by some truth curve.
``f1``
    Harmonic mean of the two (0.0 when both are 0).
``pieces``
    Fragmentation: the mean, over the truth curves at least 50 % matched
    (``n_covered`` of them), of the number of predicted polylines that
    make up the curve.  Each matched truth sample is attributed to the
    polyline of its nearest predicted segment; a predicted polyline
    counts for a curve when the length attributed to it exceeds
    ``min(1.5 * tol, 0.5 * its own length)`` (:data:`PIECE_MIN_FACTOR`),
    so the end of a line of a neighbouring curve, which reaches at most
    about ``tol`` into this one around a shared corner, is not a piece
    of it, while short fragments lying along it are.  A curve counts at
    least 1.  1.0 is perfect.
``kind_agreement``
    Share of the matched predicted length whose nearest truth segment
    has the predicted line's kind.

The top-level numbers ignore kinds (any predicted line near any truth
curve matches).  ``by_kind[name]`` compares only the predicted and the
truth curves of one kind.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from stoneline.errors import InvalidParameterError
from stoneline.evaluate._checks import as_points, check_positive, check_tol
from stoneline.evaluate._nearest import MAX_SEGMENT_SAMPLES, exact_nearest
from stoneline.geometry.lines import Polyline
from stoneline.labels import CREASES, KIND_NAMES

__all__ = ["PIECE_MIN_FACTOR", "curve_scores", "filter_curves"]


#: :func:`curve_scores`: a predicted polyline counts as a piece of a truth
#: curve when it is nearest on more than ``min(PIECE_MIN_FACTOR * tol,
#: 0.5 * its own length)`` of that curve (see the rule there).
PIECE_MIN_FACTOR = 1.5


def filter_curves(curves, kinds=CREASES) -> list[Polyline]:
    """The curves of the given kinds, in their order.

    Parameters
    ----------
    curves : iterable of Polyline
        Feature lines.
    kinds : iterable of int, default=(1, 2)
        Kinds to keep; the default keeps creases (ridges and valleys) and
        drops boundaries, to compare with a mesh truth, which has none.

    Returns
    -------
    kept : list of Polyline
        The same objects, not copies.
    """
    keep = {int(k) for k in kinds}
    return [c for c in curves if int(c.kind) in keep]


class _Sampled:
    """Segments of a list of polylines and midpoint samples along them.

    Attributes (s segments, q samples, c curves): ``a``, ``ab`` (s, 3) and
    ``ab2`` (s,) the segments; ``seg_poly``, ``seg_kind`` (s,); ``pts``
    (q, 3) the samples; ``s_seg``, ``s_poly``, ``s_kind`` (q,); ``w`` (q,)
    the length each sample stands for; ``poly_len``, ``poly_kind`` (c,).
    """

    def __init__(self, name: str, curves, step: float):
        if isinstance(curves, Polyline):
            raise InvalidParameterError(
                f"{name}: expected a list of Polyline, got a single Polyline"
            )
        try:
            curves = list(curves)
        except TypeError:
            raise InvalidParameterError(
                f"{name}: expected a list of Polyline, got {type(curves).__name__}"
            ) from None
        a_parts, b_parts, kinds = [], [], []
        for i, c in enumerate(curves):
            if not isinstance(c, Polyline):
                raise InvalidParameterError(
                    f"{name}[{i}]: expected a Polyline, got {type(c).__name__}"
                )
            p = as_points(f"{name}[{i}].points", c.points)
            k = c.kind
            if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) \
                    or int(k) not in KIND_NAMES:
                raise InvalidParameterError(
                    f"{name}[{i}].kind: expected 1 (ridge), 2 (valley) or "
                    f"3 (boundary), got {k!r}"
                )
            sa, sb = Polyline(points=p, kind=int(k), closed=bool(c.closed)).segments()
            a_parts.append(sa)
            b_parts.append(sb)
            kinds.append(int(k))
        nc = len(curves)
        counts = np.array([x.shape[0] for x in a_parts], dtype=np.int64)
        self.n = nc
        self.poly_kind = np.array(kinds, dtype=np.int64)
        a = np.concatenate(a_parts) if nc else np.zeros((0, 3))
        b = np.concatenate(b_parts) if nc else np.zeros((0, 3))
        seg_poly = np.repeat(np.arange(nc, dtype=np.int64), counts)
        ab = b - a
        ab2 = np.einsum("ij,ij->i", ab, ab)
        keep = ab2 > 0.0                         # zero-length segments: no samples
        self.a, self.ab, self.ab2 = a[keep], ab[keep], ab2[keep]
        self.seg_poly = seg_poly[keep]
        self.seg_kind = self.poly_kind[self.seg_poly]
        length = np.sqrt(self.ab2)
        self.poly_len = np.bincount(self.seg_poly, weights=length, minlength=nc)
        n_float = np.maximum(1.0, np.ceil(length / step))
        if float(n_float.sum()) > MAX_SEGMENT_SAMPLES:  # checked before the cast: may be huge or inf
            raise InvalidParameterError(
                f"step: {step!r} is too small for these {name} curves "
                f"({float(n_float.sum()):.3g} samples needed, limit {MAX_SEGMENT_SAMPLES})"
            )
        n_int = n_float.astype(np.int64)
        total = int(n_int.sum())
        if total > MAX_SEGMENT_SAMPLES:
            raise InvalidParameterError(
                f"step: {step!r} is too small for these {name} curves "
                f"({total} samples needed, limit {MAX_SEGMENT_SAMPLES})"
            )
        s_seg = np.repeat(np.arange(length.size, dtype=np.int64), n_int)
        start = np.concatenate([[0], np.cumsum(n_int)[:-1]]).astype(np.int64)
        j = np.arange(total, dtype=np.int64) - start[s_seg]
        t = (j + 0.5) / n_int[s_seg]
        self.pts = self.a[s_seg] + t[:, None] * self.ab[s_seg]
        self.w = (length / n_int)[s_seg]
        self.s_seg = s_seg
        self.s_poly = self.seg_poly[s_seg]
        self.s_kind = self.seg_kind[s_seg]
        self.total = float(self.poly_len.sum())


def _nearest_in(q_pts, s: _Sampled, sel, tol: float, h: float):
    """Exact nearest segment of ``s`` (among the segments of samples ``sel``).

    For each point of ``q_pts`` (n, 3): ``(d2, seg)``, the squared distance
    to and the index of the nearest segment of ``s`` whose samples are
    ``s.pts[sel]``, when some is within ``tol``; ``inf`` / ``-1`` otherwise.
    ``h`` bounds the distance of any point of a segment to its nearest sample
    (half the sampling interval).  The search is :func:`exact_nearest`;
    ties go to the nearer sample.
    """
    n = q_pts.shape[0]
    d2_out = np.full(n, np.inf)
    seg_out = np.full(n, -1, dtype=np.int64)
    if n == 0 or sel.size == 0:
        return d2_out, seg_out
    cand, best_d2, best_seg = exact_nearest(q_pts, cKDTree(s.pts[sel]), s.s_seg[sel], s.a, s.ab, s.ab2,
                                            tol, h, k0=8, margin=1e-9)
    hit = best_d2 <= tol * tol
    d2_out[cand[hit]] = best_d2[hit]
    seg_out[cand[hit]] = best_seg[hit]
    return d2_out, seg_out


def _nearest_segments(q: _Sampled, s: _Sampled, tol: float, step: float):
    """Nearest segments of ``s`` to the samples of ``q``, within ``tol``.

    Returns ``(d2_any, seg_any, d2_same, seg_same)``, each (q,): squared
    distance to and index of the nearest segment of any kind, and of the
    nearest segment of the sample's own kind; ``inf`` / ``-1`` where none
    is within ``tol``.
    """
    h = 0.5 * step
    everything = np.arange(s.pts.shape[0])
    d2_any, seg_any = _nearest_in(q.pts, s, everything, tol, h)
    d2_same = np.full(q.pts.shape[0], np.inf)
    seg_same = np.full(q.pts.shape[0], -1, dtype=np.int64)
    for k in KIND_NAMES:
        qi = np.flatnonzero(q.s_kind == k)
        if qi.size:
            d2_same[qi], seg_same[qi] = _nearest_in(
                q.pts[qi], s, np.flatnonzero(s.s_kind == k), tol, h
            )
    return d2_any, seg_any, d2_same, seg_same


def _pieces(t: _Sampled, p: _Sampled, covered, seg_near, sel, tol: float):
    """(mean pieces per >= 50 %-covered truth curve or None, number of such curves)."""
    m = covered & sel
    cov_len = np.bincount(t.s_poly[m], weights=t.w[m], minlength=t.n)
    curve_sel = np.zeros(t.n, dtype=bool)
    curve_sel[t.s_poly[sel]] = True
    eligible = curve_sel & (t.poly_len > 0.0) & (cov_len >= 0.5 * t.poly_len)
    n_eligible = int(eligible.sum())
    if n_eligible == 0:
        return None, 0
    m &= eligible[t.s_poly]
    c = t.s_poly[m]
    pp = p.seg_poly[seg_near[m]]
    key, inv = np.unique(c * p.n + pp, return_inverse=True)
    att = np.bincount(inv.reshape(-1), weights=t.w[m], minlength=key.size)
    kc, kp = key // p.n, key % p.n
    counted = att > np.minimum(PIECE_MIN_FACTOR * tol, 0.5 * p.poly_len[kp])
    n_pieces = np.bincount(kc[counted], minlength=t.n)
    return float(np.maximum(n_pieces[eligible], 1).mean()), n_eligible


def _ratio(num: float, den: float):
    return float(num / den) if den > 0.0 else None


def _f1(precision, completeness):
    if precision is None or completeness is None:
        return None
    s = precision + completeness
    return float(2.0 * precision * completeness / s) if s > 0.0 else 0.0


def curve_scores(pred, truth, tol: float, *, step: float | None = None) -> dict:
    """Curve-level scores of predicted feature lines against truth curves.

    The lines are sampled every ``step`` and matched within ``tol`` as the
    module docstring says (:mod:`stoneline.evaluate.curves`), which also
    defines the scores.

    Parameters
    ----------
    pred : list of Polyline
        Predicted feature lines.
    truth : list of Polyline
        Truth curves (e.g. from :func:`truth_curves_from_mesh`).
    tol : float
        Distance tolerance, > 0, in the units of the coordinates.
    step : float or None, default=None
        Sample spacing along the curves, > 0; ``None`` means ``tol / 4``.

    Returns
    -------
    scores : dict
        ``completeness``, ``precision``, ``f1``, ``pieces``,
        ``kind_agreement`` (float or None); ``n_covered``, ``n_truth``,
        ``n_pred`` (int; the last two count polylines); ``truth_length``,
        ``pred_length``, ``tol``, ``step`` (float); ``by_kind``: a dict
        from ``"ridge"``, ``"valley"``, ``"boundary"`` (only the kinds with
        at least one predicted or truth polyline) to a dict with
        ``completeness``, ``precision``, ``f1``, ``pieces``, ``n_covered``,
        ``n_truth``, ``n_pred``, ``truth_length``, ``pred_length``.
        ``completeness`` is None when the truth (of that kind) has zero
        length, ``precision`` when the prediction (of that kind) has;
        ``pieces`` when no truth curve is 50 % matched; ``kind_agreement``
        when no predicted length is matched.  An empty prediction gives
        completeness 0.0 against a non-empty truth.

    Raises
    ------
    InvalidParameterError
        If ``tol`` or ``step`` is not a finite number > 0, an item is not a
        :class:`Polyline` with (m, 3) finite points and kind 1, 2 or 3, or
        the sampling would exceed :data:`MAX_SEGMENT_SAMPLES` samples.
    """
    tol = check_tol(tol)
    step = tol / 4.0 if step is None else check_positive("step", step)
    t = _Sampled("truth", truth, step)
    p = _Sampled("pred", pred, step)
    tol2 = tol * tol
    td_any, tseg_any, td_same, tseg_same = _nearest_segments(t, p, tol, step)
    pd_any, pseg_any, pd_same, _ = _nearest_segments(p, t, tol, step)
    t_hit, t_hit_same = td_any <= tol2, td_same <= tol2
    p_hit, p_hit_same = pd_any <= tol2, pd_same <= tol2

    completeness = _ratio(t.w[t_hit].sum(), t.total)
    precision = _ratio(p.w[p_hit].sum(), p.total)
    pieces, n_cov = _pieces(t, p, t_hit, tseg_any, np.ones(t.pts.shape[0], bool), tol)
    agree = p_hit.copy()
    agree[p_hit] = t.seg_kind[pseg_any[p_hit]] == p.s_kind[p_hit]
    kind_agreement = _ratio(p.w[agree].sum(), p.w[p_hit].sum())
    return {
        "completeness": completeness,
        "precision": precision,
        "f1": _f1(precision, completeness),
        "pieces": pieces,
        "n_covered": n_cov,
        "kind_agreement": kind_agreement,
        "n_truth": t.n,
        "n_pred": p.n,
        "truth_length": t.total,
        "pred_length": p.total,
        "tol": tol,
        "step": step,
        "by_kind": _scores_by_kind(t, p, t_hit_same, tseg_same, p_hit_same, tol),
    }


def _scores_by_kind(t: _Sampled, p: _Sampled, t_hit_same, tseg_same, p_hit_same, tol: float) -> dict:
    """``curve_scores(...)["by_kind"]``: the scores of each kind against the truth of that kind only."""
    by_kind = {}
    for k, name in KIND_NAMES.items():
        nt = int((t.poly_kind == k).sum())
        npr = int((p.poly_kind == k).sum())
        if nt == 0 and npr == 0:
            continue
        ts, ps = t.s_kind == k, p.s_kind == k
        tl = float(t.poly_len[t.poly_kind == k].sum())
        pl = float(p.poly_len[p.poly_kind == k].sum())
        c_k = _ratio(t.w[ts & t_hit_same].sum(), tl)
        p_k = _ratio(p.w[ps & p_hit_same].sum(), pl)
        pc_k, ncov_k = _pieces(t, p, t_hit_same, tseg_same, ts, tol)
        by_kind[name] = {
            "completeness": c_k,
            "precision": p_k,
            "f1": _f1(p_k, c_k),
            "pieces": pc_k,
            "n_covered": ncov_k,
            "n_truth": nt,
            "n_pred": npr,
            "truth_length": tl,
            "pred_length": pl,
        }
    return by_kind
