"""``stairloc localize`` and ``stairloc lines`` end to end, and their answers to bad input."""

import functools
import json
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from stairloc.cli import main
from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.staircase import StairSpec

from conftest import write_frame_files

FIELDS = {"detected", "reason", "roi", "line_backend", "position_m", "first_step_m", "yaw_deg",
          "quaternion_xyzw", "direction", "height_m", "rise_m", "run_m", "width_m", "n_steps",
          "hidden_steps",
          "std", "gravity_camera", "gravity_source", "n_segments", "timings_ms"}


@pytest.fixture(scope="module")
def frame_files(tmp_path_factory):
    """A drawn RGB-D frame of an upward flight 2.5 m ahead, yawed 10 deg, as files."""
    folder = tmp_path_factory.mktemp("frame")
    f = render(StairSpec("up", origin_xy=(0.2, 2.5), yaw_rad=np.radians(10.0)), CameraSpec())
    cv2.imwrite(str(folder / "rgb.png"), f.rgb[:, :, ::-1])
    cv2.imwrite(str(folder / "depth.png"), np.round(f.depth * 1000).astype(np.uint16))
    np.save(folder / "depth.npy", f.depth)
    i = f.intrinsics
    (folder / "cam.yaml").write_text(yaml.safe_dump(
        {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height}))
    (folder / "camera_info.yaml").write_text(yaml.safe_dump(
        {"image_width": 640, "image_height": 480, "camera_name": "d455",
         "camera_matrix": {"rows": 3, "cols": 3, "data": [i.fx, 0, i.cx, 0, i.fy, i.cy, 0, 0, 1]},
         "distortion_model": "plumb_bob",
         "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0, 0, 0, 0, 0]}}))
    return folder, f


def _run(*args):
    """The CLI in a subprocess: (exit code, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "stairloc", *args], capture_output=True, text=True,
                       timeout=120)
    return p.returncode, p.stdout, p.stderr


def _check_top_view(path, rec):
    """The top view's thick first nosing lies where the estimate's ground x, z put it."""
    from stairloc.inference.geometry.gravity import ground_frame_from_gravity
    from stairloc.inference.top_view import STAIR_COLOURS, TopViewStair, top_view_extent

    img = cv2.imread(str(path)).astype(int)
    assert img.shape == (640, 870, 3)
    frame = ground_frame_from_gravity(np.asarray(rec["gravity_camera"]), None)
    stair = TopViewStair.from_estimate(rec, frame, "stair", STAIR_COLOURS[1])
    scale = (640 - 40) / top_view_extent([stair])
    u = int(round(320 + stair.first_step_xz[0] * scale))
    v = int(round(620 - stair.first_step_xz[1] * scale))
    near = np.abs(img[v - 2:v + 3, u - 20:u + 21] - np.array(STAIR_COLOURS[1])).max(axis=2)
    assert (near < 30).mean() > 0.5


def _check_scene_cloud(path, f):
    """The 3D view holds the region's depth coloured by the image, and green nosings that lie on
    the rendered flight's nosings."""
    data = path.read_bytes()
    table = np.frombuffer(data[data.index(b"end_header\n") + 11:],
                          dtype=[("xyz", "<f4", (3,)), ("rgb", "u1", (3,))])
    green = (table["rgb"] == [0, 230, 0]).all(axis=1)
    assert 1000 < (~green).sum() and green.sum() > 100
    # Distance of each green point to the nearest true nosing segment (its two ends).
    a, b = (np.array([n[i] for n in f.nosings_camera]) for i in (0, 1))
    p = table["xyz"][green].astype(np.float64)[:, None, :]
    t = np.clip(np.sum((p - a) * (b - a), axis=2) / np.sum((b - a) ** 2, axis=1), 0, 1)
    d = np.linalg.norm(p - (a + t[..., None] * (b - a)), axis=2).min(axis=1)
    assert np.median(d) < 0.02 and np.percentile(d, 90) < 0.05


def test_localize_end_to_end(frame_files, tmp_path):
    folder, f = frame_files
    out, vis = tmp_path / "out.json", tmp_path / "vis.png"
    code = main(["localize", "--rgb", str(folder / "rgb.png"), "--depth",
                 str(folder / "depth.png"), "--intrinsics", str(folder / "cam.yaml"),
                 "--camera-height", "0.7", "--json", str(out), "--vis", str(vis),
                 "--top-view", str(tmp_path / "top.png"), "--vis-3d", str(tmp_path / "s.ply")])
    assert code == 0
    rec = json.loads(out.read_text())
    assert FIELDS <= set(rec)
    _check_top_view(tmp_path / "top.png", rec)
    _check_scene_cloud(tmp_path / "s.ply", f)
    assert rec["detected"] and rec["line_backend"] == "lsd" and rec["direction"] == "up"
    np.testing.assert_allclose(rec["first_step_m"], f.nosings_camera[0].mean(axis=0), atol=0.03)
    assert abs(rec["yaw_deg"] - 10.0) < 1.0
    assert abs(rec["rise_m"] - 0.17) < 0.01 and abs(rec["run_m"] - 0.28) < 0.01
    assert rec["n_steps"] == 6 and abs(rec["height_m"] - 0.17) < 0.01
    assert set(rec["timings_ms"]) == {"pre", "detector", "lines", "geometry", "total"}
    assert set(rec["std"]) == {"position_m", "first_step_m", "yaw_deg", "height_m", "rise_m",
                               "run_m", "width_m", "gravity_deg"}
    # No gravity given: the scene's planes give it, within a degree of the render's.
    assert rec["gravity_source"] == "scene" and 0 < rec["std"]["gravity_deg"] <= 3.0
    g = np.asarray(f.gravity_camera) / np.linalg.norm(f.gravity_camera)
    assert np.degrees(np.arccos(np.clip(np.dot(rec["gravity_camera"], g), -1, 1))) < 1.0
    assert rec["n_segments"]["kept"] >= 5      # LSD may miss one of the six nosings
    img = cv2.imread(str(vis))
    assert img.shape == (480, 640, 3)
    assert "NaN" not in out.read_text()


def _default_bundle_precisions() -> list[str]:
    from stairloc.benchmarks.latency import bundle_precisions
    from stairloc.inference.bundle import default_bundle

    bundle = default_bundle()
    if bundle is None:
        pytest.skip("this checkout has no default bundle (make models)")
    return bundle_precisions(bundle)


def test_the_default_detector_finds_the_test_frame_with_a_margin_at_every_precision(
        frame_files, tmp_path):
    """Not a bare detection: a score that sits just above the threshold passes on one CPU and
    fails on another (int8 kernels differ between AVX2 and AVX-512 VNNI). The threshold is the
    bundle's own (chosen for its detector)."""
    from stairloc.inference.bundle import default_bundle
    from stairloc.inference.config import load_config

    folder, _ = frame_files
    precisions = _default_bundle_precisions()
    threshold = load_config(default_bundle() / "pipeline.yaml").detector.conf_threshold
    for precision in precisions:
        out = tmp_path / f"{precision}.json"
        assert main(["localize", "--rgb", str(folder / "rgb.png"), "--depth",
                     str(folder / "depth.png"), "--intrinsics", str(folder / "cam.yaml"),
                     "--precision", precision, "--json", str(out)]) == 0
        rec = json.loads(out.read_text())
        assert rec["detected"] and rec["models"]["precision"] == precision
        assert rec["detection"]["conf"] >= threshold + 0.1, (precision, rec["detection"])


def test_localize_with_npy_depth_ros_intrinsics_and_roi(frame_files, tmp_path):
    folder, _ = frame_files
    out = tmp_path / "out.json"
    code = main(["localize", "--rgb", str(folder / "rgb.png"), "--depth",
                 str(folder / "depth.npy"), "--intrinsics", str(folder / "camera_info.yaml"),
                 "--roi", "200,120,500,400", "--json", str(out)])
    assert code == 0
    rec = json.loads(out.read_text())
    assert rec["detected"] and rec["roi"] == [200, 120, 500, 400]
    # No camera height given: the first step's height is read off the floor in front of the
    # flight (a rise of 0.17 m), so the direction comes from the height and the trend.
    assert abs(rec["height_m"] - 0.17) < 0.01 and rec["direction"] == "up"
    assert rec["direction_from_height"] == "up" and rec["direction_from_trend"] == "up"


def test_no_stair_is_a_result_not_an_error(frame_files, tmp_path):
    folder, _ = frame_files
    out = tmp_path / "out.json"
    # A region of bare floor: no segments there, or none that form steps.
    code = main(["localize", "--rgb", str(folder / "rgb.png"), "--depth",
                 str(folder / "depth.png"), "--intrinsics", str(folder / "cam.yaml"),
                 "--roi", "0,400,200,480", "--json", str(out)])
    assert code == 0
    rec = json.loads(out.read_text())
    assert rec["detected"] is False and rec["reason"] and rec["position_m"] is None


def test_lines_command_writes_every_segment(frame_files, tmp_path):
    folder, _ = frame_files
    out = tmp_path / "lines.json"
    # The frame's folder holds its 16-bit depth PNG too: refused by name, nothing written.
    code, _, stderr = _run("lines", "--source", str(folder), "--json", str(out))
    assert code == 2 and "depth.png: a 16-bit greyscale PNG (a depth image?)" in stderr
    assert not out.exists()
    colour = tmp_path / "colour"
    colour.mkdir()
    shutil.copyfile(folder / "rgb.png", colour / "rgb.png")
    cv2.imwrite(str(colour / "grey.png"), cv2.imread(str(folder / "rgb.png"), 0))
    code, stdout, _ = _run("lines", "--source", str(colour), "--json", str(out))
    assert code == 0, stdout
    rec = json.loads(out.read_text())
    names = [i["file"] for i in rec["images"]]
    assert names == ["grey.png", "rgb.png"] and rec["line_backend"] == "lsd"
    rgb = rec["images"][1]
    assert len(rgb["segments_xyxy"]) == len(rgb["scores"]) > 5


_CAMERA = "fy: 382\ncy: 240\nheight: 480\n"
BAD_INTRINSICS = {
    "FXABC": "fx: abc\ncx: 320\nwidth: 640\n" + _CAMERA,
    "FXNULL": "fx: null\ncx: 320\nwidth: 640\n" + _CAMERA,
    "FXLIST": "fx: [1, 2]\ncx: 320\nwidth: 640\n" + _CAMERA,
    "WINF": "fx: 382\ncx: 320\nwidth: .inf\n" + _CAMERA,
    "TINYF": "fx: 1e-300\ncx: 320\nwidth: 640\n" + _CAMERA,
    "HUGECX": "fx: 382\ncx: 1e300\nwidth: 640\n" + _CAMERA,
}


def _encoded(ext: str) -> bytes:
    """A small noisy image encoded as ``ext`` (big enough that cutting 300 bytes leaves data)."""
    img = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    return cv2.imencode(ext, img)[1].tobytes()


def _write_yaml(path, text):
    path.with_suffix(".yaml").write_text(text)


def _bad(args, folder):
    base = {"--rgb": str(folder / "rgb.png"), "--depth": str(folder / "depth.png"),
            "--intrinsics": str(folder / "cam.yaml")}
    base.update(args)
    flat = ["localize"] + [x for kv in base.items() for x in kv if x is not None]
    return _run(*flat)


@pytest.mark.parametrize("change,message", [
    ({"--rgb": "missing.png"}, "missing.png: no such file"),
    ({"--depth": "BAD8"}, "expected a single-channel 16-bit depth PNG"),
    ({"--depth": "SMALL"}, "small.png: size 320x240 differs from --rgb"),
    ({"--depth": "ZEROS"}, "no pixel has a valid depth"),
    ({"--intrinsics": "NEGF"}, "fx: expected a positive focal length"),
    ({"--intrinsics": "WRONGSIZE"}, "wrongsize.yaml: size 1280x720 differs from --rgb"),
    ({"--intrinsics": "NOTYAML"}, "not valid YAML"),
    ({"--roi": "600,10,700,50"}, "--roi: 600,10,700,50 is empty or outside"),
    ({"--roi": "10,10,10,50"}, "is empty or outside"),
    ({"--roi": "a,b"}, "--roi: expected x0,y0,x1,y1"),
    ({"--lines": "NOTONNX"}, "cannot be loaded as an M-LSD ONNX model"),
    ({"--gravity": "0,0,0"}, "gravity: expected a finite, non-zero 3-vector"),
    ({"--imu": "0,0,0,0"}, "expected a unit quaternion x,y,z,w, got [0.0, 0.0, 0.0, 0.0]"),
    ({"--depth-scale": "-1"}, "--depth-scale: expected a positive number"),
    ({"--intrinsics": "FXABC"}, "field fx: expected a number, got 'abc'"),
    ({"--intrinsics": "FXNULL"}, "field fx: expected a number, got None"),
    ({"--intrinsics": "FXLIST"}, "field fx: expected a number, got [1, 2]"),
    ({"--intrinsics": "WINF"}, "width and height must be whole numbers of pixels"),
    ({"--intrinsics": "TINYF"}, "field fx: 1e-300 px is no focal length of a 640x480 camera"),
    ({"--intrinsics": "HUGECX"}, "field cx: expected a principal point near the 640x480"),
    ({"--roi": "inf,0,100,100"}, "--roi: expected x0,y0,x1,y1"),
    ({"--roi": ""}, "--roi: expected x0,y0,x1,y1"),
    ({"--depth": "EMPTYNPY"}, "cannot be read as a .npy array"),
    ({"--threads": "-1"}, "--threads: expected a positive number"),
    ({"--imu": "0,0,0,2"}, "expected a unit quaternion x,y,z,w"),
    ({"--rgb": "CUTPNG"}, "the image file is cut short"),
    ({"--rgb": "CUTJPG"}, "the image file is cut short"),
    ({"--depth": "CUTPNG"}, "the image file is cut short"),
    ({"--rgb": "HUGEPNG"}, "20000x20000 pixels; expected at most 16384 a side"),
])
def test_bad_input_gives_one_line_and_exit_2(frame_files, tmp_path, change, message):
    folder, _ = frame_files
    files = {
        "BAD8": lambda p: cv2.imwrite(str(p.with_suffix(".png")), np.zeros((480, 640), np.uint8)),
        "SMALL": lambda p: cv2.imwrite(str(p.with_suffix(".png")),
                                       np.ones((240, 320), np.uint16)),
        "ZEROS": lambda p: cv2.imwrite(str(p.with_suffix(".png")),
                                       np.zeros((480, 640), np.uint16)),
        "NEGF": lambda p: p.with_suffix(".yaml").write_text(
            "fx: -1\nfy: 382\ncx: 320\ncy: 240\nwidth: 640\nheight: 480\n"),
        "WRONGSIZE": lambda p: p.with_suffix(".yaml").write_text(
            "fx: 382\nfy: 382\ncx: 320\ncy: 240\nwidth: 1280\nheight: 720\n"),
        "NOTYAML": lambda p: p.with_suffix(".yaml").write_text("fx: [1, 2\n"),
        "NOTONNX": lambda p: p.with_suffix(".onnx").write_bytes(b"hello"),
        "EMPTYNPY": lambda p: p.with_suffix(".npy").write_bytes(b""),
        "CUTPNG": lambda p: p.with_suffix(".png").write_bytes(_encoded(".png")[:-300]),
        "CUTJPG": lambda p: p.with_suffix(".jpg").write_bytes(_encoded(".jpg")[:-300]),
        "HUGEPNG": lambda p: p.with_suffix(".png").write_bytes(
            _encoded(".png")[:16] + (20000).to_bytes(4, "big") * 2 + _encoded(".png")[24:]),
        **{name: functools.partial(_write_yaml, text=text)
           for name, text in BAD_INTRINSICS.items()},
    }
    for key, value in list(change.items()):
        if value in files:
            target = tmp_path / value.lower()
            files[value](target)
            suffix = {"--intrinsics": ".yaml", "--lines": ".onnx"}.get(
                key, {"EMPTYNPY": ".npy", "CUTJPG": ".jpg"}.get(value, ".png"))
            change[key] = str(target.with_suffix(suffix))
    code, stdout, stderr = _bad(change, folder)
    assert code == 2, (stdout, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stairloc: error: "), stderr
    assert message in lines[0]
    assert "Traceback" not in stderr


def test_nothing_half_written_on_error(frame_files, tmp_path):
    folder, _ = frame_files
    out = tmp_path / "out.json"
    code, _, _ = _bad({"--roi": "0,0,0,0", "--json": str(out)}, folder)
    assert code == 2 and not out.exists() and list(tmp_path.iterdir()) == []


def test_pitched_camera_with_gravity_or_extrinsics(tmp_path):
    # The same pitched frame, with gravity given as a vector and as a base_T_camera transform.
    cam = CameraSpec(pitch_down_deg=15.0, height_m=0.6)
    f = render(StairSpec("up", origin_xy=(0.0, 2.5)), cam)
    write_frame_files(tmp_path, f)
    # Base frame: x forward, y left, z up, origin on the floor below the camera.
    from stairloc.inference.geometry.gravity import matrix_to_quaternion
    world_to_base = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], dtype=float)
    base_R_cam = world_to_base @ cam.world_R_camera
    (tmp_path / "ext.yaml").write_text(yaml.safe_dump(
        {"translation": [0.0, 0.0, 0.5], "base_height_m": 0.1,
         "rotation_xyzw": matrix_to_quaternion(base_R_cam).tolist()}))
    common = ["localize", "--rgb", str(tmp_path / "rgb.png"), "--depth",
              str(tmp_path / "depth.png"), "--intrinsics", str(tmp_path / "cam.yaml")]
    g = ",".join(f"{v:.9f}" for v in f.gravity_camera)
    records = []
    q_world_cam = ",".join(f"{v:.12f}" for v in matrix_to_quaternion(cam.world_R_camera))
    for extra in ([f"--gravity={g}", "--camera-height", "0.6"],
                  ["--extrinsics", str(tmp_path / "ext.yaml")],
                  [f"--imu={q_world_cam}", "--camera-height", "0.6"]):
        out = tmp_path / "out.json"
        assert main([*common, *extra, "--json", str(out)]) == 0
        records.append(json.loads(out.read_text()))
    for rec in records:
        assert rec["detected"] and rec["direction"] == "up"
        assert abs(rec["height_m"] - 0.17) < 0.01
        assert abs(rec["rise_m"] - 0.17) < 0.005 and abs(rec["yaw_deg"]) < 0.5
    for rec in records[1:]:
        np.testing.assert_allclose(rec["first_step_m"], records[0]["first_step_m"], atol=1e-4)
    code, _, err = _run(*common, f"--gravity={g}", f"--imu={q_world_cam}")
    assert code == 2 and "--gravity and --imu all set the gravity" in err
