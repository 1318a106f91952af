"""Torch datasets and batching for detector training and validation.

A training sample is loaded with its long side at the training size, then mosaic, scale/shift
and crop (OpenCV, :mod:`stairloc.data.geometric`) run with a generator seeded by (run seed,
epoch, index): the same run gives the same samples whatever the worker count or after a resume.
Batches hold uint8 images (B, 3, S, S) RGB and targets (n, 6) ``image class cx cy w h``
normalised; photometric augmentation follows on the device (:mod:`stairloc.data.augment`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from stairloc.data import geometric as geo
from stairloc.data.augment_config import AugmentConfig
from stairloc.data.yolo_dataset import LabeledImage
from stairloc.inference.common.errors import InputError
from stairloc.inference.detector import letterbox


def read_image_rgb(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"{path}: cannot read the image (it was readable when checked)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


class TrainDataset(torch.utils.data.Dataset):
    """Augmented training samples: (image (3, S, S) uint8, boxes (n, 5) class cx cy w h)."""

    def __init__(self, items: Sequence[LabeledImage], size: int, augment: AugmentConfig,
                 seed: int = 0) -> None:
        self.items, self.size, self.augment, self.seed = list(items), size, augment, seed
        self.epoch = 0
        self.mosaic_on = True

    def __len__(self) -> int:
        return len(self.items)

    def set_epoch(self, epoch: int, mosaic: bool = True) -> None:
        self.epoch, self.mosaic_on = epoch, mosaic

    def _load(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        item = self.items[i]
        img, _ = geo.resize_long_side(read_image_rgb(item.path), self.size)
        h, w = img.shape[:2]
        return img, geo.normalized_to_pixels(item.boxes, w, h)

    def sample(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Image (S, S, 3) uint8 RGB and boxes (n, 5) class x0 y0 x1 y1 in its pixels."""
        rng = np.random.default_rng([self.seed, self.epoch, i])
        aug, size = self.augment, self.size
        if self.mosaic_on and rng.random() < aug.mosaic.p:
            picks = [i, *rng.integers(0, len(self.items), 3).tolist()]
            loaded = [self._load(j) for j in picks]
            img, boxes = geo.mosaic([x[0] for x in loaded], [x[1] for x in loaded], size, rng)
            img, boxes = geo.scale_translate(img, boxes, size, aug.affine if
                                             rng.random() < aug.affine.p else _NO_AFFINE, rng)
        else:
            img, boxes = geo.letterbox_boxes(*self._load(i), size)
            if rng.random() < aug.affine.p:
                img, boxes = geo.scale_translate(img, boxes, size, aug.affine, rng)
        if rng.random() < aug.crop.p:
            img, boxes = geo.random_crop(img, boxes, aug.crop, rng)
        return img, boxes

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        img, boxes = self.sample(i)
        labels = geo.pixels_to_normalized(boxes, self.size, self.size)
        return (torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))),
                torch.from_numpy(labels).float())


class _NoAffine:
    scale = 0.0
    translate = 0.0


_NO_AFFINE = _NoAffine()


class EvalDataset(torch.utils.data.Dataset):
    """Letterboxed validation images as the runtime sees them, with their boxes in the original
    image's pixels: (image (3, S, S) uint8, boxes (n, 5) class x0 y0 x1 y1, index, letterbox)."""

    def __init__(self, items: Sequence[LabeledImage], size: int) -> None:
        self.items, self.size = list(items), size

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int):
        item = self.items[i]
        rgb = read_image_rgb(item.path)
        img, lb = letterbox(rgb, self.size)
        h, w = rgb.shape[:2]
        boxes = geo.normalized_to_pixels(item.boxes, w, h)
        return (torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))),
                boxes, i, lb, (w, h))


def collate_train(batch: list[tuple[torch.Tensor, torch.Tensor]]
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Stack images; targets (n, 6) with the image's index in the batch first."""
    images = torch.stack([b[0] for b in batch])
    targets = [torch.cat([torch.full((len(b[1]), 1), float(k)), b[1]], 1)
               for k, b in enumerate(batch)]
    return images, torch.cat(targets) if targets else torch.zeros((0, 6))


def collate_eval(batch):
    """Stacked images and, per image, its boxes, index, letterbox and (width, height)."""
    return torch.stack([b[0] for b in batch]), [b[1:] for b in batch]
