"""``stoneline draw``: the whole method, from a scan to its 3D lines, its drawing and its report.

A thin caller of :func:`stoneline.app.draw` and :meth:`stoneline.app.Drawing.write`:
the options, the progress bar, the warnings and the summary.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from stoneline.app import DRAW_FILES, Drawing, Settings, check_outdir, draw, draw_files, rendered_views
from stoneline.cli.detect import INPUTS
from stoneline.cli.main import EXIT_OK
from stoneline.cli.progress import stage_progress, tile_progress

__all__ = ["DRAW_FILES", "HELP", "add_arguments", "command", "run_draw"]

HELP = "the whole method: feature points and 3D feature lines"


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
                 draw_files(rendered_views(gparams), edits is not None,
                            gparams is not None and gparams.unroll != "off"))
    run_draw(args.input, args.output, dparams, lparams, args.sample, quiet=args.quiet, gparams=gparams,
             tparams=tparams, edits=edits)
    return EXIT_OK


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
    from stoneline.method.stages import STAGES

    settings = Settings(detect=dparams, lines=lparams, drawing=gparams, tiles=tparams)
    t0 = time.perf_counter()
    if settings.tiles.tiles is not None:
        progress, bar = tile_progress(quiet)
        callbacks = {"on_progress": progress}
    else:
        on_stage, bar = stage_progress([s.name for s in STAGES] + ["drawing", "write"], quiet)
        callbacks = {"on_stage": on_stage}
    with bar:
        drawing = draw(input_path, settings=settings, sample=sample, edits=edits, **callbacks)
    report = drawing.write(outdir, started=t0)
    unknown = drawing.drawn.info.get("edits", {}).get("unknown", 0)
    if unknown and not quiet:
        print(f"stoneline: warning: {unknown} line id(s) in the edits are not lines of this run (made from "
              "another input or with other settings?); they were ignored", file=sys.stderr)
    info = drawing.drawn.info
    if "skipped" in info.get("unroll", {}) and not quiet:
        print(f"stoneline: warning: {input_path.name}: no rollout: {info['unroll']['skipped']}", file=sys.stderr)
    if info["units_guessed"] and not quiet:
        print(f"stoneline: warning: units guessed as {info['units']} from the extent "
              f"{info['extent']:.4g}; give --units mm|cm|m to confirm", file=sys.stderr)
    if not quiet:
        _print_summary(input_path, outdir, drawing, report)
    return report


def _print_summary(input_path: Path, outdir: Path, drawing: Drawing, report: dict) -> None:
    from stoneline.drawing.sheet import scale_text

    c, n_lines, sheet = report["counts"]["points"], report["counts"]["lines"], drawing.sheet
    tiles = drawing.result.detection.info.tiles
    where = "" if tiles is None else f" in {tiles.count} tiles"
    print(f"{input_path.name}: {drawing.result.count} points{where}, ridge {c['ridge']}, valley {c['valley']}, "
          f"boundary {c['boundary']} -> lines: {n_lines['ridge']} ridge, {n_lines['valley']} valley, "
          f"{n_lines['boundary']} boundary; drawing at {scale_text(sheet.scale)} on "
          f"{sheet.width:.0f} x {sheet.height:.0f} mm, {report['seconds']['total']:.2f} s")
    print(f"  wrote {', '.join(report['files'])} to {outdir}")
