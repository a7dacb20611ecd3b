"""Write a large synthetic *carved relief panel* as LAZ, chunk by chunk.

    python benchmarks/make_carved_laz.py OUT.laz --points 20000000 [--seed 0]
        [--chunk 1000000]

The surface is a height field ``z = carved_height(x, y)`` over a 4 m x 3 m
panel (metres): a gently warped slab with a raised border moulding, a
recessed field with sharp steps, straight and curved V-grooves (a frame, a
rosette of circles and petals, a wave scroll), rounded ridges, and 0.3 mm of
scanner-like noise.  Points come in a spatially coherent order like a
scanner's: the panel is swept in horizontal row strips (1 cm tall, bottom to
top), with random positions inside each strip.

The file is georeferenced-style: scale 0.0001 m, offset (500000, 5000000,
100), the panel's corner at (500000, 5000000) and its surface near z = 100.
Points are generated and written in chunks (``laspy.open(mode="w")`` +
``write_points``), so memory stays bounded by one chunk whatever
``--points`` is.  The output is deterministic for a given ``--points``,
``--seed`` and ``--chunk``.  Prints the elapsed time and the file size.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

#: Panel size in metres (x, y).
WIDTH, HEIGHT = 4.0, 3.0
#: Where the panel's (0, 0) corner lies, and the LAS scale.
ORIGIN = np.array([500000.0, 5000000.0, 100.0])
SCALE = 1.0e-4
#: Height of one scan strip (metres).
STRIP = 0.01
#: Standard deviation of the measurement noise (metres).
NOISE = 0.0003


def _v_groove(d: np.ndarray, half_width: float, depth: float) -> np.ndarray:
    """Depth of a V-groove at distance ``d`` from its axis (0 outside)."""
    return depth * np.clip(1.0 - np.abs(d) / half_width, 0.0, None)


def _ridge(d: np.ndarray, half_width: float, height: float) -> np.ndarray:
    """Height of a rounded (half-ellipse) ridge at distance ``d`` from its crest."""
    t = np.clip(1.0 - (d / half_width) ** 2, 0.0, None)
    return height * np.sqrt(t)


def carved_height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Height (metres, relative to the panel's mean surface) of the carved panel.

    Parameters
    ----------
    x, y : ndarray
        Panel coordinates in metres, ``0 <= x <= 4``, ``0 <= y <= 3``.

    Returns
    -------
    z : ndarray
        Sharp features: the steps of the raised border band and of the
        recessed field (convex/concave edges), the V-grooves' axes (valleys)
        and lips; smooth ones: the warp and the rounded ridges' flanks.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    # A slightly warped, tilted slab.
    z = 0.004 * np.sin(np.pi * x / WIDTH) * np.sin(np.pi * y / HEIGHT) + 0.001 * x / WIDTH

    # Distance to the panel's outline, inward.
    edge = np.minimum(np.minimum(x, WIDTH - x), np.minimum(y, HEIGHT - y))
    # Raised border band (a step up 12 mm at 0.25 m from the outline) ...
    z += np.where(edge < 0.25, 0.012, 0.0)
    # ... with a rounded moulding along its middle ...
    z += _ridge(edge - 0.125, 0.04, 0.008)
    # ... and a V-groove frame just inside it.
    z -= _v_groove(edge - 0.32, 0.015, 0.010)

    # Recessed field: a sharp 15 mm step down, with a second step (a shelf).
    field = (x > 0.45) & (x < WIDTH - 0.45) & (y > 0.45) & (y < HEIGHT - 0.45)
    shelf = (x > 0.6) & (x < WIDTH - 0.6) & (y > 0.6) & (y < HEIGHT - 0.6)
    z -= np.where(field, 0.008, 0.0) + np.where(shelf, 0.007, 0.0)

    # Rosette in the middle: concentric circular V-grooves and a raised ring.
    cx, cy = 0.5 * WIDTH, 0.5 * HEIGHT
    r = np.hypot(x - cx, y - cy)
    z -= _v_groove(r - 0.45, 0.012, 0.008)
    z -= _v_groove(r - 0.70, 0.012, 0.008)
    z += _ridge(r - 0.58, 0.035, 0.006)
    # Eight petals: V-grooves along rose curve r = 0.35 |cos(4 theta)|.
    theta = np.arctan2(y - cy, x - cx)
    petal = 0.35 * np.abs(np.cos(4.0 * theta))
    z -= np.where(r < 0.4, _v_groove(r - petal, 0.008, 0.005), 0.0)
    # A boss at the centre (a dome).
    z += _ridge(r, 0.08, 0.010)

    # Wave scrolls left and right of the rosette: curved V-grooves.
    for x0, x1 in ((0.7, 1.15), (WIDTH - 1.15, WIDTH - 0.7)):
        inside = (x > x0) & (x < x1) & (y > 0.7) & (y < HEIGHT - 0.7)
        wave = cy + 0.6 * np.sin(2.0 * np.pi * (y - cy) / 1.2)
        z -= np.where(inside, _v_groove((x - (x0 + x1) / 2) - 0.08 * (wave - cy), 0.01, 0.006),
                      0.0)
    # Straight grooves: two horizontal lines above and below the rosette,
    # one diagonal hatch set in the lower-left corner.
    for yl in (cy - 0.95, cy + 0.95):
        z -= np.where((x > 1.2) & (x < WIDTH - 1.2), _v_groove(y - yl, 0.01, 0.007), 0.0)
    corner = (x > 0.65) & (x < 1.05) & (y > 0.65) & (y < 1.05)
    hatch = ((x + y) % 0.08) - 0.04
    z -= np.where(corner, _v_groove(hatch, 0.01, 0.003), 0.0)
    return z


def make_chunk(first: int, m: int, total: int, seed: int) -> np.ndarray:
    """Global coordinates (m, 3) of points ``first .. first + m - 1`` of ``total``.

    Point ``i`` lies in strip ``i * n_strips // total`` (strips bottom to
    top), at a uniformly random position inside it; the random stream is
    seeded by ``(seed, first)``.
    """
    rng = np.random.default_rng([seed, first])
    n_strips = int(round(HEIGHT / STRIP))
    idx = np.arange(first, first + m, dtype=np.int64)
    strip = idx * n_strips // total
    x = rng.uniform(0.0, WIDTH, m)
    y = (strip + rng.uniform(0.0, 1.0, m)) * (HEIGHT / n_strips)
    z = carved_height(x, y) + rng.normal(0.0, NOISE, m)
    return np.stack([x + ORIGIN[0], y + ORIGIN[1], z + ORIGIN[2]], axis=1)


def write_carved_laz(out: Path, points: int, seed: int = 0, chunk: int = 1_000_000) -> None:
    """Write ``points`` points of the carved panel to ``out`` (LAS or LAZ by extension)."""
    import laspy

    header = laspy.LasHeader(point_format=0, version="1.2")
    header.scales = np.array([SCALE] * 3)
    header.offsets = ORIGIN.copy()
    header.system_identifier = "stoneline synthetic"
    header.generating_software = "benchmarks/make_carved_laz.py"
    with laspy.open(str(out), mode="w", header=header) as writer:
        for first in range(0, points, chunk):
            m = min(chunk, points - first)
            xyz = make_chunk(first, m, points, seed)
            rec = laspy.ScaleAwarePointRecord.zeros(m, header=header)
            rec.X = np.round((xyz[:, 0] - ORIGIN[0]) / SCALE).astype(np.int32)
            rec.Y = np.round((xyz[:, 1] - ORIGIN[1]) / SCALE).astype(np.int32)
            rec.Z = np.round((xyz[:, 2] - ORIGIN[2]) / SCALE).astype(np.int32)
            rec.intensity = np.clip((xyz[:, 2] - ORIGIN[2] + 0.03) * 1.0e6, 0, 65535
                                    ).astype(np.uint16)
            rec.classification = np.full(m, 2, np.uint8)
            writer.write_points(rec)
            del xyz, rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path, help="output .laz (or .las)")
    ap.add_argument("--points", type=int, default=20_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=1_000_000, help="points per written chunk")
    args = ap.parse_args(argv)
    if args.points <= 0 or args.chunk <= 0:
        ap.error("--points and --chunk must be positive")
    if args.out.suffix.lower() not in (".las", ".laz"):
        ap.error("OUT must end in .las or .laz")
    t0 = time.perf_counter()
    write_carved_laz(args.out, args.points, args.seed, args.chunk)
    elapsed = time.perf_counter() - t0
    size = os.path.getsize(args.out)
    print(f"{args.out}: {args.points} points, {size / 1e6:.1f} MB "
          f"({size / args.points:.2f} bytes/point), {elapsed:.1f} s "
          f"({args.points / elapsed / 1e6:.2f} M points/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
