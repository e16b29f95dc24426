"""The quadrotor and rover step functions and their controllers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicles import quadrotor, rover

QP = quadrotor.QuadrotorParams(max_speed_mps=0.75)
RP = rover.RoverParams(max_speed_mps=0.25, max_yaw_rate_radps=math.radians(90.0))


def run_quad(state, target, seconds, dt=0.02):
    for _ in range(int(round(seconds / dt))):
        state = quadrotor.step(state, quadrotor.position_controller(state, target, QP), dt, QP)
    return state


def test_quad_first_order_velocity_response():
    s = quadrotor.QuadrotorState((5.0, 5.0, 2.0))
    cmd = quadrotor.QuadrotorCommand((0.5, 0.0, 0.0))
    for _ in range(int(round(QP.velocity_tau_s / 0.001))):
        s = quadrotor.step(s, cmd, 0.001, QP)
    assert s.vel_enu_mps[0] == pytest.approx(0.5 * (1 - math.exp(-1)), rel=1e-3)


def test_quad_speed_and_climb_limits():
    s = quadrotor.QuadrotorState((0.0, 0.0, 0.0))
    cmd = quadrotor.QuadrotorCommand((10.0, 10.0, 10.0))
    for _ in range(200):
        s = quadrotor.step(s, cmd, 0.02, QP)
        assert math.hypot(*s.vel_enu_mps[:2]) <= QP.max_speed_mps + 1e-9
        assert s.vel_enu_mps[2] <= QP.max_climb_mps + 1e-9


def test_quad_proportional_controller_reaches_waypoint_and_stays_on_ground():
    s = run_quad(quadrotor.QuadrotorState((1.0, 1.0, 2.0)), (4.0, 3.0, 2.0), 15.0)
    assert math.dist(s.pos_enu_m, (4.0, 3.0, 2.0)) < 0.01
    ground = quadrotor.QuadrotorState((1.0, 1.0, 0.0))
    s = quadrotor.step(ground, quadrotor.QuadrotorCommand((0.5, 0.0, -0.5)), 0.02, QP)
    assert s.pos_enu_m == (1.0, 1.0, 0.0) and s.on_ground


def test_quad_disturbance_is_seeded():
    p = quadrotor.QuadrotorParams(max_speed_mps=0.75, disturbance_sigma_mps=0.05)
    s0 = quadrotor.QuadrotorState((1.0, 1.0, 2.0))
    a = quadrotor.step(s0, quadrotor.HOVER, 0.02, p, np.random.default_rng(3))
    b = quadrotor.step(s0, quadrotor.HOVER, 0.02, p, np.random.default_rng(3))
    c = quadrotor.step(s0, quadrotor.HOVER, 0.02, p, np.random.default_rng(4))
    assert a == b and a != c


def test_rover_limits_and_no_reverse():
    s = rover.RoverState(0.0, 0.0, 0.0)
    cmd = rover.RoverCommand(-1.0, 10.0)
    s = rover.step(s, cmd, 0.1, RP)
    assert s.speed_mps == 0.0
    cmd = rover.RoverCommand(5.0, 10.0)
    speeds = []
    for _ in range(100):
        s = rover.step(s, cmd, 0.02, RP)
        speeds.append(s.speed_mps)
        assert 0.0 <= s.speed_mps <= RP.max_speed_mps + 1e-12
        assert abs(s.yaw_rate_radps) <= RP.max_yaw_rate_radps + 1e-12
    assert speeds[0] == pytest.approx(RP.max_accel_mps2 * 0.02)


def test_rover_arc_integration_is_exact():
    s = rover.RoverState(0.0, 0.0, 0.0, 0.2, 0.5)
    one = rover.step(s, rover.RoverCommand(0.2, 0.5), 1.0, RP)
    many = s
    for _ in range(1000):
        many = rover.step(many, rover.RoverCommand(0.2, 0.5), 0.001, RP)
    assert (one.x_m, one.y_m, one.yaw_rad) == pytest.approx((many.x_m, many.y_m, many.yaw_rad),
                                                            abs=1e-9)
    r = 0.2 / 0.5
    assert (one.x_m, one.y_m) == pytest.approx((r * math.sin(0.5), r * (1 - math.cos(0.5))))


def test_rover_turns_in_place_for_a_waypoint_behind():
    s = rover.RoverState(1.0, 1.0, 0.0)
    cmd = rover.waypoint_follower(s, (0.0, 1.0), RP, 0.05)
    assert cmd.speed_mps == 0.0 and abs(cmd.yaw_rate_radps) == pytest.approx(RP.max_yaw_rate_radps)


def test_rover_reaches_waypoint():
    s = rover.RoverState(1.0, 1.0, 0.0)
    for _ in range(3000):
        s = rover.step(s, rover.waypoint_follower(s, (2.0, 3.0), RP, 0.05), 0.02, RP)
    assert math.hypot(s.x_m - 2.0, s.y_m - 3.0) < 0.06
    assert s.speed_mps < 0.05
