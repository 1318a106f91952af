"""Training configuration (``configs/train.yaml``): optimiser, schedule, loss gains, and the
augmentation section (its dataclasses are the data package's, :mod:`stairloc.data.augment_config`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from stairloc.data.augment_config import AugmentConfig
from stairloc.inference.common.dataclass_config import (
    NON_NEGATIVE,
    POSITIVE,
    build_config,
    choices,
    limits,
)
from stairloc.inference.common.errors import ConfigError
from stairloc.inference.common.yamlfile import read_yaml_mapping

DEFAULT_TRAIN_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "train.yaml"


@dataclass(frozen=True)
class LossConfig:
    """YOLOv5 loss gains (at 640 px, 80 classes, 3 levels; scaled to the run), anchor-ratio
    threshold of the target assignment, label smoothing."""

    _limits = NON_NEGATIVE

    box: float = 0.05
    obj: float = 1.0
    cls: float = 0.5
    anchor_t: float = 4.0
    label_smoothing: float = 0.0
    #: A target that no anchor of any level matches within ``anchor_t`` (a very elongated box,
    #: such as the strip around a descending flight's brink) is given its closest anchor anyway,
    #: so that it is learned instead of only being scored as background.
    assign_unmatched: bool = False


@dataclass(frozen=True)
class TrainConfig:
    """Optimiser, schedule, EMA, loss and augmentation of a training run; numbers are
    non-negative unless a field says more."""

    _limits = NON_NEGATIVE

    optimizer: str = field(default="sgd", metadata=choices("sgd", "adamw"))
    lr0: float = field(default=0.01, metadata=limits(POSITIVE))
    lrf: float = 0.01
    momentum: float = 0.937
    weight_decay: float = 0.0005
    schedule: str = field(default="cosine", metadata=choices("cosine", "linear"))
    warmup_epochs: float = 3.0
    warmup_momentum: float = 0.8
    warmup_bias_lr: float = 0.1
    nbs: int = 64
    ema_decay: float = 0.9999
    ema_tau: float = 2000.0
    close_mosaic: int = 0
    #: Fine-tuning into another class count: ``box_rows`` copies the pretrained head's box and
    #: objectness rows (only the class rows start fresh); ``fresh`` re-initialises the whole head
    #: as YOLOv5 does (its checkpoint loader drops tensors whose shapes differ).
    pretrained_head: str = field(default="box_rows", metadata=choices("box_rows", "fresh"))
    #: During warm-up, step the optimiser after 1 batch at first, rising to the nominal batch's
    #: count by the end of it (YOLOv5's ramp); false: the nominal count from the start.
    warmup_accumulate: bool = False
    #: Check the anchors against the training boxes before training and replace them where
    #: fewer than 98 % of the boxes fit one (:mod:`stairloc.training.anchors`).
    autoanchor: bool = True
    loss: LossConfig = field(default_factory=LossConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def without_augmentation(self) -> TrainConfig:
        off = AugmentConfig(**{f.name: dataclasses.replace(getattr(self.augment, f.name), p=0.0)
                               for f in dataclasses.fields(AugmentConfig)})
        return dataclasses.replace(self, augment=off)


def _check_ranges(cfg: TrainConfig, where: str) -> None:
    """Each augmentation's lower bound at most its upper one."""
    for f in dataclasses.fields(cfg.augment):
        aug = getattr(cfg.augment, f.name)
        for lo, hi in (("gamma_min", "gamma_max"), ("strength_min", "strength_max"),
                       ("vertices_min", "vertices_max"), ("motion_min", "motion_max"),
                       ("defocus_min", "defocus_max")):
            if hasattr(aug, lo) and getattr(aug, lo) > getattr(aug, hi):
                raise ConfigError(f"{where}.augment.{f.name}.{lo}: larger than {hi}")


def load_train_config(path: str | Path | None = None) -> TrainConfig:
    """The training config from YAML (default ``configs/train.yaml``); fields left out keep
    their defaults; ConfigError naming the field for a bad value."""
    path = Path(path) if path else DEFAULT_TRAIN_CONFIG
    data = read_yaml_mapping(path, "a training config", ConfigError)
    cfg = build_config(TrainConfig, data, path.name)
    _check_ranges(cfg, path.name)
    return cfg
