"""The one error hierarchy of stoneline.

The CLI maps these to exit codes: :class:`InvalidParameterError` -> 2,
:class:`InvalidInputError` -> 3, :class:`ResourceError` -> 4.  Messages name the parameter or the file and
say what was expected and what was found, on one line.
"""

from __future__ import annotations


class StonelineError(Exception):
    """Base class of every error stoneline raises on purpose.

    ``params``: the parameters the message names, by the names a Python
    caller passes them (``min_length``, ``pen``), in the order the message
    says them (a name listed twice is said twice, as in "isolate leaves 3
    points (try isolate off)").  The command line prints them as its
    options (``--min-length``, ``--pen``): the library never speaks in flags.

    ``skip``: for each of ``params``, how many times the message uses the
    word as an ordinary word (after the previous parameter, before this
    one): "max_memory ... on 4 workers: ... (or fewer workers)" names
    ``("max_memory", "workers")`` with ``skip=(0, 1)``.  Default: none.
    """

    #: Instances are made by BaseException's ``__new__``: ResourceError's MemoryError base would refuse to
    #: make one when an unpickler asks it to by name (tblib's, which dask.distributed installs, does).
    __new__ = Exception.__new__

    def __init__(self, *args, params: tuple = (), skip: tuple = ()):
        super().__init__(*args)
        self.params = tuple(params)
        self.skip = tuple(skip)


class InvalidInputError(StonelineError, ValueError):
    """An input file (or in-memory cloud) is unreadable, malformed or unusable."""


class InvalidParameterError(StonelineError, ValueError):
    """A parameter value is out of its valid range or of the wrong kind."""


class ResourceError(StonelineError, MemoryError):
    """A run would need more memory than it may use; the message says what to change (e.g. ``--tiles``)."""
