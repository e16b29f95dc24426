"""Targets in the planner: their information value and C-targets (paper Section IV,
Definition 4.1, Proposition 4.2), and the value of pursuing one.

- :func:`information_value` H_l of a track: the expected entropy reduction of its position from
  one more measurement by the UGV's sensor (sigma_z), a linear-Gaussian update,

      H = h(P) - h(P+) = 1/2 ln det(P) - 1/2 ln det(P+),  P+ = (P^-1 + R^-1)^-1, R = sigma_z^2 I
        = 1/2 ln det(I + P R^-1),

  which falls as the track's covariance P shrinks and grows while it goes unobserved.
- :class:`ConeCTarget`: the cone-like C-target of a moving target (Proposition 4.2). Over a
  horizon tau no longer than the shortest dwell t_min, the Markov motion model (11)-(12) changes
  the heading theta at most once, to within (theta - pi/2, theta + pi/2), at a speed of at most
  v_max: every position it can reach is x0 + a e(theta) + b e(psi) with a, b >= 0,
  a + b <= v_max tau and |psi - theta| < pi/2, so its component along e(theta) is never negative
  and its distance from x0 at most v_max tau: the half-disk (a cone of half-angle pi/2) of radius
  v_max tau ahead of x0. Where the heading is uncertain the cone opens by that uncertainty
  (to a full disk at worst), and so it does when tau exceeds t_min (more changes); the track's
  own position uncertainty (k sigma) and the target's radius widen it. The configurations whose
  sensor can then intersect the target are those within the sensor's reach of that region:
  :meth:`ConeCTarget.distance_m` is rho of (14) to that set.
- :func:`pursuit_value`: what pursuing a track is worth, in seconds: kappa H (seconds per nat
  of information) less the detour it costs on the way to the next goal.

Pure: numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Point, Polygon

__all__ = ["ConeConfig", "ConeCTarget", "TargetMotion", "TrackEstimate", "cone_of",
           "information_value", "pursuit_value"]


@dataclass(frozen=True)
class TargetMotion:
    """The bounds of the targets' Markov motion model the ground station plans with (from the
    scenario's targets: the fastest speed and the shortest dwell), and their radius."""

    v_max_mps: float
    dwell_min_s: float
    radius_m: float


@dataclass(frozen=True, eq=False)
class TrackEstimate:
    """A fused track as the planner sees it: id, position (2,) and velocity (2,) estimates,
    the position covariance (2, 2), and whether the UGV's sensor has measured it."""

    track_id: int
    position_m: tuple[float, float]
    velocity_mps: tuple[float, float]
    cov_m2: np.ndarray
    velocity_cov_m2: np.ndarray
    ugv_measured: bool = False


@dataclass(frozen=True)
class ConeConfig:
    #: the planning horizon tau of the cone [s]
    horizon_s: float = 5.0
    #: the track's position uncertainty widening the cone, in standard deviations
    k_sigma: float = 3.0
    #: the configurations within this share of the UGV sensor's range of the region are in
    #: the C-target (its forward sensor then sees the target once it turns to it)
    reach_share: float = 0.5
    #: seconds of mission time one nat of information is worth (kappa of pursuit_value)
    seconds_per_nat: float = 60.0


def information_value(cov_m2: np.ndarray, sigma_z_m: float) -> float:
    """H of a track of position covariance (2, 2) for one more measurement of std sigma_z."""
    p = np.asarray(cov_m2, dtype=float).reshape(2, 2)
    # H = 1/2 ln det(I + P R^-1), R = sigma_z^2 I
    m = np.eye(2) + p / (sigma_z_m * sigma_z_m)
    det = float(np.linalg.det(m))
    return 0.5 * math.log(det) if det > 1.0 else 0.0


@dataclass(frozen=True)
class ConeCTarget:
    """The C-target of a moving target (Proposition 4.2): the configurations within
    ``reach_m`` of the region {apex + u : |u| <= length_m and the angle of u
    within ``half_angle_rad`` of ``heading_rad``} grown by ``base_m``; ``info_value`` its H."""

    track_id: int
    apex_m: tuple[float, float]
    heading_rad: float
    half_angle_rad: float
    length_m: float
    base_m: float
    reach_m: float
    info_value: float

    def region_distance_m(self, points_m: np.ndarray) -> np.ndarray:
        """(N,) distance from each point (N, 2) to the region of reachable target positions
        (0 inside): the sector (the cone) of ``length_m`` grown by ``base_m``."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        u = p - np.asarray(self.apex_m, dtype=float)
        r = np.hypot(u[:, 0], u[:, 1])
        if self.half_angle_rad >= math.pi:
            sector = np.maximum(r - self.length_m, 0.0)
        else:
            # angle of u off the heading, in [0, pi]
            off = np.abs((np.arctan2(u[:, 1], u[:, 0]) - self.heading_rad + math.pi)
                         % (2.0 * math.pi) - math.pi)
            sector = np.where(off <= self.half_angle_rad, np.maximum(r - self.length_m, 0.0),
                              np.inf)
            # outside the angle: the distance to the nearer edge segment of the sector
            for side in (-1.0, 1.0):
                a = self.heading_rad + side * self.half_angle_rad
                e = np.array([math.cos(a), math.sin(a)])
                s = np.clip(u @ e, 0.0, self.length_m)
                edge = np.hypot(u[:, 0] - s * e[0], u[:, 1] - s * e[1])
                sector = np.where(off <= self.half_angle_rad, sector, np.minimum(sector, edge))
        # the region is the sector grown by the base: d = max(0, d(sector) - base)
        return np.maximum(sector - self.base_m, 0.0)

    def distance_m(self, points_m: np.ndarray) -> np.ndarray:
        # rho = min over x in CT of |x - q| = max(0, d(q, region) - reach)   (W = I)
        return np.maximum(self.region_distance_m(points_m) - self.reach_m, 0.0)

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        return self.region_distance_m(points_m) <= self.reach_m

    def outline_m(self, n: int = 24) -> np.ndarray:
        """(K, 2) a closed outline of the region of reachable target positions (the cone
        grown by its base), for the log's views."""
        ax, ay = self.apex_m
        if self.half_angle_rad >= math.pi:
            shape = Point(ax, ay).buffer(self.length_m + self.base_m, quad_segs=n // 4 + 1)
        else:
            a = np.linspace(self.heading_rad - self.half_angle_rad,
                            self.heading_rad + self.half_angle_rad, n + 1)
            arc = np.column_stack([ax + self.length_m * np.cos(a),
                                   ay + self.length_m * np.sin(a)])
            sector = Polygon(np.vstack([[ax, ay], arc])) if self.length_m > 0 else Point(ax, ay)
            shape = sector.buffer(self.base_m, quad_segs=max(2, n // 8))
        return np.asarray(shape.exterior.coords)


def cone_of(track: TrackEstimate, motion: TargetMotion, sensor_range_m: float,
            sigma_z_m: float, config: ConeConfig = ConeConfig()) -> ConeCTarget:
    """The C-target of ``track`` over ``config.horizon_s`` under ``motion`` (see the module
    docstring), for a sensor of ``sensor_range_m`` and std ``sigma_z_m``."""
    p = np.asarray(track.cov_m2, dtype=float).reshape(2, 2)
    sigma_pos = math.sqrt(max(float(np.linalg.eigvalsh(p).max()), 0.0))
    vx, vy = track.velocity_mps
    speed = math.hypot(vx, vy)
    sigma_v = math.sqrt(max(float(np.linalg.eigvalsh(
        np.asarray(track.velocity_cov_m2, dtype=float).reshape(2, 2)).max()), 0.0))
    tau = config.horizon_s
    # the heading is known to within atan(k sigma_v / |v|); unknown (a full disk) when the
    # speed is no larger than its uncertainty, and after more than one change (tau > t_min)
    if tau > motion.dwell_min_s or speed <= config.k_sigma * sigma_v or speed <= 1e-9:
        half = math.pi
    else:
        half = min(math.pi, math.pi / 2 + math.atan2(config.k_sigma * sigma_v, speed))
    return ConeCTarget(track.track_id, track.position_m, math.atan2(vy, vx), half,
                       motion.v_max_mps * tau, config.k_sigma * sigma_pos + motion.radius_m,
                       config.reach_share * sensor_range_m,
                       information_value(p, sigma_z_m))


def pursuit_value(info_nats: float, pursuit_s: float, on_from_target_s: float,
                  direct_s: float, config: ConeConfig = ConeConfig()) -> float:
    """Seconds gained by pursuing a target now: kappa H less the detour, the time to the
    target and on from it to the next goal less the time straight to the goal (0 when no
    goal remains)."""
    # value = kappa H - (t(ugv -> target) + t(target -> goal) - t(ugv -> goal))
    return config.seconds_per_nat * info_nats - (pursuit_s + on_from_target_s - direct_s)
