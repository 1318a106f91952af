"""YOLOv5-format detector runtime: letterbox and NMS as the reference, ONNX models, pipeline ROI."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.common.errors import ModelFormatError
from stairloc.inference.detector import YoloOnnxDetector, letterbox, nms, postprocess

from conftest import shared_path
from onnx_models import constant_output_model, names_metadata, yolo_rows

pytest.importorskip("onnx")


def test_letterbox_and_postprocess_match_the_reference():
    import cv2

    ref = np.load(shared_path("reference", "yolov5n_coco_ref.npz"))
    img = cv2.imread(str(shared_path("reference", "bus.jpg")))[:, :, ::-1]
    x, lb = letterbox(img, 640)
    x = x.astype(np.float32).transpose(2, 0, 1)[None] / 255.0
    assert np.abs(x - ref["bus_input"]).max() == 0.0
    det = postprocess(ref["bus_raw_output"][0], float(ref["conf_thr"]), float(ref["iou_thr"]))
    got = np.column_stack([np.round(lb.to_image(det.xyxy, img.shape[1], img.shape[0])),
                           det.conf, det.cls])
    np.testing.assert_allclose(got, ref["bus_detections_xyxy_conf_cls"], atol=1e-5)


def test_nms_is_class_aware():
    rows = yolo_rows([(100, 100, 50, 50), (102, 101, 50, 50), (101, 100, 50, 50)],
                     [0.9, 0.8, 0.7], [0, 0, 1], nc=2)[0]
    det = postprocess(rows, 0.25, 0.45)
    assert sorted(det.cls.tolist()) == [0, 1]            # the overlapping same-class box is gone
    keep = nms(np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30.0]]),
               np.array([0.5, 0.9, 0.1]), 0.5)
    assert keep.tolist() == [1, 2]


def _greedy_nms(boxes, scores, thr):
    order = list(np.argsort(-scores, kind="stable"))
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        x0 = np.maximum(boxes[i, 0], boxes[order, 0])
        y0 = np.maximum(boxes[i, 1], boxes[order, 1])
        x1 = np.minimum(boxes[i, 2], boxes[order, 2])
        y1 = np.minimum(boxes[i, 3], boxes[order, 3])
        inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
        area = lambda b: (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])  # noqa: E731
        iou = inter / (area(boxes[i]) + area(boxes[order]) - inter)
        order = [j for j, v in zip(order, iou, strict=True) if v <= thr]
    return keep


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 60), st.integers(0, 10_000), st.floats(0.1, 0.9))
def test_nms_keeps_what_greedy_suppression_keeps(n, seed, thr):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 200, (n, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(2, 80, (n, 2))], axis=1)
    scores = rng.permutation(n).astype(np.float64) / max(n, 1) + 0.01  # distinct
    assert nms(boxes, scores, thr).tolist() == _greedy_nms(boxes, scores, thr)


def _detector_file(tmp_path, rows, names, size=320):
    path = tmp_path / "det.onnx"
    path.write_bytes(constant_output_model((1, 3, size, size), rows,
                                           names_metadata(names, size)))
    return path


def test_onnx_detector_maps_boxes_to_image_pixels(tmp_path):
    # A 640x480 image letterboxed to 320: scale 0.5, 40 px of padding on top.
    rows = yolo_rows([(160, 160, 100, 60)], [0.9], [1], nc=2)
    det = YoloOnnxDetector(_detector_file(tmp_path, rows, ["stair_down", "stair_up"]))
    assert det.names == ["stair_down", "stair_up"] and det.input_size == 320
    out = det.detect(np.zeros((480, 640, 3), np.uint8))
    np.testing.assert_allclose(out.xyxy, [[220, 180, 420, 300]], atol=1e-6)
    assert out.cls.tolist() == [1]


def test_wrong_kind_of_model_is_refused(tmp_path):
    path = tmp_path / "mlsd_like.onnx"
    path.write_bytes(constant_output_model((1, 4, 64, 64), np.zeros((1, 9, 32, 32), np.float32)))
    with pytest.raises(ModelFormatError, match="not a YOLOv5-format detector"):
        YoloOnnxDetector(path)
    with pytest.raises(ModelFormatError, match="no such file"):
        YoloOnnxDetector(tmp_path / "missing.onnx")


def test_pipeline_uses_the_detector_box_and_its_direction_class(tmp_path):
    from stairloc.data.synth.render import CameraSpec, render
    from stairloc.data.synth.staircase import StairSpec
    from stairloc.inference.geometry.gravity import ground_frame_from_gravity
    from stairloc.inference.pipeline import Pipeline

    frame = render(StairSpec("up", origin_xy=(0.0, 2.5)), CameraSpec())
    # A box around the staircase, in 640-input pixels (the 640x480 frame is padded by 80 on top).
    rows = yolo_rows([(320, 80 + 250, 260, 200)], [0.95], [1], nc=2)
    path = tmp_path / "det.onnx"
    path.write_bytes(constant_output_model((1, 3, 640, 640), rows,
                                           names_metadata(["stair_down", "stair_up"], 640)))
    pipe = Pipeline.from_files(detector=path)
    res = pipe.localize(frame.rgb, frame.depth, frame.intrinsics,
                        frame=ground_frame_from_gravity(frame.gravity_camera, 0.7))
    assert res.detected, res.reason
    x0, y0, x1, y1 = res.roi
    assert (x0, y0, x1, y1) == (177, 140, 463, 360)      # the box plus a 5% margin
    seg = res.segments.xyxy
    assert (seg[:, [0, 2]] >= x0 - 1).all() and (seg[:, [1, 3]] <= y1 + 1).all()
    record = res.to_json()
    assert record["detection"]["direction_from_image"] == "up" and record["direction"] == "up"
    assert "direction_from_image" not in record          # once, inside detection
    assert record["detection"]["class"] == "stair_up"


def test_pipeline_reports_when_the_detector_finds_nothing(tmp_path):
    from stairloc.data.synth.render import CameraSpec, render
    from stairloc.data.synth.staircase import StairSpec
    from stairloc.inference.pipeline import Pipeline

    frame = render(StairSpec("up"), CameraSpec(intrinsics=CameraSpec().intrinsics))
    path = tmp_path / "empty.onnx"
    path.write_bytes(constant_output_model((1, 3, 320, 320), np.zeros((1, 10, 7), np.float32)))
    pipe = Pipeline.from_files(detector=path)
    import dataclasses

    # Depth shows this flight's treads going up: they give the region.
    res = pipe.localize(frame.rgb, frame.depth, frame.intrinsics)
    assert res.detected and res.detection["source"] == "depth-rise"
    assert res.estimate.direction == "up"
    pipe.config = dataclasses.replace(pipe.config, rise=dataclasses.replace(
        pipe.config.rise, enabled=False))
    res = pipe.localize(frame.rgb, frame.depth, frame.intrinsics)
    assert not res.detected and "detector found no staircase" in res.reason
    # With detector.whole_image_on_miss the whole image is the region then, and this plain
    # flight is found in it.
    pipe.config = dataclasses.replace(pipe.config, detector=dataclasses.replace(
        pipe.config.detector, whole_image_on_miss=True))
    res = pipe.localize(frame.rgb, frame.depth, frame.intrinsics)
    assert res.detected and res.detection == {"source": "whole-image"}
    assert res.estimate.direction == "up"


def test_nchw_from_uint8_matches_the_obvious_conversion():
    from stairloc.inference.lines.mlsd import mlsd_preprocess
    from stairloc.inference.tensor import nchw_from_uint8

    img = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    want = img.astype(np.float32).transpose(2, 0, 1)[None] / 127.5 - 1.0
    got = nchw_from_uint8(img, 1 / 127.5, -1.0)
    assert got.shape == (1, 3, 48, 64) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=2e-7)
    # M-LSD's input: the resized image and a fourth channel of ones, all scaled x / 127.5 - 1.
    x = mlsd_preprocess(img, 32)
    assert x.shape == (1, 4, 32, 32)
    np.testing.assert_allclose(x[0, 3], 1 / 127.5 - 1.0)
    assert x[0, :3].min() >= -1.0 and x[0, :3].max() <= 1.0
