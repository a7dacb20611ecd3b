"""stoneline.drawing.png: drawing.png at 300 dpi, less for sheets so large the PNG would be unwieldy."""

from __future__ import annotations

from stoneline.drawing.png import MAX_PNG_PIXELS, png_dpi


def test_300_dpi_up_to_a2():
    for w, h in ((210, 297), (297, 420), (594, 420)):
        assert png_dpi(w, h) == 300.0


def test_huge_sheets_are_capped_by_pixels_and_side():
    for w, h in ((10000, 5000), (45000, 20000), (100000, 10)):
        dpi = png_dpi(w, h)
        assert dpi < 300
        assert (w / 25.4 * dpi) * (h / 25.4 * dpi) <= MAX_PNG_PIXELS * 1.0001
        assert max(w, h) / 25.4 * dpi <= 65000 * 1.0001
