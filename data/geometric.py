"""Geometric augmentation of one training image and its boxes (numpy + OpenCV, CPU).

Boxes here are (n, 5) ``class x0 y0 x1 y1`` in the pixels of the image they go with. Every
transform maps the boxes exactly (scale and shift only, no rotation), clips them to the output
and drops those left with too little of themselves. Each function takes the sample's
``numpy.random.Generator`` so that a run is reproducible from its seed.
"""

from __future__ import annotations

import cv2
import numpy as np

from stairloc.data.augment_config import Affine, Crop

FILL = 114
#: A box survives a transform when at least this share of its (scaled) area is left and both
#: sides keep at least 2 px.
MIN_AREA_KEPT, MIN_SIDE_PX = 0.2, 2.0


def resize_long_side(img: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """Resize so that the longer side is ``size`` px; returns the image and the scale."""
    h, w = img.shape[:2]
    r = size / max(h, w)
    if r != 1:
        img = cv2.resize(img, (max(1, round(w * r)), max(1, round(h * r))),
                         interpolation=cv2.INTER_AREA if r < 1 else cv2.INTER_LINEAR)
    return img, r


def normalized_to_pixels(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    """``class cx cy w h`` normalised -> ``class x0 y0 x1 y1`` pixels."""
    out = np.zeros((len(boxes), 5))
    out[:, 0] = boxes[:, 0]
    out[:, 1] = (boxes[:, 1] - boxes[:, 3] / 2) * w
    out[:, 2] = (boxes[:, 2] - boxes[:, 4] / 2) * h
    out[:, 3] = (boxes[:, 1] + boxes[:, 3] / 2) * w
    out[:, 4] = (boxes[:, 2] + boxes[:, 4] / 2) * h
    return out


def pixels_to_normalized(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    """``class x0 y0 x1 y1`` pixels -> ``class cx cy w h`` normalised."""
    out = np.zeros((len(boxes), 5))
    out[:, 0] = boxes[:, 0]
    out[:, 1] = (boxes[:, 1] + boxes[:, 3]) / 2 / w
    out[:, 2] = (boxes[:, 2] + boxes[:, 4]) / 2 / h
    out[:, 3] = (boxes[:, 3] - boxes[:, 1]) / w
    out[:, 4] = (boxes[:, 4] - boxes[:, 2]) / h
    return out


def clip_and_filter(boxes: np.ndarray, before_area: np.ndarray, w: int, h: int) -> np.ndarray:
    """Clip pixel boxes to a w x h image; keep those with enough of ``before_area`` left."""
    out = boxes.copy()
    out[:, [1, 3]] = out[:, [1, 3]].clip(0, w)
    out[:, [2, 4]] = out[:, [2, 4]].clip(0, h)
    bw, bh = out[:, 3] - out[:, 1], out[:, 4] - out[:, 2]
    keep = (bw >= MIN_SIDE_PX) & (bh >= MIN_SIDE_PX) & (bw * bh >= MIN_AREA_KEPT * before_area)
    return out[keep]


def _area(boxes: np.ndarray) -> np.ndarray:
    return (boxes[:, 3] - boxes[:, 1]) * (boxes[:, 4] - boxes[:, 2])


def scale_translate(img: np.ndarray, boxes: np.ndarray, size: int, cfg: Affine,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random zoom about the input's centre and shift, output ``size`` x ``size``: a letterboxed
    image, or a mosaic canvas (2 x size) whose central part it keeps."""
    h, w = img.shape[:2]
    s = rng.uniform(1 - cfg.scale, 1 + cfg.scale)
    tx = rng.uniform(0.5 - cfg.translate, 0.5 + cfg.translate) * size
    ty = rng.uniform(0.5 - cfg.translate, 0.5 + cfg.translate) * size
    M = np.array([[s, 0, tx - s * w / 2], [0, s, ty - s * h / 2]], dtype=np.float64)
    out = cv2.warpAffine(img, M, (size, size), flags=cv2.INTER_LINEAR,
                         borderValue=(FILL, FILL, FILL))
    b = boxes.copy()
    b[:, [1, 3]] = b[:, [1, 3]] * s + M[0, 2]
    b[:, [2, 4]] = b[:, [2, 4]] * s + M[1, 2]
    return out, clip_and_filter(b, _area(b), size, size)


def random_crop(img: np.ndarray, boxes: np.ndarray, cfg: Crop,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Crop a random window (each side ``min_side``..1 of the image) and resize it back."""
    h, w = img.shape[:2]
    cw = max(2, round(w * rng.uniform(cfg.min_side, 1.0)))
    ch = max(2, round(h * rng.uniform(cfg.min_side, 1.0)))
    x0, y0 = int(rng.integers(0, w - cw + 1)), int(rng.integers(0, h - ch + 1))
    out = cv2.resize(img[y0:y0 + ch, x0:x0 + cw], (w, h), interpolation=cv2.INTER_LINEAR)
    sx, sy = w / cw, h / ch
    b = boxes.copy()
    b[:, [1, 3]] = (b[:, [1, 3]] - x0) * sx
    b[:, [2, 4]] = (b[:, [2, 4]] - y0) * sy
    return out, clip_and_filter(b, _area(b), w, h)


def letterbox_boxes(img: np.ndarray, boxes: np.ndarray, size: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Pad an image whose long side is ``size`` to ``size`` x ``size``, centred (value 114)."""
    h, w = img.shape[:2]
    top, left = (size - h) // 2, (size - w) // 2
    out = cv2.copyMakeBorder(img, top, size - h - top, left, size - w - left,
                             cv2.BORDER_CONSTANT, value=(FILL, FILL, FILL))
    b = boxes.copy()
    b[:, [1, 3]] += left
    b[:, [2, 4]] += top
    return out, b


def mosaic(images: list[np.ndarray], boxes: list[np.ndarray], size: int,
           rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Four images (long side ``size``) around a random centre of a 2*size canvas; boxes follow.
    Returns the canvas and its boxes (``scale_translate`` keeps its centre)."""
    canvas = np.full((2 * size, 2 * size, 3), FILL, dtype=np.uint8)
    xc = int(rng.uniform(size / 2, 1.5 * size))
    yc = int(rng.uniform(size / 2, 1.5 * size))
    out = []
    for k, (img, b) in enumerate(zip(images, boxes, strict=True)):
        h, w = img.shape[:2]
        if k == 0:    # top left
            x0, y0, x1, y1 = max(xc - w, 0), max(yc - h, 0), xc, yc
            sx0, sy0 = w - (x1 - x0), h - (y1 - y0)
        elif k == 1:  # top right
            x0, y0, x1, y1 = xc, max(yc - h, 0), min(xc + w, 2 * size), yc
            sx0, sy0 = 0, h - (y1 - y0)
        elif k == 2:  # bottom left
            x0, y0, x1, y1 = max(xc - w, 0), yc, xc, min(2 * size, yc + h)
            sx0, sy0 = w - (x1 - x0), 0
        else:         # bottom right
            x0, y0, x1, y1 = xc, yc, min(xc + w, 2 * size), min(2 * size, yc + h)
            sx0, sy0 = 0, 0
        canvas[y0:y1, x0:x1] = img[sy0:sy0 + (y1 - y0), sx0:sx0 + (x1 - x0)]
        moved = b.copy()
        moved[:, [1, 3]] += x0 - sx0
        moved[:, [2, 4]] += y0 - sy0
        out.append(clip_and_filter(moved, _area(moved), 2 * size, 2 * size))
    return canvas, np.concatenate(out) if out else np.zeros((0, 5))
