"""A whole mission in the deterministic harness: both vehicles with their sensors, the fused map,
the planner and the mission manager stepping together in one process on one fixed clock.

The parts are the ones the multi-process system runs: the SITL vehicles (:mod:`sitl.vehicle`)
behind the real MAVLink codec, the ground station's clients and :class:`~gcs.manager.
MissionManager`, and :class:`~fusion.obstacle_map.ObstacleMap` fed every scan, its map handed to
the planner as often as the manager replans on it. Truth (collisions, clearance, the path
driven) is read from the simulated vehicles, never by the planner.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from fusion.kernels import warm_up as warm_up_map
from fusion.obstacle_map import ObstacleMap
from gcs.manager import ManagerConfig, MapSnapshot, MissionManager, MissionStatus
from gcs.mavclient import ClientGroup
from gcs.planner import OraclePlanner, PlannerKind, PlannerSetup, make_planner
from gcs.planner import warm_up as warm_up_planner
from sitl.harness import Harness
from vehicles.scenario import Scenario, VehicleKind

CONTROL_PERIOD_S = 0.2
#: the fused map is extracted for the planner at most this often: the manager replans on a
#: changed map at most once a second, so extracting it more often would feed nobody
MAP_PERIOD_S = ManagerConfig().replan_period_s


@dataclass
class MissionResult:
    """One mission's measures (DESIGN section 7)."""

    scenario: str
    planner: str
    success: bool
    reason: str
    goals: int
    goals_reached: int
    completion_time_s: float | None
    oracle_time_s: float
    collisions: int
    min_clearance_m: float
    path_length_m: float
    sim_s: float
    wall_s: float
    replan_ms: list[float] = field(default_factory=list)
    roadmap_nodes: int = 0
    roadmap_edges: int = 0
    stalled_at_m: tuple[float, float] | None = None
    goal_times_s: list[float] = field(default_factory=list)
    #: how far the UAV was ahead of the UGV along the UGV's current path, each control period
    uav_lead_m: list[float] = field(default_factory=list)

    @property
    def realtime_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.inf

    @property
    def time_ratio(self) -> float | None:
        if self.completion_time_s is None or self.oracle_time_s <= 0:
            return None
        return self.completion_time_s / self.oracle_time_s


def run_mission(scenario: Scenario, planner_kind: PlannerKind | str, seed: int | None = None,
                with_uav: bool = True, oracle: OraclePlanner | None = None,
                config: ManagerConfig | None = None) -> MissionResult:
    """Fly one mission of ``scenario`` with the planner of ``planner_kind``."""
    # the compiled kernels' one-time load in this process is not part of the mission
    warm_up_map()
    warm_up_planner()
    wall0 = time.perf_counter()
    kind = PlannerKind(planner_kind)
    oracle = oracle or OraclePlanner.for_scenario(scenario)
    uav_name = scenario.vehicle_of_kind(VehicleKind.QUADROTOR).name
    ugv_spec = scenario.vehicle_of_kind(VehicleKind.ROVER)
    harness = Harness(scenario, seed)
    names = [ugv_spec.name] + ([uav_name] if with_uav else [])
    if not with_uav:
        harness.vehicles[uav_name].sensing = False
    group, clients = ClientGroup.connect({n: harness.link(n) for n in names}, 5.0)
    setup = PlannerSetup.from_scenario(scenario, ugv_spec.name)
    planner = oracle if kind is PlannerKind.ORACLE else make_planner(kind, setup)
    fused = ObstacleMap(planner.map_policy) if planner.map_policy is not None else None
    if fused is None:
        for vehicle in harness.vehicles.values():
            vehicle.sensing = False  # nobody would read the scans
    uav_spec = scenario.vehicles[uav_name]
    manager = MissionManager(setup, planner, scenario.world.origin, group,
                             clients[ugv_spec.name], clients.get(uav_name),
                             uav_spec.altitude_m or 2.0, scenario.mission.time_limit_s, config)
    ugv = harness.vehicles[ugv_spec.name]
    truth = ugv.obstacles  # the true obstacles the simulated rover collides with
    uav = harness.vehicles[uav_name] if with_uav else None
    manager.start()
    for vehicle in harness.vehicles.values():
        vehicle.take_scans()  # what was sensed before the start is not part of the mission
    snapshot, last_map_s, version = MapSnapshot.empty(), -math.inf, 0
    pending = False
    leads: list[float] = []
    # the least clearance of the UGV's centre; the least of the UGV's own is that less its
    # radius (subtraction rounds monotonically, so that is the least of the differences)
    min_centre_clearance = math.inf
    path_length = 0.0
    last_xy = ugv.nav().pos_enu_m[:2]
    while manager.running:
        group.spin(CONTROL_PERIOD_S)
        # the vehicles' scans into the fused map, the map to the planner at its rate
        for vehicle in harness.vehicles.values():
            for scan in vehicle.take_scans():
                pending |= fused.apply(scan) and len(scan.points_m) > 0
        if fused is not None and pending and harness.t_s - last_map_s >= MAP_PERIOD_S - 1e-9:
            points, covariances = fused.points()
            version += 1
            snapshot = MapSnapshot(points, covariances, version)
            last_map_s, pending = harness.t_s, False
        manager.tick(harness.t_s, snapshot)
        # truth, for the measures only
        xy = ugv.nav().pos_enu_m[:2]
        path_length += math.dist(xy, last_xy)
        last_xy = xy
        # measured exactly only where it can lower the minimum
        min_centre_clearance = min(min_centre_clearance,
                                   truth.clearance_m(*xy, within_m=min_centre_clearance))
        if uav is not None and manager.plan is not None and manager.running:
            path = manager.path  # set out once per plan, not once per period
            leads.append(path.project(uav.nav().pos_enu_m[:2]) - path.project(xy))
    record = manager.record
    wall = time.perf_counter() - wall0
    return MissionResult(
        scenario=scenario.name, planner=kind.value,
        success=record.status is MissionStatus.SUCCEEDED and not ugv.collisions,
        reason=record.reason if not ugv.collisions else
        f"{record.reason}; {len(ugv.collisions)} collision(s)",
        goals=len(scenario.goals), goals_reached=len(record.goals_reached),
        completion_time_s=record.completion_time_s, oracle_time_s=oracle.time_s,
        collisions=len(ugv.collisions),
        min_clearance_m=min_centre_clearance - ugv_spec.radius_m,
        path_length_m=path_length, sim_s=harness.t_s, wall_s=wall,
        replan_ms=list(record.replan_ms), roadmap_nodes=record.roadmap_nodes,
        roadmap_edges=record.roadmap_edges, stalled_at_m=record.stalled_at_m,
        goal_times_s=[t for _, t in record.goals_reached], uav_lead_m=leads)

