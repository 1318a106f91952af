"""The weight-free LSD backend and ROI mapping."""

import cv2
import numpy as np

from stairloc.inference.lines.base import detect_in_roi
from stairloc.inference.lines.lsd import LSDLineDetector


def _bars():
    img = np.full((240, 320, 3), 200, np.uint8)
    for y in (60, 120, 180):
        cv2.rectangle(img, (40, y), (280, y + 20), (40, 40, 40), -1)
    return img


def test_lsd_finds_the_edges_of_drawn_bars():
    det = LSDLineDetector(min_length_px=50)
    seg = det.detect(_bars())
    assert det.last_net_ms > 0  # its own time, reported like a network's (bench latency)
    horizontal = seg.xyxy[np.abs(seg.xyxy[:, 3] - seg.xyxy[:, 1]) < 2]
    rows = np.sort(np.round(horizontal[:, 1]))
    # Six long horizontal edges (top and bottom of three bars), each ~240 px long.
    assert len(horizontal) == 6
    assert np.allclose(rows, [60, 80, 120, 140, 180, 200], atol=1.5)
    assert (seg.lengths[np.abs(seg.xyxy[:, 3] - seg.xyxy[:, 1]) < 2] > 220).all()
    assert (seg.scores == 1).all()


def test_roi_segments_come_back_in_full_image_pixels():
    det = LSDLineDetector(min_length_px=30)
    img = _bars()
    full = detect_in_roi(det, img, (20, 100, 300, 220))
    crop = det.detect(np.ascontiguousarray(img[100:220, 20:300]))
    np.testing.assert_allclose(full.xyxy, crop.xyxy + [20, 100, 20, 100])
    assert full.xyxy[:, [1, 3]].min() >= 100


def test_tiny_or_blank_images_give_no_segments():
    det = LSDLineDetector()
    assert len(det.detect(np.zeros((1, 1, 3), np.uint8))) == 0
    assert len(det.detect(np.full((50, 50, 3), 128, np.uint8))) == 0
