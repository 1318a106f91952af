"""The localization cascade: detector ROI -> line segments -> parallel majority -> geometry.

One :class:`Pipeline` is built from a YAML config and the chosen models, then called per frame:
``pipeline.localize(rgb, depth, intrinsics, frame=...)`` returns a :class:`LocalizationResult`,
an estimate in the camera frame (OpenCV optical, metres) or "no stair" with the reason, and the
time each stage took.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from stairloc import __version__
from stairloc.inference.common.errors import InputError, ModelFormatError
from stairloc.inference.config import LinesConfig, PipelineConfig, load_config
from stairloc.inference.detector import YoloOnnxDetector
from stairloc.inference.frames import check_frame, check_roi
from stairloc.inference.geometry.brink import BrinkProposal, confirms, propose_brink_roi
from stairloc.inference.geometry.brink_edge import measure_brink_edge
from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.geometry.depth import DepthSamplingConfig, valid_depth_mask
from stairloc.inference.geometry.gravity import (
    GroundFrame,
    assumed_ground_frame,
    ground_frame_from_gravity,
)
from stairloc.inference.geometry.noise import DepthNoise, measure_depth_noise
from stairloc.inference.geometry.parallel import merge_collinear, select_parallel
from stairloc.inference.geometry.rise_proposal import RiseProposal, propose_rise_roi
from stairloc.inference.geometry.rise_proposal import confirms as confirms_rise
from stairloc.inference.geometry.scene_gravity import estimate_scene_gravity
from stairloc.inference.geometry.stair import (
    GeometryResult,
    SegmentLineMemo,
    StairEstimate,
    estimate_brink,
    estimate_stair,
)
from stairloc.inference.lines.base import (
    LineDetector,
    Segments,
    SplitLineDetector,
    crop_roi,
    detect_in_roi,
)
from stairloc.inference.lines.depth_edges import DepthEdgeDetector
from stairloc.inference.lines.lsd import LSDLineDetector
from stairloc.inference.lines.mlsd import MLSDOnnxLineDetector

if TYPE_CHECKING:
    from stairloc.inference.bundle import Bundle

log = logging.getLogger(__name__)

#: Classes whose names say which way a staircase goes (as stairs-rf's stair_down / stair_up do).
_DIRECTION_WORDS = {"up": "up", "down": "down", "ascend": "up", "descend": "down"}


def make_line_detector(spec: str, config: PipelineConfig,
                       threads: int | None = None) -> LineDetector:
    """'lsd' -> OpenCV's LSD; a path to an ``.onnx`` file -> an M-LSD onnxruntime session."""
    if spec == "lsd":
        return LSDLineDetector(config.lines.min_length_px)
    if spec.lower().endswith(".onnx") or Path(spec).is_file():
        return MLSDOnnxLineDetector(spec, config.lines.mlsd, threads)
    raise ModelFormatError(f"expected 'lsd' or the path of an M-LSD .onnx model, got {spec!r}",
                           "lines")


def box_to_roi(xyxy, margin: float, width: int, height: int
               ) -> tuple[int, int, int, int] | None:
    """A box [x0, y0, x1, y1] (pixels) widened by ``margin`` of its size on each side, rounded
    outwards and clipped to the image: an ROI (x1, y1 exclusive), or None if empty."""
    x0, y0, x1, y1 = (float(v) for v in xyxy)
    mx, my = margin * (x1 - x0), margin * (y1 - y0)
    roi = (max(0, math.floor(x0 - mx)), max(0, math.floor(y0 - my)),
           min(width, math.ceil(x1 + mx)), min(height, math.ceil(y1 + my)))
    return roi if roi[2] > roi[0] and roi[3] > roi[1] else None


def chosen_bundle(bundle: str | Path | None, detector: str | Path | None = None,
                  lines: str | None = None) -> str | Path | None:
    """The bundle an inference command runs: ``bundle`` if given (``'default'``: the packaged
    one); none when a detector model file is named (the named files run); else the packaged
    default bundle (None in a checkout without one: ``make models``), whose line model a
    given ``lines`` replaces and whose detector ``detector='none'`` leaves out."""
    from stairloc.inference.bundle import default_bundle

    if bundle:
        return resolve_bundle_name(bundle)
    if detector and str(detector) != NO_DETECTOR:
        return None
    return default_bundle()


#: ``detector`` value that runs no detector (the line model over the whole image).
NO_DETECTOR = "none"
#: ``bundle`` value that names the packaged default bundle.
DEFAULT_BUNDLE_NAME = "default"


def resolve_bundle_name(bundle: str | Path) -> str | Path:
    """``'default'`` -> the packaged default bundle's folder (InputError in an install without
    one); any other value as it is."""
    from stairloc.inference.bundle import default_bundle

    if str(bundle) != DEFAULT_BUNDLE_NAME:
        return bundle
    found = default_bundle()
    if found is None:
        raise InputError("bundle 'default': this install has no default bundle (make models "
                         "builds one)")
    return found


def merge_segments(segments: Segments, cfg: LinesConfig) -> Segments:
    """Join collinear pieces (score: the best piece's), then drop segments that are too short."""
    if cfg.merge and len(segments) > 1:
        merged, label = merge_collinear(segments.xyxy, cfg.merge_angle_deg, cfg.merge_distance_px,
                                        cfg.merge_gap_px)
        scores = np.zeros(len(merged), np.float32)
        np.maximum.at(scores, label, segments.scores)
        segments = Segments(merged.astype(np.float32), scores)
    return segments.subset(segments.lengths >= cfg.min_length_px)


@dataclass(kw_only=True)
class LocalizationResult:
    """What one frame gave. Points in the camera frame (OpenCV optical), metres; degrees."""

    detected: bool
    reason: str | None
    roi: tuple[int, int, int, int] | None
    line_backend: str
    estimate: StairEstimate | None
    segments: Segments
    kept: np.ndarray                # indices into segments: the nosings used
    parallel: np.ndarray            # bool mask over segments: the parallel consensus
    timings_ms: dict[str, float]
    detection: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: Of the detector and lines times, how much was inside onnxruntime (ms).
    net_ms: dict[str, float] = field(default_factory=dict)
    #: The ground frame the geometry used (gravity, its source and std, camera height).
    frame: GroundFrame | None = None

    def to_json(self) -> dict[str, Any]:
        """The documented JSON record (``stairloc localize --json``); finite numbers or null."""
        e = self.estimate
        out: dict[str, Any] = {
            "detected": self.detected,
            "reason": self.reason,
            "frame": "camera (OpenCV optical: x right, y down, z forward), metres, degrees",
            "roi": list(self.roi) if self.roi is not None else None,
            "line_backend": self.line_backend,
            "position_m": e.position_m if e else None,
            "first_step_m": e.first_step_m if e else None,
            "yaw_deg": e.yaw_deg if e else None,
            "quaternion_xyzw": e.quaternion_xyzw if e else None,
            "camera_R_stair": e.rotation if e else None,
            "direction": e.direction if e else None,
            "direction_from_height": e.direction_from_height if e else None,
            "direction_from_trend": e.direction_from_trend if e else None,
            "height_m": e.height_m if e else None,
            "rise_m": e.rise_m if e else None,
            "run_m": e.run_m if e else None,
            "width_m": e.width_m if e else None,
            "n_steps": e.n_steps if e else None,
            "hidden_steps": e.hidden_steps if e else None,
            "evidence": e.kind if e else None,
            "std": ({**e.std, "gravity_deg": self.frame.std_deg if self.frame else None}
                    if e else None),
            "gravity_camera": self.frame.gravity.tolist() if self.frame else None,
            "gravity_source": self.frame.source if self.frame else None,
            "n_segments": {"kept": len(self.kept),
                           "rejected": int(len(self.segments) - len(self.kept))},
            "timings_ms": self.timings_ms,
        }
        if self.detection is not None:
            out["detection"] = self.detection   # with the class's direction_from_image
        out.update(self.extra)
        out["stairloc_version"] = __version__
        return _finite(out)


def _finite(obj: Any, ndigits: int = 6) -> Any:
    """Round floats for the record and turn anything non-finite into null."""
    if isinstance(obj, dict):
        return {k: _finite(v, ndigits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v, ndigits) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return round(v, ndigits) if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


@dataclass
class FrameWork:
    """One frame on its way through the stages (:meth:`Pipeline.prepare` -> ``detect_stage``
    -> ``lines_stage`` -> ``geometry_stage``). Pixels (u, v); depth in metres."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    #: Gravity and camera height: as given (or ``assumed``) until :meth:`Pipeline.resolve_gravity`
    #: has looked at the scene, then the one the geometry uses.
    frame: GroundFrame
    roi: tuple[int, int, int, int] | None
    roi_given: bool
    gravity_resolved: bool = False
    #: False where gravity is only camera +y assumed: no direction is reported from it.
    gravity_trusted: bool = True
    detection: dict[str, Any] | None = None
    segments: Segments = field(default_factory=Segments.empty)
    timings: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))
    #: Of the detector and lines times, how much was inside onnxruntime (ms).
    net_ms: dict[str, float] = field(default_factory=dict)
    #: A line backend that runs in parts: its input, the input's size (W, H) and offset
    #: (x0, y0) in image pixels, then its network output (until geometry_stage decodes it).
    lines_input: tuple[np.ndarray | None, tuple[int, int], tuple[int, int]] | None = None
    lines_raw: np.ndarray | None = None
    #: The depth brink proposal that gave the region, where the detector found nothing.
    brink: BrinkProposal | None = None
    #: The depth rise proposal that gave the region, where neither the detector nor the brink
    #: proposal found one.
    rise: RiseProposal | None = None
    #: A region carried over from earlier frames of a sequence, for a detector miss
    #: (:mod:`stairloc.inference.region_carry`).
    carried_roi: tuple[int, int, int, int] | None = None
    #: Segments the depth image added (before joining).
    depth_segments: int = 0
    #: How depth is read in this frame: the config's, with the noise this frame's depth shows
    #: (:meth:`Pipeline.frame_depth_config`); set by the geometry stage.
    depth_cfg: DepthSamplingConfig | None = None
    depth_noise: DepthNoise | None = None


#: The stages of :attr:`LocalizationResult.timings_ms` (ms); "total" is their sum.
STAGES = ("pre", "detector", "lines", "geometry")


def _share_inside(a: tuple[int, int, int, int], b: tuple[int, int, int, int] | None) -> float:
    """The share of region ``a``'s area (x0, y0, x1, y1, pixels) that lies inside ``b``."""
    if b is None:
        return 0.0
    w = max(0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0, min(a[3], b[3]) - max(a[1], b[1]))
    return w * h / max(1, (a[2] - a[0]) * (a[3] - a[1]))


def _band_around(brink: StairEstimate, intr: Intrinsics, margin: int,
                 roi: tuple[int, int, int, int]) -> tuple[tuple[int, int, int, int], int]:
    """The rows of ``roi`` (pixels) within ``margin`` of a brink's image segment (its nosing
    from end to end, camera frame, projected), over all of the region's columns (the lines
    pick which edge is measured, and depth may show it reaching past their ends), and the
    segment's own width plus the margins (pixels): the span its edge is expected to cover."""
    c, d = np.asarray(brink.first_step_m), np.asarray(brink.nosing_direction)
    ends = project(np.stack([c - 0.5 * brink.width_m * d, c + 0.5 * brink.width_m * d]), intr)
    if not np.all(np.isfinite(ends)):
        return roi, roi[2] - roi[0]
    y0 = np.floor(ends[:, 1].min()) - margin
    y1 = np.ceil(ends[:, 1].max()) + margin
    x0 = max(roi[0], np.floor(ends[:, 0].min()) - margin)
    x1 = min(roi[2], np.ceil(ends[:, 0].max()) + margin)
    return ((roi[0], int(max(roi[1], y0)), roi[2], int(min(roi[3], y1))),
            int(max(1, x1 - x0)))


def _stage_sum(timings: dict[str, float]) -> float:
    return sum(timings[k] for k in STAGES)


class Pipeline:
    """The cascade, configured once. Thread-compatible: one instance per thread, or its three
    stages each in a thread of their own (:mod:`stairloc.inference.stream`).

    Where the detector (and the depth proposals) find no region, ``detector.whole_image_on_miss``
    of the config runs the lines and the geometry on the whole image anyway.
    """

    def __init__(self, config: PipelineConfig | None = None, lines: LineDetector | None = None,
                 detector: YoloOnnxDetector | None = None, bundle: Bundle | None = None
                 ) -> None:
        self.config = config or PipelineConfig()
        self.lines = lines or LSDLineDetector(self.config.lines.min_length_px)
        self.detector = detector
        self.depth_edges = DepthEdgeDetector()
        self.bundle = bundle  # the verified bundle the models came from, if any
        # The line model runs in the lines stage and, for a second region, in the geometry
        # stage (:meth:`_retry_in_proposal`); a stream runs those in two threads.
        self._lines_lock = threading.Lock()

    @classmethod
    def from_files(cls, config: str | Path | None = None, lines: str | None = None,
                   detector: str | Path | None = None, threads: int | None = None) -> Pipeline:
        """What the CLI runs for these files (:meth:`open`): with no ``detector`` the default
        bundle's detector and config, ``lines`` and ``config`` in place of its own where given;
        ``detector`` an ONNX file (then ``config`` defaults to the packaged one) or 'none'."""
        return cls.open(detector=detector, lines=lines, config=config, threads=threads)

    @classmethod
    def _from_files(cls, config: str | Path | None = None, lines: str | None = None,
                    detector: str | Path | None = None, threads: int | None = None) -> Pipeline:
        """Exactly the named files: a config YAML (default: the packaged one), a line backend
        ('lsd' or an M-LSD ONNX path; default: the config's) and an optional detector ONNX."""
        cfg = load_config(config)
        line_det = make_line_detector(lines or cfg.lines.backend, cfg, threads)
        det = None
        if detector is not None:
            det = YoloOnnxDetector(detector, cfg.detector.conf_threshold,
                                   cfg.detector.iou_threshold, threads=threads)
        return cls(cfg, line_det, det)

    @classmethod
    def from_bundle(cls, root: str | Path, precision: str | None = None,
                    threads: int | None = None, config: str | Path | None = None,
                    lines: str | None = None) -> Pipeline:
        """Build from a verified bundle (:mod:`stairloc.inference.bundle`): its config, detector
        and line model for ``precision`` (default: the bundle's). ``lines`` replaces the
        bundle's line model; ``config`` the fields of the bundle's config that it names (the
        rest, its detector's confidence threshold among them, stay the bundle's)."""
        from stairloc.inference.bundle import check_model_kind, load_bundle

        bundle = load_bundle(root, precision)
        cfg = load_config(bundle.config)
        if config is not None:
            cfg = load_config(config, base=cfg)
        line_det = make_line_detector(lines or bundle.lines, cfg, threads)
        if lines is None and bundle.lines != "lsd":
            check_model_kind(line_det.session, "lines", Path(bundle.lines))
            line_det.name = f"mlsd-onnx-{bundle.precision}"
        det = None
        if bundle.detector is not None:
            det = YoloOnnxDetector(bundle.detector, cfg.detector.conf_threshold,
                                   cfg.detector.iou_threshold, threads=threads)
            check_model_kind(det.session, "detector", bundle.detector)
        return cls(cfg, line_det, det, bundle)

    @classmethod
    def open(cls, bundle: str | Path | None = None, detector: str | Path | None = None,
             lines: str | None = None, config: str | Path | None = None,
             precision: str | None = None, threads: int | None = None) -> Pipeline:
        """The pipeline an inference command runs (:func:`chosen_bundle`): ``bundle`` if given
        (``'default'``: the packaged one); else the given ``detector`` file with the given
        ``lines`` / ``config``; else the packaged default bundle
        (:func:`stairloc.inference.bundle.default_bundle`) with ``lines`` / ``config`` in place
        of its own where given, so that every command agrees on what runs by default and
        ``lines`` changes the lines only. ``detector='none'``: no detector (lines over the
        whole image)."""
        no_detector = detector is not None and str(detector) == NO_DETECTOR
        if bundle and detector and not no_detector:
            raise InputError("a bundle and a detector model both give the detector: give one")
        bundle = chosen_bundle(bundle, detector, lines)
        if bundle:
            pipeline = cls.from_bundle(bundle, precision, threads, config, lines)
            if no_detector:
                pipeline.detector = None
            return pipeline
        return cls._from_files(config, lines, None if no_detector else detector, threads)

    def models_record(self) -> dict[str, Any]:
        """Which models ran, for a result's ``models`` field: the line backend's name, the
        detector file, and the bundle folder, its manifest digest (which names every file's
        hash, so a record says which models ran wherever the folder was) and the precision
        where one was used."""
        out: dict[str, Any] = {"lines": self.lines.name,
                               "detector": str(self.detector.path) if self.detector else None}
        if self.bundle is not None:
            from stairloc.inference.bundle import DIGEST_FIELD

            out.update(bundle=str(self.bundle.root),
                       bundle_sha256=self.bundle.manifest.get(DIGEST_FIELD),
                       precision=self.bundle.precision)
        return out

    def _detect_roi(self, rgb: np.ndarray) -> tuple[tuple[int, int, int, int] | None,
                                                   dict[str, Any] | None]:
        dets = self.detector.detect(rgb)
        if len(dets) == 0:
            return None, None
        best = int(np.argmax(dets.conf))
        h, w = rgb.shape[:2]
        roi = box_to_roi(dets.xyxy[best], self.config.detector.roi_margin, w, h)
        name = self.detector.names[int(dets.cls[best])]
        info: dict[str, Any] = {"box_xyxy": [float(v) for v in dets.xyxy[best]],
                                "conf": float(dets.conf[best]), "class": name}
        for word, direction in _DIRECTION_WORDS.items():
            if word in name.lower():
                info["direction_from_image"] = direction
        return roi, info

    def localize(self, rgb: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                 frame: GroundFrame | None = None,
                 roi: tuple[int, int, int, int] | None = None,
                 carried_roi: tuple[int, int, int, int] | None = None) -> LocalizationResult:
        """Localize the staircase in one aligned RGB-D frame.

        Args:
            rgb: (H, W, 3) uint8, RGB order.
            depth: (H, W) float z-depth in metres, aligned to ``rgb``; holes 0 or NaN.
            intrinsics: of the RGB (= depth) image.
            frame: gravity and camera height; default gravity along camera +y, height unknown.
            roi: (x0, y0, x1, y1) pixels, x1/y1 exclusive; overrides the detector.
            carried_roi: a region from earlier frames of a sequence
                (:class:`~stairloc.inference.region_carry.RegionCarry`), used where neither
                the detector nor the depth brink proposal gives a region.
        """
        work = self.detect_stage(self.prepare(rgb, depth, intrinsics, frame, roi, carried_roi))
        return self.geometry_stage(self.lines_stage(work))

    # The three stages of one frame, in order. stairloc.inference.stream runs them in separate
    # threads so that consecutive frames overlap; localize() runs them one after the other.

    def prepare(self, rgb: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                frame: GroundFrame | None = None,
                roi: tuple[int, int, int, int] | None = None,
                carried_roi: tuple[int, int, int, int] | None = None) -> FrameWork:
        """Check the inputs (see :meth:`localize`), including that some depth is valid."""
        t_start = time.perf_counter()
        check_frame(rgb, depth, intrinsics)
        h, w = depth.shape
        if roi is not None:
            roi = check_roi(tuple(int(v) for v in roi), w, h)
        if carried_roi is not None:
            carried_roi = check_roi(tuple(int(v) for v in carried_roi), w, h)
        if not self._any_valid_depth(depth):
            raise InputError("depth: no pixel has a valid depth in "
                             f"[{self.config.depth.min_range_m}, {self.config.depth.max_range_m}]"
                             " m (check --depth-scale and that depth is aligned to colour)")
        work = FrameWork(rgb, depth, intrinsics, frame or assumed_ground_frame(), roi,
                         roi is not None or self.detector is None, carried_roi=carried_roi)
        work.timings["pre"] = (time.perf_counter() - t_start) * 1e3
        return work

    def resolve_gravity(self, work: FrameWork) -> None:
        """Settle the frame's gravity (:meth:`_gravity`), once. It runs where it is first needed:
        in the detector stage when the brink proposal needs it, else at the start of the
        geometry stage. (In a stream the detector's thread mostly waits on onnxruntime; numpy
        work there competes with the geometry thread for the GIL and took 6x as long.)"""
        if not work.gravity_resolved:
            work.frame, work.gravity_trusted = self._gravity(work.depth, work.intrinsics,
                                                             work.frame)
            work.gravity_resolved = True

    def _gravity(self, depth: np.ndarray, intr: Intrinsics, frame: GroundFrame
                 ) -> tuple[GroundFrame, bool]:
        """The frame to use and whether its gravity can be trusted for direction. Nothing given
        (``assumed``): gravity from the scene's planes where it is trusted, else camera +y,
        untrusted. Given: kept, with a warning where a trusted scene estimate is far from it."""
        cfg = self.config.gravity
        if not cfg.from_scene or (frame.source != "assumed" and not cfg.check_given):
            return frame, True
        scene = estimate_scene_gravity(depth, intr, cfg, self.config.depth.min_range_m,
                                       self.config.depth.max_range_m)
        trusted = scene is not None and scene.trusted(cfg.max_std_deg)
        if frame.source != "assumed":
            if trusted:
                cos = float(np.clip(scene.gravity @ frame.gravity, -1.0, 1.0))
                angle = math.degrees(math.acos(cos))
                if angle > cfg.disagree_warn_deg:
                    log.warning("gravity (%s) is %.0f deg from the scene's (std %.1f deg): kept "
                                "as given; check the sensor's orientation", frame.source, angle,
                                scene.std_deg)
            return frame, True
        if trusted:
            return ground_frame_from_gravity(scene.gravity, frame.camera_height_m, "scene",
                                             scene.std_deg), True
        log.warning("gravity: none given and none the scene's planes can be trusted for; camera "
                    "+y assumed and no direction reported (give a gravity, an IMU orientation "
                    "or the camera's extrinsics; stairloc localize: --gravity, --imu or "
                    "--extrinsics)")
        return frame, False

    def detect_stage(self, work: FrameWork) -> FrameWork:
        """The detector's region of interest, unless one was given (or there is no detector)."""
        if not work.roi_given:
            t = time.perf_counter()
            work.roi, work.detection = self._detect_roi(work.rgb)
            if work.roi is None:
                self._depth_proposal(work)
            if work.roi is None and work.carried_roi is not None:
                work.roi, work.detection = work.carried_roi, {"source": "carried"}
            if work.roi is None and self.config.detector.whole_image_on_miss:
                h, w = work.depth.shape
                work.roi, work.detection = (0, 0, w, h), {"source": "whole-image"}
            work.timings["detector"] = (time.perf_counter() - t) * 1e3
            work.net_ms["detector"] = self.detector.last_net_ms if self.detector else 0.0
        return work

    def _depth_proposal(self, work: FrameWork) -> bool:
        """Where the detector gives no region (or one the geometry refuted): a descending
        flight's brink, else an ascending flight's treads, from depth; the region, its
        ``detection`` and the proposal (for the confirmation) set in ``work``. Whether one
        was found."""
        cfg = self.config
        if not (cfg.brink.enabled or cfg.rise.enabled):
            return False
        self.resolve_gravity(work)
        if cfg.brink.enabled:
            work.brink = propose_brink_roi(work.depth, work.intrinsics, work.frame, cfg.brink,
                                           cfg.depth.min_range_m, cfg.depth.max_range_m,
                                           cfg.geometry.brink_drop_min_m)
            if work.brink is not None:
                work.roi, work.detection = work.brink.roi, work.brink.as_dict()
                return True
        if cfg.rise.enabled:
            work.rise = propose_rise_roi(work.depth, work.intrinsics, work.frame, cfg.rise,
                                         cfg.geometry.rise_range_m, cfg.geometry.run_range_m,
                                         cfg.brink.floor_tolerance_m, cfg.depth.min_range_m,
                                         cfg.depth.max_range_m)
            if work.rise is not None:
                work.roi, work.detection = work.rise.roi, work.rise.as_dict()
                return True
        return False

    def _retry_in_proposal(self, work: FrameWork, result: LocalizationResult
                           ) -> LocalizationResult:
        """Where the detector's box gave no staircase: the depth proposal's region, if it is
        another one (less than half of it inside the box), through the lines and the geometry
        again; its result if it finds a staircase there, else ``result``. The detector gives
        boxes on clutter while the flight is elsewhere in view (a brink beyond a bush)."""
        retry = FrameWork(work.rgb, work.depth, work.intrinsics, work.frame, None, False,
                          gravity_resolved=True, gravity_trusted=work.gravity_trusted)
        t = time.perf_counter()
        found = self._depth_proposal(retry)
        retry.timings["detector"] = (time.perf_counter() - t) * 1e3
        if not found or _share_inside(retry.roi, work.roi) >= 0.5:
            result.timings_ms["detector"] += retry.timings["detector"]
            result.timings_ms["total"] = _stage_sum(result.timings_ms)
            return result
        retry.detection = {**retry.detection, "detector": work.detection}
        second = self.geometry_stage(self.lines_stage(retry))
        kept, other = (second, result) if second.detected else (result, second)
        # The time of both passes (and of both passes' networks) is the frame's.
        for into, add in ((kept.timings_ms, other.timings_ms), (kept.net_ms, other.net_ms)):
            for stage, ms in add.items():
                if stage != "total":
                    into[stage] = into.get(stage, 0.0) + ms
        kept.timings_ms["total"] = _stage_sum(kept.timings_ms)
        return kept

    def _split_lines(self) -> bool:
        """Whether the line backend runs in parts (input, network, decoding: M-LSD)."""
        return isinstance(self.lines, SplitLineDetector)

    def lines_input(self, work: FrameWork) -> FrameWork:
        """The line model's input (crop, resize, normalise) for a backend that runs in parts;
        done by :meth:`lines_stage` if not before. A stream does it in the detector's thread,
        so that the line model's thread, the slowest, runs the network only."""
        if ((work.roi_given or work.roi is not None) and work.lines_input is None
                and self._split_lines()):
            t = time.perf_counter()
            crop, offset = crop_roi(work.rgb, work.roi)
            x, size = self.lines.prepare(crop)
            work.lines_input = (x, size, offset)
            work.timings["lines"] += (time.perf_counter() - t) * 1e3
        return work

    def lines_stage(self, work: FrameWork) -> FrameWork:
        """Line segments inside the region of interest (none if the detector found nothing);
        for a backend that runs in parts, its network output (decoded by
        :meth:`geometry_stage`)."""
        if not (work.roi_given or work.roi is not None):
            return work
        if self._split_lines():
            x = self.lines_input(work).lines_input[0]
            t = time.perf_counter()
            with self._lines_lock:
                work.lines_raw = None if x is None else self.lines.raw(x)
            net = (time.perf_counter() - t) * 1e3
            work.timings["lines"] += net
            work.net_ms["lines"] = net
            return work
        t = time.perf_counter()
        with self._lines_lock:
            work.segments = detect_in_roi(self.lines, work.rgb, work.roi)
            work.net_ms["lines"] = self.lines.last_net_ms
        work.timings["lines"] = (time.perf_counter() - t) * 1e3
        return work

    def _lines_output(self, work: FrameWork) -> None:
        """Decode a split backend's network output into segments in image pixels."""
        if work.lines_input is None:
            return
        t = time.perf_counter()
        _, size, (x0, y0) = work.lines_input
        raw, work.lines_input, work.lines_raw = work.lines_raw, None, None
        work.segments = (Segments.empty() if raw is None
                         else self.lines.decode(raw, size).shifted(x0, y0))
        work.timings["lines"] += (time.perf_counter() - t) * 1e3

    def geometry_stage(self, work: FrameWork) -> LocalizationResult:
        """Collinear pieces merged, the parallel majority, depth and the stair estimate; the
        frame's result."""
        self._lines_output(work)
        timings = work.timings
        t = time.perf_counter()  # the geometry stage's time includes the gravity's
        self.resolve_gravity(work)
        if not work.roi_given and work.roi is None:
            timings["geometry"] = (time.perf_counter() - t) * 1e3
            timings["total"] = _stage_sum(timings)
            return LocalizationResult(
                detected=False, reason="the detector found no staircase", roi=None,
                line_backend=self.lines.name, estimate=None, segments=Segments.empty(),
                kept=np.zeros(0, int), parallel=np.zeros(0, bool), timings_ms=timings,
                detection=work.detection, net_ms=work.net_ms, frame=work.frame)
        # Depth's segments only inside a region (the detector's box, the brink proposal's, or
        # the one given): over a whole image, stacked boxes and shelves make steps in depth too.
        mode = self.config.lines.depth_edges.mode if work.roi is not None else "never"
        work.depth_cfg, work.depth_noise = self.frame_depth_config(work.depth, work.roi)
        image_segments = work.segments
        work.segments = merge_segments(
            self._with_depth_edges(work, image_segments) if mode == "always" else image_segments,
            self.config.lines)
        memo: SegmentLineMemo = {}
        estimate, reason, kept, parallel, counts = self._geometry(
            work.segments, work.depth, work.intrinsics, work.frame, work.roi, work.depth_cfg,
            memo)
        if estimate is None and mode == "fallback":
            # The image's lines gave no staircase: try again with the depth image's beside them.
            more = self._with_depth_edges(work, image_segments)
            if work.depth_segments:
                work.segments = merge_segments(more, self.config.lines)
                estimate, reason, kept, parallel, counts = self._geometry(
                    work.segments, work.depth, work.intrinsics, work.frame, work.roi,
                    work.depth_cfg, memo)
        if (self.config.brink.edge_from_depth and work.roi is not None
                and (estimate is None or estimate.kind == "brink")):
            # No step model: a lone brink, measured along its whole edge in depth; one the
            # image lines gave counts only where depth shows its edge and the drop beyond.
            edge = self._brink_edge(work, estimate)
            if edge.estimate is not None or estimate is not None:
                estimate, kept = edge.estimate, edge.kept_segments
                reason = edge.reason
                counts = {**counts, **edge.counts}
        if estimate is not None and not work.gravity_trusted:
            estimate = dataclasses.replace(estimate, direction="ambiguous",
                                           direction_from_height=None, direction_from_trend=None)
        if work.brink is not None and estimate is not None and not (
                estimate.direction == "down" and confirms(
                    work.brink, estimate.first_step_m, estimate.nosing_direction,
                    work.intrinsics, self.config.brink)):
            estimate = None
            reason = ("the detector found no staircase, and the floor edge that depth shows "
                      "was not confirmed as a descending flight's brink")
        if work.rise is not None and estimate is not None and not confirms_rise(
                work.rise, estimate.direction, estimate.rise_m, np.asarray(estimate.first_step_m),
                work.intrinsics, self.config.rise):
            estimate = None
            reason = ("the detector found no staircase, and the steps that depth shows were "
                      "not confirmed as an ascending flight")
        if estimate is None and work.detection == {"source": "whole-image"}:
            reason = f"the detector found no staircase; over the whole image: {reason}"
        timings["geometry"] = (time.perf_counter() - t) * 1e3
        timings["total"] = _stage_sum(timings)
        result = LocalizationResult(
            detected=estimate is not None, reason=reason, roi=work.roi,
            line_backend=self.lines.name, estimate=estimate, segments=work.segments, kept=kept,
            parallel=parallel, timings_ms=timings, detection=work.detection,
            extra={"diagnostics": {"segments": len(work.segments),
                                   "depth_segments": work.depth_segments,
                                   "noise_z2": work.depth_cfg.noise_z2,
                                   "noise_z2_measured": (work.depth_noise.noise_z2
                                                         if work.depth_noise else None),
                                   **counts}},
            net_ms=work.net_ms, frame=work.frame)
        # Only a detector's box (it has a confidence) is retried; the second look's region is
        # a proposal's, so there is no third.
        if (estimate is None and self.config.detector.propose_on_refusal
                and work.detection is not None and "conf" in work.detection):
            return self._retry_in_proposal(work, result)
        return result

    def _brink_edge(self, work: FrameWork, from_lines: StairEstimate | None) -> GeometryResult:
        """A lone brink from the floor edge that depth shows, or None and the reason
        (:mod:`stairloc.inference.geometry.brink_edge`): along the brink the image lines gave
        (``from_lines``), where depth shows it there; else the nearest one in the frame's
        region."""
        cfg = self.config
        regions: list[tuple[tuple[int, int, int, int], int | None]] = [(work.roi, None)]
        if from_lines is not None:
            band, span = _band_around(from_lines, work.intrinsics, cfg.brink.margin_px,
                                      work.roi)
            if band != work.roi:                  # else the region would be measured twice
                regions.insert(0, (band, span))
        gray = cv2.cvtColor(work.rgb, cv2.COLOR_RGB2GRAY)
        for roi, span in regions:
            edge = measure_brink_edge(work.depth, work.intrinsics, work.frame, roi, cfg.brink,
                                      cfg.geometry.brink_drop_min_m, cfg.depth.min_range_m,
                                      cfg.depth.max_range_m, work.segments.xyxy, gray, span)
            if edge is not None:
                return estimate_brink(edge, work.depth, work.intrinsics, work.frame,
                                      cfg.geometry, work.depth_cfg)
        if from_lines is not None:
            return GeometryResult(None, "only a brink in the image lines, and depth shows no "
                                        "floor edge with a drop seen beyond it there")
        return GeometryResult(None, "no floor edge with a drop behind it in the region")

    def _with_depth_edges(self, work: FrameWork, segments: Segments) -> Segments:
        """``segments`` (the line model's) and those of the depth image's level surfaces in the
        frame's region (:mod:`stairloc.inference.lines.depth_edges`); their count in
        ``work.depth_segments``."""
        lines_cfg, depth_cfg = self.config.lines, self.config.depth
        found = self.depth_edges.detect(work.depth, work.intrinsics, work.frame.gravity,
                                        work.roi, lines_cfg.depth_edges, lines_cfg.min_length_px,
                                        depth_cfg.min_range_m, depth_cfg.max_range_m)
        work.depth_segments = len(found)
        if not len(found):
            return segments
        return Segments(np.concatenate([segments.xyxy, found.xyxy]),
                        np.concatenate([segments.scores, found.scores]))

    def _any_valid_depth(self, depth: np.ndarray) -> bool:
        """Whether any depth (metres) is in the configured range: a sparse look first, the
        whole array only when the sparse one finds nothing."""
        lo, hi = self.config.depth.min_range_m, self.config.depth.max_range_m
        return bool(valid_depth_mask(depth[::4, ::4], lo, hi).any()
                    or valid_depth_mask(depth, lo, hi).any())

    def frame_depth_config(self, depth: np.ndarray, roi: tuple[int, int, int, int] | None
                           ) -> tuple[DepthSamplingConfig, DepthNoise | None]:
        """The depth config for this frame and the noise measured in its region (None where
        not measured): with ``depth.noise_from_frame``, ``noise_z2`` raised to what the frame's
        flat surfaces show (:func:`~stairloc.inference.geometry.noise.measure_depth_noise`),
        never below the configured value."""
        cfg = self.config.depth
        if not cfg.noise_from_frame:
            return cfg, None
        noise = measure_depth_noise(depth, roi, cfg.min_range_m, cfg.max_range_m)
        if noise is None or noise.noise_z2 <= cfg.noise_z2:
            return cfg, noise
        return dataclasses.replace(cfg, noise_z2=noise.noise_z2), noise

    def _geometry(self, segments: Segments, depth: np.ndarray, intr: Intrinsics,
                  frame: GroundFrame, roi: tuple[int, int, int, int] | None,
                  depth_cfg: DepthSamplingConfig, memo: SegmentLineMemo | None = None
                  ) -> tuple[StairEstimate | None, str | None, np.ndarray, np.ndarray,
                             dict[str, int]]:
        n = len(segments)
        parallel = np.zeros(n, dtype=bool)
        none = np.zeros(0, dtype=int)
        if roi is not None and not self._any_valid_depth(depth[roi[1]:roi[3], roi[0]:roi[2]]):
            return None, "no valid depth inside the region of interest", none, parallel, {}
        if n == 0:
            return None, "no line segments found", none, parallel, {}
        pc = self.config.parallel
        remaining = np.arange(n)
        first_reason, first_counts = None, {}
        for attempt in range(pc.max_hypotheses):
            if len(remaining) == 0:
                break
            mask = select_parallel(segments.xyxy[remaining], pc.method, pc.tolerance_deg,
                                   pc.iterations, pc.seed + attempt)
            if not mask.any():
                break
            chosen = remaining[mask]
            result = estimate_stair(segments.xyxy[chosen], depth, intr, frame,
                                    self.config.geometry, depth_cfg, memo)
            if result.estimate is not None:
                parallel[chosen] = True
                return (result.estimate, None, chosen[result.kept_segments], parallel,
                        result.counts)
            if attempt == 0:
                parallel[chosen] = True
                first_reason, first_counts = result.reason, result.counts
            remaining = remaining[~mask]
        return None, first_reason or "no parallel segments", none, parallel, first_counts
