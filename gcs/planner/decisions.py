"""Test decisions (paper Section II): where the UGV should go to measure, when the map closes
every way to the goal but the UGV's measurements could open one.

The planners inflate each fused feature by r + margin + k sigma_f (:mod:`gcs.planner.cspace`).
A feature the UGV measures ``n`` more times with its sensor's sigma_s would have at most the
Kalman sigma_s / sqrt(n) and the fused map's bias allowance b sigma_s (:mod:`fusion.mapping.obstacle_map`,
(K3)):

    sigma_c = sigma_s sqrt(1 / n + b^2)                                           (T1)

so the *confirmable* C-obstacles inflate it by r + margin + k min(sigma_f, sigma_c). When the
goal is out of reach on the map's C-obstacles, the *route* is the UGV's piece of the
confirmable free space if that reaches the goal, else of the optimistic one (each feature
anywhere within k sigma_f, :func:`~gcs.planner.reach.optimistic_radii`: the UAV's features in
an opening may be noise, which the UGV clears by seeing free ground there, see
:mod:`fusion.mapping.obstacle_map`). The stretches of the route's shortest way that the map's free
space lacks are *gates*; the features whose disks close a gate are its *blocking* features;
the test is to look at them.

Its value is the information it is expected to give: a feature of covariance P that the UGV
measures is left with at most P_c = sigma_c^2 I (T1), so the entropy of its Gaussian position
falls by

    dH = max(0, 1/2 ln(det P / det P_c))   (nats)                                 (T2)

which is 0 once sigma_f is down to what the UGV leaves: a feature measured is not worth looking
at again, and a gate still closed with all its features measured drops out. A *viewpoint* is a
pose (x, y, yaw) in the UGV's free piece whose field of view S (range, width) covers blocking
features; it is chosen to cover the most information, and a test is worth ``info_weight_s``
seconds per nat against its travel time (straight-line distance at the UGV's top speed), the
way the attractive potential (14) weighs a target's information value against the time to
reach it. The narrow forward sensor of the UGV covers part of a gate from one pose; the features
it measured lose their value (T2), so the next test looks at the rest.

Pure: shapely geometry of the map's features, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np
import shapely
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from fusion.mapping.config import MapConfig
from gcs.planner.cspace import CObstacles, CSpaceConfig, disk_radii_m
from gcs.planner.records import PlannerSetup, PlanRequest, TestDecision
from gcs.planner.reach import (free_space, map_free_space, optimistic_radii, piece_of,
                               shortest_way)
from vehicles.geometry import FieldOfView
from vehicles.scenario import SensorSpec

__all__ = ["SAME_GATE_M", "DecisionConfig", "TestDecision", "choose_tests", "information_gain",
           "opening_width_m"]

#: gates this close to each other are the same opening
SAME_GATE_M = 0.6

@dataclass(frozen=True)
class DecisionConfig:
    cspace: CSpaceConfig = field(default_factory=CSpaceConfig)
    #: measurements of a feature the UGV is expected to take from a viewpoint, n of (T1), (T2)
    measurements: int = 10
    #: b of (T1): the fused map's bias allowance, as a fraction of the sensor's sigma
    bias_fraction: float = MapConfig().bias_fraction
    #: viewpoints are tried at these fractions of the sensor's range from a gate
    range_fractions: tuple[float, ...] = (0.3, 0.45, 0.6, 0.75)
    #: and at this many bearings about them
    bearings: int = 24
    #: facing the gate, and turned this far either way from it
    yaw_offsets_rad: tuple[float, ...] = (0.0, math.radians(-20.0), math.radians(20.0))
    #: seconds of travel a nat of expected information is worth
    info_weight_s: float = 30.0
    #: the grid on which the shortest confirmable way is found (m)
    cell_m: float = 0.05
    #: a metre of the way outside the confirmable free space (through features that may be
    #: noise) costs this many more: the way crosses a closed wall only where it is thin
    unconfirmable_penalty: float = 10.0
    #: poses on the way into a closed stretch are tried over its last this many grid cells,
    #: every ``mouth_step`` of them, facing the way ``mouth_ahead`` cells on
    mouth_cells: int = 12
    mouth_step: int = 2
    mouth_ahead: int = 6


def information_gain(covariances_m2: np.ndarray, sigma_c_m: float) -> np.ndarray:
    """(T2) for each feature's covariance (N, 2, 2), measured down to ``sigma_c_m`` (T1);
    shape (N,), nats."""
    cov = np.asarray(covariances_m2, dtype=float).reshape(-1, 2, 2)
    # dH = max(0, 1/2 ln(det P / det P_c)), P_c = sigma_c^2 I (a micro-nat is rounding)
    gain = 0.5 * np.log(np.linalg.det(cov) / sigma_c_m ** 4)
    return np.where(gain > 1e-6, gain, 0.0)


def choose_tests(setup: PlannerSetup, request: PlanRequest, sensor: SensorSpec,
                 config: DecisionConfig | None = None, map_free: BaseGeometry | None = None,
                 map_way_found: bool | None = None) -> list[TestDecision]:
    """The tests worth making for the request's next goal, best first (see the module
    docstring): none when the map already reaches the goal, or when not even the optimistic
    map does. ``map_free``: the map's free space (its disks of r + margin + k sigma_f, as
    :func:`~gcs.planner.reach.free_space` makes it), and ``map_way_found``: whether the
    shortest way through the UGV's piece of it on a grid of ``config.cell_m`` reaches the goal,
    when the caller has them already."""
    config = config or DecisionConfig()
    if request.next_goal >= len(setup.goals_m):
        return []
    pts = np.asarray(request.map_points_m, dtype=float).reshape(-1, 2)
    cov = np.asarray(request.map_covariances_m2, dtype=float).reshape(-1, 2, 2)
    cs = config.cspace
    # (T1) sigma_c = sigma_s sqrt(1 / n + b^2)
    sigma_c = sensor.sigma_m * math.sqrt(1.0 / config.measurements + config.bias_fraction ** 2)
    known_m = setup.radius_m + cs.margin_m
    radii = disk_radii_m(setup.radius_m, cov, cs)
    if map_free is None:
        map_free = map_free_space(setup, request, cs)
    conf_free = free_space(setup, pts, disk_radii_m(setup.radius_m, cov, cs, sigma_c), known_m)
    goal = Point(setup.goals_m[request.next_goal])
    tol = setup.goal_tolerance_m
    mine = piece_of(map_free, request.ugv_xy_m)
    route = piece_of(free_space(setup, pts, optimistic_radii(setup, cov, cs.k_sigma, sigma_c),
                                setup.radius_m), request.ugv_xy_m)
    if mine is None or route is None or route.distance(goal) > tol:
        return []
    goal_xy = setup.goals_m[request.next_goal]
    if map_way_found is None:
        map_way_found = shortest_way(mine, request.ugv_xy_m, goal_xy, tol,
                                     config.cell_m) is not None
    if map_way_found:
        return []  # the map leaves a way (a sliver narrower than the grid's cells is none)
    gain = information_gain(cov, sigma_c)
    # the sector in which the UGV's scans both measure a feature and can see its ground free
    # (:func:`~vehicles.sensors.seen_free`: k sigma_s and half a map cell short of the range)
    clear_m = cs.k_sigma * sensor.sigma_m + MapConfig().cell_m * math.sqrt(0.5)
    fov = FieldOfView(sensor.range_m - clear_m, sensor.fov_rad)
    decisions = []
    way = shortest_way(route, request.ugv_xy_m, goal_xy, tol, config.cell_m, conf_free,
                       config.unconfirmable_penalty)
    for lo, hi in _closures(way, map_free):
        closed_m = way[lo:hi]
        blocking = _blocking(pts, radii, closed_m)
        if not len(blocking):
            continue
        gate = closed_m.mean(axis=0)
        best = _viewpoint(pts[blocking], gain[blocking], gate, _mouth(way, lo, config), mine,
                          fov, request.ugv_xy_m, config)
        if best is None:
            continue
        xy, yaw, inside = best
        info = float(gain[blocking][inside].sum())
        if info <= 0.0:
            continue  # its features are measured as far as the UGV can: nothing to learn
        travel_s = math.dist(xy, request.ugv_xy_m) / setup.max_speed_mps
        width = opening_width_m(pts, closed_m, setup.size_m)
        # the width the map asks for: a disk of r + margin + k sigma_f on each side
        needed = 2.0 * float(np.median(radii[blocking]))
        decisions.append(TestDecision(xy, yaw, (float(gate[0]), float(gate[1])), blocking,
                                      blocking[inside], info, travel_s,
                                      config.info_weight_s * info - travel_s, closed_m,
                                      width, needed))
    return sorted(decisions, key=lambda d: -d.value_s)


def opening_width_m(points_m: np.ndarray, closed_m: np.ndarray,
                    size_m: tuple[float, float]) -> float:
    """The width of the opening a gate's stretch ``closed_m`` (K, 2) runs through, as the map's
    features ``points_m`` (N, 2) measure it: the features within reach of the stretch are split
    by the side of it they lie on (the normal of its chord), and the width is the least distance
    between a feature on one side and one on the other (or the arena's edge, for a side with
    none)."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
    closed = np.asarray(closed_m, dtype=float).reshape(-1, 2)
    centre = closed.mean(axis=0)
    chord = closed[-1] - closed[0]
    if np.hypot(*chord) < 1e-9:
        chord = np.array([1.0, 0.0])
    normal = np.array([-chord[1], chord[0]]) / np.hypot(*chord)
    # the features within a few metres of the gate: the two sides of this opening
    near = pts[np.hypot(*(pts - centre).T) < 2.0] if len(pts) else pts
    side = (near - centre) @ normal
    left, right = near[side > 0], near[side <= 0]
    w, h = size_m

    def to_edge(group: np.ndarray) -> float:
        # the least distance from the group to the arena's edge, along the normal's way out
        return float(np.min(np.minimum.reduce([group[:, 0], w - group[:, 0], group[:, 1],
                                                h - group[:, 1]])))

    if len(left) and len(right):
        d = np.hypot(left[:, None, 0] - right[None, :, 0], left[:, None, 1] - right[None, :, 1])
        return float(d.min())
    if len(left) or len(right):
        return to_edge(left if len(left) else right)
    return math.inf


def _closures(way: np.ndarray | None, map_free: BaseGeometry) -> list[tuple[int, int]]:
    """The stretches ``way[lo:hi]`` of a way (K, 2) that the map's free space lacks, in order
    from its start, as (lo, hi); none without a way."""
    if way is None:
        return []
    closed = ~shapely.contains_xy(map_free, way[:, 0], way[:, 1])
    # contiguous stretches of closed cells along the way
    edges = np.flatnonzero(np.diff(np.r_[0, closed.astype(np.int8), 0]))
    return [(int(lo), int(hi)) for lo, hi in zip(edges[::2], edges[1::2])]


def _mouth(way: np.ndarray, lo: int, config: DecisionConfig) -> list[tuple[np.ndarray, float]]:
    """Poses on the way (K, 2) up to where its closed stretch starts at ``lo``: every
    ``mouth_step`` of its last ``mouth_cells`` points, facing along the way (to the point
    ``mouth_ahead`` cells on): the UGV driving into the opening as far as the map lets it,
    looking down its channel (or, :func:`_viewpoint`, at a corner of it). Each (xy (2,),
    yaw)."""
    poses = []
    for k in range(max(0, lo - config.mouth_cells), lo, config.mouth_step):
        ahead = way[min(len(way) - 1, k + config.mouth_ahead)]
        poses.append((way[k], math.atan2(ahead[1] - way[k][1], ahead[0] - way[k][0])))
    return poses


def _blocking(pts: np.ndarray, radii_m: np.ndarray, closed_m: np.ndarray) -> np.ndarray:
    """Indices of the features whose map disk covers a point of ``closed_m`` (K, 2)."""
    if not len(pts):
        return np.empty(0, dtype=np.int64)
    d = np.min(np.hypot(pts[:, None, 0] - closed_m[None, :, 0],
                        pts[:, None, 1] - closed_m[None, :, 1]), axis=1)
    return np.flatnonzero(d < radii_m)


def _viewpoint(pts: np.ndarray, gain: np.ndarray, gate_xy: np.ndarray,
               mouth: list[tuple[np.ndarray, float]], mine: BaseGeometry, fov: FieldOfView,
               ugv_xy: tuple[float, float], config: DecisionConfig
               ) -> tuple[tuple[float, float], float, np.ndarray] | None:
    """The pose in ``mine`` whose field of view holds the most of the ``gain`` of a gate's
    blocking features ``pts`` (M, 2) (the nearest to the UGV of equals); its (x, y), yaw and
    which of the features it holds (bool (M,)), or None when no pose holds any. Poses are
    tried about the gate at ``gate_xy`` (2,) and about the features' centroid, each facing
    either of them or turned ``yaw_offsets_rad`` from the gate: the narrow sensor may see
    both sides of a narrow opening at once, or one side of a wider one; and at the ``mouth``
    poses (:func:`_mouth`), which reach into an opening deeper than the sensor's range."""
    best, best_key = None, None
    for xy, yaws in _poses(pts, gate_xy, mouth, mine, fov, config):
        for yaw in yaws:
            inside = fov.contains(xy[0], xy[1], yaw, pts)
            if not inside.any():
                continue
            key = (float(gain[inside].sum()), -math.dist(xy, ugv_xy))
            if best_key is None or key > best_key:
                best, best_key = (xy, yaw, inside), key
    return best


def _poses(pts: np.ndarray, gate_xy: np.ndarray, mouth: list[tuple[np.ndarray, float]],
           mine: BaseGeometry, fov: FieldOfView, config: DecisionConfig
           ) -> Iterator[tuple[tuple[float, float], list[float]]]:
    """The candidate poses of :func:`_viewpoint`, each a place in ``mine`` and its yaws: the
    ``mouth`` poses first, then those about the gate and about the features' centroid."""
    for xy_a, along in mouth:
        xy = (float(xy_a[0]), float(xy_a[1]))
        if not mine.contains(Point(xy)):
            continue
        # down the way, or toward a blocking feature in reach (the corners of the opening)
        d = pts - xy_a
        reach = np.hypot(d[:, 0], d[:, 1]) <= fov.range_m
        yield xy, [along, *np.arctan2(d[reach, 1], d[reach, 0]).tolist()]
    aims = (np.asarray(gate_xy, dtype=float), pts.mean(axis=0))
    for centre in aims:
        for fraction in config.range_fractions:
            reach_m = fraction * fov.range_m
            for k in range(config.bearings):
                bearing = 2.0 * math.pi * k / config.bearings
                xy = (float(centre[0] + reach_m * math.cos(bearing)),
                      float(centre[1] + reach_m * math.sin(bearing)))
                if not mine.contains(Point(xy)):
                    continue
                to_gate = math.atan2(aims[0][1] - xy[1], aims[0][0] - xy[0])
                to_mass = math.atan2(aims[1][1] - xy[1], aims[1][0] - xy[0])
                yield xy, [to_mass, *(to_gate + d for d in config.yaw_offsets_rad)]


def approach(test: TestDecision, from_xy: np.ndarray, cob: CObstacles, look_m: float
             ) -> np.ndarray:
    """The last points of the path of ``test`` from ``from_xy``, (K, 2), so that the rover,
    which turns to each waypoint, ends facing what the test looks at: a leg of ``look_m`` (or
    half of it) into the viewpoint along its heading, else one out of it as long as C-free
    allows, else the viewpoint alone (the C-obstacles as ``cob``)."""
    view = np.asarray(test.viewpoint_xy_m, dtype=float)
    heading = np.array([math.cos(test.yaw_rad), math.sin(test.yaw_rad)])
    for length in (look_m, look_m / 2):
        before = view - length * heading
        if cob.segments_free(np.array([from_xy, before]), np.array([before, view])).all():
            return np.vstack([before, view])
    for length in (look_m, look_m / 2):
        after = view + length * heading
        if cob.segments_free(np.array([from_xy, view]), np.array([view, after])).all():
            return np.vstack([view, after])
    return view[None]
