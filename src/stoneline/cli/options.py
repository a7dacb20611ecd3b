"""Command-line options generated from the parameter dataclasses' constraint tables.

Every option of a parameter (name, type, choices, metavar, help and the
default the help shows) comes from its row in the dataclass's
``constraints`` (:mod:`stoneline.constraints`); nothing here repeats a
default or a choice.  The options default to None, so that ``--preset`` gives
the starting values and only the options given override them; the
dataclass then validates the whole set with its own messages.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from stoneline.constraints import defaults, resolve
from stoneline.drawing.params import DrawingParams
from stoneline.errors import InvalidParameterError
from stoneline.method.params import LINE_PRESETS, PRESETS, DetectParams, LineParams
from stoneline.tiling.params import TileParams

__all__ = ["add_detect_options", "add_drawing_options", "add_line_options", "add_memory_option", "add_options",
           "add_tile_options", "detect_params", "drawing_params", "given", "help_text", "line_params", "tile_params"]


def _argparse_type(parse):
    """``parse`` for argparse: its InvalidParameterError becomes argparse's "argument --x: ..." message."""
    if parse in (int, float, None):
        return parse

    def convert(text):
        try:
            return parse(text)
        except InvalidParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = parse.__name__
    return convert


def _dest(spec, field: str) -> str:
    """Where argparse puts ``field``'s option: the option's name (``--pen`` -> ``pen``), as the library names it."""
    return spec.name(field)


def help_text(cls, field: str, presets: dict | None = None) -> str:
    """The help of ``field``'s option: its row's text and the default, and a preset's value where it differs."""
    spec = cls.constraints[field]
    default = defaults(cls)[field]
    extra = [spec.default_text(default)]
    for name, preset in (presets or {}).items():
        value = getattr(preset, field)
        if value != default:
            extra.append(f"--preset {name}: " + spec.default_text(value).removeprefix("default").lstrip(": "))
    return f"{resolve(spec.help)} ({'; '.join(extra)})"


def add_options(group, cls, presets: dict | None = None, fields=None) -> None:
    """Add the options of ``cls``'s constraint table (or of its ``fields``) to argparse ``group``."""
    for field, spec in cls.constraints.items():
        if not spec.cli or (fields is not None and field not in fields):
            continue
        kwargs = {"help": help_text(cls, field, presets).replace("%", "%%"), "default": None}
        if isinstance(defaults(cls)[field], bool):
            kwargs["action"] = "store_true"
        else:
            kwargs["type"] = _argparse_type(spec.argtype)
            if spec.choices is not None:
                kwargs["choices"] = spec.choices
            if spec.metavar is not None:
                kwargs["metavar"] = spec.metavar
        group.add_argument(spec.option(field), dest=_dest(spec, field), **kwargs)


def given(args, cls) -> dict:
    """The fields of ``cls`` whose options were given, as values (option texts parsed by their rows)."""
    out = {}
    for field, spec in cls.constraints.items():
        value = getattr(args, _dest(spec, field), None) if spec.cli else None
        if value is not None:
            out[field] = spec.parse(value) if spec.parse is not None else value
    return out


def add_detect_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("detection")
    g.add_argument("--preset", choices=tuple(PRESETS), default="default",
                   help="starting values: 'paper' = the paper's exact settings")
    add_options(g, DetectParams, PRESETS)
    g.add_argument("--sample", type=int, metavar="N",
                   help="sample N points on a mesh's surface instead of its vertices")


def add_line_options(p: argparse.ArgumentParser) -> None:
    add_options(p.add_argument_group("feature lines"), LineParams, LINE_PRESETS)


def add_drawing_options(p: argparse.ArgumentParser) -> None:
    add_options(p.add_argument_group("drawing"), DrawingParams)


def add_tile_options(p: argparse.ArgumentParser) -> None:
    add_options(p.add_argument_group("large clouds"), TileParams)


def add_memory_option(p: argparse.ArgumentParser) -> None:
    """--max-memory alone (for a command that does not tile)."""
    add_options(p.add_argument_group("large clouds"), TileParams, fields=("max_memory",))


def detect_params(args) -> DetectParams:
    """The :class:`DetectParams` of --preset and the detection options given."""
    return replace(PRESETS[args.preset], **given(args, DetectParams))


def line_params(args) -> LineParams:
    """The :class:`LineParams` of --preset and the line options given."""
    return replace(LINE_PRESETS[args.preset], **given(args, LineParams))


def drawing_params(args) -> DrawingParams:
    """The :class:`DrawingParams` of the drawing options given."""
    return DrawingParams(**given(args, DrawingParams))


def tile_params(args) -> TileParams:
    """The :class:`TileParams` of --tiles, --scheduler, --workers and --max-memory (those the command has)."""
    return TileParams(**given(args, TileParams))
