"""Training configuration (``configs/train.yaml``): optimiser, schedule, loss gains, augmentation.

Every augmentation has a probability ``p`` and its strengths; the geometric ones (mosaic,
scale/translate, crop) run per image on the CPU in the data loader, the photometric ones and the
flip run batched on the training device (:mod:`stairloc.data.augment`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stairloc.inference.errors import ConfigError
from stairloc.inference.yamlfile import read_yaml_mapping

DEFAULT_TRAIN_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "train.yaml"


@dataclass(frozen=True)
class Mosaic:
    p: float = 1.0


@dataclass(frozen=True)
class Affine:
    """Random scale in [1 - scale, 1 + scale] and shift up to ``translate`` of the image side."""

    p: float = 1.0
    scale: float = 0.5
    translate: float = 0.1


@dataclass(frozen=True)
class Crop:
    """Random crop keeping ``min_side``..1 of each side, resized back; boxes clipped."""

    p: float = 0.3
    min_side: float = 0.6


@dataclass(frozen=True)
class Flip:
    p: float = 0.5


@dataclass(frozen=True)
class HSV:
    """Hue shift (fraction of the circle), saturation and value gains (+-fraction)."""

    p: float = 1.0
    h: float = 0.015
    s: float = 0.7
    v: float = 0.4


@dataclass(frozen=True)
class Exposure:
    """Gamma in [gamma_min, gamma_max] (>1 darkens: under-exposure), brightness shift and
    contrast gain (+-fraction); bright shifts with low gamma give over-exposure."""

    p: float = 0.5
    gamma_min: float = 0.5
    gamma_max: float = 2.0
    brightness: float = 0.15
    contrast: float = 0.3


@dataclass(frozen=True)
class Shadow:
    """One random polygon per image, darkened by a factor in [strength_min, strength_max] and
    blurred by ``softness`` of the image side."""

    p: float = 0.3
    strength_min: float = 0.3
    strength_max: float = 0.7
    vertices_min: int = 3
    vertices_max: int = 7
    softness: float = 0.03


@dataclass(frozen=True)
class Blur:
    """Motion blur (kernel ``motion_min``..``motion_max`` px, any angle) or defocus (a disk of
    radius ``defocus_min``..``defocus_max`` px), half the time each."""

    p: float = 0.2
    motion_min: int = 3
    motion_max: int = 11
    defocus_min: int = 1
    defocus_max: int = 4


@dataclass(frozen=True)
class Noise:
    """Gaussian pixel noise with a standard deviation up to ``std`` (images in [0, 1])."""

    p: float = 0.2
    std: float = 0.04


@dataclass(frozen=True)
class AugmentConfig:
    mosaic: Mosaic = field(default_factory=Mosaic)
    affine: Affine = field(default_factory=Affine)
    crop: Crop = field(default_factory=Crop)
    fliplr: Flip = field(default_factory=Flip)
    hsv: HSV = field(default_factory=HSV)
    exposure: Exposure = field(default_factory=Exposure)
    shadow: Shadow = field(default_factory=Shadow)
    blur: Blur = field(default_factory=Blur)
    noise: Noise = field(default_factory=Noise)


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
