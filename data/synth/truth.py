"""Ground truth of a rendered frame, from the scene model alone (never the pipeline's geometry).

Conventions are those of ``stairloc localize``: camera frame OpenCV optical, metres, degrees;
first step = midpoint of the nosing nearest the robot (the brink for a downward flight); yaw =
angle of the nosing direction on the ground, 0 when parallel to the camera's horizontal x axis,
positive when the larger-x end is farther, in (-90, 90]; quaternion camera_R_stair (x along the
nosing towards larger camera x, y gravity, z = x cross y); the paper's position = mean of 3D
points taken once per image pixel along the visible parts of the nosings.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from stairloc.data.synth.visibility import visible_part
from stairloc.inference.geometry.fitting import wrap_axial_deg

#: Class ids of ../shared/datasets/stairs-rf (and of the YOLO datasets written here).
CLASS_NAMES = ("stair_down", "stair_up")


def _quat_xyzw(R: np.ndarray) -> list[float]:
    """Quaternion of a rotation matrix (Shepperd's method, w >= 0), written here so that the
    truth does not depend on the pipeline's own conversion."""
    m = R
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2
    y = math.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2
    z = math.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2
    x = math.copysign(x, m[2, 1] - m[1, 2])
    y = math.copysign(y, m[0, 2] - m[2, 0])
    z = math.copysign(z, m[1, 0] - m[0, 1])
    q = np.array([x, y, z, w])
    return (q / np.linalg.norm(q)).tolist()


def frame_truth(scene, exact_depth: np.ndarray, stair_pixels: np.ndarray
                ) -> tuple[dict[str, Any], np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """(truth record, nosings in the camera frame (M, 2, 3), visible image segments, visible
    3D samples) of one frame."""
    cam = scene.camera
    intr = cam.intrinsics
    R_wc = cam.world_R_camera
    g_cam = R_wc.T @ np.array([0.0, 0.0, -1.0])
    record: dict[str, Any] = {
        "camera": {"height_m": cam.height_m, "pitch_down_deg": cam.pitch_down_deg,
                   "roll_deg": cam.roll_deg, "yaw_deg": cam.yaw_deg,
                   "position_world_m": cam.position.tolist(),
                   "world_R_camera": R_wc.tolist(),
                   "world_frame": "x right, y forward, z up; floor at z = 0"},
        "gravity_camera": g_cam.tolist(),
        "intrinsics": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
                       "width": intr.width, "height": intr.height},
        "stair": None,
    }
    stair = scene.stair
    if stair is None:
        return record, np.zeros((0, 2, 3)), [], []

    nos_w = stair.nosings_world()
    nos_c = cam.to_camera(nos_w.reshape(-1, 3)).reshape(-1, 2, 3)
    nosings, segs, pts = [], [], []
    for a, b in nos_c:
        vis = visible_part(a, b, exact_depth, intr)
        entry: dict[str, Any] = {"p0_m": a.tolist(), "p1_m": b.tolist(),
                                 "visible_fraction": 0.0, "segment_px": None}
        if vis is not None and len(vis.points) >= 2:
            entry["visible_fraction"] = vis.fraction
            entry["segment_px"] = vis.image_segment.tolist()
            if len(vis.points) >= 10:
                segs.append(vis.image_segment)
                pts.append(vis.points)
        nosings.append(entry)

    yaw, rot = _stair_yaw_and_rotation(stair, R_wc, g_cam)
    bbox = _stair_box(stair_pixels, segs, intr.width, intr.height)
    mean_point = np.concatenate(pts).mean(axis=0).tolist() if pts else None
    record["stair"] = {
        "direction": stair.direction,
        "rise_m": stair.rise, "run_m": stair.run, "width_m": stair.width,
        "n_steps": stair.n_steps, "lip_m": stair.lip, "landing_m": stair.landing,
        "open_risers": stair.open_risers,
        "first_step_m": nos_c[0].mean(axis=0).tolist(),
        "position_m": mean_point,
        "yaw_deg": yaw,
        "quaternion_xyzw": _quat_xyzw(rot),
        "n_visible_nosings": len(segs),
        "nosings": nosings,
        "bbox_xyxy": bbox,
        "class_id": CLASS_NAMES.index("stair_up" if stair.direction == "up" else "stair_down"),
        "class_name": "stair_up" if stair.direction == "up" else "stair_down",
    }
    return record, nos_c, segs, pts


def _stair_yaw_and_rotation(stair, R_wc: np.ndarray, g_cam: np.ndarray
                            ) -> tuple[float, np.ndarray]:
    """The stair's yaw on the ground (degrees, (-90, 90]) and camera_R_stair, from the scene's
    own axes: the nosing direction (stair x) in W against the camera's x made horizontal."""
    d_w = stair.R[:, 0]
    x_h = R_wc[:, 0] - np.array([0.0, 0.0, R_wc[2, 0]])
    x_h /= np.linalg.norm(x_h)
    z_h = np.cross(x_h, np.array([0.0, 0.0, -1.0]))          # x_G x gravity: forward
    yaw = wrap_axial_deg(math.degrees(math.atan2(d_w @ z_h, d_w @ x_h)))
    if yaw == -90.0:
        yaw = 90.0
    x_c = R_wc.T @ d_w
    if x_c @ (R_wc.T @ x_h) < 0:
        x_c = -x_c
    return yaw, np.column_stack((x_c, g_cam, np.cross(x_c, g_cam)))


def _stair_box(stair_pixels: np.ndarray, segs: list[np.ndarray], width: int, height: int
               ) -> list[float] | None:
    """The detector's box of the stair (image pixels): its pixels and visible nosings, at least
    12 px high (a lone brink), clipped to the image; None where nothing of it is seen."""
    ys, xs = np.nonzero(stair_pixels)
    boxes = [np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)] if len(xs) else []
    boxes += [np.array([min(s[0], s[2]), min(s[1], s[3]), max(s[0], s[2]) + 1,
                        max(s[1], s[3]) + 1]) for s in segs]
    if not boxes:
        return None
    bb = np.stack(boxes)
    bbox = [float(bb[:, 0].min()), float(bb[:, 1].min()), float(bb[:, 2].max()),
            float(bb[:, 3].max())]
    if bbox[3] - bbox[1] < 12:                # a lone brink: give the box some height
        c = (bbox[1] + bbox[3]) / 2
        bbox[1], bbox[3] = max(0.0, c - 6), min(float(height), c + 6)
    return [max(0.0, bbox[0]), max(0.0, bbox[1]), min(float(width), bbox[2]),
            min(float(height), bbox[3])]
