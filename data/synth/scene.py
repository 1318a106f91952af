"""Scene configurations (YAML) and the random scenes drawn from them.

A config gives ranges (``[low, high]``), choices (lists) and probabilities; :func:`sample_scene`
draws one :class:`Scene` per seed: the staircase, its surroundings (side walls, railings, floor or
ground, walls and ceiling indoors), distractors (boxes, posts, a person-sized occluder, foliage
outdoors), materials, lighting, camera pose and sensor effects. World frame W: x right, y forward,
z up, metres, the camera's floor at z = 0, the camera above (x_m, 0).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stairloc.data.synth.lookalikes import lookalike_groups
from stairloc.data.synth.raycast import Box, BoxGroup, all_boxes, box_corners
from stairloc.data.synth.staircase import StairSpec
from stairloc.data.synth.textures import MATERIALS
from stairloc.inference.common.dataclass_config import build_config
from stairloc.inference.common.errors import ConfigError
from stairloc.inference.common.yamlfile import read_yaml_mapping
from stairloc.inference.geometry.camera import Intrinsics

Range = tuple[float, float]


SENSOR_MODELS = ("analytic", "stereo")


@dataclass(frozen=True)
class SensorConfig:
    """A D455-like depth camera and colour-camera effects. ``model``: ``analytic`` perturbs the
    exact depth (:mod:`stairloc.data.synth.sensor`); ``stereo`` matches two rendered IR views
    with the emitter's dots (:mod:`stairloc.data.synth.stereo`; the ``rgb_offset_m``,
    ``emitter_*``, ``ir_noise`` and ``stereo_raw_subpixel`` fields are its, and it scales its
    matcher's sub-pixel error to ``disparity_noise_px``, the analytic model's noise)."""

    model: str = "analytic"
    baseline_m: float = 0.095
    disparity_noise_px: float = 0.08
    max_range_m: float = 8.0
    min_range_m: float = 0.3
    dark_hole_albedo: float = 0.06       # radiance below this: depth holes likely
    grazing_cos: float = 0.1             # |cos(view, normal)| below this: holes, likelier the lower
    hole_probability: float = 0.7
    flying_pixel_probability: float = 0.5
    blur_sigma_px: Range = (0.0, 1.0)
    noise_sigma: Range = (0.005, 0.02)
    vignetting: Range = (0.0, 0.35)
    rgb_offset_m: float = 0.015          # colour camera to the right of the left IR imager
    ir_hfov_deg: float = 87.0            # the IR imagers' horizontal field (D4xx: 87)
    emitter_dot_spacing_px: float = 6.0  # one projected dot per spacing² pixels on average
    emitter_power: float = 2.0           # dot irradiance at 1 m, relative to ambient light 1
    ir_noise: float = 0.01               # IR read noise, fraction of full scale
    #: stereo: true keeps the matcher's own sub-pixel error (0.22-0.27 px) on surfaces; false
    #: scales it to disparity_noise_px (stereo.calibrate_subpixel)
    stereo_raw_subpixel: bool = False


@dataclass(frozen=True)
class SynthConfig:
    """What to draw. Ranges are [low, high]; probabilities in [0, 1]; metres and degrees."""

    scene: str = "indoor"                       # 'indoor' (walls, ceiling) or 'outdoor'
    direction: tuple[str, ...] = ("up", "down")
    stairs_probability: float = 1.0             # below 1: some scenes have no staircase
    rise_m: Range = (0.13, 0.20)
    run_m: Range = (0.23, 0.35)
    width_m: Range = (0.8, 3.0)
    steps: tuple[int, int] = (3, 15)
    lip_probability: float = 0.4
    lip_m: Range = (0.01, 0.03)
    #: Share of flights built with open risers (tread slabs on stringers; see StairSpec).
    open_risers_probability: float = 0.0
    landing_m: Range = (0.8, 2.0)
    distance_m: Range = (1.0, 5.0)              # first nosing's distance along camera z
    lateral_m: Range = (-1.0, 1.0)              # staircase centre along camera x
    yaw_deg: Range = (-25.0, 25.0)              # staircase yaw relative to the camera
    side_walls_probability: float = 0.6
    railing_probability: float = 0.5
    boxes: tuple[int, int] = (0, 2)
    posts: tuple[int, int] = (0, 2)
    person_probability: float = 0.15
    foliage: tuple[int, int] = (0, 0)           # clumps of leaves
    stair_materials: tuple[str, ...] = ("concrete", "wood", "stone", "carpet", "metal")
    floor_materials: tuple[str, ...] = ("tiles", "concrete", "wood")
    wall_materials: tuple[str, ...] = ("plaster", "concrete")
    dirt: Range = (0.0, 0.8)
    sun_probability: float = 0.5
    sun_elevation_deg: Range = (25.0, 70.0)
    ambient: Range = (0.25, 0.55)
    exposure: Range = (0.5, 1.8)
    camera_height_m: float = 0.7
    pitch_deg: Range = (0.0, 15.0)
    roll_deg: Range = (-3.0, 3.0)
    intrinsics: dict = field(default_factory=lambda: {
        "fx": 382.0, "fy": 382.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480},
        metadata={"extra_keys": ("dist",)})
    sensor: SensorConfig = field(default_factory=SensorConfig)

    @property
    def camera_intrinsics(self) -> Intrinsics:
        from stairloc.inference.frames import intrinsics_from_dict

        return intrinsics_from_dict(self.intrinsics, "intrinsics")


@dataclass(frozen=True)
class Light:
    sun_dir_w: np.ndarray | None       # unit vector towards the sun, or None (ambient only)
    sun: float
    ambient: float
    exposure: float


#: RealSense D455 colour stream at 640x480 (typical factory calibration).
D455_640x480 = Intrinsics(fx=382.0, fy=382.0, cx=320.0, cy=240.0, width=640, height=480)


@dataclass(frozen=True)
class Camera:
    """A camera above (x_m, 0) at ``height_m``, looking along +y, then yawed (left positive),
    pitched down and rolled. Metres and degrees."""

    height_m: float = 0.7
    pitch_down_deg: float = 0.0
    roll_deg: float = 0.0
    yaw_deg: float = 0.0
    x_m: float = 0.0
    intrinsics: Intrinsics = D455_640x480

    @property
    def world_R_camera(self) -> np.ndarray:
        from stairloc.data.synth.raycast import level_camera_rotation

        return level_camera_rotation(math.radians(self.yaw_deg),
                                     math.radians(self.pitch_down_deg),
                                     math.radians(self.roll_deg))

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, 0.0, self.height_m])

    @property
    def gravity_camera(self) -> np.ndarray:
        return self.world_R_camera.T @ np.array([0.0, 0.0, -1.0])

    def to_camera(self, points_w: np.ndarray) -> np.ndarray:
        return (np.asarray(points_w) - self.position) @ self.world_R_camera


@dataclass(frozen=True)
class Scene:
    """One drawn scene: geometry, looks, camera and sensor. ``stair`` is None for no stairs."""

    stair: StairSpec | None
    groups: tuple[BoxGroup, ...]
    floor_plane: bool                    # an infinite floor z = 0 (up flights and no-stair)
    floor_surface: str
    light: Light
    camera: Camera
    sensor: SensorConfig
    dirt: float
    seed: int
    blur_sigma_px: float
    noise_sigma: float
    vignetting: float
    kind: str                            # 'indoor' or 'outdoor'
    lookalike: str | None = None         # a stair-free look-alike's kind (lookalikes.py)

    def describe(self) -> dict[str, Any]:
        """A JSON-ready summary of what was drawn."""
        s = self.stair
        return {
            "kind": self.kind,
            "stair": None if s is None else {
                "direction": s.direction, "rise_m": s.rise, "run_m": s.run, "width_m": s.width,
                "n_steps": s.n_steps, "lip_m": s.lip, "landing_m": s.landing,
                "open_risers": s.open_risers,
                "origin_xy_m": list(s.origin_xy), "yaw_deg": math.degrees(s.yaw_rad),
                "tread": s.tread_surface, "riser": s.riser_surface},
            "lookalike": self.lookalike,
            "n_boxes": sum(len(g.boxes) for g in self.groups),
            "light": {"sun": self.light.sun_dir_w is not None, "ambient": self.light.ambient,
                      "exposure": self.light.exposure},
            "dirt": self.dirt,
        }


# --------------------------------------------------------------------------------- config


def config_from_dict(data: dict[str, Any], source: str = "config") -> SynthConfig:
    """Validate a parsed YAML mapping into a :class:`SynthConfig`; errors name the field
    (the shared loader, :func:`~stairloc.inference.common.dataclass_config.build_config`, then
    the scene's own checks of ranges, names and intrinsics)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of synth fields")
    try:
        cfg = build_config(SynthConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    _validate(cfg, source)
    return cfg


def _validate(cfg: SynthConfig, source: str) -> None:
    def bad(name: str, why: str) -> ConfigError:
        return ConfigError(f"{source}: {name}: {why}")

    if cfg.scene not in ("indoor", "outdoor"):
        raise bad("scene", f"expected 'indoor' or 'outdoor', got {cfg.scene!r}")
    for d in cfg.direction:
        if d not in ("up", "down"):
            raise bad("direction", f"expected 'up' and/or 'down', got {d!r}")
    for name in ("rise_m", "run_m", "width_m", "landing_m", "distance_m", "lip_m", "exposure",
                 "ambient", "sun_elevation_deg"):
        lo, hi = getattr(cfg, name)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise bad(name, f"expected [low, high] with low <= high, got [{lo}, {hi}]")
        if name not in ("lip_m",) and lo <= 0:
            raise bad(name, f"expected positive values, got [{lo}, {hi}]")
    if cfg.lip_m[0] < 0:
        raise bad("lip_m", f"expected non-negative values, got {list(cfg.lip_m)}")
    if cfg.steps[0] < 1 or cfg.steps[0] > cfg.steps[1]:
        raise bad("steps", f"expected [low, high] with 1 <= low <= high, got {list(cfg.steps)}")
    for name in ("boxes", "posts", "foliage"):
        lo, hi = getattr(cfg, name)
        if lo < 0 or lo > hi:
            raise bad(name, f"expected [low, high] counts with 0 <= low <= high, got [{lo}, {hi}]")
    for name in ("stairs_probability", "lip_probability", "open_risers_probability",
                 "side_walls_probability",
                 "railing_probability", "person_probability", "sun_probability"):
        v = getattr(cfg, name)
        if not 0 <= v <= 1:
            raise bad(name, f"expected a probability in [0, 1], got {v}")
    for name in ("stair_materials", "floor_materials", "wall_materials"):
        for m in getattr(cfg, name):
            if m not in MATERIALS:
                raise bad(name, f"unknown material {m!r} (expected one of "
                                f"{', '.join(sorted(MATERIALS))})")
    if not cfg.camera_height_m > 0:
        raise bad("camera_height_m", f"expected a positive height, got {cfg.camera_height_m}")
    try:
        cfg.camera_intrinsics  # noqa: B018 - validates fx, fy, cx, cy, width, height
    except Exception as exc:
        raise bad("intrinsics", str(exc).split(": ", 1)[-1]) from None
    i = cfg.camera_intrinsics
    if not (0 <= i.cx < i.width and 0 <= i.cy < i.height):
        raise bad("intrinsics", f"principal point ({i.cx}, {i.cy}) is outside the "
                                f"{i.width}x{i.height} image")
    s = cfg.sensor
    if s.model not in SENSOR_MODELS:
        raise bad("sensor.model", f"expected 'analytic' or 'stereo', got {s.model!r}")
    if not 0 < s.ir_hfov_deg < 170:
        raise bad("sensor.ir_hfov_deg", f"expected a field of view in (0, 170), got "
                                        f"{s.ir_hfov_deg}")
    for name in ("emitter_dot_spacing_px", "emitter_power"):
        if not getattr(s, name) > 0:
            raise bad(f"sensor.{name}", f"expected a positive number, got {getattr(s, name)}")
    if not s.ir_noise >= 0:
        raise bad("sensor.ir_noise", f"expected a non-negative number, got {s.ir_noise}")
    for name in ("baseline_m", "max_range_m"):
        if not getattr(s, name) > 0:
            raise bad(f"sensor.{name}", f"expected a positive number, got {getattr(s, name)}")
    if not 0 <= s.min_range_m < s.max_range_m:
        raise bad("sensor.min_range_m", "expected 0 <= min_range_m < max_range_m")


def find_synth_config(spec: str | Path) -> Path:
    """A config file path, or the name of a packaged one ('indoor', 'outdoor')."""
    path = Path(spec)
    if path.is_file():
        return path
    from importlib import resources

    packaged = Path(str(resources.files("stairloc") / "configs" / "synth"))
    for cand in (packaged / path.name, packaged / f"{path.name}.yaml"):
        if cand.is_file():
            return cand
    return path


def load_synth_config(path: str | Path, sensor: str | None = None) -> SynthConfig:
    """Read and validate a synth YAML (a path, or a packaged name: 'indoor', 'outdoor');
    ``sensor`` ('analytic' or 'stereo') replaces its ``sensor.model``."""
    path = find_synth_config(path)
    cfg = config_from_dict(read_yaml_mapping(path, "a synth config", ConfigError), str(path))
    if sensor is not None:
        if sensor not in SENSOR_MODELS:
            raise ConfigError(f"--sensor {sensor}: expected {' or '.join(SENSOR_MODELS)}")
        cfg = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, model=sensor))
    return cfg


# --------------------------------------------------------------------------------- drawing


def _u(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def _railings(stair: StairSpec, rng: np.random.Generator, surface: str) -> list[BoxGroup]:
    """Posts and a handrail along one or both sides; the rail follows the pitch of the flight."""
    w2, r, t = stair.width / 2, stair.rise, stair.run
    sides = [-1, 1] if rng.random() < 0.6 else [int(rng.choice([-1, 1]))]
    groups = []
    sign = 1.0 if stair.direction == "up" else -1.0
    slope = math.atan2(sign * r, t)
    length = math.hypot(stair.length, sign * (stair.n_steps - 1) * r)
    for side in sides:
        x = side * (w2 - 0.05)
        posts = []
        for i in range(0, stair.n_steps, max(1, stair.n_steps // 3)):
            y = i * t + t / 2
            base = (i + 1) * r if stair.direction == "up" else -(i + 1) * r
            posts.append(Box((x - 0.02, y - 0.02, base), (x + 0.02, y + 0.02, base + 0.9),
                             surface, "railing"))
        groups.append(stair.frame_group(posts))
        # The rail: a thin box in a frame pitched by the flight's slope.
        c, s_ = math.cos(slope), math.sin(slope)
        pitch = np.array([[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]])
        start = np.array([x, t / 2, (r if stair.direction == "up" else -r) + 0.9])
        R = stair.R @ pitch
        origin = stair.origin + stair.R @ start
        groups.append(BoxGroup(R, origin, (Box((-0.025, 0.0, -0.025), (0.025, length, 0.025),
                                               surface, "railing"),)))
    return groups


def _distractors(cfg: SynthConfig, rng: np.random.Generator, stair: StairSpec | None,
                 near_y: float) -> list[BoxGroup]:
    """Boxes, posts, a person and foliage between the camera and the stairs or beside them."""
    groups: list[BoxGroup] = []

    def place(size_xy: tuple[float, float], height: float, surface: str, part: str,
              z0: float = 0.0) -> None:
        x = _u(rng, (-2.0, 2.0))
        y = _u(rng, (0.8, max(1.0, near_y + 1.5)))
        yaw = _u(rng, (-math.pi, math.pi))
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        hx, hy = size_xy[0] / 2, size_xy[1] / 2
        groups.append(BoxGroup(R, np.array([x, y, z0]),
                               (Box((-hx, -hy, 0.0), (hx, hy, height), surface, part),)))

    for _ in range(int(rng.integers(cfg.boxes[0], cfg.boxes[1] + 1))):
        sz = _u(rng, (0.25, 0.7))
        place((sz, _u(rng, (0.25, 0.7))), _u(rng, (0.2, 0.8)), str(rng.choice(["cloth", "wood"])),
              "distractor")
    for _ in range(int(rng.integers(cfg.posts[0], cfg.posts[1] + 1))):
        place((0.1, 0.1), _u(rng, (0.8, 1.6)), "metal", "distractor")
    if rng.random() < cfg.person_probability:
        place((0.45, 0.25), 1.45, "cloth", "distractor")
        head = groups[-1]
        groups.append(BoxGroup(head.R, head.origin, (Box((-0.1, -0.1, 1.45), (0.1, 0.1, 1.72),
                                                         "plaster", "distractor"),)))
    n_fol = int(rng.integers(cfg.foliage[0], cfg.foliage[1] + 1))
    for _ in range(n_fol):
        # A clump of leaves: a few small rotated boxes, often in front of the flight's sides.
        cx = _u(rng, (-1.8, 1.8))
        cy = _u(rng, (0.8, max(1.0, near_y + 0.5)))
        leaves = []
        for _ in range(int(rng.integers(4, 10))):
            s = _u(rng, (0.05, 0.18))
            leaves.append(((cx + _u(rng, (-0.3, 0.3)), cy + _u(rng, (-0.3, 0.3)),
                            _u(rng, (0.0, 0.7))), s))
        for (x, y, z), s in leaves:
            a = _u(rng, (-math.pi, math.pi))
            c, sn = math.cos(a), math.sin(a)
            R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
            groups.append(BoxGroup(R, np.array([x, y, z]), (Box((-s, -s / 2, 0.0),
                                                                (s, s / 2, s), "foliage",
                                                                "distractor"),)))
    return groups


def _inside_any(point: np.ndarray, groups: list[BoxGroup], margin: float = 0.05) -> bool:
    for grp, box in all_boxes(groups):
        local = (point - grp.origin) @ grp.R
        if np.all(local > np.asarray(box.lo) - margin) and np.all(local < np.asarray(box.hi)
                                                                   + margin):
            return True
    return False


def sample_scene(cfg: SynthConfig, seed: int, direction: str | None = None,
                 distance_m: float | None = None, lateral_m: float | None = None,
                 pitch_deg: float | None = None, with_stairs: bool | None = None,
                 lookalike: str | None = None) -> Scene:
    """Draw one scene from ``cfg``; the keyword arguments pin what a benchmark controls.

    ``distance_m`` is the first nosing's distance along the camera's z, ``lateral_m`` the
    staircase centre's offset along the camera's x (metres). ``lookalike`` (a stair-free scene
    only) adds one of :data:`~stairloc.data.synth.lookalikes.LOOKALIKE_KINDS` there instead,
    drawn from its own random stream (the rest of the scene is the one the seed gives anyway).
    """
    if lookalike is not None and with_stairs:
        raise ConfigError("lookalike: only in a scene without stairs")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed: expected a non-negative whole number, got {seed!r}")
    rng = np.random.default_rng(seed)
    intr = cfg.camera_intrinsics
    pitch = _u(rng, cfg.pitch_deg) if pitch_deg is None else pitch_deg
    camera = Camera(cfg.camera_height_m, pitch, _u(rng, cfg.roll_deg), 0.0, 0.0, intr)
    has_stairs = (rng.random() < cfg.stairs_probability) if with_stairs is None else with_stairs
    has_stairs = has_stairs and lookalike is None
    stair_surf = str(rng.choice(cfg.stair_materials))
    riser_surf = stair_surf if rng.random() < 0.7 else str(rng.choice(cfg.stair_materials))
    floor_surf = str(rng.choice(cfg.floor_materials)) if cfg.scene == "indoor" else str(
        rng.choice(["asphalt", "concrete", "grass"]))
    wall_surf = str(rng.choice(cfg.wall_materials))

    groups: list[BoxGroup] = []
    stair = None
    near_y = _u(rng, cfg.distance_m) if distance_m is None else distance_m
    if has_stairs:
        stair, flight = _sample_flight(cfg, rng, direction, near_y, lateral_m,
                                       (stair_surf, riser_surf, floor_surf, wall_surf))
        groups += flight
    if cfg.scene == "indoor":
        groups.append(_room(stair, wall_surf))
    groups += _distractors(cfg, rng, stair, near_y)
    if lookalike is not None:
        own = np.random.default_rng([int(seed), 11])
        side = _u(own, cfg.lateral_m) if lateral_m is None else lateral_m
        groups += lookalike_groups(lookalike, own, near_y, side, floor_surf)
    if _inside_any(camera.position, groups):
        raise ConfigError(f"camera: at {camera.position.round(3).tolist()} it is inside the "
                          "scene geometry (check distance_m, lateral_m and camera_height_m)")
    # Distractors drawn over the camera or the flight's first steps are dropped, not the scene.
    groups = [g for g in groups if not _blocks_camera(g, camera)]

    light = _sample_light(cfg, rng)
    floor_plane = stair is None or stair.direction == "up"
    s = cfg.sensor
    return Scene(stair, tuple(groups), floor_plane, floor_surf, light, camera, s,
                 _u(rng, cfg.dirt), int(seed), _u(rng, s.blur_sigma_px), _u(rng, s.noise_sigma),
                 _u(rng, s.vignetting), cfg.scene, lookalike)


def _sample_flight(cfg: SynthConfig, rng: np.random.Generator, direction: str | None,
                   near_y: float, lateral_m: float | None, surfaces: tuple[str, str, str, str]
                   ) -> tuple[StairSpec, list[BoxGroup]]:
    """A flight (and its side walls and railings) whose first nosing's middle is ``near_y``
    ahead and ``lateral`` to the side (the level camera's z and x; pitch does not move it).
    ``surfaces``: stair, riser, floor and wall materials."""
    stair_surf, riser_surf, floor_surf, wall_surf = surfaces
    d = direction or str(rng.choice(cfg.direction))
    yaw = math.radians(_u(rng, cfg.yaw_deg))
    lip = _u(rng, cfg.lip_m) if rng.random() < cfg.lip_probability else 0.0
    width = _u(rng, cfg.width_m)
    lateral = _u(rng, cfg.lateral_m) if lateral_m is None else lateral_m
    stair = StairSpec(d, _u(rng, cfg.rise_m), _u(rng, cfg.run_m), width,
                      int(rng.integers(cfg.steps[0], cfg.steps[1] + 1)), (0.0, 0.0), yaw, lip,
                      _u(rng, cfg.landing_m), stair_surf, riser_surf, floor_surf)
    # Drawn only where asked for, so that every other scene's random stream stays as it was.
    if cfg.open_risers_probability > 0 and rng.random() < cfg.open_risers_probability:
        stair = dataclasses.replace(stair, open_risers=True)
    first_mid = stair.nosings_world()[0].mean(axis=0)
    stair = dataclasses.replace(stair, origin_xy=(lateral - first_mid[0], near_y - first_mid[1]))
    boxes = stair.boxes()
    if rng.random() < cfg.side_walls_probability:
        boxes += stair.side_walls(wall_surf)
    groups = [stair.frame_group(boxes)]
    if rng.random() < cfg.railing_probability:
        groups += _railings(stair, rng, "metal")
    return stair, groups


def _room(stair: StairSpec | None, wall_surf: str) -> BoxGroup:
    """An indoor scene's ceiling (above an ascending flight's top) and walls."""
    top = 2.8 + (stair.n_steps * stair.rise if stair and stair.direction == "up" else 0.0)
    return BoxGroup(np.eye(3), np.zeros(3), (
        Box((-30, -30, top), (30, 30, top + 0.1), "plaster", "ceiling"),
        Box((-30, 25, -10), (30, 25.2, top), wall_surf, "wall"),
        Box((-6.2, -30, -10), (-6.0, 30, top), wall_surf, "wall"),
        Box((6.0, -30, -10), (6.2, 30, top), wall_surf, "wall")))


def _sample_light(cfg: SynthConfig, rng: np.random.Generator) -> Light:
    """The sun (with ``sun_probability``; a direction in W) and the ambient light, exposure."""
    sun = None
    if rng.random() < cfg.sun_probability:
        el, az = math.radians(_u(rng, cfg.sun_elevation_deg)), _u(rng, (-math.pi, math.pi))
        sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return Light(sun, 0.9 if sun is not None else 0.0, _u(rng, cfg.ambient),
                 _u(rng, cfg.exposure))


def _blocks_camera(grp: BoxGroup, camera: Camera) -> bool:
    if not all(b.part == "distractor" for b in grp.boxes):
        return False
    for box in grp.boxes:
        c = camera.to_camera(box_corners(grp, box))
        if np.any(c[:, 2] < 0.5):            # within half a metre of the lens
            return True
    return False
