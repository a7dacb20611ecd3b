"""The ``stoneline`` command: its parser, :func:`main`, the exit codes and the error mapping.

Exit codes: 0 ok, 1 internal error, 2 bad usage or parameter, 3 unreadable or
invalid input, 4 not enough memory (the message says what to change).  A
failure prints one line and leaves no output file.
"""

from __future__ import annotations

import argparse
import os
import sys

from stoneline import __version__
from stoneline.errors import InvalidInputError, InvalidParameterError, ResourceError, StonelineError

__all__ = ["EXIT_INPUT", "EXIT_INTERNAL", "EXIT_MEMORY", "EXIT_OK", "EXIT_USAGE", "build_parser", "main"]

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INPUT, EXIT_MEMORY = 0, 1, 2, 3, 4

#: The exit code of each error, most specific first.
EXIT_CODES = ((InvalidParameterError, EXIT_USAGE), (InvalidInputError, EXIT_INPUT), (ResourceError, EXIT_MEMORY),
              (StonelineError, EXIT_INTERNAL))


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors raise instead of exiting."""

    def error(self, message):  # noqa: D401 - argparse API
        raise InvalidParameterError(message)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command; each command module adds its own (``add_parser``)."""
    from stoneline.cli import benchmark, demo, detect, draw, evaluate

    p = _Parser(prog="stoneline", description="Archaeological line drawings from 3D scans of sculptures.")
    p.add_argument("--version", action="version", version=f"stoneline {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in (detect, draw, benchmark, evaluate, demo):
        command.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``stoneline ...``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        return args.func(args)
    except SystemExit as e:  # --help / --version
        return int(e.code or 0)
    except StonelineError as e:
        print(f"stoneline: error: {e}", file=sys.stderr)
        return next(code for kind, code in EXIT_CODES if isinstance(e, kind))
    except MemoryError:
        print("stoneline: error: out of memory; give a smaller --max-memory to be told before, or use --tiles auto",
              file=sys.stderr)
        return EXIT_MEMORY
    except KeyboardInterrupt:
        print("stoneline: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # last resort: one line, no traceback
        if os.environ.get("STONELINE_DEBUG"):
            raise
        print(f"stoneline: internal error: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''} "
              "(set STONELINE_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL


def _interrupted(signum, frame):
    raise KeyboardInterrupt


def _entry() -> None:  # console script
    import signal

    # a terminated run cleans up like an interrupted one: no staged or temporary file is left
    signal.signal(signal.SIGTERM, _interrupted)
    sys.exit(main())
