"""Vessels (issue 24): the axis fit's accuracy and speed on analytic pots and sherds, as ratios to one k-NN pass.

    python benchmarks/vessel.py [--points 300000] [--trials 3]

Every time is reported with the time of one reference pass in the same run
on the same points: ``cKDTree(points).query(points, k=16, workers=-1)``
(tree build included).  Target: the axis fit (``fit_axis``) <= 0.5x the
reference on 300k points.  Accuracy: pots in random poses with noise of
0-1 spacing (axis <= 0.5 degrees, diameters <= 0.5 %), 40-degree rim sherds
with a ragged break (axis <= 2 degrees, rim diameter <= 2 %, rim fraction
within 0.02).  The shapes are the tests' (tests/conftest.py); nothing is
read from outside the repository.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from conftest import broken_sherd, pot_profile, pot_radius, random_pose, revolve  # noqa: E402

from stoneline.geometry.revolution import fit_axis  # noqa: E402
from stoneline.geometry.vessel import measure  # noqa: E402
from stoneline.method.neighbors import mean_spacing  # noqa: E402


def reference_seconds(points) -> float:
    t = time.perf_counter()
    cKDTree(points).query(points, k=16, workers=-1)
    return time.perf_counter() - t


def angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=300_000)
    ap.add_argument("--trials", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)

    p, _ = revolve(pot_profile(), args.points, rng)
    _, _, (pts,) = random_pose(rng, p)
    fit_axis(pts[:20000])  # imports
    ref = min(reference_seconds(pts) for _ in range(3))
    fit = min(_timed(fit_axis, pts) for _ in range(3))
    print(f"pot, {len(pts)} points: reference k-NN pass {ref:.3f} s; fit_axis {fit:.3f} s = {fit / ref:.2f}x "
          f"(target <= 0.5x)")

    print("shape   noise  worst axis (deg)  worst rim diam.  worst base diam.  worst rim fraction")
    true_rim, true_base = 2 * pot_radius(100.0), 2 * pot_radius(0.0)
    for shape in ("pot", "sherd"):
        for noise in (0.0, 0.25, 0.5, 1.0):
            worst = np.zeros(4)
            for _ in range(args.trials):
                p, _ = revolve(pot_profile(), 60000, rng) if shape == "pot" else broken_sherd(25000, rng)
                q, _, (pts,) = random_pose(rng, p)
                sp = mean_spacing(pts)
                pts = pts + rng.normal(0.0, noise * sp, pts.shape)
                rev = fit_axis(pts)
                v = measure(pts, rev, sp)
                frac = 1.0 if shape == "pot" else 40 / 360
                worst = np.maximum(worst, [
                    angle(rev.axis, q[:, 2]),
                    abs(v.rim_diameter / true_rim - 1) if v.rim_diameter else np.inf,
                    abs(v.base_diameter / true_base - 1) if shape == "pot" and v.base_diameter else 0.0,
                    abs(v.rim_fraction - frac) if v.rim_fraction is not None else np.inf])
            print(f"{shape:6s}  {noise:5.2f}  {worst[0]:16.3f}  {100 * worst[1]:14.2f} %  "
                  f"{100 * worst[2]:14.2f} %  {worst[3]:18.3f}")


def _timed(func, *a) -> float:
    t = time.perf_counter()
    func(*a)
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
