"""stoneline.drawing.section: cuts of the points into profile polylines, their hatching, --section."""

from __future__ import annotations

import numpy as np
import pytest

from stoneline.drawing.section import Cut, cut_profiles, hatch, parse_sections
from stoneline.errors import InvalidParameterError
from stoneline.method.neighbors import mean_spacing

WALL, HEIGHT = 0.01, 0.2


def outer_radius(z):
    return 0.08 + 0.03 * np.sin(np.pi * z / HEIGHT)


def pot(rng, n=60000):
    """A pot, a surface of revolution about z: outer wall, inner wall WALL thinner, base, floor and rim."""
    zz = np.linspace(0, HEIGHT, 400)
    zi = np.linspace(WALL, HEIGHT, 400)
    area = {"out": np.trapezoid(2 * np.pi * outer_radius(zz), zz),
            "in": np.trapezoid(2 * np.pi * (outer_radius(zi) - WALL), zi),
            "base": np.pi * outer_radius(0) ** 2, "floor": np.pi * (outer_radius(WALL) - WALL) ** 2,
            "rim": np.pi * (outer_radius(HEIGHT) ** 2 - (outer_radius(HEIGHT) - WALL) ** 2)}
    total = sum(area.values())
    parts = []
    for part, a in area.items():
        m = int(n * a / total)
        t = rng.uniform(0, 2 * np.pi, m)
        if part == "out":
            z = rng.uniform(0, HEIGHT, m)
            r = outer_radius(z)
        elif part == "in":
            z = rng.uniform(WALL, HEIGHT, m)
            r = outer_radius(z) - WALL
        elif part == "base":
            z, r = np.zeros(m), outer_radius(0) * np.sqrt(rng.uniform(0, 1, m))
        elif part == "floor":
            z, r = np.full(m, WALL), (outer_radius(WALL) - WALL) * np.sqrt(rng.uniform(0, 1, m))
        else:
            ro = outer_radius(HEIGHT)
            z, r = np.full(m, HEIGHT), np.sqrt(rng.uniform((ro - WALL) ** 2, ro ** 2, m))
        parts.append(np.c_[r * np.cos(t), r * np.sin(t), z])
    return np.concatenate(parts)


def wall_distance(p):
    """Distance of points of the plane x = 0 to the pot's analytic section (|y| the radius)."""
    y, z = np.abs(p[:, 1]), p[:, 2]
    ro = outer_radius
    return np.min([np.abs(y - ro(z)),
                   np.where(z >= WALL, np.abs(y - (ro(z) - WALL)), np.inf),
                   np.where(y <= ro(0), np.abs(z), np.inf),
                   np.where(y <= ro(WALL) - WALL, np.abs(z - WALL), np.inf),
                   np.where((y >= ro(HEIGHT) - WALL) & (y <= ro(HEIGHT)), np.abs(z - HEIGHT), np.inf)], axis=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_pots_section_is_its_wall_closed_at_rim_and_base(seed):
    """The issue's check: the profile within 0.5 mean spacing of the analytic wall, one closed loop."""
    pts = pot(np.random.default_rng(seed))
    sp = mean_spacing(pts)
    profiles = cut_profiles(pts, np.zeros(3), np.array([1.0, 0.0, 0.0]), sp)
    assert len(profiles) == 1 and profiles[0].closed
    p = profiles[0].points
    assert np.abs(p[:, 0]).max() < 1e-12  # on the plane
    assert wall_distance(p).max() <= 0.5 * sp
    # it goes all the way round: rim, both walls, floor and base
    zz = np.linspace(0, HEIGHT, 2000)
    zi = np.linspace(WALL, HEIGHT, 2000)
    perimeter = (2 * (np.hypot(np.diff(outer_radius(zz)), np.diff(zz)).sum()
                      + np.hypot(np.diff(outer_radius(zi)), np.diff(zi)).sum() + WALL)
                 + 2 * outer_radius(0) + 2 * (outer_radius(WALL) - WALL))
    assert profiles[0].length() == pytest.approx(perimeter, rel=0.03)


def test_a_plane_that_misses_the_object_gives_nothing():
    pts = pot(np.random.default_rng(3), 20000)
    assert cut_profiles(pts, np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), mean_spacing(pts)) == []


def test_hatching_fills_a_square_at_45_degrees():
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    segs = hatch(square, 1.0)
    assert len(segs) == 14  # the square is 10 sqrt(2) across, at 45 degrees
    for s in segs:
        d = s[1] - s[0]
        assert abs(abs(d[0]) - abs(d[1])) < 1e-9  # 45 degrees
        assert np.all((s >= -1e-9) & (s <= 10 + 1e-9))  # inside
    total = sum(np.linalg.norm(s[1] - s[0]) for s in segs)
    assert total == pytest.approx(100.0, rel=0.05)  # area / step


def test_section_texts_parse_or_name_the_option():
    assert parse_sections("auto") == ("auto",) and parse_sections("off") == ()
    assert parse_sections("x=0.5,z=-2") == (Cut((1.0, 0.0, 0.0), 0.5, "A"), Cut((0.0, 0.0, 1.0), -2.0, "B"))
    for bad in ("q", "x=", "w=1", "x=1,,"):
        with pytest.raises(InvalidParameterError, match="^section must be auto, off or AXIS=VALUE"):
            parse_sections(bad)
