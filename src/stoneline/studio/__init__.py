"""``stoneline studio``: review, correct and export a drawing in the browser (docs/studio.md).

:mod:`~stoneline.studio.jobs` holds the jobs (the method in the background,
its cache, the edits, the files), :mod:`~stoneline.studio.server` the HTTP
API and the page; the settings are :func:`stoneline.app.settings_from`'s.
"""
