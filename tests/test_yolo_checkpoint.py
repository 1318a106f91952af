"""YOLOv5 model and checkpoints: architecture sizes, the restricted unpickler, official parity,
fine-tuning transfer, bad checkpoints."""

from __future__ import annotations

import io
import os
import zipfile

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from stairloc.inference.common.errors import ModelFormatError  # noqa: E402
from stairloc.training.checkpoint import (  # noqa: E402
    load_detector,
    read_checkpoint,
    save_checkpoint,
    transfer_weights,
)
from stairloc.training.yolo_model import YoloV5, count_parameters, load_arch  # noqa: E402

from conftest import REFERENCE_RTOL, reference_error, shared_path  # noqa: E402


def test_architecture_sizes_match_the_official_models():
    n = YoloV5(load_arch("yolov5n", 80))
    assert count_parameters(n) == 1_872_157
    assert n.stride.tolist() == [8.0, 16.0, 32.0]
    assert count_parameters(n.fuse()) == 1_867_405
    assert count_parameters(YoloV5(load_arch("yolov5s", 80))) == 7_235_389


def test_fusion_keeps_the_outputs():
    torch.manual_seed(0)
    model = YoloV5(load_arch("yolov5n", 2)).eval()
    for m in model.modules():  # non-trivial BN statistics
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.2, 0.2)
            m.running_var.uniform_(0.5, 1.5)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        before = model(x)
        after = model.fuse()(x)
    assert before.shape == (1, 3 * (8 * 8 + 4 * 4 + 2 * 2), 7)
    assert torch.allclose(before, after, atol=1e-4, rtol=1e-5)


def _ckpt_with(payload: object) -> bytes:
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


class _Evil:
    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


def test_a_pickle_that_calls_a_function_is_refused_and_nothing_runs(tmp_path):
    marker = tmp_path / "pwned"
    bad = tmp_path / "evil.pt"
    bad.write_bytes(_ckpt_with({"model": _Evil(str(marker)), "epoch": 1}))
    with pytest.raises(ModelFormatError, match=r"refusing to load '(posix|os)\.system'"):
        load_detector(bad)
    assert not marker.exists()
    # eval smuggled through builtins is refused the same way
    class _Eval:
        def __reduce__(self):
            return (eval, (f"open({str(marker)!r}, 'w')",))
    bad.write_bytes(_ckpt_with({"model": _Eval()}))
    with pytest.raises(ModelFormatError, match=r"refusing to load '(__builtin__|builtins)\.eval'"):
        read_checkpoint(bad)
    assert not marker.exists()


def test_corrupt_truncated_and_foreign_checkpoints_are_refused(tmp_path):
    good = tmp_path / "good.pt"
    model = YoloV5(load_arch("yolov5n", 2), ["a", "b"])
    save_checkpoint(good, {"arch": model.arch, "names": model.names,
                           "model": model.state_dict()})
    data = good.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFormatError, match=r"trunc\.pt: not a readable torch checkpoint"):
        load_detector(tmp_path / "trunc.pt")
    (tmp_path / "text.pt").write_text("hello")
    with pytest.raises(ModelFormatError, match=r"text\.pt: not a torch checkpoint \(torch\.save "
                                               r"writes a zip archive; this file starts with "
                                               r"bytes 68656c6c\)"):
        load_detector(tmp_path / "text.pt")
    (tmp_path / "empty.pt").write_bytes(b"")
    with pytest.raises(ModelFormatError, match=r"empty\.pt: an empty file"):
        load_detector(tmp_path / "empty.pt")
    import pickle
    (tmp_path / "legacy.pt").write_bytes(pickle.dumps({"model": 1}, protocol=2))
    with pytest.raises(ModelFormatError, match=r"legacy\.pt: a legacy \(before torch 1\.6\)"):
        load_detector(tmp_path / "legacy.pt")
    # M-LSD-like state dict: a dict without a model
    (tmp_path / "sd.pt").write_bytes(_ckpt_with({"backbone.w": torch.zeros(2)}))
    with pytest.raises(ModelFormatError, match="not a YOLOv5 detection model"):
        load_detector(tmp_path / "sd.pt")
    # project checkpoint whose weights belong to another size
    s = YoloV5(load_arch("yolov5s", 2))
    save_checkpoint(tmp_path / "mixed.pt", {"arch": model.arch, "names": ["a", "b"],
                                            "model": s.state_dict()})
    with pytest.raises(ModelFormatError, match="weights do not fit the architecture: wrong shape"):
        load_detector(tmp_path / "mixed.pt")
    loaded, _ = load_detector(good)
    assert loaded.names == ["a", "b"] and not loaded.training
    assert zipfile.is_zipfile(good)


def test_finetuning_to_another_nc_keeps_all_but_the_class_outputs():
    torch.manual_seed(0)
    src = YoloV5(load_arch("yolov5n", 80))
    dst = YoloV5(load_arch("yolov5n", 2), ["down", "up"])
    fresh = {k: v.clone() for k, v in dst.state_dict().items()}
    whole, partial = transfer_weights(dst, src)
    assert partial == 6 and whole == len(dst.state_dict()) - 6
    for i in range(3):
        w_src = src.state_dict()[f"model.24.m.{i}.weight"].view(3, 85, -1)
        w_dst = dst.state_dict()[f"model.24.m.{i}.weight"].view(3, 7, -1)
        assert torch.equal(w_dst[:, :5], w_src[:, :5])          # box + objectness copied
        assert torch.equal(w_dst[:, 5:], fresh[f"model.24.m.{i}.weight"].view(3, 7, -1)[:, 5:])
    key = "model.0.conv.weight"
    assert torch.equal(dst.state_dict()[key], src.state_dict()[key])


def test_a_fresh_head_copies_nothing_of_a_head_with_other_classes():
    torch.manual_seed(0)
    src = YoloV5(load_arch("yolov5n", 80))
    dst = YoloV5(load_arch("yolov5n", 2), ["down", "up"])
    fresh = {k: v.clone() for k, v in dst.state_dict().items()}
    whole, partial = transfer_weights(dst, src, head_rows=False)
    assert partial == 0 and whole == len(dst.state_dict()) - 6
    for i in range(3):
        for part in ("weight", "bias"):
            key = f"model.24.m.{i}.{part}"
            assert torch.equal(dst.state_dict()[key], fresh[key])
    key = "model.23.cv3.conv.weight"
    assert torch.equal(dst.state_dict()[key], src.state_dict()[key])


def test_official_yolov5n_matches_the_reference():
    weights = shared_path("weights", "yolov5n.pt")
    ref = np.load(shared_path("reference", "yolov5n_coco_ref.npz"))
    model, info = load_detector(weights)
    assert len(model.names) == 80 and model.names[0] == "person" and info["img"] == 640
    with torch.no_grad():
        for key in ("bus", "stairs"):
            raw = model(torch.from_numpy(ref[f"{key}_input"])).numpy()
            assert max(_yolo_errors(raw, ref[f"{key}_raw_output"])) <= REFERENCE_RTOL


def _yolo_errors(raw, ref) -> tuple[float, float]:
    """Deviation of the raw output's boxes (pixels) and scores (0-1), each over its own range."""
    return reference_error(raw[..., :4], ref[..., :4]), reference_error(raw[..., 4:], ref[..., 4:])


def test_the_yolo_reference_bound_catches_a_small_weight_change():
    weights = shared_path("weights", "yolov5n.pt")
    ref = np.load(shared_path("reference", "yolov5n_coco_ref.npz"))
    model, _ = load_detector(weights)
    head = [p for p in model.parameters() if p.dim() == 4][-1]
    with torch.no_grad():
        head.mul_(1.001)
        raw = model(torch.from_numpy(ref["bus_input"])).numpy()
    assert max(_yolo_errors(raw, ref["bus_raw_output"])) > 5 * REFERENCE_RTOL


def test_official_yolov5n_detections_match_the_reference():
    from stairloc.inference.frames import read_rgb
    from stairloc.training.torch_detector import TorchDetector

    weights = shared_path("weights", "yolov5n.pt")
    ref = np.load(shared_path("reference", "yolov5n_coco_ref.npz"))
    det = TorchDetector(weights).detect(read_rgb(shared_path("reference", "bus.jpg")))
    expected = ref["bus_detections_xyxy_conf_cls"]
    assert len(det) == len(expected) == 4
    np.testing.assert_allclose(det.xyxy.round(), expected[:, :4], atol=1)
    np.testing.assert_allclose(det.conf, expected[:, 4], atol=1e-3)
    assert det.cls.tolist() == expected[:, 5].astype(int).tolist()
    stairs = shared_path("datasets", "stairs-rf", "valid", "images", str(ref["stairs_image_name"]))
    assert len(TorchDetector(weights).detect(read_rgb(stairs))) == len(
        ref["stairs_detections_xyxy_conf_cls"])


def test_pickle_module_allowlist_keeps_plain_data(tmp_path):
    path = tmp_path / "plain.pt"
    path.write_bytes(_ckpt_with({"a": {1, 2}, "b": [1.5, "x"], "t": torch.arange(3)}))
    ck = read_checkpoint(path)
    assert ck["a"] == {1, 2} and ck["b"] == [1.5, "x"] and ck["t"].tolist() == [0, 1, 2]
