"""stoneline's default detection on the PCEDNet benchmark, next to the published detectors.

The PCEDNet benchmark (Himeur et al., ACM TOG 2021; supplementary data
STORM-IRIT/pcednet-supp, CC BY 3.0) scores every point exactly, with no
distance tolerance: a point is predicted sharp where stoneline labels it
ridge or valley, truly sharp where the file's colour says so (green == 0,
red > 0), and F1 = 2TP / (2TP + FP + FN) over all points of the file.  The
files' normals are ignored; stoneline estimates its own, with its default
settings and nothing tuned per file or per set.

The anchors (``gt/anchors.json``) give, per file, the F1 of the published
detectors computed from their own labelled predictions, their mean F1 on the
other files of the same sets (which we do not have), and the means of the
PCEDNet paper's own result tables.  The bar of a set is the higher of the
best two.

    python benchmarks/pcednet.py [--data ../shared/data] [--preset paper] [--variants] [--ceilings]

Next to each F1 the table gives the score's *ceiling*: the best F1 that one
global threshold on |s| could reach on the file, chosen with the truth in
hand.  It bounds every threshold rule on that score (a local rule such as the
suppression can pass it); ``--ceilings`` gives the ceilings of every score
the method offers, per set.

Reads ../shared/data when it is there (it is not part of the product).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from stoneline.evaluate import truth_from_colors
from stoneline.io import read_cloud
from stoneline.labels import RIDGE, VALLEY
from stoneline.method.params import PRESETS, DetectParams
from stoneline.method.run import detect_points

HERE = Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parent.parent / "shared" / "data"

#: The files of each set (the keys of the anchors' "other_files_of_the_same_sets").
SETS = {
    "abc": ("abc_0134", "abc_7022", "abc_7029", "abc_7033"),
    "abc_noise_0.04": ("abc_noise004_0134", "abc_noise004_7033"),
    "shrec": ("shrec19_01", "shrec19_02", "shrec19_07", "shrec19_15"),
    "default": ("TwoPlane90", "CubeFractal2", "Frac2Guass3Noise"),
}
#: The goals of issue 14 on the other files of each set.
GOALS = {"abc": 0.78, "abc_noise_0.04": 0.40, "shrec": 0.61, "default": 0.77}


def exact_f1(predicted: np.ndarray, truth: np.ndarray) -> tuple[float, float, float]:
    """Precision, recall and F1 = 2TP / (2TP + FP + FN), point by point."""
    tp = int(np.count_nonzero(predicted & truth))
    fp = int(np.count_nonzero(predicted & ~truth))
    fn = int(np.count_nonzero(~predicted & truth))
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    return precision, recall, (2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 1.0)


def threshold_ceiling(score: np.ndarray, truth: np.ndarray) -> float:
    """The best exact F1 of ``|score| > t`` over every threshold t (NaN scores never flagged)."""
    a = np.nan_to_num(np.abs(score), nan=-1.0)
    order = np.argsort(-a, kind="stable")
    a, hit = a[order], truth[order]
    last = np.r_[a[1:] != a[:-1], True] & (a > 0)  # cut only between distinct values, above 0
    tp = np.cumsum(hit)[last]
    flagged = np.flatnonzero(last) + 1
    f1 = 2 * tp / (flagged + truth.sum())  # 2TP / (2TP + FP + FN), FP + FN = flagged + truth - 2TP
    return float(f1.max()) if len(f1) else 0.0


def score_file(path: Path, params: DetectParams) -> dict:
    """Detection on one labelled file: precision, recall, F1, the score's ceiling, the share flagged, seconds."""
    cloud = read_cloud(path)
    truth = truth_from_colors(cloud.colors) > 0
    t = time.perf_counter()
    det = detect_points(cloud.xyz, params)
    seconds = time.perf_counter() - t
    predicted = np.isin(det.labels, (RIDGE, VALLEY))
    p, r, f = exact_f1(predicted, truth)
    return {"points": len(truth), "precision": p, "recall": r, "f1": f, "flagged": float(predicted.mean()),
            "truth": float(truth.mean()), "ceiling": threshold_ceiling(det.score, truth), "seconds": seconds}


def best(scores: dict) -> tuple[str, float]:
    name = max(scores, key=scores.get)
    return name, scores[name]


def table(data: Path, params: DetectParams = DetectParams()) -> tuple[list, list]:
    """Per-file rows and per-set rows (dicts) for the files of ``data / "gt"``."""
    anchors = json.loads((data / "gt" / "anchors.json").read_text())
    files, sets = [], []
    for set_name, names in SETS.items():
        mine = []
        for name in names:
            path = data / "gt" / f"{name}.ply"
            if not path.exists():
                continue
            row = score_file(path, params)
            method, f = best(anchors["files"].get(path.name, {"-": float("nan")}))
            files.append({"set": set_name, "file": name, **row, "best_anchor": method, "best_anchor_f1": f})
            mine.append((row["f1"], row["ceiling"]))
        other = anchors["other_files_of_the_same_sets"][set_name]
        o_method, o_f1 = best(other["mean_F1"])
        tables = anchors["published_tables"]["sets"].get(set_name, {})
        t_key, t_f1 = best({k: v["mean_F1"] for k, v in tables.items()}) if tables else ("-", float("nan"))
        t_method = tables[t_key]["method"] if tables else "-"
        f1s = np.array(mine, dtype=float).reshape(-1, 2)
        sets.append({"set": set_name, "files": len(mine),
                     "stoneline": float(f1s[:, 0].mean()) if mine else float("nan"),
                     "ceiling": float(f1s[:, 1].mean()) if mine else float("nan"),
                     "anchor_mean_here": float(np.mean([best(anchors["files"][f"{n}.ply"])[1] for n in names
                                                        if f"{n}.ply" in anchors["files"]])),
                     "other_files": other["files"], "best_other": f"{o_f1:.3f} ({o_method})",
                     "best_tables": f"{t_f1:.3f} ({t_method})", "bar": max(o_f1, t_f1), "goal": GOALS[set_name]})
    return files, sets


def markdown(files: list, sets: list) -> str:
    out = ["| set | file | points | truth share | flagged | precision | recall | F1 | score's ceiling | "
           "best published on this file |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in files:
        out.append(f"| {r['set']} | {r['file']} | {r['points']} | {r['truth']:.3f} | {r['flagged']:.3f} | "
                   f"{r['precision']:.3f} | {r['recall']:.3f} | **{r['f1']:.3f}** | {r['ceiling']:.3f} | "
                   f"{r['best_anchor_f1']:.3f} ({r['best_anchor']}) |")
    out += ["", "| set | files here | stoneline, mean F1 here | score's ceiling here | "
                "best published per file here, mean | best published on the other files | "
                "best in the paper's tables | goal (other files) |",
            "|---|---|---|---|---|---|---|---|"]
    for s in sets:
        out.append(f"| {s['set']} | {s['files']} | **{s['stoneline']:.3f}** | {s['ceiling']:.3f} | "
                   f"{s['anchor_mean_here']:.3f} | {s['best_other']} ({s['other_files']} files) | "
                   f"{s['best_tables']} | {s['goal']:.2f} |")
    return "\n".join(out)


def variants() -> dict:
    """The settings compared in docs/accuracy.md: each changes one thing of the default."""
    from dataclasses import replace

    d = DetectParams()
    return {
        "default": d,
        "no noise rule (fixed radius)": replace(d, noise_tolerance=None),
        "noise tolerance 0.04": replace(d, noise_tolerance=0.04),
        "noise tolerance 0.025": replace(d, noise_tolerance=0.025),
        "no suppression (nms 0)": replace(d, nms=0.0),
        "nms 0.6": replace(d, nms=0.6),
        "nms 0.7": replace(d, nms=0.7),
        "no contrast floor": replace(d, min_contrast=0.0),
        "min-contrast 3": replace(d, min_contrast=3.0),
        "plain centroid (weights none)": replace(d, weights="none"),
        "12 neighbours": replace(d, neighbors=12),
        "24 neighbours": replace(d, neighbors=24),
        "sigma 1.0": replace(d, sigma=1.0),
        "sigma 2.0": replace(d, sigma=2.0),
        "0.1.0 default (all three off, angle boundary)": replace(d, noise_tolerance=None, nms=0.0, min_contrast=0.0,
                                                                  boundary_test="angle"),
        "80th percentile": replace(d, percentile=80.0),
        "paper weights (Eqs. 6-12, unit-free mu)": replace(d, weights="paper"),
        "--preset paper": PRESETS["paper"],
    }


def variants_table(data: Path) -> str:
    out = ["| setting | " + " | ".join(SETS) + " | mean |", "|---" * (len(SETS) + 2) + "|"]
    for label, params in variants().items():
        _, sets = table(data, params)
        means = [s["stoneline"] for s in sets]
        out.append(f"| {label} | " + " | ".join(f"{m:.3f}" for m in means) + f" | {np.mean(means):.3f} |")
        print(out[-1], flush=True)
    return "\n".join(out)


def ceilings_table(data: Path) -> str:
    """Per set, the mean ceiling of every score the method offers (the default's settings otherwise)."""
    from dataclasses import replace

    from stoneline.method.score import METHODS

    d = DetectParams()
    scores = {"wcp (default)": d, "wcp, plain centroid": replace(d, weights="none")}
    scores.update({m: replace(d, method=m) for m in METHODS if m != "wcp"})
    out = ["| score | " + " | ".join(SETS) + " |", "|---" * (len(SETS) + 1) + "|"]
    for label, params in scores.items():
        files, _ = table(data, params)
        means = [np.mean([r["ceiling"] for r in files if r["set"] == s]) for s in SETS]
        out.append(f"| {label} | " + " | ".join(f"{m:.3f}" for m in means) + " |")
        print(out[-1], flush=True)
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--preset", default="default", help="a detection preset (default or paper)")
    ap.add_argument("--variants", action="store_true", help="per-set means of the settings compared instead")
    ap.add_argument("--ceilings", action="store_true", help="per-set ceilings of every score instead")
    args = ap.parse_args(argv)
    if not (args.data / "gt" / "anchors.json").exists():
        print(f"{args.data / 'gt'}: no anchors.json; the benchmark data (../shared/data) is not here")
        return 1
    if args.variants:
        variants_table(args.data)
        return 0
    if args.ceilings:
        print("| score | " + " | ".join(SETS) + " |\n" + "|---" * (len(SETS) + 1) + "|")
        ceilings_table(args.data)
        return 0
    files, sets = table(args.data, PRESETS[args.preset])
    print(markdown(files, sets))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
