"""Point scores: a per-point prediction against a per-point truth (the paper's Tables 1-2).

The detected set is the points labelled ridge or valley; the true set is the
truth's ridges and valleys, or a boolean feature mask (no kinds).
"""

from __future__ import annotations

import math

import numpy as np

from stoneline.errors import InvalidParameterError
from stoneline.evaluate._checks import as_1d, check_same_length
from stoneline.labels import RIDGE, VALLEY

__all__ = ["best_f1", "crease_scores"]


def _truth_mask(truth) -> tuple[np.ndarray, bool]:
    """(is_true mask, truth_has_kinds) of a bool or label truth array."""
    t = as_1d("truth", truth)
    if t.dtype == np.bool_:
        return t, False
    if not (np.issubdtype(t.dtype, np.integer)):
        raise InvalidParameterError(
            f"truth: expected a bool or integer label array, got dtype {t.dtype}"
        )
    return (t == RIDGE) | (t == VALLEY), True


def crease_scores(pred, truth) -> dict:
    """Precision, recall and F1 of crease detection (paper's evaluation).

    The detected set is ``pred`` in {1, 2}; the true set is ``truth`` in
    {1, 2}, or ``truth`` itself when it is boolean.  Boundary labels (3) are
    in neither set.

    Parameters
    ----------
    pred : (n,) uint8 ndarray
        Predicted labels.
    truth : (n,) uint8 or bool ndarray
        True labels, or a boolean feature mask (no kinds).

    Returns
    -------
    scores : dict
        ``tp``, ``fp``, ``fn``, ``n_pred``, ``n_true`` (int);
        ``precision`` = TP / (TP + FP), ``recall`` = TP / (TP + FN),
        ``f1`` (float; 0.0 where the ratio is undefined);
        ``kind_agreement`` (float or None): share of the true positives whose
        predicted label equals the true label, None when ``truth`` is boolean
        (no kinds) or there is no true positive.

    Raises
    ------
    InvalidParameterError
        If the arrays are not 1-d, differ in length, or ``truth`` is neither
        bool nor integer.
    """
    pr = as_1d("pred", pred)
    is_true, has_kinds = _truth_mask(truth)
    check_same_length("pred", pr, "truth", is_true)
    is_pred = (pr == RIDGE) | (pr == VALLEY)
    tp_mask = is_pred & is_true
    tp = int(tp_mask.sum())
    n_pred = int(is_pred.sum())
    n_true = int(is_true.sum())
    fp = n_pred - tp
    fn = n_true - tp
    precision = tp / n_pred if n_pred else 0.0
    recall = tp / n_true if n_true else 0.0
    f1 = 2.0 * tp / (n_pred + n_true) if tp else 0.0
    kind_agreement = None
    if has_kinds and tp:
        t = np.asarray(truth)
        kind_agreement = float((pr[tp_mask] == t[tp_mask]).sum()) / tp
    return {
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "precision": float(precision),
        "recall": float(recall),
        "f1": float(f1),
        "kind_agreement": kind_agreement,
        "n_pred": n_pred,
        "n_true": n_true,
    }


def best_f1(score, truth) -> tuple[float, float]:
    """Best F1 over all thresholds on ``|score|`` (threshold-free F1).

    A point is detected when ``|score| >= threshold``; every distinct value
    of ``|score|`` is tried (one sort, cumulative sums).  NaN scores are
    never detected (they still count as false negatives when true).

    Parameters
    ----------
    score : (n,) float ndarray
        Per-point feature score; only its magnitude matters.
    truth : (n,) uint8 or bool ndarray
        True labels (feature = 1 or 2) or a boolean feature mask.

    Returns
    -------
    f1 : float
        The best F1 (0.0 when there is no true point or no finite score).
    threshold : float
        The largest threshold reaching it; ``inf`` when ``f1`` is 0 (detect
        nothing).

    Raises
    ------
    InvalidParameterError
        If the arrays are not 1-d or differ in length.
    """
    s = as_1d("score", score)
    is_true, _ = _truth_mask(truth)
    check_same_length("score", s, "truth", is_true)
    s = np.abs(s.astype(np.float64))
    n_true = int(is_true.sum())
    ok = ~np.isnan(s)
    s, y = s[ok], is_true[ok]
    if n_true == 0 or s.size == 0 or not y.any():
        return 0.0, math.inf
    order = np.argsort(-s, kind="stable")
    s_sorted = s[order]
    tp = np.cumsum(y[order])
    # Only the last position of each run of equal scores is a valid cut.
    last = np.flatnonzero(np.r_[s_sorted[1:] != s_sorted[:-1], True])
    n_det = last + 1
    f1 = 2.0 * tp[last] / (n_det + n_true)
    i = int(np.argmax(f1))
    return float(f1[i]), float(s_sorted[last[i]])
