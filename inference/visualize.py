"""Overlay of one localization result on its colour image (OpenCV drawing only)."""

from __future__ import annotations

import cv2
import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.geometry.gravity import quaternion_to_matrix

ROI_COLOUR = (255, 200, 0)       # BGR
KEPT_COLOUR = (0, 220, 0)
PARALLEL_COLOUR = (0, 200, 255)
REJECTED_COLOUR = (60, 60, 230)


def draw_overlay(rgb: np.ndarray, result, intr: Intrinsics) -> np.ndarray:
    """BGR image: ROI, rejected segments (red), parallel but unused (orange), nosings (green),
    and the estimate: the first-step point with the stair axes (x along the nosing, z along the
    run)."""
    img = np.ascontiguousarray(rgb[:, :, ::-1]).copy()
    if result.roi is not None:
        x0, y0, x1, y1 = result.roi
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), ROI_COLOUR, 2)
    kept = set(int(k) for k in result.kept)
    for i, seg in enumerate(result.segments.xyxy):
        colour = (KEPT_COLOUR if i in kept else
                  PARALLEL_COLOUR if len(result.parallel) and result.parallel[i] else
                  REJECTED_COLOUR)
        p0 = tuple(int(round(v)) for v in seg[:2])
        p1 = tuple(int(round(v)) for v in seg[2:])
        cv2.line(img, p0, p1, colour, 2 if i in kept else 1, cv2.LINE_AA)
    e = result.estimate
    if e is not None:
        R = quaternion_to_matrix(np.asarray(e.quaternion_xyzw))
        origin = np.asarray(e.first_step_m)
        pts = project(np.stack([origin, origin + 0.3 * R[:, 0], origin + 0.3 * R[:, 2],
                                np.asarray(e.position_m)]), intr)
        if np.all(np.isfinite(pts)):
            o, ax, az, pm = (tuple(int(round(v)) for v in p) for p in pts)
            cv2.arrowedLine(img, o, ax, (0, 0, 255), 2, cv2.LINE_AA, tipLength=0.2)
            cv2.arrowedLine(img, o, az, (255, 0, 0), 2, cv2.LINE_AA, tipLength=0.2)
            cv2.circle(img, o, 5, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.drawMarker(img, pm, (255, 0, 255), cv2.MARKER_CROSS, 14, 2)
        text = (f"{e.direction} yaw {e.yaw_deg:+.1f} deg  first step "
                f"({e.first_step_m[0]:+.2f}, {e.first_step_m[1]:+.2f}, {e.first_step_m[2]:.2f}) m")
        if e.rise_m is not None and e.run_m is not None:
            text2 = f"rise {e.rise_m * 100:.1f} cm  run {e.run_m * 100:.1f} cm  steps {e.n_steps}"
        else:
            text2 = f"{e.kind}: steps {e.n_steps}"
    else:
        text, text2 = "no stair", result.reason or ""
    for row, line in enumerate((text, text2)):
        draw_text(img, line, (8, 22 + 22 * row), 0.55)
    return img


def draw_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.5,
              colour: tuple[int, int, int] = (255, 255, 255),
              outline: tuple[int, int, int] | None = (0, 0, 0), thickness: int = 1
              ) -> np.ndarray:
    """Legible text on any background, in place on a BGR uint8 image; returns it. ``org`` is
    the baseline's left end (pixels), as for ``cv2.putText``.

    The glyphs are drawn once, into a mask, and the outline is that mask grown by two pixels:
    it surrounds every glyph on every side whatever OpenCV version draws them (drawing the
    outline as thicker text does not: OpenCV 5 sizes and places text differently by
    thickness, and the two drawings drift apart along the line)."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    (w, h), base = cv2.getTextSize(text, font, scale, thickness)
    pad = 3 + thickness
    x, y = int(org[0]), int(org[1])
    bx0, by0 = x - pad, y - h - pad
    mask = np.zeros((h + base + 2 * pad, w + 2 * pad), np.uint8)
    cv2.putText(mask, text, (pad, pad + h), font, scale, 255, thickness, cv2.LINE_AA)
    # The part of the text's box inside the image.
    ih, iw = img.shape[:2]
    cx0, cy0 = max(bx0, 0), max(by0, 0)
    cx1, cy1 = min(bx0 + mask.shape[1], iw), min(by0 + mask.shape[0], ih)
    if cx0 >= cx1 or cy0 >= cy1:
        return img
    sub = (slice(cy0 - by0, cy1 - by0), slice(cx0 - bx0, cx1 - bx0))
    roi = img[cy0:cy1, cx0:cx1].astype(np.float32)
    if outline is not None:
        # Opaque wherever a glyph pixel (however faint its anti-aliasing) is within 2 px.
        ring = cv2.dilate((mask > 0).astype(np.uint8), np.ones((3, 3), np.uint8),
                          iterations=2)[sub]
        a = ring.astype(np.float32)[..., None]
        roi = roi * (1.0 - a) + np.asarray(outline, np.float32) * a
    a = mask[sub].astype(np.float32)[..., None] / 255.0
    roi = roi * (1.0 - a) + np.asarray(colour, np.float32) * a
    img[cy0:cy1, cx0:cx1] = np.clip(roi + 0.5, 0, 255).astype(np.uint8)
    return img


def encode_png(bgr: np.ndarray) -> bytes:
    """PNG bytes of a BGR (or single-channel, 8- or 16-bit) image."""
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


_BOX_COLOURS = [(0, 200, 255), (255, 120, 0), (0, 220, 0), (200, 0, 200), (60, 60, 230)]


def draw_boxes(bgr: np.ndarray, xyxy, cls, names: list[str], conf=None) -> np.ndarray:
    """Draw boxes [x0, y0, x1, y1] (pixels) with their class names (and confidences) in place
    on a BGR image; returns it."""
    for k, (box, c) in enumerate(zip(xyxy, cls, strict=True)):
        colour = _BOX_COLOURS[int(c) % len(_BOX_COLOURS)]
        x0, y0, x1, y1 = (int(round(float(v))) for v in box)
        cv2.rectangle(bgr, (x0, y0), (x1, y1), colour, 2)
        label = names[int(c)] + ("" if conf is None else f" {float(conf[k]):.2f}")
        draw_text(bgr, label, (x0 + 2, max(12, y0 - 4)), 0.45, colour)
    return bgr
