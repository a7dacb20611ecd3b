"""Command line: parse, build the parameters, call, print, exit code.  Nothing else.

One module per command (:mod:`~stoneline.cli.detect`, :mod:`~stoneline.cli.draw`,
:mod:`~stoneline.cli.evaluate`, :mod:`~stoneline.cli.benchmark`,
:mod:`~stoneline.cli.demo`), each with its ``add_parser`` and ``command``;
:mod:`~stoneline.cli.main` holds the parser, :func:`main`, the exit codes and
the error mapping; :mod:`~stoneline.cli.options` generates the parameter
options from the dataclasses' constraint tables.  What the commands write
lives outside: :mod:`stoneline.report`, :mod:`stoneline.io.features`,
:mod:`stoneline.drawing.png`, :mod:`stoneline.evaluate.benchmark`.

Exit codes: 0 ok, 1 internal error, 2 bad usage or parameter, 3 unreadable or
invalid input, 4 not enough memory (the message says what to change).  A
failure prints one line and leaves no output file.
"""

from __future__ import annotations

from stoneline.cli.benchmark import BENCHMARK_FILES
from stoneline.cli.detect import run_detect
from stoneline.cli.draw import DRAW_FILES, run_draw
from stoneline.cli.main import EXIT_INPUT, EXIT_INTERNAL, EXIT_MEMORY, EXIT_OK, EXIT_USAGE, _entry, build_parser, main
from stoneline.drawing.png import MAX_PNG_PIXELS, png_dpi  # noqa: F401 - tests/test_drawing.py imports them from here

__all__ = ["BENCHMARK_FILES", "DRAW_FILES", "EXIT_INPUT", "EXIT_INTERNAL", "EXIT_MEMORY", "EXIT_OK", "EXIT_USAGE",
           "_entry", "build_parser", "main", "run_detect", "run_draw"]
