"""Labelled generated clouds for choosing the method's rules (issue 22).

Families make a dense, exactly labelled :class:`~gen.surface.Surface`;
:mod:`gen.conditions` turns it into a scan (density, noise, one side,
clutter) and sets the truth band.  ``benchmarks/generate.py`` writes a set,
``benchmarks/generated.py`` scores the method on it.
"""
