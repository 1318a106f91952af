"""Detector training benchmark: one dataset, fine-tuned from a checkpoint and from scratch.

Trains both runs one after the other on the same machine (so their speeds compare), validates
each run's best.pt, prints a table and writes JSON:

    python -m stairloc.benchmarks.detector_training --data DATA.yaml --weights yolov5n.pt \
        --img 416 --epochs 30 --out runs/bench_train --json runs/bench_train/train.json

Weights fine-tuned from official YOLOv5 checkpoints carry AGPL-3.0: keep them out of the
project's repository.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import torch

from stairloc.benchmarks.machine import machine_record
from stairloc.inference.common.atomic import write_json_atomic


def run(data: str, weights: str, img: int, epochs: int, batch: int, out: Path, workers: int,
        seed: int, only: str | None = None) -> dict:
    from stairloc.training.trainer import TrainArgs, train_resumable
    from stairloc.training.validate import validate_checkpoint

    runs = []
    settings = [("fine-tuned", weights), ("scratch", "")]
    for name, w in settings:
        if only and name != only:
            continue
        run_dir = out / name.replace("-", "_")
        args = TrainArgs(data=data, cfg="yolov5n", weights=w, img=img, epochs=epochs,
                         batch=batch, out=str(run_dir), seed=seed, workers=workers)
        t0 = time.perf_counter()
        history = train_resumable(args)
        wall = time.perf_counter() - t0
        metrics = validate_checkpoint(data, run_dir / "best.pt", "val", img)
        runs.append({"run": name, "weights": w or None, "epochs": len(history),
                     "map50": metrics["map50"], "map50_95": metrics["map50_95"],
                     "precision": metrics["precision"], "recall": metrics["recall"],
                     "per_class": metrics["per_class"],
                     "train_images_per_s": sum(h["train_images_per_s"] for h in history)
                     / max(len(history), 1),
                     "train_seconds": sum(h["train_seconds"] for h in history),
                     "wall_seconds_this_call": wall, "history": history})
    return {"data": data, "img": img, "batch": batch, "epochs": epochs, "runs": runs,
            "machine": {**machine_record(), "threads": torch.get_num_threads(),
                        "cuda": torch.cuda.is_available(), "torch": torch.__version__}}


def table(record: dict) -> str:
    lines = ["| run | epochs | mAP@0.5 | mAP@0.5:0.95 | P | R | train img/s | train time |",
             "|---|---|---|---|---|---|---|---|"]
    for r in record["runs"]:
        lines.append(f"| {r['run']} | {r['epochs']} | {r['map50']:.3f} | {r['map50_95']:.3f} | "
                     f"{r['precision']:.3f} | {r['recall']:.3f} | {r['train_images_per_s']:.1f} "
                     f"| {r['train_seconds'] / 60:.1f} min |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--weights", required=True)
    p.add_argument("--img", type=int, default=416)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", choices=["fine-tuned", "scratch"], default=None)
    p.add_argument("--out", default="runs/bench_train")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    record = run(a.data, a.weights, a.img, a.epochs, a.batch, Path(a.out), a.workers, a.seed,
                 a.only)
    print(table(record))
    if a.json:
        write_json_atomic(a.json, record)


if __name__ == "__main__":
    main()
