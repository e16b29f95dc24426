"""A vehicle's own position reports in a log, and how its track kept to the mission.

The ground station mirrors every MAVLink message it takes onto the bus, so a run's log holds
each vehicle's own GLOBAL_POSITION_INT reports (for ArduPilot's SITL: its EKF's estimate, as a
real vehicle's would be). :func:`position_reports` reads them into the arena's frame;
:func:`check_track` says whether the track passed every goal in order within the tolerance,
how near the straight segments between two reports came to the true obstacles, and how fast the
vehicle went. Pure: a log in, numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from shapely.geometry import LineString, Point

from vehicles.frames import geodetic_to_enu
from vehicles.scenario import Scenario

from gcs.log.mcaplog import RunLog

__all__ = ["TrackCheck", "check_track", "position_reports"]


def position_reports(log: RunLog, vehicle: str) -> np.ndarray:
    """The vehicle's GLOBAL_POSITION_INT reports as the ground station took them: (N, 4) rows
    of (t_s, x_m, y_m, ground speed m/s) in the arena's ENU frame, in time order."""
    origin = log.scenario().world.origin
    rows = []
    for m in log.on("coopnav/gcs/mavlink/*/GLOBAL_POSITION_INT"):
        d = m.data
        if d.get("direction") != "in" or d.get("vehicle") != vehicle:
            continue
        f = d.get("fields", {})
        if not f.get("lat") and not f.get("lon"):
            continue  # no position yet (before the first fix)
        try:
            x, y, _ = geodetic_to_enu(origin, f["lat"] * 1e-7, f["lon"] * 1e-7)
            rows.append((float(d["stamp_s"]), x, y, math.hypot(f["vx"], f["vy"]) / 100.0))
        except (KeyError, TypeError, ValueError):
            continue
    out = np.array(rows, dtype=float).reshape(-1, 4)
    return out[np.argsort(out[:, 0], kind="stable")]


@dataclass(frozen=True)
class TrackCheck:
    #: per goal in order, the closest the track of reports (straight between two) came to it
    #: after it had passed the previous goal (m)
    goal_distances_m: tuple[float, ...]
    #: whether every goal came within the tolerance, in order
    goals_in_order: bool
    #: the least distance from a segment between two reports to a true obstacle, less the
    #: vehicle's radius (m; negative: the disk went into one)
    min_clearance_m: float
    #: the fastest reported ground speed (m/s)
    max_speed_mps: float


def check_track(reports: np.ndarray, scenario: Scenario, vehicle: str,
                goals_m: Sequence[tuple[float, float]] | None = None,
                margin_m: float = 0.0) -> TrackCheck:
    """How the track ``reports`` (:func:`position_reports`) kept to ``scenario``'s mission: a
    goal counts as passed within its tolerance plus ``margin_m`` (the straight segment between
    two reports cuts a turn short, or runs wide of it, by a few cm at 4 Hz)."""
    spec = scenario.vehicles[vehicle]
    goals = list(goals_m if goals_m is not None else [g.position_m for g in scenario.goals])
    tolerance = scenario.mission.goal_tolerance_m + margin_m
    xy = reports[:, 1:3]
    distances, start, in_order = [], 0, True
    for goal in goals:
        if start >= len(xy):
            distances.append(math.inf)
            in_order = False
            continue
        d = _segment_distances(xy[start:], goal)
        hit = np.nonzero(d <= tolerance)[0]
        distances.append(float(d.min()))
        if len(hit):
            start += int(hit[0])
        else:
            in_order = False
    polygons = [ob.polygon() for ob in scenario.obstacles]
    clearance = math.inf
    for a, b in zip(xy[:-1], xy[1:]):
        segment = LineString([tuple(a), tuple(b)]) if tuple(a) != tuple(b) else Point(tuple(a))
        for poly in polygons:
            clearance = min(clearance, segment.distance(poly) - spec.radius_m)
    speed = float(reports[:, 3].max()) if len(reports) else 0.0
    return TrackCheck(tuple(distances), in_order, clearance, speed)


def _segment_distances(xy: np.ndarray, point: Sequence[float]) -> np.ndarray:
    """The distance from ``point`` to each segment from report k to report k + 1 (the last
    report alone for the last); (N,)."""
    p = np.asarray(point, dtype=float)
    a, b = xy, np.vstack([xy[1:], xy[-1:]])
    ab = b - a
    # t = clip((p - a) . (b - a) / |b - a|^2, 0, 1); the nearest point a + t (b - a)
    length2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    t = np.clip(((p - a) * ab).sum(axis=1) / length2, 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * ab - p).T)
