"""A vehicle's simulated sensors: obstacle scans and looks for targets from a pose, at the
sensor's rate, with the random streams of the vehicle.

:class:`Sensing` is what a :class:`~sitl.vehicle.simvehicle.SimVehicle` carries, and what
``coopnav sensors`` runs for a vehicle coopnav does not simulate (ArduPilot's SITL, a real
vehicle): the UAV's downward footprint (wide, coarse) or the UGV's forward range sensor
(narrow, accurate) of :mod:`vehicles.sensors`, the detection model of :mod:`vehicles.detection`
for targets, and the disk of the vehicle against the true obstacles. Pure: a pose and a time
in, scans, looks and contacts out; the random numbers come from the generators passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from vehicles.detection import TargetScan, detect
from vehicles.geometry import ObstacleField
from vehicles.scenario import Scenario, VehicleKind, VehicleSpec
from vehicles.sensors import (DOWNWARD_FOOTPRINT, FORWARD_RANGE, Boundaries, FootprintSensor,
                              RangeSensor, Scan, cast_rays)
from sitl.vehicle.targets import TargetTruth

__all__ = ["Contact", "ContactWatch", "Sensing", "detect_rng", "sight_blocked", "vehicle_rng"]

#: (x, y, z, yaw_rad) in the arena's ENU frame
Pose = tuple[float, float, float, float]
#: a contact ends once the disk is this much farther than its radius from the obstacle
CONTACT_CLEAR_M = 0.01


def vehicle_rng(seed: int, sysid: int) -> np.random.Generator:
    """The random numbers of the vehicle of ``sysid`` in a mission of ``seed``: the same in the
    harness, a vehicle process and ``coopnav sensors``, so that all fly the same."""
    return np.random.default_rng([seed, sysid])


def detect_rng(seed: int, sysid: int) -> np.random.Generator:
    """The random numbers of the target detections of the vehicle of ``sysid`` in a mission of
    ``seed``: a stream apart from :func:`vehicle_rng`, the same wherever the sensors run."""
    return np.random.default_rng([seed, sysid, 0x7A46])


def sight_blocked(boundaries: Boundaries, origin_m: tuple[float, float],
                  points_m: np.ndarray) -> np.ndarray:
    """Which sight lines from ``origin_m`` to ``points_m`` (K, 2) an obstacle boundary crosses
    before the point: a ray cast to each (:func:`~vehicles.sensors.cast_rays`) hits nearer than
    the point; bool (K,). The ground sensor's occlusion of targets."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if not len(pts):
        return np.zeros(0, dtype=bool)
    dx, dy = pts[:, 0] - origin_m[0], pts[:, 1] - origin_m[1]
    dist = np.hypot(dx, dy)
    ranges, _ = cast_rays(origin_m, np.arctan2(dy, dx), float(dist.max()), boundaries)
    return ranges < dist


class Sensing:
    """The sensors of the scenario's vehicle ``spec``: what it scans and looks for, and when.

    ``rng`` draws the scans' noise; ``detect_rng`` the detections (needed with ``targets``).
    """

    def __init__(self, spec: VehicleSpec, scenario: Scenario, rng: np.random.Generator,
                 targets: TargetTruth | None = None,
                 detect_rng: np.random.Generator | None = None) -> None:
        if targets is not None and detect_rng is None:
            raise ValueError("a vehicle among targets needs its detect_rng")
        self.spec = spec
        self.rng = rng
        self.targets = targets
        self.detect_rng = detect_rng
        self.boundaries = Boundaries.from_obstacles(scenario.obstacles)
        self.copter = spec.kind is VehicleKind.QUADROTOR
        if self.copter:
            self.sensor: RangeSensor | FootprintSensor = FootprintSensor(spec.sensor,
                                                                         self.boundaries)
            self.sensor_name = DOWNWARD_FOOTPRINT
            # the downward footprint is a full circle, for targets as for obstacles
            self.target_sensor = replace(spec.sensor, fov_rad=2.0 * math.pi)
        else:
            self.sensor = RangeSensor(spec.sensor)
            self.sensor_name = FORWARD_RANGE
            self.target_sensor = spec.sensor
        self.scan_period_s = 1.0 / spec.sensor.rate_hz
        self.next_scan_s = self.scan_period_s
        self.scan_seq = 0
        self.target_scan_seq = 0
        self.scans: list[Scan] = []  # taken by the owner with take_scans()
        self.target_scans: list[TargetScan] = []  # taken with take_target_scans()

    def due(self, t_s: float) -> bool:
        """Whether a reading is due at ``t_s``."""
        return t_s + 1e-9 >= self.next_scan_s

    def sense(self, t_s: float, pose: Pose) -> None:
        """The reading due at ``t_s`` from ``pose``: a scan, and a look when there are targets;
        the next one a period on (or a period after ``t_s``, for a caller that fell behind)."""
        self.next_scan_s += self.scan_period_s
        if self.next_scan_s <= t_s:
            self.next_scan_s = t_s + self.scan_period_s
        self.scans.append(self.scan(t_s, pose))
        if self.targets is not None:
            self.target_scans.append(self.target_scan(t_s, pose))

    def scan(self, t_s: float, pose: Pose) -> Scan:
        """One reading of the sensor at ``pose`` and time ``t_s``."""
        x, y, z, yaw = pose
        if isinstance(self.sensor, RangeSensor):
            reading = self.sensor.measure(x, y, yaw, self.boundaries, self.rng)
        else:
            reading = self.sensor.measure(x, y, yaw, self.rng)
        self.scan_seq += 1
        view = (self.spec.sensor.range_m, self.spec.sensor.fov_rad) \
            if isinstance(self.sensor, RangeSensor) else None
        return Scan(self.spec.name, self.sensor_name, self.scan_seq, round(t_s, 6),
                    (x, y, z, yaw), self.spec.sensor.sigma_m, reading.points_m, view)

    def take_scans(self) -> list[Scan]:
        """The scans made since the last call, oldest first."""
        out, self.scans = self.scans, []
        return out

    def target_scan(self, t_s: float, pose: Pose) -> TargetScan:
        """One look for the targets at ``pose`` and ``t_s``: the rover's forward sector with
        obstacles in the way occluding, the quadrotor's downward footprint (a full circle,
        nothing in the way). Draws from ``detect_rng`` only; made with no detection too (the
        look says where the targets were not)."""
        if self.targets is None or self.detect_rng is None:
            raise ValueError(f"{self.spec.name} has no targets to look for")
        x, y, z, yaw = pose
        centres_m, _ = self.targets.state_at(t_s)
        occluded = None if self.copter else partial(sight_blocked, self.boundaries)
        points, truth = detect((x, y, yaw), self.target_sensor, centres_m,
                               self.targets.radii_m, self.detect_rng, occluded)
        self.target_scan_seq += 1
        sensor = self.target_sensor
        return TargetScan(self.spec.name, self.sensor_name, self.target_scan_seq,
                          round(t_s, 6), (x, y, z, yaw), sensor.sigma_m,
                          (sensor.range_m, sensor.fov_rad), points, truth)

    def take_target_scans(self) -> list[TargetScan]:
        """The target scans made since the last call, oldest first."""
        out, self.target_scans = self.target_scans, []
        return out


@dataclass(frozen=True)
class Contact:
    """The vehicle's disk met true obstacles: when, where, which (indices)."""

    t_s: float
    pos_m: tuple[float, float]
    obstacles: tuple[int, ...]


class ContactWatch:
    """The disk of radius ``radius_m`` against the true ``obstacles`` as it moves: a contact
    counts once, until the disk is CONTACT_CLEAR_M clear again. Between two positions the
    straight segment is checked, sampled at a quarter of the radius (a vehicle followed at a
    few hertz moves centimetres between its reports)."""

    def __init__(self, obstacles: ObstacleField, radius_m: float) -> None:
        self.obstacles, self.radius_m = obstacles, radius_m
        self.in_contact = False
        self.contacts: list[Contact] = []
        self._last: tuple[float, float] | None = None

    def update(self, t_s: float, x_m: float, y_m: float) -> Contact | None:
        """The disk moved to (x, y) at ``t_s``; the new contact, if it began."""
        last = self._last or (x_m, y_m)
        self._last = (x_m, y_m)
        steps = max(1, int(math.ceil(math.hypot(x_m - last[0], y_m - last[1]) /
                                     (0.25 * self.radius_m))))
        for i in range(1, steps + 1):
            px = last[0] + (x_m - last[0]) * i / steps
            py = last[1] + (y_m - last[1]) * i / steps
            hits = self.obstacles.colliding(px, py, self.radius_m)
            if hits and not self.in_contact:
                self.in_contact = True
                contact = Contact(t_s, (px, py), tuple(hits))
                self.contacts.append(contact)
                return contact
            if not hits and self.in_contact and not self.obstacles.colliding(
                    px, py, self.radius_m + CONTACT_CLEAR_M):
                self.in_contact = False
        return None
