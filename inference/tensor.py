"""Image -> network input tensors, shared by the model runtimes."""

from __future__ import annotations

import numpy as np


def nchw_from_uint8(img: np.ndarray, scale: float, shift: float,
                    out: np.ndarray | None = None) -> np.ndarray:
    """``img`` (H, W, C) uint8 -> ``img * scale + shift`` as float32 (1, C, H, W).

    Written straight into the NCHW buffer (``out[0, :C]`` when given, e.g. a buffer with more
    channels): no float copy of the HWC image, no transposed copy, ~3x faster than the obvious
    ``img.astype(np.float32).transpose(2, 0, 1)[None] * scale + shift`` for a 512 x 512 input.
    """
    h, w, c = img.shape
    if out is None:
        out = np.empty((1, c, h, w), np.float32)
    dst = out[0, :c]
    np.multiply(img.transpose(2, 0, 1), np.float32(scale), out=dst, casting="unsafe")
    if shift:
        dst += np.float32(shift)
    return out
