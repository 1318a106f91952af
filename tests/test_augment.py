"""Augmentation: every geometric transform keeps a drawn rectangle inside its box; photometric
ones leave boxes alone and stay in range; the training config rejects bad values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")
pytest.importorskip("kornia")

from stairloc.data import geometric as geo  # noqa: E402
from stairloc.data.augment import DeviceAugment, fliplr, polygon_masks  # noqa: E402
from stairloc.data.augment_config import Affine, AugmentConfig, Crop  # noqa: E402
from stairloc.inference.common.errors import ConfigError  # noqa: E402
from stairloc.training.train_config import load_train_config  # noqa: E402

S = 96


def _scene(rng, size=S, k=0):
    """Dark image with one rectangle of colour (255, 60 k, 0); its box, class k, pixel edges."""
    img = np.zeros((size, size, 3), np.uint8)
    w, h = rng.integers(12, size // 2, 2)
    x0, y0 = rng.integers(0, size - w), rng.integers(0, size - h)
    img[y0:y0 + h, x0:x0 + w] = (255, 60 * k, 0)
    return img, np.array([[k, x0, y0, x0 + w, y0 + h]], dtype=np.float64)


def _check_inside(img: np.ndarray, boxes: np.ndarray, tol: float = 1.5, n: int = 1,
                  max_zoom: float = 1.5, original_area: float = S * S) -> None:
    """Each rectangle's pixels lie in its box, which it fills; a rectangle whose box was dropped
    shows less than the share of itself that a box needs to survive."""
    # Rectangles have no blue; a blend with the grey (114) fill beyond a shifted image does, and
    # its green-to-red ratio could pass for another rectangle's.
    bright = (img[..., 0] > 200) & (img[..., 2] < 20)
    ident = np.rint(img[..., 1] / np.maximum(img[..., 0], 1.0) * 255.0 / 60.0)  # blend-safe
    for k in range(n):
        ys, xs = np.nonzero(bright & (ident == k))
        mine = boxes[boxes[:, 0] == k]
        if len(mine) == 0:
            assert len(xs) <= geo.MIN_AREA_KEPT * original_area * max_zoom ** 2 + 2 * S
            continue
        assert len(mine) == 1
        _, x0, y0, x1, y1 = mine[0]
        cx, cy = xs + 0.5, ys + 0.5
        inside = (cx >= x0 - tol) & (cx <= x1 + tol) & (cy >= y0 - tol) & (cy <= y1 + tol)
        assert inside.all(), f"{(~inside).sum()} pixels of rectangle {k} outside its box"
        core = bright[int(np.ceil(y0 + tol)):int(y1 - tol), int(np.ceil(x0 + tol)):int(x1 - tol)]
        if core.size:
            assert core.mean() > 0.95, "box is not covered by its rectangle"


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_scale_translate_keeps_rectangles_in_boxes(seed):
    rng = np.random.default_rng(seed)
    img, boxes = _scene(rng)
    img, boxes = geo.letterbox_boxes(img, boxes, S)
    out, ob = geo.scale_translate(img, boxes, S, Affine(p=1, scale=0.5, translate=0.2), rng)
    _check_inside(out, ob)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_crop_keeps_rectangles_in_boxes(seed):
    rng = np.random.default_rng(seed)
    img, boxes = _scene(rng)
    out, ob = geo.random_crop(img, boxes, Crop(p=1, min_side=0.5), rng)
    _check_inside(out, ob)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_mosaic_then_affine_keeps_rectangles_in_boxes(seed):
    rng = np.random.default_rng(seed)
    scenes = [_scene(rng, int(rng.integers(40, S + 1)), k) for k in range(4)]
    canvas, boxes = geo.mosaic([s[0] for s in scenes], [s[1] for s in scenes], S, rng)
    areas = [float((b[0, 3] - b[0, 1]) * (b[0, 4] - b[0, 2])) for _, b in scenes]
    _check_inside(canvas, boxes, tol=0.01, n=4, max_zoom=1.0, original_area=max(areas))
    out, ob = geo.scale_translate(canvas, boxes, S, Affine(p=1, scale=0.5, translate=0.1), rng)
    _check_inside(out, ob, n=4, original_area=max(areas))


def test_boxes_mostly_cut_away_are_dropped():
    img = np.zeros((S, S, 3), np.uint8)
    boxes = np.array([[0, 0, 0, 20, 20]], float)
    kept = geo.clip_and_filter(boxes - [0, 19, 0, 19, 0], np.array([400.0]), S, S)
    assert len(kept) == 0  # 1 px of 20 left
    # Half of it left (10 x 20 of 20 x 20) is kept, clipped to the image.
    half = geo.clip_and_filter(boxes - [0, 10, 0, 10, 0], np.array([400.0]), S, S)
    np.testing.assert_allclose(half, [[0, 0, 0, 10, 20]])
    assert geo.letterbox_boxes(img[:50], boxes, S)[0].shape == (S, S, 3)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_flip_keeps_rectangles_in_boxes(seed):
    rng = np.random.default_rng(seed)
    img, boxes = _scene(rng)
    x = torch.from_numpy(img.transpose(2, 0, 1)).float()[None] / 255
    norm = geo.pixels_to_normalized(boxes, S, S)
    t = torch.from_numpy(np.c_[np.zeros(1), norm]).float()
    fx, ft = fliplr(x, t, torch.tensor([True]))
    out = (fx[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    _check_inside(out, geo.normalized_to_pixels(ft[:, 1:].numpy(), S, S))


def test_photometric_augmentations_leave_boxes_and_stay_in_range():
    cfg = AugmentConfig()
    import dataclasses
    on = AugmentConfig(**{f.name: dataclasses.replace(getattr(cfg, f.name), p=1.0)
                          for f in dataclasses.fields(cfg)})
    on = dataclasses.replace(on, fliplr=dataclasses.replace(on.fliplr, p=0.0))
    images = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8)
    targets = torch.tensor([[0, 1, 0.3, 0.4, 0.2, 0.1], [3, 0, 0.6, 0.5, 0.3, 0.3]])
    x, t = DeviceAugment(on)(images, targets, torch.Generator().manual_seed(0))
    assert x.dtype == torch.float32 and x.shape == (4, 3, 64, 64)
    assert float(x.min()) >= 0 and float(x.max()) <= 1 and torch.isfinite(x).all()
    assert torch.equal(t, targets)
    assert (x - images.float() / 255).abs().mean() > 0.02  # something happened
    # the same generator seed gives the same batch
    x2, _ = DeviceAugment(on)(images, targets, torch.Generator().manual_seed(0))
    assert torch.equal(x, x2)


def test_polygon_mask_of_a_square_has_its_area():
    verts = torch.tensor([[[10.0, 10.0], [50.0, 10.0], [50.0, 30.0], [10.0, 30.0], [0, 0]]])
    m = polygon_masks(verts, torch.tensor([4]), 64)
    assert int(m.sum()) == 40 * 20
    tri = polygon_masks(torch.tensor([[[0.0, 0.0], [64.0, 0.0], [0.0, 64.0], [9, 9], [9, 9]]]),
                        torch.tensor([3]), 64)
    assert abs(int(tri.sum()) - 64 * 64 / 2) < 64


@pytest.mark.parametrize("text, message", [
    ("augment:\n  blur: {p: 1.5}\n", r"augment.blur.p: expected a fraction in \[0, 1\]"),
    ("optimizer: lion\n", r"optimizer: expected one of sgd, adamw"),
    ("augment:\n  shadow: {strength_min: 0.9, strength_max: 0.2}\n", "strength_min: larger"),
    ("augment:\n  sparkle: {p: 1}\n", r"augment.sparkle: unknown field"),
    ("lr0: fast\n", r"lr0: expected a number"),
    ("lr0: 0\n", r"lr0: expected a positive number"),
    ("momentum: -0.5\n", r"momentum: expected a non-negative number"),
    ("loss:\n  assign_unmatched: 1\n", r"loss.assign_unmatched: expected true or false"),
])
def test_bad_training_config_names_the_field(tmp_path, text, message):
    (tmp_path / "ok.yaml").write_text("loss:\n  assign_unmatched: true\n")
    assert load_train_config(tmp_path / "ok.yaml").loss.assign_unmatched is True
    (tmp_path / "t.yaml").write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_train_config(tmp_path / "t.yaml")
