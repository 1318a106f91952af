"""Overlay text is legible on any background: the outline surrounds every glyph on every side,
with the OpenCV that is installed (its text metrics differ between versions and thicknesses)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stairloc.inference.visualize import draw_text


@pytest.mark.parametrize("background", [0, 128, 255])
def test_every_glyph_pixel_is_ringed_by_outline(background):
    img = np.full((60, 640, 3), background, np.uint8)   # the text is 482 px wide on OpenCV 4.8
    text = "up yaw +12.3 deg  first step (+0.12, -0.30, 2.41) m"
    draw_text(img, text, (6, 30), 0.55, (255, 255, 255), (0, 0, 0))
    grey = img[..., 0].astype(int)
    glyph = grey > 200 if background < 200 else np.zeros_like(grey, bool)
    # Where the glyphs are (drawn alone, as the function draws them), and the 2-pixel ring.
    ref = np.zeros(img.shape[:2], np.uint8)
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.55, 1)
    pad = 4
    mask = np.zeros((h + base + 2 * pad, w + 2 * pad), np.uint8)
    cv2.putText(mask, text, (pad, pad + h), cv2.FONT_HERSHEY_SIMPLEX, 0.55, 255, 1, cv2.LINE_AA)
    ref[30 - h - pad:30 - h - pad + mask.shape[0], 6 - pad:6 - pad + mask.shape[1]] = mask
    solid = ref > 200
    ring = cv2.dilate((ref > 0).astype(np.uint8), np.ones((3, 3), np.uint8), iterations=2) > 0
    ring &= ref == 0
    assert solid.sum() > 300 and ring.sum() > solid.sum()
    assert (grey[solid] > 200).all()                  # the glyphs are white
    assert (grey[ring] < 40).all()                    # and ringed by black on every side
    if background == 128:
        assert glyph.sum() >= solid.sum()


def test_text_at_the_image_border_is_clipped_not_an_error():
    img = np.zeros((20, 30, 3), np.uint8)
    draw_text(img, "far too long a label for this image", (20, 8))
    draw_text(img, "off", (-200, -50))
    assert img.any()


def test_legend_rows_show_their_swatch_colour_beside_their_label():
    from stairloc.inference.visualize import draw_legend

    img = np.full((200, 300, 3), 255, np.uint8)
    entries = [("nosings", "line", (0, 220, 0)), ("region", "box", (255, 200, 0)),
               ("first step", "dot", (255, 255, 255))]
    draw_legend(img, entries, corner="bottom-left")
    panel = img[120:, :150]
    assert np.median(img[150:190, 10:100]) < 120    # a dimmed panel, bottom left
    assert img[:80, 160:].min() == 255              # and nothing elsewhere
    green = (panel[..., 1] > 200) & (panel[..., 0] < 40) & (panel[..., 2] < 40)
    assert green.sum() > 20
    rows = np.flatnonzero(green.any(axis=1))
    # The first row's swatch is above the second's (the box).
    box = (panel[..., 0] > 200) & (panel[..., 1] > 170) & (panel[..., 2] < 40)
    assert rows.max() < np.flatnonzero(box.any(axis=1)).min() + 8


def test_overlay_explains_its_colours():
    from types import SimpleNamespace

    from stairloc.inference.geometry.camera import Intrinsics
    from stairloc.inference.lines.base import Segments
    from stairloc.inference.visualize import draw_overlay

    result = SimpleNamespace(roi=(10, 10, 100, 100), kept=np.zeros(0, int),
                             segments=Segments.empty(), parallel=np.zeros(0, bool),
                             estimate=None, reason="no parallel segments")
    rgb = np.full((240, 320, 3), 255, np.uint8)
    intr = Intrinsics(200.0, 200.0, 160.0, 120.0, 320, 240)
    with_legend = draw_overlay(rgb, result, intr)
    without = draw_overlay(rgb, result, intr, legend=False)
    changed = np.abs(with_legend.astype(int) - without.astype(int)).sum(axis=2) > 0
    rows, cols = np.nonzero(changed)
    assert changed.sum() > 500
    assert rows.min() > 120 and cols.max() < 200    # the legend, bottom left only
