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


STAIR_NAMES = ["stair_down", "stair_up"]


def rigged_checkpoint(path: Path) -> Path:
    """A yolov5n checkpoint (64 px, classes stair_down / stair_up) whose head is rigged to see a
    few large 'stair_up' boxes in any image: only the stride-32 level's first anchor has
    objectness, and the class logits favour class 1."""
    import torch

    from stairloc.training.checkpoint import save_checkpoint
    from stairloc.training.yolo_model import YoloV5, load_arch

    torch.manual_seed(0)
    model = YoloV5(load_arch("yolov5n", 2), STAIR_NAMES).eval()
    with torch.no_grad():
        for level, conv in enumerate(model.detect.m):
            conv.weight.mul_(0.2 if level == 2 else 0.0)
            b = conv.bias.view(3, 7)
            b[:, 4] = -10.0
            if level == 2:
                b[0, 4] = 3.0
            b[:, 5], b[:, 6] = -4.0, 4.0
    save_checkpoint(path, {"arch": model.arch, "names": STAIR_NAMES,
                           "model": model.state_dict(), "info": {"img": 64, "epochs": 1}})
    return path
