"""How a run is split into tiles and where they run."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from stoneline.constraints import (
    AnyOf,
    Excludes,
    Interval,
    OneOf,
    Param,
    Requires,
    Satisfies,
    check,
)
from stoneline.errors import InvalidParameterError

__all__ = ["TileParams", "parse_memory", "parse_tiles"]


def parse_memory(text: str) -> float:
    """Bytes from '8G', '512M', '1.5GB', '2e9' (K, M, G, T are powers of 1024); the text of ``--max-memory``."""
    t = str(text).strip().upper().removesuffix("B").removesuffix("I")
    mult = {"K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}.get(t[-1:], 1)
    try:
        v = float(t[:-1] if mult != 1 else t) * mult
    except ValueError:
        raise InvalidParameterError(f"max_memory: expected a size like 8G or 512M, got {text!r}",
                                    params=("max_memory",)) from None
    if not (np.isfinite(v) and v > 0):
        raise InvalidParameterError(f"max_memory must be > 0, got {text!r}", params=("max_memory",))
    return v


_TILES = AnyOf((OneOf(("auto",)), Interval(1, closed="left", integer=True)), says="'auto' or a whole number >= 1")


def parse_tiles(text: str):
    """``auto`` or a whole number; the text of ``--tiles``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise InvalidParameterError(f"tiles must be {_TILES.expected}, got {text!r}", params=("tiles",)) from None


def _tiles_help() -> str:
    from stoneline.tiling.memory import MAX_TILE_POINTS

    return (f"split the cloud into spatial tiles run as dask tasks; auto: tiles of at most {MAX_TILE_POINTS / 1e6:g}M "
            "points, fitted to --max-memory")


def _an_address(s) -> bool:
    return isinstance(s, str) and "://" in s


@dataclass(frozen=True)
class TileParams:
    """How a run is split and where it runs (``--tiles``, ``--scheduler``, ``--workers``, ``--max-memory``).

    Parameters
    ----------
    tiles : "auto", int or None, default=None
        None: one piece, in this process.  ``"auto"``: tiles of at most
        :data:`MAX_TILE_POINTS` points, fitted to ``max_memory``.  N >= 1:
        N tiles (refused when one would not fit ``max_memory``).
    scheduler : str or None, default=None
        With tiles: None = in this process, one tile after the other with
        every core (or a new dask LocalCluster of ``workers`` processes);
        ``"inline"`` = in this process; ``"tcp://HOST:PORT"`` = an existing
        dask scheduler.
    workers : int or None, default=None
        Worker processes of a new dask LocalCluster; None = no cluster, the
        tiles run in this process.  Measured on 2 cores (docs/performance.md):
        at 2M points this process takes 1.1x the untiled time and a cluster of
        2 takes 2.25x (workers start, import, exchange tasks); at 100M points
        the cluster runs the tile passes 1.4x faster.
    max_memory : float or None, default=None
        Bytes the run may use; None = 80 % of the memory available now.  An
        untiled run that would need more is refused before reading the points.
    """

    tiles: str | int | None = None
    scheduler: str | None = None
    workers: int | None = None
    max_memory: float | None = None

    #: The constraint table: validation, command-line options and help (:mod:`stoneline.constraints`).
    constraints: ClassVar[dict] = {
        "tiles": Param((_TILES,), _tiles_help, none="one piece, in this process", metavar="auto|N",
                       parse=parse_tiles),
        "scheduler": Param((Requires("tiles"), AnyOf((OneOf(("inline",)), Satisfies(_an_address)),
                                                     says="an address like tcp://HOST:PORT (or 'inline')")),
                           "run the tiles on this dask scheduler, or 'inline': one after the other in this process",
                           none="this process, or a local cluster with --workers", metavar="tcp://HOST:PORT"),
        "workers": Param((Requires("tiles"), Interval(1, closed="left", integer=True, says="a whole number >= 1"),
                          Excludes("scheduler",
                                   "sizes the local cluster; an existing scheduler has its own workers")),
                         "worker processes of a local dask cluster",
                         none="no cluster: the tiles run in this process"),
        "max_memory": Param((Interval(0, says="a size > 0"),),
                            "memory the run may use, e.g. 6G; a cloud that needs more is refused before it is read",
                            none="80% of the free memory", metavar="SIZE", parse=parse_memory),
    }

    def __post_init__(self):
        check(self)
