"""The paper's Fig. 2/3 view of a recorded run at a simulated time: :func:`scene_at` gives what
the figure shows (scan points, true paths, poses, the plan, the targets' true paths and the fused
tracks up to then, a stall), :func:`plot_at` draws it (with :mod:`gcs.log.plots`).

Frames: local ENU metres (x east, y north), yaw in radians counter-clockwise from east. Times are
the log time (t: the simulated time the recorder received a message), the log's own time axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fusion.bus.schemas import EVENTS_KEY, PLAN_KEY, SchemaError, kind_of_key  # noqa: E402
from vehicles.scenario import Scenario, VehicleKind  # noqa: E402

from gcs.log.mcaplog import LogMessage, RunLog  # noqa: E402
from gcs.log.payloads import optional_float, point_xy  # noqa: E402
from gcs.log.plots import (FIGURE_SIZE_IN, VEHICLE_COLOURS, draw_arena, draw_sensor_views,  # noqa: E402
                           draw_stall, draw_targets, finish_axes)
from gcs.log.targets import (TRACKS_KEY, TRUTH_TARGETS_KEY, TrackFrame, TruthSample,  # noqa: E402
                             TruthSeries, ellipse_m, sure_tracks, target_number,
                             track_frame_from_json, truth_sample_from_json, truth_series)

#: colours by vehicle kind, for vehicles not named as in the paper scenario
_KIND_COLOURS = {VehicleKind.QUADROTOR: VEHICLE_COLOURS["uav"],
                 VehicleKind.ROVER: VEHICLE_COLOURS["ugv"]}

@dataclass(frozen=True, eq=False)
class Scene:
    """What the figure shows at log time ``t_s``: every scan point received up to then per
    vehicle ((N, 2) arrays), each vehicle's truth track up to then ((N, 2)) and its last pose
    (x_m, y_m, yaw_rad), and the latest plan's path ((N, 2), None without a plan). With
    targets: each target's true positions up to then (``target_paths``, one (K, 2) array per
    target in index order), each fused track's positions up to then (``track_positions``,
    track id -> (N, 2)), the latest track message (``last_tracks``) and the 2-sigma outlines
    of its tracks that still know where their target is (``ellipses``, track id -> (M, 2)),
    the targets' numbers (``target_numbers``, as replay's table has them). No plan once the
    mission has ended; ``stalled_at_m`` where the rover stalled if the mission ended on it."""

    t_s: float
    scan_points: Mapping[str, np.ndarray]
    tracks: Mapping[str, np.ndarray]
    poses: Mapping[str, tuple[float, float, float]]
    plan_path: np.ndarray | None = None
    plan_stamp_s: float | None = None
    planner: str = ""
    target_paths: tuple[np.ndarray, ...] = ()
    track_positions: Mapping[int, np.ndarray] = field(
        default_factory=lambda: MappingProxyType({}))
    last_tracks: TrackFrame | None = None
    ellipses: Mapping[int, np.ndarray] = field(default_factory=lambda: MappingProxyType({}))
    target_numbers: tuple[int, ...] = ()
    stalled_at_m: tuple[float, float] | None = None


def _points(value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        return np.empty((0, 2))
    return arr[np.isfinite(arr).all(axis=1)]


def scene_at(run_log: RunLog, t_s: float | None = None) -> Scene:
    """The :class:`Scene` at log time ``t_s`` (default: the end of the log)."""
    t = run_log.end_s if t_s is None else float(t_s)
    scans: dict[str, list[np.ndarray]] = {}
    tracks: dict[str, list[tuple[float, float]]] = {}
    poses: dict[str, tuple[float, float, float]] = {}
    plan: LogMessage | None = None
    end: dict[str, Any] | None = None
    samples: list[TruthSample] = []
    frames: list[TrackFrame] = []
    for m in run_log.messages:
        if m.log_time_s > t:
            break
        if m.topic in (TRUTH_TARGETS_KEY, TRACKS_KEY):  # the bad ones skipped (as measures do)
            try:
                if m.topic == TRACKS_KEY:
                    frames.append(track_frame_from_json(m.data))
                else:
                    samples.append(truth_sample_from_json(m.data))
            except SchemaError:
                pass
            continue
        kind = kind_of_key(m.topic)
        if kind == "scan":
            vehicle = str(m.data.get("vehicle") or m.topic.split("/")[1])
            scans.setdefault(vehicle, []).append(_points(m.data.get("points", [])))
        elif kind == "pose":
            vehicle = m.topic.split("/")[2]
            try:
                x, y = float(m.data["x_m"]), float(m.data["y_m"])
                yaw = float(m.data.get("yaw_rad", 0.0))
            except (KeyError, TypeError, ValueError):
                continue
            tracks.setdefault(vehicle, []).append((x, y))
            poses[vehicle] = (x, y, yaw)
        elif m.topic == PLAN_KEY:
            plan = m
        elif m.topic == EVENTS_KEY and m.data.get("kind") == "end" and end is None:
            end = m.data
    planner = "" if plan is None else str(plan.data.get("planner", ""))
    if end is not None:  # nothing is left to fly
        plan = None
    end_data = end.get("data") if end is not None and isinstance(end.get("data"), dict) else {}
    truth, _ = truth_series(samples)
    positions: dict[int, list[np.ndarray]] = {}
    for frame in frames:
        for track_id, xy in zip(frame.ids.tolist(), frame.xy_m):
            positions.setdefault(int(track_id), []).append(xy)
    return Scene(
        t_s=t,
        scan_points={v: np.vstack(p) if p else np.empty((0, 2)) for v, p in scans.items()},
        tracks={v: np.asarray(p, dtype=float).reshape(-1, 2) for v, p in tracks.items()},
        poses=poses,
        plan_path=None if plan is None else _points(plan.data.get("path", [])),
        plan_stamp_s=None if plan is None else optional_float(plan.data.get("stamp_s")),
        planner=planner,
        target_paths=_target_paths(truth),
        track_positions=MappingProxyType({i: np.asarray(p).reshape(-1, 2)
                                          for i, p in positions.items()}),
        last_tracks=frames[-1] if frames else None,
        ellipses=MappingProxyType(_sure_ellipses(frames[-1]) if frames else {}),
        target_numbers=() if truth is None else tuple(target_number(i) for i in truth.indices),
        stalled_at_m=point_xy(end_data.get("stalled_at_m")))


def _sure_ellipses(frame: TrackFrame) -> dict[int, np.ndarray]:
    """The 2-sigma outlines of the tracks of ``frame`` that know where their target is (a
    coasting track's would cover much of the arena, and says nothing)."""
    return {int(i): ellipse_m(xy, cov) for i, xy, cov, sure in
            zip(frame.ids, frame.xy_m, frame.cov_m2, sure_tracks(frame)) if sure}


def _target_paths(truth: TruthSeries | None) -> tuple[np.ndarray, ...]:
    """Each target's sampled true positions, (K, 2) arrays in index order."""
    return () if truth is None else tuple(truth.xy_m[:, i, :] for i in range(truth.targets))


def _colour(scenario: Scenario, vehicle: str) -> str:
    if vehicle in VEHICLE_COLOURS:
        return VEHICLE_COLOURS[vehicle]
    spec = scenario.vehicles.get(vehicle)
    return _KIND_COLOURS.get(spec.kind, "grey") if spec is not None else "grey"


def plot_at(run_log: RunLog, path: Path, at_s: float | None = None,
            scene_out: list[Scene] | None = None) -> Path:
    """Write a PNG of the paper's Fig. 2/3 view at log time ``at_s`` (default: the end of the
    mission, else of the log) and return its path. ``scene_out``, when given, receives the
    :class:`Scene` drawn."""
    scenario = run_log.scenario()
    if at_s is None:  # the mission's end, where there is one (the UAV lands after it)
        ends = [m.log_time_s for m in run_log.on(EVENTS_KEY) if m.data.get("kind") == "end"]
        at_s = ends[0] if ends else None
    scene = scene_at(run_log, at_s)
    if scene_out is not None:
        scene_out.append(scene)
    fig, ax = plt.subplots(figsize=FIGURE_SIZE_IN, dpi=110)
    try:
        draw_arena(ax, scenario)
        for vehicle, pts in scene.scan_points.items():
            if len(pts):
                # the coarse UAV cloud beneath the obstacles, the fine UGV points above them
                spec = scenario.vehicles.get(vehicle)
                coarse = spec is not None and spec.kind is VehicleKind.QUADROTOR
                ax.scatter(pts[:, 0], pts[:, 1], s=1 if coarse else 4,
                           color=_colour(scenario, vehicle), alpha=0.25 if coarse else 0.8,
                           linewidths=0, zorder=2 if coarse else 4,
                           label=f"{vehicle}'s obstacle points")
        for vehicle, track in scene.tracks.items():
            if len(track):
                ax.plot(track[:, 0], track[:, 1], ":", color=_colour(scenario, vehicle),
                        linewidth=2, zorder=4, label=f"{vehicle}'s path")
        draw_sensor_views(ax, scenario, scene.poses,
                          {v: _colour(scenario, v) for v in scene.poses})
        if scene.plan_path is not None and len(scene.plan_path) > 1:
            p = scene.plan_path
            ax.plot(p[:, 0], p[:, 1], "--", color="tab:green", linewidth=0.8, zorder=4,
                    label="the plan at the figure's time")
        draw_targets(ax, scene.target_paths, scene.track_positions, scene.ellipses,
                     scene.target_numbers)
        if scene.stalled_at_m is not None:
            draw_stall(ax, scene.stalled_at_m)
        planner = run_log.run.get("planner") or scene.planner or "?"
        finish_axes(ax, scenario, f"{scenario.name}, planner {planner}, t = {scene.t_s:.1f} s")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


__all__ = ["Scene", "plot_at", "scene_at"]
