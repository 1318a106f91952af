"""Bundles: export (fp32, int8, fp16), manifest checksums, loading with --bundle, and refusal of
tampered, incomplete or mismatched bundles; nothing half-written."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from stairloc.cli import main  # noqa: E402
from stairloc.inference.bundle import int8_parity, load_bundle, read_manifest, sha256_file  # noqa: E402
from stairloc.inference.common.errors import ModelFormatError  # noqa: E402
from stairloc.inference.pipeline import Pipeline  # noqa: E402
from stairloc.inference.self_check import int8_pays  # noqa: E402

from conftest import shared_path  # noqa: E402
from yolo_helpers import STAIR_NAMES as NAMES  # noqa: E402
from yolo_helpers import rigged_checkpoint  # noqa: E402


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bundle")
    calib = tmp / "calib"
    calib.mkdir()
    rng = np.random.default_rng(0)
    for k in range(3):
        cv2.imwrite(str(calib / f"{k}.png"), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    out = tmp / "b"
    ckpt = rigged_checkpoint(tmp / "d.pt")
    assert main(["export", "bundle", "--detector", str(ckpt), "--out", str(out),
                 "--int8", "--calib", str(calib), "--half"]) == 0
    return out


def test_manifest_lists_every_file_with_its_checksum(bundle):
    m = json.loads((bundle / "manifest.json").read_text())
    assert m["format"] == "stairloc-bundle" and m["default_precision"] == "int8"
    assert m["version"] == 2 and m["self_check"] == {"file": "self_check.npz",
                                                     "kinds": ["detector"]}
    assert m["models"]["detector"] == {"fp32": "detector.onnx", "int8": "detector.int8.onnx",
                                       "fp16": "detector.fp16.onnx"}
    assert m["models"]["lines"] == {"backend": "lsd"}
    assert m["detector"]["names"] == NAMES and m["detector"]["imgsz"] == 64
    assert set(m["files"]) == {p.name for p in bundle.iterdir()} - {"manifest.json"}
    for name, entry in m["files"].items():
        assert entry["sha256"] == sha256_file(bundle / name)
    assert m["pipeline_config"]["detector"]["conf_threshold"] == 0.25
    parity = json.loads((bundle / "parity.json").read_text())
    assert parity["detector"]["fp32"]["torch_vs_onnxruntime"]["max_abs_diff_scores"] < 1e-4
    assert parity["detector"]["int8"]["images"] == 3
    assert parity["detector"]["int8"]["self_check_on_build_machine"]["passed"]


@pytest.mark.parametrize("precision", ["fp32", "int8", None])
def test_pipeline_from_bundle(bundle, precision):
    pipe = Pipeline.from_bundle(bundle, precision)
    # Asked for none, the bundle's default (int8) runs where the self-check found it faster on
    # this CPU than fp32, else fp32 (a timing, so read from the verdict, never assumed).
    expected = precision or (
        "int8" if int8_pays(int8_parity(load_bundle(bundle, "int8"))) else "fp32")
    assert pipe.bundle.precision == expected
    assert pipe.lines.name == "lsd" and pipe.detector.names == NAMES
    rgb = np.full((120, 160, 3), 128, np.uint8)
    from stairloc.inference.geometry.camera import Intrinsics

    res = pipe.localize(rgb, np.full((120, 160), 2.0, np.float32),
                        Intrinsics(100, 100, 80, 60, 160, 120))
    assert res.detection["class"] == "stair_up"


def _copy(bundle, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(bundle, dst)
    return dst


def test_tampered_incomplete_and_mismatched_bundles_are_refused(bundle, tmp_path):
    b = _copy(bundle, tmp_path)
    data = bytearray((b / "detector.onnx").read_bytes())
    data[-10] ^= 0xFF
    (b / "detector.onnx").write_bytes(bytes(data))
    with pytest.raises(ModelFormatError, match=r"detector\.onnx: checksum mismatch"):
        load_bundle(b)
    shutil.rmtree(b)
    b = _copy(bundle, tmp_path)
    (b / "detector.int8.onnx").unlink()
    with pytest.raises(ModelFormatError, match=r"missing detector\.int8\.onnx"):
        load_bundle(b)
    shutil.rmtree(b)
    b = _copy(bundle, tmp_path)
    (b / "manifest.json").unlink()
    with pytest.raises(ModelFormatError, match=r"no manifest\.json"):
        load_bundle(b)
    shutil.rmtree(b)
    # the manifest edited (int8 remapped to the fp32 file): its own digest no longer matches
    b = _copy(bundle, tmp_path)
    m = json.loads((b / "manifest.json").read_text())
    m["models"]["detector"]["int8"] = "detector.onnx"
    (b / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelFormatError, match="does not match its own manifest_sha256"):
        load_bundle(b)
    del m["manifest_sha256"]
    (b / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelFormatError, match="lacks its manifest_sha256"):
        load_bundle(b)
    # the detector's entry deleted, digest made consistent: the bundle lost a model it had
    del m["models"]["detector"]
    _seal(b, m)
    with pytest.raises(ModelFormatError, match="describes a detector but lists no detector"):
        load_bundle(b)
    shutil.rmtree(b)
    # wrong types where the loader reads names and sizes
    for bad in ({"x.onnx": "abc"}, {"x.onnx": {"sha256": "0", "bytes": "7"}}):
        b = _copy(bundle, tmp_path)
        m = json.loads((b / "manifest.json").read_text())
        m["files"] = bad
        _seal(b, m)
        with pytest.raises(ModelFormatError, match=r"files\.x\.onnx: expected"):
            load_bundle(b)
        shutil.rmtree(b)
    b = _copy(bundle, tmp_path)
    m = json.loads((b / "manifest.json").read_text())
    m["models"]["detector"] = "detector.onnx"
    _seal(b, m)
    with pytest.raises(ModelFormatError, match=r"models\.detector: expected a mapping"):
        load_bundle(b)
    shutil.rmtree(b)
    # a file of the bundle that is a link out of it, its checksum put in the manifest
    b = _copy(bundle, tmp_path)
    outside = tmp_path / "outside.onnx"
    shutil.copyfile(b / "detector.int8.onnx", outside)
    (b / "detector.int8.onnx").unlink()
    (b / "detector.int8.onnx").symlink_to(outside)
    _seal(b, json.loads((b / "manifest.json").read_text()))
    with pytest.raises(ModelFormatError, match=r"is a link to .*outside the bundle"):
        load_bundle(b)
    shutil.rmtree(b)
    # a model of the wrong kind, checksums made consistent: the runtime's kind check refuses it
    b = _copy(bundle, tmp_path)
    m = json.loads((b / "manifest.json").read_text())
    m["models"]["lines"] = {"backend": "mlsd", "fp32": "detector.onnx",
                            "int8": "detector.int8.onnx"}
    _seal(b, m)
    with pytest.raises(ModelFormatError, match=r"not an M-LSD model|lists it as the lines"):
        Pipeline.from_bundle(b, "fp32")
    with pytest.raises(ModelFormatError, match="no fp16 lines model"):
        load_bundle(b, "fp16")


def _seal(root, manifest):
    """Write ``manifest`` with checksums and digest made consistent, as a determined edit
    would (the digest catches accidents, not that)."""
    from stairloc.inference.bundle import DIGEST_FIELD, manifest_digest

    for name in manifest["files"]:
        if (root / name).is_file() and isinstance(manifest["files"][name], dict) \
                and "sha256" in manifest["files"][name]:
            manifest["files"][name] = {"sha256": sha256_file(root / name),
                                       "bytes": (root / name).stat().st_size}
    manifest.pop(DIGEST_FIELD, None)
    manifest[DIGEST_FIELD] = manifest_digest(manifest)
    (root / "manifest.json").write_text(json.dumps(manifest))


def test_cli_localize_with_bundle_and_one_line_errors(bundle, tmp_path, capsys):
    import yaml

    from stairloc.data.synth.render import CameraSpec, render
    from stairloc.data.synth.staircase import StairSpec

    f = render(StairSpec("up", origin_xy=(0.0, 2.5)), CameraSpec())
    cv2.imwrite(str(tmp_path / "rgb.png"), f.rgb[:, :, ::-1])
    np.save(tmp_path / "depth.npy", f.depth)
    i = f.intrinsics
    (tmp_path / "cam.yaml").write_text(yaml.safe_dump(
        {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height}))
    frame = ["--rgb", str(tmp_path / "rgb.png"), "--depth", str(tmp_path / "depth.npy"),
             "--intrinsics", str(tmp_path / "cam.yaml")]
    out = tmp_path / "r.json"
    assert main(["localize", *frame, "--bundle", str(bundle), "--precision", "fp32",
                 "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["models"]["bundle"] == str(bundle) and record["models"]["precision"] == "fp32"
    # The record names the models by the manifest's digest too, wherever the folder was.
    assert record["models"]["bundle_sha256"] == read_manifest(bundle)["manifest_sha256"]
    assert record["models"]["lines"] == "lsd" and record["line_backend"] == "lsd"
    capsys.readouterr()
    code = main(["localize", *frame, "--bundle", str(tmp_path / "nope"), "--json", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "nope: no such folder" in err


def test_bad_calibration_images_leave_nothing(tmp_path, capsys):
    ckpt = rigged_checkpoint(tmp_path / "d.pt")
    calib = tmp_path / "calib"
    calib.mkdir()
    (calib / "broken.png").write_bytes(b"\x89PNG nope")
    code = main(["export", "bundle", "--detector", str(ckpt), "--out", str(tmp_path / "b"),
                 "--int8", "--calib", str(calib)])
    err = capsys.readouterr().err
    assert code == 2 and "broken.png" in err and "Traceback" not in err
    assert not (tmp_path / "b").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".b.")]
    code = main(["export", "bundle", "--detector", str(ckpt), "--out", str(tmp_path / "b"),
                 "--int8"])
    assert code == 2 and "--int8 needs --calib" in capsys.readouterr().err


def test_bundle_with_the_official_mlsd_added_to_an_existing_bundle(bundle, tmp_path):
    weights = shared_path("weights", "mlsd_tiny_512_fp32.pth")
    calib = tmp_path / "calib"
    calib.mkdir()
    rng = np.random.default_rng(1)
    for k in range(2):
        cv2.imwrite(str(calib / f"{k}.png"), rng.integers(0, 255, (96, 128, 3), dtype=np.uint8))
    out = tmp_path / "b"
    assert main(["export", "bundle", "--detector", str(bundle), "--mlsd",
                 str(weights), "--out", str(out), "--int8", "--calib", str(calib)]) == 0
    for precision in ("fp32", "int8"):
        pipe = Pipeline.from_bundle(out, precision)
        assert pipe.lines.name == f"mlsd-onnx-{precision}"
        # Exported with a dynamic size: a region at its own resolution, within 256..512.
        assert pipe.lines.dynamic and (pipe.lines.min_input_size, pipe.lines.input_size) == (
            256, 512)
        x, size = pipe.lines.prepare(np.zeros((120, 200, 3), np.uint8))
        assert x.shape == (1, 4, 256, 256) and size == (200, 120)
        assert pipe.lines.raw(x).shape == (1, 9, 128, 128)
        assert pipe.lines.prepare(np.zeros((300, 330, 3), np.uint8))[0].shape == (1, 4, 352, 352)
        assert pipe.lines.prepare(np.zeros((480, 640, 3), np.uint8))[0].shape == (1, 4, 512, 512)
    parity = json.loads((out / "parity.json").read_text())
    assert parity["lines"]["fp32"]["torch_vs_onnxruntime"]["relative_diff"] < 1e-4
    # The detector models are the source bundle's, byte for byte, with their parity.
    src, new = load_bundle(bundle).manifest, load_bundle(out).manifest
    for name in src["models"]["detector"].values():
        assert new["files"][name]["sha256"] == src["files"][name]["sha256"]
    assert new["detector"]["copied_from_bundle"] == bundle.name
    assert parity["detector"] == json.loads((bundle / "parity.json").read_text())["detector"]
    assert new["default_precision"] == "int8"


def test_a_bundle_detector_is_copied_as_exported(bundle, tmp_path, capsys, monkeypatch):
    out = tmp_path / "copy"
    assert main(["export", "bundle", "--detector", str(bundle), "--out", str(out)]) == 0
    assert load_bundle(out).manifest["models"] == load_bundle(bundle).manifest["models"]
    assert main(["export", "bundle", "--detector", str(bundle), "--out", str(tmp_path / "x"),
                 "--img", "320", "--half"]) == 2
    assert "--img, --half need a checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    from stairloc.inference import bundle as bundle_mod

    monkeypatch.setattr(bundle_mod, "default_bundle", lambda: bundle)
    assert main(["export", "bundle", "--detector", "default", "--out", str(tmp_path / "d")]) == 0
    copied = (tmp_path / "d" / "detector.onnx").read_bytes()
    assert copied == (bundle / "detector.onnx").read_bytes()
    monkeypatch.setattr(bundle_mod, "default_bundle", lambda: None)
    assert main(["export", "bundle", "--detector", "default", "--out", str(tmp_path / "e")]) == 2
    assert "this install has no default bundle" in capsys.readouterr().err


def test_bench_latency_json(bundle, tmp_path, capsys):
    out = tmp_path / "lat.json"
    assert main(["bench", "latency", "--bundle", str(bundle), "--frames", "2", "--threads", "1",
                 "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    runs = rec["runs"]
    assert {(r["precision"], r["mode"]) for r in runs} == {
        ("fp32", "sequential"), ("fp32", "stream"), ("int8", "sequential"),
        ("int8", "stream")}          # fp16 only where a GPU provider exists
    for r in runs:
        assert r["threads"] == 1 and r["fps"] > 0 and r["latency_ms"] > 0
        assert set(r["ms"]) >= {"pre", "detector", "lines", "geometry", "total"}
        assert r["ms"]["total"] >= r["ms"]["lines"] + r["ms"]["geometry"]
        # Both networks ran every frame (the full cascade), and their time is part of the stages.
        assert 0 < r["ms"]["networks"] <= r["ms"]["detector"] + r["ms"]["lines"]
        assert 0 <= r["pre_post_share"] < 1 and 0 < r["geometry_share"] < 1
    assert rec["machine"]["cores"] >= 1
    assert "| precision |" in capsys.readouterr().out


def test_bench_latency_repeats_and_reports_the_median_run(bundle, tmp_path, capsys):
    out = tmp_path / "lat.json"
    assert main(["bench", "latency", "--bundle", str(bundle), "--frames", "2", "--threads", "1",
                 "--precision", "int8", "--repeat", "3", "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert rec["repeat"] == 3 and len(rec["runs"]) == 2
    for r in rec["runs"]:
        assert len(r["fps_runs"]) == 3
        assert r["fps"] == sorted(r["fps_runs"])[1]  # the run of median frames/s
    table = capsys.readouterr().out
    lo, hi = min(rec["runs"][0]["fps_runs"]), max(rec["runs"][0]["fps_runs"])
    assert f"| {lo:.1f}-{hi:.1f} |" in table
    assert main(["bench", "latency", "--bundle", str(bundle), "--repeat", "0"]) == 2
    assert "--repeat: expected a positive number" in capsys.readouterr().err


def test_commands_without_models_use_the_default_bundle(bundle, tmp_path, monkeypatch, capsys):
    from stairloc.inference import bundle as bundle_mod

    monkeypatch.setattr(bundle_mod, "DEFAULT_BUNDLE", bundle)
    assert bundle_mod.default_bundle() == bundle
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    assert "line backend: lsd" in capsys.readouterr().out
    # bench latency too: the default bundle's detector runs, at each of its precisions
    lat = tmp_path / "lat.json"
    assert main(["bench", "latency", "--frames", "1", "--threads", "1", "--json", str(lat)]) == 0
    runs = json.loads(lat.read_text())["runs"]
    assert {r["precision"] for r in runs} == {"fp32", "int8"}
    assert all(r["detector"] and r["ms"]["detector"] > 0 for r in runs)
    # an explicit line backend or detector bypasses the default bundle
    monkeypatch.setattr(bundle_mod, "DEFAULT_BUNDLE", tmp_path / "none")
    assert bundle_mod.default_bundle() is None


def test_make_models_renders_the_synthetic_frames_once(tmp_path, monkeypatch):
    from stairloc.cli.models import render_synthetic
    from stairloc.data.synth import render as render_mod

    first = render_synthetic(tmp_path, 1, seed=3)
    assert [len(list(p.glob("*.png"))) for p in first] == [1, 1]

    def no_render(*args, **kwargs):
        raise AssertionError("rendered again")

    monkeypatch.setattr(render_mod, "render_scene", no_render)
    assert render_synthetic(tmp_path, 1, seed=3) == first  # a rerun reuses them
    with pytest.raises(AssertionError, match="rendered again"):
        render_synthetic(tmp_path, 2, seed=3)  # a different count renders anew


def test_make_models_validates_on_held_out_synthetic_frames(tmp_path):
    from stairloc.cli.models import render_synthetic, write_synth_val_yaml
    from stairloc.data.yolo_dataset import load_data_yaml, split_images

    render_synthetic(tmp_path, 3, seed=0)
    held_out = render_synthetic(tmp_path, 2, seed=0, held_out=True)
    seeds = [json.loads(f.read_text())["seed"] for f in tmp_path.glob("synth_*/gt/*.json")]
    assert len(seeds) == len(set(seeds)) == 10  # seeds the training frames do not use
    spec = load_data_yaml(write_synth_val_yaml(tmp_path, held_out))
    assert spec.names == ["stair_down", "stair_up"]
    assert sorted(p.parent.parent.parent.parent.name for p in split_images(spec, "val")) == \
        ["synth_indoor_val"] * 2 + ["synth_outdoor_val"] * 2


def test_model_card_reports_both_validation_sets():
    from stairloc.cli.models import model_card

    def metrics(down, up):
        return {"map50": (down + up) / 2, "map50_95": 0.1, "precision": 0.5, "recall": 0.4,
                "best_conf": 0.2, "per_class": [
                    {"name": "stair_down", "instances": 28, "precision": 0.5, "recall": 0.4,
                     "ap50": down, "ap50_95": 0.1},
                    {"name": "stair_up", "instances": 32, "precision": 0.5, "recall": 0.4,
                     "ap50": up, "ap50_95": 0.1}]}

    info = {"img": 320, "epochs": 60, "seed": 0, "metrics": metrics(0.555, 0.398),
            "synthetic_val_metrics": metrics(0.007, 0.769), "train_minutes": 109.0,
            "machine": "x86_64, 2 cores", "synthetic_frames": 600, "synthetic_val_frames": 120}
    card = model_card(info)
    assert ("for 60 epochs, seed 0, training config configs/train.yaml, in 109 min of training"
            in " ".join(card.split()))
    stairs_rf, held_out = card.split("## Held-out synthetic frames (120 frames")
    assert "| stair_down | 28 | 0.500 | 0.400 | 0.555 | 0.100 |" in stairs_rf
    assert "| stair_down | 28 | 0.500 | 0.400 | 0.007 | 0.100 |" in held_out
    assert "mAP@0.5 **0.388**" in held_out
    assert "(held-out synthetic AP50: stair_down 0.007, stair_up 0.769)" in card
    assert "Held-out" not in model_card({**info, "synthetic_val_metrics": None})
    assert "## Speed" not in card                      # a card of a run from before it
    lat = {"ms": {"fp32": 11.04, "int8": 7.96}, "threads": 1, "images": 30,
           "cpu": "AMD EPYC (family 23, model 49)", "extensions": ["AVX2", "FMA"],
           "onnxruntime": "1.32.0"}
    speed = " ".join(model_card({**info, "latency": lat}).split("## Speed")[1].split())
    assert "at 1 thread(s), median of 30 runs" in speed
    assert "fp32 **11.0 ms**, int8 **8.0 ms**; on AMD EPYC (family 23, model 49) (AVX2, FMA)" \
        in speed


def test_detector_latency_times_each_precision_of_a_bundle(tmp_path):
    from stairloc.cli.models import detector_latency
    from stairloc.inference.bundle import default_bundle

    rng = np.random.default_rng(0)
    images = []
    for k in range(2):
        images.append(tmp_path / f"{k}.png")
        cv2.imwrite(str(images[-1]), rng.integers(0, 255, (120, 160, 3), dtype=np.uint8))
    lat = detector_latency(default_bundle(), images, repeat=2)
    assert sorted(lat["ms"]) == ["fp32", "int8"]
    assert all(0.0 < v < 10_000.0 for v in lat["ms"].values())
    assert lat["images"] == 4 and lat["threads"] == 1 and lat["cpu"]


def test_bench_localization_compares_precisions_of_a_bundle(bundle, tmp_path, capsys):
    out = tmp_path / "cmp.json"
    args = ["bench", "localization", "--quick", "--frames", "1", "--bundle", str(bundle),
            "--lines", "bundle", "--precision", "fp32,int8", "--json", str(out)]
    assert main(args) == 0
    variants = json.loads(out.read_text())["variants"]
    labels = [v["label"] for v in variants]
    assert labels == ["lsd, detector fp32", "lsd, detector int8"]
    for v in variants:  # every frame with a staircase is detected or lost at a named stage
        o = v["overall"]
        assert sum(o["misses"].values()) == o["frames"] - o["detected"]
        assert sum(sum(c["misses"].values()) for c in v["configs"]) == sum(o["misses"].values())
    assert "| lsd, detector int8 | lsd |" in capsys.readouterr().out
    # With the true box the detector is not used: one run, not two identical ones.
    assert main(args + ["--gt-roi"]) == 0
    assert json.loads(out.read_text())["label"] == "lsd"
    assert main(["bench", "localization", "--quick", "--lines", "bundle"]) == 2
    assert "--lines bundle" in capsys.readouterr().err
    assert main(args[:-2] + ["--precision", "int4"]) == 2
    assert "--precision int4: expected fp32, int8 or fp16" in capsys.readouterr().err


def _int8_weights(path) -> tuple[str | None, int]:
    """The int8 model's recorded weight recipe, and the largest |weight| of its quantised
    (int8) initialisers."""
    import onnx
    from onnx import numpy_helper

    m = onnx.load(str(path))
    meta = {p.key: p.value for p in m.metadata_props}
    ints = [numpy_helper.to_array(t) for t in m.graph.initializer
            if t.data_type == onnx.TensorProto.INT8]
    return meta.get("int8_weights"), max(int(np.abs(w.astype(int)).max()) for w in ints)


def test_int8_weights_keep_to_7_bits_and_requantize_remakes_them(bundle, tmp_path, capsys):
    recipe, largest = _int8_weights(bundle / "detector.int8.onnx")
    assert recipe == "s8 per channel, 7-bit range (reduce_range)" and largest <= 64
    calib = bundle.parent / "calib"
    out = tmp_path / "re"
    assert main(["export", "bundle", "--detector", str(bundle), "--requantize", "--int8",
                 "--calib", str(calib), "--out", str(out)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert m["detector"]["int8_requantized"] is True
    assert (out / "detector.onnx").read_bytes() == (bundle / "detector.onnx").read_bytes()
    assert _int8_weights(out / "detector.int8.onnx")[1] <= 64
    assert json.loads((out / "parity.json").read_text())["detector"]["int8"]["images"] == 3
    assert Pipeline.from_bundle(out, "int8").bundle.precision == "int8"
    capsys.readouterr()
    assert main(["export", "bundle", "--detector", str(bundle), "--requantize", "--out",
                 str(tmp_path / "x")]) == 2
    assert "--requantize: re-makes a bundle's int8 detector" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_the_default_bundle_int8_keeps_to_7_bits():
    from stairloc.inference.bundle import default_bundle

    if default_bundle() is None:
        pytest.skip("this checkout has no default bundle (make models)")
    assert _int8_weights(default_bundle() / "detector.int8.onnx")[1] <= 64
