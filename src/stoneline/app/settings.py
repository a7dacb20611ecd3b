"""A run's parameters: :class:`Settings` (four parameter sets) from options named as draw's."""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

from stoneline.errors import InvalidParameterError

# ------------------------------------------------------------------ settings


def _parts() -> tuple:
    """(part of :class:`Settings`, its parameter class), in order."""
    from stoneline.drawing.params import DrawingParams
    from stoneline.method.params import DetectParams, LineParams
    from stoneline.tiling.params import TileParams

    return (("detect", DetectParams), ("lines", LineParams), ("drawing", DrawingParams), ("tiles", TileParams))


@dataclass(frozen=True)
class Settings:
    """The four parameter sets of a run: detection, lines, drawing, tiles (each validates itself)."""

    detect: object = None  # DetectParams
    lines: object = None  # LineParams
    drawing: object = None  # DrawingParams
    tiles: object = None  # TileParams

    def __post_init__(self):
        for name, cls in _parts():
            if getattr(self, name) is None:
                object.__setattr__(self, name, cls())

    @classmethod
    def preset(cls, name: str = "default") -> Settings:
        """The starting values of ``preset`` (``"default"`` or ``"paper"``, the paper's exact method)."""
        from stoneline.method.params import LINE_PRESETS, PRESETS

        if name not in PRESETS:
            raise InvalidParameterError(f"preset must be one of {', '.join(map(repr, PRESETS))}, got {name!r}")
        return cls(detect=PRESETS[name], lines=LINE_PRESETS[name])


@functools.cache
def setting_names() -> dict:
    """Every option :func:`~stoneline.app.draw`, :func:`~stoneline.app.detect` and the studio take, by name.

    Option name (``--min-length`` -> ``min_length``, ``--pen`` -> ``pen``) -> (part of :class:`Settings`,
    field, constraint row).
    """
    return {spec.name(name): (part, name, spec) for part, cls in _parts()
            for name, spec in cls.constraints.items() if spec.cli}




def settings_from(options: dict | None = None, base: Settings | None = None, *, parts=None) -> Settings:
    """:class:`Settings` from ``base`` (default: ``options["preset"]``, else the defaults) and ``options``.

    Values are what the command line takes (``"1:5"`` for the scale,
    ``"front,left"`` for the views, ``"outline=0.5"`` for the pens) or
    plain numbers, booleans and lists.  ``parts``, when given, are the parts
    of the settings the caller takes (the studio does not tile).

    Raises
    ------
    InvalidParameterError
        An unknown name, a bad value (naming the option) or an inconsistent set.

    Examples
    --------
    >>> from stoneline.app import settings_from
    >>> s = settings_from({"preset": "paper", "scale": "1:5", "views": ["front", "left"]})
    >>> s.detect.percentile, s.drawing.scale, s.drawing.views
    (80.0, 5.0, ('front', 'left'))
    >>> settings_from({"scale": "five"})
    Traceback (most recent call last):
        ...
    stoneline.errors.InvalidParameterError: options: scale cannot be 'five'
    """
    if options is None:
        options = {}
    if not isinstance(options, dict):
        raise InvalidParameterError("options must be a mapping of setting names to values")
    options = dict(options)
    preset = options.pop("preset", None)
    if base is None:
        base = Settings.preset("default" if preset is None else preset)
    elif preset is not None:
        raise InvalidParameterError("options: preset is only a starting point; it cannot change given settings")
    changes: dict = {"detect": {}, "lines": {}, "drawing": {}, "tiles": {}}
    names = setting_names()
    for name, value in options.items():
        if name not in names or (parts is not None and names[name][0] not in parts):
            raise InvalidParameterError(f"options: unknown setting {name!r}")
        part, fname, spec = names[name]
        if isinstance(value, (list, tuple)):
            value = ",".join(map(str, value))
        if isinstance(value, str):
            try:
                value = spec.parse(value) if spec.parse is not None else \
                    (spec.argtype(value) if spec.argtype not in (None, str) else value)
            except (TypeError, ValueError):
                raise InvalidParameterError(f"options: {name} cannot be {value!r}") from None
        changes[part][fname] = value
    try:
        return Settings(**{part: replace(getattr(base, part), **changes[part]) for part in changes})
    except TypeError as exc:
        raise InvalidParameterError(f"options: {exc}") from None
