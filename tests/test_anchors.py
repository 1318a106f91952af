"""AutoAnchor: the best possible recall of anchors on training boxes, new anchors where it is low,
and the trainer using them (stored in its checkpoint's weights, architecture and record)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stairloc.training.anchors import (
    MIN_RECALL,
    best_possible_recall,
    check_anchors,
    evolve_anchors,
    label_sizes,
)

#: YOLOv5's default anchors (pixels), P3 to P5.
DEFAULT = np.array([[[10, 13], [16, 30], [33, 23]], [[30, 61], [62, 45], [59, 119]],
                    [[116, 90], [156, 198], [373, 326]]], dtype=float)


def test_recall_counts_boxes_within_anchor_t_of_an_anchor():
    anchors = np.array([[10.0, 10.0]])
    # 10/39 is inside the ratio 4, 10/41 is not.
    bpr, per_box = best_possible_recall(np.array([[10, 10], [39, 10], [41, 10.0]]), anchors, 4.0)
    assert bpr == pytest.approx(2 / 3) and per_box == pytest.approx(2 / 3)


def test_strips_no_default_anchor_fits_get_anchors_that_fit_them():
    rng = np.random.default_rng(0)
    strips = np.column_stack((rng.uniform(150, 300, 400), rng.uniform(6, 14, 400)))
    assert best_possible_recall(strips, DEFAULT.reshape(-1, 2), 4.0)[0] < 0.2
    new, record = check_anchors(DEFAULT, strips, 4.0)
    assert new is not None and new.shape == DEFAULT.shape and record["replaced"]
    assert record["recall_before"] < 0.2 and record["recall_after"] >= MIN_RECALL
    areas = new.reshape(-1, 2).prod(axis=1)
    assert np.all(np.diff(areas) >= 0)                  # small to large over the levels
    assert best_possible_recall(strips, new.reshape(-1, 2), 4.0)[0] == record["recall_after"]
    # Deterministic for a seed.
    np.testing.assert_array_equal(evolve_anchors(strips, 9, 4.0, seed=1),
                                  evolve_anchors(strips, 9, 4.0, seed=1))


def test_boxes_the_default_anchors_fit_keep_them():
    rng = np.random.default_rng(1)
    boxes = rng.uniform(20, 300, (300, 2))
    new, record = check_anchors(DEFAULT, boxes, 4.0)
    assert new is None and not record["replaced"] and record["recall_before"] >= MIN_RECALL


def test_label_sizes_are_pixels_at_the_training_size():
    from types import SimpleNamespace

    item = SimpleNamespace(size=(640, 320), boxes=np.array([[0, 0.5, 0.5, 0.5, 0.25]]))
    np.testing.assert_allclose(label_sizes([item], 320), [[160.0, 40.0]])


def test_the_trainer_trains_with_new_anchors_and_keeps_them(tmp_path):
    torch = pytest.importorskip("torch")
    pytest.importorskip("kornia")
    from stairloc.training.checkpoint import load_detector
    from stairloc.training.trainer import TrainArgs, Trainer, train

    from yolo_helpers import fast_hyp, make_dataset

    data = make_dataset(tmp_path / "ds", n=4, size=64)
    for k, label in enumerate(sorted((tmp_path / "ds" / "train" / "labels").glob("*.txt"))):
        label.write_text(f"0 0.5 {0.3 + 0.1 * k:.2f} 0.9 0.04\n1 0.5 0.8 0.8 0.05\n"
                         f"1 0.45 0.1 0.7 0.06\n")          # 12 strips over 20:1
    hyp = fast_hyp(tmp_path / "hyp.yaml", 2)
    args = TrainArgs(data=str(data), img=64, epochs=1, batch=2, workers=0, hyp=str(hyp),
                     out=str(tmp_path / "run"))
    tr = Trainer(args)
    head = tr.model.detect
    px = (head.anchors * head.stride.view(-1, 1, 1)).numpy()
    assert tr.autoanchor["replaced"] and tr.autoanchor["recall_before"] < 0.5
    np.testing.assert_allclose(px, tr.autoanchor["anchors_px"], rtol=1e-5)
    np.testing.assert_allclose(np.array(tr.model.arch["anchors"]).reshape(px.shape), px,
                               atol=0.01)
    train(TrainArgs(data=str(data), img=64, epochs=1, batch=2, workers=0, hyp=str(hyp),
                    out=str(tmp_path / "run2")))
    model, info = load_detector(Path(tmp_path / "run2" / "last.pt"))
    assert info["autoanchor"]["replaced"]
    loaded = (model.detect.anchors * model.detect.stride.view(-1, 1, 1)).numpy()
    np.testing.assert_allclose(loaded, info["autoanchor"]["anchors_px"], rtol=1e-5)
    # With autoanchor off the anchors stay the architecture's.
    off = fast_hyp(tmp_path / "off.yaml", 2, autoanchor="false")
    tr_off = Trainer(TrainArgs(data=str(data), img=64, epochs=1, batch=2, workers=0,
                               hyp=str(off), out=str(tmp_path / "run3")))
    assert tr_off.autoanchor is None
    assert torch.allclose(tr_off.model.detect.anchors * tr_off.model.detect.stride.view(-1, 1, 1),
                          torch.tensor(DEFAULT, dtype=torch.float32))
