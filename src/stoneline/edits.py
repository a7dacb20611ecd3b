"""An illustrator's corrections to the feature lines: removed lines and changed kinds, by stable line id.

A line's id is a digest of what it is (its kind, whether it is closed, its
vertices to the last bit), so the same input with the same settings gives
the same ids, in memory or over tiles, and a line a changed setting leaves
as it was keeps its id.  :class:`Edits` hold what was removed and re-typed;
:func:`apply_edits` gives the lines a drawing is made of.  ``edits.json``
(:mod:`stoneline.io.edits`) stores them beside the outputs; ``stoneline
draw --edits`` and the studio apply them the same way.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from stoneline.geometry.lines import Polyline
from stoneline.labels import LINE_KINDS

__all__ = ["Edits", "apply_edits", "line_id", "line_ids"]


def line_id(pl: Polyline) -> str:
    """The id of a line: ``L`` and 12 hex digits of the SHA-1 of its kind, closed flag and float64 vertices."""
    h = hashlib.sha1()
    h.update(bytes([int(pl.kind), int(bool(pl.closed))]))
    h.update(np.ascontiguousarray(pl.points, dtype="<f8").tobytes())
    return "L" + h.hexdigest()[:12]


def line_ids(lines) -> list[str]:
    """The id of each line; a line identical to an earlier one gets ``-2``, ``-3``, ... after it."""
    seen: dict = {}
    out = []
    for pl in lines:
        base = line_id(pl)
        seen[base] = seen.get(base, 0) + 1
        out.append(base if seen[base] == 1 else f"{base}-{seen[base]}")
    return out


@dataclass
class Edits:
    """Removed line ids and changed kinds (id -> 1 ridge, 2 valley, 3 boundary)."""

    remove: set = field(default_factory=set)
    kind: dict = field(default_factory=dict)

    def update(self, remove=(), restore=(), kind=None) -> None:
        """Remove lines, restore removed ones (a restored line keeps any kind it was given), re-type lines."""
        for k, v in (kind or {}).items():
            if int(v) not in LINE_KINDS:
                raise ValueError(f"kind of {k} must be one of {', '.join(map(str, LINE_KINDS))}, got {v!r}")
        self.remove |= set(remove)
        self.remove -= set(restore)
        self.kind.update({k: int(v) for k, v in (kind or {}).items()})

    def as_dict(self) -> dict:
        """The JSON form: sorted, so the same edits give the same bytes."""
        return {"remove": sorted(self.remove), "kind": {k: self.kind[k] for k in sorted(self.kind)}}

    def __bool__(self) -> bool:
        return bool(self.remove or self.kind)


def apply_edits(lines, edits: Edits, ids=None) -> tuple[list, list[str], list[str]]:
    """The lines with ``edits`` applied, their ids, and the edited ids no line has.

    ``ids``: the lines' :func:`line_ids`, when the caller has them already.

    Returns
    -------
    lines : list of Polyline
        In their order, without the removed ones, re-typed where asked.
    ids : list of str
        The id of each line returned (its id before any re-typing).
    unknown : list of str
        Sorted ids the edits name that are not among ``lines`` (another
        input or other settings made them).
    """
    ids = line_ids(lines) if ids is None else ids
    out, kept = [], []
    for pl, i in zip(lines, ids):
        if i in edits.remove:
            continue
        k = edits.kind.get(i, pl.kind)
        out.append(pl if k == pl.kind else Polyline(pl.points, k, pl.closed))
        kept.append(i)
    known = set(ids)
    unknown = sorted((edits.remove | set(edits.kind)) - known)
    return out, kept, unknown
