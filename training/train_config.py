"""Training configuration (``configs/train.yaml``): optimiser, schedule, loss gains, and the
augmentation section (its dataclasses are the data package's, :mod:`stairloc.data.augment_config`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stairloc.data.augment_config import AugmentConfig
from stairloc.inference.common.errors import ConfigError
from stairloc.inference.common.yamlfile import read_yaml_mapping

DEFAULT_TRAIN_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "train.yaml"


@dataclass(frozen=True)
class LossConfig:
    """YOLOv5 loss gains (at 640 px, 80 classes, 3 levels; scaled to the run), anchor-ratio
    threshold of the target assignment, label smoothing."""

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
    optimizer: str = "sgd"
    lr0: float = 0.01
    lrf: float = 0.01
    momentum: float = 0.937
    weight_decay: float = 0.0005
    schedule: str = "cosine"
    warmup_epochs: float = 3.0
    warmup_momentum: float = 0.8
    warmup_bias_lr: float = 0.1
    nbs: int = 64
    ema_decay: float = 0.9999
    ema_tau: float = 2000.0
    close_mosaic: int = 0
    loss: LossConfig = field(default_factory=LossConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def without_augmentation(self) -> TrainConfig:
        off = AugmentConfig(**{f.name: dataclasses.replace(getattr(self.augment, f.name), p=0.0)
                               for f in dataclasses.fields(AugmentConfig)})
        return dataclasses.replace(self, augment=off)


_CHOICES = {"optimizer": ("sgd", "adamw"), "schedule": ("cosine", "linear")}


def _build(cls: type, data: Any, where: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown field (expected one of "
                          f"{', '.join(fields)})")
    kwargs = {}
    for name, value in data.items():
        default = fields[name].default_factory() if fields[name].default_factory is not \
            dataclasses.MISSING else fields[name].default
        key = f"{where}.{name}"
        if dataclasses.is_dataclass(default):
            kwargs[name] = _build(type(default), value, key)
            continue
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{key}: expected true or false, got {value!r}")
            kwargs[name] = value
            continue
        if isinstance(default, str):
            if value not in _CHOICES.get(name, (value,)):
                raise ConfigError(f"{key}: expected one of {', '.join(_CHOICES[name])}, "
                                  f"got {value!r}")
            kwargs[name] = value
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if value < 0 or (name == "p" and value > 1):
            wanted = "a probability in [0, 1]" if name == "p" else "a non-negative number"
            raise ConfigError(f"{key}: expected {wanted}, got {value}")
        if isinstance(default, int) and not float(value).is_integer():
            raise ConfigError(f"{key}: expected an integer, got {value}")
        kwargs[name] = int(value) if isinstance(default, int) else float(value)
    obj = cls(**kwargs)
    for lo, hi in (("gamma_min", "gamma_max"), ("strength_min", "strength_max"),
                   ("vertices_min", "vertices_max"), ("motion_min", "motion_max"),
                   ("defocus_min", "defocus_max")):
        if hasattr(obj, lo) and getattr(obj, lo) > getattr(obj, hi):
            raise ConfigError(f"{where}.{lo}: larger than {hi}")
    return obj


def load_train_config(path: str | Path | None = None) -> TrainConfig:
    """The training config from YAML (default ``configs/train.yaml``); fields left out keep
    their defaults; ConfigError naming the field for a bad value."""
    path = Path(path) if path else DEFAULT_TRAIN_CONFIG
    data = read_yaml_mapping(path, "a training config", ConfigError)
    cfg = _build(TrainConfig, data, path.name)
    if cfg.lr0 <= 0:
        raise ConfigError(f"{path.name}.lr0: expected a positive learning rate")
    return cfg
