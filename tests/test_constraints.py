"""The constraint tables of the parameter dataclasses: complete, enforced, and their messages.

Every field of every parameter dataclass has a row; every rule of every row
refuses a value that breaks it, with a message naming the option (or the
field, for one that is not an option); the defaults and the presets pass.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from stoneline.constraints import AnyOf, Interval, Number, OneOf, Param, check, is_whole, show
from stoneline.drawing.params import DrawingParams
from stoneline.errors import InvalidParameterError
from stoneline.method.params import LINE_PRESETS, PRESETS, DetectParams, LineParams, parse_direction
from stoneline.tiling.params import TileParams, parse_memory, parse_tiles

CLASSES = (DetectParams, LineParams, DrawingParams, TileParams)
#: What a field needs beside it to be checked at all (an option that needs --tiles).
BESIDE = {TileParams: {"tiles": "auto"}, DrawingParams: {"up": "z"}}
#: Values that break the rules the generic values below cannot (tests of their own).
BAD = {
    (DetectParams, "toward"): [(0, 0, 0), (0, 0), (math.nan, 0, 1), "q"],
    (LineParams, "absorb"): [1.5, math.inf],
    (DrawingParams, "views"): [(), ("side",), ("front", "front")],
    (DrawingParams, "up"): ["w", "up", 3],
    (DrawingParams, "front"): ["w", "-z", "z"],
    (DrawingParams, "weights"): [(("FILL", 0.3),), (("OUTLINE", 0.0),), (("OUTLINE", math.nan),), "thick"],
    (DrawingParams, "vessel"): ["yes", 1, None],
    (TileParams, "scheduler"): ["localhost", 5],
    (DetectParams, "crop"): [(0, 0, 0, 1, 1), (0, 0, 0, 0, 1, 1), (0, 0, 0, 1, 1, math.nan), "box"],
    **{(DrawingParams, k): ["", "a\nb", "x" * 201, 5] for k in ("title", "object_id", "site", "author", "date")},
    (DrawingParams, "section"): ["sideways", "x=", "w=1", 5],
}


def rows():
    for cls in CLASSES:
        for field, spec in cls.constraints.items():
            yield pytest.param(cls, field, spec, id=f"{cls.__name__}.{field}")


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_field_has_one_row(cls):
    assert list(cls.constraints) and set(cls.constraints) == {f.name for f in dataclasses.fields(cls)}
    assert all(isinstance(spec, Param) for spec in cls.constraints.values())


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_options_are_unique_and_named_after_fields(cls):
    options = [spec.option(f) for f, spec in cls.constraints.items() if spec.cli]
    assert len(set(options)) == len(options)
    for field, spec in cls.constraints.items():
        if spec.cli and spec.flag is None:
            assert spec.option(field) == "--" + field.replace("_", "-")
        if not spec.cli:
            assert spec.option(field) is None and spec.name(field) == field


def test_defaults_and_presets_pass():
    for cls in CLASSES:
        check(cls())
    for preset in (*PRESETS.values(), *LINE_PRESETS.values()):
        check(preset)


def _outside(rule):
    """Values that break ``rule`` (an :class:`Interval`, :class:`OneOf` or :class:`Number`)."""
    if isinstance(rule, Number):
        return ["1", None, True]
    if isinstance(rule, OneOf):
        return ["no-such-choice", 3]
    if isinstance(rule, AnyOf):
        return [v for r in rule.rules for v in _outside(r) if not rule.holds(v, None)]
    if not isinstance(rule, Interval):
        return []  # a rule of its own: its values are in BAD
    from stoneline.constraints import resolve

    lo, hi = resolve(rule.lo), resolve(rule.hi)
    step = 1 if rule.integer else 0.5
    out = ["abc"]
    if lo is not None:
        out.append(lo if rule.closed in ("right", "neither") else lo - step)
    if hi is not None:
        out.append(hi if rule.closed in ("left", "neither") else hi + step)
    out += [1.5, True] if rule.integer else [math.nan, math.inf, -math.inf]
    return [v for v in out if not rule.holds(v, None)]


def _inside(rule):
    """Values at the edges of an :class:`Interval` that it accepts."""
    from stoneline.constraints import resolve

    lo, hi = resolve(rule.lo), resolve(rule.hi)
    out = []
    if lo is not None and rule.closed in ("left", "both"):
        out.append(lo)
    if hi is not None and rule.closed in ("right", "both"):
        out.append(hi)
    return out


@pytest.mark.parametrize("cls, field, spec", list(rows()))
def test_every_rule_is_enforced(cls, field, spec):
    checked = 0
    for bad in BAD.get((cls, field), []):
        with pytest.raises(InvalidParameterError) as info:
            cls(**{**BESIDE.get(cls, {}), field: bad})
        assert str(info.value).startswith(spec.name(field)) and "\n" not in str(info.value), str(info.value)
        checked += 1
    for rule in spec.rules:
        for bad in _outside(rule):
            with pytest.raises(InvalidParameterError) as info:
                cls(**{**BESIDE.get(cls, {}), field: bad})
            message = str(info.value)
            assert message.startswith(spec.name(field) + " ") and "\n" not in message, message
            checked += 1
        if isinstance(rule, Interval):
            for good in _inside(rule):
                check(cls(**{**BESIDE.get(cls, {}), field: good}))
    if spec.none is not None:
        check(cls(**{**BESIDE.get(cls, {}), field: None}))
    # every rule is broken at least once: a generic rule by its values, a rule of its own by BAD
    own = [r for r in spec.rules if not isinstance(r, (Interval, OneOf, Number, AnyOf))
           and type(r).__name__ not in ("Requires", "Excludes")]
    assert not own or (cls, field) in BAD, f"give BAD values for {cls.__name__}.{field}"
    assert checked or not spec.rules


@pytest.mark.parametrize("cls, kwargs, message", [
    (DetectParams, {"toward": (0, 0, 0)}, "toward must be a non-zero direction x,y,z, got (0, 0, 0)"),
    (DetectParams, {"toward": "q"}, "toward must be a non-zero direction x,y,z, got 'q'"),
    (DetectParams, {"max_neighbors": 2}, "max_neighbors must be an integer >= 3, got 2"),
    (DetectParams, {"neighbors": 2}, "neighbors must be an integer >= 3, got 2"),
    (DetectParams, {"radius": "abc"}, "radius must be a positive number, got 'abc'"),
    (DetectParams, {"method": "canny"}, "method must be one of wcp, curvature, ssi, pfr-lsv, std, got 'canny'"),
    (LineParams, {"refine_iterations": 31}, "refine_iterations must be an integer in [1, 30], got 31"),
    (LineParams, {"absorb": 2.0}, "absorb must be in [0, 1] (a multiple of R), got 2.0"),
    (LineParams, {"absorb": -0.1}, "absorb must be a number >= 0, got -0.1"),
    (LineParams, {"tau": "15"}, "tau must be a number, got '15'"),
    (DrawingParams, {"views": ("front", "front")},
     "views must be distinct names of front, back, left, right, top, bottom, got ('front', 'front')"),
    (DrawingParams, {"up": "w"}, "up must be one of x, y, z, -x, -y, -z, got 'w'"),
    (DrawingParams, {"up": "z", "front": "-z"}, "front -z must not be parallel to up z"),
    (DrawingParams, {"units": "km"}, "units must be one of mm, cm, m, got 'km'"),
    (DrawingParams, {"paper": "A5"}, "paper must be one of A4, A3, A2, fit, got 'A5'"),
    (DrawingParams, {"weights": (("FILL", 0.3),)},
     "pen: unknown layer 'FILL'; expected one of outline, ridge, valley, boundary, hidden, shading, contour, section, "
     "annotation"),
    (DrawingParams, {"weights": (("OUTLINE", 6.0),)}, "pen: the outline width must be in (0, 5] mm, got 6.0"),
    (DrawingParams, {"weights": "thick"}, "pen must be (layer, mm) pairs, got 'thick'"),
    (TileParams, {"workers": 2}, "workers needs tiles auto|N"),
    (TileParams, {"scheduler": "inline"}, "scheduler needs tiles auto|N"),
    (TileParams, {"tiles": 2, "scheduler": "tcp://h:1", "workers": 2},
     "workers sizes the local cluster; an existing scheduler has its own workers"),
    (TileParams, {"tiles": "auto", "scheduler": "h:1"},
     "scheduler must be an address like tcp://HOST:PORT (or 'inline'), got 'h:1'"),
    (TileParams, {"tiles": 0}, "tiles must be 'auto' or a whole number >= 1, got 0"),
    (TileParams, {"max_memory": "8G"}, "max_memory must be a size > 0, got '8G'"),
])
def test_messages(cls, kwargs, message):
    with pytest.raises(InvalidParameterError) as info:
        cls(**kwargs)
    assert str(info.value) == message


# (class, an accepted combination, one member changed so that a rule across fields refuses it,
#  the field the refusal names first, and what it says)
COMBINATIONS = [
    (DrawingParams, {"up": "z", "front": "x"}, {"up": "x"}, "front", "must not be parallel to"),
    (DrawingParams, {"up": "-y", "front": "z"}, {"front": "y"}, "front", "must not be parallel to"),
    (DrawingParams, {"views": ("top",), "weights": (("OUTLINE", 5.0), ("hidden".upper(), 0.01))},
     {"weights": (("OUTLINE", 5.0), ("HIDDEN", 0.0))}, "weights", "the hidden width must be in (0, 5] mm"),
    (TileParams, {"tiles": 3, "scheduler": "inline"}, {"tiles": None}, "scheduler", "needs"),
    (TileParams, {"tiles": "auto", "workers": 2, "max_memory": 2**30}, {"tiles": None}, "workers", "needs"),
    (TileParams, {"tiles": "auto", "workers": 2, "max_memory": 2**30}, {"scheduler": "tcp://h:1"}, "workers",
     "sizes the local cluster"),
    (DetectParams, {"toward": (1, 1, 0), "max_neighbors": 3}, {"max_neighbors": 2}, "max_neighbors",
     "must be an integer >= 3, got 2"),
]


@pytest.mark.parametrize("cls, kwargs, change, field, says", COMBINATIONS)
def test_accepted_combinations(cls, kwargs, change, field, says):
    params = cls(**kwargs)
    # accepted as given: every field of the combination is kept, the others keep their defaults
    assert dataclasses.asdict(params) == {f.name: f.default for f in dataclasses.fields(cls)} | kwargs
    check(params)
    # the rules across fields are live: the combination with one member changed is refused
    # (the exact messages are test_messages')
    with pytest.raises(InvalidParameterError) as info:
        cls(**{**kwargs, **change})
    message = str(info.value)
    assert message.startswith(cls.constraints[field].name(field)) and says in message, message


def test_text_parsers():
    assert parse_direction("+z") == (0.0, 0.0, 1.0) and parse_direction("-x") == (-1.0, 0.0, 0.0)
    assert parse_direction("1,2,3") == (1.0, 2.0, 3.0)
    for bad in ("q", "1,2"):
        with pytest.raises(InvalidParameterError, match="expected an axis"):
            parse_direction(bad)
    assert parse_memory("512M") == 512 * 2**20 and parse_memory("1.5GB") == 1.5 * 2**30
    assert parse_tiles("auto") == "auto" and parse_tiles("7") == 7
    with pytest.raises(InvalidParameterError, match="^tiles must be 'auto' or a whole number >= 1, got '1.5'"):
        parse_tiles("1.5")


def test_show_and_default_text():
    assert show(16) == "16" and show(0.03) == "0.03" and show(90.0) == "90" and show(1e-3) == "0.001"
    assert show(("front", "left")) == "front,left" and show(True) == "on" and show("A4") == "A4"
    spec = DetectParams.constraints
    assert spec["radius"].default_text(None) == "default: automatic"
    assert spec["neighbors"].default_text(16) == "default 16"
    assert spec["toward"].default_text((0.0, 0.0, 1.0)) == "default +z"
    assert is_whole(3) and not is_whole(3.0) and not is_whole(True)
