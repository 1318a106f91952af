"""Point clouds as depth (PCD, PLY): organised clouds give the depth image and their own
intrinsics, unorganised ones are projected through given intrinsics; bad clouds are one line."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from stairloc.cli import main
from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.staircase import StairSpec
from stairloc.inference.clouds import depth_from_cloud, fit_intrinsics, pcd_bytes, read_cloud
from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import unproject

from conftest import one_line_error


def ply_bytes(points: np.ndarray, fmt: str = "binary_little_endian") -> bytes:
    pts = np.asarray(points, dtype=np.float32)
    head = (f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {len(pts)}\n"
            "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
            "element face 0\nproperty list uchar int vertex_indices\nend_header\n").encode()
    if fmt == "ascii":
        return head + "".join(f"{x} {y} {z} 7\n" for x, y, z in pts).encode()
    order = "<" if fmt == "binary_little_endian" else ">"
    table = np.zeros(len(pts), dtype=[("x", order + "f4"), ("y", order + "f4"),
                                      ("z", order + "f4"), ("red", "u1")])
    table["x"], table["y"], table["z"] = pts.T
    return head + table.tobytes()


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    out = tmp_path_factory.mktemp("clouds")
    f = render(StairSpec("up", origin_xy=(0.1, 2.4)), CameraSpec(pitch_down_deg=10.0))
    h, w = f.depth.shape
    v, u = np.indices((h, w))
    pts = unproject(np.column_stack((u.ravel(), v.ravel())), f.depth.ravel(), f.intrinsics)
    pts[f.depth.ravel() <= 0] = np.nan
    cv2.imwrite(str(out / "rgb.png"), f.rgb[:, :, ::-1])
    cv2.imwrite(str(out / "depth.png"), np.round(f.depth * 1000).astype(np.uint16))
    i = f.intrinsics
    (out / "cam.yaml").write_text(yaml.safe_dump(
        {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height}))
    (out / "organised.pcd").write_bytes(pcd_bytes(pts, (h, w)))
    valid = pts[np.isfinite(pts[:, 2])]
    (out / "cloud.ply").write_bytes(ply_bytes(valid))
    (out / "cloud.pcd").write_bytes(pcd_bytes(valid))
    return out, f, pts


def _localize(folder, depth, *extra):
    out = folder / f"{depth}.json"
    args = ["localize", "--rgb", str(folder / "rgb.png"), "--depth", str(folder / depth),
            "--camera-height", "1.2", "--json", str(out), *extra]
    return main(args), (json.loads(out.read_text()) if out.is_file() else None)


def test_an_organised_cloud_gives_depth_and_its_own_intrinsics(scene):
    folder, f, _ = scene
    fitted = fit_intrinsics(read_cloud(folder / "organised.pcd"))
    i = f.intrinsics
    assert np.allclose([fitted.fx, fitted.fy, fitted.cx, fitted.cy], [i.fx, i.fy, i.cx, i.cy],
                       atol=0.05)
    code, png = _localize(folder, "depth.png", "--intrinsics", str(folder / "cam.yaml"))
    assert code == 0 and png["detected"]
    code, rec = _localize(folder, "organised.pcd")            # no --intrinsics
    assert code == 0 and rec["detected"] and rec["direction"] == "up"
    assert rec["inputs"]["intrinsics"] is None
    assert abs(rec["inputs"]["intrinsics_fitted"]["fx"] - i.fx) < 0.05
    np.testing.assert_allclose(rec["first_step_m"], png["first_step_m"], atol=0.01)


@pytest.mark.parametrize("name", ["cloud.ply", "cloud.pcd"])
def test_an_unorganised_cloud_is_projected_through_the_intrinsics(scene, name):
    folder, f, _ = scene
    depth, _ = depth_from_cloud(read_cloud(folder / name), f.intrinsics)
    has = f.depth > 0
    assert np.mean(depth[has] > 0) > 0.97
    both = has & (depth > 0)
    assert np.percentile(np.abs(depth[both] - f.depth[both]), 99) < 0.01
    code, rec = _localize(folder, name, "--intrinsics", str(folder / "cam.yaml"))
    assert code == 0 and rec["detected"] and rec["direction"] == "up"


@pytest.mark.parametrize("fmt", ["ascii", "binary_big_endian"])
def test_ply_formats_read_alike(tmp_path, fmt):
    pts = np.array([[0.1, -0.2, 1.5], [0.0, 0.0, 2.0], [-0.3, 0.4, 3.25]])
    (tmp_path / "c.ply").write_bytes(ply_bytes(pts, fmt))
    np.testing.assert_allclose(read_cloud(tmp_path / "c.ply").points, pts, atol=1e-6)


def test_ascii_pcd_with_extra_fields(tmp_path):
    text = ("VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
            "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n0.5 0.25 2.0 0\nnan nan nan 0\n")
    (tmp_path / "a.pcd").write_text(text)
    pts = read_cloud(tmp_path / "a.pcd").points
    np.testing.assert_allclose(pts[0], [0.5, 0.25, 2.0])
    assert np.isnan(pts[1]).all()


def test_bad_clouds_are_one_line_errors(scene, tmp_path, capsys):
    folder, _, pts = scene
    rgb = str(folder / "rgb.png")

    def run(depth, *extra):
        return main(["localize", "--rgb", rgb, "--depth", str(depth), *extra])

    assert run(folder / "cloud.ply") == 2
    assert "unorganised cloud needs intrinsics" in one_line_error(capsys)
    behind = tmp_path / "behind.pcd"
    behind.write_bytes(pcd_bytes(pts * [1, 1, -1], (480, 640)))
    assert run(behind) == 2
    assert "no point in front of the camera" in one_line_error(capsys)
    good = (folder / "cloud.pcd").read_bytes()
    (tmp_path / "short.pcd").write_bytes(good[:len(good) // 2])
    assert run(tmp_path / "short.pcd", "--intrinsics", str(folder / "cam.yaml")) == 2
    assert "truncated" in one_line_error(capsys)
    (tmp_path / "lzf.pcd").write_bytes(good.replace(b"DATA binary", b"DATA binary_compressed"))
    assert run(tmp_path / "lzf.pcd", "--intrinsics", str(folder / "cam.yaml")) == 2
    assert "binary_compressed is not read here" in one_line_error(capsys)
    (tmp_path / "junk.ply").write_bytes(b"\x00\x01 not a cloud" * 100)
    assert run(tmp_path / "junk.ply", "--intrinsics", str(folder / "cam.yaml")) == 2
    assert "junk.ply: no readable end_header" in one_line_error(capsys)
    (tmp_path / "noz.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\n"
                                       b"property float x\nproperty float y\nend_header\n1 2\n")
    assert run(tmp_path / "noz.ply", "--intrinsics", str(folder / "cam.yaml")) == 2
    assert "no z field" in one_line_error(capsys)
    assert run(folder / "depth.png") == 2
    assert "--intrinsics: required for the depth image" in one_line_error(capsys)
    with pytest.raises(InputError, match="not lie on a pinhole grid"):
        shuffled = pts.copy()
        np.random.default_rng(0).shuffle(shuffled)
        fit_intrinsics(read_cloud_from(shuffled, tmp_path))


def read_cloud_from(points: np.ndarray, tmp_path):
    path = tmp_path / "grid.pcd"
    path.write_bytes(pcd_bytes(points, (480, 640)))
    return read_cloud(path)


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
def test_coloured_clouds_read_back_point_for_point(tmp_path, suffix):
    from stairloc.inference.clouds import cloud_bytes

    rng = np.random.default_rng(3)
    pts = rng.uniform(-2, 2, (500, 3)) + [0, 0, 4]
    rgb = rng.integers(0, 256, (500, 3)).astype(np.uint8)
    path = tmp_path / f"c{suffix}"
    path.write_bytes(cloud_bytes(path, pts, rgb))
    np.testing.assert_allclose(read_cloud(path).points, pts, atol=1e-6)
    data = path.read_bytes()
    if suffix == ".ply":
        body = data[data.index(b"end_header\n") + 11:]
        table = np.frombuffer(body, dtype=[("xyz", "<f4", (3,)), ("rgb", "u1", (3,))])
        np.testing.assert_array_equal(table["rgb"], rgb)
    else:
        body = data[data.index(b"DATA binary\n") + 12:]
        packed = np.frombuffer(body, dtype=[("xyz", "<f4", (3,)), ("rgb", "<u4")])["rgb"]
        np.testing.assert_array_equal(np.column_stack(((packed >> 16) & 255, (packed >> 8) & 255,
                                                       packed & 255)), rgb)
    with pytest.raises(InputError, match=r"\.ply or \.pcd"):
        cloud_bytes(tmp_path / "c.obj", pts, rgb)
