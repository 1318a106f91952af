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


def test_lines_vis_draws_the_segments_of_an_image_or_a_folder(tmp_path, capsys):
    from stairloc.cli import main

    folder = tmp_path / "imgs"
    folder.mkdir()
    for k in range(2):
        cv2.imwrite(str(folder / f"bars{k}.png"), _bars())
    out = tmp_path / "one.png"
    assert main(["lines", "--source", str(folder / "bars0.png"), "--lines", "lsd",
                 "--json", str(tmp_path / "l.json"), "--vis", str(out)]) == 0
    drawn = cv2.imread(str(out))
    assert drawn.shape == (240, 320, 3)
    # LSD gives no scores: every segment in one colour (green), along the bars' edges.
    green = (drawn[..., 1] > 180) & (drawn[..., 0] < 80) & (drawn[..., 2] < 80)
    assert green[59:62, 100:260].any(axis=0).mean() > 0.9
    assert not green[95:105, 100:260].any()          # between the bars: nothing
    assert main(["lines", "--source", str(folder), "--lines", "lsd",
                 "--json", str(tmp_path / "l2.json"), "--vis", str(tmp_path / "vis")]) == 0
    assert sorted(p.name for p in (tmp_path / "vis").iterdir()) == ["bars0.png", "bars1.png"]
    # A folder of images cannot be drawn into one file: a one-line error, nothing written.
    capsys.readouterr()
    assert main(["lines", "--source", str(folder), "--lines", "lsd",
                 "--json", str(tmp_path / "l3.json"), "--vis", str(out)]) == 2
    assert "--vis" in capsys.readouterr().err and not (tmp_path / "l3.json").exists()
