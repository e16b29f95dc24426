"""What a run hears of the mission on the bus while it flies (:class:`Follower`): the ground
station's events and the rover's true poses, for the progress lines and the summary."""

from __future__ import annotations

import math
import threading
import time
from typing import Any


from vehicles.geometry import path_length_m

class Follower:
    """What the run shows and sums up, from the bus: the ground station's events and the UGV's
    true poses (path length, collisions), taken on zenoh's threads."""

    def __init__(self, ugv: str) -> None:
        self.ugv = ugv
        self.lock = threading.Lock()
        self.malformed = 0
        self.events: list[dict[str, Any]] = []
        self.pose: dict[str, Any] | None = None
        self.collisions = 0
        #: the rover's true positions as they came: (t, x, y)
        self.track: list[tuple[float, float, float]] = []
        self.started_s: float | None = None
        self.ended_s: float | None = None
        self.first_stamp_s: float | None = None
        self.first_wall_s: float | None = None
        self.last_stamp_s: float | None = None
        self.last_wall_s: float | None = None

    def on_event(self, key: str, obj: dict[str, Any]) -> None:
        with self.lock:
            self.events.append(obj)
            if obj.get("kind") == "start" and self.started_s is None:
                self.started_s = float(obj.get("stamp_s", 0.0))
            if obj.get("kind") == "end" and self.ended_s is None:
                self.ended_s = float(obj.get("stamp_s", 0.0))

    def on_pose(self, key: str, obj: dict[str, Any]) -> None:
        try:
            x, y, t = float(obj["x_m"]), float(obj["y_m"]), float(obj["stamp_s"])
            collisions = int(obj["collisions"])
        except (KeyError, TypeError, ValueError, OverflowError):
            self.malformed += 1  # counted; the run's progress goes on without it
            return
        wall = time.monotonic()
        with self.lock:
            # the clock counts from the first pose after simulated t = 0 (before the common
            # epoch the vehicles wait at t = 0)
            if self.first_stamp_s is None and t > 0.0:
                self.first_stamp_s, self.first_wall_s = t, wall
            self.last_stamp_s, self.last_wall_s = t, wall
            self.track.append((t, x, y))
            self.pose = {"x_m": x, "y_m": y, "stamp_s": t}
            self.collisions = max(self.collisions, collisions)

    def path_length_m(self) -> float:
        """The rover's path from the mission's start to its end (as replay measures it)."""
        with self.lock:
            start = self.started_s if self.started_s is not None else math.inf
            end = self.ended_s if self.ended_s is not None else math.inf
            track = sorted(p for p in self.track if start <= p[0] <= end)
        return path_length_m([(x, y) for _, x, y in track])

    def goal_times_s(self) -> list[float]:
        """When each goal was reached (t), from the ground station's goal events."""
        with self.lock:
            return [float(e["data"]["reached_t_s"]) for e in self.events
                    if e.get("kind") == "goal" and isinstance(e.get("data"), dict)
                    and isinstance(e["data"].get("reached_t_s"), (int, float))]

    def end_event(self) -> dict[str, Any] | None:
        with self.lock:
            return next((e for e in self.events if e.get("kind") == "end"), None)

    def progress(self, goals: int) -> str:
        with self.lock:
            reached = sum(1 for e in self.events if e.get("kind") == "goal")
            pose = self.pose
        if pose is None:
            return "waiting for the vehicles"
        return (f"t={pose['stamp_s']:6.1f} s  goals {reached}/{goals}  "
                f"ugv ({pose['x_m']:.2f}, {pose['y_m']:.2f})")

    def achieved_realtime_factor(self) -> float:
        """Simulated seconds per wall second of the rover's true poses as they arrived."""
        with self.lock:
            if self.first_stamp_s is None or self.last_wall_s == self.first_wall_s:
                return math.nan
            return (self.last_stamp_s - self.first_stamp_s) / (self.last_wall_s -
                                                               self.first_wall_s)
