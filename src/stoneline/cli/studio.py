"""``stoneline studio``: a local web app to review, correct and export a drawing."""

from __future__ import annotations

from pathlib import Path

from stoneline.cli.main import EXIT_OK
from stoneline.errors import InvalidParameterError

__all__ = ["HELP", "add_arguments", "command"]

HELP = "review, correct and export a drawing in the browser"


def add_arguments(w) -> None:
    w.description = ("Start a local web app: open a scan under --root (or the demo), tune the settings, delete or "
                     "re-type lines, export the drawing. It serves files under --root only.")
    w.add_argument("file", nargs="?", help="a scan under --root to open at once")
    w.add_argument("--root", type=Path, default=Path("."), help="the folder it reads and exports in (default: .)")
    w.add_argument("--port", type=int, default=8765, help="port (default 8765)")
    w.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    w.add_argument("--no-browser", action="store_true", help="do not open a browser")


def command(args) -> int:
    from stoneline.studio.server import serve

    if not 0 < args.port < 65536:
        raise InvalidParameterError(f"--port must be 1-65535, got {args.port}")
    if not args.root.is_dir():
        raise InvalidParameterError(f"--root {args.root}: not a directory")
    if args.file is not None:  # a path as given (from here), or already relative to the root
        here, root = Path(args.file).resolve(), args.root.resolve()
        if here.is_file() and here.is_relative_to(root):
            args.file = here.relative_to(root).as_posix()
        elif not (root / args.file).resolve().is_file():
            raise InvalidParameterError(f"{args.file}: no such file under --root {args.root}")
    serve(args.root, file=args.file, host=args.host, port=args.port, open_browser=not args.no_browser)
    return EXIT_OK
