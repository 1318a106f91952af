"""Synthetic scenes: truth consistent with the images, determinism, writers, bad configs."""

import dataclasses
import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from stairloc.data.synth.render import render_scene
from stairloc.data.synth.scene import (
    SynthConfig,
    config_from_dict,
    load_synth_config,
    sample_scene,
)
from stairloc.inference.clouds import read_cloud
from stairloc.inference.common.errors import ConfigError
from stairloc.inference.frames import read_depth, read_intrinsics


@pytest.fixture(scope="module")
def frames():
    cfgs = [load_synth_config("indoor"), load_synth_config("outdoor")]
    out = []
    for k, (cfg, d) in enumerate([(cfgs[0], "up"), (cfgs[1], "down"), (cfgs[1], "up")]):
        out.append(render_scene(sample_scene(cfg, 40 + k, direction=d, distance_m=2.0 + k)))
    return out


def test_nosings_project_onto_their_image_segments(frames):
    for f in frames:
        K = f.intrinsics.K
        checked = 0
        for n in f.truth["stair"]["nosings"]:
            if n["segment_px"] is None:
                continue
            a, b = np.asarray(n["p0_m"]), np.asarray(n["p1_m"])
            pa, pb = (K @ a)[:2] / a[2], (K @ b)[:2] / b[2]
            d = (pb - pa) / np.linalg.norm(pb - pa)
            normal = np.array([-d[1], d[0]])
            seg = np.asarray(n["segment_px"]).reshape(2, 2)
            assert np.abs((seg - pa) @ normal).max() <= 0.5       # on the projected line
            t = (seg - pa) @ d
            assert t.min() >= -0.5 and t.max() <= np.linalg.norm(pb - pa) + 0.5  # within it
            checked += 1
        assert checked >= 1


def test_tread_depth_is_the_analytic_distance(frames):
    # Pixels just above the first nosing's midpoint see the first tread: the horizontal plane at
    # the nosing's height. Their exact depth is where their ray meets that plane.
    f = frames[0]                                # indoor, upward flight 2 m ahead
    cam, s = f.camera, f.truth["stair"]
    assert s["direction"] == "up"
    mid = (np.asarray(s["nosings"][0]["p0_m"]) + np.asarray(s["nosings"][0]["p1_m"])) / 2
    R = cam.world_R_camera
    mid_w = mid @ R.T + cam.position
    K = f.intrinsics.K
    checked = 0
    for dv in (3, 5, 7):
        u, v = (int(round(c)) for c in (K @ mid)[:2] / mid[2] - np.array([0.0, dv]))
        ray_w = R @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
        t = (mid_w[2] - cam.position[2]) / ray_w[2]          # camera z of the plane hit
        hit_w = cam.position + t * ray_w
        if t > 0 and 0 < hit_w[1] - mid_w[1] < 0.9 * s["run_m"]:
            assert abs(f.depth_exact[v, u] - t) < 1e-5 * t   # float32 storage, no noise
            checked += 1
    assert checked >= 2


@pytest.mark.parametrize("direction,least_open_share", [("up", 0.15), ("down", 0.0)])
def test_open_risers_show_what_lies_beyond_the_next_nosing(direction, least_open_share):
    # Between two nosings of a solid flight every pixel sees a tread or a riser, at or before the
    # farther nosing along the run; with open risers an ascending flight shows through the gap
    # under each tread what lies beyond. From a descending flight's top the gaps face away.
    cfg = dataclasses.replace(load_synth_config("indoor"), yaw_deg=(0.0, 0.0),
                              side_walls_probability=0.0, railing_probability=0.0,
                              boxes=(0, 0), posts=(0, 0), person_probability=0.0)
    shares = {}
    for open_risers in (False, True):
        c = dataclasses.replace(cfg, open_risers_probability=float(open_risers))
        scene = sample_scene(c, 3, direction=direction, distance_m=1.6, lateral_m=0.0,
                             pitch_deg=10.0, with_stairs=True)
        assert scene.stair.open_risers is open_risers
        f = render_scene(scene)
        assert f.truth["stair"]["open_risers"] is open_risers
        R, K = f.camera.world_R_camera, f.intrinsics.K
        run_dir = scene.stair.R[:, 1]                        # world: up the run, away
        beyond = seen = 0
        nosings = [n for n in f.truth["stair"]["nosings"] if n["segment_px"] is not None]
        assert len(nosings) >= 3
        for a, b in itertools.pairwise(nosings[:3]):
            pa = np.asarray(a["segment_px"]).reshape(2, 2).mean(axis=0)
            pb = np.asarray(b["segment_px"]).reshape(2, 2).mean(axis=0)
            far_w = (np.asarray(b["p0_m"]) + np.asarray(b["p1_m"])) / 2 @ R.T + f.camera.position
            for t in np.linspace(0.2, 0.8, 13):
                u, v = np.rint(pa + t * (pb - pa)).astype(int)
                z = float(f.depth_exact[v, u])
                ray = np.linalg.solve(K, [u, v, 1.0]) * z
                hit_w = ray @ R.T + f.camera.position
                beyond += int((hit_w - far_w) @ run_dir > 0.05)
                seen += 1
        shares[open_risers] = beyond / seen
    assert shares[False] == 0.0
    assert shares[True] >= least_open_share
    if direction == "down":
        assert shares[True] == 0.0


def test_same_seed_same_bytes(tmp_path):
    args = ["--config", "outdoor", "--n", "2", "--seed", "7"]
    for d in ("a", "b"):
        p = subprocess.run([sys.executable, "-m", "stairloc", "synth", *args, "--out",
                            str(tmp_path / d)], capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
    files = sorted(q.relative_to(tmp_path / "a") for q in (tmp_path / "a").rglob("*")
                   if q.is_file())
    assert len(files) > 15
    for rel in files:
        a, b = (tmp_path / "a" / rel).read_bytes(), (tmp_path / "b" / rel).read_bytes()
        if rel.name in ("index.json", "data.yaml"):
            continue                              # they name their own folder
        assert a == b, rel


def test_writers_round_trip(tmp_path):
    from stairloc.data.synth.writers import DatasetWriter, frame_points

    cfg = load_synth_config("indoor")
    frame = render_scene(sample_scene(cfg, 3, direction="up", distance_m=2.5))
    w = DatasetWriter(tmp_path, val_fraction=0.5)
    w.write(0, frame, 3)
    w.close({"test": True})
    depth = read_depth(tmp_path / "depth" / "000000.png")
    np.testing.assert_allclose(depth, np.round(frame.depth * 1000) / 1000, atol=1e-6)
    intr = read_intrinsics(tmp_path / "intrinsics.yaml")
    assert (intr.fx, intr.width, intr.height) == (frame.intrinsics.fx, 640, 480)
    gt = json.loads((tmp_path / "gt" / "000000.json").read_text())
    assert gt["stair"]["first_step_m"] == pytest.approx(frame.truth["stair"]["first_step_m"])
    cam, ground = frame_points(frame)
    np.testing.assert_allclose(read_cloud(tmp_path / "pcd" / "000000_camera.pcd").points, cam,
                               atol=1e-5)
    g = read_cloud(tmp_path / "pcd" / "000000_ground.pcd").points
    np.testing.assert_allclose(g, ground, atol=1e-4)
    floor = g[np.abs(g[:, 2]) < 0.05]
    assert len(floor) > 1000                      # the floor is at z = 0 in the ground cloud
    label = (tmp_path / "yolo" / "labels" / "val" / "000000.txt").read_text().split()
    assert label[0] == "1"                        # stair_up
    x0, _y0, x1, _y1 = frame.truth["stair"]["bbox_xyxy"]
    assert float(label[1]) == pytest.approx((x0 + x1) / 2 / 640, abs=1e-5)
    data = yaml.safe_load((tmp_path / "yolo" / "data.yaml").read_text())
    assert data["names"] == ["stair_down", "stair_up"] and data["nc"] == 2
    lines = json.loads((tmp_path / "lines" / "000000.json").read_text())
    # Every nosing seen in the image is labelled (also those under 10 pixels long).
    assert len(lines["segments_xyxy"]) >= frame.truth["stair"]["n_visible_nosings"] > 0


@pytest.mark.parametrize("field,value,message", [
    ("rise_m", [-0.1, 0.2], "rise_m: expected positive values"),
    ("steps", [0, 5], "steps: expected [low, high] with 1 <= low"),
    ("stair_materials", ["marble"], "unknown material 'marble'"),
    ("intrinsics", {"fx": 382, "fy": 382, "cx": 900, "cy": 240, "width": 640, "height": 480},
     "intrinsics: principal point"),
    ("direction", ["sideways"], "direction: expected 'up' and/or 'down'"),
    ("colour", 3, "colour: unknown field"),
    ("open_risers_probability", 1.5, "open_risers_probability: expected a probability"),
])
def test_bad_config_names_the_field(field, value, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("(", r"\(")):
        config_from_dict({field: value}, "cfg.yaml")


def test_negative_seed_is_refused():
    with pytest.raises(ConfigError, match="seed: expected a non-negative"):
        sample_scene(SynthConfig(), -1)


def test_camera_inside_geometry_is_refused():
    with pytest.raises(ConfigError, match=r"camera: .* inside the scene geometry"):
        sample_scene(SynthConfig(steps=(12, 12), boxes=(0, 0), posts=(0, 0),
                                 person_probability=0.0), 0, direction="up", distance_m=-1.5,
                     lateral_m=0.0)


def test_synth_cli_bad_config_writes_nothing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("rise_m: [-1, 0.2]\n")
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "stairloc", "synth", "--config", str(bad), "--out",
                        str(out), "--n", "1"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "rise_m" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_quick_benchmark_json_has_every_field(tmp_path):
    from stairloc.benchmarks.localization import BenchSpec, Variant, bench_localization
    from stairloc.inference.pipeline import Pipeline

    out = tmp_path / "bench.json"
    _record, table = bench_localization(
        [Variant("lsd", Pipeline(), {"lines": "lsd"})],
        BenchSpec(frames=1, quick=True, gt_roi=True, no_stair_frames=1, lookalike_frames=1), out)
    data = json.loads(out.read_text())
    assert len(data["configs"]) == 4 and {c["name"] for c in data["configs"]} == {"3m-front",
                                                                                "5m-left"}
    keys = {"name", "scene", "direction", "camera", "frames", "detection_rate",
            "direction_accuracy", "mean_point", "first_step", "yaw_err_mean_deg",
            "yaw_err_std_deg", "rise_err_mean_m", "run_err_mean_m", "width_err_mean_m",
            "ms_per_frame"}
    for c in data["configs"]:
        assert keys <= set(c)
        assert set(c["mean_point"]) == {"err_mean_m", "err_std_m"}
        assert 0.0 <= c["detection_rate"] <= 1.0 and c["frames"] == 1
    assert {"false_positive_rate", "models", "version", "overall"} <= set(data)
    # The stair-free set: one plain frame and one of each look-alike, each kind tallied.
    from stairloc.data.synth.lookalikes import LOOKALIKE_KINDS
    assert data["no_stair_frames"] == 1 + len(LOOKALIKE_KINDS)
    assert set(data["false_positives"]) == {"plain", *LOOKALIKE_KINDS}
    assert all(t["frames"] == 1 and t["reported"] in (0, 1)
               for t in data["false_positives"].values())
    reported = sum(t["reported"] for t in data["false_positives"].values())
    assert data["false_positive_rate"] == reported / data["no_stair_frames"]
    o = data["overall"]
    assert o["frames"] == 4 and o["detected"] == sum(c["detected"] for c in data["configs"])
    assert out.with_suffix(".png").is_file() and out.with_suffix(".md").is_file()
    assert "| 3m-front |" in table and "Overall: detected" in table


def test_benchmark_compares_variants_on_the_same_frames(tmp_path, monkeypatch):
    """Two line backends in one run: each frame is rendered once and scored by both; the same
    backend twice gives identical records."""
    from stairloc.benchmarks import localization as loc
    from stairloc.benchmarks.localization import BenchSpec, Variant, bench_localization
    from stairloc.inference.pipeline import Pipeline

    rendered = []
    real = loc.render_scene
    monkeypatch.setattr(loc, "render_scene", lambda scene: rendered.append(1) or real(scene))
    out = tmp_path / "cmp.json"
    record, table = bench_localization(
        [Variant("a", Pipeline(), {"lines": "lsd"}), Variant("b", Pipeline(), {"lines": "lsd"})],
        BenchSpec(frames=1, quick=True, gt_roi=True, no_stair_frames=1, lookalike_frames=0), out)
    assert len(rendered) == 4 + 1
    a, b = record["variants"]
    assert a["overall"]["frames"] == 4
    for key in ("detected", "first_step_err_median_cm", "yaw_abs_err_median_deg"):
        assert a["overall"][key] == b["overall"][key]
    assert table.startswith("| variant |") and "| a | lsd |" in table and "### b" in table
    assert json.loads(out.read_text())["variants"][1]["label"] == "b"
    assert (tmp_path / "cmp_a.png").is_file() and (tmp_path / "cmp_b.png").is_file()


def test_open_risers_benchmark_builds_every_flight_open(tmp_path, monkeypatch):
    import stairloc.benchmarks.localization as loc
    from stairloc.inference.pipeline import Pipeline

    seen = []
    real = loc.render_scene

    def spy(scene):
        seen.append(scene.stair.open_risers if scene.stair is not None else None)
        return real(scene)

    monkeypatch.setattr(loc, "render_scene", spy)
    for open_risers in (False, True):
        seen.clear()
        out = tmp_path / f"b{open_risers}.json"
        loc.bench_localization([loc.Variant("lsd", Pipeline(), {"lines": "lsd"})],
                               loc.BenchSpec(frames=1, quick=True, gt_roi=True,
                                             no_stair_frames=0, lookalike_frames=0,
                                             placements=("3m-front",), open_risers=open_risers),
                               out)
        assert seen == [open_risers] * 2                     # up and down, level
        assert json.loads(out.read_text())["open_risers"] is open_risers


def test_the_benchmark_can_withhold_the_camera_height(tmp_path, monkeypatch):
    """``--no-camera-height``: every frame's ground frame has the true gravity and no height."""
    import stairloc.benchmarks.localization as loc
    from stairloc.inference.pipeline import Pipeline

    heights = []
    pipeline = Pipeline()
    real = pipeline.localize

    def spy(*args, frame=None, **kwargs):
        heights.append(frame.camera_height_m)
        return real(*args, frame=frame, **kwargs)

    monkeypatch.setattr(pipeline, "localize", spy)
    for given in (True, False):
        heights.clear()
        out = tmp_path / f"h{given}.json"
        loc.bench_localization([loc.Variant("lsd", pipeline, {"lines": "lsd"})],
                               loc.BenchSpec(frames=1, quick=True, gt_roi=True,
                                             no_stair_frames=1, lookalike_frames=0,
                                             placements=("3m-front",), camera_height=given),
                               out)
        assert len(heights) == 3                             # up, down and a stair-free frame
        assert all((h is not None and h > 0) if given else h is None for h in heights)
        record = json.loads(out.read_text())
        assert record["camera_height_given"] is given
        assert ("no camera height given" in loc.markdown_table(record)) is not given
