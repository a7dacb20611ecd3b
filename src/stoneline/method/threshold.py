"""The feature threshold xi on |s|: the one place it is computed (docs/method.md step 6).

The rule needs cloud-wide statistics of |s|.  :func:`score_stats` takes
them from the scores of one piece of the cloud, :func:`merge_stats` adds
the pieces up and :func:`threshold` turns the result into xi:

- the floors (the apex depth of the weakest crease drawn, the measured
  noise above the median |s|) and the relative rule xi = mean(|s|) +
  sigma std(|s|) need only the count, the sum, the sum of squares and the
  histogram below, which add exactly across pieces;
- a percentile is exact on a whole cloud (the sorted values are at hand)
  and, over tiles, read from a fine log2 histogram of |s| that adds across
  them (to 1 part in 2^13 of the value).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from stoneline.labels import RIDGE, VALLEY

#: Bins of the log2-|s| histogram, and its range.
HIST_BINS = 1 << 18
HIST_RANGE = (-40.0, 10.0)


@dataclass(frozen=True)
class ScoreStats:
    """Mergeable statistics of |s| over finite scores.

    Attributes
    ----------
    count, zeros : int
        Finite scores, and how many of them are 0.
    total, total_sq : float
        Sum of |s| and of s^2.
    hist : (HIST_BINS,) int64 ndarray
        Counts of log2 |s|: the median (the same on a whole cloud as over
        tiles) and a percentile over pieces.
    percentile : float or None
        The exact percentile, known only for a whole cloud.
    """

    count: int
    zeros: int
    total: float
    total_sq: float
    hist: np.ndarray | None = None
    percentile: float | None = None


def score_stats(score: np.ndarray, percentile: float | None = None, *, whole: bool = True) -> ScoreStats:
    """The statistics of |s| of ``score`` (NaN ignored).

    ``whole``: ``score`` is the whole cloud, so a ``percentile`` is taken
    exactly; otherwise it is one piece and the histogram is kept for
    :func:`merge_stats`.
    """
    D = np.abs(score[np.isfinite(score)])
    zeros = int(np.count_nonzero(D == 0))
    base = dict(count=int(len(D)), zeros=zeros, total=float(D.sum()), total_sq=float(np.dot(D, D)))
    pos = D[D > 0]
    lo, hi = HIST_RANGE
    b = np.clip(((np.log2(pos) - lo) / (hi - lo) * HIST_BINS).astype(np.int64), 0, HIST_BINS - 1)
    hist = np.bincount(b, minlength=HIST_BINS).astype(np.int64)  # the median, the same whole or over tiles
    exact = None
    if whole and percentile is not None:
        exact = float(np.percentile(D, percentile)) if len(D) else float("nan")
    return ScoreStats(**base, hist=hist, percentile=exact)


def merge_stats(parts: list) -> ScoreStats:
    """The statistics of the union of the pieces (a single whole piece is returned as it is)."""
    if len(parts) == 1:
        return parts[0]
    if any(p.percentile is not None for p in parts):
        raise ValueError("merge_stats: a whole cloud's exact percentile cannot be merged with other pieces")
    hist = np.zeros(HIST_BINS, dtype=np.int64)
    for p in parts:
        hist += p.hist
    return ScoreStats(count=sum(p.count for p in parts), zeros=sum(p.zeros for p in parts),
                      total=sum(p.total for p in parts), total_sq=sum(p.total_sq for p in parts), hist=hist)


def percentile_of(stats: ScoreStats, percentile: float) -> float:
    """The ``percentile`` of |s|: exact for a whole cloud, else from the histogram."""
    if stats.percentile is not None:
        return stats.percentile
    return histogram_percentile(stats, percentile)


def histogram_percentile(stats: ScoreStats, percentile: float) -> float:
    """The ``percentile`` of |s| from the histogram (to 1 part in 2^13), on a whole cloud as over tiles."""
    n = stats.count
    if not n:
        return float("nan")
    rank = percentile / 100.0 * (n - 1)  # numpy's linear rule, on the sorted values
    if rank < stats.zeros:
        return 0.0
    cum = stats.zeros + np.cumsum(stats.hist)
    k = min(int(np.searchsorted(cum, rank, side="right")), HIST_BINS - 1)
    before = cum[k - 1] if k > 0 else stats.zeros
    frac = (rank - before + 0.5) / max(stats.hist[k], 1)
    lo, hi = HIST_RANGE
    return float(2.0 ** (lo + (k + min(max(frac, 0.0), 1.0)) * (hi - lo) / HIST_BINS))


#: |s| / r at the apex of a crease of turning angle psi, for the plain centroid of a disc of radius r folded
#: along a diameter: each half-disc's centroid lies 4 r / (3 pi) from the fold, lifted by sin(psi / 2) of that.
CREASE_DEPTH = 4.0 / (3.0 * np.pi)
#: The relative rule's sigma for a unit-free score, which no crease angle converts (the earlier default).
UNIT_FREE_SIGMA = 1.5


def crease_depth(angle: float, radius: float) -> float:
    """|s| at the apex of a crease turning ``angle`` degrees, at radius r (the inverse of ``crease_angle``)."""
    return float(CREASE_DEPTH * radius * np.sin(np.radians(angle) / 2.0))


@dataclass(frozen=True)
class Decision:
    """The threshold xi and what set it.

    ``rule``: which bound is the largest ("percentile", "relative" =
    mean + sigma std, "contrast" = ``contrast`` x median |s|, "noise
    floor" = ``noise_floor`` x the noise, "angle floor" = ``floor``);
    ``noise``: the cloud's measured noise sigma (NaN: not measured);
    ``sigmas``: xi in units of it; ``weak``: the bound of the band the
    lines grow from (:func:`band_labels`): ``band_share`` x xi, never below
    the noise floor.
    """

    xi: float
    rule: str
    noise: float
    sigmas: float
    weak: float = float("nan")

    def crease_angle(self, radius: float, value: float | None = None) -> float:
        """The turning angle (degrees) of the weakest crease whose apex reaches xi (or ``value``) at radius r
        (NaN: none does)."""
        v = self.xi if value is None else value
        x = v / (CREASE_DEPTH * radius) if radius > 0 else float("nan")
        return float(np.degrees(2 * np.arcsin(x))) if 0 <= x <= 1 else float("nan")


def decide(stats: ScoreStats, *, percentile: float | None, sigma: float | None, floor: float = 0.0,
           contrast: float = 0.0, noise_floor: float = 0.0, noise: float = float("nan"),
           band_share: float = 1.0) -> Decision:
    """xi: the ``percentile`` of |s|, or mean + ``sigma`` std (None: no such bound); at least the floors.

    ``contrast`` > 0: xi is also at least ``contrast`` times the median
    |s|, the response of the cloud's typical surface: where that is smooth
    curvature (a sphere, a cylinder), |s| varies little about the median
    and nothing passes.  ``noise_floor`` > 0: xi is at least that many
    ``noise`` sigmas (the cloud's measured noise, a length, for a score
    that is one) above the median |s|: on a noisy plane the score's
    deviation is 0.96-0.99 of the points' noise sigma, and on a curved one
    it deviates so about its curvature's response, so a noisy smooth
    surface gets no feature point whatever share of it a relative rule
    would pass.  ``floor``: a fixed floor (the angle floor: the apex depth of
    a crease of ``min_angle``).
    """
    if not stats.count:
        rule = "percentile" if percentile is not None else "relative" if sigma is not None else "angle floor"
        return Decision(float("nan"), rule, noise, float("nan"))
    median = histogram_percentile(stats, 50.0)
    bounds = {"angle floor": floor}
    if contrast > 0:
        bounds["contrast"] = contrast * median
    if noise_floor > 0 and np.isfinite(noise):
        bounds["noise floor"] = median + noise_floor * noise
    if percentile is not None:
        bounds["percentile"] = percentile_of(stats, percentile)
    elif sigma is not None:
        mean = stats.total / stats.count
        bounds["relative"] = float(mean + sigma * np.sqrt(max(stats.total_sq / stats.count - mean * mean, 0.0)))
    rule = max(bounds, key=lambda k: (bounds[k], k == "relative" or k == "percentile"))
    xi = float(bounds[rule])
    weak = max(band_share * xi, bounds.get("noise floor", 0.0))
    return Decision(xi, rule, float(noise), float(xi / noise) if noise > 0 else float("inf"), float(weak))


def threshold(stats: ScoreStats, *, percentile: float | None, sigma: float | None, floor: float = 0.0,
              contrast: float = 0.0, noise_floor: float = 0.0, noise: float = float("nan")) -> float:
    """xi of :func:`decide`."""
    return decide(stats, percentile=percentile, sigma=sigma, floor=floor, contrast=contrast,
                  noise_floor=noise_floor, noise=noise).xi


def labels_above(score: np.ndarray, xi: float) -> np.ndarray:
    """Ridge (s < 0) / valley (s > 0) labels where |s| > ``xi`` (Eqs. 15-16), else 0."""
    with np.errstate(invalid="ignore"):
        return _kinds(score, np.abs(score) > xi)


def _kinds(score: np.ndarray, feat: np.ndarray) -> np.ndarray:
    """Ridge (s < 0) / valley (s > 0) where ``feat``, else 0."""
    labels = np.zeros(len(score), dtype=np.uint8)
    labels[feat & (score < 0)] = RIDGE
    labels[feat & (score > 0)] = VALLEY
    return labels


@nb.njit(cache=True, parallel=True)
def _largest_near(a, idx, counts):  # pragma: no cover - numba
    out = np.empty(len(a))
    for i in nb.prange(len(a)):
        m = a[i]
        for q in range(counts[i]):
            j = idx[i, q]
            if a[j] > m:  # NaN never is
                m = a[j]
        out[i] = m
    return out


@nb.njit(cache=True, parallel=True)
def _next_to(labels, weak, idx, counts):  # pragma: no cover - numba
    out = np.zeros(len(labels), dtype=np.bool_)
    for i in nb.prange(len(labels)):
        if weak[i] == 0:
            continue
        for q in range(counts[i]):
            if labels[idx[i, q]] == weak[i]:
                out[i] = True
                break
    return out


def band_labels(score: np.ndarray, labels: np.ndarray, weak: float, idx: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The band the lines grow from: ``labels``, and each point with |s| > ``weak`` beside a label of its kind.

    Hysteresis, as in Canny's edge linking: the labels are the strong
    points; a weak one (above ``weak``, below xi) joins the band only where a
    feature point of the same kind lies in its neighbourhood, so a crease
    that scores near xi keeps a band dense enough to grow whole lines, and
    a surface without feature points (a noisy sphere) gets no band.
    """
    above = labels_above(score, weak)
    out = labels.copy()
    join = (out == 0) & _next_to(labels, above, idx, counts.astype(np.int64))
    out[join] = above[join]
    return out


def largest_near(score: np.ndarray, idx: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The largest |s| over each point's neighbourhood (``idx[i, :counts[i]]``, the point itself included).

    NaN scores count as none; NaN where the point and all its neighbours are NaN.
    """
    return _largest_near(np.abs(np.asarray(score, dtype=np.float64)), idx, counts.astype(np.int64))


def labels_near_maxima(score: np.ndarray, xi: float, idx: np.ndarray, counts: np.ndarray, nms: float) -> np.ndarray:
    """Ridge / valley labels with non-maximum suppression across the feature (Canny-like).

    A point is a feature point where the largest |s| within its neighbourhood
    exceeds ``xi`` (a seed is near) and its own |s| is at least ``nms`` times
    that largest |s| (it is near the crest of the response).  Points just
    below xi next to a strong crease join it; the flanks of a wide response
    (a point beside a strong crease scores above xi too) are cut off, so
    the band is about as wide on a strong crease as on a weak one.
    ``nms`` = 0: :func:`labels_above`.
    """
    if nms <= 0:
        return labels_above(score, xi)
    top = largest_near(score, idx, counts)
    with np.errstate(invalid="ignore"):
        return _kinds(score, (top > xi) & (np.abs(score) >= nms * top))
