"""Doubtful inputs are flagged: a depth PNG given as colour, a folder given as an image, a
gravity along the optical axis."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest

from stairloc.cli import main
from stairloc.cli.args import warn_if_along_optical_axis
from stairloc.inference.common.errors import InputError
from stairloc.inference.frames import read_rgb

from conftest import one_line_error


def test_a_16_bit_depth_png_is_not_taken_for_colour(tmp_path):
    depth = tmp_path / "depth.png"
    cv2.imwrite(str(depth), np.full((8, 8), 1500, np.uint16))
    with pytest.raises(InputError, match=r"16-bit greyscale PNG \(a depth image"):
        read_rgb(depth)
    grey = tmp_path / "grey.png"                  # an 8-bit grey photo is fine
    cv2.imwrite(str(grey), np.full((8, 8), 90, np.uint8))
    assert read_rgb(grey).shape == (8, 8, 3)
    with pytest.raises(InputError, match=r"a folder \(expected one RGB image file"):
        read_rgb(tmp_path)


def test_localize_says_so_in_one_line(tmp_path, capsys):
    depth = tmp_path / "depth.png"
    cv2.imwrite(str(depth), np.full((48, 64), 1500, np.uint16))
    cam = tmp_path / "cam.yaml"
    cam.write_text("fx: 50\nfy: 50\ncx: 32\ncy: 24\nwidth: 64\nheight: 48\n")
    assert main(["localize", "--rgb", str(depth), "--depth", str(depth), "--intrinsics",
                 str(cam)]) == 2
    assert "a depth image?" in one_line_error(capsys)


def test_a_gravity_along_the_optical_axis_is_flagged(caplog):
    with caplog.at_level(logging.WARNING):
        assert warn_if_along_optical_axis([0.0, 0.05, 1.0])          # 2.9 deg: looks down
        assert not warn_if_along_optical_axis([0.0, 0.9, 0.44])      # pitched 26 deg
        assert warn_if_along_optical_axis([0.0, 0.0, -1.0])          # looks straight up
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2 and "look straight down" in lines[0] and "straight up" in lines[1]


def test_library_errors_name_parameters_and_the_cli_names_flags(tmp_path, capsys):
    """A library error names the parameter (``roi: ...``); the CLI puts its flag there."""
    from stairloc.cli import main
    from stairloc.inference.frames import parse_roi, read_depth

    with pytest.raises(InputError) as exc:
        parse_roi("1,2,3", 640, 480)
    assert str(exc.value).startswith("roi: expected x0,y0,x1,y1") and "--" not in str(exc.value)
    with pytest.raises(InputError) as exc:
        read_depth(tmp_path / "d.png", depth_scale=-1.0)
    assert str(exc.value).startswith("depth_scale: expected a positive number")
    with pytest.raises(InputError) as exc:
        from stairloc.inference.frames import video_frames

        (tmp_path / "v.mp4").write_bytes(b"")
        next(video_frames(tmp_path / "v.mp4", stride=0))
    assert exc.value.option == "stride"
    capsys.readouterr()
    cv2.imwrite(str(tmp_path / "img.png"), np.full((40, 60, 3), 90, np.uint8))
    assert main(["lines", "--source", str(tmp_path / "img.png"), "--lines", "lsd",
                 "--json", str(tmp_path / "o.json"), "--roi", "1,2,3"]) == 2
    err = capsys.readouterr().err
    assert "--roi: expected x0,y0,x1,y1" in err and "roi: expected" in err
