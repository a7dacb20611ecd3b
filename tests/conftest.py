"""Shared fixtures: a seeded rng and synthetic shapes with analytic answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def _faces_of_box(rng, lo, hi, n, skip=()):
    """Uniform samples on the faces of an axis-aligned box (faces named like '+z')."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    ext = hi - lo
    faces = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for sign, name in ((-1, "-"), (1, "+")):
            if name + "xyz"[axis] not in skip:
                faces.append((axis, u, v, sign, ext[u] * ext[v]))
    area = np.array([f[4] for f in faces])
    counts = rng.multinomial(n, area / area.sum())
    pts = []
    for (axis, u, v, sign, _), m in zip(faces, counts):
        p = np.empty((m, 3))
        p[:, u] = rng.uniform(lo[u], hi[u], m)
        p[:, v] = rng.uniform(lo[v], hi[v], m)
        p[:, axis] = hi[axis] if sign > 0 else lo[axis]
        pts.append(p)
    return np.concatenate(pts)


def plane(rng, n=4000):
    """Jittered grid on z = 0 in [0, 1]^2."""
    m = int(np.sqrt(n))
    g = (np.stack(np.meshgrid(np.arange(m), np.arange(m)), -1).reshape(-1, 2) + 0.5) / m
    g += rng.uniform(-0.2, 0.2, g.shape) / m
    return np.c_[g, np.zeros(len(g))]


def sphere(rng, n=20000, radius=1.0):
    """Fibonacci points on a sphere about the origin."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return radius * np.c_[np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]


def cube(rng, n=30000):
    """Uniform samples on the surface of [-1, 1]^3."""
    return _faces_of_box(rng, (-1, -1, -1), (1, 1, 1), n)


def pocket_box(rng, n=60000):
    """Box [-1,1]^2 x [-0.5,0.5] with a pocket [-0.5,0.5]^2 x [0.1, 0.5] in its top.

    Returns the points; the pocket floor's edges (z = 0.1, |x| or |y| = 0.5)
    are concave (valleys), the pocket rim (z = 0.5) and the box edges convex.
    """
    outer = _faces_of_box(rng, (-1, -1, -0.5), (1, 1, 0.5), n, skip=("+z",))
    top = rng.uniform(-1, 1, (int(n * 4 / 14), 2))
    top = top[(np.abs(top) > 0.5).any(axis=1)]
    inner = _faces_of_box(rng, (-0.5, -0.5, 0.1), (0.5, 0.5, 0.5), int(n * 2.6 / 14), skip=("+z",))
    return np.concatenate([outer, np.c_[top, np.full(len(top), 0.5)], inner])


def open_square(rng, n=4000):
    """The plane patch: an open sheet whose border is its boundary."""
    return plane(rng, n)


def v_groove(rng, n=40000, width=0.2, depth=0.15):
    """Open slab [-1, 1]^2 with a straight V-groove along y at x = 0.

    z = -depth * max(0, 1 - |x| / width): the groove bottom (x = 0) is a
    valley, its rims (|x| = width) are ridges, the square's border a boundary.
    Points are uniform in (x, y), so the walls are a little sparser.
    """
    xy = rng.uniform(-1, 1, (n, 2))
    z = -depth * np.maximum(0.0, 1.0 - np.abs(xy[:, 0]) / width)
    return np.c_[xy, z]


def xyz_ply(path: Path, xyz) -> Path:
    """``xyz`` ((n, 3)) written as a binary PLY of double ``x y z`` at ``path`` (its folders made)."""
    from stoneline.io import write_ply

    xyz = np.asarray(xyz, dtype=np.float64)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_ply(path, {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]})
    return Path(path)


#: The parts of :func:`statue_scene`.
STATUE, GROUND, BUSH, FLOATER = 0, 1, 2, 3


def statue_scene(rng, density=4000.0):
    """A statue on the ground of an outdoor scan: (points, part of each point: STATUE, GROUND, BUSH, FLOATER).

    The statue is a 1 x 1 x 0.5 pedestal (its bottom unseen) carrying a
    column of radius 0.3 and height 1.2 with its top. The ground is z = 0,
    3 x 3, without the pedestal's footprint. A bush (scattered points, a
    ball of radius 0.3) stands on the ground 0.5 from the pedestal, and 150
    floaters hang in the air about the scene. ``density``: surface points
    per unit area.
    """
    ped = _faces_of_box(rng, (-0.5, -0.5, 0.0), (0.5, 0.5, 0.5), int(density * 3.0), skip=("-z",))
    ped = ped[~((ped[:, 2] > 0.5 - 1e-9) & (np.hypot(ped[:, 0], ped[:, 1]) < 0.3))]  # the column stands there
    m = int(density * 2 * np.pi * 0.3 * 1.2)
    t, h = rng.uniform(0, 2 * np.pi, m), rng.uniform(0.5, 1.7, m)
    column = np.c_[0.3 * np.cos(t), 0.3 * np.sin(t), h]
    m = int(density * np.pi * 0.09)
    rr, t = 0.3 * np.sqrt(rng.uniform(0, 1, m)), rng.uniform(0, 2 * np.pi, m)
    top = np.c_[rr * np.cos(t), rr * np.sin(t), np.full(m, 1.7)]
    statue = np.concatenate([ped, column, top])
    g = rng.uniform(-1.5, 1.5, (int(density * 8.0), 2))
    g = g[np.max(np.abs(g), axis=1) > 0.5]
    ground = np.c_[g, np.zeros(len(g))]
    b = rng.normal(size=(3000, 3))
    b = b / np.linalg.norm(b, axis=1)[:, None] * 0.3 * rng.uniform(0, 1, (3000, 1)) ** (1 / 3)
    bush = b + [1.3, 0.0, 0.3]
    floaters = rng.uniform([-1.5, -1.5, 0.3], [1.5, 1.5, 2.5], (150, 3))
    floaters = floaters[np.max(np.abs(floaters[:, :2]), axis=1) > 0.7]  # clear of the statue
    parts = [statue, ground, bush, floaters]
    return np.concatenate(parts), np.concatenate([np.full(len(p), k) for k, p in enumerate(parts)])


# ---------------------------------------------------------------- vessels (issue 24)

def pot_profile(R=50.0, H=100.0, t=4.0, base=6.0):
    """The half section (r, z) of a pot, a closed polygon counter-clockwise from the axis at the bottom.

    The exterior is ``R (0.6 + 0.4 sin(0.9 pi z / H + 0.3))``, the wall ``t``
    thick across r, a flat base ``base`` thick and a flat rim at ``z = H``.
    """
    z = np.linspace(0, H, 400)
    re = pot_radius(z, R, H)
    zi = z[z >= base]
    ri = pot_radius(zi, R, H) - t
    pts = [(re[0] * s, 0.0) for s in np.linspace(0, 1, 60)[:-1]] + list(zip(re, z))
    pts += [(r, H) for r in np.linspace(re[-1], ri[-1], 8)[1:]] + list(zip(ri[::-1], zi[::-1]))
    pts += [(ri[0] * s, base) for s in np.linspace(1, 0, 60)[1:]]
    return np.array(pts)


def pot_radius(z, R=50.0, H=100.0):
    """The exterior radius of :func:`pot_profile` at heights ``z``."""
    return R * (0.6 + 0.4 * np.sin(0.9 * np.pi * np.asarray(z) / H + 0.3))


def revolve(profile, n, rng, theta=(0.0, 2 * np.pi)):
    """Area-uniform samples (points, outward normals) of the surface swept by a closed (r, z) polygon."""
    a, b = profile, np.roll(profile, -1, axis=0)
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    keep = length > 0
    a, seg, length = a[keep], seg[keep], length[keep]
    w = length * (np.abs(a[:, 0] + 0.5 * seg[:, 0]) + 1e-9)
    k = rng.choice(len(w), n, p=w / w.sum())
    rz = a[k] + rng.random(n)[:, None] * seg[k]
    t = rng.uniform(theta[0], theta[1], n)
    tang = seg[k] / length[k, None]
    nr, nz = tang[:, 1], -tang[:, 0]  # right of a counter-clockwise polygon: outward
    pts = np.column_stack([rz[:, 0] * np.cos(t), rz[:, 0] * np.sin(t), rz[:, 1]])
    return pts, np.column_stack([nr * np.cos(t), nr * np.sin(t), nz])


def broken_sherd(n, rng, arc=40.0, z0=55.0):
    """A sherd of :func:`pot_profile`'s pot: ``arc`` degrees with its rim, broken raggedly about ``z0``."""
    th0 = rng.uniform(0, 2 * np.pi)
    p, nrm = revolve(pot_profile(), n * 12, rng, theta=(th0, th0 + np.radians(arc)))
    u = np.mod(np.arctan2(p[:, 1], p[:, 0]) - th0, 2 * np.pi) / np.radians(arc)
    keep = p[:, 2] > z0 + 6 * np.sin(3 * np.pi * u + 1) + 3 * np.sin(11 * u)
    return p[keep][:n], nrm[keep][:n]


def random_pose(rng, *arrays):
    """``(rotation, shift)`` of a random rigid motion and the arrays moved by it (points first, then normals)."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    shift = rng.normal(size=3) * 100
    moved = [arrays[0] @ q.T + shift] + [v @ q.T for v in arrays[1:]]
    return q, shift, moved


def grooved_cylinder(rng, n=80000, R=30.0, H=80.0, rings=(20.0, 55.0), flutes=(60.0, 200.0), width=3.0, depth=1.0):
    """A cylinder seal (radius R, height H, both end discs) carved with V grooves.

    ``rings``: grooves round it at those heights; ``flutes``: grooves along it
    at those angles (degrees from +x).  Returns (points, (a, b)) with the
    grooves' centres: heights and angles.
    """
    area_side, area_cap = 2 * np.pi * R * H, np.pi * R * R
    k_side = int(n * area_side / (area_side + 2 * area_cap))
    t = rng.uniform(0, 2 * np.pi, k_side)
    z = rng.uniform(0, H, k_side)
    cut = np.zeros(k_side)
    for h in rings:
        cut = np.maximum(cut, depth * np.clip(1 - np.abs(z - h) / (width / 2), 0, None))
    for a in flutes:
        arc = R * np.abs(np.angle(np.exp(1j * (t - np.radians(a)))))
        cut = np.maximum(cut, depth * np.clip(1 - arc / (width / 2), 0, None))
    r = R - cut
    side = np.column_stack([r * np.cos(t), r * np.sin(t), z])
    k_cap = (n - k_side) // 2
    caps = []
    for zc in (0.0, H):
        rr, tt = R * np.sqrt(rng.random(k_cap)), rng.uniform(0, 2 * np.pi, k_cap)
        caps.append(np.column_stack([rr * np.cos(tt), rr * np.sin(tt), np.full(k_cap, zc)]))
    return np.vstack([side, *caps])
