"""Ground rover UGV: a unicycle (nonholonomic) with speed, yaw-rate and acceleration limits.

State x = (x, y, psi, v, omega) in local ENU. The rover never drives backwards: its waypoint
follower turns in place when the waypoint is far off its heading and drives forward on an arc
otherwise, so it can never reverse into an obstacle it cannot see behind it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicles.frames import clamp, wrap_pi


@dataclass(frozen=True)
class RoverParams:
    max_speed_mps: float
    max_yaw_rate_radps: float
    max_accel_mps2: float = 0.5
    max_yaw_accel_radps2: float = math.radians(360.0)
    turn_in_place_rad: float = math.radians(40.0)
    kp_yaw_per_s: float = 3.0
    kp_speed_per_s: float = 1.0
    disturbance_sigma_mps: float = 0.0


@dataclass(frozen=True)
class RoverState:
    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float = 0.0
    yaw_rate_radps: float = 0.0


@dataclass(frozen=True)
class RoverCommand:
    """Desired forward speed (m/s, >= 0) and yaw rate (rad/s, CCW)."""

    speed_mps: float
    yaw_rate_radps: float


STOP = RoverCommand(0.0, 0.0)


def _approach(value: float, target: float, max_delta: float) -> float:
    return value + clamp(target - value, -max_delta, max_delta)


def step(state: RoverState, command: RoverCommand, dt_s: float, params: RoverParams,
         rng: np.random.Generator | None = None) -> RoverState:
    """Advance the unicycle by ``dt_s``.

    v and omega move toward their commands within the acceleration limits and are clamped to
    [0, v_max] and [-omega_max, omega_max]; the pose integrates the arc exactly:
    x <- x + v/omega (sin(psi + omega dt) - sin psi), y <- y - v/omega (cos(psi + omega dt) - cos psi).
    With ``disturbance_sigma_mps`` > 0 the speed gets N(0, sigma^2) from ``rng`` (kept >= 0).
    """
    v_cmd = clamp(command.speed_mps, 0.0, params.max_speed_mps)
    w_cmd = clamp(command.yaw_rate_radps, -params.max_yaw_rate_radps, params.max_yaw_rate_radps)
    v = _approach(state.speed_mps, v_cmd, params.max_accel_mps2 * dt_s)
    w = _approach(state.yaw_rate_radps, w_cmd, params.max_yaw_accel_radps2 * dt_s)
    if rng is not None and params.disturbance_sigma_mps > 0.0:
        v = max(v + float(rng.normal(0.0, params.disturbance_sigma_mps)), 0.0)
    psi = state.yaw_rad
    if abs(w) > 1e-9:
        psi2 = psi + w * dt_s
        x = state.x_m + v / w * (math.sin(psi2) - math.sin(psi))
        y = state.y_m - v / w * (math.cos(psi2) - math.cos(psi))
    else:
        psi2 = psi
        x = state.x_m + v * dt_s * math.cos(psi)
        y = state.y_m + v * dt_s * math.sin(psi)
    return RoverState(x, y, wrap_pi(psi2), v, w)


def heading_controller(state: RoverState, heading_rad: float, speed_mps: float,
                       params: RoverParams) -> RoverCommand:
    """Drive at ``speed_mps`` toward ``heading_rad``: turn in place beyond the threshold, else
    omega = Kp_yaw * e and v = speed * cos(e) (slower while still turning)."""
    err = wrap_pi(heading_rad - state.yaw_rad)
    w = clamp(params.kp_yaw_per_s * err, -params.max_yaw_rate_radps, params.max_yaw_rate_radps)
    if abs(err) > params.turn_in_place_rad:
        return RoverCommand(0.0, w)
    return RoverCommand(max(speed_mps * math.cos(err), 0.0), w)


def waypoint_follower(state: RoverState, target_m: tuple[float, float], params: RoverParams,
                      arrive_radius_m: float, speed_mps: float | None = None) -> RoverCommand:
    """Drive to ``target_m`` and stop within ``arrive_radius_m``.

    Speed: v = min(v_max, Kp_speed * distance) so it decelerates on arrival; heading: the bearing
    to the target.
    """
    dx, dy = target_m[0] - state.x_m, target_m[1] - state.y_m
    dist = math.hypot(dx, dy)
    if dist <= arrive_radius_m:
        return STOP
    vmax = params.max_speed_mps if speed_mps is None else min(speed_mps, params.max_speed_mps)
    speed = min(vmax, params.kp_speed_per_s * dist + 0.02)
    return heading_controller(state, math.atan2(dy, dx), speed, params)


def velocity_follower(state: RoverState, vel_enu_mps: tuple[float, float],
                      params: RoverParams) -> RoverCommand:
    """Follow a horizontal velocity target: heading atan2(vy, vx), speed |v|."""
    speed = math.hypot(vel_enu_mps[0], vel_enu_mps[1])
    if speed < 1e-3:
        return STOP
    return heading_controller(state, math.atan2(vel_enu_mps[1], vel_enu_mps[0]), speed, params)
