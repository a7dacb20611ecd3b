"""``stoneline draw``: the whole method, from a scan to its 3D lines, its drawing and its report."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stoneline.cli.common import check_outdir, load, naming, no_glyph_warnings
from stoneline.cli.detect import INPUTS
from stoneline.cli.main import EXIT_OK
from stoneline.cli.progress import stage_progress, tile_progress
from stoneline.errors import InvalidParameterError

__all__ = ["DRAW_FILES", "DrawRun", "HELP", "add_arguments", "command", "edited_sheet", "run_draw", "write_outputs"]

HELP = "the whole method: feature points and 3D feature lines"

#: Files ``draw`` writes into its output directory (and only these).
DRAW_FILES = ("features.ply", "lines.ply", "lines.obj", "lines_3d.dxf", "sections.ply", "preview.png",
              "drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "viewer.html", "report.json")


def draw_files(rendered=(), edited: bool = False) -> tuple:
    """The files ``draw`` writes: :data:`DRAW_FILES`, ``render_<view>.png`` for each view ``rendered``, and
    ``edits.json`` when ``edited``."""
    return (DRAW_FILES[:-1] + tuple(f"render_{v}.png" for v in rendered) + (("edits.json",) if edited else ())
            + DRAW_FILES[-1:])


def rendered_views(gparams) -> tuple:
    """The views ``--shading render`` renders (none without it)."""
    return tuple(gparams.views) if gparams is not None and gparams.shading == "render" else ()


def add_arguments(w) -> None:
    from stoneline.cli.options import add_detect_options, add_drawing_options, add_line_options, add_tile_options

    w.description = ("Detect feature points, refine them, grow ridge, valley and boundary lines; "
                     "write " + ", ".join(DRAW_FILES) + " into OUTDIR.")
    w.add_argument("input", type=Path, help=INPUTS)
    w.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output directory")
    w.add_argument("-q", "--quiet", action="store_true")
    w.add_argument("--edits", type=Path, metavar="EDITS_JSON",
                   help="apply an illustrator's corrections (removed lines, changed kinds; stoneline studio writes "
                        "them) to the lines and the drawing; a copy is written as edits.json")
    add_detect_options(w)
    add_line_options(w)
    add_drawing_options(w)
    add_tile_options(w)


def command(args) -> int:
    from stoneline.cli.options import detect_params, drawing_params, line_params, tile_params

    from stoneline.io.edits import read_edits

    dparams, lparams, gparams, tparams = detect_params(args), line_params(args), drawing_params(args), tile_params(args)
    edits = read_edits(args.edits) if args.edits is not None else None
    check_outdir(args.output, [args.input] + ([args.edits] if args.edits is not None else []),
                 draw_files(rendered_views(gparams), edits is not None))
    run_draw(args.input, args.output, dparams, lparams, args.sample, quiet=args.quiet, gparams=gparams,
             tparams=tparams, edits=edits)
    return EXIT_OK


@dataclass
class DrawRun:
    """What the method and the sheet gave, tiled or not: all that the files are written from."""

    result: object  # the method's Result: detection, lines, the drawing's points
    seconds: dict  # read and drawing, then every stage's (see _write)
    sheet: object
    drawing_info: dict
    provenance: dict
    write_features: Callable  # path -> None: the labelled-points PLY
    edits: object = None  # the Edits applied to the lines, or None


def run_draw(input_path: Path, outdir: Path, dparams, lparams, sample: int | None, quiet: bool = False,
             gparams=None, tparams=None, edits=None) -> dict:
    """Read, run the whole method, write the 3D line files, the drawing and the report; return the report.

    The files of :data:`DRAW_FILES` are written together (staged, then
    moved into ``outdir``): a failure leaves ``outdir`` as it was.
    ``tparams`` (:class:`~stoneline.tiling.params.TileParams`) with ``tiles`` set
    runs the method over tiles (:func:`stoneline.tiling.driver.draw_tiled`);
    untiled, a cloud larger than its ``max_memory`` is refused before it
    is read.  ``edits`` (:class:`~stoneline.edits.Edits`) are applied to the
    lines before they are drawn and written, and written as edits.json.
    """
    from stoneline.drawing.params import DrawingParams
    from stoneline.tiling.params import TileParams

    gparams = gparams or DrawingParams()
    tparams = tparams or TileParams()
    t0 = time.perf_counter()
    run = _method(input_path, dparams, lparams, gparams, tparams, sample, quiet, t0, edits)
    report = write_outputs(outdir, input_path, run, t0)
    unknown = run.drawing_info.get("edits", {}).get("unknown", 0)
    if unknown and not quiet:
        print(f"stoneline: warning: {unknown} line id(s) in the edits are not lines of this run (made from "
              "another input or with other settings?); they were ignored", file=sys.stderr)
    if run.drawing_info["units_guessed"] and not quiet:
        print(f"stoneline: warning: units guessed as {run.drawing_info['units']} from the extent "
              f"{run.drawing_info['extent']:.4g}; give --units mm|cm|m to confirm", file=sys.stderr)
    if not quiet:
        _print_summary(input_path, outdir, run, report)
    return report


def _method(input_path, dparams, lparams, gparams, tparams, sample, quiet, t0, edits=None) -> DrawRun:
    """The method, in memory (:func:`stoneline.method.run.draw_cloud`) or over tiles
    (:func:`stoneline.tiling.driver.draw_tiled`), and the sheet."""
    from stoneline.io.features import write_features, write_features_streamed
    from stoneline.method.run import draw_cloud
    from stoneline.method.stages import STAGES
    from stoneline.tiling.driver import draw_tiled

    if tparams.tiles is not None:
        if sample is not None:
            raise InvalidParameterError("--sample cannot be combined with --tiles (it samples the whole mesh in "
                                        "memory)")
        progress, bar = tile_progress(quiet)
        seconds = {"read": 0.0}
        with bar:
            with naming(input_path):
                result = draw_tiled(input_path, dparams, lparams, tparams, on_progress=progress)
            progress("drawing", 0, 1)
            result, sheet = edited_sheet(input_path, result, gparams, seconds, edits)

        def features(path):
            write_features_streamed(path, input_path, result.detection, result.input_xyz)
    else:
        cloud = load(input_path, sample, tparams.max_memory)
        seconds = {"read": time.perf_counter() - t0}
        on_stage, bar = stage_progress([s.name for s in STAGES] + ["drawing", "write"], quiet)
        with bar:
            with naming(input_path):
                result = draw_cloud(cloud, dparams, lparams, on_stage=on_stage)
            on_stage("drawing")
            result, sheet = edited_sheet(input_path, result, gparams, seconds, edits)

        def features(path):
            write_features(path, cloud, result.detection, input_path)
    return DrawRun(result, seconds, *sheet, features, edits)


def edited_sheet(input_path: Path, result, gparams, seconds: dict, edits=None, ids=None):
    """The result with ``edits`` applied to its lines (when given), and its sheet: (result, (sheet, info,
    provenance)), the provenance being the metadata written into every drawing file.

    Strokes name their lines by the ids the unedited lines have (``ids``, when
    the caller has them): a re-typed line keeps its id."""
    from dataclasses import replace

    from stoneline.drawing.make import make_sheet
    from stoneline.edits import apply_edits, line_ids
    from stoneline.report import provenance

    t = time.perf_counter()
    stats = None
    if edits is not None:
        before = result.lines.polylines
        ids = line_ids(before) if ids is None else ids
        lines, ids_kept, unknown = apply_edits(before, edits, ids)
        result = replace(result, lines=replace(result.lines, polylines=lines))
        kinds = {i: pl.kind for i, pl in zip(ids, before)}
        retyped = sum(kinds[i] != pl.kind for i, pl in zip(ids_kept, lines))
        stats = {"removed": len(before) - len(lines), "retyped": retyped, "unknown": len(unknown)}
        ids = ids_kept
    meta = provenance(input_path, result, gparams)
    sheet, info = make_sheet(result.points, result.lines.polylines, gparams, title=input_path.name, metadata=meta,
                             ids=ids)
    if stats is not None:
        info["edits"] = stats
    seconds["drawing"] = time.perf_counter() - t
    return result, (sheet, info, meta)


def write_outputs(outdir: Path, input_path: Path, run: DrawRun, t0: float) -> dict:
    """Write the files of :data:`DRAW_FILES` into ``outdir``, together; return the report."""
    from stoneline.drawing.html import write_viewer
    from stoneline.drawing.png import png_dpi
    from stoneline.drawing.preview import plot_lines
    from stoneline.drawing.render import png_bytes, write_dxf, write_pdf, write_png, write_svg
    from stoneline.io import staged_outputs, write_lines_dxf3d, write_lines_obj, write_lines_ply
    from stoneline.io.edits import write_edits
    from stoneline.report import draw_report, line_comments

    t = time.perf_counter()
    result, sheet = run.result, run.sheet
    points, lines = result.points, result.lines.polylines
    offset = np.asarray(result.offset, dtype=np.float64)
    head = line_comments(input_path)
    files = draw_files([im.name for im in run.sheet.images], run.edits is not None)
    with staged_outputs(outdir, files) as stage, no_glyph_warnings():
        run.write_features(stage / "features.ply")
        write_lines_ply(stage / "lines.ply", lines, offset=offset, comments=head)
        write_lines_obj(stage / "lines.obj", lines, offset=offset, comments=head)
        write_lines_dxf3d(stage / "lines_3d.dxf", lines, offset=offset, comments=head)
        # the section profiles in 3D object coordinates: the same layout, kind 0
        write_lines_ply(stage / "sections.ply", sheet.sections, offset=offset, kinds=(0,),
                        comments=head + ["section profiles (kind 0), in the input's coordinates"])
        plot_lines(points.xyz, lines, stage / "preview.png", title=input_path.name)
        write_svg(sheet, stage / "drawing.svg")
        write_pdf(sheet, stage / "drawing.pdf")
        write_dxf(sheet, stage / "drawing.dxf", show_hidden=True)  # CAD users switch layers themselves
        dpi = png_dpi(sheet.width, sheet.height)
        write_png(sheet, stage / "drawing.png", dpi=dpi)
        run.drawing_info["png_dpi"] = dpi
        write_viewer(stage / "viewer.html", points.xyz, lines, colors=points.colors, title=input_path.name,
                     metadata=run.provenance)
        for im in sheet.images:  # --shading render: each view's render, also on its own
            (stage / f"render_{im.name}.png").write_bytes(png_bytes(im.rgba))
        run.seconds = {**run.seconds, "write": time.perf_counter() - t, **result.detection.info.seconds,
                       **result.lines.info.seconds, "total": time.perf_counter() - t0}
        if run.edits is not None:
            write_edits(stage / "edits.json", run.edits)
        report = draw_report(input_path, result, run.seconds, files, drawing=run.drawing_info)
        (stage / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def _print_summary(input_path: Path, outdir: Path, run: DrawRun, report: dict) -> None:
    from stoneline.drawing.sheet import scale_text

    c, n_lines, sheet = report["counts"]["points"], report["counts"]["lines"], run.sheet
    tiles = run.result.detection.info.tiles
    where = "" if tiles is None else f" in {tiles.count} tiles"
    print(f"{input_path.name}: {run.result.count} points{where}, ridge {c['ridge']}, valley {c['valley']}, "
          f"boundary {c['boundary']} -> lines: {n_lines['ridge']} ridge, {n_lines['valley']} valley, "
          f"{n_lines['boundary']} boundary; drawing at {scale_text(sheet.scale)} on "
          f"{sheet.width:.0f} x {sheet.height:.0f} mm, {run.seconds['total']:.2f} s")
    print(f"  wrote {', '.join(report['files'])} to {outdir}")
