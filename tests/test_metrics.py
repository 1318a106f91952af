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
