"""``stairloc bench fuzz``: generated valid and invalid inputs through the CLI, judged by an oracle.

Every case changes one input of a working ``stairloc localize`` call (the colour image, the
depth image or cloud, the intrinsics, the region, gravity / IMU / extrinsics, the camera height,
the depth scale, the thread count, the pipeline config, the bundle, the output paths), or, where
torch is installed, of a ``stairloc val`` call (the dataset YAML and image list, the detector
checkpoint), and says beforehand
whether the result must be accepted (``valid``), refused (``invalid``) or may be either
(``either``: e.g. an 8-bit PNG as depth). The CLI's ``main()`` runs in-process (a case that
exceeds its time limit is a hang), and the outcome is one of:

- ``correct``: accepted as it should be; the JSON written, finite, and parseable;
- ``clean_error``: refused as it should be: exit status 2, one line ``stairloc: error: ...`` that
  names the flag, file or field at fault, and no output written;
- ``traceback``: anything else escaped (an exception, another exit status), or an error line that
  names none of the case's names (a generic message counts as a traceback);
- ``hang``, ``nan`` (a non-finite number in the JSON), ``wrong_accept`` (an invalid case that
  exited 0), ``wrong_refuse`` (a valid case refused), ``half_written`` (an output left by a
  refused case, or a truncated one) and ``clobbered`` (a target that was not a regular file
  replaced).

The goal (the reliability issue): 0 of every outcome but ``correct`` and ``clean_error`` over
10,000 cases. Cases are drawn from a seed, so a failure is reproducible by its number.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import logging
import math
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

OUTCOMES = ("correct", "clean_error", "traceback", "hang", "nan", "wrong_accept",
            "wrong_refuse", "half_written", "clobbered")
GOOD = ("correct", "clean_error")


@dataclass
class Case:
    """One generated call: its arguments (paths inside the case's folder), whether it must be
    accepted, and what a refusal must name (any of these, case-insensitive)."""

    kind: str
    argv: list[str]
    expect: str                              # "valid", "invalid" or "either"
    names: tuple[str, ...] = ()
    #: Paths that were special before the run (symlink, fifo): must still be so after.
    special: dict[str, str] = field(default_factory=dict)


class _TimeoutError(Exception):
    pass


# ------------------------------------------------------------------------------ the base frame


@dataclass(frozen=True)
class BaseFrame:
    """A working input set, written once: colour, 16-bit depth (mm), intrinsics."""

    folder: Path
    rgb: np.ndarray
    depth_mm: np.ndarray
    intrinsics: dict[str, float]


def make_base(folder: Path, seed: int = 3) -> BaseFrame:
    """Render one synthetic staircase frame and write it as localize's files."""
    from stairloc.data.synth.render import render
    from stairloc.data.synth.staircase import StairSpec

    frame = render(StairSpec("up", origin_xy=(0.0, 2.5)), seed=seed)
    folder.mkdir(parents=True, exist_ok=True)
    depth_mm = np.nan_to_num(frame.depth * 1000.0).clip(0, 65535).astype(np.uint16)
    cv2.imwrite(str(folder / "rgb.png"), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "depth.png"), depth_mm)
    k = frame.intrinsics
    intr = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width,
            "height": k.height}
    (folder / "cam.yaml").write_text("".join(f"{a}: {b}\n" for a, b in intr.items()))
    return BaseFrame(folder, frame.rgb, depth_mm, intr)


# ------------------------------------------------------------------------------ generators


def _yaml(d: dict[str, Any]) -> str:
    import yaml

    return yaml.safe_dump(d, sort_keys=False)


_BAD_NUMBERS: tuple[Any, ...] = ("abc", None, [1, 2], {"a": 1}, -1.0, 0.0, float("inf"),
                                 float("nan"), 1e-300, 1e300, "", True)


def _intrinsics_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    intr = dict(base.intrinsics)
    key = str(rng.choice(list(intr)))
    choice = rng.integers(0, 4)
    if choice == 0:                                          # a small valid change
        if key not in ("width", "height"):
            intr[key] = float(intr[key]) * float(rng.uniform(0.98, 1.02))
        expect = "valid"
    elif choice == 1:                                         # a bad value
        intr[key] = _BAD_NUMBERS[int(rng.integers(len(_BAD_NUMBERS)))]
        # A principal point on the image's edge is odd, not impossible.
        # A principal point off the image's centre (even off its edge: a crop) is allowed
        # within one image size of it.
        value = intr[key]
        near = (isinstance(value, float) and not isinstance(value, bool)
                and math.isfinite(value) and abs(value) <= 1.0)
        expect = "either" if key in ("cx", "cy") and near else "invalid"
    elif choice == 2:                                         # a field missing
        intr.pop(key)
        expect = "invalid"
    else:                                                     # not the image's size
        intr[str(rng.choice(["width", "height"]))] = int(rng.integers(10, 5000))
        expect = "invalid"
    path = d / "cam.yaml"
    if rng.random() < 0.05:
        path.write_bytes(bytes(rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8)))
        expect = "invalid"
    elif rng.random() < 0.03:
        path.write_text("a: &a [1,1,1,1,1,1,1,1]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a]\n"
                        "c: &c [*b,*b,*b,*b,*b,*b,*b,*b]\nd: [*c,*c,*c,*c,*c,*c,*c,*c]\n")
        expect = "invalid"
    else:
        path.write_text(_yaml(intr))
    return Case("intrinsics", ["--intrinsics", str(path)], expect,
                ("--intrinsics", "cam.yaml", key))


def _roi_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    w, h = base.intrinsics["width"], base.intrinsics["height"]
    valid = [f"{int(w * 0.1)},{int(h * 0.1)},{int(w * 0.9)},{int(h * 0.9)}",
             f"0,0,{int(w)},{int(h)}"]
    invalid = ["inf,0,100,100", "", "1,2,3", "a,b,c,d", "100,100,10,10", "-5,0,10,10",
               f"0,0,{int(w) * 10**9},10", "nan,0,10,10", "1,2,3,4,5", "0,0,0,0",
               f"{int(w)},{int(h)},{int(w) + 5},{int(h) + 5}", "1e400,0,1,1"]
    if rng.random() < 0.3:
        return Case("roi", [f"--roi={valid[int(rng.integers(len(valid)))]}"], "valid",
                    ("--roi",))
    return Case("roi", [f"--roi={invalid[int(rng.integers(len(invalid)))]}"], "invalid",
                ("--roi",))


def _vector_case(rng: np.random.Generator, flag: str, valid: list[str],
                 invalid: list[str]) -> Case:
    if rng.random() < 0.35:
        return Case(flag[2:], [f"{flag}={valid[int(rng.integers(len(valid)))]}"], "valid",
                    (flag,))
    return Case(flag[2:], [f"{flag}={invalid[int(rng.integers(len(invalid)))]}"], "invalid",
                (flag,))


def _gravity_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    return _vector_case(rng, "--gravity", ["0,1,0", "0.1,0.99,0", "0,2,0.1"],
                        ["0,0,0", "nan,1,0", "1,2", "a,b,c", "inf,0,0", "0,1,0,0", "1e400,0,0",
                         ""])


def _imu_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    # world_R_camera of a level camera looking along world +y: camera z -> world y.
    level = "-0.7071068,0,0,0.7071068"
    return _vector_case(rng, "--imu", [level, "-0.70742,0,0,0.70742"],
                        ["0,0,0,2", "0,0,0,0", "1,2,3", "nan,0,0,1", "inf,0,0,1", "a,b,c,d", ""])


def _extrinsics_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    good = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.7],
            [0.0, 0.0, 0.0, 1.0]]
    variants: list[tuple[Any, str]] = [
        ({"matrix": good}, "valid"),
        ({"matrix": 5}, "invalid"),
        ({"matrix": {"rows": 4, "cols": 4, "data": list(itertools.chain(*good))}},
         "valid"),                                       # ROS style
        ({"matrix": {"data": 5}}, "invalid"),
        ({"matrix": [good[0], good[1][:3], good[2], good[3]]}, "invalid"),
        ({"matrix": good[:3] + [[1.0, 2.0, 3.0, 4.0]]}, "invalid"),
        ({"matrix": [[2.0 * v for v in row] for row in good[:3]] + [good[3]]}, "invalid"),
        ({"matrix": [[float("nan")] * 4] * 3 + [good[3]]}, "invalid"),
        ({"rotation": "x"}, "invalid"),
        ("", "invalid"),
    ]
    data, expect = variants[int(rng.integers(len(variants)))]
    path = d / "base_from_camera.yaml"
    path.write_text(_yaml(data) if isinstance(data, dict) else data)
    return Case("extrinsics", ["--extrinsics", str(path)], expect,
                ("--extrinsics", "base_from_camera.yaml", "matrix"))


def _scalar_case(rng: np.random.Generator, flag: str, valid: list[str], invalid: list[str]
                 ) -> Case:
    if rng.random() < 0.35:
        return Case(flag[2:], [flag, valid[int(rng.integers(len(valid)))]], "valid", (flag,))
    return Case(flag[2:], [f"{flag}={invalid[int(rng.integers(len(invalid)))]}"], "invalid",
                (flag,))


def _camera_height_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    return _scalar_case(rng, "--camera-height", ["0.7", "1.2"],
                        ["-1", "0", "nan", "inf", "abc", "1e400"])


def _depth_scale_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    return _scalar_case(rng, "--depth-scale", ["0.001", "0.0011"],
                        ["0", "-0.001", "nan", "inf", "abc"])


def _threads_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    return _scalar_case(rng, "--threads", ["1", "2"], ["-1", "0", "abc", "1.5"])


def _image_bytes_case(rng: np.random.Generator, base: BaseFrame, d: Path, which: str) -> Case:
    """A colour or depth image file damaged (or re-encoded)."""
    src = base.folder / ("rgb.png" if which == "rgb" else "depth.png")
    data = src.read_bytes()
    choice = int(rng.integers(0, 7))
    name, expect = f"{which}.png", "invalid"
    if choice == 0:
        blob = b""
    elif choice == 1:
        blob = data[:int(rng.integers(1, len(data)))]
    elif choice == 2:
        blob = bytes(rng.integers(0, 256, int(rng.integers(10, 5000)), dtype=np.uint8))
    elif choice == 3:                                   # a valid re-encoding
        if which == "rgb":
            name = f"{which}.jpg"
            blob = cv2.imencode(".jpg", cv2.cvtColor(base.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
        else:
            blob = data
        expect = "valid"
    elif choice == 4:                                   # another size than the other image
        img = (cv2.cvtColor(base.rgb, cv2.COLOR_RGB2BGR) if which == "rgb" else base.depth_mm)
        blob = cv2.imencode(".png", img[: img.shape[0] // 2])[1].tobytes()
    elif choice == 5:                                   # a PNG header claiming 20000 x 20000
        blob = data[:16] + (20000).to_bytes(4, "big") + (20000).to_bytes(4, "big") + data[24:]
    else:                                               # the other image's kind
        if which == "rgb":
            blob = (base.folder / "depth.png").read_bytes()   # a 16-bit depth as colour
        else:
            blob = (base.folder / "rgb.png").read_bytes()
            expect = "either"                           # 8-bit colour as depth: refused or not
    path = d / name
    path.write_bytes(blob)
    flag = "--rgb" if which == "rgb" else "--depth"
    return Case(which, [flag, str(path)], expect, (flag, name, path.name))


def _rgb_case(rng, base, d):
    return _image_bytes_case(rng, base, d, "rgb")


def _depth_png_case(rng, base, d):
    return _image_bytes_case(rng, base, d, "depth")


def _depth_npy_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    metres = base.depth_mm.astype(np.float32) / 1000.0
    path = d / "depth.npy"
    choice = int(rng.integers(0, 7))
    expect = "invalid"
    if choice == 0:
        np.save(path, metres)
        expect = "valid"
    elif choice == 1:
        path.write_bytes(b"")
    elif choice == 2:
        np.save(path, metres[:-1])
    elif choice == 3:
        np.save(path, metres.astype(np.complex64))
    elif choice == 4:
        np.save(path, np.full_like(metres, np.nan))
    elif choice == 5:
        np.save(path, np.zeros_like(metres))
    else:
        np.save(path, np.stack([metres, metres]))
    return Case("depth_npy", ["--depth", str(path)], expect, ("--depth", "depth.npy"))


def _config_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    variants: list[tuple[str, str, tuple[str, ...]]] = [
        ("parallel:\n  iterations: .inf\n", "invalid", ("parallel.iterations",)),
        ("parallel:\n  iterations: 300\n", "valid", ()),
        ("geometry:\n  min_nosings: -2\n", "invalid", ("geometry.min_nosings",)),
        ("geometry:\n  max_tilt_deg: 15.0\n", "valid", ()),
        ("geometry:\n  rise_range_m: [0.3, 0.1]\n", "invalid", ("geometry.rise_range_m",)),
        ("lines:\n  depth_edges:\n    mode: sometimes\n", "invalid",
         ("lines.depth_edges.mode",)),
        ("lines:\n  depth_edges:\n    mode: always\n", "valid", ()),
        ("nonsense: 1\n", "invalid", ("nonsense",)),
        ("depth: [1, 2]\n", "invalid", ("depth",)),
        ("- a\n- b\n", "invalid", ("config",)),
        ("depth:\n  min_range_m: 5\n  max_range_m: 1\n", "invalid", ("depth.min_range_m",)),
        ("detector:\n  conf_threshold: 2\n", "invalid", ("detector.conf_threshold",)),
        ("gravity:\n  inlier_deg: abc\n", "invalid", ("gravity.inlier_deg",)),
        ("", "valid", ()),
    ]
    text, expect, names = variants[int(rng.integers(len(variants)))]
    path = d / "pipeline.yaml"
    path.write_text(text)
    return Case("config", ["--config", str(path)], expect, ("--config", "pipeline.yaml",
                                                            *names))


def _output_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    """Where the outputs go: a folder, below a file, a symlink (followed and kept)."""
    choice = int(rng.integers(0, 5))
    if choice == 0:
        (d / "outdir").mkdir()
        return Case("output", ["--json", str(d / "outdir")], "invalid", ("--json", "outdir"))
    if choice == 1:
        (d / "afile").write_text("x")
        return Case("output", ["--json", str(d / "afile" / "o.json")], "invalid",
                    ("--json", "afile"))
    if choice == 2:
        (d / "visdir").mkdir()
        return Case("output", ["--vis", str(d / "visdir")], "invalid", ("--vis", "visdir"))
    if choice == 3:
        target = d / "real.json"
        target.write_text("{}")
        link = d / "link.json"
        link.symlink_to(target)
        return Case("output", ["--json", str(link)], "valid", ("--json",),
                    special={str(link): "symlink"})
    return Case("output", ["--vis", str(d / "vis.png")], "valid", ("--vis",))


def _cloud_points(base: BaseFrame) -> np.ndarray:
    """The base depth as an organised cloud (camera frame, metres; NaN without depth)."""
    k = base.intrinsics
    z = base.depth_mm.astype(np.float64) / 1000.0
    z[z <= 0] = np.nan
    v, u = np.mgrid[0:z.shape[0], 0:z.shape[1]]
    return np.stack([(u - k["cx"]) / k["fx"] * z, (v - k["cy"]) / k["fy"] * z, z],
                    axis=-1).reshape(-1, 3)


def _cloud_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    """A point cloud as --depth: organised PCD (with or without --intrinsics), unorganised PLY,
    damaged files, a cloud behind the camera, an unorganised one without intrinsics."""
    from stairloc.inference.clouds import pcd_bytes

    pts = _cloud_points(base)
    h, w = base.depth_mm.shape
    choice = int(rng.integers(0, 7))
    extra: list[str] = []
    expect = "invalid"
    if choice in (0, 1):                               # organised PCD
        path = d / "cloud.pcd"
        path.write_bytes(pcd_bytes(pts.astype(np.float32), (h, w)))
        expect = "valid"
        if choice == 1:
            extra = ["--no-intrinsics"]
    elif choice == 2:                                  # unorganised ASCII PLY
        path = d / "cloud.ply"
        good = pts[np.isfinite(pts).all(axis=1)][::7]
        lines = [f"{x:.5f} {y:.5f} {z:.5f}" for x, y, z in good]
        path.write_text("ply\nformat ascii 1.0\nelement vertex " + str(len(lines))
                        + "\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
                        + "\n".join(lines) + "\n")
        expect = "valid"
        if rng.random() < 0.5:
            extra, expect = ["--no-intrinsics"], "invalid"   # unorganised: intrinsics needed
    elif choice == 3:                                  # truncated
        path = d / "cloud.pcd"
        data = pcd_bytes(pts.astype(np.float32), (h, w))
        path.write_bytes(data[:int(rng.integers(1, len(data)))])
    elif choice == 4:                                  # not in the camera frame: all behind it
        path = d / "cloud.pcd"
        behind = pts.copy()
        behind[:, 2] *= -1
        path.write_bytes(pcd_bytes(behind.astype(np.float32), (h, w)))
    elif choice == 5:                                  # random bytes
        path = d / "cloud.ply"
        path.write_bytes(b"ply\n" + bytes(rng.integers(0, 256, 300, dtype=np.uint8)))
    else:                                              # a header that lies about the count
        path = d / "cloud.ply"
        path.write_text("ply\nformat ascii 1.0\nelement vertex 100000000\nproperty float x\n"
                        "property float y\nproperty float z\nend_header\n0 0 1\n")
    return Case("cloud", ["--depth", str(path), *extra], expect,
                ("--depth", path.name, "--intrinsics", "intrinsics"))


def _bundle_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    """A copy of the default bundle (models hard-linked) with one thing changed: a manifest
    field's type, a model missing or linked outside, a truncated model, a precision remapped."""
    from stairloc.inference.bundle import default_bundle

    src = default_bundle()
    dst = d / "bundle"
    dst.mkdir()
    for f in src.iterdir():
        if f.is_file():
            try:
                os.link(f, dst / f.name)
            except OSError:
                shutil.copy2(f, dst / f.name)
    manifest_path = dst / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    choice = int(rng.integers(0, 8))
    expect = "invalid"
    names: tuple[str, ...] = ("--bundle", "bundle", "manifest")
    if choice == 0:
        expect = "valid"
    elif choice == 1:
        manifest["files"] = {k: "abc" for k in manifest.get("files", {})}
    elif choice == 2:
        manifest.setdefault("models", {}).pop("detector", None)
    elif choice == 3:
        models = manifest.setdefault("models", {})
        models["int8"] = "detector.onnx"
    elif choice == 4:
        (dst / "detector.onnx").unlink()
        names = ("--bundle", "detector.onnx")
    elif choice == 5:
        (dst / "detector.onnx").unlink()
        outside = d / "outside.onnx"
        shutil.copy2(src / "detector.onnx", outside)
        (dst / "detector.onnx").symlink_to(outside)
        names = ("--bundle", "detector.onnx", "outside")
    elif choice == 6:
        model = dst / "detector.onnx"
        data = model.read_bytes()
        model.unlink()                                # not the shared hard link
        model.write_bytes(data[: len(data) // 2])
        names = ("--bundle", "detector.onnx")
    else:
        manifest["models"] = ["detector.onnx"]
    if choice in (0, 1, 2, 3, 7):
        manifest_path.unlink()
        manifest_path.write_text(json.dumps(manifest))
        if choice == 0:
            # Unchanged content: a rewrite of the same JSON must still verify.
            manifest_path.write_text((src / "manifest.json").read_text())
    return Case("bundle", ["--bundle", str(dst)], expect, names)


def _readers_base(base: BaseFrame) -> tuple[Path, Path]:
    """A tiny YOLO dataset (3 images, one class) and a tiny detector checkpoint beside the base
    frame, made once: the inputs of ``stairloc val`` (needs torch)."""
    root = base.folder / "readers"
    data, ckpt = root / "ds" / "data.yaml", root / "tiny.pt"
    if data.is_file() and ckpt.is_file():
        return data, ckpt
    from stairloc.training.checkpoint import save_checkpoint
    from stairloc.training.yolo_model import YoloV5, load_arch

    rng = np.random.default_rng(0)
    for split in ("images", "labels"):
        (root / "ds" / "train" / split).mkdir(parents=True, exist_ok=True)
    for k in range(3):
        img = (rng.random((64, 64, 3)) * 200).astype(np.uint8)
        cv2.imwrite(str(root / "ds" / "train" / "images" / f"{k}.png"), img)
        (root / "ds" / "train" / "labels" / f"{k}.txt").write_text("0 0.5 0.5 0.3 0.3\n")
    data.write_text("path: .\ntrain: train/images\nval: train/images\nnames: [stair]\n")
    model = YoloV5(load_arch("yolov5n", 1), ["stair"])
    save_checkpoint(ckpt, {"arch": model.arch, "names": model.names,
                           "model": model.state_dict()})
    return data, ckpt


def _val(data: Path, ckpt: Path, *extra: str) -> list[str]:
    return ["val", "--data", str(data), "--weights", str(ckpt), "--img", "64", "--batch", "2",
            *extra]


def _dataset_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    """``stairloc val`` on a changed copy of the tiny dataset's YAML, list or images."""
    data, ckpt = _readers_base(base)
    ds = data.parent
    variants: list[tuple[str, str, tuple[str, ...]]] = [
        ("path: {root}\ntrain: train/images\nval: train/images\nnames: [stair]\n", "valid",
         ()),
        ("path: {root}\ntrain: train/images\nval: train/images\nnc: two\nnames: [stair]\n",
         "invalid", ("nc",)),
        ("path: .nan\ntrain: train/images\nval: train/images\nnames: [stair]\n", "invalid",
         ("path",)),
        ("path: {root}\ntrain: train/images\nval: train/images\nnc: 1\n", "valid", ()),
        ("path: {root}\ntrain: 5\nnames: [stair]\n", "invalid", ("train",)),
        ("path: {root}\nval: nowhere/images\nnames: [stair]\n", "invalid", ("nowhere",)),
        ("path: {root}\nval: {list}\nnames: [stair]\n", "invalid", ("outside",)),
        ("path: {root}\nnames: [stair]\n", "invalid", ("train", "val")),
        ("path: {root}\ntrain: train/images\nval: train/images\nnames: [stair, stair2]\n"
         "nc: 3\n", "invalid", ("nc",)),
        ("- not\n- a mapping\n", "invalid", ("data.yaml", "mapping")),
    ]
    text, expect, names = variants[int(rng.integers(len(variants)))]
    listing = d / "list.txt"
    listing.write_text(f"{ds / 'train' / 'images' / '0.png'}\n{base.folder / 'rgb.png'}\n")
    yaml_path = d / "data.yaml"
    yaml_path.write_text(text.format(root=ds, list=listing))
    return Case("dataset", _val(yaml_path, ckpt), expect, ("--data", "data.yaml", *names))


def _checkpoint_case(rng: np.random.Generator, base: BaseFrame, d: Path) -> Case:
    """``stairloc val`` with a damaged, foreign or legacy checkpoint (or the good one)."""
    import pickle

    data, ckpt = _readers_base(base)
    good = ckpt.read_bytes()
    choice = int(rng.integers(0, 6))
    path, expect = d / "weights.pt", "invalid"
    if choice == 0:
        path.write_bytes(good)
        expect = "valid"
    elif choice == 1:
        path.write_bytes(b"")
    elif choice == 2:
        path.write_bytes(good[:int(rng.integers(1, len(good)))])
    elif choice == 3:
        path.write_bytes(bytes(rng.integers(0, 256, 400, dtype=np.uint8)))
    elif choice == 4:
        path.write_bytes(pickle.dumps({"model": 1}, protocol=2))
    else:
        path = d / "missing.pt"
    return Case("checkpoint", _val(data, path), expect, ("--weights", path.name))


GENERATORS: dict[str, Callable[[np.random.Generator, BaseFrame, Path], Case]] = {
    "intrinsics": _intrinsics_case, "roi": _roi_case, "gravity": _gravity_case,
    "imu": _imu_case, "extrinsics": _extrinsics_case, "camera_height": _camera_height_case,
    "depth_scale": _depth_scale_case, "threads": _threads_case, "rgb": _rgb_case,
    "depth_png": _depth_png_case, "depth_npy": _depth_npy_case, "config": _config_case,
    "output": _output_case, "cloud": _cloud_case, "bundle": _bundle_case,
}


#: Cases of the training side's readers (``stairloc val``): only where torch is installed.
READER_GENERATORS = {"dataset": _dataset_case, "checkpoint": _checkpoint_case}


def _generators() -> dict[str, Callable[[np.random.Generator, BaseFrame, Path], Case]]:
    import importlib.util

    if importlib.util.find_spec("torch") is None:
        return dict(GENERATORS)
    return {**GENERATORS, **READER_GENERATORS}


def generate(rng: np.random.Generator, base: BaseFrame, folder: Path) -> Case:
    """One case in ``folder``: one input of the base call changed."""
    generators = _generators()
    kind = str(rng.choice(list(generators)))
    case = generators[kind](rng, base, folder)
    if case.argv[0] == "val":
        case.argv = [*case.argv, "--json", str(folder / "out.json")]
        return case
    argv = ["localize"]
    own = [a for a in case.argv if a != "--no-intrinsics"]
    flags = {a.split("=")[0] for a in case.argv if a.startswith("--")}
    defaults = {"--rgb": str(base.folder / "rgb.png"),
                "--depth": str(base.folder / "depth.png"),
                "--intrinsics": str(base.folder / "cam.yaml")}
    if "--no-intrinsics" in flags:                   # a cloud that must give its own
        defaults.pop("--intrinsics")
    for flag, value in defaults.items():
        if flag not in flags:
            argv += [flag, value]
    argv += own
    if "--json" not in flags:
        argv += ["--json", str(folder / "out.json")]
    case.argv = argv
    return case


# ------------------------------------------------------------------------------ the oracle


def _outputs(argv: list[str]) -> list[Path]:
    return [Path(argv[i + 1]) for i, a in enumerate(argv[:-1]) if a in ("--json", "--vis")]


def _json_ok(path: Path) -> str | None:
    """None if ``path`` is complete JSON with only finite numbers, else the outcome."""
    def refuse(name: str) -> float:
        raise ValueError(name)

    try:
        text = path.read_text()
        json.loads(text, parse_constant=refuse)
    except ValueError as exc:
        return "nan" if str(exc) in ("NaN", "Infinity", "-Infinity") else "half_written"
    except OSError:
        return "half_written"
    return None


def judge(case: Case, code: int | None, err: str, escaped: bool, hung: bool) -> str:
    """The case's outcome (see the module docstring)."""
    for path, kind in case.special.items():
        p = Path(path)
        if kind == "symlink" and not p.is_symlink():
            return "clobbered"
    if hung:
        return "hang"
    if escaped or code not in (0, 2):
        return "traceback"
    outs = [p for p in _outputs(case.argv) if not any(str(p) == s for s in case.special)]
    if code == 0:
        if case.expect == "invalid":
            return "wrong_accept"
        for p in _outputs(case.argv):
            if not p.exists():
                return "half_written"
            if p.suffix == ".json":
                bad = _json_ok(p)
                if bad:
                    return bad
        return "correct"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if len(lines) != 1 or not lines[0].startswith("stairloc: error: "):
        return "traceback"
    low = lines[0].lower()
    if case.names and not any(n.lower() in low for n in case.names):
        return "traceback"                    # a generic message names nothing
    if any(p.exists() and p.is_file() and not p.is_symlink() for p in outs):
        return "half_written"
    return "wrong_refuse" if case.expect == "valid" else "clean_error"


def run_case(case: Case, main: Callable[[list[str]], int], timeout_s: float
             ) -> tuple[int | None, str, bool, bool, str]:
    """Run the CLI's ``main`` in-process: (exit status, stderr, escaped, hung, escaped's
    text)."""
    err, out = io.StringIO(), io.StringIO()

    def alarm(signum, frame):
        raise _TimeoutError

    use_alarm = hasattr(signal, "SIGALRM")
    if use_alarm:
        old = signal.signal(signal.SIGALRM, alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
    code, escaped, hung, text = None, False, False, ""
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = main(case.argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
    except _TimeoutError:
        hung = True
    except Exception as exc:  # the point is to catch whatever escapes
        escaped, text = True, f"{type(exc).__name__}: {exc}"
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    return code, err.getvalue(), escaped, hung, text


def fuzz(main: Callable[[list[str]], int], n: int, seed: int = 0, timeout_s: float = 20.0,
         workdir: Path | None = None, progress: bool = True) -> dict[str, Any]:
    """Run ``n`` generated cases through ``main`` (the CLI's: passed in, so that the benchmarks
    do not import the command line); the tally and every case that was not ``correct`` or
    ``clean_error`` (its number, kind, arguments and what it printed)."""
    from tqdm import tqdm

    root = Path(tempfile.mkdtemp(prefix="stairloc-fuzz-", dir=workdir))
    tally = dict.fromkeys(OUTCOMES, 0)
    by_kind: dict[str, dict[str, int]] = {}
    failures: list[dict[str, Any]] = []
    logging.disable(logging.WARNING)          # the pipeline's warnings: not the cases' output
    t0 = time.perf_counter()
    try:
        base = make_base(root / "base")
        for k in tqdm(range(n), desc="fuzz", unit="case", disable=None if progress else True):
            rng = np.random.default_rng([seed, k])
            folder = root / f"case{k}"
            folder.mkdir()
            case = generate(rng, base, folder)
            code, err, escaped, hung, text = run_case(case, main, timeout_s)
            outcome = judge(case, code, err, escaped, hung)
            tally[outcome] += 1
            by_kind.setdefault(case.kind, dict.fromkeys(OUTCOMES, 0))[outcome] += 1
            if outcome not in GOOD:
                inputs = {p.name: p.read_text(errors="replace")[:500]
                          for p in sorted(folder.glob("*.yaml")) if p.stat().st_size < 2000}
                failures.append({"case": k, "kind": case.kind, "outcome": outcome,
                                 "expect": case.expect, "argv": case.argv[1:],
                                 "inputs": inputs, "stderr": (text or err)[-500:]})
            shutil.rmtree(folder, ignore_errors=True)
    finally:
        logging.disable(logging.NOTSET)
        shutil.rmtree(root, ignore_errors=True)
    return {"cases": n, "seed": seed, "wall_s": time.perf_counter() - t0, "outcomes": tally,
            "by_kind": by_kind, "failures": failures}


def format_fuzz(record: dict[str, Any]) -> str:
    t = record["outcomes"]
    head = "| kind | cases | " + " | ".join(OUTCOMES) + " |"
    rows = [head, "|" + "---|" * (2 + len(OUTCOMES))]
    for kind, counts in sorted(record["by_kind"].items()):
        rows.append(f"| {kind} | {sum(counts.values())} | "
                    + " | ".join(str(counts[o]) for o in OUTCOMES) + " |")
    rows.append(f"| all | {record['cases']} | " + " | ".join(str(t[o]) for o in OUTCOMES) + " |")
    bad = sum(v for k, v in t.items() if k not in GOOD)
    rows.append("")
    rows.append(f"{record['cases']} cases in {record['wall_s']:.0f} s (seed {record['seed']}): "
                f"{bad} not correct or a clean error.")
    for f in record["failures"][:20]:
        rows.append(f"- case {f['case']} ({f['kind']}, {f['outcome']}, expected {f['expect']}): "
                    f"{' '.join(f['argv'])}: {f['stderr'].strip().splitlines()[-1:]}")
    return "\n".join(rows)
