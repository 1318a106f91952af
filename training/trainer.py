"""Detector training loop: data, model, optimiser, EMA, AMP, accumulation, checkpoints, DDP.

One process trains on one device; ``torchrun --nproc_per_node N -m stairloc train ...`` runs N
processes (NCCL on CUDA, gloo on the CPU) with a DistributedSampler, gradients averaged by
DistributedDataParallel and loss normalisers summed over processes (:mod:`.yolo_loss`), so N
processes with batch B/N step like one with batch B. Only rank 0 validates and writes files.

Reproducible: samples are augmented from (seed, epoch, index), the order from (seed, epoch) and
the device augmentation from (seed, epoch, iteration, rank), so ``--resume`` from ``last.pt``
continues exactly as an uninterrupted run would.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
import math
import os
import random
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from tqdm import tqdm

from stairloc import __version__
from stairloc.data.augment import DeviceAugment
from stairloc.data.loader import TrainDataset, collate_train
from stairloc.data.yolo_dataset import check_split, load_data_yaml
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.common.errors import InputError, StairlocError
from stairloc.training.checkpoint import (
    load_detector,
    read_checkpoint,
    save_checkpoint,
    transfer_weights,
)
from stairloc.training.evaluate import evaluate, plot_results
from stairloc.training.metrics import public_metrics
from stairloc.training.train_config import TrainConfig, load_train_config
from stairloc.training.yolo_loss import YoloLoss
from stairloc.training.yolo_model import YoloV5, load_arch

log = logging.getLogger(__name__)


@dataclass
class TrainArgs:
    """What ``stairloc train`` takes (see ``stairloc train --help``)."""

    data: str
    cfg: str | None = "yolov5n"
    weights: str = ""
    img: int = 416
    epochs: int = 30
    batch: int = 16
    device: str = "cpu"
    out: str = "runs/train/exp"
    hyp: str | None = None
    seed: int = 0
    workers: int = 2
    sync_bn: bool = False
    freeze_bn: bool = False
    #: Mixed precision: "auto" = fp16 on CUDA, bf16 on CPUs with native bf16 (AVX512-BF16/AMX),
    #: else fp32; "on" forces it, "off" trains in fp32.
    amp: str = "auto"
    resume: str | None = None
    #: Stop after this many epochs (a deliberate interruption; tests use it for --resume).
    stop_after: int | None = None


def _rank() -> int:
    return dist.get_rank() if dist.is_available() and dist.is_initialized() else 0


def _world() -> int:
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def normalise_device(device: str) -> str:
    """``--device`` as torch names it: a bare GPU index (``0``, as YOLOv5 users type it) is
    ``cuda:0``; anything else as given."""
    text = str(device).strip()
    return f"cuda:{text}" if text.isdigit() else text


def increment_run_folder(out: str | Path, exist_ok: bool = False) -> Path:
    """The run folder to write: ``out`` if it does not exist yet (or ``exist_ok``), else the
    first free ``out2``, ``out3``, ... (YOLOv5's convention: runs are never overwritten)."""
    out = Path(out)
    if exist_ok or not out.exists():
        return out
    n = 2
    while out.with_name(f"{out.name}{n}").exists():
        n += 1
    return out.with_name(f"{out.name}{n}")


def setup_distributed(device: str) -> torch.device:
    """Join the process group when started by torchrun; the device of this process."""
    device = normalise_device(device)
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if device.startswith("cuda"):
            torch.cuda.set_device(local)
            dist.init_process_group("nccl")
            return torch.device("cuda", local)
        dist.init_process_group("gloo")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {device}: CUDA is not available here (use --device cpu)")
    try:
        return torch.device(device)
    except RuntimeError:
        raise InputError(f"--device {device}: expected cpu, cuda or cuda:N") from None


class ModelEMA:
    """Exponential moving average of the weights, its decay ramped in over ~tau updates."""

    def __init__(self, model: nn.Module, decay: float, tau: float, updates: int = 0) -> None:
        import copy

        self.ema = copy.deepcopy(model).eval()
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, updates

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        src = model.state_dict()
        for k, v in self.ema.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(src[k].detach(), alpha=1 - d)


def lr_factor(epoch: float, epochs: int, lrf: float, schedule: str) -> float:
    """Learning-rate multiplier of an epoch: cosine or linear from 1 to ``lrf``."""
    if schedule == "linear":
        return (1 - epoch / epochs) * (1.0 - lrf) + lrf
    return ((1 - math.cos(epoch * math.pi / epochs)) / 2) * (lrf - 1) + 1


def build_optimizer(model: nn.Module, cfg: TrainConfig, weight_decay: float
                    ) -> torch.optim.Optimizer:
    """Three groups as YOLOv5 makes them: BatchNorm weights and biases without decay, conv
    weights with it. The bias group is index 2 (it warms up from ``warmup_bias_lr``)."""
    bn, weights, biases = [], [], []
    for module in model.modules():
        if isinstance(getattr(module, "bias", None), nn.Parameter):
            biases.append(module.bias)
        if isinstance(module, nn.BatchNorm2d):
            bn.append(module.weight)
        elif isinstance(getattr(module, "weight", None), nn.Parameter):
            weights.append(module.weight)
    if cfg.optimizer == "adamw":
        opt = torch.optim.AdamW(bn, lr=cfg.lr0, betas=(cfg.momentum, 0.999), weight_decay=0.0)
    else:
        opt = torch.optim.SGD(bn, lr=cfg.lr0, momentum=cfg.momentum, nesterov=True)
    opt.add_param_group({"params": weights, "weight_decay": weight_decay})
    opt.add_param_group({"params": biases, "weight_decay": 0.0})
    return opt


def build_model(args: TrainArgs, nc: int, names: list[str], head: str = "box_rows"
                ) -> tuple[YoloV5, str | None]:
    """A new model for the dataset's classes, from ``--cfg`` and/or ``--weights``; also the
    pretrained file's name (provenance: weights fine-tuned from it carry its licence).
    ``head``: the training config's ``pretrained_head`` (``fresh``: a pretrained head of
    another class count is not copied at all)."""
    pretrained = None
    if args.weights:
        source, info = load_detector(args.weights)
        arch = load_arch(args.cfg, nc) if args.cfg else {**source.arch, "nc": nc}
        model = YoloV5(arch, names)
        whole, partial = transfer_weights(model, source, head_rows=head == "box_rows")
        log.info("pretrained %s: %d tensors copied, %d head tensors without their class rows",
                 args.weights, whole, partial)
        pretrained = info.get("pretrained") or Path(args.weights).name
        if info.get("license"):
            pretrained = f"{pretrained} ({info['license']})"
    else:
        model = YoloV5(load_arch(args.cfg or "yolov5n", nc), names)
    return model, pretrained


def _rng_state() -> dict:
    state = {"python": random.getstate(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict) -> None:
    random.setstate(state["python"])
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 (for user code that draws from it)
    torch.manual_seed(seed)


def amp_dtype(mode: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype for ``--amp auto|on|off`` on ``device`` (None: fp32)."""
    if mode not in ("auto", "on", "off"):
        raise InputError(f"--amp {mode}: expected auto, on or off")
    if mode == "off":
        return None
    if device.type == "cuda":
        return torch.float16
    native_bf16 = bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    if mode == "on" or native_bf16:
        return torch.bfloat16
    return None


def _is_oom(exc: BaseException) -> bool:
    text = str(exc)
    return isinstance(exc, torch.OutOfMemoryError) or "out of memory" in text \
        or "can't allocate memory" in text


def detection_fitness(metrics: dict) -> float:
    """What best.pt is chosen by (YOLOv5's): 0.1 mAP@0.5 + 0.9 mAP@0.5:0.95."""
    return 0.1 * metrics["map50"] + 0.9 * metrics["map50_95"]


def _check_run_args(args: TrainArgs, world: int) -> None:
    """One-line errors for a batch that the processes cannot share, an image size that is no
    multiple of the largest stride, or no epoch."""
    if args.batch < world or args.batch % world:
        raise InputError(f"--batch {args.batch}: expected a multiple of the {world} processes")
    if args.img % 32:
        raise InputError(f"--img {args.img}: expected a multiple of 32 (the largest stride)")
    if args.epochs < 1:
        raise InputError(f"--epochs {args.epochs}: expected at least 1")


def _checked_split(spec, split: str) -> list:
    """A split's labelled images, each problem its check found logged as a warning."""
    items, report = check_split(spec, split)
    for line in report.lines():
        log.warning("%s %s: %s", spec.yaml_path, split, line)
    return items


class Trainer:
    """Holds one run's state; :meth:`fit` trains and writes ``last.pt``, ``best.pt``,
    ``results.csv``, ``results.png``, TensorBoard events and validation plots in ``out``."""

    def __init__(self, args: TrainArgs) -> None:
        resume_ckpt = None
        if args.resume:
            resume_ckpt = read_checkpoint(args.resume)
            if "optimizer" not in resume_ckpt or "args" not in resume_ckpt:
                raise InputError(f"{args.resume}: not a resumable checkpoint (use last.pt)")
            saved = dict(resume_ckpt["args"])
            saved.update(resume=args.resume, device=args.device, workers=args.workers,
                         stop_after=args.stop_after)
            args = TrainArgs(**saved)
        self.args = args
        # No OpenCV thread pool in this process: loader workers are forked from it every epoch,
        # and a forked copy of a pool that has run deadlocks the child's first cv2 call.
        import cv2

        cv2.setNumThreads(0)
        self.device = setup_distributed(args.device)
        self.rank, self.world = _rank(), _world()
        _check_run_args(args, self.world)
        self.cfg = load_train_config(args.hyp)
        self.out = Path(args.out)
        seed_everything(args.seed + self.rank)
        self.spec = load_data_yaml(args.data)
        self.train_items = _checked_split(self.spec, "train")
        self.val_items = _checked_split(self.spec, "val") if "val" in self.spec.splits else None

        self.model, self.pretrained = build_model(args, self.spec.nc, self.spec.names,
                                                       self.cfg.pretrained_head)
        self.autoanchor = None
        if resume_ckpt is None and self.cfg.autoanchor:
            self.autoanchor = self._check_anchors()
        self.model.to(self.device, memory_format=torch.channels_last)
        if args.sync_bn and self.world > 1:
            if self.device.type == "cpu":
                raise InputError("--sync-bn: torch's SyncBatchNorm needs GPUs (use --freeze-bn "
                                 "or plain BatchNorm on the CPU)")
            self.model = nn.SyncBatchNorm.convert_sync_batchnorm(self.model)
        self.loss_fn = YoloLoss(self.model, self.cfg.loss)
        self.accumulate = max(round(self.cfg.nbs / args.batch), 1)
        decay = self.cfg.weight_decay * args.batch * self.accumulate / self.cfg.nbs
        self.optimizer = build_optimizer(self.model, self.cfg, decay)
        self.ema = ModelEMA(self.model, self.cfg.ema_decay, self.cfg.ema_tau)
        self.amp_dtype = amp_dtype(args.amp, self.device)
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp_dtype == torch.float16)
        self.start_epoch, self.best_fitness, self.history = 0, -1.0, []
        if resume_ckpt is not None:
            self._restore(resume_ckpt)
        self.ddp = self.model
        if self.world > 1:
            self.ddp = nn.parallel.DistributedDataParallel(
                self.model, device_ids=[self.device.index] if self.device.type == "cuda" else None)
        self.augment = DeviceAugment(self.cfg.augment)
        self.dataset = TrainDataset(self.train_items, args.img, self.cfg.augment, args.seed)

    def _check_anchors(self) -> dict:
        """AutoAnchor (:mod:`stairloc.training.anchors`) on the training boxes at the training
        size, each scaled by 0.9-1.1 as YOLOv5 does: the recall is logged, and new anchors (in
        the model's buffer and its architecture) where they fit better."""
        from stairloc.training.anchors import check_anchors, label_sizes

        head = self.model.detect
        rng = np.random.default_rng(self.args.seed)
        wh = label_sizes(self.train_items, self.args.img)
        wh = wh * rng.uniform(0.9, 1.1, (len(wh), 1))
        anchors_px = (head.anchors * head.stride.view(-1, 1, 1)).detach().cpu().numpy()
        new, record = check_anchors(anchors_px, wh, self.cfg.loss.anchor_t, self.args.seed)
        log.info("AutoAnchor: %.3f of %d training boxes fit an anchor (%.2f anchors each)",
                 record["recall_before"], record["boxes"], record["anchors_per_box_before"])
        if new is not None:
            with torch.no_grad():
                head.anchors.copy_(torch.as_tensor(new, dtype=head.anchors.dtype)
                                   / head.stride.view(-1, 1, 1))
            self.model.arch = {**self.model.arch,
                               "anchors": [[round(float(v), 2) for v in level.reshape(-1)]
                                           for level in new]}
            log.info("AutoAnchor: new anchors, %.3f fit one (%.2f each): %s",
                     record["recall_after"], record["anchors_per_box_after"],
                     np.round(new.reshape(-1, 2)).astype(int).tolist())
        elif "recall_after" in record:
            log.info("AutoAnchor: evolved anchors fit no better (%.3f); kept the old ones",
                     record["recall_after"])
        return record

    # -- checkpoints -----------------------------------------------------------------------
    def _restore(self, ckpt: dict) -> None:
        self.model.load_state_dict(ckpt["model"])
        self.ema.ema.load_state_dict(ckpt["ema"])
        self.ema.updates = int(ckpt["ema_updates"])
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.start_epoch = int(ckpt["epoch"]) + 1
        self.best_fitness = float(ckpt["best_fitness"])
        self.history = list(ckpt.get("history", []))
        self.pretrained = ckpt.get("info", {}).get("pretrained")
        self.autoanchor = ckpt.get("info", {}).get("autoanchor")
        if "arch" in ckpt:                    # its anchors (AutoAnchor's, where it made new ones)
            self.model.arch = ckpt["arch"]
        _set_rng_state(ckpt["rng"])
        if self.start_epoch >= self.args.epochs:
            raise InputError(f"{self.args.resume}: already trained {self.start_epoch} of "
                             f"{self.args.epochs} epochs; nothing to resume")
        log.info("resuming %s at epoch %d", self.args.resume, self.start_epoch + 1)

    def _payload(self, epoch: int, metrics: dict | None, full: bool) -> dict:
        info = {"img": self.args.img, "data": str(self.spec.yaml_path), "names": self.spec.names,
                "epochs": epoch + 1, "pretrained": self.pretrained,
                "autoanchor": self.autoanchor,
                "metrics": metrics, "stairloc_version": __version__,
                "date": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        payload = {"arch": self.model.arch, "names": self.spec.names, "info": info,
                   "ema": {k: v.detach().float().cpu() for k, v in
                           self.ema.ema.state_dict().items()}}
        if full:
            payload.update(
                model={k: v.detach().cpu() for k, v in self.model.state_dict().items()},
                optimizer=self.optimizer.state_dict(), ema_updates=self.ema.updates,
                epoch=epoch, best_fitness=self.best_fitness, history=self.history,
                rng=_rng_state(), args=dataclasses.asdict(self.args),
                train_config=dataclasses.asdict(self.cfg))
            payload["args"]["resume"] = None
        else:
            payload["model"] = payload["ema"]
        return payload

    def _write_args(self) -> None:
        """``args.yaml`` beside the weights: the resolved arguments and training config."""
        import yaml

        doc = {"args": dataclasses.asdict(self.args), "train_config": dataclasses.asdict(self.cfg),
               "stairloc_version": __version__}
        write_bytes_atomic(self.out / "args.yaml",
                           yaml.safe_dump(_plain(doc), sort_keys=False).encode())

    # -- training --------------------------------------------------------------------------
    def _loader(self, epoch: int) -> torch.utils.data.DataLoader:
        mosaic = epoch < self.args.epochs - self.cfg.close_mosaic
        self.dataset.set_epoch(epoch, mosaic)
        per_process = self.args.batch // self.world
        if self.world > 1:
            sampler = torch.utils.data.DistributedSampler(self.dataset, shuffle=True,
                                                          seed=self.args.seed, drop_last=False)
            sampler.set_epoch(epoch)
        else:
            g = torch.Generator().manual_seed(self.args.seed * 1000003 + epoch)
            sampler = torch.utils.data.RandomSampler(self.dataset, generator=g)
        return torch.utils.data.DataLoader(
            self.dataset, batch_size=per_process, sampler=sampler,
            num_workers=self.args.workers, collate_fn=collate_train,
            pin_memory=self.device.type == "cuda", worker_init_fn=_worker_init)

    def forward_backward(self, images: torch.Tensor, targets: torch.Tensor,
                         generator: torch.Generator) -> torch.Tensor:
        """Augment one batch on the device, run the model, back-propagate; loss components."""
        images = images.to(self.device, non_blocking=True)
        x, t = self.augment(images, targets, generator)
        x = x.contiguous(memory_format=torch.channels_last)
        with torch.autocast(self.device.type, dtype=self.amp_dtype or torch.float32,
                            enabled=self.amp_dtype is not None):
            preds = self.ddp(x)
        loss, parts = self.loss_fn([p.float() for p in preds], t, self.args.img)
        if not torch.isfinite(loss):
            raise StairlocError(f"the loss became {loss.item()} (lower lr0 in the --hyp config)")
        self.scaler.scale(loss).backward()
        return parts

    def optimizer_step(self) -> None:
        """Unscale, clip the gradient norm to 10, step, zero the gradients, update the EMA."""
        self.scaler.unscale_(self.optimizer)
        nn.utils.clip_grad_norm_(self.model.parameters(), max_norm=10.0)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.optimizer.zero_grad(set_to_none=True)
        self.ema.update(self.model)

    def _set_lr(self, epoch: int, ni: int, nw: int) -> None:
        cfg = self.cfg
        target = cfg.lr0 * lr_factor(epoch, self.args.epochs, cfg.lrf, cfg.schedule)
        for j, group in enumerate(self.optimizer.param_groups):
            if ni < nw:
                start = cfg.warmup_bias_lr if j == 2 else 0.0
                group["lr"] = float(np.interp(ni, [0, nw], [start, target]))
                if "momentum" in group:
                    group["momentum"] = float(np.interp(ni, [0, nw], [cfg.warmup_momentum,
                                                                        cfg.momentum]))
            else:
                group["lr"] = target
                if "momentum" in group:
                    group["momentum"] = cfg.momentum

    def _accumulate_at(self, ni: int, nw: int) -> int:
        """Batches per optimiser step at iteration ``ni``: the nominal count, or with
        ``warmup_accumulate`` during the ``nw`` warm-up iterations a ramp from 1 up to it."""
        if self.cfg.warmup_accumulate and ni < nw:
            return max(1, round(float(np.interp(ni, [0, nw], [1, self.accumulate]))))
        return self.accumulate

    def freeze_bn(self) -> None:
        """BatchNorm layers in eval mode: fixed statistics (a DDP step then equals one big
        batch)."""
        for m in self.model.modules():
            if isinstance(m, nn.modules.batchnorm._BatchNorm):
                m.eval()

    def fit(self) -> dict:
        args = self.args
        if self.rank == 0:
            self.out.mkdir(parents=True, exist_ok=True)
            remove_stale_temporaries(self.out)
            self._write_args()
        nb = math.ceil(len(self.dataset) / args.batch)
        nw = round(self.cfg.warmup_epochs * nb)
        tb = self._tensorboard() if self.rank == 0 else None
        last_metrics: dict | None = None
        end = args.epochs if args.stop_after is None else min(args.epochs, args.stop_after)
        for epoch in range(self.start_epoch, end):
            self.model.train()
            if args.freeze_bn:
                self.freeze_bn()
            t0 = time.perf_counter()
            loader = self._loader(epoch)
            sums, seen, pending = torch.zeros(3), 0, 0
            bar = tqdm(loader, desc=f"epoch {epoch + 1}/{args.epochs}", unit="batch",
                       disable=self.rank != 0 or not _tty(), leave=False)
            for i, (images, targets) in enumerate(bar):
                ni = i + nb * epoch
                self._set_lr(epoch, ni, nw)
                g = torch.Generator().manual_seed(
                    hash((args.seed, epoch, i, self.rank)) % 2**63)
                try:
                    parts = self.forward_backward(images, targets, g)
                except RuntimeError as exc:
                    if _is_oom(exc):
                        raise StairlocError(
                            f"--batch {args.batch} does not fit in memory on {self.device} at "
                            f"--img {args.img}: lower --batch (checkpoints written so far are "
                            "kept)") from None
                    raise
                pending += 1
                if pending >= self._accumulate_at(ni, nw):
                    self.optimizer_step()
                    pending = 0
                sums += parts.cpu() * len(images)
                seen += len(images)
                bar.set_postfix(box=f"{sums[0] / seen:.4f}", obj=f"{sums[1] / seen:.4f}",
                                cls=f"{sums[2] / seen:.4f}")
            if pending:
                self.optimizer_step()
            train_seconds = time.perf_counter() - t0
            losses = (sums / max(seen, 1)).tolist()
            if self.rank == 0:
                last_metrics = self._end_epoch(epoch, losses, train_seconds, seen * self.world,
                                               tb)
            if self.world > 1:
                dist.barrier()
        if tb is not None:
            tb.close()
        scored = [h for h in self.history if h.get("map50") is not None]
        best = max(scored, key=detection_fitness) if scored else None
        return {"out": str(self.out), "metrics": last_metrics, "best": best,
                "history": self.history}

    def _end_epoch(self, epoch: int, losses: list[float], seconds: float, images: int,
                   tb) -> dict | None:
        metrics = None
        if self.val_items:
            # Validation losses need no all-reduce only in a single process (rank 0 validates
            # alone); with several, they are left out.
            m = evaluate(self.ema.ema, self.val_items, self.args.img, self.device,
                         batch_size=max(1, self.args.batch // self.world),
                         loss_fn=self.loss_fn if self.world == 1 else None)
            metrics = public_metrics(m, self.spec.names)
            fitness = detection_fitness(m)
        else:
            fitness = -sum(losses)
        row = {"epoch": epoch + 1, "box_loss": losses[0], "obj_loss": losses[1],
               "cls_loss": losses[2],
               **{k: (m.get(k) if metrics else None)
                  for k in ("val_box_loss", "val_obj_loss", "val_cls_loss")},
               "precision": metrics["precision"] if metrics else None,
               "recall": metrics["recall"] if metrics else None,
               "map50": metrics["map50"] if metrics else None,
               "map50_95": metrics["map50_95"] if metrics else None,
               "lr": self.optimizer.param_groups[0]["lr"], "train_seconds": seconds,
               "precision_mode": str(self.amp_dtype or torch.float32).replace("torch.", ""),
               "train_images_per_s": images / max(seconds, 1e-9)}
        self.history.append(row)
        improved = fitness > self.best_fitness
        if improved:
            self.best_fitness = fitness
        # best.pt before last.pt: a run killed between the two resumes from the previous
        # last.pt, redoes this epoch and writes best.pt again. The other order would leave a
        # last.pt that records this best fitness without the best.pt that has it, and the
        # resumed run would never write best.pt.
        # The epoch's logs and plots before last.pt too: once last.pt has an epoch, everything
        # of that epoch is written (a run killed among them redoes the epoch on resume).
        if improved:
            save_checkpoint(self.out / "best.pt", self._payload(epoch, metrics, full=False))
        if improved and metrics:
            plot_results(m, self.spec.names, self.out)
        self._write_logs(tb, row)
        save_checkpoint(self.out / "last.pt", self._payload(epoch, metrics, full=True))
        log.info("epoch %d/%d: loss box %.4f obj %.4f cls %.4f%s, %.1f images/s", epoch + 1,
                 self.args.epochs, *losses,
                 f", mAP@0.5 {row['map50']:.3f} mAP@0.5:0.95 {row['map50_95']:.3f}"
                 if metrics else "", row["train_images_per_s"])
        return metrics

    def _tensorboard(self):
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            log.info("tensorboard is not installed: no TensorBoard logs")
            return None
        return SummaryWriter(str(self.out / "tensorboard"))

    def _write_logs(self, tb, row: dict) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(row))
        writer.writeheader()
        for r in self.history:
            writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
        write_bytes_atomic(self.out / "results.csv", buf.getvalue().encode())
        write_json_atomic(self.out / "results.json", {"history": [
            {k: v for k, v in r.items()} for r in self.history]})
        if tb is not None:
            for k, v in row.items():
                if k != "epoch" and isinstance(v, (int, float)):
                    tb.add_scalar(k, v, row["epoch"])
            tb.flush()
        plot_history(self.history, self.out / "results.png")


def _worker_init(_: int) -> None:
    import cv2

    cv2.setNumThreads(0)  # the loader's processes share the cores with the model


def _tty() -> bool:
    import sys

    return sys.stderr.isatty()


def plot_history(history: list[dict], path: Path) -> None:
    """Losses and metrics per epoch (matplotlib, written atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ["box_loss", "obj_loss", "cls_loss", "precision", "recall", "map50", "map50_95"]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    epochs = [r["epoch"] for r in history]
    for ax, k in zip(axes.flat, keys, strict=False):
        vals = [r[k] for r in history]
        if any(v is not None for v in vals):
            ax.plot(epochs, [np.nan if v is None else v for v in vals], marker=".")
        ax.set_title(k)
        ax.set_xlabel("epoch")
    axes.flat[-1].axis("off")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())


def _plain(obj):
    """Tuples as lists, recursively (YAML without Python tags)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def remove_stale_temporaries(out: Path) -> int:
    """Delete the partial files (``.last.pt.*.tmp``, ``.results.png.*.tmp``, ...) that an
    atomic write into the run folder leaves when the process is killed mid-write; returns how
    many."""
    stale = [p for p in out.glob(".*.tmp") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    if stale:
        log.info("%s: removed %d partial file(s) of an interrupted run", out, len(stale))
    return len(stale)


def train_resumable(args: TrainArgs) -> list[dict]:
    """Train, or continue from ``OUT/last.pt`` when an earlier call was interrupted; the run's
    per-epoch history (read from the checkpoint when the run had already finished)."""
    last = Path(args.out) / "last.pt"
    if last.is_file():
        ckpt = read_checkpoint(last)
        if int(ckpt["epoch"]) + 1 >= int(ckpt["args"]["epochs"]):
            return list(ckpt["history"])
        args = dataclasses.replace(args, resume=str(last))
    return train(args)["history"]


def train(args: TrainArgs) -> dict:
    """Train (or resume) a detector; see :class:`Trainer`."""
    try:
        return Trainer(args).fit()
    finally:
        if dist.is_available() and dist.is_initialized():
            dist.destroy_process_group()
