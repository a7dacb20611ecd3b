"""How `detect` and the whole `draw` grow from 100k to 3M points (issue 6).

    python benchmarks/scaling.py [--sizes 100000,300000,1000000,3000000] [--order sampled|scan|both]
                                 [--repeat 2]

Every size runs in a fresh child process on points sampled on the Stanford
bunny (../shared/data/meshes; the file must be there).  In the child:

* the reference, ``cKDTree(points).query(points, k=16, workers=-1)``
  (tree build included), best of ``--repeat``, on the same points;
* ``detect_points`` alone, best of ``--repeat``;
* the whole ``draw`` command (``run_draw``: read the .npy, detect, lines,
  drawing, the eleven files), best of ``--repeat``, with its stages;
* the child's peak RSS (``ru_maxrss``) measured in a separate child that only
  runs ``draw`` once, as bytes per point.

``--order sampled`` keeps the sampler's order (random over the surface);
``scan`` sorts the points into raster lines along x, then y, as a scanner
writes them (the reference pass is then faster too).  numba compilation and
imports are warmed up on 20k points first.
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

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def points(n: int, order: str) -> np.ndarray:
    from stoneline.io import read_cloud, sample_surface

    p = sample_surface(read_cloud(DATA / "meshes" / "stanford-bunny.obj"), n, seed=0).xyz * 1000.0  # mm
    if order == "scan":  # raster lines 1 mm apart along y, sorted along x within each
        p = p[np.lexsort((p[:, 0], np.floor(p[:, 1])))]
    return p


def child_time(path: str, repeat: int) -> dict:
    from scipy.spatial import cKDTree

    from stoneline.cli import run_draw
    from stoneline.method.params import DetectParams, LineParams
    from stoneline.method.run import detect_points

    pts = np.load(path)
    with tempfile.TemporaryDirectory() as tmp:
        warm = Path(tmp) / "warm.npy"
        np.save(warm, pts[:20000])
        run_draw(warm, Path(tmp) / "w", DetectParams(), LineParams(), None, quiet=True)
        ref, det, draw = [], [], []
        for _ in range(repeat):
            t = time.perf_counter()
            cKDTree(pts).query(pts, k=16, workers=-1)
            ref.append(time.perf_counter() - t)
            t = time.perf_counter()
            d = detect_points(pts, DetectParams())
            det.append((time.perf_counter() - t, d.info.seconds))
            t = time.perf_counter()
            r = run_draw(Path(path), Path(tmp) / "out", DetectParams(), LineParams(), None, quiet=True)
            draw.append((time.perf_counter() - t, r["seconds"]))
    best_det = min(det, key=lambda x: x[0])
    best_draw = min(draw, key=lambda x: x[0])
    return {"ref": min(ref), "detect": best_det[0], "detect_stages": best_det[1],
            "draw": best_draw[0], "draw_stages": best_draw[1]}


def child_memory(path: str) -> dict:
    from stoneline.cli import run_draw
    from stoneline.method.params import DetectParams, LineParams

    pts = np.load(path, mmap_mode="r")
    n = len(pts)
    with tempfile.TemporaryDirectory() as tmp:
        warm = Path(tmp) / "warm.npy"
        np.save(warm, np.asarray(pts[:20000]))
        del pts
        run_draw(warm, Path(tmp) / "w", DetectParams(), LineParams(), None, quiet=True)
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        run_draw(Path(path), Path(tmp) / "out", DetectParams(), LineParams(), None, quiet=True)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"points": n, "peak": peak, "base": base}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100000,300000,1000000,3000000")
    ap.add_argument("--order", choices=("sampled", "scan", "both"), default="both")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        kind, path = args.child
        out = child_time(path, args.repeat) if kind == "time" else child_memory(path)
        print(json.dumps(out))
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    orders = ["sampled", "scan"] if args.order == "both" else [args.order]
    rows = []
    for order in orders:
        for n in sizes:
            with tempfile.TemporaryDirectory() as tmp:
                path = f"{tmp}/p.npy"
                np.save(path, points(n, order))
                run = [sys.executable, __file__, "--repeat", str(args.repeat), "--child"]
                t = json.loads(subprocess.run(run + ["time", path], capture_output=True, text=True,
                                              check=True).stdout.strip().splitlines()[-1])
                m = json.loads(subprocess.run(run + ["memory", path], capture_output=True, text=True,
                                              check=True).stdout.strip().splitlines()[-1])
            rows.append((order, n, t, m))
            s = t["draw_stages"]
            print(f"{order} {n}: ref {t['ref']:.2f} s, detect {t['detect']:.2f} s ({t['detect'] / t['ref']:.2f}x), "
                  f"draw {t['draw']:.2f} s ({t['draw'] / t['ref']:.2f}x), peak {m['peak'] / n:.0f} B/pt; "
                  + ", ".join(f"{k} {v:.2f}" for k, v in s.items() if k != "total"), flush=True)
    print("\n| order | points | reference s | detect s | detect / ref | draw s | draw / ref | "
          "draw us/point | peak RSS B/point |")
    print("|---|---|---|---|---|---|---|---|---|")
    for order, n, t, m in rows:
        print(f"| {order} | {n:,} | {t['ref']:.2f} | {t['detect']:.2f} | {t['detect'] / t['ref']:.2f} | "
              f"{t['draw']:.2f} | {t['draw'] / t['ref']:.2f} | {t['draw'] / n * 1e6:.2f} | {m['peak'] / n:.0f} |")
    print("\nstages of draw (s):\n")
    keys = ["read", "neighbors", "normals", "score", "boundary", "refine", "sparse", "grow", "join", "drawing", "write"]
    print("| order | points | " + " | ".join(keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for order, n, t, _ in rows:
        s = t["draw_stages"]
        print(f"| {order} | {n:,} | " + " | ".join(f"{s.get(k, 0):.2f}" for k in keys) + " |")


if __name__ == "__main__":
    main()
