"""The Examples in the public API's docstrings run as written (numpydoc Examples, doctest)."""

from __future__ import annotations

import doctest
import importlib

import pytest

#: The modules of the public API (stoneline.draw, stoneline.detect and what they return).
MODULES = ["stoneline", "stoneline.app", "stoneline.app.drawing", "stoneline.app.settings"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    tests = [t for t in finder.find(module, name) if t.examples]
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def test_every_public_entry_point_has_an_example():
    import stoneline.app as app

    for obj in (app.draw, app.detect, app.settings_from, app.Drawing.edit, app.Drawing.write):
        assert ">>>" in (obj.__doc__ or ""), obj.__qualname__
