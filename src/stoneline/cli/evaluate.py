"""``stoneline evaluate``: score detected points (precision, recall, F1) or lines (completeness, precision)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from stoneline.cli.main import EXIT_OK
from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.labels import CREASES

__all__ = ["HELP", "add_arguments", "command"]

HELP = "score detected points or lines against a truth"


def add_arguments(e) -> None:
    e.description = ("Points (a 'detect' PLY or draw's features.ply): precision, recall, F1. "
                     "Lines (draw's lines.ply): completeness, precision and pieces per truth curve.")
    e.add_argument("features", type=Path, metavar="RESULT", help="a 'stoneline detect' PLY, or a lines PLY from draw")
    e.add_argument("--truth", type=Path, required=True,
                   help="points: labelled PLY (label property or ground-truth colours) or a mesh with sharp edges; "
                        "lines: a lines PLY or a mesh with sharp edges")
    e.add_argument("--tol", type=float, help="line tolerance in the input's units "
                                             "(default 3 mean spacings, from report.json beside the lines)")
    e.add_argument("--json", action="store_true", help="print the scores as JSON")


def command(args) -> int:
    from stoneline.io.ply import ply_has_edges

    if args.tol is not None and not (np.isfinite(args.tol) and args.tol > 0):
        raise InvalidParameterError(f"--tol must be > 0, got {args.tol!r}")
    if ply_has_edges(args.features):
        return _evaluate_lines(args)
    return _evaluate_points(args)


def _evaluate_points(args) -> int:
    from stoneline.evaluate import crease_scores
    from stoneline.evaluate.truth import load_truth
    from stoneline.io import read_cloud

    feats = read_cloud(args.features)
    if "label" not in feats.fields:
        raise InvalidInputError(f"{args.features.name}: no 'label' property (expected a stoneline detect output)")
    pred = np.asarray(feats.fields["label"]).astype(np.uint8)
    truth = load_truth(args.truth, feats.xyz + feats.offset)
    s = crease_scores(pred, truth)
    if args.json:
        print(json.dumps({k: (None if v is None else float(v)) for k, v in s.items()}))
    else:
        agree = "n/a" if s["kind_agreement"] is None else f"{s['kind_agreement']:.3f}"
        print(f"{args.features.name} vs {args.truth.name}: precision {s['precision']:.3f}, recall {s['recall']:.3f}, "
              f"F1 {s['f1']:.3f}, ridge/valley agreement {agree} ({s['n_pred']} detected, {s['n_true']} true)")
    return EXIT_OK


def _line_tolerance(args) -> float:
    """--tol, or 3 mean point spacings from the report.json ``draw`` wrote beside the lines."""
    if args.tol is not None:  # checked by command
        return float(args.tol)
    report = args.features.parent / "report.json"
    try:
        spacing = float(json.loads(report.read_text())["parameters"]["resolved"]["mean_spacing"])
    except (OSError, ValueError, KeyError, TypeError):
        spacing = float("nan")
    if not (np.isfinite(spacing) and spacing > 0):
        raise InvalidParameterError(
            f"--tol is needed: no readable {report} with the cloud's mean spacing beside {args.features.name}"
        )
    return 3.0 * spacing


def _evaluate_lines(args) -> int:
    from stoneline.evaluate import curve_scores, filter_curves
    from stoneline.evaluate.truth import load_truth_curves
    from stoneline.io import read_lines_ply

    tol = _line_tolerance(args)
    pred = read_lines_ply(args.features)
    truth = load_truth_curves(args.truth)
    try:
        crease = curve_scores(filter_curves(pred, CREASES), filter_curves(truth, CREASES), tol)
        every = curve_scores(pred, truth, tol)
    except InvalidParameterError as exc:
        if "samples needed" in str(exc):
            raise InvalidParameterError(f"--tol {tol:.6g} is too small for these lines: {exc}") from None
        raise
    if args.json:
        print(json.dumps({"tol": tol, "crease": crease, "all": every}))
        return EXIT_OK

    def f(v, spec=".3f"):
        return "n/a" if v is None else format(v, spec)

    print(f"{args.features.name} vs {args.truth.name} (tolerance {tol:.6g}): ridge+valley completeness "
          f"{f(crease['completeness'])}, precision {f(crease['precision'])}, pieces per curve "
          f"{f(crease['pieces'], '.2f')}, ridge/valley agreement {f(crease['kind_agreement'])} "
          f"({crease['n_pred']} lines, {crease['n_truth']} truth curves)")
    for kind, s in every["by_kind"].items():
        print(f"  {kind:<8} completeness {f(s['completeness'])}, precision {f(s['precision'])}, "
              f"pieces {f(s['pieces'], '.2f')} ({s['n_pred']} lines, {s['n_truth']} truth curves)")
    return EXIT_OK
