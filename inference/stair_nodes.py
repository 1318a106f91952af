"""Stair nodes: per-frame estimates fused over a sequence into the staircases a planner uses.

The paper's last stage. Each frame's :class:`~stairloc.inference.geometry.stair.StairEstimate`
(camera frame) is moved into the world frame by the frame's pose ``world_T_camera`` (4 x 4,
metres; world z up, as TUM trajectories and ROS odometry give it) and associated with the
nearest node of the same flight: first steps within ``gate_m`` on the ground, nosing
directions within ``gate_deg``, and directions that do not contradict. A node's first step and
yaw are the inverse-variance weighted means of its observations (each first step's own 1-sigma
error, floored at ``min_sigma_m``; each yaw's, floored at ``min_yaw_sigma_deg``; along the
nosings the first step is the middle of what they saw, ``centre_on_extent``), its direction
the majority of its non-ambiguous observations; it is *confirmed* once ``min_observations``
frames saw it, so that one wrong frame never becomes a staircase on the map.

A flight seen from its bottom (ascending: the first step is its lowest nosing) and from its top
(descending: the first step is the brink) is one node when the geometry says so
(``join_flights``): the same nosing direction, the two views looking across it from opposite
sides, the brink up the run from the lowest nosing (within ``gate_m`` of its line) and above it
at the flight's slope (``atan(rise / run)`` within ``join_slope_deg``; without a measured rise and
run, any slope of a stair, 20-50 degrees). The node keeps both ends (``bottom_step_w``,
``top_step_w``); its first step, direction and ``away_w`` are those of the robot's latest view.

Points in the world frame, metres; yaw in degrees in the world's x-y plane, (-90, 90] (the
nosing direction is a line: yaw and yaw + 180 are one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stairloc.inference.common.dataclass_config import NON_NEGATIVE, POSITIVE, limits
from stairloc.inference.geometry.fitting import wrap_axial, wrap_axial_deg


@dataclass(frozen=True)
class NodeConfig:
    """How observations become nodes. Metres and degrees."""

    _limits = POSITIVE

    #: An observation joins a node whose first step is this close on the ground ...
    gate_m: float = 0.6
    #: ... and whose nosings run within this angle of its own.
    gate_deg: float = 15.0
    #: Frames that must see a node before it is confirmed.
    min_observations: int = 3
    #: The least 1-sigma error an observation's first step is weighted by (metres).
    min_sigma_m: float = 0.03
    #: The least 1-sigma error an observation's yaw is weighted by (degrees).
    min_yaw_sigma_deg: float = 0.2
    #: A node not seen for this long (seconds) is kept but no longer matched (0: never).
    forget_after_s: float = field(default=0.0, metadata=limits(NON_NEGATIVE))
    #: Join a flight's bottom (ascending) and top (descending) views into one node.
    join_flights: bool = True
    #: ... when the line from the lowest nosing to the brink rises at the flight's slope within
    #: this angle (degrees).
    join_slope_deg: float = 10.0
    #: A node's first step lies, along the nosings, in the middle of the union of what its
    #: observations saw of the flight (else the weighted mean of their first steps' middles).
    centre_on_extent: bool = True
    #: ... counting an end of the flight only where another observation's end lies within this
    #: (metres) of it.
    extent_agreement_m: float = 0.1


@dataclass(frozen=True)
class StairObservation:
    """One frame's estimate in the world frame."""

    time_s: float
    first_step_w: np.ndarray        # (3,) metres, world frame
    yaw_rad: float                  # nosing direction in the world x-y plane, axial
    direction: str                  # up, down or ambiguous
    sigma_m: float                  # 1-sigma error of the first step (metres)
    rise_m: float | None
    run_m: float | None
    width_m: float
    #: Unit horizontal direction (world) across the nosings away from the camera that saw them:
    #: up the run of an ascending flight, over the brink of a descending one.
    away_w: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    n_steps: int = 1
    #: 1-sigma error of the yaw (radians), floored; None where the estimate gave none.
    yaw_sigma_rad: float | None = None


@dataclass
class StairNode:
    """A staircase on the map: world frame, metres, degrees."""

    node_id: int
    first_step_w: np.ndarray        # (3,) weighted mean of the observations' first steps
    yaw_deg: float                  # weighted axial mean of their nosing directions
    direction: str                  # majority of the non-ambiguous observations
    n_observations: int
    first_seen_s: float
    last_seen_s: float
    std_m: float                    # 1-sigma error of the mean first step (metres)
    rise_m: float | None = None     # medians of the observations that have them
    run_m: float | None = None
    width_m: float | None = None
    confirmed: bool = False
    #: 1-sigma error of ``yaw_deg``: the observations' spread about it over sqrt(count - 1)
    #: (0 with one observation).
    yaw_std_deg: float = 0.0
    #: Unit horizontal direction (world) from the first step across the nosings, away from
    #: where the flight was seen from (the mean of the observations'): with ``direction`` it
    #: says which way the flight goes.
    away_w: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    #: Median step count of the observations (1 for a lone brink).
    n_steps: int = 1
    #: The flight's lowest nosing (seen ascending) and its brink (seen descending), world
    #: frame, metres: weighted means of each view's observations; None where not seen.
    bottom_step_w: np.ndarray | None = None
    top_step_w: np.ndarray | None = None
    _obs: list[StairObservation] = field(default_factory=list, repr=False)
    _sides: list[str] = field(default_factory=list, repr=False)   # "bottom" or "top" per obs

    def to_json(self) -> dict:
        """The node as a record (world frame, metres, degrees)."""
        return {"id": self.node_id, "first_step_w_m": [float(v) for v in self.first_step_w],
                "yaw_deg": self.yaw_deg, "yaw_std_deg": self.yaw_std_deg,
                "away_w": [float(v) for v in self.away_w], "direction": self.direction,
                "observations": self.n_observations, "confirmed": self.confirmed,
                "first_seen_s": self.first_seen_s, "last_seen_s": self.last_seen_s,
                "std_m": self.std_m, "rise_m": self.rise_m, "run_m": self.run_m,
                "width_m": self.width_m, "n_steps": self.n_steps,
                "bottom_step_w_m": _listed(self.bottom_step_w),
                "top_step_w_m": _listed(self.top_step_w)}


def _listed(point: np.ndarray | None) -> list[float] | None:
    return None if point is None else [float(v) for v in point]


def observe(estimate, world_T_camera: np.ndarray, time_s: float,
            min_sigma_m: float = 0.03, min_yaw_sigma_deg: float = 0.2) -> StairObservation:
    """A :class:`StairEstimate` (camera frame) as a world-frame observation, given the frame's
    pose ``world_T_camera`` (4 x 4: camera-frame points to world points, metres)."""
    T = np.asarray(world_T_camera, dtype=np.float64).reshape(4, 4)
    R, t = T[:3, :3], T[:3, 3]
    first = R @ np.asarray(estimate.first_step_m, dtype=np.float64) + t
    nosing = R @ np.asarray(estimate.rotation, dtype=np.float64)[:, 0]
    yaw = float(wrap_axial(math.atan2(nosing[1], nosing[0])))
    se = np.asarray((estimate.std or {}).get("first_step_m") or [0.0, 0.0, 0.0], dtype=float)
    sigma = max(float(np.linalg.norm(se)), min_sigma_m)
    away = R @ np.asarray(estimate.rotation, dtype=np.float64)[:, 2]
    away = np.array([away[0], away[1], 0.0])
    away /= max(float(np.linalg.norm(away)), 1e-12)
    yaw_se = (estimate.std or {}).get("yaw_deg")
    yaw_sigma = (math.radians(max(float(yaw_se), min_yaw_sigma_deg))
                 if yaw_se is not None and math.isfinite(yaw_se) else None)
    return StairObservation(float(time_s), first, yaw, estimate.direction, sigma,
                            estimate.rise_m, estimate.run_m, float(estimate.width_m), away,
                            int(getattr(estimate, "n_steps", 1) or 1), yaw_sigma)


class StairNodeTracker:
    """Fuses observations into nodes (see the module docstring). One per map; not thread-safe.
    """

    def __init__(self, cfg: NodeConfig = NodeConfig()) -> None:
        self.cfg = cfg
        self.nodes: list[StairNode] = []

    def update(self, estimate, world_T_camera: np.ndarray, time_s: float) -> StairNode | None:
        """Add one frame's estimate (None: nothing seen, which changes nothing); the node it
        joined or started."""
        if estimate is None:
            return None
        obs = observe(estimate, world_T_camera, time_s, self.cfg.min_sigma_m,
                      self.cfg.min_yaw_sigma_deg)
        node, side = self._match(obs)
        if node is None:
            node = StairNode(len(self.nodes), obs.first_step_w.copy(),
                             math.degrees(obs.yaw_rad), obs.direction, 0, obs.time_s,
                             obs.time_s, obs.sigma_m)
            self.nodes.append(node)
            side = "top" if obs.direction == "down" else "bottom"
        node._obs.append(obs)
        node._sides.append(side)
        _refresh(node, self.cfg)
        return node

    @property
    def confirmed(self) -> list[StairNode]:
        """The nodes seen often enough to plan with."""
        return [n for n in self.nodes if n.confirmed]

    def _match(self, obs: StairObservation) -> tuple[StairNode | None, str | None]:
        """The node an observation joins and the end it saw ("bottom" or "top"): within the
        gates of that end and not contradicting its direction, or (``join_flights``) the
        other end of a flight one of whose ends is known; a confirmed node before an
        unconfirmed one, then the nearest."""
        best, best_side, best_key = None, None, (True, math.inf)
        cfg = self.cfg
        for node in self.nodes:
            if cfg.forget_after_s and obs.time_s - node.last_seen_s > cfg.forget_after_s:
                continue
            turn = abs(float(wrap_axial_deg(math.degrees(obs.yaw_rad) - node.yaw_deg)))
            if turn > cfg.gate_deg:
                continue
            for side, d in _candidate_ends(obs, node, cfg):
                key = (not node.confirmed, d)
                if key < best_key:
                    best, best_side, best_key = node, side, key
        return best, best_side


_END_OF = {"up": "bottom", "down": "top"}


def _candidate_ends(obs: StairObservation, node: StairNode, cfg: NodeConfig
                    ) -> list[tuple[str, float]]:
    """The ends of ``node`` that ``obs`` may have seen, with its ground distance (metres) to
    the end it would join (0 for an end reached by :func:`_joins`)."""
    ends = {"bottom": node.bottom_step_w, "top": node.top_step_w}
    own = _END_OF.get(obs.direction)
    out = []
    for side, point in ends.items():
        if point is None or (own is not None and side != own):
            continue
        d = float(np.linalg.norm((obs.first_step_w - point)[:2]))
        if d <= cfg.gate_m:
            out.append((side, d))
    if own is not None and ends[own] is None and cfg.join_flights:
        other = "top" if own == "bottom" else "bottom"
        bottom, top = ((obs.first_step_w, ends[other]) if own == "bottom"
                       else (ends[other], obs.first_step_w))
        up_run = _side_away(node, other) * (1.0 if other == "bottom" else -1.0)
        seen_up_run = obs.away_w * (1.0 if own == "bottom" else -1.0)
        if float(up_run @ seen_up_run) > 0.5 and _joins(bottom, top, up_run, node, cfg):
            out.append((own, 0.0))
    return out


def _side_away(node: StairNode, side: str) -> np.ndarray:
    """The mean ``away_w`` of a node's observations of one end."""
    v = np.sum([o.away_w for o, s in zip(node._obs, node._sides, strict=True) if s == side],
               axis=0)
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _joins(bottom: np.ndarray, top: np.ndarray, up_run: np.ndarray, node: StairNode,
           cfg: NodeConfig) -> bool:
    """Could ``bottom`` (a lowest nosing) and ``top`` (a brink) be the two ends of one flight
    going up along the horizontal unit ``up_run`` (world frame, metres), at most ``gate_m``
    plus half the node's width apart along the nosings?"""
    rel = top - bottom
    along = float(rel[:2] @ up_run[:2])
    # Each end's first step is the middle of the part of its nosing a frame saw: the two may lie
    # apart along the nosings by up to the flight's width.
    sideways = float(np.linalg.norm(rel[:2] - along * up_run[:2]))
    if along <= 0.15 or sideways > cfg.gate_m + 0.5 * (node.width_m or 0.0) or rel[2] <= 0.0:
        return False
    slope = math.degrees(math.atan2(float(rel[2]), along))
    if node.rise_m and node.run_m:
        expected = math.degrees(math.atan2(abs(node.rise_m), node.run_m))
        return abs(slope - expected) <= cfg.join_slope_deg
    return 20.0 <= slope <= 50.0


def _centred_on_extent(point: np.ndarray, firsts: np.ndarray, widths: np.ndarray,
                       along: np.ndarray, agree_m: float) -> np.ndarray:
    """``point`` (world frame) moved along the nosings (unit ``along``) to the middle of what
    the observations saw of the flight: from the leftmost to the rightmost end of their first
    steps' nosings (``firsts`` (N, 3) each the middle of a nosing ``widths`` long) that another
    observation's end confirms within ``agree_m`` (a lone frame that grew a nosing past the
    flight does not move the node; where no end is confirmed, the median end).

    A frame that sees part of a flight (turning towards it, passing it) centres its first step
    on that part; the mean of such centres lies off the flight's middle, the union of the parts
    does not.
    """
    a = firsts @ along
    lo = _confirmed_extreme(a - 0.5 * widths, agree_m)
    hi = -_confirmed_extreme(-(a + 0.5 * widths), agree_m)
    return point + (0.5 * (lo + hi) - float(point @ along)) * along


def _confirmed_extreme(ends: np.ndarray, agree_m: float) -> float:
    """The smallest of ``ends`` with another within ``agree_m`` above it (itself excluded);
    the median where none has."""
    e = np.sort(ends)
    for k in range(len(e) - 1):
        if e[k + 1] - e[k] <= agree_m:
            return float(e[k])
    return float(np.median(e))


def _refresh(node: StairNode, cfg: NodeConfig) -> None:
    """Recompute a node's estimate from its observations."""
    obs = node._obs
    w = np.array([1.0 / o.sigma_m**2 for o in obs])
    sides = np.array(node._sides)
    # The yaw: each observation weighted by its own yaw error (a frame that reads a flight's
    # yaw 12 deg off says so with a std of 2 deg); where one has none, all like their first
    # steps (one kind of weight for all).
    w_yaw = (np.array([1.0 / o.yaw_sigma_rad**2 for o in obs])
             if all(o.yaw_sigma_rad is not None for o in obs) else w)
    doubled = np.sum(w_yaw * np.exp(2j * np.array([o.yaw_rad for o in obs])))
    node.yaw_deg = float(wrap_axial_deg(math.degrees(0.5 * np.angle(doubled))))
    along = np.array([math.cos(math.radians(node.yaw_deg)), math.sin(math.radians(node.yaw_deg)),
                      0.0])
    for side in ("bottom", "top"):
        mine = sides == side
        point = None
        if mine.any():
            seen = [o for o, m in zip(obs, mine, strict=True) if m]
            pts = np.stack([o.first_step_w for o in seen])
            point = (w[mine, None] * pts).sum(axis=0) / w[mine].sum()
            if cfg.centre_on_extent:
                point = _centred_on_extent(point, pts, np.array([o.width_m for o in seen]),
                                           along, cfg.extent_agreement_m)
        setattr(node, f"{side}_step_w", point)
    # The robot's latest view: the end its last observation saw.
    latest = sides[-1]
    view = sides == latest
    node.first_step_w = getattr(node, f"{latest}_step_w")
    if len(obs) > 1:
        dev = wrap_axial_deg(np.degrees([o.yaw_rad for o in obs]) - node.yaw_deg)
        node.yaw_std_deg = float(np.sqrt(np.average(dev**2, weights=w_yaw) / (len(obs) - 1)))
    else:
        node.yaw_std_deg = 0.0
    away = (w[view, None] * np.stack([o.away_w for o in obs])[view]).sum(axis=0)
    if float(np.linalg.norm(away)) > 1e-9:
        node.away_w = away / np.linalg.norm(away)
    node.n_steps = int(round(float(np.median([o.n_steps for o in obs]))))
    votes = {d: sum(o.direction == d for o in obs) for d in ("up", "down")}
    if votes["up"] and votes["down"] and node.bottom_step_w is not None \
            and node.top_step_w is not None:
        node.direction = "up" if latest == "bottom" else "down"    # both ends: as seen now
    else:
        node.direction = ("ambiguous" if votes["up"] == votes["down"]
                          else max(votes, key=votes.get))
    node.n_observations = len(obs)
    node.first_seen_s = min(o.time_s for o in obs)
    node.last_seen_s = max(o.time_s for o in obs)
    node.std_m = float(1.0 / math.sqrt(w[view].sum()))
    for name in ("rise_m", "run_m", "width_m"):
        values = [getattr(o, name) for o in obs if getattr(o, name) is not None]
        setattr(node, name, float(np.median(values)) if values else None)
    node.confirmed = node.n_observations >= cfg.min_observations
