"""``coopnav bench sitl``: how fast each SITL vehicle process can run and still fly the same.

For each vehicle and each speedup, one ``coopnav sitl`` process flies the 4-waypoint mission
against the ground-station client over loopback UDP. The position at each MISSION_ITEM_REACHED
(LOCAL_POSITION_NED streamed every physics step) is compared with the run at the lowest speedup;
the highest speedup whose mission completes with the same reached positions (within 1 cm) is
reported with the process's CPU share (CPU seconds / wall seconds).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from vehicles.clock import SimClock
from vehicles.scenario import VehicleKind, load_scenario
from gcs.station.link import EndpointLink
from vehicles.geometry import ObstacleField
from fusion.mapping.kernels import warm_up
from fusion.mapping.obstacle_map import ObstacleMap
from fusion.mapping.config import MapConfig
from fusion.mapping.policy import Policy
from gcs.planner.cspace import CSpaceConfig, feature_sigma_m
from gcs.station.mavclient import ClientGroup, VehicleClient
from gcs.station.exchanges import VehicleError
from gcs.station.missionitems import waypoints_from_enu
from sitl.sim.harness import Harness
from sitl.run.launcher import ProcessGroup, free_port, sitl_argv
from sitl.vehicle.simvehicle import DEFAULT_DT_S

BENCH_WAYPOINTS_M = ((1.0, 2.0), (2.2, 4.5), (3.8, 2.4), (1.5, 2.0))
SAME_POSITION_M = 0.01


@dataclass
class SpeedupResult:
    vehicle: str
    speedup: float
    completed: bool
    reached_m: list[tuple[float, float]] = field(default_factory=list)
    max_deviation_m: float | None = None
    same: bool = False
    cpu_share: float = math.nan
    realtime_factor: float = math.nan
    error: str = ""


def fly_once(scenario_name: str, kind: VehicleKind, speedup: float) -> SpeedupResult:
    """One process, one 4-waypoint mission at ``speedup``."""
    scenario = load_scenario(scenario_name)
    spec = scenario.vehicle_of_kind(kind)
    alt = spec.altitude_m or 0.0
    port = free_port()
    clock = SimClock(speedup, time.time())
    result = SpeedupResult(spec.name, speedup, completed=False)
    reached_pos: dict[int, tuple[float, float]] = {}
    pending: list[int] = []

    def on_message(msg) -> None:
        if msg.get_type() == "MISSION_ITEM_REACHED":
            pending.append(msg.seq)
        elif msg.get_type() == "LOCAL_POSITION_NED" and pending:
            for seq in pending:
                reached_pos.setdefault(seq, (msg.y, msg.x))
            pending.clear()

    with ProcessGroup() as procs:
        proc = procs.start(spec.name, sitl_argv(kind, scenario_name, 1,
                                                f"udpout:127.0.0.1:{port}", speedup,
                                                clock.epoch_wall_s, gcs_timeout_s=30.0))
        wall0, cpu_start = time.monotonic(), None
        with EndpointLink(f"udpin:127.0.0.1:{port}", clock) as link:
            client = VehicleClient(link, sysid=1)
            client.add_listener(on_message)
            try:
                client.wait_heartbeat(timeout_s=max(20.0, 10.0 * speedup))
                cpu_start, wall0, sim0 = proc.cpu_seconds(), time.monotonic(), clock.now()
                client.upload_mission(waypoints_from_enu(scenario.world.origin, BENCH_WAYPOINTS_M,
                                                         alt))
                client.set_message_interval("LOCAL_POSITION_NED", DEFAULT_DT_S)
                if kind is VehicleKind.QUADROTOR:
                    client.take_off_to(alt)
                else:
                    client.arm()
                client.set_mode("AUTO")
                client.wait_reached(range(1, 5), timeout_s=scenario.mission.time_limit_s)
                client.poll(0.1)
                result.completed = len(reached_pos) == 4
            except VehicleError as exc:
                result.error = str(exc)
            wall = time.monotonic() - wall0
            if cpu_start is not None and wall > 0:
                result.cpu_share = (proc.cpu_seconds() - cpu_start) / wall
                result.realtime_factor = (clock.now() - sim0) / wall
    result.reached_m = [reached_pos[s] for s in sorted(reached_pos)]
    return result


def bench_sitl(scenario_name: str, speedups: Sequence[float], json_path: Path | None) -> int:
    results: list[SpeedupResult] = []
    summary = {}
    for kind in (VehicleKind.QUADROTOR, VehicleKind.ROVER):
        reference: list[tuple[float, float]] | None = None
        best = None
        for k in sorted(speedups):
            r = fly_once(scenario_name, kind, k)
            if r.completed and reference is None:
                reference = r.reached_m
            if r.completed and reference is not None:
                r.max_deviation_m = max(math.dist(a, b) for a, b in zip(r.reached_m, reference))
                r.same = r.max_deviation_m <= SAME_POSITION_M
            if r.same:
                best = r
            results.append(r)
            _print_row(r)
        summary[kind.value] = {"max_speedup": best.speedup if best else None,
                               "cpu_share": best.cpu_share if best else None}
    print()
    print(f"{'vehicle':10s} {'max speedup':>12s} {'CPU share there':>16s}")
    for name, s in summary.items():
        ms = "none" if s["max_speedup"] is None else f"{s['max_speedup']:g}x"
        cpu = "-" if s["cpu_share"] is None else f"{100 * s['cpu_share']:.0f}%"
        print(f"{name:10s} {ms:>12s} {cpu:>16s}")
    if json_path is not None:
        json_path.write_text(json.dumps({"summary": summary,
                                         "runs": [asdict(r) for r in results]}, indent=2))
    return 0


def _print_row(r: SpeedupResult) -> None:
    dev = "-" if r.max_deviation_m is None else f"{100 * r.max_deviation_m:.2f} cm"
    status = "same" if r.same else ("different" if r.completed else "failed")
    print(f"{r.vehicle:4s} speedup {r.speedup:6g}x  {status:9s} deviation {dev:>9s}  "
          f"CPU {100 * r.cpu_share:5.1f}%  achieved {r.realtime_factor:6.1f}x"
          f"{'  (' + r.error + ')' if r.error else ''}", flush=True)


# ------------------------------------------------------------------------------------------
# coopnav bench fusion

#: The UAV's pass: over every obstacle of ``paper`` at 2 m.
FUSION_UAV_ROUTE_M = ((2.6, 1.2), (5.0, 1.5), (8.6, 1.4), (8.0, 4.5), (5.4, 4.5), (5.4, 7.5),
                      (7.4, 7.9), (3.4, 7.4), (1.5, 5.0))
#: The UGV's pass afterwards: collision-free, facing rectangle 0, the C-shape's open side and
#: the circle on the way.
FUSION_UGV_ROUTE_M = ((1.6, 1.2), (1.6, 2.3), (3.6, 2.3), (4.1, 4.5), (4.1, 5.8), (3.4, 6.6),
                      (2.2, 6.0))


@dataclass
class FusionBench:
    scans: int
    points: int
    features: int
    rmse_kalman_m: float
    rmse_last_m: float
    crlb_m: float
    #: the same figures for features made by associating each point with the *true* boundary
    #: nearest it: what the best association by position could reach on these scans
    rmse_truth_association_m: float
    crlb_truth_association_m: float
    points_per_s: float
    collisions: int
    #: the features' bias against their published covariance (K3, with its bias allowance)
    bias: "FeatureBias"
    #: the same, for the features of each set of vehicles ("uav", "ugv", "uav+ugv")
    bias_by_source: "dict[str, FeatureBias]"
    #: and against the Kalman part of the covariance alone (what the C-space had before)
    bias_kalman: "FeatureBias | None" = None
    #: per true obstacle (by its index in the scenario): where the map's error is
    by_obstacle: "list[ObstacleError]" = field(default_factory=list)


@dataclass(frozen=True)
class ObstacleError:
    """The features nearest one true obstacle: how many, and their RMS distance to its
    boundary, for the Kalman map and for the truth association."""

    obstacle: int
    kind: str
    features: int
    rmse_kalman_m: float
    truth_features: int
    rmse_truth_association_m: float


def obstacle_errors(scenario, truth: ObstacleField, kalman_m: np.ndarray,
                    truth_m: np.ndarray) -> list[ObstacleError]:
    """:class:`ObstacleError` of each obstacle, from the Kalman features ``kalman_m`` (N, 2)
    and the truth association's ``truth_m`` (M, 2), each counted at its nearest boundary."""
    def per_obstacle(points: np.ndarray) -> dict[int, tuple[int, float]]:
        index, _ = truth.boundary_coordinates_m(points)
        d = truth.boundary_distances_m(points)
        return {int(k): (int(np.count_nonzero(index == k)),
                         float(np.sqrt(np.mean(d[index == k] ** 2)))) for k in set(index)}
    mine, best = per_obstacle(kalman_m), per_obstacle(truth_m)
    return [ObstacleError(k, type(ob).__name__.removesuffix("Obstacle").lower(),
                          *mine.get(k, (0, math.nan)), *best.get(k, (0, math.nan)))
            for k, ob in enumerate(scenario.obstacles)]


@dataclass(frozen=True)
class FeatureBias:
    """How far the fused features sit inside the true obstacles, against what their covariance
    says: what the C-space margin has to cover."""

    features: int
    #: the deepest a feature sits inside a true obstacle (m); 0 when none is inside
    max_inside_m: float
    #: features farther from the true boundary than ``k_sigma`` sigma_f (either side)
    beyond_k_sigma: int
    k_sigma: float
    #: the margin beyond r + k sigma_f that every feature inside an obstacle needs for its
    #: C-obstacle to reach r beyond the true boundary: max(depth inside - k sigma_f, 0)
    margin_needed_m: float
    #: the C-space's margin in force, for comparison
    margin_m: float


def feature_bias(points_m: np.ndarray, cov_m2: np.ndarray, truth: ObstacleField,
                 config: CSpaceConfig | None = None) -> FeatureBias:
    """The bias figures of a map's features, ``points_m`` (N, 2) with covariances ``cov_m2``
    (N, 2, 2), against the true obstacles.

    A feature at depth d inside an obstacle is inflated by r + margin + k sigma_f, so its
    C-obstacle ends r + (margin + k sigma_f - d) beyond the true boundary: the rover can graze
    unless margin >= d - k sigma_f.
    """
    config = config or CSpaceConfig()
    pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
    sigma = feature_sigma_m(cov_m2)  # as the C-space has it
    d = truth.boundary_distances_m(pts)
    inside = np.array([truth.clearance_m(x, y) == 0.0 for x, y in pts], dtype=bool)
    depth = np.where(inside, d, 0.0)
    needed = np.maximum(depth - config.k_sigma * sigma, 0.0)
    return FeatureBias(len(pts), float(depth.max(initial=0.0)),
                       int(np.count_nonzero(d > config.k_sigma * sigma)), config.k_sigma,
                       float(needed.max(initial=0.0)), config.margin_m)


def fusion_passes(scenario_name: str = "paper"):
    """A UAV pass, then a UGV pass, in the deterministic harness; returns (scenario, scans,
    collisions)."""
    scenario = load_scenario(scenario_name)
    h = Harness(scenario)
    group, clients = ClientGroup.connect({n: h.link(n) for n in ("uav", "ugv")}, 5.0)
    uav, ugv = clients["uav"], clients["ugv"]
    origin = scenario.world.origin
    uav.upload_mission(waypoints_from_enu(origin, FUSION_UAV_ROUTE_M, 2.0))
    uav.take_off_to(2.0)
    h.vehicles["uav"].take_scans()
    h.vehicles["ugv"].take_scans()
    uav.set_mode("AUTO")
    group.wait_until(lambda: len(set(uav.state.reached)) >= len(FUSION_UAV_ROUTE_M), 300.0,
                     "the UAV pass")
    scans = h.vehicles["uav"].take_scans()
    ugv.upload_mission(waypoints_from_enu(origin, FUSION_UGV_ROUTE_M, 0.0))
    ugv.arm()
    h.vehicles["ugv"].take_scans()
    ugv.set_mode("AUTO")
    group.wait_until(lambda: len(set(ugv.state.reached)) >= len(FUSION_UGV_ROUTE_M), 400.0,
                     "the UGV pass")
    scans += h.vehicles["ugv"].take_scans()
    return scenario, scans, len(h.vehicles["ugv"].collisions)


def truth_association(scans, truth: ObstacleField, config: MapConfig) -> tuple[float, float]:
    """RMS distance to the true boundary, and the Cramer-Rao figure, of the features of
    :func:`truth_features`."""
    return _rms_and_crlb(truth, *truth_features(scans, truth, config))


def _rms_and_crlb(truth: ObstacleField, est_m: np.ndarray, sigma_m: np.ndarray
                  ) -> tuple[float, float]:
    """RMS distance of features ``est_m`` (M, 2) to the true boundary, and the RMS of their
    sigmas ``sigma_m`` (M,): the Cramer-Rao figure."""
    d = truth.boundary_distances_m(est_m)
    return float(np.sqrt(np.mean(d ** 2))), float(np.sqrt(np.mean(sigma_m ** 2)))


def truth_features(scans, truth: ObstacleField, config: MapConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The positions (M, 2) and sigmas (M,) of the published features formed with the truth:
    every measured point joins the bin of ``config.feature_spacing_m`` of arc length
    along the true boundary nearest it, and each bin's estimate is the information-weighted
    mean of its points (K1), published under the map's confirmation rule.

    No estimator that associates measurements by their measured position can do better than
    this association (it knows where the boundaries are); where noise bands overlap it still
    cuts them off at the midline, which the Cramer-Rao figure sigma / sqrt(n) does not count.
    """
    with_points = [s for s in scans if len(s.points_m)]
    pts = np.vstack([s.points_m for s in with_points])
    weight = np.concatenate([np.full(len(s.points_m), 1.0 / s.sigma_m ** 2)
                             for s in with_points])
    index, arc_m = truth.boundary_coordinates_m(pts)
    bins = np.column_stack([index, np.floor(arc_m / config.feature_spacing_m)])
    _, inverse = np.unique(bins, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    info = np.bincount(inverse, weights=weight)
    est = np.column_stack([np.bincount(inverse, weights=weight * pts[:, j]) for j in (0, 1)])
    est /= info[:, None]
    sigma = 1.0 / np.sqrt(info)
    confirmed = (np.bincount(inverse) >= config.min_count) & \
        (sigma <= config.max_sigma_m + 1e-12)
    return est[confirmed], sigma[confirmed]


def bench_fusion(json_path: Path | None) -> int:
    scenario, scans, collisions = fusion_passes()
    truth = ObstacleField(scenario.obstacles)
    rmse, crlb, rate, n_features, bias, bias_by_source = {}, 0.0, 0.0, 0, None, {}
    bias_kalman, kalman_m = None, np.empty((0, 2))
    warm_up()  # the throughput is of the fusion, not of loading its kernels
    for policy in (Policy.KALMAN, Policy.LAST):
        fmap = ObstacleMap(policy)
        t0 = time.process_time()
        for scan in scans:
            fmap.apply(scan)
        pts, cov = fmap.points()
        elapsed = time.process_time() - t0
        d = truth.boundary_distances_m(pts)
        rmse[policy] = float(np.sqrt(np.mean(d ** 2)))
        if policy is Policy.KALMAN:
            feats = fmap.features()
            kalman = np.array([f.kalman_covariance_m2 for f in feats]).reshape(-1, 2, 2)
            # sigma / sqrt(n) of each feature is sqrt(trace(P_K) / 2) of its Kalman estimate
            # (the covariance less the bias allowance of (K3))
            crlb = float(np.sqrt(np.mean(np.trace(kalman, axis1=1, axis2=2) / 2)))
            bias_kalman = feature_bias(pts, kalman, truth, CSpaceConfig(margin_m=0.15))
            rate = fmap.points_applied / elapsed
            n_features, kalman_m = len(pts), pts
            sources = np.array(["+".join(f.sources) for f in feats])
            bias = feature_bias(pts, cov, truth)
            bias_by_source = {name: feature_bias(pts[sources == name], cov[sources == name],
                                                 truth) for name in sorted(set(sources))}
    truth_m, truth_sigma = truth_features(scans, truth, MapConfig())
    rmse_truth, crlb_truth = _rms_and_crlb(truth, truth_m, truth_sigma)
    result = FusionBench(len(scans), sum(len(s.points_m) for s in scans), n_features,
                         rmse[Policy.KALMAN], rmse[Policy.LAST], crlb, rmse_truth, crlb_truth,
                         rate, collisions, bias, bias_by_source, bias_kalman,
                         obstacle_errors(scenario, truth, kalman_m, truth_m))
    _print_fusion(scenario.name, result)
    if json_path is not None:
        json_path.write_text(json.dumps(asdict(result), indent=2))
    return 0


def _print_fusion(scenario_name: str, result: FusionBench) -> None:
    print(f"fusion on {scenario_name}: a UAV pass then a UGV pass, {result.scans} scans, "
          f"{result.points} points, {result.features} features")
    print(f"{'':24s}{'kalman':>10s}{'last':>10s}{'CRLB':>10s}{'truth-assoc':>13s}"
          f"{'its CRLB':>10s}")
    print(f"{'RMS to true boundary':24s}{result.rmse_kalman_m:9.3f}m{result.rmse_last_m:9.3f}m"
          f"{result.crlb_m:9.3f}m{result.rmse_truth_association_m:12.3f}m"
          f"{result.crlb_truth_association_m:9.3f}m")
    print(f"kalman / truth-association  "
          f"{result.rmse_kalman_m / result.rmse_truth_association_m:5.2f}  (at most 1.4, goal 1.2)")
    print(f"kalman / last  {result.rmse_kalman_m / result.rmse_last_m:5.2f}  (goal <= 0.5)")
    print(f"kalman / CRLB  {result.rmse_kalman_m / result.crlb_m:5.2f}  (goal <= 1.5)")
    print(f"truth-association / its CRLB  "
          f"{result.rmse_truth_association_m / result.crlb_truth_association_m:5.2f}  "
          f"(the best association by position, with the true boundaries known)")
    print(f"throughput     {result.points_per_s:,.0f} points/s on one core (goal >= 50,000)")
    k = result.bias_kalman
    print(f"bias, Kalman covariance alone: {k.beyond_k_sigma} of {k.features} features farther "
          f"than {k.k_sigma:g} sigma_f from the true boundary; margin {k.margin_needed_m:.3f} m "
          f"needed (the C-space's was {k.margin_m:.2f} m)")
    b = result.bias
    print("with the bias allowance (K3):")
    print(f"bias           deepest feature {b.max_inside_m:.3f} m inside an obstacle; "
          f"{b.beyond_k_sigma} of {b.features} features farther than {b.k_sigma:g} sigma_f "
          f"from the true boundary")
    print(f"margin         {b.margin_needed_m:.3f} m needed beyond r + {b.k_sigma:g} sigma_f "
          f"(the C-space's: {b.margin_m:.2f} m)")
    for name, one in result.bias_by_source.items():
        print(f"  {name + ' features':22s}{one.features:4d}: deepest {one.max_inside_m:.3f} m "
              f"inside, {one.beyond_k_sigma:3d} beyond {one.k_sigma:g} sigma_f, margin "
              f"needed {one.margin_needed_m:.3f} m")
    print("per obstacle (features at their nearest true boundary):")
    print(f"  {'obstacle':16s}{'features':>9s}{'kalman':>9s}{'truth':>7s}{'truth-assoc':>13s}"
          f"{'ratio':>7s}")
    for e in result.by_obstacle:
        print(f"  {f'{e.obstacle} {e.kind}':16s}{e.features:9d}{e.rmse_kalman_m:8.3f}m"
              f"{e.truth_features:7d}{e.rmse_truth_association_m:12.3f}m"
              f"{e.rmse_kalman_m / e.rmse_truth_association_m:7.2f}")
