"""Score the detection on a generated set (``benchmarks/generate.py``): per family and noise level.

    python benchmarks/generated.py DIR [--split tune|check] [--preset default|paper] [--json rows.json]
                                       [--lines] [--band] [--only TEXT] [--every K]

Per file: the exact per-point crease F1 (ridge or valley against the truth
band, the PCEDNet benchmark's metric; clutter points count as flagged when
labelled), the share of points flagged, the share of the object's
estimated normals facing outward (dot with the exact normal > 0), the
precision of the boundary labels (within 2.5 spacings of the patch's real
border; not scored on one-sided scans, whose cut the generator does not
record), the share of clutter removed and of the object removed.  With
``--lines`` (always on the smooth family) the lines are grown too and
counted (all of them, and those on the object (most of their vertices
nearest an object point; lines on clutter left in are isolation's
failure, which the clutter column counts), and scored against the truth
points: the share of truth points within 2 spacings of a line (line
recall) and of line length within 2 spacings of a truth point (line
precision).

The table gives, per family and noise level, the mean and the worst F1
over the files that have truth, the boundary labels' precision over all
their labels, and the other figures' means; the last rows the families'
variants, worst first.  ``--rows FILE`` prints the table of rows written
by ``--json`` instead of running.  ``--split check`` is for reporting only: rules are
chosen on ``tune``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from generate import load
from pcednet import exact_f1  # the PCEDNet benchmark's metric: precision, recall, F1

from stoneline.labels import BOUNDARY, REMOVED, RIDGE, VALLEY
from stoneline.method.params import PRESETS
from stoneline.method.run import detect_points, lines_from_detection

#: A boundary label is right within this many spacings of the patch's border (the band, plus the detector's own).
BORDER_TOLERANCE = 2.5


def score(path: Path, params, lines: bool = False) -> dict:
    a, meta = load(path)
    t = time.perf_counter()
    det = detect_points(a["xyz"], params)
    seconds = time.perf_counter() - t
    truth = a["truth"] > 0
    pred = np.isin(det.labels, (RIDGE, VALLEY))
    obj = ~a["clutter"]
    est = det.normals[obj]
    ok = np.isfinite(est[:, 0]) & np.isfinite(a["normals"][obj][:, 0])
    outward = float(np.mean(np.einsum("ij,ij->i", est[ok], a["normals"][obj][ok]) > 0)) if ok.any() else float("nan")
    bnd = det.labels == BOUNDARY
    row = {"file": path.name, "family": meta["family"], "variant": meta["variant"], "noise": meta["noise"],
           "uneven": meta["uneven"], "one_sided": meta["one_sided"], "clutter": meta["clutter"],
           "points": len(truth), "truth_share": float(truth.mean()), "flagged": float(pred[obj].mean()),
           "f1": exact_f1(pred, truth)[2] if truth.any() else float("nan"),
           "kind_accuracy": float(np.mean(det.labels[pred & truth] == a["truth"][pred & truth]))
           if (pred & truth).any() else float("nan"),
           "outward": outward, "boundary": int(bnd.sum()),
           # a one-sided scan's cut is a real border the generator does not record: not scored
           "boundary_precision": float(np.mean(a["border_dist"][bnd] <= BORDER_TOLERANCE))
           if bnd.any() and not meta["one_sided"] else float("nan"),
           "clutter_removed": float(np.mean(det.labels[a["clutter"]] == REMOVED)) if (~obj).any() else float("nan"),
           "object_removed": float(np.mean(det.labels[obj] == REMOVED)),
           "seconds": seconds, "decisions": det.info.decisions}
    if lines or meta["family"] == "smooth":
        used = det.labels != REMOVED
        xyz = a["xyz"][used]
        spacing = float(meta["spacing"])
        band = (det.band if det.band is not None else det.labels)[used]
        lns = [pl for pl in lines_from_detection(xyz, band, det.radius, spacing).polylines
               if pl.kind in (RIDGE, VALLEY)]
        row["lines"] = len(lns)
        # a line is the object's when most of its vertices lie nearest an object point (the rest are on
        # clutter isolation kept, which the clutter column already counts)
        row.update(line_scores(lns, a["xyz"][truth], spacing))
        if lns:
            _, j = cKDTree(xyz).query(np.concatenate([pl.points for pl in lns]))
            on_obj = obj[used][j]
            cut = np.cumsum([len(pl.points) for pl in lns])[:-1]
            row["object_lines"] = int(sum(v.mean() > 0.5 for v in np.split(on_obj, cut)))
        else:
            row["object_lines"] = 0
    return row


#: A line and a truth point match within this many spacings (the truth band plus the detector's own).
LINE_TOLERANCE = 2.0


def line_scores(lines: list, truth_xyz: np.ndarray, spacing: float) -> dict:
    """The lines against the truth points: the share of truth points near a line, of line length near truth.

    The lines are resampled every half spacing; NaN where there is no truth (or no line, for the precision).
    """
    tol = LINE_TOLERANCE * spacing
    samples = []
    for pl in lines:
        p = pl.points
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        t = np.r_[0.0, np.cumsum(seg)]
        at = np.arange(0.0, t[-1] + 1e-12, 0.5 * spacing)
        samples.append(np.c_[[np.interp(at, t, p[:, k]) for k in range(3)]].T)
    if not len(truth_xyz):
        return {"line_recall": float("nan"), "line_precision": float("nan")}
    if not samples:
        return {"line_recall": 0.0, "line_precision": float("nan")}
    pts = np.concatenate(samples)
    d_truth, _ = cKDTree(pts).query(truth_xyz, distance_upper_bound=tol)
    d_line, _ = cKDTree(truth_xyz).query(pts, distance_upper_bound=tol)
    return {"line_recall": float(np.mean(np.isfinite(d_truth))), "line_precision": float(np.mean(np.isfinite(d_line)))}


def _mean(v):
    v = [x for x in v if x is not None and np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def _min(v):
    v = [x for x in v if x is not None and np.isfinite(x)]
    return float(np.min(v)) if v else float("nan")


def _pooled(rows: list) -> float:
    """The boundary labels' precision over all the rows' labels (files without a score left out)."""
    scored = [r for r in rows if np.isfinite(r["boundary_precision"]) and not r["one_sided"]]
    total = sum(r["boundary"] for r in scored)
    return sum(r["boundary_precision"] * r["boundary"] for r in scored) / total if total else float("nan")


def table(rows: list) -> str:
    groups = defaultdict(list)
    for r in rows:
        groups[(r["family"], r["noise"])].append(r)
        groups[(r["family"], "all")].append(r)
        groups[("all", r["noise"])].append(r)
        groups[("all", "all")].append(r)
    out = ["| family | noise | files | F1 mean | F1 worst | flagged (smooth) | lines (smooth, max) "
           "| on the object (max) | line recall | line precision | outward | "
           "boundary precision | clutter removed | object removed |", "|---" * 14 + "|"]
    fams = sorted({r["family"] for r in rows}) + ["all"]
    for f in fams:
        for nz in sorted({r["noise"] for r in rows}) + ["all"]:
            g = groups.get((f, nz))
            if not g:
                continue
            smooth = [r for r in g if r["family"] == "smooth"]
            out.append(f"| {f} | {nz} | {len(g)} | {_mean([r['f1'] for r in g]):.3f} "
                       f"| {_min([r['f1'] for r in g]):.3f} | "
                       f"{_mean([r['flagged'] for r in smooth]):.4f} | "
                       f"{max([r.get('lines', 0) for r in smooth], default=0)} | "
                       f"{max([r.get('object_lines', r.get('lines', 0)) for r in smooth], default=0)} | "
                       f"{_mean([r.get('line_recall') for r in g]):.3f} "
                       f"| {_mean([r.get('line_precision') for r in g]):.3f} | "
                       f"{_mean([r['outward'] for r in g]):.4f} | {_pooled(g):.3f} | "
                       f"{_mean([r['clutter_removed'] for r in g]):.3f} "
                       f"| {_mean([r['object_removed'] for r in g]):.4f} |")
    by_variant = defaultdict(list)
    for r in rows:
        if np.isfinite(r["f1"]):
            by_variant[f"{r['family']} {r['variant']}"].append(r["f1"])
    if by_variant:
        worst = sorted(by_variant.items(), key=lambda kv: np.mean(kv[1]))
        out += ["", "| family variant | files | F1 mean | F1 worst |", "|---|---|---|---|"]
        out += [f"| {k} | {len(v)} | {np.mean(v):.3f} | {np.min(v):.3f} |" for k, v in worst]
    return "\n".join(out)


def band_stats(files: list) -> str:
    """The PCEDNet files' band measure on the clean generated files: truth points' distance to a non-truth point."""
    med, top = [], []
    for path in files:
        a, meta = load(path)
        if meta["noise"] or meta["uneven"] or meta["family"] != "cad":
            continue
        t = a["truth"] > 0
        if t.sum() < 10:
            continue
        d, _ = cKDTree(a["xyz"][~t]).query(a["xyz"][t])
        med.append(np.median(d) / meta["spacing"])
        top.append(np.max(d) / meta["spacing"])
    return (f"clean CAD files: {len(med)}; median {np.median(med):.2f}, "
            f"max (median over files) {np.median(top):.2f} spacings")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("--split", default="tune", choices=("tune", "check"))
    ap.add_argument("--preset", default="default", choices=tuple(PRESETS))
    ap.add_argument("--json", type=Path, help="write the per-file rows here")
    ap.add_argument("--lines", action="store_true", help="grow and count the lines on every family")
    ap.add_argument("--band", action="store_true", help="the truth band's measure instead")
    ap.add_argument("--only", default="", help="only files whose name contains this")
    ap.add_argument("--every", type=int, default=1, help="every K-th file only (the sweeps' sample)")
    ap.add_argument("--rows", type=Path, help="print the table of these rows (from --json) instead")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a detection parameter of the preset (a sweep), e.g. --set sigma=2")
    args = ap.parse_args(argv)
    if args.rows:
        print(table(json.loads(args.rows.read_text())))
        return 0
    files = sorted((args.data / args.split).glob("*.npz"))
    files = [f for f in files if args.only in f.name][::max(args.every, 1)]
    if not files:
        print(f"{args.data / args.split}: no generated files (python benchmarks/generate.py --out {args.data})",
              file=sys.stderr)
        return 1
    if args.band:
        print(band_stats(files))
        return 0
    params = PRESETS[args.preset]
    for item in args.set:
        name, _, value = item.partition("=")
        spec = type(params).constraints.get(name)
        if spec is None:
            ap.error(f"--set {item}: no detection parameter {name!r}")
        # the option's own conversion (the constraint table's): a field whose default is None still parses
        value = (spec.argtype or str)(value)
        params = dataclasses.replace(params, **{name: spec.parse(value) if spec.parse else value})
    rows = []
    for k, f in enumerate(files):
        rows.append(score(f, params, args.lines))
        if (k + 1) % 50 == 0:
            print(f"{k + 1}/{len(files)}", file=sys.stderr, flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=float))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
