"""Speed, memory and normal orientation of `detect` and `draw` (issues 2 and 3).

Every time is reported with the time of one reference pass measured in the
same run on the same points: ``cKDTree(points).query(points, k=16,
workers=-1)`` (tree build included).  numba compilation is done before timing.

    python benchmarks/speed.py [--points 373000] [--draw-points 1000000] [--memory-points 1000000]

(``--memory-points 0`` skips the memory measure.)

``detect`` is timed on ``--points``; the whole ``draw`` command (and its
writing alone) on ``--draw-points``, each against the reference pass on its
own points.  Targets (issue 23): detect <= 1.5x, draw <= 2.5x, writing <= 0.5x.

Reads the bunny and fandisk meshes from ../shared/data.
Open3D (too heavy for a dependency) is timed as the orientation peer,
``orient_normals_consistent_tangent_plane(16)`` on the same points and
normals, when ``--open3d-python`` names a Python that has it.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from stoneline.io import read_cloud, sample_surface
from stoneline.method.neighbors import build_tree, estimate_radius, mean_spacing, radius_neighbors
from stoneline.method.normals import orient_normals, pca_normals
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.run import detect_points, lines_from_detection

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def sampled(mesh_name: str, n: int):
    """(points, outward unit normals) sampled on a closed mesh."""
    path = DATA / "meshes" / mesh_name
    mesh = read_cloud(path)
    s = sample_surface(mesh, n, seed=0)
    return s.xyz, s.normals


def reference_seconds(points) -> float:
    t = time.perf_counter()
    cKDTree(points).query(points, k=16, workers=-1)
    return time.perf_counter() - t


def sign_agreement(points, truth_normals) -> float:
    """Share of points whose oriented normal has the sign of the mesh normal."""
    det = detect_points(points, DetectParams())
    ok = np.isfinite(det.normals[:, 0])
    return float(np.mean(np.einsum("ij,ij->i", det.normals[ok], truth_normals[ok]) > 0))


def high_water_kb() -> int:
    """This process's peak resident memory (VmHWM), in kB.

    Not ``getrusage``: Linux carries its ``ru_maxrss`` across ``exec``, so a
    child started by a large parent reports the parent's peak.
    """
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # not Linux


def memory_child(path: str) -> None:
    """Run detect on the points saved at ``path`` and print the peak RSS (child process)."""
    pts = np.load(path)
    n = len(pts)
    detect_points(pts[:2000], DetectParams())  # imports and cached kernels loaded
    base = high_water_kb()
    det = detect_points(pts, DetectParams())
    peak = high_water_kb()
    print(json.dumps({"points": n, "peak_rss_kb": peak, "before_detect_kb": base,
                      "radius_scale": det.info.radius_scale}))


OPEN3D_PEER = """
import sys, time, numpy as np, open3d as o3d
pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.load(sys.argv[1] + '/p.npy')))
pc.normals = o3d.utility.Vector3dVector(np.load(sys.argv[1] + '/n.npy'))
t = time.perf_counter(); pc.orient_normals_consistent_tangent_plane(16); print(time.perf_counter() - t)
"""


def time_draw(pts, ref: float) -> None:
    """The method (detect + lines) and the whole ``draw`` command (read, method, drawing, all files) on ``pts``."""
    from stoneline.cli import run_draw

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "points.npy"
        np.save(src, pts)
        small = Path(tmp) / "small.npy"
        np.save(small, pts[:20000])
        run_draw(small, Path(tmp) / "warm", DetectParams(), LineParams(), None, quiet=True)  # imports, numba
        method, command = [], []
        for _ in range(3):
            t = time.perf_counter()
            det = detect_points(pts, DetectParams())
            lines = lines_from_detection(pts, det.band, det.radius, det.info.mean_spacing, LineParams())
            method.append((time.perf_counter() - t, lines.info.seconds))
            t = time.perf_counter()
            report = run_draw(src, Path(tmp) / "out", DetectParams(), LineParams(), None, quiet=True)
            command.append((time.perf_counter() - t, report["seconds"]))
    best_m, line_stages = min(method, key=lambda r: r[0])
    best_c, stages = min(command, key=lambda r: r[0])
    print(f"detect + lines: {best_m:.3f} s = {best_m / ref:.2f}x reference; line stages: "
          + ", ".join(f"{k} {v:.3f}" for k, v in line_stages.items()))
    print(f"draw command (read, detect, lines, drawing, write all files): {best_c:.3f} s = {best_c / ref:.2f}x "
          f"reference (target <= 2.5x); read {stages['read']:.3f}, drawing {stages['drawing']:.3f}, "
          f"write {stages['write']:.3f} = {stages['write'] / ref:.2f}x reference (target <= 0.5x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=373_000)
    ap.add_argument("--draw-points", type=int, default=1_000_000)
    ap.add_argument("--memory-points", type=int, default=1_000_000)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--open3d-python", help="a Python with open3d installed, to time the orientation peer")
    args = ap.parse_args()
    if args.child:
        memory_child(args.child)
        return

    pts, _ = sampled("stanford-bunny.obj", args.points)
    detect_points(pts[:5000], DetectParams())  # compile numba kernels (cached)
    ref = min(reference_seconds(pts) for _ in range(3))
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        det = detect_points(pts, DetectParams())
        runs.append((time.perf_counter() - t, det.info.seconds))
    best, stages = min(runs, key=lambda r: r[0])
    print(f"bunny sampled, {len(pts)} points")
    print(f"reference cKDTree k=16 pass: {ref:.3f} s")
    print(f"detect: {best:.3f} s = {best / ref:.2f}x reference (target <= 1.5x); stages: "
          + ", ".join(f"{k} {v:.3f}" for k, v in stages.items()))

    many = pts if args.draw_points == len(pts) else sampled("stanford-bunny.obj", args.draw_points)[0]
    ref_many = ref if many is pts else min(reference_seconds(many) for _ in range(3))
    print(f"draw on {len(many)} points; its reference pass: {ref_many:.3f} s")
    time_draw(many, ref_many)

    # orientation alone, on the same neighbourhoods
    tree = build_tree(pts)
    nbh = radius_neighbors(pts, estimate_radius(pts, 16, tree=tree), 32, tree=tree)
    nrm, _, _ = pca_normals(pts, nbh.idx, nbh.counts)
    t = time.perf_counter()
    orient_normals(pts, nrm, nbh.idx)
    t_orient = time.perf_counter() - t
    print(f"orientation (MST): {t_orient:.3f} s = {t_orient / ref:.2f}x reference")
    if args.open3d_python:
        with tempfile.TemporaryDirectory() as tmp:
            np.save(f"{tmp}/p.npy", pts)
            np.save(f"{tmp}/n.npy", nrm)
            out = subprocess.run([args.open3d_python, "-c", OPEN3D_PEER, tmp], capture_output=True, text=True,
                                 check=True)
        t_o3d = float(out.stdout.strip().splitlines()[-1])
        print(f"Open3D orient_normals_consistent_tangent_plane(16): {t_o3d:.3f} s; "
              f"stoneline is {t_o3d / t_orient:.1f}x faster")
    else:
        print("no --open3d-python given: orientation peer not timed")

    for mesh in ("fandisk.obj", "stanford-bunny.obj"):
        p, n = sampled(mesh, 200_000)
        print(f"normal sign agreement with the mesh, {mesh} (200k samples): {sign_agreement(p, n):.4f}")

    if args.memory_points <= 0:
        print("--memory-points 0: memory not measured")
        return
    big, _ = sampled("stanford-bunny.obj", args.memory_points)
    # the same points with Gaussian noise of 0.5 mean spacing: the noise rule widens the neighbour arrays
    spacing = mean_spacing(big[:200_000]) * np.sqrt(200_000 / len(big))
    noisy = big + np.random.default_rng(0).normal(0.0, 0.5 * spacing, big.shape)
    for label, cloud in (("clean", big), ("noise 0.5 spacing", noisy)):
        with tempfile.TemporaryDirectory() as tmp:
            np.save(f"{tmp}/big.npy", cloud)
            out = subprocess.run([sys.executable, __file__, "--child", f"{tmp}/big.npy"],
                                 capture_output=True, text=True, check=True)
        m = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"peak RSS, detect on {m['points']} points, {label} (radius x {m['radius_scale']:.2f}): "
              f"{m['peak_rss_kb'] / 1024:.0f} MB = {m['peak_rss_kb'] * 1024 / m['points']:.0f} bytes per point "
              f"(whole process; target <= 1024); before detect {m['before_detect_kb'] / 1024:.0f} MB")


if __name__ == "__main__":
    main()
