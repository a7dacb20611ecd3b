"""The studio's settings: a JSON object named like the command line's options, to the three parameter sets."""

from __future__ import annotations

from dataclasses import replace

from stoneline.drawing.params import DrawingParams
from stoneline.errors import InvalidParameterError
from stoneline.method.params import DetectParams, LineParams

__all__ = ["SETTINGS", "params_from_options"]

_CLASSES = (DetectParams, LineParams, DrawingParams)


def _names() -> dict:
    """Option name (``--min-length`` -> ``min_length``, ``--pen`` -> ``pen``) -> (class, field, row)."""
    out = {}
    for cls in _CLASSES:
        for field, spec in cls.constraints.items():
            if spec.cli:
                out[spec.option(field).lstrip("-").replace("-", "_")] = (cls, field, spec)
    return out


#: Every setting the studio takes, by option name.
SETTINGS = _names()


def params_from_options(options: dict | None, base: tuple = (DetectParams(), LineParams(), DrawingParams())):
    """(DetectParams, LineParams, DrawingParams) from ``base`` and ``options``.

    Values are what the command line takes (``"1:5"`` for the scale,
    ``"front,left"`` for the views, ``"outline=0.5"`` for the pens) or
    plain JSON numbers, booleans and lists; an unknown name or a bad value
    is an :class:`InvalidParameterError` naming the setting.
    """
    if options is None:
        return base
    if not isinstance(options, dict):
        raise InvalidParameterError("options must be a JSON object of settings")
    changes: dict = {cls: {} for cls in _CLASSES}
    for name, value in options.items():
        if name not in SETTINGS:
            raise InvalidParameterError(f"options: unknown setting {name!r}")
        cls, field, spec = SETTINGS[name]
        if isinstance(value, list):
            value = ",".join(map(str, value))
        if isinstance(value, str):
            try:
                value = spec.parse(value) if spec.parse is not None else \
                    (spec.argtype(value) if spec.argtype not in (None, str) else value)
            except (TypeError, ValueError):
                raise InvalidParameterError(f"options: {name} cannot be {value!r}") from None
        changes[cls][field] = value
    try:
        return tuple(replace(b, **changes[cls]) for cls, b in zip(_CLASSES, base))
    except TypeError as exc:
        raise InvalidParameterError(f"options: {exc}") from None
