"""``stoneline demo``: ``draw`` on the bundled scan of a stone guardian lion."""

from __future__ import annotations

from pathlib import Path

from stoneline.cli.main import EXIT_OK

__all__ = ["HELP", "SCAN", "add_arguments", "command"]

HELP = "run draw on the bundled lion scan"

#: The bundled scan (package data) and its unit (NOTICE.md).
SCAN, SCAN_UNITS = "lion_takanawa_94k.ply", "m"


def add_arguments(m) -> None:
    from stoneline.cli.options import add_detect_options, add_drawing_options, add_line_options

    m.description = "Run 'draw' on the bundled scan of a stone guardian lion (94k points)."
    m.add_argument("-o", "--output", type=Path, default=Path("stoneline-demo"), metavar="OUTDIR",
                   help="output directory (default %(default)s)")
    m.add_argument("-q", "--quiet", action="store_true")
    add_detect_options(m)
    add_line_options(m)
    add_drawing_options(m)


def command(args) -> int:
    from importlib.resources import as_file, files

    from stoneline.cli.common import check_outdir
    from stoneline.cli.draw import draw_files, rendered_views, run_draw
    from stoneline.cli.options import detect_params, drawing_params, line_params

    if args.units is None:
        args.units = SCAN_UNITS
    if getattr(args, "shading", None) is None:  # the demo shows every element: isolated, a section, shading
        args.shading = "stipple"
    if getattr(args, "title", None) is None:
        args.title = "Stone guardian lion (stoneline demo scan)"
    dparams, lparams, gparams = detect_params(args), line_params(args), drawing_params(args)
    check_outdir(args.output, [], draw_files(rendered_views(gparams)))
    with as_file(files("stoneline") / "data" / SCAN) as scan:
        run_draw(Path(scan), args.output, dparams, lparams, None, quiet=args.quiet, gparams=gparams)
    return EXIT_OK
