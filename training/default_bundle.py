"""``make models``: reproduce the project's default bundle (``bundles/default/``).

Steps, each resumable (a rerun skips what is done and resumes training from ``last.pt``):

1. render synthetic RGB-D staircases (indoor and outdoor configs) into YOLO datasets, and a
   smaller set of held-out synthetic frames for validation;
2. train a YOLOv5n detector **from scratch** (no official weights: nothing AGPL-3.0 enters it) on
   the synthetic frames plus the stairs-rf training photos (CC BY 4.0), validated on the
   stairs-rf validation photos;
3. fine-tune it (a few epochs, low learning rate) on the same images with every synthetic
   descending flight seen ``DOWN_REPEAT`` times per epoch, validated on the stairs-rf validation
   photos plus the held-out synthetic frames: stage 1 alone learns real ``stair_down`` photos
   but not a descending flight seen from robot height, where often only its brink is visible;
4. validate the result on the stairs-rf validation photos and on the held-out synthetic frames;
5. export the bundle (fp32 and int8 detector, the weight-free LSD line backend, the pipeline
   config) with a model card that records data, epochs, metrics and time.

    python -m stairloc.training.default_bundle --stairs-rf ../shared/datasets/stairs-rf \
        --work runs/models --out bundles/default --epochs 60 --finetune-epochs 12 --img 320
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import shutil
import time
from pathlib import Path

import yaml

from stairloc import __version__
from stairloc.inference.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.errors import InputError, StairlocError
from stairloc.training.train_config import DEFAULT_TRAIN_CONFIG

log = logging.getLogger(__name__)

NAMES = ["stair_down", "stair_up"]
STAIRS_RF_CREDIT = ("stairs-rf: \"stair\" dataset v1 by Roboflow Universe user yob4 "
                    "(https://universe.roboflow.com/yob4/stair-ulenm), CC BY 4.0; 792 training "
                    "photos (two augmented copies per source photo), 60 validation photos")


#: Stage 2 lists every synthetic stair_down training frame this many times.
DOWN_REPEAT = 4
#: Stage 2's changes to configs/train.yaml: a low learning rate, a short warm-up, and the brink
#: strips (no anchor matches a box some 24 times wider than high) given their closest anchor.
FINETUNE_HYP = {"lr0": 0.002, "warmup_epochs": 1.0, "loss": {"assign_unmatched": True}}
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


def _has_class(image: Path, class_id: int) -> bool:
    from stairloc.data.yolo_dataset import label_path

    label = label_path(image)
    return label.is_file() and any(
        row.split()[:1] == [str(class_id)] for row in label.read_text().splitlines())


def _link_or_copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        write_bytes_atomic(dst, src.read_bytes())


def write_finetune_data(work: Path, synth: list[Path], synth_val: list[Path],
                        stairs_rf: Path) -> tuple[Path, Path, dict]:
    """Stage 2's data: the training images plus ``DOWN_REPEAT - 1`` more copies (hard links) of
    every synthetic stair_down frame, validation on stairs-rf valid plus the held-out synthetic
    frames; also a YAML of the held-out synthetic frames alone (for the model card) and counts.
    Copies under their own names, because a dataset lists an image once."""
    from stairloc.data.yolo_dataset import label_path

    down = NAMES.index("stair_down")
    root = work / "synth_down_repeats"
    shutil.rmtree(root, ignore_errors=True)  # made anew: the frames may have been re-rendered
    repeats = root / "images" / "train"
    n_down = 0
    for folder in synth:
        config = folder.parents[2].name
        for img in sorted(folder.glob("*.png")):
            if not _has_class(img, down):
                continue
            n_down += 1
            for k in range(1, DOWN_REPEAT):
                copy = repeats / f"{config}_{img.stem}_r{k}.png"
                _link_or_copy(img, copy)
                _link_or_copy(label_path(img), label_path(copy))
    train = [str(p.resolve()) for p in synth] + [str(repeats.resolve()),
                                                 str((stairs_rf / "train" / "images").resolve())]
    val = [str((stairs_rf / "valid" / "images").resolve())] + [str(p.resolve()) for p in synth_val]
    data = work / "data_finetune.yaml"
    write_bytes_atomic(data, yaml.safe_dump({"train": train, "val": val, "names": NAMES},
                                            sort_keys=False).encode())
    synth_only = work / "data_synth_val.yaml"
    write_bytes_atomic(synth_only, yaml.safe_dump(
        {"val": [str(p.resolve()) for p in synth_val], "names": NAMES},
        sort_keys=False).encode())
    hyp = yaml.safe_load(DEFAULT_TRAIN_CONFIG.read_text())
    for key, value in FINETUNE_HYP.items():
        hyp[key] = {**hyp.get(key, {}), **value} if isinstance(value, dict) else value
    write_bytes_atomic(work / "hyp_finetune.yaml", yaml.safe_dump(hyp, sort_keys=False).encode())
    return data, synth_only, {"synthetic_down_frames": n_down, "repeat": DOWN_REPEAT}


def _metrics_table(m: dict) -> str:
    rows = "\n".join(f"| {c['name']} | {c['instances']} | {c['precision']:.3f} | "
                     f"{c['recall']:.3f} | {c['ap50']:.3f} | {c['ap50_95']:.3f} |"
                     for c in m["per_class"])
    return f"""mAP@0.5 **{m['map50']:.3f}**, mAP@0.5:0.95 **{m['map50_95']:.3f}**, precision \
{m['precision']:.3f}, recall {m['recall']:.3f} at confidence {m['best_conf']:.2f}.

| class | boxes | P | R | AP50 | AP50-95 |
|---|---|---|---|---|---|
{rows}"""


def _stage_line(model: str, data: str, m: dict) -> str:
    ap = {c["name"]: c["ap50"] for c in m["per_class"]}
    return (f"| {model} | {data} | {m['map50']:.3f} | {ap.get('stair_down', 0):.3f} | "
            f"{ap.get('stair_up', 0):.3f} |")


def model_card(info: dict) -> str:
    m, s1 = info["metrics"], info.get("stage1") or {}
    ft = info.get("finetune_epochs", 0)
    training = (f"for {info['epochs']} epochs ({info['train_minutes']:.0f} min), then fine-tuned "
                f"for {ft} epochs ({info['finetune_minutes']:.0f} min) at learning rate "
                f"{FINETUNE_HYP['lr0']} with each of the "
                f"{info['finetune_list']['synthetic_down_frames']} synthetic stair_down frames "
                f"listed {info['finetune_list']['repeat']} times" if ft else
                f"for {info['epochs']} epochs in {info['train_minutes']:.0f} min")
    synth_val = info.get("synthetic_val_metrics")
    stages = ""
    if synth_val and s1:
        stages = f"""
## Held-out synthetic frames ({info['synthetic_val_frames']} frames, seeds not trained on)

{_metrics_table(synth_val)}

What the fine-tune changed (mAP@0.5 and AP50 per class):

| model | data | mAP@0.5 | stair_down | stair_up |
|---|---|---|---|---|
{_stage_line("stage 1 (from scratch)", "stairs-rf", s1["stairs_rf"])}
{_stage_line("final (fine-tuned)", "stairs-rf", m)}
{_stage_line("stage 1 (from scratch)", "synthetic", s1["synthetic"])}
{_stage_line("final (fine-tuned)", "synthetic", synth_val)}
"""
    return f"""# stairloc default bundle

- **Detector**: YOLOv5n (v6 P5, 1.77 M parameters), {info['img']}x{info['img']} input, classes
  {', '.join(NAMES)}; trained **from scratch** by stairloc's own trainer (no pretrained weights),
  seed {info['seed']}, {training}; on {info['machine']}.
- **Lines**: OpenCV's LSD (no weights). The official M-LSD-tiny (Apache-2.0) is not shipped; add
  it with `stairloc export bundle --detector default --mlsd mlsd_tiny_512_fp32.pth --out DIR
  --int8 --calib FRAMES/`.
- **Training data**: {info['synthetic_frames']} synthetic frames rendered by `stairloc synth`
  (configs indoor and outdoor) and {STAIRS_RF_CREDIT}.
- **Licence**: the weights are the project's (Apache-2.0); the stairs-rf photos they were
  trained on are CC BY 4.0 — credit them as above when you redistribute this model.
- stairloc {__version__}; reproduce with `make models`.

## stairs-rf validation photos (60 images, conf 0.001, IoU 0.6)

{_metrics_table(m)}

Note: stairs-rf boxes cover the nearest steps; the synthetic boxes cover the visible flight (for
a descending flight seen from robot height often only its brink, a strip 12 px high).
{stages}
## Intended use and limits

The region of interest for the line model, so that lines elsewhere in the image are not taken
for nosings. A detector trained from scratch on some 1,400 images is far weaker than one
fine-tuned from pretrained weights: expect missed staircases in scenes unlike stairs-rf and the
synthetic frames, and weakest of all descending flights, of which little more than the brink is
in view (AP above). What this costs the localization is measured by `stairloc bench
localization` (benchmarks/results/). For a robot, retrain on your own frames (`stairloc
train`, docs/training.md) and export your own bundle; the localization itself (lines, depth
geometry) does not depend on this detector beyond the region it gives.
"""


def make_default_bundle(stairs_rf: str | Path, work: str | Path, out: str | Path,
                        epochs: int = 60, synth_per_config: int = 300, img: int = 320,
                        batch: int = 16, seed: int = 0, workers: int = 1,
                        finetune_epochs: int = 12, synth_val_per_config: int = 60) -> dict:
    import platform

    from stairloc.export.bundle import export_bundle
    from stairloc.training.trainer import TrainArgs, train_resumable
    from stairloc.training.validate import validate_checkpoint

    stairs_rf, work, out = Path(stairs_rf), Path(work), Path(out)
    work.mkdir(parents=True, exist_ok=True)
    synth = render_synthetic(work, synth_per_config, seed)
    data = write_data_yaml(work, synth, stairs_rf)
    run = work / "detector"
    args = TrainArgs(data=str(data), cfg="yolov5n", weights="", img=img, epochs=epochs,
                     batch=batch, out=str(run), seed=seed, workers=workers)
    t0 = time.perf_counter()
    history = train_resumable(args)
    log.info("stage 1 (from scratch) took %.0f s in this call", time.perf_counter() - t0)
    final, history2, listing = run / "best.pt", [], None
    if finetune_epochs > 0:
        synth_val = render_synthetic(work, synth_val_per_config, seed, held_out=True)
        data2, synth_only, listing = write_finetune_data(work, synth, synth_val, stairs_rf)
        # The file name is the fine-tuned model's provenance ("pretrained") in its metadata.
        stage1 = work / "stage1_from_scratch.pt"
        write_bytes_atomic(stage1, final.read_bytes())
        run2 = work / "detector_finetune"
        args2 = TrainArgs(data=str(data2), cfg=None, weights=str(stage1), img=img,
                          epochs=finetune_epochs, batch=batch, out=str(run2), seed=seed,
                          workers=workers, hyp=str(work / "hyp_finetune.yaml"))
        t0 = time.perf_counter()
        history2 = train_resumable(args2)
        log.info("stage 2 (fine-tune) took %.0f s in this call", time.perf_counter() - t0)
        final = run2 / "best.pt"
    metrics = validate_checkpoint(data, final, "val", img)
    synth_metrics = stage1_metrics = None
    if listing:
        synth_metrics = validate_checkpoint(synth_only, final, "val", img)
        stage1_metrics = {"stairs_rf": validate_checkpoint(data, run / "best.pt", "val", img),
                          "synthetic": validate_checkpoint(synth_only, run / "best.pt", "val",
                                                           img)}
    calib = work / "calib"
    calib.mkdir(exist_ok=True)
    for p in sorted(synth[0].glob("*.png"))[:16] + sorted(synth[1].glob("*.png"))[:16]:
        target = calib / f"{p.parent.parent.parent.parent.name}_{p.name}"
        if not target.exists():
            target.write_bytes(p.read_bytes())
    info = {"img": img, "epochs": len(history), "finetune_epochs": len(history2), "seed": seed,
            "metrics": metrics, "synthetic_val_metrics": synth_metrics, "stage1": stage1_metrics,
            "finetune_list": listing,
            "train_minutes": sum(h["train_seconds"] for h in history) / 60,
            "finetune_minutes": sum(h["train_seconds"] for h in history2) / 60,
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "synthetic_frames": 2 * synth_per_config,
            "synthetic_val_frames": 2 * synth_val_per_config if listing else 0}
    card = work / "MODEL_CARD.md"
    write_bytes_atomic(card, model_card(info).encode())
    manifest = export_bundle(final, out, int8=True, calib=calib,
                             extra_files={"MODEL_CARD.md": card})
    write_json_atomic(work / "default_bundle.json", {"info": info, "bundle": str(out)})
    return manifest


def main() -> None:
    p = argparse.ArgumentParser(description="Reproduce the default bundle (make models).")
    p.add_argument("--stairs-rf", required=True, help="the stairs-rf YOLO export folder")
    p.add_argument("--work", default="runs/models")
    p.add_argument("--out", default="bundles/default")
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--finetune-epochs", type=int, default=12,
                   help="stage 2: epochs with the synthetic descending flights repeated (0: none)")
    p.add_argument("--synth", type=int, default=300, help="synthetic frames per config")
    p.add_argument("--synth-val", type=int, default=60,
                   help="held-out synthetic validation frames per config (stage 2)")
    p.add_argument("--img", type=int, default=320)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    try:
        from stairloc.export.bundle import bundle_summary

        manifest = make_default_bundle(a.stairs_rf, a.work, a.out, a.epochs, a.synth, a.img,
                                       a.batch, a.seed, a.workers, a.finetune_epochs,
                                       a.synth_val)
    except StairlocError as exc:
        raise SystemExit(f"stairloc: error: {exc}") from None
    print(f"default bundle -> {a.out}: {bundle_summary(manifest)}")


if __name__ == "__main__":
    main()
