"""Command line: parse, build the parameters, call, print, exit code.  Nothing else.

One module per command (:mod:`~stoneline.cli.detect`, :mod:`~stoneline.cli.draw`,
:mod:`~stoneline.cli.evaluate`, :mod:`~stoneline.cli.benchmark`,
:mod:`~stoneline.cli.demo`), each with its ``HELP``, ``add_arguments`` and ``command``;
:mod:`~stoneline.cli.main` holds the parser, :func:`main`, the exit codes and
the error mapping; :mod:`~stoneline.cli.options` generates the parameter
options from the dataclasses' constraint tables.  What the commands run and
write lives below, in the application layer (:mod:`stoneline.app`: draw,
detect, the output checks, the demo scan) and what it calls.

Exit codes: 0 ok, 1 internal error, 2 bad usage or parameter, 3 unreadable or
invalid input, 4 not enough memory (the message says what to change).  A
failure prints one line and leaves no output file.
"""

from __future__ import annotations

import importlib

from stoneline.cli.main import EXIT_INPUT, EXIT_INTERNAL, EXIT_MEMORY, EXIT_OK, EXIT_USAGE, _entry, build_parser, main

__all__ = ["BENCHMARK_FILES", "DRAW_FILES", "EXIT_INPUT", "EXIT_INTERNAL", "EXIT_MEMORY", "EXIT_OK", "EXIT_USAGE",
           "_entry", "build_parser", "main", "run_detect", "run_draw"]

#: Names importable from here, from the module that defines them (read on first use: ``stoneline --help``
#: imports no method code).  MAX_PNG_PIXELS and png_dpi: tests/drawing/test_drawing.py imports them from here.
_FROM = {"BENCHMARK_FILES": "stoneline.evaluate.benchmark", "DRAW_FILES": "stoneline.app",
         "run_draw": "stoneline.cli.draw", "run_detect": "stoneline.cli.detect",
         "MAX_PNG_PIXELS": "stoneline.drawing.png", "png_dpi": "stoneline.drawing.png"}


def __getattr__(name: str):
    if name in _FROM:
        return getattr(importlib.import_module(_FROM[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
