"""Arguments several commands share, and turning them into library objects.

Each command module registers its own subparser and calls these; what a flag means is decided
here once (the pipeline to run, the gravity and camera height, the bundle precision).
"""

from __future__ import annotations

import argparse
import importlib.util
import math

from stairloc.inference.common.errors import InputError, StairlocError


def add_bundle_args(p: argparse.ArgumentParser, several: bool = False) -> None:
    """--bundle and --precision; ``several``: --precision takes a comma-separated list
    (checked by :func:`precision_list`)."""
    p.add_argument("--bundle", default=None, metavar="DIR|default",
                   help="a bundle from 'stairloc export bundle' (models + config, verified); "
                        "default: the packaged one")
    if several:
        p.add_argument("--precision", default=None, metavar="fp32|int8|fp16[,...]",
                       help="which of the bundle's models; several are compared")
    else:
        p.add_argument("--precision", default=None, choices=["fp32", "int8", "fp16"],
                       help="which of the bundle's models (default: the bundle's own)")


def add_model_args(p: argparse.ArgumentParser) -> None:
    """The models a command runs, as :func:`pipeline_from_args` reads them: --detector,
    --lines, --bundle / --precision, --config and --threads."""
    p.add_argument("--detector", default=None, metavar="DET.onnx|none",
                   help="YOLOv5-format stair detector ONNX giving the ROI (default: the default "
                        "bundle's; none: no detector, lines over the whole image)")
    p.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd",
                   help="line backend in place of the bundle's (only the lines change: the default "
                        "bundle's detector and config stay)")
    add_bundle_args(p)
    p.add_argument("--config", default=None,
                   help="pipeline YAML: the fields it names replace the bundle's (the rest, "
                        "the detector's threshold among them, stay the bundle's); with "
                        "--detector DET.onnx, over the code's defaults (configs/pipeline.yaml)")
    p.add_argument("--threads", type=int, default=None, help="onnxruntime intra-op threads")


def precision_list(arg: str) -> list[str]:
    """A comma-separated --precision value, each one checked."""
    from stairloc.inference.bundle import PRECISIONS

    out = arg.split(",")
    if any(p not in PRECISIONS for p in out):
        raise InputError(f"--precision {arg}: expected {', '.join(PRECISIONS[:-1])} or "
                         f"{PRECISIONS[-1]} (comma-separated to compare)")
    return out


def positive(value: int, flag: str) -> int:
    """``value`` if it is a positive count, else a one-line error naming ``flag``."""
    if value <= 0:
        raise InputError(f"{flag}: expected a positive number, got {value}")
    return value


def add_frame_args(p: argparse.ArgumentParser) -> None:
    """Camera height and the three ways of giving gravity (one at most)."""
    p.add_argument("--camera-height", type=float, default=None, metavar="H",
                   help="camera height above the floor under it, metres (enables height_m)")
    p.add_argument("--gravity", default=None, metavar="GX,GY,GZ",
                   help="gravity (down) in the camera frame; default 0,1,0 (camera +y); write "
                        "--gravity=-0.1,0.99,0 when the first value is negative")
    p.add_argument("--extrinsics", default=None, metavar="BASE_FROM_CAMERA.yaml",
                   help="camera pose in the robot base frame (z up): gives gravity and height")
    p.add_argument("--imu", default=None, metavar="QX,QY,QZ,QW",
                   help="camera orientation world_R_camera (world z up) from an IMU or SLAM; "
                        "write --imu=-0.1,... when the first value is negative")


def frame_from_args(args: argparse.Namespace):
    """The ground frame (gravity in the camera frame, camera height) the frame flags give."""
    from stairloc.inference.frames import parse_vector, read_extrinsics
    from stairloc.inference.geometry.gravity import (
        assumed_ground_frame,
        ground_frame_from_extrinsics,
        ground_frame_from_gravity,
        ground_frame_from_imu,
    )

    given = [n for n, v in (("--gravity", args.gravity), ("--extrinsics", args.extrinsics),
                            ("--imu", args.imu)) if v is not None]
    if len(given) > 1:
        raise InputError(f"{' and '.join(given)} all set the gravity: give one")
    height = args.camera_height
    if height is not None and not (math.isfinite(height) and height > 0):
        raise InputError(f"--camera-height: expected a positive number of metres, got {height}")
    # The library's errors say what is wrong; here they are prefixed with the flag that gave it.
    try:
        if args.imu is not None:
            return ground_frame_from_imu(parse_vector(args.imu, 4, "--imu"), height)
        if args.extrinsics is not None:
            T, base_height = read_extrinsics(args.extrinsics)
            frame = ground_frame_from_extrinsics(T, base_height)
            if height is not None:
                frame = ground_frame_from_gravity(frame.gravity, height, "extrinsics")
            return frame
        if args.gravity is not None:
            g = parse_vector(args.gravity, 3, "--gravity")
            warn_if_along_optical_axis(g)
            return ground_frame_from_gravity(g, height)
    except InputError as exc:
        flag = given[0]
        text = str(exc)
        if text.startswith(flag):
            raise
        value = args.extrinsics if flag == "--extrinsics" else getattr(args, flag[2:])
        if flag == "--extrinsics" and text.startswith(str(value)):
            raise
        raise InputError(f"{flag} {value}: {text}") from None
    return assumed_ground_frame(args.camera_height)  # the pipeline looks at the scene


def pipeline_from_args(args: argparse.Namespace, detector: bool = True):
    """The pipeline of an inference command (:meth:`Pipeline.open`): --bundle, else
    --detector / --lines / --config, else the default bundle. ``detector=False``: the command
    has no --detector."""
    from stairloc.inference.pipeline import Pipeline

    if args.threads is not None and args.threads <= 0:
        raise InputError(f"--threads: expected a positive number of threads, got {args.threads}")
    bundle, det = getattr(args, "bundle", None), getattr(args, "detector", None)
    if bundle and det and detector and det != "none":
        raise InputError("--bundle and --detector both give a detector: give one (--detector "
                         "none: no detector)")
    return Pipeline.open(bundle=bundle, detector=det if detector else None, lines=args.lines,
                         config=args.config, precision=args.precision, threads=args.threads)


def needs_torch() -> None:
    """Commands that train or export need the [train] extra; say so instead of a traceback.
    (Only looked up, never imported here: the CLI starts without torch.)"""
    try:
        found = importlib.util.find_spec("torch") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise StairlocError("this command needs torch: pip install 'stairloc[train]'")


def add_sensor_arg(p: argparse.ArgumentParser) -> None:
    """--sensor: the synthetic depth sensor (the renderer's ``sensor.model``)."""
    p.add_argument("--sensor", default=None, choices=["analytic", "stereo"],
                   help="depth sensor model: analytic noise on exact depth, or active stereo "
                        "(two IR views with the emitter's dots, semi-global matching; slower); "
                        "default: the synth config's")


#: A given gravity closer than this to the optical axis is flagged (degrees).
ALONG_AXIS_DEG = 8.0


def warn_if_along_optical_axis(gravity) -> bool:
    """Warn (one line) when a given gravity (camera frame) lies within :data:`ALONG_AXIS_DEG`
    of the optical axis: the camera would be looking straight down or up, which is rare on a
    robot and the usual sign of a vector given in another frame. Returns whether it warned."""
    import logging
    import math

    x, y, z = (float(v) for v in gravity)
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0:
        return False
    angle = math.degrees(math.acos(min(1.0, abs(z) / n)))
    if angle >= ALONG_AXIS_DEG:
        return False
    logging.getLogger("stairloc").warning(
        "--gravity %s is %.1f deg from the optical axis: the camera would look straight %s; "
        "if it does not, the vector is in another frame than the camera's (x right, y down, "
        "z forward)", ",".join(f"{v:g}" for v in (x, y, z)), angle, "down" if z > 0 else "up")
    return True
