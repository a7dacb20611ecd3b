"""The resolution of drawing.png: 300 dpi, less for a sheet so large the PNG would be unwieldy."""

from __future__ import annotations

__all__ = ["MAX_PNG_PIXELS", "png_dpi"]

#: Most pixels of drawing.png: an A2 sheet still gets 300 dpi.
MAX_PNG_PIXELS = 40_000_000


def png_dpi(width_mm: float, height_mm: float) -> float:
    """300 dpi, or less so that the PNG stays under :data:`MAX_PNG_PIXELS` and 65,000 pixels a side."""
    inches2 = (width_mm / 25.4) * (height_mm / 25.4)
    side = max(width_mm, height_mm) / 25.4
    return float(min(300.0, (MAX_PNG_PIXELS / inches2) ** 0.5, 65_000 / side))
