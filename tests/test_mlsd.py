"""M-LSD-tiny: the official weights load strictly, match the reference, and export to ONNX."""

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from stairloc.inference.common.errors import ModelFormatError  # noqa: E402
from stairloc.inference.lines.mlsd import (  # noqa: E402
    MLSDOnnxLineDetector,
    mlsd_decode,
    mlsd_preprocess,
)
from stairloc.inference.parity import line_coverage  # noqa: E402
from stairloc.training.mlsd import MLSDTiny, load_mlsd_tiny  # noqa: E402

from conftest import REFERENCE_RTOL, reference_error, shared_path  # noqa: E402


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest endpoint distance after pairing each segment with its nearest in the other set."""
    cost = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2)
    return float(max(cost.min(axis=1).max(), cost.min(axis=0).max()))


def test_state_dict_layout_matches_the_official_file(mlsd_weights):
    official = torch.load(mlsd_weights, map_location="cpu", weights_only=True)
    ours = MLSDTiny().state_dict()
    assert list(ours) == list(official)
    assert all(ours[k].shape == official[k].shape for k in ours)
    assert sum(v.numel() for k, v in official.items() if "running" not in k
               and "num_batches" not in k) == 620_208


def test_raw_output_matches_the_reference(mlsd_weights, mlsd_reference):
    ref = np.load(mlsd_reference)
    model = load_mlsd_tiny(mlsd_weights)
    with torch.no_grad():
        out = model(torch.from_numpy(ref["random_input"])).numpy()
    assert out.shape == (1, 9, 256, 256)
    assert reference_error(out, ref["random_output"]) <= REFERENCE_RTOL


def test_the_reference_bound_catches_a_small_weight_change(mlsd_weights, mlsd_reference):
    """0.1% on the last layer's weights (the change that moves the output least) fails it."""
    ref = np.load(mlsd_reference)
    model = load_mlsd_tiny(mlsd_weights)
    last = [p for p in model.parameters() if p.dim() == 4][-1]
    with torch.no_grad():
        last.mul_(1.001)
        out = model(torch.from_numpy(ref["random_input"])).numpy()
    assert reference_error(out, ref["random_output"]) > 5 * REFERENCE_RTOL


def _reference_picture(ref):
    path = shared_path("datasets", "stairs-rf", "valid", "images", str(ref["image_name"]))
    return cv2.imread(str(path))[:, :, ::-1].copy()


def test_decoded_segments_match_the_reference_picture(mlsd_weights, mlsd_reference):
    ref = np.load(mlsd_reference)
    rgb = _reference_picture(ref)
    model = load_mlsd_tiny(mlsd_weights)
    with torch.no_grad():
        tp = model(torch.from_numpy(mlsd_preprocess(rgb, 512))).numpy()[0]
    seg = mlsd_decode(tp, (rgb.shape[1], rgb.shape[0]))
    expected = ref["image_lines_xyxy"]
    assert len(seg) == len(expected) == 135
    assert _match(seg.xyxy, expected) <= 0.5


def test_onnx_export_is_one_file_with_metadata_and_matches(mlsd_onnx, mlsd_weights,
                                                           mlsd_reference):
    onnx = pytest.importorskip("onnx")
    model = onnx.load(str(mlsd_onnx), load_external_data=False)
    assert all(t.data_location != onnx.TensorProto.EXTERNAL for t in model.graph.initializer)
    assert sorted(p.name for p in mlsd_onnx.parent.iterdir()) == [mlsd_onnx.name]
    assert max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")) >= 17
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["input_size"] == "512" and "127.5" in meta["input_format"]
    assert model.graph.input[0].name == "image"

    # Dynamic batch: two different images in one run, each equal to its own torch output.
    ref = np.load(mlsd_reference)
    rgb = _reference_picture(ref)
    x = np.concatenate([ref["random_input"], mlsd_preprocess(rgb, 512)])
    det = MLSDOnnxLineDetector(mlsd_onnx)
    got = det.raw(x)
    with torch.no_grad():
        want = load_mlsd_tiny(mlsd_weights)(torch.from_numpy(x)).numpy()
    diff = np.abs(got - want)
    # The centre-logit map, which selects the segments, within 1e-3; every map within 1e-4 of
    # its range (float32 summation order differs between runtimes; see export/mlsd.py).
    assert diff[:, 0].max() <= 1e-3
    assert diff.max() <= 1e-4 * np.abs(want).max()
    # The runtime's own pre-processing and decoding give the reference segments.
    seg = det.detect(rgb)
    assert len(seg) == 135 and _match(seg.xyxy, ref["image_lines_xyxy"]) <= 0.5


def test_onnx_runtime_maps_a_roi_back_to_full_image_pixels(mlsd_onnx, mlsd_reference):
    from stairloc.inference.lines.base import detect_in_roi

    rgb = _reference_picture(np.load(mlsd_reference))
    det = MLSDOnnxLineDetector(mlsd_onnx)
    roi = (100, 60, 356, 316)
    seg = detect_in_roi(det, rgb, roi)
    crop_seg = det.detect(np.ascontiguousarray(rgb[60:316, 100:356]))
    assert len(seg) == len(crop_seg) > 0
    np.testing.assert_allclose(seg.xyxy, crop_seg.xyxy + [100, 60, 100, 60], atol=1e-4)


def test_wrong_files_are_refused(tmp_path, mlsd_onnx):
    bad = tmp_path / "x.pth"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ModelFormatError, match=r"x\.pth"):
        load_mlsd_tiny(bad)
    other = tmp_path / "other.pth"
    torch.save({"conv.weight": torch.zeros(3, 3)}, other)
    with pytest.raises(ModelFormatError, match="not an M-LSD-tiny state_dict"):
        load_mlsd_tiny(other)
    with pytest.raises(ModelFormatError, match="not an M-LSD model"):
        from stairloc.inference.detector import YoloOnnxDetector  # noqa: F401
        MLSDOnnxLineDetector(_tiny_onnx(tmp_path, (1, 3, 64, 64), (1, 10, 7)))
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(ModelFormatError, match=r"junk\.onnx"):
        MLSDOnnxLineDetector(junk)


def test_export_writes_nothing_when_the_weights_are_wrong(tmp_path):
    from stairloc.export.mlsd import export_mlsd

    bad = tmp_path / "bad.pth"
    torch.save({"w": torch.zeros(1)}, bad)
    out = tmp_path / "out.onnx"
    with pytest.raises(ModelFormatError):
        export_mlsd(bad, out)
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def _tiny_onnx(tmp_path, in_shape, out_shape):
    from onnx_models import constant_output_model

    path = tmp_path / "tiny.onnx"
    path.write_bytes(constant_output_model(in_shape, np.zeros(out_shape, np.float32)))
    return path


def test_a_dynamic_export_runs_at_the_size_the_config_gives(mlsd_dynamic_onnx, mlsd_reference):
    from stairloc.inference.lines.mlsd import MLSDDecodeConfig

    onnx = pytest.importorskip("onnx")
    path = mlsd_dynamic_onnx
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert meta["input_size"] == "dynamic"
    ref = np.load(mlsd_reference)
    rgb = _reference_picture(ref)
    # At 512 it is the published model: the reference picture's 135 segments.
    at512 = MLSDOnnxLineDetector(path, MLSDDecodeConfig(input_size=512, min_input_size=512))
    assert at512.dynamic and at512.input_size == 512
    seg = at512.detect(rgb)
    assert len(seg) == 135 and _match(seg.xyxy, ref["image_lines_xyxy"]) <= 0.5
    # By default a region at its own resolution: the 416 x 416 photo at 416.
    assert MLSDOnnxLineDetector(path).prepare(rgb)[0].shape == (1, 4, 416, 416)
    # At 256 for every region: a quarter of 512's work, most of the long lines still found.
    at256 = MLSDOnnxLineDetector(path, MLSDDecodeConfig(input_size=256))
    assert (at256.min_input_size, at256.input_size) == (256, 256)
    x, _ = at256.prepare(rgb)
    assert x.shape == (1, 4, 256, 256) and at256.raw(x).shape == (1, 9, 128, 128)
    want = ref["image_lines_xyxy"]
    long = want[np.hypot(want[:, 2] - want[:, 0], want[:, 3] - want[:, 1]) > 80]
    points, covered = line_coverage(long, at256.detect(rgb).xyxy, 3.0)
    assert covered >= 0.6 * points


def test_bench_mlsd_input_scores_smaller_inputs_against_512(mlsd_dynamic_onnx, mlsd_onnx,
                                                           tmp_path, capsys):
    import json
    import shutil

    from stairloc.cli import main

    valid = shared_path("datasets", "stairs-rf", "valid")
    for sub in ("images", "labels"):
        (tmp_path / "ds" / sub).mkdir(parents=True)
    for image in sorted((valid / "images").iterdir())[:3]:
        shutil.copy(image, tmp_path / "ds" / "images")
        shutil.copy(valid / "labels" / (image.stem + ".txt"), tmp_path / "ds" / "labels")
    data = tmp_path / "data.yaml"
    data.write_text(f"path: {tmp_path / 'ds'}\nval: images\nnames: [stair_down, stair_up]\n")
    out = tmp_path / "r.json"
    assert main(["bench", "mlsd-input", "--lines", str(mlsd_dynamic_onnx), "--data", str(data),
                 "--sizes", "512,256,region", "--json", str(out)]) == 0
    rows = {r["input"]: r for r in json.loads(out.read_text())["rows"]}
    assert rows["512"]["coverage"] == 1.0 and rows["512"]["reference_points"] > 100
    assert rows["256"]["input_side_median"] == 256
    assert 0.3 < rows["256"]["coverage"] < 1.0 and 0.3 < rows["region"]["coverage"] < 1.0
    assert "long lines of 512 kept" in capsys.readouterr().out
    # A model of a fixed size cannot be run at others: one line, exit 2.
    assert main(["bench", "mlsd-input", "--lines", str(mlsd_onnx), "--data", str(data)]) == 2
    err = capsys.readouterr().err
    assert "exported at a fixed size" in err and "Traceback" not in err
