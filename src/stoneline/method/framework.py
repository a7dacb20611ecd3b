"""The framework the method's stages are declared in, and what both runners need of it.

Each :class:`Stage` names the per-point arrays it requires and provides,
the cloud-wide summaries it needs, the summaries its results feed, and its
reach: how far from a point the inputs it reads lie (the halo a tile needs
is the sum of the reaches, :func:`halo_width`).  A :class:`Summary` is
computed in two steps, like a dask reduction: ``part`` on the owned points
of one piece of the cloud, ``merge`` over the parts of all pieces.
:func:`passes` cuts a list of stages where a stage needs a summary its own
pass feeds.  The stages themselves are :mod:`stoneline.method.stages`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stoneline.method.params import DetectParams, LineParams

if TYPE_CHECKING:
    from stoneline.method.stages.points import RadiusScale

__all__ = ["Context", "Piece", "Stage", "Summary", "halo_width", "passes"]


@dataclass(frozen=True)
class Piece:
    """The part of the cloud a run of the stages owns: the whole cloud, or a tile's core box [lo, hi]."""

    index: int = 0
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    plan: object = None

    @property
    def whole(self) -> bool:
        return self.lo is None

    def owns(self, xyz: np.ndarray) -> np.ndarray:
        """Rows of ``xyz`` this piece owns (all for the whole cloud; by the tile plan's cells otherwise)."""
        if self.whole:
            return np.ones(len(xyz), dtype=bool)
        return self.plan.owner_of(xyz) == self.index


@dataclass
class Context:
    """What a stage reads besides the per-point state.

    ``radius``: given (``--radius``, or fixed for all tiles) or None (the
    neighbours stage estimates it); ``offset``: added to the local
    coordinates gives the file's (for ``--crop``; None: zero); ``scale``: how the noise rule scaled a
    radius fixed for all tiles (None: not scaled); ``summaries``: the merged cloud-wide
    summaries so far, by name.
    """

    detect: DetectParams
    lines: LineParams
    piece: Piece = Piece()
    radius: float | None = None
    offset: np.ndarray | None = None
    scale: RadiusScale | None = None
    viewpoint: np.ndarray | None = None
    summaries: dict | None = None

    def summary(self, name: str):
        return self.summaries[name]


@dataclass(frozen=True)
class Summary:
    """A cloud-wide quantity: ``part(state, ctx)`` on one piece's owned points, ``merge(parts, ctx)`` over all.

    ``empty(ctx)`` is the part of a piece that holds no point (a tile planned
    from a sample can turn out empty): what ``merge`` adds as nothing.
    """

    name: str
    requires: tuple
    part: Callable
    merge: Callable
    empty: Callable


@dataclass(frozen=True)
class Stage:
    """One step of the method.

    ``run(state, ctx)`` returns the ``provides`` entries; ``needs`` are the
    merged summaries it reads; ``feeds`` the summaries made from its
    results; ``reach(ctx, r)`` how far from a point, beyond what the stages
    before it read, the inputs of its result lie; ``cloud``: it runs once,
    on merged summaries, not on every piece; ``params``: the fields of
    :class:`~stoneline.method.params.DetectParams` and
    :class:`~stoneline.method.params.LineParams` it (and its summaries)
    read, so a change of one of them reruns it and what follows.
    """

    name: str
    requires: tuple
    provides: tuple
    run: Callable
    needs: tuple = ()
    feeds: tuple = ()
    reach: Callable = None
    cloud: bool = False
    params: tuple = ()

    def reach_of(self, ctx: Context, radius: float) -> float:
        return 0.0 if self.reach is None else float(self.reach(ctx, radius))


def halo_width(stages, ctx: Context, radius: float) -> float:
    """The halo a tile reads so that every owned point's result is as untiled: the sum of the stages' reaches."""
    return float(sum(s.reach_of(ctx, radius) for s in stages))


def passes(stages) -> list:
    """The stages cut into passes: a pass ends before a stage that needs a summary the pass itself feeds.

    Cloud stages (run once, on merged summaries) come last, as a pass of their own.
    """
    out, current, fed = [], [], set()
    for s in stages:
        if s.cloud:
            continue
        if fed & set(s.needs):
            out.append(tuple(current))
            current, fed = [], set()
        current.append(s)
        fed |= {f.name for f in s.feeds}
    if current:
        out.append(tuple(current))
    cloud = tuple(s for s in stages if s.cloud)
    return out + ([cloud] if cloud else [])
