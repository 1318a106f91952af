"""Tiny YOLO-format datasets drawn in the tests: coloured rectangles on noise, exact boxes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

COLOURS = [(230, 40, 40), (40, 60, 230)]  # RGB per class


def make_dataset(root: Path, n: int = 8, size: int = 96, seed: int = 0,
                 names: tuple[str, ...] = ("red", "blue"), val_is_train: bool = True) -> Path:
    """``root/data.yaml`` with train (and val) splits of ``n`` PNG images, two boxes each."""
    rng = np.random.default_rng(seed)
    (root / "train" / "images").mkdir(parents=True, exist_ok=True)
    (root / "train" / "labels").mkdir(parents=True, exist_ok=True)
    for k in range(n):
        img = (rng.random((size, size, 3)) * 60 + 40).astype(np.uint8)
        rows = []
        for c in range(len(names)):
            w, h = rng.integers(size // 5, size // 2, 2)
            x0, y0 = rng.integers(0, size - w), rng.integers(0, size - h)
            cv2.rectangle(img, (int(x0), int(y0)), (int(x0 + w - 1), int(y0 + h - 1)),
                          COLOURS[c % 2], -1)
            rows.append(f"{c} {(x0 + w / 2) / size:.6f} {(y0 + h / 2) / size:.6f} "
                        f"{w / size:.6f} {h / size:.6f}")
        cv2.imwrite(str(root / "train" / "images" / f"{k}.png"), img[:, :, ::-1])
        (root / "train" / "labels" / f"{k}.txt").write_text("\n".join(rows) + "\n")
    val = "train/images" if val_is_train else "val/images"
    (root / "data.yaml").write_text(f"path: .\ntrain: train/images\nval: {val}\n"
                                    f"names: [{', '.join(names)}]\n")
    return root / "data.yaml"


NO_AUGMENT = """
augment:
  mosaic: {p: 0}
  affine: {p: 0}
  crop: {p: 0}
  fliplr: {p: 0}
  hsv: {p: 0}
  exposure: {p: 0}
  shadow: {p: 0}
  blur: {p: 0}
  noise: {p: 0}
"""


def fast_hyp(path: Path, batch: int, **extra: object) -> Path:
    """A training config that overfits quickly: AdamW, constant lr, no warm-up, no augmentation,
    one optimiser step per batch."""
    lines = ["optimizer: adamw", "lr0: 0.005", "lrf: 1.0", "schedule: linear",
             "warmup_epochs: 0", f"nbs: {batch}", "ema_decay: 0.0"]
    lines += [f"{k}: {v}" for k, v in extra.items()]
    path.write_text("\n".join(lines) + "\n" + NO_AUGMENT)
    return path
