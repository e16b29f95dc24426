"""One simulated vehicle: autopilot, vehicle model and world truth stepped on a fixed clock.

This is the core that both the deterministic harness and the ``coopnav sitl`` process run. It
takes decoded MAVLink messages, advances the physics in fixed steps of ``dt_s`` simulated seconds
and returns the MAVLink messages the autopilot sends. At its sensor's rate it scans the true
obstacles and, in a scenario with moving targets, looks for them with the same sensor (the
detection model of :mod:`vehicles.detection`), drawing from a stream of its own so that the
obstacle scans are the same with targets or without.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vehicles import quadrotor, rover
from vehicles.detection import TargetScan
from vehicles.frames import clamp
from vehicles.geometry import ROUNDING_SLACK_M, DiskGeometry, ObstacleField
from vehicles.sensors import Scan
from vehicles.mavlink import MAVLinkMessage
from vehicles.scenario import Scenario, VehicleKind, VehicleSpec
from sitl.vehicle.autopilot import Autopilot, AutopilotConfig, NavState, Setpoint, SetpointKind
from sitl.vehicle.sensing import (CONTACT_CLEAR_M, Sensing, detect_rng,  # noqa: F401
                                  sight_blocked, vehicle_rng)
from sitl.vehicle.targets import TargetTruth

DEFAULT_DT_S = 0.02
LAND_SPEED_MPS = 0.4


@dataclass(frozen=True)
class CollisionEvent:
    t_s: float
    pos_m: tuple[float, float]
    obstacles: tuple[int, ...]


@dataclass
class FreeDisk:
    """A disk of the plane that no obstacle reaches into (empty while ``radius_m`` < 0).

    A rover disk that lies inside it touches no obstacle, whatever the exact distances, so the
    per-step collision test is skipped until the rover drives out of it.
    """

    x_m: float = 0.0
    y_m: float = 0.0
    radius_m: float = -1.0

    def holds(self, x_m: float, y_m: float, reach_m: float) -> bool:
        """The disk of ``reach_m`` about (x, y) lies inside this one."""
        return math.hypot(x_m - self.x_m, y_m - self.y_m) + reach_m \
            < self.radius_m - ROUNDING_SLACK_M


class SimVehicle:
    """A vehicle of the scenario with its autopilot; ``t_s`` is its simulated time."""

    def __init__(self, spec: VehicleSpec, scenario: Scenario, config: AutopilotConfig,
                 rng: np.random.Generator, dt_s: float = DEFAULT_DT_S,
                 sensing: bool = True, *, targets: TargetTruth | None = None,
                 detect_rng: np.random.Generator | None = None) -> None:
        self.spec = spec
        self.scenario = scenario
        self.dt_s = dt_s
        self.rng = rng
        self.t_s = 0.0
        self.steps = 0
        self.autopilot = Autopilot(spec, scenario.world, config)
        self.geometry = DiskGeometry(spec.radius_m)
        self.obstacles = ObstacleField(scenario.obstacles)
        self.collisions: list[CollisionEvent] = []
        self.in_contact = False
        self.free_disk = FreeDisk()  # where the rover needs no collision test
        self._copter = spec.kind is VehicleKind.QUADROTOR
        self._arena_m = scenario.world.size_m
        self._nav: NavState | None = None
        self._nav_of: object = None  # the state self._nav was computed from
        #: the vehicle's simulated sensors (:mod:`sitl.vehicle.sensing`)
        self.sensors = Sensing(spec, scenario, rng, targets, detect_rng)
        self.boundaries = self.sensors.boundaries
        self.sensing = sensing  # off: no scans are made (nobody would read them)
        self.targets = targets  # the true targets, looked for at every scan (None: none)
        self.detect_rng = detect_rng
        x, y = spec.start_m
        if spec.kind is VehicleKind.QUADROTOR:
            self.quad_params = quadrotor.QuadrotorParams(max_speed_mps=spec.max_speed_mps)
            self.state: quadrotor.QuadrotorState | rover.RoverState = quadrotor.QuadrotorState(
                (x, y, 0.0), yaw_rad=spec.start_yaw_rad)
        else:
            self.rover_params = rover.RoverParams(max_speed_mps=spec.max_speed_mps,
                                                  max_yaw_rate_radps=spec.max_yaw_rate_radps
                                                  or math.radians(90.0))
            self.state = rover.RoverState(x, y, spec.start_yaw_rad)
            self._rover_params_key: tuple[float, float, float] | None = None
            self._rover_params = self.rover_params

    @property
    def is_copter(self) -> bool:
        return self._copter

    def nav(self) -> NavState:
        """The navigation state of ``state``.

        States are immutable, so it is computed once per state object: a step reads it both
        after its model update and, unchanged, at the start of the next step.
        """
        s = self.state
        if s is not self._nav_of:
            self._nav = _nav_state(s)
            self._nav_of = s
        return self._nav

    @property
    def pose_m(self) -> tuple[float, float, float]:
        """(x, y, yaw_rad) of the vehicle in the local frame."""
        n = self.nav()
        return n.pos_enu_m[0], n.pos_enu_m[1], n.yaw_rad

    def receive(self, msg: MAVLinkMessage) -> list[MAVLinkMessage]:
        """Hand one decoded message to the autopilot; returns its answers."""
        return self.autopilot.handle(msg, self.t_s, self.nav())

    def advance_to(self, t_s: float) -> list[MAVLinkMessage]:
        """Step the physics until the vehicle's clock reaches ``t_s``; returns what it sends."""
        out: list[MAVLinkMessage] = []
        while self.t_s + self.dt_s <= t_s + 1e-9:
            out += self.step()
        return out

    def step(self) -> list[MAVLinkMessage]:
        """One fixed physics step: controller, model, world constraints, autopilot logic."""
        nav = self.nav()
        setpoint = self.autopilot.setpoint(self.t_s, nav)
        before = self.state
        at_rest = setpoint.kind is SetpointKind.IDLE and self._at_rest()
        if not at_rest:  # a vehicle at rest with nothing to do stays exactly where it is
            self.state = self._constrain(self._step_model(setpoint))
        self.steps += 1
        self.t_s = self.steps * self.dt_s
        nav = self.nav()
        out = [] if at_rest else self._check_collision(before, nav)
        out += self.autopilot.update(self.t_s, nav)
        out += self.autopilot.telemetry(self.t_s, nav)
        if self.sensing and self.sensors.due(self.t_s):
            self.sensors.sense(self.t_s, _pose(nav))
        return out

    def scan(self, nav: NavState) -> Scan:
        """One reading of the vehicle's sensor at its current pose."""
        return self.sensors.scan(self.t_s, _pose(nav))

    def take_scans(self) -> list[Scan]:
        """The scans made since the last call, oldest first."""
        return self.sensors.take_scans()

    def target_scan(self, nav: NavState) -> TargetScan:
        """One look of the vehicle's sensor for the targets at its current pose and time
        (:meth:`sitl.vehicle.sensing.Sensing.target_scan`)."""
        return self.sensors.target_scan(self.t_s, _pose(nav))

    def take_target_scans(self) -> list[TargetScan]:
        """The target scans made since the last call, oldest first."""
        return self.sensors.take_target_scans()

    def _at_rest(self) -> bool:
        s = self.state
        if isinstance(s, quadrotor.QuadrotorState):
            return s.on_ground and s.vel_enu_mps == (0.0, 0.0, 0.0)
        return s.speed_mps == 0.0 and s.yaw_rate_radps == 0.0

    def _step_model(self, sp: Setpoint):
        if isinstance(self.state, quadrotor.QuadrotorState):
            if not self.autopilot.armed and self.state.on_ground:
                return quadrotor.hold(self.state)
            cmd = self._quad_command(sp, self.state)
            return quadrotor.step(self.state, cmd, self.dt_s, self.quad_params, self.rng)
        cmd = self._rover_command(sp, self.state)
        return rover.step(self.state, cmd, self.dt_s, self.rover_params, self.rng)

    def _quad_command(self, sp: Setpoint, s: quadrotor.QuadrotorState) -> quadrotor.QuadrotorCommand:
        p = self.quad_params
        if sp.kind is SetpointKind.POSITION:
            return quadrotor.position_controller(s, sp.target_enu_m, p, sp.speed_mps)
        if sp.kind is SetpointKind.VELOCITY:
            return quadrotor.velocity_controller(sp.vel_enu_mps, p)
        if sp.kind is SetpointKind.LAND:
            x, y, _ = sp.target_enu_m
            c = quadrotor.position_controller(s, (x, y, s.pos_enu_m[2]), p)
            return quadrotor.QuadrotorCommand((c.vel_enu_mps[0], c.vel_enu_mps[1], -LAND_SPEED_MPS))
        descend = 0.0 if s.on_ground else -LAND_SPEED_MPS  # disarmed in the air: it falls
        return quadrotor.QuadrotorCommand((0.0, 0.0, descend))

    def _rover_command(self, sp: Setpoint, s: rover.RoverState) -> rover.RoverCommand:
        p = self._rover_params_now()
        if sp.kind is SetpointKind.POSITION:
            arrive = 0.5 * self.autopilot.wp_radius_m
            return rover.waypoint_follower(s, sp.target_enu_m[:2], p, arrive, sp.speed_mps)
        if sp.kind is SetpointKind.VELOCITY:
            return rover.velocity_follower(s, sp.vel_enu_mps[:2], p)
        return rover.STOP

    def _rover_params_now(self) -> rover.RoverParams:
        """The rover's controller limits as its autopilot's parameters now set them: it turns
        in place past WP_PIVOT_ANGLE, at WP_PIVOT_RATE at the most, and closes on a target at
        PSC_POS_P m/s per m."""
        ap = self.autopilot
        key = (ap.pivot_angle_rad, ap.pivot_rate_radps, ap.pos_p_per_s)
        if key != self._rover_params_key:
            base = self.rover_params
            self._rover_params_key = key
            self._rover_params = replace(base, turn_in_place_rad=key[0],
                                         max_yaw_rate_radps=min(base.max_yaw_rate_radps, key[1]),
                                         kp_speed_per_s=key[2])
        return self._rover_params

    def _constrain(self, s):
        """The arena is a fence for both vehicles."""
        copter = isinstance(s, quadrotor.QuadrotorState)
        x, y = (s.pos_enu_m[0], s.pos_enu_m[1]) if copter else (s.x_m, s.y_m)
        w, h = self._arena_m
        if 0.0 <= x <= w and 0.0 <= y <= h:
            return s  # inside, as on nearly every step
        cx, cy = clamp(x, 0.0, w), clamp(y, 0.0, h)
        if (cx, cy) == (x, y):  # NaN: not clamped
            return s
        if copter:
            return replace(s, pos_enu_m=(cx, cy, s.pos_enu_m[2]))
        return replace(s, x_m=cx, y_m=cy, speed_mps=0.0)

    def _check_collision(self, before, nav: NavState) -> list[MAVLinkMessage]:
        """Rover disk A(q) against the true obstacles: a hit stops it where it was (and its
        autopilot goes to HOLD); one contact counts once."""
        if self._copter:
            return []
        x, y = nav.pos_enu_m[0], nav.pos_enu_m[1]
        if self._clear_of_obstacles(x, y):
            self.in_contact = False  # not even the contact-clearing disk touches an obstacle
            return []
        hits = self.obstacles.colliding(x, y, self.spec.radius_m)
        if not hits:
            if self.in_contact and not self.obstacles.colliding(
                    x, y, self.spec.radius_m + CONTACT_CLEAR_M):
                self.in_contact = False
            return []
        self.state = replace(self.state, x_m=before.x_m, y_m=before.y_m, speed_mps=0.0)
        if self.in_contact:
            return []
        self.in_contact = True
        pos = (before.x_m, before.y_m)
        self.collisions.append(CollisionEvent(self.t_s, pos, hits))
        return self.autopilot.collided(self.t_s, hits, self.nav())

    def _clear_of_obstacles(self, x_m: float, y_m: float) -> bool:
        """The rover's disk grown by CONTACT_CLEAR_M provably touches no obstacle at (x, y).

        Inside the free disk this is one distance; out of it the disk is moved to (x, y) with a
        lower bound of the clearance there as its radius.
        """
        reach = self.spec.radius_m + CONTACT_CLEAR_M
        if self.free_disk.holds(x_m, y_m, reach):
            return True
        self.free_disk = FreeDisk(x_m, y_m, self.obstacles.clearance_bound_m(x_m, y_m))
        return self.free_disk.holds(x_m, y_m, reach)


def _pose(nav: NavState) -> tuple[float, float, float, float]:
    """(x, y, z, yaw_rad) of a navigation state."""
    x, y, z = nav.pos_enu_m
    return x, y, z, nav.yaw_rad


def _nav_state(s: quadrotor.QuadrotorState | rover.RoverState) -> NavState:
    if isinstance(s, quadrotor.QuadrotorState):
        return NavState(s.pos_enu_m, s.vel_enu_mps, s.yaw_rad, s.yaw_rate_radps, s.on_ground)
    vx, vy = s.speed_mps * math.cos(s.yaw_rad), s.speed_mps * math.sin(s.yaw_rad)
    return NavState((s.x_m, s.y_m, 0.0), (vx, vy, 0.0), s.yaw_rad, s.yaw_rate_radps, True)
