"""COCO-style detection metrics against values worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from stairloc.training.metrics import DetectionStats, average_precision, box_iou, match_image


def test_box_iou():
    iou = box_iou(np.array([[0, 0, 10, 10]]), np.array([[5, 0, 15, 10], [20, 20, 30, 30]]))
    np.testing.assert_allclose(iou, [[50 / 150, 0.0]])


def test_ap_with_one_false_positive_between_two_hits():
    # conf 0.9 hit, 0.8 miss, 0.7 hit, 2 ground-truth boxes: precision 1 up to recall 0.5,
    # then 2/3 up to recall 1 -> 101-point AP = (51 * 1 + 50 * 2/3) / 101.
    tp = np.array([[True], [False], [True]]).repeat(10, axis=1)
    ap, _, _ = average_precision(tp, np.array([0.9, 0.8, 0.7]), 2)
    assert ap[0] == pytest.approx((51 + 50 * 2 / 3) / 101)


def test_unreached_recall_counts_as_zero_precision():
    tp = np.ones((1, 10), bool)
    ap, _, _ = average_precision(tp, np.array([0.9]), 4)  # recall reaches 0.25 only
    assert ap[0] == pytest.approx(26 / 101)


def test_matching_uses_iou_thresholds_and_classes():
    gt = np.array([[0, 0, 10, 10]])
    pred = np.array([[0, 0, 10, 8], [0, 0, 10, 10]])  # IoU 0.8, 1.0
    tp = match_image(pred, np.array([0.9, 0.5]), np.array([0, 0]), gt, np.array([0]))
    # the more confident prediction takes the box at thresholds <= 0.8; above, the second does
    assert tp[0].tolist() == [True] * 7 + [False] * 3
    assert tp[1].tolist() == [False] * 7 + [True] * 3
    other = match_image(pred[:1], np.array([0.9]), np.array([1]), gt, np.array([0]))
    assert not other.any()


def test_stats_per_class_and_confusion():
    s = DetectionStats(2)
    s.add(np.array([[0, 0, 10, 10], [50, 50, 60, 60], [80, 80, 90, 90]]), [0.9, 0.8, 0.3],
          [0, 0, 1], np.array([[0, 0, 10, 10], [50, 50, 60, 60]]), [0, 1])
    m = s.compute()
    assert m["per_class"][0]["ap50"] == pytest.approx(1.0)   # class 0: one hit, best first
    assert m["per_class"][1]["ap50"] == pytest.approx(0.0)   # class 1: its box called class 0
    assert m["map50"] == pytest.approx(0.5)
    cm = np.array(m["confusion"])
    assert cm[0, 0] == 1 and cm[0, 1] == 1 and cm[1, 2] == 1   # rows predicted, cols true
    assert cm.sum() == 3


def test_yolov5_protocol_interpolates_the_envelope_and_closes_it_at_recall_one():
    # Same hit, miss, hit as above: the envelope is 1 up to recall 0.5 and 2/3 up to 1, then
    # YOLOv5 adds precision 0 at recall 1 after the last point (recall 1): area 0.5 + 0.5 * 2/3
    # less what the 0.01 grid's trapezoids lose at the two steps (about 0.005).
    tp = np.array([[True], [False], [True]]).repeat(10, axis=1)
    ap, _, _ = average_precision(tp, np.array([0.9, 0.8, 0.7]), 2, protocol="yolov5")
    assert ap[0] == pytest.approx(0.5 + 0.5 * 2 / 3, abs=0.01)
    # Recall stops at 0.5 (then a miss, precision 0.5): COCO's 101 points give 0 beyond it,
    # YOLOv5 a linear fall from the last precision (0.5) to 0 at recall 1.
    tp = np.array([[True], [False]]).repeat(10, axis=1)
    coco, _, _ = average_precision(tp, np.array([0.9, 0.8]), 2)
    v5, _, _ = average_precision(tp, np.array([0.9, 0.8]), 2, protocol="yolov5")
    assert coco[0] == pytest.approx(51 / 101)
    assert v5[0] == pytest.approx(0.5 + 0.5 * 0.5 * 0.5, abs=0.005)


def test_yolov5_matching_gives_each_prediction_only_its_best_box():
    # Ground truth A and B; prediction 1 (conf 0.9) overlaps A; prediction 2 (0.8) overlaps A
    # more than B. By confidence, 2 takes B once 1 has A; YOLOv5 gives 2 only A, taken.
    gt = np.array([[0, 0, 10, 10], [4, 0, 14, 10]], dtype=float)
    pred = np.array([[0, 0, 10, 10], [2, 0, 12, 10]], dtype=float)
    iou = box_iou(pred, gt)
    assert iou[1, 0] == iou[1, 1] and iou[1, 1] >= 0.5  # a tie broken by order: make it strict
    pred[1] = [1.5, 0, 11.5, 10]
    iou = box_iou(pred, gt)
    assert iou[1, 0] > iou[1, 1] >= 0.5
    conf, cls = np.array([0.9, 0.8]), np.zeros(2, int)
    coco = match_image(pred, conf, cls, gt, np.zeros(2, int))
    v5 = match_image(pred, conf, cls, gt, np.zeros(2, int), protocol="yolov5")
    assert coco[:, 0].tolist() == [True, True]
    assert v5[:, 0].tolist() == [True, False]


def test_multi_label_nms_gives_a_box_once_per_class_above_the_threshold():
    from stairloc.inference.detector import postprocess

    raw = np.array([[50, 50, 20, 20, 0.9, 0.6, 0.4],
                    [200, 50, 20, 20, 0.9, 0.999, 0.0005]])
    one = postprocess(raw, 0.001, 0.6)
    many = postprocess(raw, 0.001, 0.6, multi_label=True)
    assert sorted(one.cls.tolist()) == [0, 0]
    assert len(many.conf) == 3 and sorted(many.cls.tolist()) == [0, 0, 1]
    np.testing.assert_allclose(sorted(many.conf), [0.36, 0.54, 0.8991])
