"""The pipeline configuration: one YAML file (``configs/pipeline.yaml`` is the default).

Sections map onto the dataclasses of the modules they configure; an unknown key, a value of the
wrong type, or an out-of-range number is a :class:`ConfigError` naming ``section.field``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from stairloc.inference.common.dataclass_config import (
    FRACTION,
    NON_NEGATIVE,
    POSITIVE,
    build_config,
    check_defaults,
    choices,
    limits,
    plain_mapping,
)
from stairloc.inference.common.errors import ConfigError
from stairloc.inference.common.yamlfile import read_yaml_mapping
from stairloc.inference.geometry.brink import BrinkProposalConfig
from stairloc.inference.geometry.depth import DepthSamplingConfig
from stairloc.inference.geometry.rise_proposal import RiseProposalConfig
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

    _limits = POSITIVE   # numeric fields without limits of their own

    backend: str = "lsd"
    min_length_px: float = field(default=15.0, metadata=limits(NON_NEGATIVE))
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

    _limits = POSITIVE   # numeric fields without limits of their own

    method: str = field(default="vanishing_point", metadata=choices("angle", "vanishing_point"))
    tolerance_deg: float = 3.0
    iterations: int = 500
    seed: int = field(default=0, metadata=limits(NON_NEGATIVE))
    max_hypotheses: int = 2


@dataclass(frozen=True)
class DetectorConfig:
    """Detector stage: thresholds, the margin (fraction of the box) added around it, and what
    happens where it finds nothing."""

    _limits = POSITIVE   # numeric fields without limits of their own

    #: A bundle made by ``stairloc models`` carries its detector's own threshold in its
    #: pipeline.yaml (the default bundle: 0.28, its best-F1 confidence on the stairs-rf photos).
    conf_threshold: float = field(default=0.25, metadata=limits(FRACTION))
    iou_threshold: float = field(default=0.45, metadata=limits(FRACTION))
    roi_margin: float = field(default=0.05, metadata=limits(NON_NEGATIVE))
    #: Where neither the detector nor the depth brink proposal gives a region, look at the whole
    #: image (the geometry's checks decide). Off by default: measured 2026-12-17 on the
    #: localization benchmark's frames (seed 9001, default bundle) it finds 67 of 112 instead
    #: of 62 (analytic depth; stereo 29 instead of 27) with no false staircase in 82 stair-free
    #: renders, but a frame without a detection then takes ~8x as long (lines and geometry
    #: over hundreds of whole-image segments), and most frames a robot sees have no stair.
    whole_image_on_miss: bool = False
    #: Where the detector's box gives no staircase, the depth proposals (``brink``, ``rise``)
    #: are looked for too, and a region of theirs mostly outside the box is tried: the
    #: detector boxes clutter while the flight lies elsewhere in view.
    propose_on_refusal: bool = True
    #: In a sequence (``stairloc nodes`` / ``run``, the ROS 2 node, ``bench nodes``): where the
    #: detector finds no box, the last localized flight's region, moved with the camera pose
    #: where there are poses, for at most this many frames (0: off;
    #: :mod:`~stairloc.inference.region_carry`) ...
    carry_frames: int = field(default=5, metadata=limits(NON_NEGATIVE))
    #: ... widened by this share of its size.
    carry_margin: float = field(default=0.15, metadata=limits(NON_NEGATIVE))


@dataclass(frozen=True)
class PipelineConfig:

    _limits = POSITIVE   # numeric fields without limits of their own
    depth: DepthSamplingConfig = field(default_factory=DepthSamplingConfig)
    lines: LinesConfig = field(default_factory=LinesConfig)
    parallel: ParallelConfig = field(default_factory=ParallelConfig)
    geometry: StairGeometryConfig = field(default_factory=StairGeometryConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    brink: BrinkProposalConfig = field(default_factory=BrinkProposalConfig)
    rise: RiseProposalConfig = field(default_factory=RiseProposalConfig)
    gravity: SceneGravityConfig = field(default_factory=SceneGravityConfig)

    def validate(self) -> PipelineConfig:
        """Every field within its limits (declared on the fields), and the checks across
        fields; returns self."""
        check_defaults(self)
        if self.depth.min_range_m >= self.depth.max_range_m:
            raise ConfigError("depth.min_range_m must be below depth.max_range_m")
        near, far = self.depth.surface_band_px
        if (near, far) != (0, 0) and not self.depth.min_offset_px <= near <= far:
            raise ConfigError(f"depth.surface_band_px: expected [near, far] with "
                              f"depth.min_offset_px ({self.depth.min_offset_px}) <= near <= far,"
                              f" or [0, 0] (off), got [{near}, {far}]")
        for name in ("rise_range_m", "run_range_m"):
            lo, hi = getattr(self.geometry, name)
            if not 0 < lo < hi:
                raise ConfigError(f"geometry.{name}: expected 0 < low < high, got [{lo}, {hi}]")
        for name in ("input_size", "min_input_size"):
            value = getattr(self.lines.mlsd, name)
            if value % 32:
                raise ConfigError(f"lines.mlsd.{name}: expected a multiple of 32 (M-LSD's "
                                  f"stride), got {value}")
        return self


#: Fields that moved: their old name -> the one to use.
MOVED_FIELDS = {"brink.drop_min_m": "geometry.brink_drop_min_m (one threshold for both)"}

def config_mapping(cfg: PipelineConfig) -> dict[str, Any]:
    """Every field of a pipeline config as plain YAML-able values (nested dicts, lists): what
    :func:`load_config` reads back to an equal config."""
    return plain_mapping(cfg)


def resolved_config_yaml(cfg: PipelineConfig, source: str) -> str:
    """The whole config as YAML, every field written out (a bundle then means the same
    whatever version of the code reads it), with a header naming where it came from."""
    import yaml

    return (f"# stairloc pipeline config, every field resolved from {source}\n"
            + yaml.safe_dump(config_mapping(cfg), sort_keys=False))


def default_config_path() -> Path:
    return Path(str(resources.files("stairloc") / "configs" / "pipeline.yaml"))


def load_config(path: str | Path | None = None, base: PipelineConfig | None = None
                ) -> PipelineConfig:
    """Read a pipeline YAML (the packaged default when ``path`` is None) and validate it.
    ``base``: the config whose values the fields the file leaves out keep (a bundle's, under a
    user's partial config); default: the code's defaults."""
    path = Path(path) if path is not None else default_config_path()
    data = read_yaml_mapping(path, "a pipeline config", ConfigError)
    try:
        return build_config(PipelineConfig, data, "", MOVED_FIELDS, base).validate()
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
