"""``edits.json``: an illustrator's corrections (:class:`stoneline.edits.Edits`) beside a drawing's outputs.

The file::

    {"stoneline_edits": 1,
     "remove": ["L3f2a9c0d1b7e", ...],            line ids (stoneline.edits.line_id)
     "kind": {"L0c4d5e6f7a8b": "valley", ...}}    ridge, valley or boundary

is written sorted, so the same edits give the same bytes.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from stoneline.edits import Edits
from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.io.writers import atomic_output
from stoneline.labels import KIND_NAMES

__all__ = ["edits_from_json", "edits_json", "read_edits", "write_edits"]

#: The format's version, the file's first key.
VERSION = 1
_ID = re.compile(r"^L[0-9a-f]{12}(-[0-9]+)?$")
_KIND_OF_NAME = {name: k for k, name in KIND_NAMES.items()}


def edits_from_json(obj, where: str = "edits") -> Edits:
    """Edits from the JSON form (``remove`` and ``kind``; ``stoneline_edits`` optional, must be 1).

    ``where`` names the source in errors (a file's path).  Kinds may be
    names or codes.
    """
    if not isinstance(obj, dict):
        raise InvalidInputError(f"{where}: expected a JSON object with 'remove' and 'kind'")
    extra = set(obj) - {"stoneline_edits", "remove", "kind", "restore"}
    if extra:
        raise InvalidInputError(f"{where}: unknown key(s) {', '.join(sorted(extra))}")
    if obj.get("stoneline_edits", VERSION) != VERSION:
        raise InvalidInputError(f"{where}: stoneline_edits {obj['stoneline_edits']!r} is not a version this "
                                f"stoneline reads ({VERSION})")
    lists = {}
    for key in ("remove", "restore"):
        ids = obj.get(key, [])
        if not isinstance(ids, list) or not all(isinstance(i, str) and _ID.match(i) for i in ids):
            raise InvalidInputError(f"{where}: '{key}' must be a list of line ids like L3f2a9c0d1b7e")
        lists[key] = ids
    kinds = obj.get("kind", {})
    if not isinstance(kinds, dict):
        raise InvalidInputError(f"{where}: 'kind' must map line ids to ridge, valley or boundary")
    kind = {}
    for i, k in kinds.items():
        code = _KIND_OF_NAME.get(k, k if isinstance(k, int) and not isinstance(k, bool) else None)
        if not _ID.match(i) or code not in KIND_NAMES:
            raise InvalidInputError(f"{where}: 'kind' must map line ids to ridge, valley or boundary, "
                                    f"got {i!r}: {k!r}")
        kind[i] = code
    edits = Edits()
    edits.update(remove=lists["remove"], restore=lists["restore"], kind=kind)
    return edits


def edits_json(edits: Edits) -> str:
    """The file's text: version first, ids sorted, kinds by name."""
    d = edits.as_dict()
    return json.dumps({"stoneline_edits": VERSION, "remove": d["remove"],
                       "kind": {i: KIND_NAMES[k] for i, k in d["kind"].items()}}, indent=1) + "\n"


def read_edits(path: str | os.PathLike) -> Edits:
    """Read ``edits.json``; a missing, unreadable or malformed file is an error naming it."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidParameterError(f"edits {path}: cannot read it ({exc.strerror or exc})",
                                    params=("edits",)) from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
    return edits_from_json(obj, str(path))


def write_edits(path: str | os.PathLike, edits: Edits) -> None:
    """Write ``edits.json`` atomically."""
    with atomic_output(path) as tmp:
        Path(tmp).write_text(edits_json(edits), encoding="utf-8")
