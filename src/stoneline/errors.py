"""The one error hierarchy of stoneline.

The CLI maps these to exit codes: :class:`InvalidParameterError` -> 2,
:class:`InvalidInputError` -> 3, :class:`ResourceError` -> 4.  Messages name the parameter or the file and
say what was expected and what was found, on one line.
"""

from __future__ import annotations


class StonelineError(Exception):
    """Base class of every error stoneline raises on purpose."""


class InvalidInputError(StonelineError, ValueError):
    """An input file (or in-memory cloud) is unreadable, malformed or unusable."""


class InvalidParameterError(StonelineError, ValueError):
    """A parameter value is out of its valid range or of the wrong kind."""


class ResourceError(StonelineError, MemoryError):
    """A run would need more memory than it may use; the message says what to change (e.g. ``--tiles``)."""
