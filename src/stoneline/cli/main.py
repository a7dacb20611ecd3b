"""The ``stoneline`` command: its parser, :func:`main`, the exit codes and the error mapping.

Exit codes: 0 ok, 1 internal error, 2 bad usage or parameter, 3 unreadable or
invalid input, 4 not enough memory (the message says what to change).  A
failure prints one line and leaves no output file.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from stoneline import __version__
from stoneline.errors import InvalidInputError, InvalidParameterError, ResourceError, StonelineError

__all__ = ["COMMANDS", "EXIT_INPUT", "EXIT_INTERNAL", "EXIT_MEMORY", "EXIT_OK", "EXIT_USAGE", "build_parser", "main"]

#: The commands, in the order the help lists them; each is the module ``stoneline.cli.<name>``.
COMMANDS = ("detect", "draw", "catalogue", "benchmark", "evaluate", "demo", "studio")

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INPUT, EXIT_MEMORY = 0, 1, 2, 3, 4

#: The exit code of each error, most specific first.
EXIT_CODES = ((InvalidParameterError, EXIT_USAGE), (InvalidInputError, EXIT_INPUT), (ResourceError, EXIT_MEMORY),
              (StonelineError, EXIT_INTERNAL))


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors raise instead of exiting."""

    def error(self, message):  # noqa: D401 - argparse API
        raise InvalidParameterError(message)


def build_parser(commands=None) -> argparse.ArgumentParser:
    """The parser of every command, or with the options of ``commands`` only (the others listed by name).

    Each command module has its ``HELP``, ``add_arguments(parser)`` and
    ``command(args)``; the parameter options (and the imports they need) are
    added only for the commands that will parse, so ``--help`` and
    ``--version`` stay quick.
    """
    p = _Parser(prog="stoneline", description="Archaeological line drawings from 3D scans of sculptures.")
    p.add_argument("--version", action="version", version=f"stoneline {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        module = importlib.import_module(f"stoneline.cli.{name}")
        parser = sub.add_parser(name, help=module.HELP)
        if commands is None or name in commands:
            module.add_arguments(parser)
            parser.set_defaults(func=module.command)
    return p


def _named(argv: list[str]) -> tuple | None:
    """The commands whose options parsing ``argv`` needs: the one it names, none, or all (None) for a wrong name."""
    name = next((a for a in argv if not a.startswith("-")), None)
    if name is None:
        return ()
    return (name,) if name in COMMANDS else None


#: Parameters of the commands that are not fields of a parameter class, by their Python name.
CLI_ONLY = {"sample": "--sample", "edits": "--edits", "output": "-o/--output", "preset": "--preset",
            "truth": "--truth", "root": "--root", "port": "--port",
            "noise": "--noise", "density": "--density", "sweep": "--sweep"}  # stoneline benchmark


def option_of(name: str) -> str | None:
    """The command-line option of the parameter a library message names (``min_length`` -> ``--min-length``)."""
    if name in CLI_ONLY:
        return CLI_ONLY[name]
    from stoneline.app.settings import setting_names

    return "--" + name.replace("_", "-") if name in setting_names() else None


def in_options(exc: StonelineError) -> str:
    """The error's message with the parameters it names (``exc.params``) written as the options the user typed.

    Each name stands for its first whole-word occurrence after the previous name's (the names come in the
    order the message says them; a name given twice is two occurrences), past the ordinary uses of the word
    ``exc.skip`` counts; a word of a path (``/data/tiles/a.las``, ``tiles.las``) is not a parameter.
    """
    text, start = str(exc), 0
    params = tuple(getattr(exc, "params", ()))
    skips = tuple(getattr(exc, "skip", ())) + (0,) * len(params)
    for name, skip in zip(params, skips):
        flag = option_of(name)
        if flag is None:
            continue
        word = re.compile(rf"(?<![\w\-/\\.]){re.escape(name)}(?![\w\-/\\]|\.\w)")
        found = word.search(text, start)
        for _ in range(skip):
            found = None if found is None else word.search(text, found.end())
        if found is not None:
            text = text[:found.start()] + flag + text[found.end():]
            start = found.start() + len(flag)
    return text


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``stoneline ...``; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_named(argv))
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        return args.func(args)
    except SystemExit as e:  # --help / --version
        return int(e.code or 0)
    except StonelineError as e:
        print(f"stoneline: error: {in_options(e)}", file=sys.stderr)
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
