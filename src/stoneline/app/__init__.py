"""The application layer: :func:`draw` and :func:`detect`, which the CLI, the studio and Python users call.

A scan (a path, an (n, 3) array or a :class:`~stoneline.cloud.PointCloud`)
goes in; a :class:`Drawing` (or a :class:`~stoneline.method.results.Detection`)
comes out.  A drawing gives its files in memory (:meth:`Drawing.svg`,
:meth:`Drawing.pdf`, :meth:`Drawing.dxf`, :meth:`Drawing.png`,
:meth:`Drawing.viewer`) or writes all of them into a folder
(:meth:`Drawing.write`), the same bytes ``stoneline draw`` writes.

Options are named as on the command line, without the dashes
(``--min-length`` is ``min_length``, ``--pen`` is ``pen``) and take the
same values (``scale="1:5"``, ``views="front,left"``) or plain Python
numbers, booleans and lists; ``preset="paper"`` picks the starting values.
An unknown name or a bad value is an :class:`~stoneline.errors.InvalidParameterError`
naming it.  The same table (:func:`~stoneline.app.settings.setting_names`)
serves the studio's settings.

:mod:`~stoneline.app.drawing` holds :func:`draw`, :func:`detect` and
:class:`Drawing`; :mod:`~stoneline.app.settings` the options;
:mod:`~stoneline.app.files` what every front end shares: the names of
draw's files, the checks of an output path or folder, reading a scan once
the run is known to fit in memory, and the bundled demo scan.

Examples
--------
>>> import numpy as np, stoneline
>>> g = np.linspace(0.0, 40.0, 81)
>>> x, y = np.meshgrid(g, g)
>>> roof = np.c_[x.ravel(), y.ravel(), 20.0 - np.abs(x.ravel() - 20.0) / 2]  # one ridge along y
>>> drawing = stoneline.draw(roof, units="mm", views="top")
>>> drawing.svg().startswith("<?xml")
True
>>> sorted(drawing.line_counts().items())
[('boundary', 1), ('ridge', 1), ('valley', 0)]
"""

from stoneline.app.drawing import Drawing, DrawnSheet, detect, draw, drawn_sheet
from stoneline.app.files import (
                                 DEMO_SCAN,
                                 DEMO_UNITS,
                                 DRAW_FILES,
                                 check_outdir,
                                 check_output,
                                 check_sample,
                                 demo_path,
                                 draw_files,
                                 load,
                                 naming,
                                 no_glyph_warnings,
                                 rendered_views,
                                 same_file,
)
from stoneline.app.settings import Settings, setting_names, settings_from

__all__ = ["DEMO_SCAN", "DEMO_UNITS", "DRAW_FILES", "Drawing", "DrawnSheet", "Settings", "check_outdir",
           "check_output", "check_sample", "demo_path", "detect", "draw", "draw_files", "drawn_sheet", "load",
           "naming", "no_glyph_warnings", "rendered_views", "same_file", "setting_names", "settings_from"]
