"""Constraint tables of the parameter dataclasses (scikit-learn's ``_parameter_constraints`` idea).

Each parameter dataclass (:class:`~stoneline.method.params.DetectParams`,
:class:`~stoneline.method.params.LineParams`,
:class:`~stoneline.drawing.params.DrawingParams`,
:class:`~stoneline.tiling.params.TileParams`) declares once, in a class-level
table ``constraints``, each field's :class:`Param`: its rules, its
command-line option and its help.  From that one table come

1. the validation: ``__post_init__`` calls :func:`check`, which walks the
   table in order and raises :class:`~stoneline.errors.InvalidParameterError`
   for the first rule a value breaks, "NAME must be EXPECTED, got VALUE"
   (NAME is the option, or the field for one that is not an option);
2. the command-line options (:mod:`stoneline.cli.options`): name, type,
   choices, metavar;
3. the help, whose default is read from the dataclass field and written by
   :meth:`Param.default_text`, never typed by hand.

A field whose ``none`` is set may be None (it then skips its rules); ``none``
says what None means, for the help.  Values that other modules define
(the score methods, the view names, the iteration cap) are given as
zero-argument callables, read when needed, so that importing a table imports
nothing heavy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from stoneline.errors import InvalidParameterError

#: What counts as a number (bools included, as ``isinstance`` sees them; :class:`Number` refuses them).
NUMBER = (int, float, np.integer, np.floating)


def is_whole(value) -> bool:
    """Whether ``value`` is an integer (Python or numpy), and not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def resolve(value):
    """``value``, or what it returns when it is a zero-argument callable (a value defined elsewhere)."""
    return value() if callable(value) else value


def show(value) -> str:
    """A default as the help writes it: 16, 0.03, robust, front,left, on/off."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, NUMBER):
        return format(value, "g")
    if isinstance(value, tuple):
        return ",".join(show(v) for v in value)
    return str(value)


class Rule:
    """A condition on one field's value.

    ``expected`` completes the message "NAME must be EXPECTED, got VALUE";
    a rule with another message overrides :meth:`message`.
    """

    says: Any = ""

    @property
    def expected(self) -> str:
        return resolve(self.says)

    def holds(self, value, params) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def message(self, name: str, value, params) -> str:
        return f"{name} must be {self.expected}, got {value!r}"

    def names(self, params) -> tuple:
        """The other parameters the message names (the CLI prints them as options)."""
        return ()


@dataclass(frozen=True)
class Interval(Rule):
    """A finite number (or integer) between ``lo`` and ``hi``; ``closed``: which ends belong."""

    lo: Any = None
    hi: Any = None
    closed: str = "neither"  # "left", "right", "both" or "neither"
    integer: bool = False
    unit: str = ""
    says: Any = None

    def holds(self, value, params) -> bool:
        if not (is_whole(value) if self.integer else isinstance(value, NUMBER)) or not np.isfinite(value):
            return False
        lo, hi = resolve(self.lo), resolve(self.hi)
        left, right = self.closed in ("left", "both"), self.closed in ("right", "both")
        if lo is not None and not (value >= lo if left else value > lo):
            return False
        return hi is None or bool(value <= hi if right else value < hi)

    @property
    def expected(self) -> str:
        if self.says is not None:
            return resolve(self.says)
        lo, hi = resolve(self.lo), resolve(self.hi)
        kind = "an integer" if self.integer else "a number"
        if hi is None:
            return f"{kind} {'>=' if self.closed in ('left', 'both') else '>'} {show(lo)}"
        text = (f"{'[' if self.closed in ('left', 'both') else '('}{show(lo)}, "
                f"{show(hi)}{']' if self.closed in ('right', 'both') else ')'}")
        text = f"{kind} in {text}" if self.integer else f"in {text}"
        return f"{text} {self.unit}" if self.unit else text


@dataclass(frozen=True)
class OneOf(Rule):
    """One of ``options`` (a tuple, or a callable returning it); the command line offers them as choices."""

    options: Any = ()
    says: Any = None

    @property
    def choices(self) -> tuple:
        return tuple(resolve(self.options))

    def holds(self, value, params) -> bool:
        try:
            return value in self.choices
        except (TypeError, ValueError):  # e.g. an array
            return False

    @property
    def expected(self) -> str:
        return resolve(self.says) if self.says is not None else "one of " + ", ".join(self.choices)


@dataclass(frozen=True)
class Satisfies(Rule):
    """``test(value)`` is true (an exception counts as false)."""

    test: Callable = bool
    says: Any = ""

    def holds(self, value, params) -> bool:
        try:
            return bool(self.test(value))
        except (TypeError, ValueError, ArithmeticError):
            return False


@dataclass(frozen=True)
class Number(Rule):
    """A real number, not a bool (a string or None is refused here, before any range)."""

    says: Any = "a number"

    def holds(self, value, params) -> bool:
        return isinstance(value, NUMBER) and not isinstance(value, bool)


@dataclass(frozen=True)
class AnyOf(Rule):
    """At least one of ``rules`` holds."""

    rules: tuple = ()
    says: Any = ""

    def holds(self, value, params) -> bool:
        return any(r.holds(value, params) for r in self.rules)


@dataclass(frozen=True)
class Requires(Rule):
    """This field may be given only with ``field`` given too: "NAME needs OPTION METAVAR"."""

    field: str = ""

    def holds(self, value, params) -> bool:
        return getattr(params, self.field) is not None

    def message(self, name: str, value, params) -> str:
        other = type(params).constraints[self.field]
        return f"{name} needs {other.name(self.field)} {other.metavar}"

    def names(self, params) -> tuple:
        return (type(params).constraints[self.field].name(self.field),)


@dataclass(frozen=True)
class Excludes(Rule):
    """This field may not be given with ``field``: "NAME SAYS"."""

    field: str = ""
    says: Any = ""

    def holds(self, value, params) -> bool:
        return getattr(params, self.field) is None

    def message(self, name: str, value, params) -> str:
        return f"{name} {self.expected}"

    def names(self, params) -> tuple:
        return (type(params).constraints[self.field].name(self.field),)


@dataclass(frozen=True)
class Param:
    """One row of a constraint table: a field's rules, its option and its help.

    Parameters
    ----------
    rules : tuple of Rule, default=()
        Checked in order; the first that fails is the error.
    help : str, default=""
        What the option does, without its default (the help adds it).
    none : str or None, default=None
        None is allowed and means this (e.g. "automatic"); None otherwise
        (None is then checked by the rules like any value).
    cli : bool, default=True
        Whether the field is a command-line option.
    flag : str or None, default=None
        The option's name when it is not ``--`` + the field with dashes.
    type : callable or None, default=None
        Argparse type; None = int for an integer interval, float for a
        number, str otherwise.
    parse : callable or None, default=None
        Text -> value after argparse (its errors name the option), when the
        option's text is not the field's value (``--scale 1:5``).
    metavar : str or None, default=None
    display : callable or None, default=None
        Default -> help text when :func:`show` does not say it well.
    """

    rules: tuple = ()
    help: Any = ""
    none: str | None = None
    cli: bool = True
    flag: str | None = None
    type: Callable | None = None
    parse: Callable | None = None
    metavar: str | None = None
    display: Callable | None = None

    def option(self, field: str) -> str | None:
        """The command-line option of ``field`` (None when it is not one)."""
        if not self.cli:
            return None
        return self.flag or "--" + field.replace("_", "-")

    def name(self, field: str) -> str:
        """How messages name ``field``: the name a Python caller passes it by (the option without its
        dashes, ``--pen`` -> ``pen``), or the field itself when it is not an option."""
        option = self.option(field)
        return field if option is None else option.lstrip("-").replace("-", "_")

    def validate(self, field: str, value, params) -> None:
        if value is None and self.none is not None:
            return
        for rule in self.rules:
            if not rule.holds(value, params):
                raise InvalidParameterError(rule.message(self.name(field), value, params),
                                            params=(self.name(field),) + rule.names(params))

    @property
    def choices(self) -> tuple | None:
        """The values the option offers, from a leading :class:`OneOf` rule (None: any)."""
        if self.rules and isinstance(self.rules[0], OneOf) and self.parse is None:
            return self.rules[0].choices
        return None

    @property
    def argtype(self) -> Callable | None:
        """The argparse type of the option."""
        if self.type is not None or self.parse is not None or self.choices is not None:
            return self.type
        if any(isinstance(r, Interval) and r.integer for r in self.rules):
            return int
        if any(isinstance(r, (Interval, Number)) for r in self.rules):
            return float
        return None

    def default_text(self, default) -> str:
        """The default as the help says it: "default 16", "default: automatic"."""
        if default is None:
            return f"default: {self.none}"
        return f"default {self.display(default) if self.display else show(default)}"


def check(params) -> None:
    """Validate dataclass ``params`` against its class's ``constraints`` (first failure raises)."""
    for field, spec in type(params).constraints.items():
        spec.validate(field, getattr(params, field), params)


def defaults(cls) -> dict:
    """Field name -> default of dataclass ``cls``."""
    return {f.name: f.default for f in dataclasses.fields(cls)}
