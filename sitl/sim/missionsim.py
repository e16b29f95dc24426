"""A whole mission in the deterministic harness: both vehicles with their sensors, the fused map,
the planner and the mission manager stepping together in one process on one fixed clock.

The parts are the ones the multi-process system runs: the SITL vehicles (:mod:`sitl.vehicle.simvehicle`)
behind the real MAVLink codec, the ground station's clients and :class:`~gcs.station.manager.
MissionManager`, and :class:`~fusion.mapping.obstacle_map.ObstacleMap` fed every scan, its map handed to
the planner as often as the manager replans on it. Truth (collisions, clearance, the path
driven) is read from the simulated vehicles, never by the planner.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from vehicles.clock import round_time_s
from vehicles.scenario import Scenario, VehicleKind
from fusion.fuser import Fuser
from fusion.mapping.kernels import warm_up as warm_up_map
from fusion.bus.schemas import MAP_KEY, TRACKS_KEY
from gcs.log.targets import (TargetMeasures, TrackFrame, TruthSeries, target_measures,
                             track_frame_from_json)
from gcs.station.missionrecords import ManagerConfig, MissionStatus
from gcs.planner.planners import OraclePlanner, warm_up as warm_up_planner
from gcs.planner.kinds import PlannerKind
from gcs.station.core import Station, StationConfig
from sitl.sim.harness import Harness
from sitl.vehicle.process import TRUTH_PERIOD_S
from sitl.vehicle.targets import TargetTruth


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
    #: the planner's test decisions, and the openings they confirmed and abandoned
    tests: int = 0
    openings_confirmed: int = 0
    openings_abandoned: int = 0
    #: per target of the scenario: its detection, the UGV's measurement and its tracking
    targets: tuple[TargetMeasures, ...] = ()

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
    """Fly one mission of ``scenario`` with the planner of ``planner_kind``.

    The rounds are those of ``coopnav run``'s lockstep clock: in each, the vehicles take what
    the ground station sent in earlier rounds and step a quantum, the fusion node takes the
    scans of earlier rounds, and the ground station takes the telemetry and maps of earlier
    rounds; what any of them sends is handled in the next round.
    """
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
    station = Station(scenario, kind, {n: harness.link(n) for n in names},
                      StationConfig(manager=config))
    if kind is PlannerKind.ORACLE:
        station.manager.planner = station.planner = oracle
    policy = station.planner.map_policy
    fuser = Fuser(policy) if policy is not None else None
    station.prepare()
    manager = station.manager
    ugv = harness.vehicles[ugv_spec.name]
    truth = ugv.obstacles  # the true obstacles the simulated rover collides with
    uav = harness.vehicles[uav_name] if with_uav else None
    scans: list = []  # sensed in the last round, fused in this one
    looks: list = []  # likewise the target scans
    maps: list[dict] = []  # put out in the last round, read by the ground station in this one
    tracks: list[dict] = []
    target_log = TargetLog(harness.target_truth)
    leads: list[float] = []
    # the least clearance of the UGV's centre; the least of the UGV's own is that less its
    # radius (subtraction rounds monotonically, so that is the least of the differences)
    min_centre_clearance = math.inf
    path_length = 0.0
    last_xy = ugv.nav().pos_enu_m[:2]
    index = 0
    while manager.running:
        t0 = round_time_s(index)
        index += 1
        inbound = {n: harness.link(n).take() for n in names}
        # the vehicles: a quantum from t0, with what the ground station sent before
        harness.run_to(round_time_s(index))
        sensed = [scan for name in sorted(harness.vehicles)
                  for scan in harness.vehicles[name].take_scans()]
        looked = [look for name in sorted(harness.vehicles)
                  for look in harness.vehicles[name].take_target_scans()]
        # the fusion node: the scans of the last round, by vehicle (as by key on the bus)
        new_maps, new_tracks = [], []
        if fuser is not None:
            for scan in sorted(scans, key=lambda s: s.vehicle):
                fuser.apply(scan)
            for look in sorted(looks, key=lambda s: s.vehicle):
                fuser.apply_targets(look)
            new_maps = [fuser.take_map(t0)] if fuser.due(t0) else []
            new_tracks = [fuser.take_tracks(t0)] if fuser.tracks_due(t0) else []
        scans, looks = sensed, looked
        target_log.add(harness.t_s, looked, new_tracks)
        # the ground station: the telemetry, the maps and the tracks of the last round
        for obj in maps:
            station.maps.on_map(MAP_KEY, obj)
        for obj in tracks:
            station.tracks.on_tracks(TRACKS_KEY, obj)
        maps, tracks = new_maps, new_tracks
        station.step(t0, inbound)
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
    start_s = manager.goals.start_s
    measures = target_log.measures(ugv_spec.name, start_s,
                                   start_s + (record.end_s or harness.t_s - start_s))
    targets_met = all(m.detected and m.ugv_measured for m in measures)
    return MissionResult(
        scenario=scenario.name, planner=kind.value,
        success=record.status is MissionStatus.SUCCEEDED and not ugv.collisions and targets_met,
        reason=record.reason if not ugv.collisions else
        f"{record.reason}; {len(ugv.collisions)} collision(s)",
        goals=len(scenario.goals), goals_reached=len(record.goals_reached),
        completion_time_s=record.completion_time_s, oracle_time_s=oracle.time_s,
        collisions=len(ugv.collisions),
        min_clearance_m=min_centre_clearance - ugv_spec.radius_m,
        path_length_m=path_length, sim_s=harness.t_s, wall_s=wall,
        replan_ms=list(record.replan_ms), roadmap_nodes=record.roadmap_nodes,
        roadmap_edges=record.roadmap_edges, stalled_at_m=record.stalled_at_m,
        goal_times_s=[t for _, t in record.goals_reached], uav_lead_m=leads,
        tests=manager.openings.tests, openings_confirmed=manager.openings.confirmed,
        openings_abandoned=manager.openings.abandoned, targets=measures)


class TargetLog:
    """What the measures of the targets are computed from, gathered as a run's log holds it:
    the targets' truth every TRUTH_PERIOD_S, every target scan, and the tracks put out."""

    def __init__(self, truth: TargetTruth | None) -> None:
        self.truth = truth
        self.t_s: list[float] = []
        self.xy_m: list = []
        self.looks: list = []
        self.frames: list[TrackFrame] = []
        self._due_s = 0.0

    def add(self, t_s: float, looks: list, tracks: list[dict]) -> None:
        if self.truth is None:
            return
        if t_s + 1e-9 >= self._due_s:
            self.t_s.append(t_s)
            self.xy_m.append(self.truth.state_at(t_s)[0])
            self._due_s += TRUTH_PERIOD_S
        self.looks += looks
        self.frames += [track_frame_from_json(obj) for obj in tracks]

    def measures(self, ugv: str, start_s: float, end_s: float) -> tuple[TargetMeasures, ...]:
        if self.truth is None or not self.t_s:
            return ()
        series = TruthSeries(np.array(self.t_s), np.array(self.xy_m), self.truth.radii_m)
        return target_measures(series, self.looks, self.frames, ugv, start_s, end_s)
