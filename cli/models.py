"""``make models``: reproduce the project's default bundle (``bundles/default/``).

Steps, each resumable (a rerun skips what is done and resumes training from ``last.pt``):

1. render synthetic RGB-D staircases (indoor and outdoor configs) into YOLO datasets, and held-out
   synthetic frames (seeds the training frames do not use) for validation;
2. train a YOLOv5n detector **from scratch** (no official weights: nothing AGPL-3.0 enters it) on
   the synthetic frames plus the stairs-rf training photos (CC BY 4.0);
3. validate it on the stairs-rf validation photos and on the held-out synthetic frames;
4. export the bundle (fp32 and int8 detector, the weight-free LSD line backend, the pipeline
   config) with a model card that records data, epochs, metrics and time.

    stairloc models --stairs-rf ../shared/datasets/stairs-rf --work runs/models \
        --out bundles/default --epochs 60 --img 320
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import multiprocessing
import os
import time
from pathlib import Path

import yaml

from stairloc import __version__
from stairloc.cli.args import needs_torch
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.common.errors import InputError

log = logging.getLogger(__name__)

NAMES = ["stair_down", "stair_up"]
STAIRS_RF_CREDIT = ("stairs-rf: \"stair\" dataset v1 by Roboflow Universe user yob4 "
                    "(https://universe.roboflow.com/yob4/stair-ulenm), CC BY 4.0; 792 training "
                    "photos (two augmented copies per source photo), 60 validation photos")


#: Seed offset of the held-out synthetic frames (training frames use seed + i, i < per_config).
VAL_SEED_OFFSET = 50_000


def render_synthetic(work: Path, per_config: int, seed: int, held_out: bool = False
                     ) -> list[Path]:
    """YOLO datasets of ``per_config`` frames per synthetic config; their image folders.
    ``held_out``: validation frames from seeds the training frames do not use."""
    from stairloc.data.synth.render import render_scene
    from stairloc.data.synth.scene import load_synth_config, sample_scene
    from stairloc.data.synth.writers import DatasetWriter

    folders = []
    for k, name in enumerate(("indoor", "outdoor")):
        out = work / f"synth_{name}{'_val' if held_out else ''}"
        first_seed = seed + 100_000 * k + (VAL_SEED_OFFSET if held_out else 0)
        index = out / "index.json"
        done = (index.is_file() and len(json.loads(index.read_text()).get("frames", []))
                == per_config)
        if not done:
            cfg = load_synth_config(name)
            writer = DatasetWriter(out, 0.0, pcd=False)
            for i in range(per_config):
                writer.write(i, render_scene(sample_scene(cfg, first_seed + i)), first_seed + i)
            writer.close({"config_file": name, "seed": first_seed, "n": per_config,
                          "synth": dataclasses.asdict(cfg)})
            log.info("rendered %d %s frames -> %s", per_config, name, out)
        folders.append(out / "yolo" / "images" / "train")
    return folders


def write_data_yaml(work: Path, synth: list[Path], stairs_rf: Path) -> Path:
    """Training: synthetic frames + stairs-rf train; validation: stairs-rf valid."""
    for sub in ("train/images", "valid/images"):
        if not (stairs_rf / sub).is_dir():
            raise InputError(f"--stairs-rf {stairs_rf}: no {sub} folder (expected the "
                             "stairs-rf YOLO export)")
    data = {"train": [str(p.resolve()) for p in synth] + [str((stairs_rf / "train" / "images")
                                                              .resolve())],
            "val": str((stairs_rf / "valid" / "images").resolve()), "names": NAMES}
    path = work / "data.yaml"
    write_bytes_atomic(path, yaml.safe_dump(data, sort_keys=False).encode())
    return path


def write_synth_val_yaml(work: Path, synth_val: list[Path]) -> Path:
    """A data YAML whose validation split is the held-out synthetic frames."""
    path = work / "data_synth_val.yaml"
    write_bytes_atomic(path, yaml.safe_dump(
        {"val": [str(p.resolve()) for p in synth_val], "names": NAMES},
        sort_keys=False).encode())
    return path


def _metrics_table(m: dict) -> str:
    rows = "\n".join(f"| {c['name']} | {c['instances']} | {c['precision']:.3f} | "
                     f"{c['recall']:.3f} | {c['ap50']:.3f} | {c['ap50_95']:.3f} |"
                     for c in m["per_class"])
    return f"""mAP@0.5 **{m['map50']:.3f}**, mAP@0.5:0.95 **{m['map50_95']:.3f}**, precision \
{m['precision']:.3f}, recall {m['recall']:.3f} at confidence {m['best_conf']:.2f}.

| class | boxes | P | R | AP50 | AP50-95 |
|---|---|---|---|---|---|
{rows}"""


def choose_conf_threshold(photos: dict) -> float:
    """The detector's confidence threshold for its bundle: its best-F1 confidence on the
    validation photos (real cameras' images, as the robot's are), rounded down to 0.01.

    Each detector gets its own: one trained differently is confident at other scores (best F1
    on the photos at 0.18 for one model, 0.28 for another). Not the held-out synthetic frames'
    (lower: 0.17 for the second model), although a box is only a region that the lines and the
    depth geometry then confirm or refuse: there that model also boxes a blank grey image
    (0.19-0.21), and a box, even a refuted one, keeps a sequence's carried region out.
    """
    return max(0.01, math.floor(100 * float(photos["best_conf"]) + 1e-9) / 100)


def write_bundle_config(path: Path, conf_threshold: float) -> Path:
    """The packaged pipeline config with the detector's own confidence threshold, every field
    resolved, for its bundle."""
    from stairloc.inference.config import load_config, resolved_config_yaml

    cfg = load_config()
    cfg = dataclasses.replace(cfg, detector=dataclasses.replace(
        cfg.detector, conf_threshold=conf_threshold))
    source = (f"configs/pipeline.yaml; detector.conf_threshold {conf_threshold:g} chosen for this "
              f"detector by `stairloc models` (its best-F1 confidence on the photos)")
    write_bytes_atomic(path, resolved_config_yaml(cfg, source).encode())
    return path


def detector_latency(bundle: Path, images: list[Path], repeat: int = 3, threads: int = 1
                     ) -> dict:
    """The median time (ms) of one detection (letterbox, network, decoding, NMS) of each of a
    bundle's detectors, at ``threads`` threads over ``images`` (``repeat`` passes after one
    warm-up image), with the CPU and onnxruntime it ran on: what the model card reports."""
    import cv2
    import numpy as np

    from stairloc.benchmarks.machine import machine_record
    from stairloc.inference.detector import YoloOnnxDetector

    frames = [cv2.imread(str(p))[:, :, ::-1].copy() for p in images]
    ms = {}
    for precision, name in (("fp32", "detector.onnx"), ("int8", "detector.int8.onnx")):
        if not (bundle / name).is_file():
            continue
        det = YoloOnnxDetector(bundle / name, threads=threads)
        det.detect(frames[0])
        times = []
        for _ in range(repeat):
            for rgb in frames:
                t = time.perf_counter()
                det.detect(rgb)
                times.append((time.perf_counter() - t) * 1e3)
        ms[precision] = float(np.median(times))
    machine = machine_record()
    return {"ms": ms, "threads": threads, "images": len(frames) * repeat,
            "cpu": machine["cpu"], "extensions": machine["vector_extensions"],
            "onnxruntime": machine["onnxruntime"]}


def _latency_section(lat: dict | None) -> str:
    if not lat or not lat.get("ms"):
        return ""
    ms = ", ".join(f"{k} **{v:.1f} ms**" for k, v in lat["ms"].items())
    ext = ", ".join(lat["extensions"]) or "none of AVX2, AVX-512, VNNI, AMX, NEON"
    return f"""
## Speed

One detection (letterbox, network, decoding, NMS) at {lat['threads']} thread(s), median of
{lat['images']} runs on the calibration images: {ms}; on {lat['cpu']} ({ext}), onnxruntime
{lat['onnxruntime']}, measured by `stairloc models` at export. `stairloc bench latency` times the
whole pipeline on your machine.
"""


def model_card(info: dict) -> str:
    from stairloc.inference.config import DetectorConfig

    m, synth_val = info["metrics"], info.get("synthetic_val_metrics")
    conf = info.get("conf_threshold", DetectorConfig().conf_threshold)
    held_out = weakest = ""
    if synth_val:
        held_out = f"""
## Held-out synthetic frames ({info['synthetic_val_frames']} frames, seeds not trained on)

{_metrics_table(synth_val)}
"""
        ap = {c["name"]: c["ap50"] for c in synth_val["per_class"]}
        weakest = (f" (held-out synthetic AP50: stair_down {ap['stair_down']:.3f}, stair_up "
                   f"{ap['stair_up']:.3f})")
    return f"""# stairloc default bundle

- **Detector**: YOLOv5n (v6 P5, 1.77 M parameters), {info['img']}x{info['img']} input, classes
  {', '.join(NAMES)}; trained **from scratch** by stairloc's own trainer (no pretrained weights)
  for {info['epochs']} epochs, seed {info['seed']}, training config {info.get('hyp',
  'configs/train.yaml')}, in {info['train_minutes']:.0f} min of training on {info['machine']}.
- **Lines**: OpenCV's LSD (no weights). The official M-LSD-tiny (Apache-2.0) is not shipped; add
  it with `stairloc export bundle --detector default --mlsd mlsd_tiny_512_fp32.pth --out DIR
  --int8 --calib FRAMES/`.
- **Training data**: {info['synthetic_frames']} synthetic frames rendered by `stairloc synth`
  (configs indoor and outdoor) and {STAIRS_RF_CREDIT}.
- **Licence**: the weights are the project's (Apache-2.0); the stairs-rf photos they were
  trained on are CC BY 4.0 — credit them as above when you redistribute this model.
- **Confidence threshold** {conf:g} in the bundle's pipeline.yaml
  ({'its best-F1 confidence on the validation photos below' if 'conf_threshold' in info
    else 'the pipeline default'}): the box is the region that the line and depth geometry
  then confirm or refuse.
- stairloc {__version__}; reproduce with `make models`.

## stairs-rf validation photos (60 images, conf 0.001, IoU 0.6)

{_metrics_table(m)}

Note: stairs-rf boxes cover the nearest steps; the synthetic boxes cover the visible flight (for
a descending flight seen from robot height often only its brink: a strip 12 px high).
{held_out}{_latency_section(info.get("latency"))}
## Intended use and limits

The region of interest for the line model, so that lines elsewhere in the image are not taken
for nosings. A detector trained from scratch on some 1,400 images is far weaker than one
fine-tuned from pretrained weights: expect missed staircases in scenes unlike stairs-rf and the
synthetic frames, and weakest of all descending flights seen from robot height, of which little
more than the brink is in view{weakest}. What this costs the localization is measured by
`stairloc bench localization` (benchmarks/results/). For a robot, retrain on your own frames
(`stairloc train`, docs/training.md) and export your own bundle; the localization itself (lines,
depth geometry) does not depend on this detector beyond the region it gives.
"""


def make_default_bundle(stairs_rf: str | Path, work: str | Path, out: str | Path,
                        epochs: int = 60, synth_per_config: int = 300, img: int = 320,
                        batch: int = 16, seed: int = 0, workers: int = 1,
                        synth_val_per_config: int = 60, hyp: str | Path | None = None) -> dict:
    from stairloc.benchmarks.machine import machine_record
    from stairloc.export.bundle import export_bundle
    from stairloc.training.trainer import TrainArgs, train_resumable
    from stairloc.training.validate import validate_checkpoint

    stairs_rf, work, out = Path(stairs_rf), Path(work), Path(out)
    work.mkdir(parents=True, exist_ok=True)
    synth = render_synthetic(work, synth_per_config, seed)
    data = write_data_yaml(work, synth, stairs_rf)
    run = work / "detector"
    args = TrainArgs(data=str(data), cfg="yolov5n", weights="", img=img, epochs=epochs,
                     batch=batch, out=str(run), seed=seed, workers=workers,
                     hyp=str(hyp) if hyp else None)
    t0 = time.perf_counter()
    history = train_resumable(args)
    log.info("training took %.0f s in this call", time.perf_counter() - t0)
    metrics = validate_checkpoint(data, run / "best.pt", "val", img)
    synth_metrics = None
    if synth_val_per_config > 0:
        synth_val = render_synthetic(work, synth_val_per_config, seed, held_out=True)
        synth_metrics = validate_checkpoint(write_synth_val_yaml(work, synth_val),
                                            run / "best.pt", "val", img)
    calib = work / "calib"
    calib.mkdir(exist_ok=True)
    for p in sorted(synth[0].glob("*.png"))[:16] + sorted(synth[1].glob("*.png"))[:16]:
        target = calib / f"{p.parent.parent.parent.parent.name}_{p.name}"
        if not target.exists():
            target.write_bytes(p.read_bytes())
    info = {"img": img, "epochs": len(history), "seed": seed, "metrics": metrics,
            "hyp": Path(hyp).name if hyp else "configs/train.yaml",
            "synthetic_val_metrics": synth_metrics,
            "train_minutes": sum(h["train_seconds"] for h in history) / 60,
            "machine": f"{machine_record()['cpu']}, {os.cpu_count()} cores",
            "synthetic_frames": 2 * synth_per_config,
            "synthetic_val_frames": 2 * synth_val_per_config}
    info["conf_threshold"] = choose_conf_threshold(metrics)
    log.info("confidence threshold %.2f (best F1 on the photos; on the synthetic frames %s)",
             info["conf_threshold"],
             f"{synth_metrics['best_conf']:.2f}" if synth_metrics else "-")
    bundle_config = write_bundle_config(work / "pipeline.yaml", info["conf_threshold"])
    # The models alone first, for the speed the card reports (the card is a file of the bundle).
    probe = work / "speed_probe"
    export_bundle(run / "best.pt", probe, int8=True, calib=calib, config=bundle_config)
    # Timed in a fresh interpreter, clear of what training and export leave in this one
    # (thread pools, memory): here, right after an export, one run took 22.6 ms a detection
    # against 18.9 in a fresh process (another 16.4 against 15.9).
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        info["latency"] = pool.apply(detector_latency, (probe, sorted(calib.glob("*.png"))[:10]))
    card = work / "MODEL_CARD.md"
    write_bytes_atomic(card, model_card(info).encode())
    # The bundle takes the probe's models as they are: the card's speed is theirs.
    manifest = export_bundle(probe, out, config=bundle_config,
                             extra_files={"MODEL_CARD.md": card})
    write_json_atomic(work / "default_bundle.json", {"info": info, "bundle": str(out)})
    return manifest


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("models", help="reproduce the default bundle: render, train, validate, "
                                      "export (make models; needs [train])")
    p.add_argument("--stairs-rf", required=True, help="the stairs-rf YOLO export folder")
    p.add_argument("--work", default="runs/models", help="work folder (resumable)")
    p.add_argument("--out", default="bundles/default", help="bundle folder to write")
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--synth", type=int, default=300, help="synthetic frames per config")
    p.add_argument("--synth-val", type=int, default=60,
                   help="held-out synthetic validation frames per config (0: none)")
    p.add_argument("--img", type=int, default=320)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hyp", default=None, metavar="TRAIN.yaml",
                   help="training config (default configs/train.yaml; fields left out keep "
                        "its values)")
    p.set_defaults(func=cmd_models)


def cmd_models(args: argparse.Namespace) -> int:
    needs_torch()
    from stairloc.export.bundle import bundle_summary

    logging.getLogger("stairloc").setLevel(logging.INFO)  # a long run: say what it is doing
    manifest = make_default_bundle(args.stairs_rf, args.work, args.out, args.epochs, args.synth,
                                   args.img, args.batch, args.seed, args.workers, args.synth_val,
                                   args.hyp)
    print(f"default bundle -> {args.out}: {bundle_summary(manifest)}")
    return 0
