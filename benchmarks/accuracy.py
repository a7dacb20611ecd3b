"""Crease-detection accuracy over the ground-truth data (docs/accuracy.md).

Runs detection + evaluation on every file of ../shared/data/gt (PCEDNet
labels, read from the colours) and on fandisk sampled from its mesh (truth:
sharp edges, dihedral > 30 deg, convex = ridge, concave = valley), for the
default configuration and the alternatives tried, and prints markdown tables.

    python benchmarks/accuracy.py [--data ../shared/data] [--variants]

Reads ../shared/data when it is there (it is not part of the product).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from stoneline.evaluate import crease_scores, truth_from_colors, truth_labels_from_mesh
from stoneline.io import read_cloud, sample_surface
from stoneline.method.neighbors import build_tree, estimate_radius, radius_neighbors
from stoneline.method.normals import pca_normals
from stoneline.method.params import PRESETS, DetectParams
from stoneline.method.run import detect_points

sys.path.insert(0, str(Path(__file__).resolve().parent))
from pcednet import variants  # noqa: E402  (a sibling script)

HERE = Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parent.parent / "shared" / "data"


def datasets(data: Path, fandisk_points: int, noise: bool):
    """Yield (name, points, truth) for every benchmark file."""
    for f in sorted((data / "gt").glob("*.ply")):
        c = read_cloud(f)
        yield f.stem, c.xyz, truth_from_colors(c.colors)
    mesh = read_cloud(data / "meshes" / "fandisk.obj")
    s = sample_surface(mesh, fandisk_points, seed=0)
    truth = truth_labels_from_mesh(s.xyz, mesh.xyz, mesh.faces)
    yield "fandisk", s.xyz, truth
    if noise:
        d, _ = build_tree(s.xyz).query(s.xyz, k=2)
        sigma = 0.5 * d[:, 1].mean()
        rng = np.random.default_rng(1)
        yield "fandisk_noise0.5", s.xyz + rng.normal(0, sigma, s.xyz.shape), truth


def surface_variation_labels(points, percentile=80.0, k=16):
    """The floor: plain surface variation lambda0/(l0+l1+l2) at a percentile."""
    tree = build_tree(points)
    nbh = radius_neighbors(points, estimate_radius(points, k, tree=tree), 2 * k, tree=tree)
    _, _, ev = pca_normals(points, nbh.idx, nbh.counts)
    sv = ev[:, 0] / ev.sum(axis=1)
    sv = np.nan_to_num(sv)
    return (sv > np.percentile(sv, percentile)).astype(np.uint8)


#: The alternatives: the same settings as the PCEDNet benchmark's (benchmarks/pcednet.py).
VARIANTS = variants()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--fandisk-points", type=int, default=200_000)
    ap.add_argument("--variants", action="store_true", help="also run every alternative tried")
    args = ap.parse_args()
    sets = list(datasets(args.data, args.fandisk_points, noise=True))
    detect_points(sets[0][1][:2000], DetectParams())  # numba compilation, not timed

    print("## Default detect, per file\n")
    print("| file | points | precision | recall | F1 | ridge/valley agreement "
          "| floor F1 (surface variation, 80th) | seconds |")
    print("|---|---|---|---|---|---|---|---|")
    f1s, floors = [], []
    for name, pts, truth in sets:
        t = time.perf_counter()
        det = detect_points(pts, PRESETS["default"])
        sec = time.perf_counter() - t
        s = crease_scores(det.labels, truth)
        fl = crease_scores(surface_variation_labels(pts), truth)["f1"]
        agree = "" if s["kind_agreement"] is None else f"{s['kind_agreement']:.3f}"
        print(f"| {name} | {len(pts)} | {s['precision']:.3f} | {s['recall']:.3f} | {s['f1']:.3f} | {agree} "
              f"| {fl:.3f} | {sec:.2f} |")
        if not name.startswith("fandisk"):
            f1s.append(s["f1"])
            floors.append(fl)
    above = sum(a > b for a, b in zip(f1s, floors))
    print(f"\nMean F1 over gt/ ({len(f1s)} files): **{np.mean(f1s):.3f}** (floor {np.mean(floors):.3f}); "
          f"above the floor on {above} of {len(f1s)} files.\n")

    if args.variants:
        print("## Alternatives tried (mean F1 over gt/; fandisk; noisy fandisk)\n")
        print("| configuration | mean F1 gt/ | fandisk F1 | noisy fandisk F1 |")
        print("|---|---|---|---|")
        for label, params in VARIANTS.items():
            res = {}
            for name, pts, truth in sets:
                res[name] = crease_scores(detect_points(pts, params).labels, truth)["f1"]
            gt = np.mean([v for k, v in res.items() if not k.startswith("fandisk")])
            print(f"| {label} | {gt:.3f} | {res['fandisk']:.3f} | {res['fandisk_noise0.5']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
