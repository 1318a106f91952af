"""Overlay of one localization result on its colour image (OpenCV drawing only)."""

from __future__ import annotations

import cv2
import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, project

ROI_COLOUR = (255, 200, 0)       # BGR
KEPT_COLOUR = (0, 220, 0)
PARALLEL_COLOUR = (0, 200, 255)
REJECTED_COLOUR = (60, 60, 230)


def draw_overlay(rgb: np.ndarray, result, intr: Intrinsics, legend: bool = True) -> np.ndarray:
    """BGR image: ROI, rejected segments (red), parallel but unused (orange), nosings (green),
    and the estimate: the first-step point with the stair axes (x along the nosing, z along the
    run); with ``legend``, what each colour means in the bottom-left corner."""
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
        R = np.asarray(e.rotation, dtype=np.float64)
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
    if legend:
        entries = [("region", "box", ROI_COLOUR), ("nosings used", "line", KEPT_COLOUR),
                   ("parallel, unused", "line", PARALLEL_COLOUR),
                   ("other segments", "line", REJECTED_COLOUR)]
        if e is not None:
            entries += [("first step", "dot", (255, 255, 255)),
                        ("x: along the nosings", "arrow", (0, 0, 255)),
                        ("z: up the run", "arrow", (255, 0, 0)),
                        ("mean nosing point", "cross", (255, 0, 255))]
        draw_legend(img, entries, corner="bottom-left")
    return img


def draw_segments(rgb: np.ndarray, segments, roi: tuple[int, int, int, int] | None,
                  title: str) -> np.ndarray:
    """BGR image of a line model's raw segments (pixels) on ``rgb``: coloured by score where
    the scores differ (dark blue lowest, yellow highest; LSD gives none), ends dotted, the
    region boxed, ``title`` on top and a legend."""
    img = np.ascontiguousarray(rgb[:, :, ::-1]).copy()
    if roi is not None:
        cv2.rectangle(img, (roi[0], roi[1]), (roi[2] - 1, roi[3] - 1), ROI_COLOUR, 2)
    scores = np.asarray(segments.scores, dtype=np.float64)
    lo, hi = (float(scores.min()), float(scores.max())) if len(scores) else (0.0, 0.0)
    graded = hi - lo > 1e-6

    def colour(score: float) -> tuple[int, int, int]:
        if not graded:
            return KEPT_COLOUR
        level = np.uint8(round(255 * (score - lo) / (hi - lo)))
        bgr = cv2.applyColorMap(np.array([[level]], np.uint8), cv2.COLORMAP_VIRIDIS)[0, 0]
        return tuple(int(c) for c in bgr)

    order = np.argsort(scores, kind="stable")       # the best drawn last, on top
    for k in order:
        seg = segments.xyxy[k]
        p0 = tuple(int(round(float(v))) for v in seg[:2])
        p1 = tuple(int(round(float(v))) for v in seg[2:])
        c = colour(float(scores[k]))
        cv2.line(img, p0, p1, c, 2, cv2.LINE_AA)
        cv2.circle(img, p0, 2, c, -1, cv2.LINE_AA)
        cv2.circle(img, p1, 2, c, -1, cv2.LINE_AA)
    draw_text(img, title, (8, 22), 0.55)
    entries: list[LegendEntry] = [("region", "box", ROI_COLOUR)] if roi is not None else []
    if graded:
        entries += [(f"score {hi:.2f}", "line", colour(hi)),
                    (f"score {0.5 * (lo + hi):.2f}", "line", colour(0.5 * (lo + hi))),
                    (f"score {lo:.2f}", "line", colour(lo))]
    elif len(scores):
        entries.append(("segment", "line", KEPT_COLOUR))
    draw_legend(img, entries, corner="bottom-left")
    return img


#: How a legend entry's swatch is drawn: "line", "box", "dot", "arrow" or "cross".
LegendEntry = tuple[str, str, tuple[int, int, int]]


def draw_legend(img: np.ndarray, entries: list[LegendEntry], corner: str = "bottom-left",
                scale: float = 0.42) -> np.ndarray:
    """A legend of (label, swatch, BGR colour) rows on a dimmed panel in a corner of a BGR
    image ("bottom-left", "bottom-right", "top-left", "top-right"), in place; returns it."""
    if not entries:
        return img
    font = cv2.FONT_HERSHEY_SIMPLEX
    row_h = int(round(40 * scale)) + 2
    swatch = 22
    text_w = max(cv2.getTextSize(label, font, scale, 1)[0][0] for label, _, _ in entries)
    w, h = swatch + 14 + text_w + 8, row_h * len(entries) + 8
    ih, iw = img.shape[:2]
    x0 = 6 if corner.endswith("left") else max(iw - w - 6, 0)
    y0 = 6 if corner.startswith("top") else max(ih - h - 6, 0)
    x1, y1 = min(x0 + w, iw), min(y0 + h, ih)
    img[y0:y1, x0:x1] = (img[y0:y1, x0:x1].astype(np.float32) * 0.35 + 20).astype(np.uint8)
    for k, (label, kind, colour) in enumerate(entries):
        cy = y0 + 4 + row_h * k + row_h // 2
        a, b = (x0 + 6, cy), (x0 + 6 + swatch, cy)
        if kind == "box":
            cv2.rectangle(img, (a[0], cy - 5), (b[0], cy + 5), colour, 2)
        elif kind == "dot":
            cv2.circle(img, ((a[0] + b[0]) // 2, cy), 5, colour, -1, cv2.LINE_AA)
        elif kind == "arrow":
            cv2.arrowedLine(img, a, b, colour, 2, cv2.LINE_AA, tipLength=0.35)
        elif kind == "cross":
            cv2.drawMarker(img, ((a[0] + b[0]) // 2, cy), colour, cv2.MARKER_CROSS, 12, 2)
        else:
            cv2.line(img, a, b, colour, 2, cv2.LINE_AA)
        draw_text(img, label, (b[0] + 8, cy + int(round(12 * scale))), scale)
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
