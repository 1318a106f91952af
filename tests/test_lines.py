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


def _one_segment_map(side: int, half_length: float) -> np.ndarray:
    """An M-LSD output (9, side, side) with one peak in the middle: a horizontal segment of
    2 * half_length map pixels."""
    tp = np.full((9, side, side), 0.0, np.float32)
    tp[0] = -10.0
    c = side // 2
    tp[0, c, c] = 5.0
    tp[1:5, c, c] = (-half_length, 0.0, half_length, 0.0)
    return tp


def test_mlsd_decoding_scales_with_the_input_size():
    from stairloc.inference.lines.mlsd import MLSDDecodeConfig, mlsd_decode

    cfg = MLSDDecodeConfig()  # length threshold 20 map pixels at a 512 input (a 256 map)
    # 12 map pixels of a 128 map (input 256) are 24 of a 256 map: above the scaled threshold.
    seg = mlsd_decode(_one_segment_map(128, 6.0), (640, 480), cfg)
    assert len(seg) == 1
    np.testing.assert_allclose(seg.xyxy[0], [58 * 5, 64 * 3.75, 70 * 5, 64 * 3.75], atol=1e-4)
    # The same 12 pixels on a 256 map (input 512) are below the threshold of 20.
    assert len(mlsd_decode(_one_segment_map(256, 6.0), (640, 480), cfg)) == 0
    assert len(mlsd_decode(_one_segment_map(256, 10.5), (640, 480), cfg)) == 1
    # Non-square maps scale each axis by its own size.
    tp = np.zeros((9, 64, 256), np.float32)
    tp[0] = -10.0
    tp[0, 32, 100], tp[1:5, 32, 100] = 5.0, np.array([-10.0, 0.0, 10.0, 0.0])
    seg = mlsd_decode(tp, (512, 256), cfg)
    assert len(seg) == 1 and np.allclose(seg.xyxy[0], [90 * 2, 32 * 4, 110 * 2, 32 * 4])


def test_an_mlsd_input_size_that_is_not_a_multiple_of_32_is_refused(tmp_path):
    import pytest

    from stairloc.inference.common.errors import ConfigError
    from stairloc.inference.config import load_config

    path = tmp_path / "p.yaml"
    path.write_text("lines:\n  mlsd:\n    input_size: 300\n")
    with pytest.raises(ConfigError, match=r"lines\.mlsd\.input_size: expected a multiple of 32"):
        load_config(path)
