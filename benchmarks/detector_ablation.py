"""Detector recipe ablation: short screening runs that differ from the shipped recipe in one thing.

Each row fine-tunes a checkpoint (e.g. the official yolov5n.pt) for a few epochs at a small size
on a *dev split carved from train* (best.pt is chosen on it) and scores that best.pt on the dev
split and on the dataset's val split, which no row selects on, with ``stairloc val``'s protocol
(conf 0.001, IoU 0.6). The dev split keeps every photo's augmented copies together (Roboflow
names them ``<photo>_jpg.rf.<hash>.jpg``), so no photo is on both sides. Rows are trained one
after the other on the same machine; a row that finished is read back from its JSON, one that
was interrupted continues from its ``last.pt``, so the same command picks up where it stopped:

    python -m stairloc.benchmarks.detector_ablation --data DATA.yaml --weights yolov5n.pt \
        --out runs/ablation --json benchmarks/results/detector_ablation.json

Weights fine-tuned from official YOLOv5 checkpoints carry AGPL-3.0: keep them out of the
project's repository (the run folder is under the git-ignored ``runs/``).
"""

from __future__ import annotations

import argparse
import copy
import logging
import random
import re
import time
from pathlib import Path
from typing import Any

import yaml

from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic

log = logging.getLogger(__name__)

#: The design card's augmentations that YOLOv5's hyp.scratch-low does not have.
CARD_AUGMENTATIONS = ("crop", "exposure", "shadow", "blur", "noise")

#: name -> (what differs from the shipped recipe, training-config overrides, TrainArgs overrides)
ROWS: dict[str, tuple[str, dict, dict]] = {
    "shipped": ("configs/train.yaml as shipped (cosine decay, bf16 autocast where native)",
                {}, {}),
    "fp32": ("autocast off: fp32 like Ultralytics on a CPU", {}, {"amp": "off"}),
    "linear_lr": ("linear lr decay (YOLOv5's default; cosine is its --cos-lr)",
                  {"schedule": "linear"}, {}),
    "no_card_aug": ("the card's crop/exposure/shadow/blur/noise off",
                    {"augment": {k: {"p": 0.0} for k in CARD_AUGMENTATIONS}}, {}),
    "no_crop": ("the card's random crop off (exposure/shadow/blur/noise kept), bf16 as shipped",
                {"augment": {"crop": {"p": 0.0}}}, {}),
    "light_card_aug": ("the card's crop/exposure/shadow/blur/noise at a third of their "
                       "probabilities, bf16 as shipped",
                       {"augment": {"crop": {"p": 0.1}, "exposure": {"p": 0.17},
                                    "shadow": {"p": 0.1}, "blur": {"p": 0.07},
                                    "noise": {"p": 0.07}}}, {}),
    "yolov5_hyp": ("hyp.scratch-low exactly: linear decay, fp32, no card augmentations",
                   {"schedule": "linear",
                    "augment": {k: {"p": 0.0} for k in CARD_AUGMENTATIONS}},
                   {"amp": "off"}),
    "yolov5_hyp_accumulate": ("yolov5_hyp and YOLOv5's warm-up ramp of the batches per step "
                              "(1 up to nbs/batch over the warm-up)",
                              {"schedule": "linear", "warmup_accumulate": True,
                               "augment": {k: {"p": 0.0} for k in CARD_AUGMENTATIONS}},
                              {"amp": "off"}),
    "fresh_head": ("a new head instead of the pretrained box/objectness rows (YOLOv5 drops a "
                   "head of another class count), bf16 as shipped",
                   {"pretrained_head": "fresh"}, {}),
    "yolov5_hyp_fresh_head": ("yolov5_hyp and a new head: YOLOv5's fine-tuning as it is",
                              {"schedule": "linear", "pretrained_head": "fresh",
                               "augment": {k: {"p": 0.0} for k in CARD_AUGMENTATIONS}},
                              {"amp": "off"}),
}


def photo_key(image: Path) -> str:
    """The photo an image was exported from: Roboflow's ``<photo>_jpg.rf.<hash>.jpg`` copies
    share ``<photo>_jpg``; any other name is its own photo."""
    return re.sub(r"\.rf\.[0-9a-f]+$", "", image.stem)


def carve_dev_split(data_yaml: str | Path, out: Path, fraction: float, seed: int) -> Path:
    """A data YAML in ``out`` whose train is the dataset's train minus a dev split of whole
    photos (``fraction`` of them, drawn with ``seed``), whose val is that dev split (written as
    ``dev.txt``; the trainer picks best.pt on it) and whose test is the dataset's val, which
    the screening never selects on."""
    from stairloc.data.yolo_dataset import load_data_yaml, resolve_entry, split_images

    spec = load_data_yaml(data_yaml)
    images = split_images(spec, "train")
    groups: dict[str, list[Path]] = {}
    for image in images:
        groups.setdefault(photo_key(image), []).append(image)
    keys = sorted(groups)
    random.Random(seed).shuffle(keys)
    n_dev = max(1, round(fraction * len(keys)))
    dev = sorted(p for k in keys[:n_dev] for p in groups[k])
    train = sorted(p for k in keys[n_dev:] for p in groups[k])
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "train.txt", "".join(f"{p}\n" for p in train))
    write_text_atomic(out / "dev.txt", "".join(f"{p}\n" for p in dev))
    test = [str(resolve_entry(spec.root, e) or e) for e in spec.splits.get("val", [])]
    # The lists name the dataset's own images: its root stays the root (a list that leaves
    # its dataset is refused), and the lists are named by absolute path.
    doc = {"path": str(spec.root.resolve()), "train": str((out / "train.txt").resolve()),
           "val": str((out / "dev.txt").resolve()), "test": test, "names": list(spec.names)}
    write_text_atomic(out / "data.yaml", yaml.safe_dump(doc, sort_keys=False))
    log.info("dev split: %d of %d photos (%d images); train keeps %d images",
             n_dev, len(keys), len(dev), len(train))
    return out / "data.yaml"


def write_text_atomic(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


def merged(base: dict, overrides: dict) -> dict:
    """``base`` with ``overrides`` merged in, mappings recursively."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def run_row(name: str, data: Path, weights: str, img: int, epochs: int, batch: int, out: Path,
            workers: int, seed: int) -> dict:
    """Train and score one row (or read it back when it already finished)."""
    import json

    from stairloc.training.train_config import DEFAULT_TRAIN_CONFIG, load_train_config
    from stairloc.training.trainer import TrainArgs, train_resumable
    from stairloc.training.validate import validate_checkpoint

    row_dir = out / name
    done = row_dir / "row.json"
    if done.is_file():
        return json.loads(done.read_text())
    what, hyp_overrides, arg_overrides = ROWS[name]
    row_dir.mkdir(parents=True, exist_ok=True)
    base = yaml.safe_load(DEFAULT_TRAIN_CONFIG.read_text())
    hyp = row_dir / "train.yaml"
    write_text_atomic(hyp, yaml.safe_dump(merged(base, hyp_overrides), sort_keys=False))
    load_train_config(hyp)  # a row that names a field the config does not have fails here
    args = TrainArgs(data=str(data), cfg="yolov5n", weights=weights, img=img, epochs=epochs,
                     batch=batch, out=str(row_dir / "run"), hyp=str(hyp), seed=seed,
                     workers=workers, **arg_overrides)
    t0 = time.perf_counter()
    history = train_resumable(args)
    wall = time.perf_counter() - t0
    best = row_dir / "run" / "best.pt"
    dev, val = (validate_checkpoint(data, best, split, img) for split in ("val", "test"))
    row = {"row": name, "what": what, "hyp_overrides": hyp_overrides,
           "arg_overrides": arg_overrides, "epochs": len(history),
           "dev_map50": dev["map50"], "dev_map50_95": dev["map50_95"],
           "val_map50": val["map50"], "val_map50_95": val["map50_95"],
           "val_per_class": val["per_class"],
           "precision_mode": history[-1].get("precision_mode") if history else None,
           "train_images_per_s": sum(h["train_images_per_s"] for h in history)
           / max(len(history), 1),
           "train_seconds": sum(h["train_seconds"] for h in history),
           "wall_seconds_this_call": wall}
    write_json_atomic(done, row)
    return row


def table(record: dict) -> str:
    lines = ["| row | what | dev mAP@0.5 | dev mAP@0.5:0.95 | valid mAP@0.5 | valid mAP@0.5:0.95 "
             "| train img/s |", "|---|---|---|---|---|---|---|"]
    for r in record["rows"]:
        lines.append(f"| {r['row']} | {r['what']} | {r['dev_map50']:.3f} | "
                     f"{r['dev_map50_95']:.3f} | {r['val_map50']:.3f} | {r['val_map50_95']:.3f} "
                     f"| {r['train_images_per_s']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    import torch

    from stairloc.benchmarks.machine import machine_record

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="YOLO data.yaml (its train is split)")
    p.add_argument("--weights", required=True, help="checkpoint every row starts from")
    p.add_argument("--rows", default=",".join(ROWS), help=f"comma list of {', '.join(ROWS)}")
    p.add_argument("--img", type=int, default=320)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dev-fraction", type=float, default=0.2)
    p.add_argument("--out", default="runs/ablation")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    names = [n.strip() for n in a.rows.split(",") if n.strip()]
    unknown = [n for n in names if n not in ROWS]
    if unknown:
        raise SystemExit(f"error: --rows: unknown {', '.join(unknown)}; expected {', '.join(ROWS)}")
    out = Path(a.out)
    data = carve_dev_split(a.data, out / "split", a.dev_fraction, a.seed)
    record: dict[str, Any] = {"data": a.data, "weights": a.weights, "img": a.img,
                              "epochs": a.epochs, "batch": a.batch, "seed": a.seed,
                              "dev_fraction": a.dev_fraction, "rows": []}
    for name in names:
        record["rows"].append(run_row(name, data, a.weights, a.img, a.epochs, a.batch, out,
                                      a.workers, a.seed))
        record["machine"] = {**machine_record(), "threads": torch.get_num_threads(),
                             "torch": torch.__version__}
        if a.json:
            write_json_atomic(a.json, record)
    print(table(record))


if __name__ == "__main__":
    main()
