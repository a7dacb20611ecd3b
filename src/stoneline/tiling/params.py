"""How a run is split into tiles and where they run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidParameterError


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
        With tiles: None = a new dask LocalCluster, ``"inline"`` = one tile
        after the other in this process, ``"tcp://HOST:PORT"`` = an existing
        dask scheduler.
    workers : int or None, default=None
        Workers of the LocalCluster (default: the cores, at most 4).
    max_memory : float or None, default=None
        Bytes the run may use; None = 80 % of the memory available now.  An
        untiled run that would need more is refused before reading the points.
    """

    tiles: str | int | None = None
    scheduler: str | None = None
    workers: int | None = None
    max_memory: float | None = None

    def __post_init__(self):
        from stoneline.method.params import is_whole

        t = self.tiles
        if t is not None and t != "auto" and not (is_whole(t) and t >= 1):
            raise InvalidParameterError(f"--tiles must be 'auto' or a whole number >= 1, got {t!r}")
        if t is None:
            given = [o for o, v in (("--scheduler", self.scheduler), ("--workers", self.workers)) if v is not None]
            if given:
                raise InvalidParameterError(f"{given[0]} needs --tiles auto|N")
        w = self.workers
        if w is not None and not (is_whole(w) and w >= 1):
            raise InvalidParameterError(f"--workers must be a whole number >= 1, got {w!r}")
        if self.scheduler is not None and w is not None:
            raise InvalidParameterError("--workers sizes the local cluster; an existing --scheduler has its own workers")
        sched = self.scheduler
        if sched is not None and sched != "inline" and (not isinstance(sched, str) or "://" not in sched):
            raise InvalidParameterError(f"--scheduler must be an address like tcp://HOST:PORT (or 'inline'), "
                                        f"got {sched!r}")
        m = self.max_memory
        if m is not None and not (isinstance(m, (int, float, np.integer, np.floating)) and np.isfinite(m) and m > 0):
            raise InvalidParameterError(f"--max-memory must be a size > 0, got {m!r}")
