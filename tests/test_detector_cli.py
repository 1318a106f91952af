"""Detector commands end to end: export (static and dynamic), detect (.pt and .onnx), val JSON,
augment-preview, convert, the pipeline's direction_from_image, and bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

from stairloc.cli import main  # noqa: E402

from conftest import one_line_error, shared_path  # noqa: E402
from yolo_helpers import STAIR_NAMES as NAMES  # noqa: E402
from yolo_helpers import make_dataset, rigged_checkpoint  # noqa: E402


@pytest.fixture
def rigged_ckpt(tmp_path):
    return rigged_checkpoint(tmp_path / "rigged.pt")


def _image(path, seed=0, size=(80, 120)):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 255, (*size, 3), dtype=np.uint8)
    cv2.imwrite(str(path), img)
    return path


def test_export_detector_metadata_parity_and_runtime(rigged_ckpt, tmp_path, capsys):
    out = tmp_path / "det.onnx"
    assert main(["export", "detector", "--weights", str(rigged_ckpt), "--out", str(out)]) == 0
    assert "onnxruntime vs torch: scores" in capsys.readouterr().out
    proto = onnx.load(str(out))
    assert max(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")) >= 17
    assert not any(t.data_location == onnx.TensorProto.EXTERNAL for t in proto.graph.initializer)
    meta = {p.key: p.value for p in proto.metadata_props}
    assert json.loads(meta["names"]) == NAMES and meta["imgsz"] == "64"
    assert json.loads(meta["stride"]) == [8, 16, 32]
    from stairloc.inference.detector import YoloOnnxDetector
    from stairloc.training.torch_detector import TorchDetector

    rt = YoloOnnxDetector(out)
    assert rt.input_size == 64 and rt.names == NAMES
    assert rt.session.get_outputs()[0].shape == [1, 3 * (64 + 16 + 4), 7]
    rgb = cv2.cvtColor(cv2.imread(str(_image(tmp_path / "a.png"))), cv2.COLOR_BGR2RGB)
    a, b = rt.detect(rgb), TorchDetector(rigged_ckpt).detect(rgb)
    assert len(a) == len(b) > 0
    np.testing.assert_allclose(a.xyxy, b.xyxy, atol=1e-2)
    np.testing.assert_allclose(a.conf, b.conf, atol=1e-4)
    # dynamic: one file runs at other sizes
    dyn = tmp_path / "dyn.onnx"
    assert main(["export", "detector", "--weights", str(rigged_ckpt), "--out", str(dyn),
                 "--dynamic"]) == 0
    rt96 = YoloOnnxDetector(dyn, input_size=96)
    raw = rt96.session.run(None, {rt96.input_name: np.zeros((2, 3, 96, 96), np.float32)})[0]
    assert raw.shape == (2, 3 * (144 + 36 + 9), 7)


def test_detect_writes_boxes_in_image_pixels_for_pt_and_onnx(rigged_ckpt, tmp_path):
    src = tmp_path / "imgs"
    src.mkdir()
    _image(src / "x.jpg", 1)
    _image(src / "y.png", 2, size=(50, 50))
    onnx_path = tmp_path / "det.onnx"
    assert main(["export", "detector", "--weights", str(rigged_ckpt), "--out",
                 str(onnx_path)]) == 0
    runs = {}
    for w in (rigged_ckpt, onnx_path):
        out = tmp_path / f"{w.suffix[1:]}.json"
        assert main(["detect", "--weights", str(w), "--source", str(src), "--json", str(out),
                     "--vis", str(tmp_path / "vis")]) == 0
        runs[w.suffix] = json.loads(out.read_text())
    pt, ox = runs[".pt"], runs[".onnx"]
    assert [i["file"] for i in pt["images"]] == ["x.jpg", "y.png"] and pt["img"] == 64
    for a, b in zip(pt["images"], ox["images"], strict=True):
        assert a["cls"] == b["cls"] and len(a["xyxy"]) > 0
        np.testing.assert_allclose(a["xyxy"], b["xyxy"], atol=0.05)
        xyxy = np.array(a["xyxy"])
        w, h = (120, 80) if a["file"] == "x.jpg" else (50, 50)
        assert xyxy.min() >= 0 and xyxy[:, [0, 2]].max() <= w and xyxy[:, [1, 3]].max() <= h
    assert (tmp_path / "vis" / "x.jpg").is_file()


def test_pipeline_reports_the_detector_class_as_direction_from_image(rigged_ckpt, tmp_path):
    from stairloc.export.detector import export_detector
    from stairloc.inference.geometry.camera import Intrinsics
    from stairloc.inference.pipeline import Pipeline

    export_detector(rigged_ckpt, tmp_path / "det.onnx")
    pipe = Pipeline.from_files(detector=tmp_path / "det.onnx")
    rgb = np.full((120, 160, 3), 128, np.uint8)
    depth = np.full((120, 160), 2.0, np.float32)
    res = pipe.localize(rgb, depth, Intrinsics(100, 100, 80, 60, 160, 120))
    assert res.detection["class"] == "stair_up"
    assert res.to_json()["detection"]["direction_from_image"] == "up"


def test_val_json_and_plots(rigged_ckpt, tmp_path, capsys):
    data = make_dataset(tmp_path / "ds", n=3, size=64, names=tuple(NAMES))
    out = tmp_path / "val.json"
    assert main(["val", "--data", str(data), "--weights", str(rigged_ckpt), "--json", str(out),
                 "--plots", str(tmp_path / "plots")]) == 0
    m = json.loads(out.read_text())
    assert {"map50", "map50_95", "per_class", "precision", "recall", "ms_per_image"} <= set(m)
    assert [c["name"] for c in m["per_class"]] == NAMES and m["img"] == 64
    assert 0 <= m["map50_95"] <= m["map50"] <= 1
    assert (tmp_path / "plots" / "pr_curve.png").is_file()
    assert (tmp_path / "plots" / "confusion_matrix.png").is_file()
    assert "mAP50" in capsys.readouterr().out


def test_val_scores_an_exported_onnx_model_as_its_checkpoint(rigged_ckpt, tmp_path, capsys):
    data = make_dataset(tmp_path / "ds", n=4, size=64, names=tuple(NAMES))
    # Ground truth: the rigged model's own strongest box per image, so that it scores high and
    # a difference between the two runtimes would show.
    from stairloc.training.torch_detector import TorchDetector

    rigged = TorchDetector(rigged_ckpt)
    for img_path in sorted((tmp_path / "ds" / "train" / "images").glob("*.png")):
        det = rigged.detect(cv2.cvtColor(cv2.imread(str(img_path)), cv2.COLOR_BGR2RGB))
        x0, y0, x1, y1 = det.xyxy[int(np.argmax(det.conf))] / 64.0
        (img_path.parents[1] / "labels" / f"{img_path.stem}.txt").write_text(
            f"1 {(x0 + x1) / 2:.6f} {(y0 + y1) / 2:.6f} {x1 - x0:.6f} {y1 - y0:.6f}\n")
    onnx_path = tmp_path / "det.onnx"
    assert main(["export", "detector", "--weights", str(rigged_ckpt), "--out",
                 str(onnx_path)]) == 0
    runs = {}
    for name, weights in (("pt", rigged_ckpt), ("onnx", onnx_path)):
        out = tmp_path / f"{name}.json"
        assert main(["val", "--data", str(data), "--weights", str(weights), "--json",
                     str(out)]) == 0
        runs[name] = json.loads(out.read_text())
    assert runs["onnx"]["map50"] > 0.5
    for key in ("map50", "map50_95", "precision", "recall"):
        assert runs["onnx"][key] == pytest.approx(runs["pt"][key], abs=1e-3), key
    assert runs["onnx"]["weights"] == str(onnx_path) and runs["onnx"]["img"] == 64
    capsys.readouterr()
    # Two detectors, a precision without a bundle, nothing at all: one line each, exit 2.
    for argv in (["--weights", str(onnx_path), "--bundle", "default"],
                 ["--weights", str(onnx_path), "--precision", "int8"], []):
        assert main(["val", "--data", str(data), *argv]) == 2
        one_line_error(capsys)


def test_val_of_the_default_bundle_reproduces_its_model_card():
    """The shipped detector scored through onnxruntime, without its checkpoint: the model
    card's stairs-rf valid mAP@0.5 (0.535, from its best.pt checkpoint)."""
    from stairloc.training.validate import validate_checkpoint

    data = shared_path("datasets", "stairs-rf", "data.roboflow.yaml")
    m = validate_checkpoint(data, None, bundle="default", precision="fp32")
    assert m["map50"] == pytest.approx(0.535, abs=0.003)
    assert m["model_precision"] == "fp32" and m["img"] == 320


def test_augment_preview_and_convert(tmp_path):
    data = make_dataset(tmp_path / "ds", n=3, size=64)
    grid = tmp_path / "grid.png"
    assert main(["augment-preview", "--data", str(data), "--out", str(grid), "--n", "4",
                 "--img", "64"]) == 0
    assert cv2.imread(str(grid)).shape == (128, 128, 3)
    coco = {"images": [{"id": 1, "file_name": "0.png", "width": 64, "height": 64}],
            "categories": [{"id": 1, "name": "up"}],
            "annotations": [{"image_id": 1, "category_id": 1, "bbox": [8, 8, 16, 16]}]}
    (tmp_path / "c.json").write_text(json.dumps(coco))
    assert main(["convert", "coco", "--annotations", str(tmp_path / "c.json"), "--images",
                 str(tmp_path / "ds" / "train" / "images"), "--out", str(tmp_path / "conv")]) == 0
    assert (tmp_path / "conv" / "data.yaml").is_file()


def test_bad_detector_input_is_one_line(tmp_path, capsys, rigged_ckpt):
    (tmp_path / "bad.yaml").write_text("train: x\n")
    line = one_line_error(capsys, main(["train", "--data", str(tmp_path / "bad.yaml"),
                                         "--out", str(tmp_path / "r")]))
    assert "missing 'names'" in line and not (tmp_path / "r").exists()
    data = make_dataset(tmp_path / "ds", n=2, size=64)
    (tmp_path / "broken.pt").write_bytes(b"PK\x03\x04garbage")
    line = one_line_error(capsys, main(["train", "--data", str(data), "--weights",
                                         str(tmp_path / "broken.pt"), "--img", "64",
                                         "--out", str(tmp_path / "r")]))
    assert "broken.pt: not a readable torch checkpoint" in line
    line = one_line_error(capsys, main(["train", "--data", str(data), "--img", "100",
                                         "--out", str(tmp_path / "r")]))
    assert "--img 100: expected a multiple of 32" in line
    line = one_line_error(capsys, main(["val", "--data", str(data), "--weights",
                                         str(rigged_ckpt), "--split", "test"]))
    assert "no 'test' split" in line
    line = one_line_error(capsys, main(["detect", "--weights", str(tmp_path / "none.onnx"),
                                         "--source", str(tmp_path / "ds" / "train" / "images"),
                                         "--json",
                                         str(tmp_path / "o.json")]))
    assert "none.onnx: no such model file" in line
    mism = make_dataset(tmp_path / "three", n=2, size=64, names=("a", "b", "c"))
    line = one_line_error(capsys, main(["val", "--data", str(mism), "--weights",
                                         str(rigged_ckpt)]))
    assert "has 2 classes" in line
    assert not (tmp_path / "o.json").exists()


def test_a_batch_too_large_for_memory_is_a_clear_error(tmp_path, capsys, monkeypatch):
    from stairloc.training import trainer

    data = make_dataset(tmp_path / "ds", n=2, size=64)

    def boom(self, images, targets, generator):
        raise RuntimeError("DefaultCPUAllocator: can't allocate memory: you tried to allocate "
                           "123456789 bytes")

    monkeypatch.setattr(trainer.Trainer, "forward_backward", boom)
    line = one_line_error(capsys, main(["train", "--data", str(data), "--img", "64",
                                         "--batch", "2", "--workers", "0", "--out",
                                         str(tmp_path / "r")]))
    assert "--batch 2 does not fit in memory" in line
    assert not list((tmp_path / "r").glob("*.pt"))


def test_export_falls_back_to_a_float64_reference_only_when_fp32_differs(rigged_ckpt, tmp_path,
                                                                         monkeypatch):
    """Beyond the float32 tolerance, onnxruntime passes only if it is as close to a float64 torch
    run as torch's own float32 run is (a model with large activations rounds differently)."""
    from stairloc.export import detector as det_mod
    from stairloc.inference.common.errors import StairlocError

    report = det_mod.export_detector(rigged_ckpt, tmp_path / "a.onnx")
    assert report.float64_check is None  # the float32 check sufficed

    monkeypatch.setattr(det_mod, "TOLERANCE", 0.0)  # every float32 difference now "too big"
    report = det_mod.export_detector(rigged_ckpt, tmp_path / "b.onnx")
    torch_err, ort_err = report.float64_check
    assert 0 < torch_err < 1e-5 and ort_err <= 2 * torch_err
    assert (tmp_path / "b.onnx").is_file()

    monkeypatch.setattr(det_mod, "_float64_check", lambda *a: (1e-7, 1e-3))
    with pytest.raises(StairlocError, match=r"against float64: torch 1\.00e-07, onnxruntime"):
        det_mod.export_detector(rigged_ckpt, tmp_path / "c.onnx")
    assert not (tmp_path / "c.onnx").exists()
