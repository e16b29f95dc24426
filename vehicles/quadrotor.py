"""Quadrotor UAV: a holonomic point mass in the plane plus altitude (paper Section V).

State x = (p, v, psi) with p, v in local ENU. The velocity answers its command with a first-order
lag and the paper's UAV "simply follows a proportional controller" to its waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vehicles.frames import clamp, wrap_pi


@dataclass(frozen=True)
class QuadrotorParams:
    max_speed_mps: float
    max_climb_mps: float = 0.5
    max_descent_mps: float = 0.5
    velocity_tau_s: float = 0.25
    max_yaw_rate_radps: float = math.radians(90.0)
    kp_per_s: float = 1.2
    disturbance_sigma_mps: float = 0.0


@dataclass(frozen=True)
class QuadrotorState:
    pos_enu_m: tuple[float, float, float]
    vel_enu_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0

    @property
    def on_ground(self) -> bool:
        return self.pos_enu_m[2] <= 1e-3


@dataclass(frozen=True)
class QuadrotorCommand:
    """Desired velocity (ENU, m/s) and heading (rad, None: keep the current one)."""

    vel_enu_mps: tuple[float, float, float]
    yaw_rad: float | None = None


HOVER = QuadrotorCommand((0.0, 0.0, 0.0))


def _limit_horizontal(vx: float, vy: float, vmax: float) -> tuple[float, float]:
    speed = math.hypot(vx, vy)
    if speed > vmax > 0.0:
        return vx * vmax / speed, vy * vmax / speed
    return vx, vy


def step(state: QuadrotorState, command: QuadrotorCommand, dt_s: float, params: QuadrotorParams,
         rng: np.random.Generator | None = None) -> QuadrotorState:
    """Advance the quadrotor by ``dt_s``.

    First-order velocity response: v <- v + (v* - v)(1 - exp(-dt / tau)), v* limited to the speed,
    climb and descent limits; p <- p + v dt; the altitude does not go below the ground. With
    ``disturbance_sigma_mps`` > 0 a N(0, sigma^2 I) gust from ``rng`` is added to v.
    """
    cx, cy = _limit_horizontal(command.vel_enu_mps[0], command.vel_enu_mps[1], params.max_speed_mps)
    cz = clamp(command.vel_enu_mps[2], -params.max_descent_mps, params.max_climb_mps)
    a = 1.0 - math.exp(-dt_s / params.velocity_tau_s)
    vx, vy, vz = state.vel_enu_mps
    vx += (cx - vx) * a
    vy += (cy - vy) * a
    vz += (cz - vz) * a
    if rng is not None and params.disturbance_sigma_mps > 0.0:
        gx, gy = rng.normal(0.0, params.disturbance_sigma_mps, 2)
        vx, vy = vx + gx, vy + gy
    x, y, z = state.pos_enu_m
    x, y, z = x + vx * dt_s, y + vy * dt_s, z + vz * dt_s
    if z <= 0.0:
        z, vz = 0.0, max(vz, 0.0)
        if cz <= 0.0:  # resting on the ground: no sliding
            vx = vy = 0.0
            x, y = state.pos_enu_m[0], state.pos_enu_m[1]
    yaw, yaw_rate = state.yaw_rad, 0.0
    if command.yaw_rad is not None:
        err = wrap_pi(command.yaw_rad - yaw)
        limit = params.max_yaw_rate_radps * dt_s
        turn = clamp(err, -limit, limit)
        yaw, yaw_rate = wrap_pi(yaw + turn), turn / dt_s
    return QuadrotorState((x, y, z), (vx, vy, vz), yaw, yaw_rate)


def position_controller(state: QuadrotorState, target_enu_m: tuple[float, float, float],
                        params: QuadrotorParams, speed_mps: float | None = None) -> QuadrotorCommand:
    """The paper's proportional controller: v* = Kp (p_target - p), limited to the speed.

    The heading turns toward the direction of travel while the target is more than 0.2 m away.
    """
    ex = target_enu_m[0] - state.pos_enu_m[0]
    ey = target_enu_m[1] - state.pos_enu_m[1]
    ez = target_enu_m[2] - state.pos_enu_m[2]
    vmax = params.max_speed_mps if speed_mps is None else min(speed_mps, params.max_speed_mps)
    vx, vy = _limit_horizontal(params.kp_per_s * ex, params.kp_per_s * ey, vmax)
    vz = params.kp_per_s * ez
    yaw = math.atan2(ey, ex) if math.hypot(ex, ey) > 0.2 else None
    return QuadrotorCommand((vx, vy, vz), yaw)


def velocity_controller(vel_enu_mps: tuple[float, float, float], params: QuadrotorParams,
                        yaw_rad: float | None = None) -> QuadrotorCommand:
    """A velocity target passed through with the speed limit (GUIDED velocity control)."""
    vx, vy = _limit_horizontal(vel_enu_mps[0], vel_enu_mps[1], params.max_speed_mps)
    return QuadrotorCommand((vx, vy, vel_enu_mps[2]), yaw_rad)


def hold(state: QuadrotorState) -> QuadrotorState:
    """The state with its motion stopped (a disarmed vehicle on the ground)."""
    return replace(state, vel_enu_mps=(0.0, 0.0, 0.0), yaw_rate_radps=0.0)
