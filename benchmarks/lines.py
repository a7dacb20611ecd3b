"""Curve-level accuracy of the feature lines (issue 3 targets).

    python benchmarks/lines.py [--variants "dict(refine_radius=1.0)" ...] [--no-gt]

Reads ../shared/data (fandisk mesh and the labelled gt/ clouds).  Scores are
those of ``stoneline evaluate`` on lines (tolerance 3 mean point spacings):

- completeness: share of truth curve length within the tolerance of a line;
- precision: share of line length within the tolerance of the truth;
- pieces: lines per truth curve (over curves at least half covered).

Truth curves:
- fandisk: the mesh's sharp edges (dihedral > 30 deg) chained between
  corners (``truth_curves_from_mesh``); the cloud is 200k points sampled on
  its surface, clean and with Gaussian noise of 0.5 mean spacing;
- gt/ files carry per-point labels, not curves.  Their truth curves are
  *derived*: the line stages (refine, sparse points, growing, linking) are
  run on the truth-labelled points.  This shares our curve construction
  with the prediction, so it measures what detection errors do to the lines,
  not the construction itself; the kind is ignored (the labels have none).

Each variant is a ``LineParams`` override; the first row is the default.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from stoneline.evaluate import curve_scores, filter_curves, truth_curves_from_mesh, truth_from_colors
from stoneline.geometry.lines import Polyline
from stoneline.io import read_cloud, sample_surface
from stoneline.labels import RIDGE
from stoneline.method.neighbors import mean_spacing
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.run import detect_points, lines_from_detection

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def _lines(points, labels, radius, spacing, params):
    return lines_from_detection(points, labels, radius, spacing, params).polylines


def cases(with_gt: bool):
    """(name, points, truth curves, tolerance) for every benchmark case."""
    mesh = read_cloud(DATA / "meshes" / "fandisk.obj")
    truth = truth_curves_from_mesh(mesh.xyz, mesh.faces)
    c = sample_surface(mesh, 200_000, seed=0)
    sp = mean_spacing(c.xyz)
    yield "fandisk 200k", c.xyz, truth, 3 * sp
    noisy = c.xyz + np.random.default_rng(1).normal(0, 0.5 * sp, c.xyz.shape)
    yield "fandisk 200k, noise 0.5 spacing", noisy, truth, 3 * sp
    if not with_gt:
        return
    for path in sorted((DATA / "gt").glob("*.ply")):
        cl = read_cloud(path)
        pts = cl.xyz
        is_feature = truth_from_colors(cl.colors)
        det = detect_points(pts, DetectParams())  # radius and spacing of the cloud
        labels = np.where(is_feature, RIDGE, 0).astype(np.uint8)
        truth = [Polyline(p.points, RIDGE, p.closed) for p in
                 _lines(pts, labels, det.radius, det.info.mean_spacing, LineParams())]
        yield path.stem, pts, truth, 3 * det.info.mean_spacing


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="*", default=[], help="LineParams overrides, e.g. 'dict(tau=10.0)'")
    ap.add_argument("--no-gt", action="store_true", help="fandisk only")
    args = ap.parse_args()
    variants = [("default", {})] + [(v, eval(v, {"dict": dict})) for v in args.variants]  # noqa: S307 - a dev tool
    rows = {name: [] for name, _ in variants}
    print("| case | variant | completeness | precision | pieces | lines | seconds |")
    print("|---|---|---|---|---|---|---|")
    for case, pts, truth, tol in cases(not args.no_gt):
        det = detect_points(pts, DetectParams())
        kind_aware = case.startswith("fandisk")
        for name, kw in variants:
            params = replace(LineParams(), **kw)
            t = time.perf_counter()
            pred = filter_curves(_lines(pts, det.band, det.radius, det.info.mean_spacing, params), (1, 2))
            sec = time.perf_counter() - t
            if not kind_aware:
                pred = [Polyline(p.points, RIDGE, p.closed) for p in pred]
            s = curve_scores(pred, truth, tol)
            rows[name].append(s)
            pieces = "n/a" if s["pieces"] is None else f"{s['pieces']:.2f}"
            prec = "n/a" if s["precision"] is None else f"{s['precision']:.3f}"
            print(f"| {case} | {name} | {s['completeness']:.3f} | {prec} | {pieces} | {len(pred)} | {sec:.2f} |",
                  flush=True)
    print()
    for name, ss in rows.items():
        comp = np.mean([s["completeness"] for s in ss])
        prec = np.mean([s["precision"] or 0.0 for s in ss])
        pcs = np.mean([s["pieces"] for s in ss if s["pieces"] is not None])
        print(f"mean over {len(ss)} cases, {name}: completeness {comp:.3f}, precision {prec:.3f}, pieces {pcs:.2f}")


if __name__ == "__main__":
    main()
