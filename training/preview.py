"""``stairloc augment-preview``: a grid of augmented training samples with their boxes, to see
what the training config does to the data before a long run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from stairloc.data.augment import DeviceAugment
from stairloc.data.loader import TrainDataset, collate_train
from stairloc.data.yolo_dataset import check_split, load_data_yaml
from stairloc.inference.common.atomic import write_bytes_atomic
from stairloc.inference.common.errors import InputError
from stairloc.inference.visualize import draw_boxes, encode_png
from stairloc.training.train_config import load_train_config


def augment_preview(data: str, out: str | Path, hyp: str | None = None, img: int = 416,
                    n: int = 16, seed: int = 0, split: str = "train") -> Path:
    """Draw ``n`` samples as the trainer sees them (CPU geometry, then device photometry)."""
    if n <= 0 or n > 256:
        raise InputError(f"--n {n}: expected 1..256 samples")
    if img <= 0 or img % 32:
        raise InputError(f"--img {img}: expected a positive multiple of 32")
    spec = load_data_yaml(data)
    items, _ = check_split(spec, split)
    cfg = load_train_config(hyp)
    ds = TrainDataset(items, img, cfg.augment, seed)
    picks = np.random.default_rng(seed).integers(0, len(ds), n)
    images, targets = collate_train([ds[int(i)] for i in picks])
    x, t = DeviceAugment(cfg.augment)(images, targets, torch.Generator().manual_seed(seed))
    tiles = []
    for k in range(n):
        tile = np.ascontiguousarray((x[k].permute(1, 2, 0).numpy() * 255).round()
                                    .astype(np.uint8)[:, :, ::-1])
        rows = t[t[:, 0] == k].numpy()
        c, cx, cy, w, h = rows[:, 1:].T
        xyxy = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1) * img
        tiles.append(draw_boxes(tile, xyxy, c, spec.names))
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    grid = np.full((rows * img, cols * img, 3), 255, np.uint8)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, cols)
        grid[r * img:(r + 1) * img, c * img:(c + 1) * img] = tile
    return write_bytes_atomic(out, encode_png(grid))
