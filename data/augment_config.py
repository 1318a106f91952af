"""Augmentation settings: one frozen dataclass per augmentation, each with a probability ``p`` and
its strengths (the ``augment`` section of ``configs/train.yaml``).

The geometric ones (mosaic, scale/translate, crop) run per image on the CPU in the data loader
(:mod:`stairloc.data.geometric`), the photometric ones and the flip run batched on the training
device (:mod:`stairloc.data.augment`). Image sides are fractions, pixel sizes are pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from stairloc.inference.common.dataclass_config import FRACTION, NON_NEGATIVE, limits


@dataclass(frozen=True)
class Mosaic:
    _limits = NON_NEGATIVE
    p: float = field(default=1.0, metadata=limits(FRACTION))


@dataclass(frozen=True)
class Affine:
    """Random scale in [1 - scale, 1 + scale] and shift up to ``translate`` of the image side."""
    _limits = NON_NEGATIVE

    p: float = field(default=1.0, metadata=limits(FRACTION))
    scale: float = 0.5
    translate: float = 0.1


@dataclass(frozen=True)
class Crop:
    """Random crop keeping ``min_side``..1 of each side, resized back; boxes clipped."""
    _limits = NON_NEGATIVE

    p: float = field(default=0.3, metadata=limits(FRACTION))
    min_side: float = 0.6


@dataclass(frozen=True)
class Flip:
    _limits = NON_NEGATIVE
    p: float = field(default=0.5, metadata=limits(FRACTION))


@dataclass(frozen=True)
class HSV:
    """Hue shift (fraction of the circle), saturation and value gains (+-fraction)."""
    _limits = NON_NEGATIVE

    p: float = field(default=1.0, metadata=limits(FRACTION))
    h: float = 0.015
    s: float = 0.7
    v: float = 0.4


@dataclass(frozen=True)
class Exposure:
    """Gamma in [gamma_min, gamma_max] (>1 darkens: under-exposure), brightness shift and
    contrast gain (+-fraction); bright shifts with low gamma give over-exposure."""
    _limits = NON_NEGATIVE

    p: float = field(default=0.5, metadata=limits(FRACTION))
    gamma_min: float = 0.5
    gamma_max: float = 2.0
    brightness: float = 0.15
    contrast: float = 0.3


@dataclass(frozen=True)
class Shadow:
    """One random polygon per image, darkened by a factor in [strength_min, strength_max] and
    blurred by ``softness`` of the image side."""
    _limits = NON_NEGATIVE

    p: float = field(default=0.3, metadata=limits(FRACTION))
    strength_min: float = 0.3
    strength_max: float = 0.7
    vertices_min: int = 3
    vertices_max: int = 7
    softness: float = 0.03


@dataclass(frozen=True)
class Blur:
    """Motion blur (kernel ``motion_min``..``motion_max`` px, any angle) or defocus (a disk of
    radius ``defocus_min``..``defocus_max`` px), half the time each."""
    _limits = NON_NEGATIVE

    p: float = field(default=0.2, metadata=limits(FRACTION))
    motion_min: int = 3
    motion_max: int = 11
    defocus_min: int = 1
    defocus_max: int = 4


@dataclass(frozen=True)
class Noise:
    """Gaussian pixel noise with a standard deviation up to ``std`` (images in [0, 1])."""
    _limits = NON_NEGATIVE

    p: float = field(default=0.2, metadata=limits(FRACTION))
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
