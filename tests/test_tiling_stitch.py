"""Lines across tile borders: cutting to the core box and stitching (stoneline.tiling.stitch)."""

from __future__ import annotations

import numpy as np

from stoneline.method.curves import Polyline
from stoneline.method.score import wcp as detect
from stoneline.tiling import stitch


def test_clip_cuts_on_the_faces():
    pl = Polyline(np.array([[-1.0, 0.5, 0.5], [0.5, 0.5, 0.5], [2.0, 0.5, 0.5]]), detect.RIDGE, False)
    (piece, a, b), = stitch.clip_polyline(pl, np.zeros(3), np.ones(3))
    assert a and b
    assert np.allclose(piece.points[[0, -1], 0], [0.0, 1.0])
    inside = Polyline(np.array([[0.2, 0.2, 0.2], [0.8, 0.8, 0.8]]), detect.VALLEY, False)
    assert stitch.clip_polyline(inside, np.zeros(3), np.ones(3)) == [(inside, False, False)]


def test_clip_a_loop_gives_one_piece_per_visit():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    loop = Polyline(np.stack([np.cos(t), np.sin(t), 0 * t], 1), detect.BOUNDARY, True)
    pieces = stitch.clip_polyline(loop, np.array([0.0, -2, -1]), np.array([2.0, 2, 1]))  # the right half
    assert len(pieces) == 1
    p, a, b = pieces[0]
    assert a and b and np.allclose(np.abs(p.points[[0, -1], 0]), 0.0, atol=1e-12)


def test_stitch_joins_mutual_cut_ends_and_closes_loops():
    a = Polyline(np.array([[0.0, 0, 0], [1.0, 0, 0]]), detect.RIDGE, False)
    b = Polyline(np.array([[1.0001, 0, 0], [2.0, 0, 0]]), detect.RIDGE, False)
    c = Polyline(np.array([[2.0, 0, 0], [3.0, 0, 0]]), detect.RIDGE, False)
    out = stitch.stitch([(0, a, False, True), (1, b, True, True), (2, c, True, False)], tol=0.01)
    assert len(out) == 1 and len(out[0].points) == 5
    # a different kind, or the same tile, is never joined
    v = Polyline(np.array([[1.0, 0, 0], [1.0, 1, 0]]), detect.VALLEY, False)
    assert len(stitch.stitch([(0, a, False, True), (1, v, True, False)], tol=0.01)) == 2
    # two halves of a loop
    top = Polyline(np.array([[-1.0, 0, 0], [0, 1, 0], [1, 0, 0]]), detect.BOUNDARY, False)
    bot = Polyline(np.array([[1.0, 0, 0], [0, -1, 0], [-1, 0, 0]]), detect.BOUNDARY, False)
    (loop,) = stitch.stitch([(0, top, True, True), (1, bot, True, True)], tol=0.01)
    assert loop.closed and len(loop.points) == 4
