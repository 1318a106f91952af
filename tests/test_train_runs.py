"""stairloc train never overwrites a run: an existing run folder becomes exp2, exp3, ...
unless --exist-ok; the resolved arguments go into args.yaml; YOLOv5 users' spellings work."""

from __future__ import annotations

import pytest
import yaml

pytest.importorskip("torch")

from stairloc.cli import main
from stairloc.training.trainer import increment_run_folder, normalise_device

from conftest import one_line_error
from yolo_helpers import make_dataset


def test_an_existing_run_folder_is_never_overwritten(tmp_path, capsys):
    data = make_dataset(tmp_path / "ds", n=2, size=64)
    out = tmp_path / "runs" / "exp"
    base = ["train", "--data", str(data), "--img", "64", "--epochs", "1", "--workers", "0",
            "--batch-size", "2", "--out", str(out)]
    assert main(base) == 0
    first = (out / "best.pt").read_bytes()
    capsys.readouterr()
    assert main(base) == 0
    said = capsys.readouterr().out
    assert f"{out} exists: this run writes to {out}2" in said
    assert (out / "best.pt").read_bytes() == first
    assert (tmp_path / "runs" / "exp2" / "best.pt").is_file()
    assert main(base + ["--exist-ok"]) == 0
    assert not (tmp_path / "runs" / "exp3").exists()
    saved = yaml.safe_load((out / "args.yaml").read_text())
    assert saved["args"]["batch"] == 2 and saved["args"]["img"] == 64
    assert saved["train_config"]["optimizer"] == "sgd"


def test_run_folder_numbering_and_device_names(tmp_path):
    (tmp_path / "exp").mkdir()
    (tmp_path / "exp2").mkdir()
    assert increment_run_folder(tmp_path / "exp") == tmp_path / "exp3"
    assert increment_run_folder(tmp_path / "exp", exist_ok=True) == tmp_path / "exp"
    assert increment_run_folder(tmp_path / "new") == tmp_path / "new"
    assert normalise_device("0") == "cuda:0" and normalise_device("cpu") == "cpu"
    assert normalise_device("cuda:1") == "cuda:1"


def test_a_missing_official_checkpoint_says_where_it_comes_from(tmp_path, capsys):
    data = make_dataset(tmp_path / "ds", n=2, size=64)
    assert main(["train", "--data", str(data), "--weights", str(tmp_path / "yolov5n.pt"),
                 "--out", str(tmp_path / "r")]) == 2
    line = one_line_error(capsys)
    assert "no such checkpoint" in line and "github.com/ultralytics/yolov5/releases" in line
