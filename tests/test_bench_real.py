"""``stairloc bench real`` on a folder laid out like the shared real frames: made here from renders
(so the truth is exact), then the shared Kinect frames where ../shared is present."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from stairloc.cli import main
from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.staircase import StairSpec
from stairloc.data.synth.writers import depth_to_png_mm
from stairloc.inference.visualize import encode_png

from conftest import SHARED, one_line_error

KINECT = SHARED / "datasets" / "real-rgbd" / "kinect2-lab-stairs"


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """Three frames of one ascending flight (two camera pitches), gravity files for two, and
    truth for all."""
    out = tmp_path_factory.mktemp("real")
    spec = StairSpec("up", origin_xy=(0.0, 2.2), rise=0.16, run=0.30)
    truth = {}
    for k, pitch in enumerate((0.0, 12.0, 20.0)):
        f = render(spec, CameraSpec(pitch_down_deg=pitch), seed=k)
        name = f"{k:04d}"
        (out / f"{name}_rgb.png").write_bytes(encode_png(f.rgb[:, :, ::-1]))
        (out / f"{name}_depth.png").write_bytes(depth_to_png_mm(f.depth))
        if k < 2:
            g = np.asarray(f.gravity_camera)
            (out / f"{name}_gravity.txt").write_text(",".join(f"{v:.6f}" for v in g))
        truth[name] = {"direction": "up", "rise_m": 0.16, "run_m": 0.30, "flight": "A"}
        i = f.intrinsics
    (out / "intrinsics.yaml").write_text(yaml.safe_dump(
        {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height}))
    (out / "truth.json").write_text(json.dumps(truth))
    return out


def test_bench_real_scores_frames_flights_and_gravity(folder, tmp_path, capsys):
    out = tmp_path / "real.json"
    assert main(["bench", "real", "--data", str(folder), "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    s = rec["summary"]
    assert s["frames"] == 3 and s["detected"] == 3 and s["direction_right"] == 3
    assert s["direction_wrong_way"] == 0 and s["diagonal_plausible"] == 3
    assert s["gravity_sources"] == {"scene": 3} and s["gravity_err_max_deg"] < 1.0
    assert s["rise_abs_err_median_m"] < 0.01 and s["run_abs_err_median_m"] < 0.015
    for r in rec["rows"]:
        assert math.isclose(r["diagonal_m"], math.hypot(r["rise_m"], r["run_m"]), rel_tol=1e-6)
    assert [r["gravity_err_deg"] is None for r in rec["rows"]] == [False, False, True]
    flight = rec["flights"]["A"]
    assert flight["frames"] == 3 and flight["detected"] == 3
    assert flight["yaw_range_deg"] < 2.0 and flight["rise_range_m"] < 0.015
    table = capsys.readouterr().out
    assert "| 0001 | yes | up (up) |" in table and "flight A: detected 3/3" in table
    assert out.with_suffix(".md").read_text().strip() == table.strip()
    # With the files' gravity: given where a file exists, the scene's elsewhere.
    assert main(["bench", "real", "--data", str(folder), "--gravity-from-files", "--json",
                 str(out)]) == 0
    assert json.loads(out.read_text())["summary"]["gravity_sources"] == {"given": 2, "scene": 1}


def test_bench_real_bad_folders_are_one_line_errors(folder, tmp_path, capsys):
    assert main(["bench", "real", "--data", str(tmp_path / "none")]) == 2
    assert "no such folder" in one_line_error(capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["bench", "real", "--data", str(empty)]) == 2
    assert "no NNNN_rgb.png frames" in one_line_error(capsys)
    broken = tmp_path / "broken"
    broken.mkdir()
    for f in folder.iterdir():
        if f.name != "0001_depth.png":
            (broken / f.name).write_bytes(f.read_bytes())
    assert main(["bench", "real", "--data", str(broken)]) == 2
    assert "0001_depth.png: no such file" in one_line_error(capsys)
    (broken / "0001_depth.png").write_bytes((folder / "0001_depth.png").read_bytes())
    (broken / "truth.json").write_text(json.dumps({"0000": {"direction": "sideways"}}))
    assert main(["bench", "real", "--data", str(broken)]) == 2
    assert "0000.direction: expected up or down" in one_line_error(capsys)
    (broken / "truth.json").write_text(json.dumps({"0007": {"direction": "up"}}))
    assert main(["bench", "real", "--data", str(broken)]) == 2
    assert "frame 0007 has no 0007_rgb.png" in one_line_error(capsys)


def test_bench_real_on_the_shared_kinect_frames(tmp_path):
    if not KINECT.is_dir():
        pytest.skip(f"{KINECT} is absent (the shared real RGB-D frames)")
    out = tmp_path / "k.json"
    assert main(["bench", "real", "--data", str(KINECT), "--json", str(out)]) == 0
    rows = {r["frame"]: r for r in json.loads(out.read_text())["rows"]}
    assert rows["0001"]["detected"] and rows["0001"]["direction"] == "up"
    assert rows["0001"]["gravity_err_deg"] < 3.5 and rows["0000"]["gravity_err_deg"] < 2.0
    assert rows["0000"]["direction"] != "down"
