"""One default everywhere: --lines changes the lines only, --bundle default and detect
--weights default name the packaged bundle, --detector none runs no detector."""

from __future__ import annotations

import json

import pytest

from stairloc.cli import main
from stairloc.inference.bundle import default_bundle
from stairloc.inference.pipeline import Pipeline

from conftest import one_line_error, write_frame_files


@pytest.fixture
def frame(tmp_path):
    from stairloc.data.synth.render import render
    from stairloc.data.synth.staircase import StairSpec

    return ["localize", *write_frame_files(tmp_path, render(StairSpec(direction="up")))]


def _models(capsys, code):
    assert code == 0
    return json.loads(capsys.readouterr().out)["models"]


def test_lines_changes_the_lines_only(frame, capsys):
    default = _models(capsys, main(frame))
    with_lsd = _models(capsys, main(frame + ["--lines", "lsd"]))
    assert default["detector"] is not None and with_lsd["detector"] == default["detector"]
    assert with_lsd["bundle"] == default["bundle"] == str(default_bundle())


def test_default_and_none_are_names_everywhere(frame, tmp_path, capsys):
    named = _models(capsys, main(frame + ["--bundle", "default", "--precision", "fp32"]))
    assert named["bundle"] == str(default_bundle()) and named["precision"] == "fp32"
    none = _models(capsys, main(frame + ["--detector", "none"]))
    assert none["detector"] is None and none["bundle"] == str(default_bundle())
    assert Pipeline.open(detector="none").detector is None
    assert main(frame + ["--bundle", "default", "--detector", str(tmp_path / "d.onnx")]) == 2
    assert "--bundle and --detector both give a detector" in one_line_error(capsys)
    img = tmp_path / "rgb.png"
    out = tmp_path / "boxes.json"
    assert main(["detect", "--weights", "default", "--source", str(img), "--json",
                 str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["img"] == 320 and len(record["images"]) == 1
