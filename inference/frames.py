"""Reading RGB-D frames, intrinsics and extrinsics from files, with one-line errors.

Depth: a 16-bit PNG in depth units (millimetres by default, ``depth_scale`` metres per unit), or
a ``.npy`` float array in metres (an integer ``.npy`` is scaled like a PNG). Depth is z-depth
in the camera frame (OpenCV optical), aligned to the colour image. A PCD / PLY point cloud in
the camera frame is turned into such an image (:func:`read_depth_and_intrinsics`).

Intrinsics YAML, either plain ``{fx, fy, cx, cy, width, height[, dist]}`` or ROS layouts:
``camera_calibration``'s ``{image_width, image_height, camera_matrix: {data},
distortion_coefficients: {data}}`` and the ``sensor_msgs/CameraInfo`` message
``{width, height, K|k, D|d}``.

Extrinsics YAML (base_T_camera, metres, base z up): ``{matrix: 4x4}`` or ``{translation: [x, y, z],
rotation_xyzw: [x, y, z, w]}``, optionally ``base_height_m`` (height of the base origin above the
floor, default 0).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.common.yamlfile import read_yaml_mapping
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import quaternion_to_matrix

#: The largest image side (pixels) an image file or intrinsics may have.
MAX_IMAGE_SIDE = 16384

#: Image files the commands read from folders.
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
#: Video files ``stairloc detect`` reads frame by frame (through OpenCV's FFmpeg).
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm")


def is_video(path: str | Path) -> bool:
    return Path(path).suffix.lower() in VIDEO_SUFFIXES


def video_frames(path: str | Path, stride: int = 1):
    """Yield (frame index, time in seconds, RGB uint8 (H, W, 3)) of every ``stride``-th frame of
    a video file; InputError naming the file when it cannot be opened or holds no frame. The
    time is the container's timestamp where it has one, else index / fps."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (expected a video: {', '.join(VIDEO_SUFFIXES)})")
    if stride < 1:
        raise InputError(f"expected a positive number of frames, got {stride}", "stride")
    cap = _capture(path)
    try:
        if not cap.isOpened():
            raise InputError(f"{path}: cannot be opened as a video (not a video, or a codec "
                             "OpenCV's FFmpeg lacks)")
        fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
        index, any_frame = 0, False
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            any_frame = True
            if index % stride == 0:
                ms = cap.get(cv2.CAP_PROP_POS_MSEC)
                t = ms / 1000.0 if ms and ms > 0 else (index / fps if fps > 0 else 0.0)
                yield index, float(t), np.ascontiguousarray(bgr[:, :, ::-1])
            index += 1
        if not any_frame:
            raise InputError(f"{path}: the video holds no frame that OpenCV can decode")
    finally:
        cap.release()


def _capture(path: Path | str) -> cv2.VideoCapture:
    # FFmpeg's own messages about a broken file would precede the one-line error (a user's
    # OPENCV_FFMPEG_LOGLEVEL is kept).
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    return cv2.VideoCapture(str(path))


def video_fps(path: str | Path) -> float:
    """The video's frame rate (frames/s; 30 where the container does not say)."""
    cap = _capture(path)
    try:
        fps = cap.get(cv2.CAP_PROP_FPS) if cap.isOpened() else 0.0
    finally:
        cap.release()
    return float(fps) if fps and math.isfinite(fps) and fps > 0 else 30.0


def image_files(source: str | Path, what: str = "") -> list[Path]:
    """A folder's images (sorted; not recursive) or one file; InputError naming ``source`` (and
    the option ``what``) when there is nothing to read."""
    source = Path(source)
    label = f"{what} {source}" if what else str(source)
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(f"{label}: no images ({', '.join(IMAGE_SUFFIXES)}) in it")
        return files
    if not source.exists():
        raise InputError(f"{label}: no such file or folder")
    return [source]


def _png_size(data: bytes) -> tuple[int, int] | None:
    if data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR" and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """Width and height from the first start-of-frame marker of a JPEG."""
    i = 2
    while i + 9 < len(data) and data[i] == 0xFF:
        marker, length = data[i + 1], int.from_bytes(data[i + 2:i + 4], "big")
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE,
                      0xCF):
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7],
                                                                              "big")
        i += 2 + length
    return None


def check_image_file(path: Path) -> None:
    """Refuse, before decoding, a PNG or JPEG that is cut short (the decoder would print its own
    warnings and hand back a partial image) or larger than :data:`MAX_IMAGE_SIDE` a side (it
    would be decoded whole, gigabytes, before any size check)."""
    with open(path, "rb") as fh:
        head = fh.read(65536)
        fh.seek(max(0, path.stat().st_size - 4096))
        tail = fh.read()
    # The end marker near the end of the file: some cameras append a few bytes after it.
    if head[:8] == b"\x89PNG\r\n\x1a\n":
        size, complete = _png_size(head), b"IEND\xaeB`\x82" in tail
    elif head[:2] == b"\xff\xd8":
        size, complete = _jpeg_size(head), b"\xff\xd9" in tail
    else:
        return
    if not complete:
        raise InputError(f"{path}: the image file is cut short (truncated or still being "
                         "written)")
    if size is not None and max(size) > MAX_IMAGE_SIDE:
        raise InputError(f"{path}: {size[0]}x{size[1]} pixels; expected at most "
                         f"{MAX_IMAGE_SIDE} a side")


def read_rgb(path: str | Path) -> np.ndarray:
    """An image file as RGB uint8 (H, W, 3)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: a folder (expected one RGB image file)")
    if not path.is_file():
        raise InputError(f"{path}: no such file (expected an RGB image)")
    check_image_file(path)
    with open(path, "rb") as fh:
        head = fh.read(32)
    # A 16-bit greyscale PNG is what depth cameras write: most likely the depth image given as
    # colour (it would decode to a dark grey picture with no lines in it).
    if head[:8] == b"\x89PNG\r\n\x1a\n" and len(head) >= 26 and head[24] == 16 and head[25] == 0:
        raise InputError(f"{path}: a 16-bit greyscale PNG (a depth image?); expected an 8-bit "
                         "colour image")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"{path}: cannot be read as an image")
    return np.ascontiguousarray(img[:, :, ::-1])


def read_depth(path: str | Path, depth_scale: float = 0.001) -> np.ndarray:
    """A depth file as float32 (H, W) metres; holes are 0. See the module docstring."""
    path = Path(path)
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise InputError(f"expected a positive number of metres per unit, got {depth_scale}",
                         "depth_scale")
    if not path.is_file():
        raise InputError(f"{path}: no such file (expected a 16-bit PNG or .npy depth image)")
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise InputError(f"{path}: cannot be read as a .npy array ({exc})") from None
        if arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[:, :, 0]
        if arr.ndim != 2:
            raise InputError(f"{path}: expected a 2-D depth array, found shape {arr.shape}")
        if np.issubdtype(arr.dtype, np.floating):
            depth = arr.astype(np.float32)
        elif np.issubdtype(arr.dtype, np.unsignedinteger) or np.issubdtype(arr.dtype, np.integer):
            depth = arr.astype(np.float32) * np.float32(depth_scale)
        else:
            raise InputError(f"{path}: expected float metres or integer depth units, "
                             f"found dtype {arr.dtype}")
    else:
        check_image_file(path)
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise InputError(f"{path}: cannot be read as an image")
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise InputError(f"{path}: expected a single-channel 16-bit depth PNG, found "
                             f"{raw.dtype} with shape {raw.shape}")
        depth = raw.astype(np.float32) * np.float32(depth_scale)
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    return depth


def read_depth_and_intrinsics(depth_path: str | Path, intrinsics_path: str | Path | None,
                              depth_scale: float = 0.001) -> tuple[np.ndarray, Intrinsics]:
    """(depth in metres, intrinsics) of a depth image or a camera-frame point cloud (PCD / PLY,
    :mod:`stairloc.inference.clouds`). Intrinsics come from ``intrinsics_path``; an organised
    cloud without one gives its own."""
    from stairloc.inference.clouds import depth_from_cloud, is_cloud, read_cloud

    intr = read_intrinsics(intrinsics_path) if intrinsics_path is not None else None
    if is_cloud(depth_path):
        return depth_from_cloud(read_cloud(depth_path), intr, str(depth_path))
    if intr is None:
        raise InputError(f"required for the depth image {depth_path} (only an organised "
                         "point cloud carries its own)", "intrinsics")
    return read_depth(depth_path, depth_scale), intr


def _load_yaml(path: Path, what: str) -> dict[str, Any]:
    return read_yaml_mapping(path, what, InputError)


def _numbers(path: Path, field: str, value: Any, n: int | None = None) -> list[float]:
    if isinstance(value, dict) and "data" in value:
        value = value["data"]
    try:
        if isinstance(value, (str, bytes)) or any(isinstance(v, bool) for v in value):
            raise TypeError
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        raise InputError(f"{path}: field {field}: expected a list of numbers") from None
    if n is not None and len(out) != n:
        raise InputError(f"{path}: field {field}: expected {n} numbers, found {len(out)}")
    return out


def intrinsics_from_dict(data: dict[str, Any], source: str = "intrinsics") -> Intrinsics:
    """Intrinsics from a parsed YAML mapping in any of the accepted layouts."""
    path = Path(source)
    try:
        if "camera_matrix" in data:            # camera_calibration output
            k = _numbers(path, "camera_matrix", data["camera_matrix"], 9)
            width, height = data["image_width"], data["image_height"]
            dist = data.get("distortion_coefficients", [])
        elif "K" in data or "k" in data:         # sensor_msgs/CameraInfo
            k = _numbers(path, "K", data.get("K", data.get("k")), 9)
            width, height = data["width"], data["height"]
            dist = data.get("D", data.get("d", []))
        else:
            k = [data["fx"], 0, data["cx"], 0, data["fy"], data["cy"], 0, 0, 1]
            width, height = data["width"], data["height"]
            dist = data.get("dist", data.get("distortion", []))
    except KeyError as exc:
        raise InputError(f"{path}: missing field {exc.args[0]} (expected fx fy cx cy width "
                         "height, or a ROS camera_info layout)") from None
    dist_vals = _numbers(path, "distortion", dist or [])
    values = {}
    for name, v in (("fx", k[0]), ("fy", k[4]), ("cx", k[2]), ("cy", k[5])):
        try:
            if isinstance(v, bool):           # YAML's true/false/yes/no: no pixel coordinate
                raise TypeError
            values[name] = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{path}: field {name}: expected a number, got {v!r}") from None
    fx, fy, cx, cy = values["fx"], values["fy"], values["cx"], values["cy"]
    try:
        w, h = int(width), int(height)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{path}: width and height must be whole numbers of pixels, got "
                         f"{width!r} x {height!r}") from None
    if not (0 < w <= MAX_IMAGE_SIDE and 0 < h <= MAX_IMAGE_SIDE) or w != float(width) \
            or h != float(height):
        raise InputError(f"{path}: width and height must be whole numbers of pixels in "
                         f"1..{MAX_IMAGE_SIDE}, got {width} x {height}")
    side = max(w, h)
    for name, v in (("fx", fx), ("fy", fy)):
        # 0.05 x the image side is a 170-degree field of view, 100 x a 0.6-degree one.
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{path}: field {name}: expected a positive focal length in "
                             f"pixels, got {v}")
        if not 0.05 * side <= v <= 100 * side:
            raise InputError(f"{path}: field {name}: {v:g} px is no focal length of a "
                             f"{w}x{h} camera (expected {0.05 * side:g} to {100 * side:g})")
    for name, v, size in (("cx", cx, w), ("cy", cy, h)):
        if not (math.isfinite(v) and -size <= v <= 2 * size):
            raise InputError(f"{path}: field {name}: expected a principal point near the "
                             f"{w}x{h} image (-{size} to {2 * size}), got {v:g}")
    if not all(math.isfinite(v) for v in dist_vals) or len(dist_vals) not in (0, 4, 5, 8, 12, 14):
        raise InputError(f"{path}: field distortion: expected 4, 5, 8, 12 or 14 finite OpenCV "
                         f"coefficients, found {len(dist_vals)}")
    return Intrinsics(fx, fy, cx, cy, w, h, tuple(dist_vals))


def read_intrinsics(path: str | Path) -> Intrinsics:
    """Intrinsics YAML (see the module docstring)."""
    path = Path(path)
    return intrinsics_from_dict(_load_yaml(path, "intrinsics"), str(path))


def read_extrinsics(path: str | Path) -> tuple[np.ndarray, float]:
    """(base_T_camera 4x4, base_height_m) from an extrinsics YAML (see the module docstring)."""
    path = Path(path)
    data = _load_yaml(path, "extrinsics")
    if "matrix" in data:
        m = data["matrix"]
        if isinstance(m, list) and m and all(isinstance(row, list) for row in m):
            if len(m) != 4 or any(len(row) != 4 for row in m):
                raise InputError(f"{path}: field matrix: expected 4 rows of 4 numbers, got "
                                 f"rows of {[len(row) for row in m]}")
            m = [v for row in m for v in row]
        if isinstance(m, dict) and "data" in m:       # ROS style: {rows, cols, data}
            m = m["data"]
        if not isinstance(m, list):
            raise InputError(f"{path}: field matrix: expected a 4x4 list of numbers (or 16 in "
                             f"a row), got {type(m).__name__}")
        T = np.asarray(_numbers(path, "matrix", m, 16)).reshape(4, 4)
        if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
            raise InputError(f"{path}: field matrix: the bottom row is {T[3].tolist()}, "
                             "expected 0 0 0 1 (a rigid transform)")
    elif "translation" in data and ("rotation_xyzw" in data or "quaternion_xyzw" in data):
        t = _numbers(path, "translation", data["translation"], 3)
        q = _numbers(path, "rotation_xyzw", data.get("rotation_xyzw",
                                                     data.get("quaternion_xyzw")), 4)
        T = np.eye(4)
        T[:3, :3] = quaternion_to_matrix(np.asarray(q))
        T[:3, 3] = t
    else:
        raise InputError(f"{path}: expected 'matrix' (4x4) or 'translation' and 'rotation_xyzw'")
    try:
        base_height = float(data.get("base_height_m", 0.0))
    except (TypeError, ValueError):
        raise InputError(f"{path}: field base_height_m: expected a number of metres") from None
    return T, base_height


def check_frame(rgb: np.ndarray, depth: np.ndarray, intr: Intrinsics,
                names: tuple[str, str, str] = ("rgb", "depth", "intrinsics")) -> None:
    """RGB, depth and intrinsics must agree in size; depth must be float metres. ``names``:
    what to call the three inputs in an error (a command names its flags and files)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"{names[0]}: expected an RGB uint8 image (H, W, 3), found "
                         f"{rgb.dtype} {rgb.shape}")
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
        raise InputError(f"{names[1]}: expected float depth in metres (H, W), found "
                         f"{depth.dtype} {depth.shape}")
    if rgb.shape[:2] != depth.shape:
        raise InputError(f"{names[1]}: size {depth.shape[1]}x{depth.shape[0]} differs from "
                         f"{names[0]}'s {rgb.shape[1]}x{rgb.shape[0]} (depth must be aligned "
                         "to the colour image)")
    if (intr.width, intr.height) != (rgb.shape[1], rgb.shape[0]):
        raise InputError(f"{names[2]}: size {intr.width}x{intr.height} differs from "
                         f"{names[0]}'s {rgb.shape[1]}x{rgb.shape[0]}")


def parse_roi(text: str, width: int, height: int) -> tuple[int, int, int, int]:
    """'x0,y0,x1,y1' (pixels, x1 and y1 exclusive) -> a tuple inside a width x height image."""
    try:
        x0, y0, x1, y1 = (int(round(float(v))) for v in text.split(","))
    except (ValueError, OverflowError):
        raise InputError(f"expected x0,y0,x1,y1 in pixels, got {text!r}", "roi") from None
    return check_roi((x0, y0, x1, y1), width, height)


def check_roi(roi: tuple[int, int, int, int], width: int, height: int) -> tuple[int, int, int, int]:
    x0, y0, x1, y1 = roi
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise InputError(f"{x0},{y0},{x1},{y1} is empty or outside the {width}x{height} "
                         "image (need 0 <= x0 < x1 <= width, 0 <= y0 < y1 <= height)", "roi")
    return roi


def parse_vector(text: str, n: int, what: str) -> np.ndarray:
    """'a,b,c' -> a finite float vector of length n."""
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise InputError(f"{what}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(v) != n or not np.all(np.isfinite(v)):
        raise InputError(f"{what}: expected {n} finite comma-separated numbers, got {text!r}")
    return v
