"""The viewer page's code and style, read from real files shipped with the package.

:func:`stoneline.drawing.html.viewer_html` writes ONE self-contained
``.html`` file, so the page's JavaScript and CSS are inlined into it.
They live as ordinary files beside this module::

    stoneline/drawing/viewer/viewer.js    the WebGL viewer (a classic script, one closure)
    stoneline/drawing/viewer/viewer.css   its style

read with :mod:`importlib.resources` (they are package data, see
``[tool.setuptools.package-data]`` in ``pyproject.toml``) and inlined
verbatim between ``<script>``/``<style>`` tags.  Text inlined there must
not be able to close its element early or open an HTML comment, so each
asset is checked when it is loaded: no ``</script`` (``</style`` for the
CSS) in any letter case and no ``<!--``.  docs/viewer.md describes the
page's API and this inlining.
"""

from __future__ import annotations

from functools import cache
from importlib.resources import files

__all__ = ["ASSETS", "AssetError", "asset", "check_inline", "script", "style"]

#: Every asset, by file name, with the strings it must never contain.
ASSETS = {
    "viewer.js": ("</script", "<!--"),
    "viewer.css": ("</style", "<!--"),
}


class AssetError(RuntimeError):
    """A viewer asset is missing or could not be inlined safely (a broken installation or edit)."""


def check_inline(name: str, text: str, forbidden) -> str:
    """``text`` unchanged, once it holds none of ``forbidden`` (compared case-insensitively)."""
    low = text.lower()
    for bad in forbidden:
        at = low.find(bad.lower())
        if at >= 0:
            line = text.count("\n", 0, at) + 1
            raise AssetError(f"viewer asset {name}: holds {bad!r} on line {line}, which would break the page "
                             f"it is inlined into")
    return text


@cache
def asset(name: str) -> str:
    """The text of the asset ``name`` (a key of :data:`ASSETS`), checked for inlining."""
    if name not in ASSETS:
        raise AssetError(f"viewer asset {name}: unknown (known: {', '.join(ASSETS)})")
    try:
        # text mode: universal newlines, so a CRLF checkout still gives "\n" and the same page
        text = (files("stoneline.drawing") / "viewer" / name).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise AssetError(f"viewer asset {name}: cannot be read from the installed package ({exc})") from None
    return check_inline(name, text, ASSETS[name])


def script() -> str:
    """viewer.js: the page's code, inlined as ``<script>\\n{script}</script>``."""
    return asset("viewer.js")


def style() -> str:
    """viewer.css: the page's style, inlined as ``<style>\\n{style}</style>``."""
    return asset("viewer.css")
