"""The robotic sensors' target measurement model (paper Section III-A, (10)).

A target can be measured only when the sensor's field of view S_i intersects its geometry T_l
(and, for a sensor that looks along sight lines, when no obstacle blocks the line to it); then it
is detected with a probability that falls with range (the sensor characteristics lambda_i of the
scenario's sensor table), and a detection reports the target's position displaced by
N(0, sigma^2 I). False alarms appear at a stated rate per scan, uniform over the field of view.

Pure and vectorised with numpy: a detection scan is a function of (pose, targets, rng) only, and
the same seed gives the same detections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from vehicles.geometry import FieldOfView
from vehicles.scenario import SensorSpec

#: Which sight lines are blocked: given the sensor's (x_m, y_m) and points (K, 2), a bool (K,)
#: array, True where an obstacle lies between the sensor and the point.
Occlusion = Callable[[tuple[float, float], np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class TargetScan:
    """One look of a sensor for targets, as shared on the bus (``coopnav/<vehicle>/targets``).

    ``pose`` is the sensor's (x_m, y_m, z_m, yaw_rad) when it looked; ``view`` its
    (range_m, fov_rad) (the UAV's downward footprint: (range, 2 pi)); ``points_m`` (D, 2) the
    detected target positions; ``true_target`` (D,) the index of the target each detection came
    from, -1 for a false alarm (simulation bookkeeping, never sent on the bus). ``seq``
    increases by one per target scan of a vehicle. A look with no detection says the targets
    were not seen in its view.
    """

    vehicle: str
    sensor: str
    seq: int
    stamp_s: float
    pose: tuple[float, float, float, float]
    sigma_m: float
    view: tuple[float, float]
    points_m: np.ndarray
    true_target: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))

    def same_as(self, other: "TargetScan") -> bool:
        """The same look: every field but the simulation's ``true_target`` bookkeeping."""
        return (self.vehicle, self.sensor, self.seq, self.stamp_s, self.pose, self.sigma_m,
                self.view) == (other.vehicle, other.sensor, other.seq, other.stamp_s,
                               other.pose, other.sigma_m, other.view) \
            and np.array_equal(self.points_m, other.points_m)


def fov_intersects(x_m: float, y_m: float, yaw_rad: float, range_m: float, fov_rad: float,
                   targets_xy_m: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
    """Whether the field of view (a sector of ``range_m`` and full angle ``fov_rad`` about
    ``yaw_rad`` from (x, y); a full disk for ``fov_rad`` >= 2 pi) intersects each target's disk
    (centres (T, 2), radii (T,)): the S_i cap T_l != empty condition of (10); bool (T,)."""
    return FieldOfView(range_m, fov_rad).intersects_disks(x_m, y_m, yaw_rad, targets_xy_m,
                                                          radii_m)


def detection_probability(range_m: np.ndarray, sensor: SensorSpec) -> np.ndarray:
    """The probability of detecting a target in view at horizontal ``range_m`` (T,); (T,).

    Linear from ``p_detect_near`` at zero range to ``p_detect_far`` at the sensor's range R,
    and ``p_detect_far`` beyond it (a disk can be in view with its centre out of range).
    """
    r = np.asarray(range_m, dtype=float)
    # p_d(r) = p_near + (p_far - p_near) * min(r / R, 1)
    return sensor.p_detect_near + (sensor.p_detect_far - sensor.p_detect_near) \
        * np.minimum(r / sensor.range_m, 1.0)


def sample_in_sector(x_m: float, y_m: float, yaw_rad: float, range_m: float, fov_rad: float,
                     uniforms: np.ndarray) -> np.ndarray:
    """Points uniform over the area of the sector (a disk for ``fov_rad`` >= 2 pi) from pairs of
    uniforms on [0, 1) (N, 2); (N, 2). The radius is R sqrt(u_0) (the area within r grows as
    r^2), the bearing yaw + fov (u_1 - 1/2)."""
    u = np.asarray(uniforms, dtype=float).reshape(-1, 2)
    r = range_m * np.sqrt(u[:, 0])
    bearing = yaw_rad + min(fov_rad, 2.0 * math.pi) * (u[:, 1] - 0.5)
    return np.column_stack([x_m + r * np.cos(bearing), y_m + r * np.sin(bearing)])


def detect(pose: tuple[float, float, float], sensor: SensorSpec, targets_xy_m: np.ndarray,
           radii_m: np.ndarray, rng: np.random.Generator,
           occluded: Occlusion | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One look of ``sensor`` from ``pose`` (x_m, y_m, yaw_rad) at the targets (centres (T, 2),
    radii (T,)), the measurement model (10): returns (points (D, 2), true target (D,), -1 for a
    false alarm).

    A target can be measured when the field of view intersects its disk and, with
    ``occluded``, the sight line to its centre is clear; it is then detected with probability
    p_d(range) (:func:`detection_probability`, range the horizontal distance to its centre) and
    reported at its centre + N(0, sigma^2 I). False alarms: Poisson(``false_alarms_per_scan``)
    points uniform over the field of view's area.

    The draws, always in this order: T uniforms (one per target, in view or not), a (D_true, 2)
    normal for the detections in target order, the Poisson count K of false alarms, (K, 2)
    uniforms for their places, and a permutation of the D = D_true + K points (so that the
    order of the points says nothing of which are true).
    """
    x, y, yaw = (float(v) for v in pose)
    c = np.asarray(targets_xy_m, dtype=float).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(radii_m, dtype=float), (len(c),))
    in_view = fov_intersects(x, y, yaw, sensor.range_m, sensor.fov_rad, c, radii)
    if occluded is not None and in_view.any():
        in_view[in_view] = ~np.asarray(occluded((x, y), c[in_view]), dtype=bool)
    range_m = np.hypot(c[:, 0] - x, c[:, 1] - y)
    u = rng.random(len(c))
    # (10): Pr(detected) = p_d(r) if S_i cap T_l != empty (and in sight), else 0
    seen = np.flatnonzero(in_view & (u < detection_probability(range_m, sensor)))
    # m = x_l + N(0, sigma^2 I)
    points = c[seen] + rng.normal(0.0, sensor.sigma_m, (len(seen), 2))
    n_false = int(rng.poisson(sensor.false_alarms_per_scan))
    false_pts = sample_in_sector(x, y, yaw, sensor.range_m, sensor.fov_rad,
                                 rng.random((n_false, 2)))
    all_pts = np.vstack([points, false_pts])
    truth = np.concatenate([seen, np.full(n_false, -1)]).astype(np.int64)
    order = rng.permutation(len(all_pts))
    return all_pts[order], truth[order]
