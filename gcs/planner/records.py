"""The planners' records: their kinds, what a planner is built from (:class:`PlannerSetup`),
asked (:class:`PlanRequest`) and answers (:class:`Plan`, with the test it makes:
:class:`TestDecision`), and the error of a planner that cannot be built. The planners themselves are in :mod:`gcs.planner.planners`, which re-exports these.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gcs.planner.cspace import DiskCTarget
from gcs.planner.kinds import PlannerKind
from gcs.planner.roadmap import polyline_length_m
from gcs.planner.targets import ConeCTarget, TargetMotion, TrackEstimate
from vehicles.scenario import Obstacle, Scenario, SensorSpec

__all__ = ["Plan", "PlanError", "PlanRequest", "PlannerKind", "PlannerSetup", "TestDecision"]


class PlanError(ValueError):
    """A planner that cannot be built for this setup (an unknown kind, no path at all)."""


@dataclass(frozen=True)
class PlannerSetup:
    """What a planner knows before the run: the arena, the UGV's radius and speed, the goals
    in order with their tolerance, the obstacles known beforehand, the UGV's sensor (the
    one its test decisions measure with; None: no test decisions), and the targets to be
    found: how many, and the bounds of their motion model (None: no targets)."""

    size_m: tuple[float, float]
    radius_m: float
    max_speed_mps: float
    goals_m: tuple[tuple[float, float], ...]
    goal_tolerance_m: float
    known_obstacles: tuple[Obstacle, ...] = ()
    sensor: SensorSpec | None = None
    n_targets: int = 0
    target_motion: TargetMotion | None = None

    @classmethod
    def from_scenario(cls, scenario: Scenario, vehicle: str = "ugv") -> "PlannerSetup":
        spec = scenario.vehicles[vehicle]
        known = tuple(scenario.obstacles[i] for i in scenario.mission.known_obstacles)
        targets = scenario.targets
        motion = TargetMotion(max(t.speed_mps[1] for t in targets),
                              min(t.dwell_s[0] for t in targets),
                              max(t.radius_m for t in targets)) if targets else None
        return cls(scenario.world.size_m, spec.radius_m, spec.max_speed_mps,
                   tuple(g.position_m for g in scenario.goals),
                   scenario.mission.goal_tolerance_m, known, spec.sensor, len(targets), motion)

    def targets(self) -> tuple[DiskCTarget, ...]:
        return tuple(DiskCTarget(g, self.goal_tolerance_m) for g in self.goals_m)


@dataclass(frozen=True, eq=False)
class PlanRequest:
    """The UGV's position, the index of its next goal, the fused map: feature positions
    (N, 2) and covariances (N, 2, 2), from the policy the planner asks for, the fused target
    tracks the planner may pursue, and a search pattern's point to sweep to."""

    ugv_xy_m: tuple[float, float]
    next_goal: int
    map_points_m: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    map_covariances_m2: np.ndarray = field(default_factory=lambda: np.empty((0, 2, 2)))
    tracks: tuple[TrackEstimate, ...] = ()
    #: once every goal is reached and no target is pursued: the point to search at next (a
    #: fixed pattern's, or the UGV's own search; None: none)
    sweep_xy_m: tuple[float, float] | None = None


@dataclass(frozen=True, eq=False)
class TestDecision:
    """One test: drive to ``viewpoint_xy_m`` facing ``yaw_rad`` and measure.

    ``blocking`` are the indices (into the request's map) of the features whose disks close the
    gate at ``gate_xy_m``, the stretch ``closed_m`` (K, 2) of the shortest confirmable way;
    ``covered`` those of them the viewpoint's field of view holds; ``info_nats`` their expected
    information (T2); ``travel_s`` the straight-line time to the viewpoint; ``value_s`` =
    info_weight_s info_nats - travel_s; ``width_m`` the opening as the map measures it
    (:func:`opening_width_m`) and ``needed_m`` the width the map's inflation asks of it."""

    viewpoint_xy_m: tuple[float, float]
    yaw_rad: float
    gate_xy_m: tuple[float, float]
    blocking: np.ndarray
    covered: np.ndarray
    info_nats: float
    travel_s: float
    value_s: float
    closed_m: np.ndarray
    width_m: float
    needed_m: float

    __test__ = False  # a record, not a test case


@dataclass(frozen=True, eq=False)
class Plan:
    """A planner's answer.

    ``path_m`` (K, 2) starts at the UGV and runs through every remaining goal;
    ``goal_vertices`` gives the index in it of each of those goals. A planner that steers by
    velocity (``potential``) also gives ``velocity_enu_mps``. ``reachable`` is False when the
    next goal cannot be reached on the current map: the path then ends where it stops, or, when
    the planner made a test decision (``test``), at the viewpoint the UGV measures from. A plan
    that pursues a target track (``pursuit``, its id) runs to where the UGV's sensor meets it
    and holds no goal; ``ctargets`` are the C-targets of the tracks it weighed.
    """

    path_m: np.ndarray
    goal_vertices: tuple[int, ...]
    reachable: bool
    velocity_enu_mps: tuple[float, float] | None = None
    roadmap_nodes: int = 0
    roadmap_edges: int = 0
    sweeps: int = 0
    test: TestDecision | None = None
    pursuit: int | None = None
    ctargets: tuple[ConeCTarget, ...] = ()

    @property
    def length_m(self) -> float:
        return polyline_length_m(self.path_m)
