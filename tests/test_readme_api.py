"""The README's Python example runs as written, and Pipeline.from_files() runs what the CLI
runs (the default bundle's detector)."""

from __future__ import annotations

import re
from pathlib import Path

from stairloc.inference.bundle import default_bundle
from stairloc.inference.pipeline import Pipeline

from conftest import write_frame_files

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    from stairloc.data.synth.render import render
    from stairloc.data.synth.staircase import StairSpec

    write_frame_files(tmp_path, render(StairSpec(direction="up")))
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
