"""What a recorded run was, measured from its log alone (DESIGN section 7).

:func:`measures` computes the mission's measures from the truth channels
(``coopnav/truth/<vehicle>/pose``), the true obstacles of the attached scenario and the last
fused map; the ground station's own verdict (its ``end`` event) is reported beside them for
comparison, never used for them. A log with target truth (``coopnav/truth/targets``) also gets
the per-target measures of :mod:`gcs.log.targets`, from the looks (``coopnav/<vehicle>/targets``)
and the tracks (``coopnav/map/targets``). :func:`format_measures` is the short human table.

Times are t, simulated seconds since t = 0, the start of the run's clock: the measures use the
payloads' own ``stamp_s``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from fusion.bus.schemas import EVENTS_KEY, MAP_KEY, SchemaError
from vehicles.clock import completion_text, goal_times_text
from vehicles.geometry import ObstacleField, disk_entry_time, path_length_m
from vehicles.scenario import Scenario, ScenarioError, VehicleKind, VehicleSpec

from gcs.log.mcaplog import LogError, LogMessage, RunLog
from gcs.log.payloads import optional_float, point_xy
from gcs.log.targets import (LOOKS_PATTERN, TRACKS_KEY, TRUTH_TARGETS_KEY, TargetMeasures,
                             look_from_json, target_measures, target_number,
                             track_frame_from_json, truth_sample_from_json, truth_series)

log = logging.getLogger(__name__)

TRUTH_PATTERN = "coopnav/truth/*/pose"
BUS_PREFIX = "coopnav/"

# ============================================================================ measures


@dataclass(frozen=True)
class RunMeasures:
    """The measures of one run (DESIGN section 7), from the truth channels of its log.

    Times named ``*_s`` are simulated seconds since t = 0, the start of the run's clock, but
    ``completion_time_s`` and ``gcs_completion_time_s``, which are mission times (seconds
    after ``start_s``), and the per-target measures (:class:`TargetMeasures`, mission times
    too). Measures the log holds no data for are None."""

    #: stamp of the first "start" event (else of the first UGV truth pose; 0 with neither)
    start_s: float
    #: when each goal was reached (t, by the truth), in the order they were reached (goal order
    #: when the scenario's goals are ordered)
    goal_times_s: tuple[float, ...]
    goals: int
    goals_reached: int
    #: mission time of the last goal when all were reached, else None
    completion_time_s: float | None
    #: the UGV's collision count (largest of its truth poses)
    collisions: int
    #: the UAV's collision count (None without a UAV or its truth poses)
    uav_collisions: int | None
    #: least distance of the UGV's centre to a true obstacle less its radius (negative:
    #: overlap), from the start to the end; None without UGV truth poses in that span
    min_clearance_m: float | None
    path_length_m: float
    #: every goal reached within the time limit, without a UGV collision
    success: bool
    #: RMS distance of the last map's features to the nearest true obstacle boundary
    map_rms_m: float | None
    #: the last map's feature count (None without a map)
    map_features: int | None
    #: the ground station's verdict: its "end" event (all None without one)
    gcs_status: str | None
    gcs_reason: str | None
    gcs_goals_reached: int | None
    gcs_completion_time_s: float | None
    #: stamp up to which the path is measured: the "end" event's, else the last UGV pose's
    end_s: float
    #: the log was finished by its writer (else ``problem`` says where it ends)
    complete: bool
    problem: str
    #: the planner's test decisions and the openings confirmed and abandoned, from the
    #: events: (stamp_s, kind, text) in log order, kind one of ``OPENING_EVENTS``
    openings: tuple[tuple[float, str, str], ...] = ()
    #: the per-target measures (:mod:`gcs.log.targets`), in target index order; () for a log
    #: without target truth
    targets: tuple[TargetMeasures, ...] = ()
    #: target messages (looks, tracks, truth) left out as malformed (each logged)
    target_messages_skipped: int = 0
    #: the ground station said the mission started (a "start" event)
    started: bool = True
    #: when the ground station counted each goal reached (t, from its "goal" events, in
    #: their order); () for a log without them
    gcs_goal_times_s: tuple[float, ...] = ()
    #: the stall the ground station ended the mission on: where the UGV was (None: no stall)
    stalled_at_m: tuple[float, float] | None = None

    def count(self, kind: str) -> int:
        """How many of ``openings`` are of ``kind``."""
        return sum(1 for _, k, _ in self.openings if k == kind)


def _ugv(scenario: Scenario) -> VehicleSpec:
    try:
        return scenario.vehicle_of_kind(VehicleKind.ROVER)
    except ScenarioError:
        raise LogError(f"{scenario.source}: the scenario has no rover (UGV) to measure") \
            from None


def _uav(scenario: Scenario) -> VehicleSpec | None:
    try:
        return scenario.vehicle_of_kind(VehicleKind.QUADROTOR)
    except ScenarioError:
        return None


def _truth_poses(run_log: RunLog, vehicle: str) -> list[dict[str, Any]]:
    """The vehicle's truth poses, in stamp order (payloads missing a field skipped)."""
    poses = []
    for m in run_log.on(f"coopnav/truth/{vehicle}/pose"):
        d = m.data
        try:
            float(d["stamp_s"]), float(d["x_m"]), float(d["y_m"])
        except (KeyError, TypeError, ValueError):
            log.warning("%s at t = %.1f s: a truth pose without stamp_s, x_m, y_m (skipped)",
                        m.topic, m.log_time_s)
            continue
        poses.append(d)
    poses.sort(key=lambda d: float(d["stamp_s"]))
    return poses


def _events(run_log: RunLog, kind: str) -> list[dict[str, Any]]:
    return [m.data for m in run_log.on(EVENTS_KEY) if m.data.get("kind") == kind]


def _max_collisions(poses: list[dict[str, Any]]) -> int:
    """The largest collision count of the poses (a pose whose count is not an integer is
    skipped)."""
    counts = [d.get("collisions") for d in poses]
    return max((c for c in counts if isinstance(c, int) and not isinstance(c, bool)), default=0)


def _goal_times(poses: list[dict[str, Any]], scenario: Scenario, start_s: float
                ) -> tuple[float, ...]:
    """When each goal was reached (t): when the track, straight between the two poses about
    it, crossed into the goal's tolerance, at ``start_s`` or later (the ground station times
    its goals alike, between its position samples)."""
    goals = [tuple(float(v) for v in g.position_m) for g in scenario.goals]
    tol = scenario.mission.goal_tolerance_m
    ordered = scenario.mission.ordered_goals
    pending = list(range(len(goals)))
    times: list[float] = []
    last: tuple[tuple[float, float], float] | None = None
    for d in poses:
        if not pending:
            break
        t = float(d["stamp_s"])
        if t < start_s:
            continue
        xy = (float(d["x_m"]), float(d["y_m"]))
        candidates = pending[:1] if ordered else list(pending)
        for k in candidates:
            if math.hypot(xy[0] - goals[k][0], xy[1] - goals[k][1]) <= tol:
                crossed = t if last is None else disk_entry_time(last[0], last[1], xy, t,
                                                                 goals[k], tol)
                pending.remove(k)
                times.append(max(crossed, start_s))
                if ordered:
                    break  # the next goal counts from the next pose on
        last = (xy, t)
    return tuple(times)


def _gcs_goal_times(run_log: RunLog, start_s: float) -> tuple[float, ...]:
    """When the ground station counted each goal (t): its goal events' ``reached_t_s``, else
    (a log of an older station) their mission time after ``start_s``."""
    out = []
    for e in _events(run_log, "goal"):
        data = e.get("data") if isinstance(e.get("data"), dict) else {}
        t = optional_float(data.get("reached_t_s"))
        mission = optional_float(data.get("mission_time_s"))
        if t is None and mission is not None:
            t = start_s + mission
        if t is not None and math.isfinite(t):
            out.append(t)
    return tuple(out)


def _map_error(run_log: RunLog, field_: ObstacleField) -> tuple[float | None, int | None]:
    maps = run_log.on(MAP_KEY)
    if not maps:
        return None, None
    features = maps[-1].data.get("features") or []
    pts = []
    for f in features:
        try:
            pts.append((float(f["x_m"]), float(f["y_m"])))
        except (KeyError, TypeError, ValueError):
            log.warning("%s: a feature without x_m, y_m (skipped)", MAP_KEY)
    if not pts or not field_.obstacles:
        return None, len(features)
    d = field_.boundary_distances_m(np.array(pts))
    return float(np.sqrt(np.mean(d ** 2))), len(features)


#: the events of the planner's test decisions (see :mod:`gcs.station.openings`)
OPENING_EVENTS = ("test", "opening", "abandoned")


def _openings(run_log: RunLog) -> tuple[tuple[float, str, str], ...]:
    out = []
    for m in run_log.on(EVENTS_KEY):
        kind = m.data.get("kind")
        if kind in OPENING_EVENTS:
            stamp = optional_float(m.data.get("stamp_s"))
            out.append((m.log_time_s if stamp is None else stamp, kind,
                        str(m.data.get("text", ""))))
    return tuple(out)


_R = TypeVar("_R")


def _read_targets(msgs: Sequence[LogMessage], reader: Callable[[Any], _R]
                  ) -> tuple[list[_R], int]:
    """The records ``reader`` makes of the messages' payloads, and how many it refused (each
    logged and skipped)."""
    out, bad = [], 0
    for m in msgs:
        try:
            out.append(reader(m.data))
        except SchemaError as exc:
            bad += 1
            log.warning("%s at t = %.1f s: %s (skipped)", m.topic, m.log_time_s, exc)
    return out, bad


def _target_measures(run_log: RunLog, ugv: str, start_s: float, end_s: float
                     ) -> tuple[tuple[TargetMeasures, ...], int]:
    """The per-target measures of the log (() without target truth) and how many target
    messages were skipped as malformed."""
    samples, bad_truth = _read_targets(run_log.on(TRUTH_TARGETS_KEY), truth_sample_from_json)
    truth, dropped = truth_series(samples)
    if truth is None:
        return (), bad_truth
    looks, bad_looks = _read_targets(
        [m for m in run_log.on(LOOKS_PATTERN) if m.topic not in (TRACKS_KEY, TRUTH_TARGETS_KEY)],
        look_from_json)
    frames, bad_frames = _read_targets(run_log.on(TRACKS_KEY), track_frame_from_json)
    return (target_measures(truth, looks, frames, ugv, start_s, end_s),
            bad_truth + dropped + bad_looks + bad_frames)


def measures(run_log: RunLog) -> RunMeasures:
    """The measures of the run in ``run_log`` (see :class:`RunMeasures`); raises LogError when
    the log holds no readable scenario."""
    scenario = run_log.scenario()
    ugv = _ugv(scenario)
    uav = _uav(scenario)
    poses = _truth_poses(run_log, ugv.name)

    starts = _events(run_log, "start")
    if starts and optional_float(starts[0].get("stamp_s")) is not None:
        start_s = float(starts[0]["stamp_s"])
    elif poses:
        start_s = float(poses[0]["stamp_s"])
    else:
        start_s = 0.0
    ends = _events(run_log, "end")
    end = ends[0] if ends else None
    end_stamp = optional_float(end.get("stamp_s")) if end is not None else None
    if end_stamp is not None:
        end_s = end_stamp
    elif poses:
        end_s = float(poses[-1]["stamp_s"])
    else:
        end_s = run_log.end_s

    span = [d for d in poses if start_s <= float(d["stamp_s"]) <= end_s]
    goal_times = _goal_times(span, scenario, start_s)
    n_goals = len(scenario.goals)
    completion = goal_times[-1] - start_s if n_goals and len(goal_times) == n_goals else None

    obstacles = ObstacleField(scenario.obstacles)
    if span:
        xy = np.array([(float(d["x_m"]), float(d["y_m"])) for d in span])
        path_length = path_length_m(xy)
        clearance = min(obstacles.clearance_m(x, y) for x, y in xy) if obstacles.obstacles \
            else math.inf
        min_clearance: float | None = clearance - ugv.radius_m
    else:
        path_length, min_clearance = 0.0, None

    collisions = _max_collisions(poses)
    uav_poses = _truth_poses(run_log, uav.name) if uav is not None else []
    uav_collisions = _max_collisions(uav_poses) if uav_poses else None
    targets, targets_skipped = _target_measures(run_log, ugv.name, start_s, end_s)
    # with targets, also every one detected and measured by the UGV (docs/design-notes.md)
    targets_met = not scenario.targets or (
        len(targets) == len(scenario.targets) and
        all(t.detected and t.ugv_measured for t in targets))
    success = (completion is not None and completion <= scenario.mission.time_limit_s
               and collisions == 0 and targets_met)
    map_rms, map_features = _map_error(run_log, obstacles)

    data = end.get("data") if end is not None else None
    data = data if isinstance(data, dict) else {}
    reached = data.get("goals_reached")
    return RunMeasures(
        start_s=start_s, goal_times_s=goal_times, goals=n_goals, goals_reached=len(goal_times),
        completion_time_s=completion, collisions=collisions, uav_collisions=uav_collisions,
        min_clearance_m=min_clearance, path_length_m=path_length, success=success,
        map_rms_m=map_rms, map_features=map_features,
        gcs_status=None if end is None else data.get("status"),
        gcs_reason=None if end is None else end.get("text"),
        gcs_goals_reached=reached if isinstance(reached, int) else None,
        gcs_completion_time_s=optional_float(data.get("completion_time_s")),
        end_s=end_s, complete=run_log.complete, problem=run_log.problem,
        openings=_openings(run_log), targets=targets,
        target_messages_skipped=targets_skipped, started=bool(starts),
        gcs_goal_times_s=_gcs_goal_times(run_log, start_s),
        stalled_at_m=point_xy(data.get("stalled_at_m")))


def _fmt(value: float | None, unit: str, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f} {unit}"


def format_measures(m: RunMeasures) -> str:
    """A short table of ``m``, one measure a line; an incomplete log is said first."""
    lines = []
    if not m.complete:  # one line, with the one time the measures read up to
        if m.problem.startswith("the log is damaged"):
            lines.append(f"log damaged: read up to t = {m.end_s:.1f} s, where the damage begins; "
                         "the measures cover only that")
        else:
            lines.append(f"log cut short: its writer did not finish it; read up to t = "
                         f"{m.end_s:.1f} s, the measures cover only that")
    # the goal times as the ground station counted them (what its events and gcs.log say),
    # the truth's beside them where they read differently; the truth's alone without events
    shown = goal_times_text(m.gcs_goal_times_s or m.goal_times_s)
    truth = goal_times_text(m.goal_times_s)
    rows = [
        ("success", "yes" if m.success else "no"),
        ("goals reached", f"{m.goals_reached} of {m.goals}"),
        ("goal times (t)", shown),
    ]
    if m.gcs_goal_times_s and truth != shown:
        rows.append(("  by the truth", truth))
    rows += [
        ("completion time", "-" if m.completion_time_s is None
         else completion_text(m.completion_time_s, m.start_s)),
        ("collisions (ugv)", str(m.collisions)),
        ("collisions (uav)", "-" if m.uav_collisions is None else str(m.uav_collisions)),
        ("min clearance", _fmt(m.min_clearance_m, "m", 3)),
        ("path length", _fmt(m.path_length_m, "m", 2)),
        ("map error (rms)", _fmt(m.map_rms_m, "m", 3)),
        ("map features", "-" if m.map_features is None else str(m.map_features)),
        ("mission span", f"t = {m.start_s:.1f} s to {m.end_s:.1f} s" if m.started
         else "- (the mission did not start)"),
    ]
    if m.gcs_status is None:
        rows.append(("ground station", "no end event"))
    else:
        done = "" if m.gcs_completion_time_s is None else \
            f" in {m.gcs_completion_time_s:.1f} s of mission"
        goals = "?" if m.gcs_goals_reached is None else str(m.gcs_goals_reached)
        rows.append(("ground station", f"{m.gcs_status} ({goals} goals{done}): "
                                       f"{m.gcs_reason or ''}".rstrip(": ")))
    if m.openings:
        rows.append(("test decisions", f"{m.count('test')}: openings confirmed "
                                       f"{m.count('opening')}, abandoned {m.count('abandoned')}"))
    if m.stalled_at_m is not None:
        rows.append(("stalled at", f"({m.stalled_at_m[0]:.2f}, {m.stalled_at_m[1]:.2f})"))
    if m.target_messages_skipped:
        rows.append(("target messages", f"{m.target_messages_skipped} malformed, skipped"))
    width = max(len(name) for name, _ in rows)
    lines.extend(f"{name:<{width}}  {value}" for name, value in rows)
    lines.extend(f"  {stamp:7.1f} s  {text}" for stamp, _, text in m.openings)
    if m.targets:
        lines.extend(_target_table(m.targets, m.start_s))
    return "\n".join(lines)


#: the per-target table's columns: heading, width
_TARGET_COLUMNS = (("target", 6), ("first detection (t)", 19), ("UGV measured (t)", 16),
                   ("tracked (%)", 11), ("track RMS (m)", 13), ("tracks", 6))


def _target_table(targets: Sequence[TargetMeasures], start_s: float) -> list[str]:
    """The line "targets: N detected of M, K measured by the UGV" and a row per target: its
    number (the figure's), the times (t), and the fused tracks that followed it (the ids the
    ground station's events name); "-" where there is none."""
    detected = sum(t.detected for t in targets)
    measured = sum(t.ugv_measured for t in targets)
    lines = [f"targets: {detected} detected of {len(targets)}, {measured} measured by the UGV",
             "  ".join(f"{name:>{w}}" for name, w in _TARGET_COLUMNS)]
    for t in targets:
        cells = (str(target_number(t.index)),
                 "-" if t.first_detection_s is None else f"{start_s + t.first_detection_s:.1f}",
                 "-" if t.ugv_measured_s is None else f"{start_s + t.ugv_measured_s:.1f}",
                 f"{100.0 * t.tracked_fraction:.1f}",
                 "-" if t.track_rmse_m is None else f"{t.track_rmse_m:.3f}",
                 " ".join(str(i) for i in t.track_ids) or "-")
        lines.append("  ".join(f"{c:>{w}}" for c, (_, w) in zip(cells, _TARGET_COLUMNS)))
    return lines


# ============================================================================ CSV
