"""The README's Python example runs as written, and Pipeline.from_files() runs what the CLI
runs (the default bundle's detector)."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import yaml

from stairloc.inference.bundle import default_bundle
from stairloc.inference.pipeline import Pipeline

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    from stairloc.data.synth.render import render
    from stairloc.data.synth.staircase import StairSpec

    f = render(StairSpec(direction="up"))
    cv2.imwrite(str(tmp_path / "rgb.png"), cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "depth.png"), (f.depth * 1000).astype(np.uint16))
    i = f.intrinsics
    (tmp_path / "cam.yaml").write_text(yaml.safe_dump(
        {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height}))
    block = re.search(r"## From Python.*?```python\n(.*?)```", README.read_text(), re.S).group(1)
    assert len(block.strip().splitlines()) <= 15
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("up ") and out[-1] == "True"


def test_from_files_runs_what_the_cli_runs():
    pipe = Pipeline.from_files()
    assert pipe.detector is not None and str(pipe.bundle.root) == str(default_bundle())
    assert Pipeline.from_files(detector="none").detector is None
