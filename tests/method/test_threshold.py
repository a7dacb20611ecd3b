"""The threshold xi on |s| (stoneline.method.threshold)."""

from __future__ import annotations

import numpy as np
import pytest

from stoneline.labels import NONE, RIDGE, VALLEY
from stoneline.method.threshold import labels_above, merge_stats, percentile_of, score_stats, threshold


def test_histogram_percentile_matches_numpy(rng):
    s = rng.lognormal(-8, 1.5, 200_000) * rng.choice([-1, 1], 200_000)
    h = merge_stats([score_stats(s[:50_000], whole=False), score_stats(s[50_000:], whole=False)])
    for q in (50, 80, 95):
        assert percentile_of(h, q) == pytest.approx(np.percentile(np.abs(s), q), rel=2e-4)


def test_whole_cloud_percentile_is_exact_and_the_sigma_rule_adds_up():
    s = np.array([-3.0, -1.0, 0.0, 1.0, 2.0, np.nan])
    whole = score_stats(s, 50)
    assert threshold(whole, percentile=50, sigma=1.5) == 1.0
    assert threshold(whole, percentile=None, sigma=0.0) == pytest.approx(1.4)
    assert threshold(whole, percentile=None, sigma=1.0) == pytest.approx(1.4 + np.std([3, 1, 0, 1, 2]))
    pieces = merge_stats([score_stats(s[:2], whole=False), score_stats(s[2:], whole=False)])
    assert threshold(pieces, percentile=None, sigma=1.0) == pytest.approx(threshold(whole, percentile=None, sigma=1.0))
    assert threshold(whole, percentile=50, sigma=1.5, floor=2.5) == 2.5


def test_a_whole_cloud_cannot_be_merged_with_pieces():
    with pytest.raises(ValueError, match="piece"):
        merge_stats([score_stats(np.ones(3), 80.0), score_stats(np.ones(3), whole=False)])


def test_labels_above():
    s = np.array([-3.0, -1.0, 0.0, 1.0, 2.0, np.nan])
    assert list(labels_above(s, 1.5)) == [RIDGE, NONE, NONE, NONE, VALLEY, NONE]


def test_empty_scores_give_no_threshold():
    assert np.isnan(threshold(score_stats(np.array([np.nan])), percentile=None, sigma=1.5))
    assert np.isnan(threshold(score_stats(np.zeros(0), 80), percentile=80, sigma=1.5))


def test_labels_near_maxima_keep_the_crest_and_the_weak_side_of_a_seed():
    from stoneline.method.threshold import labels_near_maxima

    # a chain 0-1-2-3-4 (each point's neighbours: itself and the next ones on both sides)
    score = np.array([-0.1, -0.5, -1.0, -0.7, -0.2])
    idx = np.array([[0, 1, -1], [1, 0, 2], [2, 1, 3], [3, 2, 4], [4, 3, -1]], dtype=np.int32)
    counts = np.array([2, 3, 3, 3, 2], dtype=np.int32)
    lab = labels_near_maxima(score, 0.8, idx, counts, 0.65)
    assert lab.tolist() == [0, 0, 1, 1, 0]  # 0.7 >= 0.65 x 1.0 joins the crest although below xi
    assert np.array_equal(labels_near_maxima(score, 0.8, idx, counts, 0.0), labels_above(score, 0.8))


def test_contrast_floor_is_a_multiple_of_the_median():
    rng = np.random.default_rng(1)
    s = rng.uniform(1.0, 1.2, 10_000)  # a uniform response: no feature
    st = score_stats(s)
    assert threshold(st, percentile=None, sigma=1.5) < 1.2
    assert threshold(st, percentile=None, sigma=1.5, contrast=3.0) == pytest.approx(3 * np.median(s), rel=1e-3)


def test_the_decision_names_the_bound_that_set_xi():
    from stoneline.method.threshold import decide

    rng = np.random.default_rng(0)
    noise = rng.normal(scale=0.01, size=20000)  # a noisy flat surface: the relative rule passes ~9 %
    stats = score_stats(noise)
    relative = decide(stats, percentile=None, sigma=1.5)
    assert relative.rule == "relative" and np.mean(np.abs(noise) > relative.xi) > 0.05
    floored = decide(stats, percentile=None, sigma=1.5, noise_floor=3.0, noise=0.01)
    assert floored.rule == "noise floor" and floored.sigmas == pytest.approx(3.0 + 0.6745, abs=0.05)
    assert np.mean(np.abs(noise) > floored.xi) < 0.002
    assert decide(stats, percentile=None, sigma=1.5, floor=1.0).rule == "angle floor"
    # the crease angle whose apex reaches xi: |s| = 4 r / (3 pi) sin(psi / 2)
    d = decide(score_stats(np.r_[np.zeros(10), np.ones(10)]), percentile=None, sigma=0.0, floor=0.3)
    assert d.xi == 0.5 and d.rule == "relative"
    assert d.crease_angle(2.0) == pytest.approx(np.degrees(2 * np.arcsin(0.5 / (2 * 4 / (3 * np.pi)))))
    assert np.isnan(d.crease_angle(1.0))  # no crease's apex reaches 0.5 at r = 1 (at most 0.42)


def test_without_sigma_the_floors_alone_decide():
    """sigma None: no relative bound, so a crease's share of the points does not move xi."""
    from stoneline.method.threshold import crease_depth, decide

    rng = np.random.default_rng(1)
    flat = np.abs(rng.normal(scale=0.001, size=20000))
    for share in (0.01, 0.3):  # 1 % or 30 % of the points on creases 2 r deep
        s = np.r_[flat, np.full(int(share * len(flat)), 2.0)]
        d = decide(score_stats(s), percentile=None, sigma=None, floor=crease_depth(30.0, 1.0))
        assert d.rule == "angle floor" and d.xi == pytest.approx(4 / (3 * np.pi) * np.sin(np.radians(15)))
        assert np.mean(s > d.xi) == pytest.approx(share / (1 + share))
    # the floor is the apex depth of its crease: crease_angle reads the angle back
    assert d.crease_angle(1.0) == pytest.approx(30.0)
    assert crease_depth(0.0, 1.0) == 0.0


def test_the_band_takes_weak_points_only_beside_a_feature_point_of_their_kind():
    """Hysteresis: |s| above the weak bound joins the band next to a label of its sign, nowhere else."""
    from stoneline.labels import RIDGE, VALLEY
    from stoneline.method.threshold import band_labels

    score = np.array([-1.0, -0.6, 0.6, -0.6, 0.1])  # a ridge point, its weak neighbours, a lone weak ridge, flat
    labels = np.array([RIDGE, 0, 0, 0, 0], np.uint8)
    idx = np.array([[0, 1, 2], [1, 0, 2], [2, 0, 1], [3, 4, 4], [4, 3, 3]])
    counts = np.array([3, 3, 3, 2, 2])
    band = band_labels(score, labels, 0.5, idx, counts)
    # point 1 (a weak ridge beside the ridge) joins; point 2 is a weak valley beside a ridge: not its kind;
    # point 3 is weak with no feature point near: a noise blip stays out
    assert band.tolist() == [RIDGE, RIDGE, 0, 0, 0]
    assert band_labels(score, labels, 0.05, idx, counts).tolist() == [RIDGE, RIDGE, 0, 0, 0]
    assert VALLEY not in band
