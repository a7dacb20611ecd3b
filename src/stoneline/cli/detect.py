"""``stoneline detect``: label ridge, valley and boundary points; write the labelled PLY."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from stoneline.app import check_output, load, naming, no_glyph_warnings
from stoneline.cli.main import EXIT_OK
from stoneline.cli.progress import stage_progress

__all__ = ["HELP", "add_arguments", "command", "run_detect", "summary"]

HELP = "label ridge, valley and boundary points of a scan"

#: The input formats, for the help.
INPUTS = "scan: ply pcd xyz txt pts csv npy las laz e57 obj stl off"


def add_arguments(d) -> None:
    from stoneline.cli.options import add_detect_options, add_memory_option

    d.description = "Label ridge, valley and boundary points; write a binary PLY in input order."
    d.add_argument("input", type=Path, help=INPUTS)
    d.add_argument("-o", "--output", type=Path, required=True, help="output PLY")
    d.add_argument("-q", "--quiet", action="store_true")
    add_detect_options(d)
    add_memory_option(d)


def command(args) -> int:
    from stoneline.cli.options import detect_params, tile_params

    params = detect_params(args)
    memory = tile_params(args).max_memory
    check_output(args.output, [args.input], ".ply")
    run_detect(args.input, args.output, params, args.sample, quiet=args.quiet, max_memory=memory)
    return EXIT_OK


def summary(name: str, n: int, det, seconds: float) -> str:
    """One line: points, radius, the count of each label, what was dropped or merged, seconds."""
    from stoneline.labels import BOUNDARY, REMOVED, RIDGE, VALLEY

    c = np.bincount(det.labels, minlength=REMOVED + 1)
    extra = f", {det.info.dropped_nonfinite} non-finite dropped" if det.info.dropped_nonfinite else ""
    if c[REMOVED]:
        extra += f", {c[REMOVED]} not the object removed"
    if det.info.merged_duplicates:
        extra += f", {det.info.merged_duplicates} duplicate points merged"
    return (f"{name}: {n} points, radius {det.radius:.6g}, ridge {c[RIDGE]}, valley {c[VALLEY]}, "
            f"boundary {c[BOUNDARY]}{extra}, {seconds:.2f} s")


def run_detect(input_path: Path, output: Path, params, sample: int | None, picture: Path | None = None,
               quiet: bool = False, max_memory: float | None = None):
    """Read, detect, write the labelled PLY (and optionally a PNG); return the detection.

    A cloud that would need more than ``max_memory`` bytes (default: 80 % of
    the free memory) is refused before it is read.
    """
    from stoneline.drawing.preview import plot_labels
    from stoneline.io import atomic_output
    from stoneline.io.features import write_features
    from stoneline.method.run import detect_cloud
    from stoneline.method.stages import DETECT_STAGES

    t0 = time.perf_counter()
    cloud = load(input_path, sample, max_memory, command="detect")
    on_stage, bar = stage_progress([s.name for s in DETECT_STAGES], quiet)
    with bar:
        with naming(input_path):
            det = detect_cloud(cloud, params, on_stage=on_stage)
    write_features(output, cloud, det, input_path)
    if picture is not None:
        with atomic_output(picture) as tmp:
            with no_glyph_warnings():
                plot_labels(cloud.xyz, det.labels, tmp, title=input_path.name)
    seconds = time.perf_counter() - t0
    if not quiet:
        radius = "given" if params.radius else f"automatic, mean {det.info.mean_neighbors:.1f} neighbours"
        print(summary(output.name, len(cloud), det, seconds))
        print(f"  radius {det.radius:.6g} ({radius}), normals: {det.info.orientation}")
    return det
