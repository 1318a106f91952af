"""``stairloc bench nodes``: stair nodes from synthetic sequences with exact poses and truth.

Each seed draws one flight per sequence kind (``approach``: walking towards an ascending flight;
``walk-by``: passing a descending flight's brink; ``turn``; ``climb``: up to a flight, then
from its landing looking back down; :func:`stairloc.data.synth.sequence.sequence_stair`) and one
stair-free ``corridor`` with stair-like things in it, renders the sequence, localizes every frame
(gravity from the exact pose, the camera height above the floor the frame stands on: z = 0, or
a climb's landing) and fuses the estimates (:class:`~stairloc.inference.
stair_nodes.StairNodeTracker`); then once more with a share of the frames dropped at random.
Scored per sequence: confirmed nodes (exactly one is right), its direction, the first step's
error across the nosing (horizontal), in height and along the nosing (world frame, the truth is
the middle of the whole first nosing), the yaw error, rise and run errors where the node has
them, and how many frames after the first localized one the node was confirmed; in a corridor,
whether no node was confirmed and how many frames reported a staircase.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from stairloc import __version__
from stairloc.benchmarks.machine import machine_record
from stairloc.data.synth.sequence import SEQUENCE_KINDS, write_sequence
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.geometry.fitting import wrap_axial_deg
from stairloc.inference.geometry.gravity import ground_frame_from_gravity
from stairloc.inference.pipeline import Pipeline
from stairloc.inference.region_carry import localize_carried, region_carry_for
from stairloc.inference.sequence import FolderSequence
from stairloc.inference.stair_nodes import StairNodeTracker


def _localize_all(pipeline: Pipeline, seq: FolderSequence, floors: list[float] | None = None
                  ) -> list[tuple[float, Any, Any]]:
    """(time, estimate or None, world_T_camera) per frame, gravity from the pose and the
    height above the frame's floor (``floors``, world z; default 0: the ground floor)."""
    out = []
    carry = region_carry_for(pipeline.config)
    for k, f in enumerate(seq):
        R, z = f.world_T_camera[:3, :3], float(f.world_T_camera[2, 3])
        z -= floors[k] if floors else 0.0
        frame = ground_frame_from_gravity(R.T @ np.array([0.0, 0.0, -1.0]), z, "pose")
        result = localize_carried(pipeline, carry, f.rgb, f.depth, seq.intrinsics, frame,
                                  f.world_T_camera)
        out.append((f.time_s, result.estimate, f.world_T_camera))
    return out


def _end_error_cm(node_w, truth_w, along_dir: np.ndarray, across_dir: np.ndarray,
                  prefix: str = "") -> dict[str, float | None]:
    """A node's end against the truth's (world frame), cm: ``{prefix}along_cm`` along the
    nosings, ``{prefix}across_cm`` across them, ``{prefix}height_cm``; None each where either
    end is missing."""
    keys = (f"{prefix}along_cm", f"{prefix}across_cm", f"{prefix}height_cm")
    if node_w is None or truth_w is None:
        return dict.fromkeys(keys)
    err = np.asarray(node_w, dtype=np.float64) - np.asarray(truth_w, dtype=np.float64)
    return dict(zip(keys, (100 * float(err @ along_dir), 100 * float(err @ across_dir),
                           100 * float(err[2])), strict=True))


def score_nodes(observed: list[tuple[float, Any, Any]], truth: dict[str, Any] | None
                ) -> dict[str, Any]:
    """Fuse the frames ``observed`` (time, estimate or None, world_T_camera) and score the
    confirmed nodes against the sequence's one flight ``truth`` (world frame, metres, degrees);
    ``truth`` None: a stair-free sequence, where every node is false."""
    tracker = StairNodeTracker()
    first_localized = confirmed_at = None
    for k, (t, est, pose) in enumerate(observed):
        if est is not None and first_localized is None:
            first_localized = k
        tracker.update(est, pose, t)
        if confirmed_at is None and tracker.confirmed:
            confirmed_at = k
    nodes = tracker.confirmed
    row: dict[str, Any] = {"frames": len(observed),
                           "frames_localized": sum(e is not None for _, e, _ in observed),
                           "nodes": len(nodes), "one_node": len(nodes) == 1}
    if truth is None:
        return {**row, "one_node": None, "no_node": not nodes}
    if len(nodes) != 1:
        return row
    node = nodes[0]
    yaw = math.radians(truth["yaw_deg"])
    along_dir = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    across_dir = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    # The truth's first step is the end the sequence's first frames see. A node that never
    # saw that end (a climb whose kept frames are all on the landing) is not scored against
    # it: its other end is not that end.
    seen_first = node.bottom_step_w if truth["direction"] == "up" else node.top_step_w
    first_end_seen = seen_first is not None or (node.bottom_step_w is None
                                                and node.top_step_w is None)
    if seen_first is None and first_end_seen:
        seen_first = node.first_step_w
    other = "top" if truth["direction"] == "up" else "bottom"
    other_w = getattr(node, f"{other}_step_w")
    other_truth = truth.get(f"{other}_step_w_m")
    last_seen = truth.get("direction_last_seen", truth["direction"])
    row.update({
        "direction_ok": node.direction == last_seen,
        "first_end_seen": first_end_seen,
        # The other end, where the sequence sees both (a climb): joined into the node, and off
        # by how much (3D, cm).
        "both_ends": (other_w is not None) if last_seen != truth["direction"] else None,
        "other_end_cm": (100 * float(np.linalg.norm(np.asarray(other_w)
                                                    - np.asarray(other_truth)))
                         if other_w is not None and other_truth is not None else None),
        # ... and by how much along the nosing, across it and in height (cm), to hold it to
        # the first step's bounds.
        **_end_error_cm(other_w, other_truth, along_dir, across_dir, "other_end_"),
        **_end_error_cm(seen_first, truth["first_step_w_m"], along_dir, across_dir),
        "yaw_err_deg": float(wrap_axial_deg(node.yaw_deg - truth["yaw_deg"])),
        "rise_err_mm": (1000 * (node.rise_m - truth["rise_m"])
                        if node.rise_m is not None else None),
        "run_err_mm": 1000 * (node.run_m - truth["run_m"]) if node.run_m is not None else None,
        "frames_to_node": (confirmed_at - first_localized
                           if confirmed_at is not None and first_localized is not None else None),
    })
    return row


def run_nodes_benchmark(seeds: int = 4, n_frames: int = 20, drop: float = 0.6,
                        pipeline: Pipeline | None = None, sensor: str = "analytic"
                        ) -> dict[str, Any]:
    """Every kind x seed, all frames and with ``drop`` of them dropped at random; the frames'
    depth from ``sensor`` (exact, analytic, stereo)."""
    pipeline = pipeline or Pipeline.open()
    rows = []
    t0 = time.perf_counter()
    for kind in SEQUENCE_KINDS:
        for seed in range(seeds):
            with tempfile.TemporaryDirectory() as tmp:
                truth = write_sequence(Path(tmp) / "seq", kind, n_frames, seed=1000 * seed,
                                       variant=seed, sensor=sensor)
                observed = _localize_all(pipeline, FolderSequence(Path(tmp) / "seq"),
                                         truth.get("floor_z"))
            flight = truth["stairs"][0] if truth["stairs"] else None
            rng = np.random.default_rng([seed, SEQUENCE_KINDS.index(kind)])
            keep = rng.random(len(observed)) >= drop
            for dropped, frames in ((0.0, observed),
                                    (drop, [o for o, k in zip(observed, keep, strict=True) if k])):
                rows.append({"kind": kind, "seed": seed, "dropped": dropped,
                             **score_nodes(frames, flight)})
    return {"what": "stair nodes from synthetic sequences with exact poses (world z up)",
            "seeds": seeds, "frames_per_sequence": n_frames, "drop": drop, "sensor": sensor,
            "rows": rows,
            "summary": summarize(rows), "models": pipeline.models_record(),
            "seconds": time.perf_counter() - t0, "machine": machine_record(),
            "stairloc_version": __version__}


def _q(values: list[float], p: float) -> float | None:
    v = [abs(x) for x in values if x is not None]
    return float(np.percentile(v, p)) if v else None


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per kind and drop: sequences with exactly one node, and the errors' median and max."""
    out = []
    for kind in SEQUENCE_KINDS:
        for dropped in sorted({r["dropped"] for r in rows}):
            rs = [r for r in rows if r["kind"] == kind and r["dropped"] == dropped]
            if not rs:
                continue
            if rs[0]["one_node"] is None:            # stair-free: no node is right
                out.append({"kind": kind, "dropped": dropped, "sequences": len(rs),
                            "no_node": sum(r["no_node"] for r in rs),
                            "false_frames": sum(r["frames_localized"] for r in rs),
                            "frames": sum(r["frames"] for r in rs)})
                continue
            one = [r for r in rs if r["one_node"]]
            entry = {"kind": kind, "dropped": dropped, "sequences": len(rs),
                     "one_node": len(one), "direction_ok": sum(bool(r["direction_ok"])
                                                               for r in one)}
            if any(r.get("both_ends") is not None for r in one):
                entry["both_ends"] = sum(bool(r["both_ends"]) for r in one)
            entry["first_end_seen"] = sum(r.get("first_end_seen", True) for r in one)
            for key in ("across_cm", "height_cm", "along_cm", "yaw_err_deg", "rise_err_mm",
                        "run_err_mm", "frames_to_node", "other_end_cm"):
                vals = [r.get(key) for r in one]
                entry[key] = {"median": _q(vals, 50), "max": _q(vals, 100)}
            out.append(entry)
    return out


def _fmt(stat: dict[str, float | None], digits: int = 1) -> str:
    if stat["median"] is None:
        return "-"
    return f"{stat['median']:.{digits}f} / {stat['max']:.{digits}f}"


def format_table(record: dict[str, Any]) -> str:
    lines = ["| kind | frames dropped | one node | direction right | |across| cm | |height| cm "
             "| |along| cm | |yaw| deg | |rise| mm | |run| mm | frames to node |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in record["summary"]:
        if "no_node" in e:
            continue
        lines.append(f"| {e['kind']} | {e['dropped']:.0%} | {e['one_node']}/{e['sequences']} | "
                     f"{e['direction_ok']}/{e['one_node']} | {_fmt(e['across_cm'])} | "
                     f"{_fmt(e['height_cm'])} | {_fmt(e['along_cm'])} | "
                     f"{_fmt(e['yaw_err_deg'], 2)} | {_fmt(e['rise_err_mm'])} | "
                     f"{_fmt(e['run_err_mm'])} | {_fmt(e['frames_to_node'], 0)} |")
    for e in (e for e in record["summary"] if "no_node" in e):
        lines.append(f"| {e['kind']} (stair-free) | {e['dropped']:.0%} | no node in "
                     f"{e['no_node']}/{e['sequences']} | frames with a false stair: "
                     f"{e['false_frames']}/{e['frames']} | | | | | | | |")
    for e in (e for e in record["summary"] if "both_ends" in e):
        lines.append(f"| {e['kind']}: the other end | {e['dropped']:.0%} | in the node in "
                     f"{e['both_ends']}/{e['one_node']} | 3D error cm: "
                     f"{_fmt(e['other_end_cm'])} | | | | | | | |")
    for e in record["summary"]:
        if "no_node" not in e and e["first_end_seen"] < e["one_node"]:
            lines.append(f"| {e['kind']}: the first end | {e['dropped']:.0%} | never seen in "
                         f"{e['one_node'] - e['first_end_seen']}/{e['one_node']} (not scored: "
                         "no frame kept localized it) | | | | | | | | |")
    lines.append("")
    lines.append(f"Median / max over the sequences with one node; {record['seeds']} seed(s) per "
                 f"kind, {record['frames_per_sequence']} frames each, {record['sensor']} depth; "
                 f"world frame of the poses.")
    return "\n".join(lines)


def write_record(record: dict[str, Any], path: str | Path) -> None:
    """The record as JSON at ``path`` and its table beside it (.md), each written whole."""
    path = Path(path)
    write_json_atomic(path, record)
    write_bytes_atomic(path.with_suffix(".md"), (format_table(record) + "\n").encode())
