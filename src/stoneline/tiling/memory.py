"""The memory model of a run: what an untiled run needs, and how large a tile may be for a budget."""

from __future__ import annotations

from stoneline.errors import ResourceError

#: Largest tile (points owned) that ``--tiles auto`` plans.
MAX_TILE_POINTS = 2_000_000
#: ``--tiles auto`` makes two tiles per worker, but none smaller than this (the halo would dominate).
MIN_TILE_POINTS = 250_000
#: Peak memory of one tile's passes, bytes per point read (detection alone measures ~1 KB/pt).
TILE_BYTES_PER_POINT = 1300
#: Bytes of one neighbour slot of a point (its int32 index; the search keeps no distance array): the
#: noise rule widens the arrays by (scale^2 - 1) x the default width, a tile's points by that many slots more.
NEIGHBOR_SLOT_BYTES = 4
#: Memory per input point outside the working tiles: the driver's per-row results (labels, scores,
#: normals: 17 B, memory-mapped files whose pages may stay resident), the sparse points the lines grow on,
#: and the isolation's voxel sums while the driver merges them (104 B a voxel of about 6.5 points, the
#: tiles' parts and their merge: about 40 B a point; method/isolate.py).
#: The tiles' states between passes are files on the workers' disks, not memory.
RESULT_BYTES_PER_POINT = 64
#: Memory of each process of a run (driver, scheduler, each nanny and worker) before any data.
PROCESS_BYTES = 300 * 2**20
#: Peak memory of an untiled run, bytes per point (``draw`` measures 770-775 B/pt at 1M-3M points
#: and 683 at 20M, ``detect`` 596 clean and 921 with noise of 0.5 spacing at 1M; docs/performance.md,
#: docs/robustness.md).
UNTILED_BYTES_PER_POINT = 850


def untiled_memory(n: int) -> float:
    """Bytes an untiled run on ``n`` points needs at its peak (:data:`UNTILED_BYTES_PER_POINT`)."""
    return PROCESS_BYTES + UNTILED_BYTES_PER_POINT * float(n)


def check_untiled(path, n: int, exact: bool, max_memory: float | None = None,
                  hint: str = "run it with tiles auto", hint_params: tuple = ("tiles",),
                  hint_skip: tuple = ()) -> None:
    """Refuse, before reading, an untiled run on ``n`` points of ``path`` that would not fit in memory.

    ``max_memory`` is the budget in bytes (None: :func:`default_memory`);
    ``exact`` says whether ``n`` is the file's count or an estimate; ``hint_params`` and
    ``hint_skip``: the parameters ``hint`` names (see :class:`~stoneline.errors.StonelineError`).

    Raises
    ------
    ResourceError
        One line naming the file, the need, the budget and ``hint``.
    """
    budget = default_memory() if max_memory is None else float(max_memory)
    need = untiled_memory(n)
    if need <= budget:
        return
    whose = "max_memory allows" if max_memory is not None else "are available (80 % of free memory)"
    named = ("max_memory",) if max_memory is not None else ()
    raise ResourceError(f"{path}: {'' if exact else 'about '}{n:,} points need about {_gib(need)} in one piece, "
                        f"more than the {_gib(budget)} that {whose}; {hint}", params=named + tuple(hint_params),
                        skip=(0,) * len(named) + tuple(hint_skip))


def _gib(nbytes: float) -> str:
    return f"{nbytes / 2**30:.3g} GiB"


def tile_points_for(max_memory: float, n: int, workers: int, budget: str = "max_memory",
                    extra_slots: int = 0) -> int:
    """Most points a tile may own so that a run on ``n`` points with ``workers`` fits in ``max_memory`` bytes.

    Every worker works on one tile at a time; the halo is taken as 30 % more
    points read.  See :data:`TILE_BYTES_PER_POINT`, :data:`RESULT_BYTES_PER_POINT`,
    :data:`PROCESS_BYTES`.  ``budget`` names ``max_memory`` in the error;
    ``extra_slots``: neighbour slots per point beyond the default width (a noisy cloud's).
    """
    workers = max(int(workers), 1)
    per_tile_point = (TILE_BYTES_PER_POINT + NEIGHBOR_SLOT_BYTES * max(int(extra_slots), 0)) * 1.3
    fixed = PROCESS_BYTES * (2 * workers + 2) + RESULT_BYTES_PER_POINT * n
    cap = int((max_memory - fixed) / workers / per_tile_point)
    if cap < 20_000:
        need = fixed + 20_000 * workers * per_tile_point
        named = ("max_memory",) if budget == "max_memory" else ()
        raise ResourceError(f"{budget} {_gib(max_memory)} is too little for {n:,} points on "
                            f"{workers} workers: it needs about {_gib(need)} (or fewer workers)",
                            params=named + ("workers",), skip=(0,) * len(named) + (1,))
    return cap


def default_memory() -> float:
    """80 % of the memory available now."""
    import psutil

    return 0.8 * float(psutil.virtual_memory().available)
