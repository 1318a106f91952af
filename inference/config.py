"""The pipeline configuration: one YAML file (``configs/pipeline.yaml`` is the default).

Sections map onto the dataclasses of the modules they configure; an unknown key, a value of the
wrong type, or an out-of-range number is a :class:`ConfigError` naming ``section.field``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from stairloc.inference.common.errors import ConfigError
from stairloc.inference.common.yamlfile import read_yaml_mapping
from stairloc.inference.geometry.brink import BrinkProposalConfig
from stairloc.inference.geometry.depth import DepthSamplingConfig
from stairloc.inference.geometry.scene_gravity import SceneGravityConfig
from stairloc.inference.geometry.stair import StairGeometryConfig
from stairloc.inference.lines.depth_edges import DepthEdgesConfig
from stairloc.inference.lines.mlsd import MLSDDecodeConfig


@dataclass(frozen=True)
class LinesConfig:
    """Line stage: the backend ('lsd' or an M-LSD ONNX path), the segments found in depth
    beside it, the joining of collinear pieces, and the shortest segment kept: after joining,
    and LSD drops its own shorter pieces before (measured 2026-12-16 on the 448 benchmark
    runs: keeping them for the joining changed 0-3 detections of 112 either way and cost
    10-58 % more time per frame)."""

    backend: str = "lsd"
    min_length_px: float = 15.0
    merge: bool = True
    merge_angle_deg: float = 2.0
    merge_distance_px: float = 2.0
    merge_gap_px: float = 25.0
    mlsd: MLSDDecodeConfig = field(default_factory=MLSDDecodeConfig)
    depth_edges: DepthEdgesConfig = field(default_factory=DepthEdgesConfig)


@dataclass(frozen=True)
class ParallelConfig:
    """RANSAC for the parallel majority: 'vanishing_point' or 'angle'; tolerance in degrees.

    ``max_hypotheses`` > 1 tries the next consensus among the remaining segments when the first
    one does not give a consistent staircase (e.g. a railing's parallel lines outnumber nosings).
    """

    method: str = "vanishing_point"
    tolerance_deg: float = 3.0
    iterations: int = 500
    seed: int = 0
    max_hypotheses: int = 2


@dataclass(frozen=True)
class DetectorConfig:
    """Detector stage: thresholds, and the margin (fraction of the box) added around it."""

    conf_threshold: float = 0.25
    iou_threshold: float = 0.45
    roi_margin: float = 0.05


@dataclass(frozen=True)
class PipelineConfig:
    depth: DepthSamplingConfig = field(default_factory=DepthSamplingConfig)
    lines: LinesConfig = field(default_factory=LinesConfig)
    parallel: ParallelConfig = field(default_factory=ParallelConfig)
    geometry: StairGeometryConfig = field(default_factory=StairGeometryConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    brink: BrinkProposalConfig = field(default_factory=BrinkProposalConfig)
    gravity: SceneGravityConfig = field(default_factory=SceneGravityConfig)

    def validate(self) -> PipelineConfig:
        _check_positive(self, "")
        if self.parallel.method not in ("angle", "vanishing_point"):
            raise ConfigError(f"parallel.method: expected 'angle' or 'vanishing_point', "
                              f"got {self.parallel.method!r}")
        if self.depth.min_range_m >= self.depth.max_range_m:
            raise ConfigError("depth.min_range_m must be below depth.max_range_m")
        for name in ("rise_range_m", "run_range_m"):
            lo, hi = getattr(self.geometry, name)
            if not 0 < lo < hi:
                raise ConfigError(f"geometry.{name}: expected 0 < low < high, got [{lo}, {hi}]")
        if not 0 <= self.detector.conf_threshold <= 1 or not 0 <= self.detector.iou_threshold <= 1:
            raise ConfigError("detector.conf_threshold and detector.iou_threshold must be in "
                              "[0, 1]")
        g = self.gravity
        for name, value, hi in (("prior_cone_deg", g.prior_cone_deg, 90.0),
                                ("inlier_deg", g.inlier_deg, 45.0),
                                ("lone_plane_max_tilt_deg", g.lone_plane_max_tilt_deg, 90.0),
                                ("patch_fraction", g.patch_fraction, 0.5),
                                ("min_fill", g.min_fill, 1.0),
                                ("max_rival_ratio", g.max_rival_ratio, 1.0)):
            if value > hi:
                raise ConfigError(f"gravity.{name}: expected at most {hi}, got {value}")
        if self.lines.depth_edges.mode not in ("never", "fallback", "always"):
            raise ConfigError("lines.depth_edges.mode: expected 'never', 'fallback' or "
                              f"'always', got {self.lines.depth_edges.mode!r}")
        if not 0 < self.lines.depth_edges.min_support <= 1:
            raise ConfigError(f"lines.depth_edges.min_support: expected a fraction in (0, 1], "
                              f"got {self.lines.depth_edges.min_support}")
        if not 0 < self.brink.min_columns <= 1:
            raise ConfigError(f"brink.min_columns: expected a fraction in (0, 1], got "
                              f"{self.brink.min_columns}")
        return self


def config_mapping(cfg: PipelineConfig) -> dict[str, Any]:
    """Every field of a pipeline config as plain YAML-able values (nested dicts, lists): what
    :func:`load_config` reads back to an equal config."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


def resolved_config_yaml(cfg: PipelineConfig, source: str) -> str:
    """The whole config as YAML, every field written out (a bundle then means the same
    whatever version of the code reads it), with a header naming where it came from."""
    import yaml

    return (f"# stairloc pipeline config, every field resolved from {source}\n"
            + yaml.safe_dump(config_mapping(cfg), sort_keys=False))


#: Fields that moved: their old name -> the one to use.
MOVED_FIELDS = {"brink.drop_min_m": "geometry.brink_drop_min_m"}

#: Fields that may be zero or negative (everything else numeric must be positive).
_MAY_BE_ZERO = {"seed", "min_contrast", "min_nosing_overlap",
                "roi_margin", "conf_threshold", "iou_threshold", "min_depth_fraction",
                "brink_min_fraction", "score_threshold", "min_length_px", "length_threshold",
                "min_range_m", "max_extension_m", "complete_max_steps", "snap_px",
                "systematic_deg", "min_vertical_patches"}


def _check_positive(obj: Any, prefix: str) -> None:
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(v):
            _check_positive(v, name + ".")
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            zero_ok = f.name in _MAY_BE_ZERO
            if not math.isfinite(v) or (v < 0 if zero_ok else v <= 0):
                kind = "non-negative" if zero_ok else "positive"
                raise ConfigError(f"{name}: expected a {kind} number, got {v}")


def _build(cls: type, data: Any, where: str) -> Any:
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        name = f"{where}.{key}" if where else str(key)
        if name in MOVED_FIELDS:
            raise ConfigError(f"{name}: now {MOVED_FIELDS[name]} (one threshold for both)")
        if key not in fields:
            raise ConfigError(f"{name}: unknown field (expected one of {', '.join(fields)})")
        default = getattr(cls(), key)
        kwargs[key] = _convert(default, value, name)
    return cls(**kwargs)


def _convert(default: Any, value: Any, name: str) -> Any:
    if dataclasses.is_dataclass(default):
        return _build(type(default), value, name)
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or float(value) != int(value):
                raise TypeError
            return int(value)
        if isinstance(default, float):
            if isinstance(value, bool):
                raise TypeError
            return float(value)
        if isinstance(default, tuple):
            out = tuple(type(d)(v) for d, v in zip(default, value, strict=True))
            return out
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name}: expected {type(default).__name__} like {default!r}, "
                          f"got {value!r}") from None
    return value


def default_config_path() -> Path:
    return Path(str(resources.files("stairloc") / "configs" / "pipeline.yaml"))


def load_config(path: str | Path | None = None) -> PipelineConfig:
    """Read a pipeline YAML (the packaged default when ``path`` is None) and validate it."""
    path = Path(path) if path is not None else default_config_path()
    data = read_yaml_mapping(path, "a pipeline config", ConfigError)
    try:
        return _build(PipelineConfig, data, "").validate()
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
