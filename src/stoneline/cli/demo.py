"""``stoneline demo``: ``draw`` on the bundled scan of a stone guardian lion."""

from __future__ import annotations

from pathlib import Path

from stoneline.cli.main import EXIT_OK

__all__ = ["HELP", "add_arguments", "command"]

HELP = "run draw on the bundled lion scan"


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
    from stoneline.app import DEMO_UNITS, check_outdir, demo_path, draw_files, rendered_views
    from stoneline.cli.draw import run_draw
    from stoneline.cli.options import detect_params, drawing_params, line_params

    if args.units is None:
        args.units = DEMO_UNITS
    if getattr(args, "shading", None) is None:  # the demo shows every element: isolated, a section, shading
        args.shading = "stipple"
    if getattr(args, "title", None) is None:
        args.title = "Stone guardian lion (stoneline demo scan)"
    dparams, lparams, gparams = detect_params(args), line_params(args), drawing_params(args)
    check_outdir(args.output, [], draw_files(rendered_views(gparams)))
    run_draw(demo_path(), args.output, dparams, lparams, None, quiet=args.quiet, gparams=gparams)
    return EXIT_OK
