"""stairloc detect on a video: every (stride-th) frame detected, with its index and time, and an
annotated video beside the JSON, written whole."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from stairloc.cli import main
from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.staircase import StairSpec

from conftest import one_line_error


def _video(path, frames, fps=10.0):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps,
                             (frames[0].shape[1], frames[0].shape[0]))
    if not writer.isOpened():
        pytest.skip("this OpenCV cannot write mp4 (no FFmpeg)")
    for f in frames:
        writer.write(f)
    writer.release()


def test_detect_reads_a_video_frame_by_frame(tmp_path, capsys):
    from stairloc.inference.bundle import default_bundle

    if default_bundle() is None:
        pytest.skip("this checkout has no default bundle (make models)")
    stairs = render(StairSpec("up", origin_xy=(0.0, 2.0)), CameraSpec()).rgb[:, :, ::-1]
    empty = np.full_like(stairs, 128)
    _video(tmp_path / "walk.mp4", [stairs] * 4 + [empty] * 4)
    out = tmp_path / "det.json"
    assert main(["detect", "--weights", "default", "--source", str(tmp_path / "walk.mp4"),
                 "--json", str(out), "--vis", str(tmp_path / "vis"), "--vid-stride", "2"]) == 0
    rec = json.loads(out.read_text())
    assert [f["frame"] for f in rec["frames"]] == [0, 2, 4, 6]
    np.testing.assert_allclose([f["time_s"] for f in rec["frames"]], [0.0, 0.2, 0.4, 0.6],
                               atol=1e-3)
    assert rec["fps"] == pytest.approx(10.0) and rec["vid_stride"] == 2
    found = [len(f["xyxy"]) for f in rec["frames"]]
    assert found[0] >= 1 and found[1] >= 1 and found[2] == found[3] == 0
    box = np.array(rec["frames"][0]["xyxy"][0])
    assert 0 <= box[0] < box[2] <= 640 and 0 <= box[1] < box[3] <= 480
    drawn = cv2.VideoCapture(str(tmp_path / "vis" / "walk.mp4"))
    n = 0
    while drawn.read()[0]:
        n += 1
    assert n == 4                                   # one drawn frame per detected frame
    assert not [p for p in (tmp_path / "vis").iterdir() if p.name.startswith(".")]
    capsys.readouterr()
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    assert main(["detect", "--weights", "default", "--source", str(tmp_path / "junk.mp4"),
                 "--json", str(tmp_path / "j.json")]) == 2
    assert "junk.mp4: cannot be opened as a video" in one_line_error(capsys)
    assert not (tmp_path / "j.json").exists()
