"""The autopilot state machine of one simulated vehicle (DESIGN section 4): :class:`Autopilot`
owns the mode (in ArduPilot numbering), the arming state and what the modes share (the hold
position, the take-off altitude, the speed override, the RTL phase, the time landed, the event
counters), hands each received message to the part that answers it, and runs the per-step logic:
the setpoint of each mode (hold, RTL, land here; GUIDED and AUTO from their parts), take-off
done, mission progress, landing and disarm, the GCS failsafe, and collisions.

Its parts, each in its own module and each owning its own state: :mod:`.commands` (modes and
commands), :mod:`.guided` (GUIDED targets), :mod:`.mission_execution` (AUTO through the stored
mission), :mod:`.streams` (message intervals and telemetry) and :mod:`.failsafe` (the GCS
failsafe); the mission protocol is :mod:`sitl.vehicle.mission`, the parameters
:mod:`sitl.vehicle.params`. Every time is simulated seconds.

No I/O: the :class:`Autopilot` is fed decoded MAVLink messages and the vehicle's navigation state
with the simulated time, and returns the messages to send and the setpoint the low-level
controller should track.
"""

from __future__ import annotations

import math
from typing import Any

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mav_type, mavlink
from vehicles.scenario import GeoOrigin, VehicleKind, VehicleSpec, World
from sitl.vehicle.mission import MissionServer
from sitl.vehicle.params import ParamServer
from sitl.vehicle.autopilot.commands import Commands
from sitl.vehicle.autopilot.failsafe import GcsFailsafe
from sitl.vehicle.autopilot.guided import GuidedTargets
from sitl.vehicle.autopilot.mission_execution import MissionExecutor
from sitl.vehicle.autopilot.records import (IDLE, AutopilotConfig, NavState, Setpoint,
                                            SetpointKind, _Counters, note_statustext, statustext)
from sitl.vehicle.autopilot.streams import Streams

#: the rover's WP_PIVOT_ANGLE before a ground station sets it (deg): its follower's own
DEFAULT_PIVOT_ANGLE_DEG = 40.0
#: the rover's PSC_POS_P before a ground station sets it (1/s): its follower's own gain
DEFAULT_POS_P = 1.0


class _PartAttribute:
    """An attribute of the autopilot that one of its parts keeps, read and written through (so
    that, say, ``autopilot.failsafe`` is the GCS failsafe's ``triggered``)."""

    def __init__(self, part: str, name: str, doc: str) -> None:
        self.part, self.name, self.__doc__ = part, name, doc

    def __get__(self, autopilot: Autopilot | None, owner: type | None = None) -> Any:
        if autopilot is None:
            return self
        return getattr(getattr(autopilot, self.part), self.name)

    def __set__(self, autopilot: Autopilot, value: Any) -> None:
        setattr(getattr(autopilot, self.part), self.name, value)


class Autopilot:
    """The autopilot state machine of one simulated vehicle.

    Its parts: :attr:`commands` (modes and commands), :attr:`guided_targets`,
    :attr:`mission_executor`, :attr:`streams` and :attr:`gcs_failsafe`. ``telemetry(t_s, nav)``
    (the streamed messages due at ``t_s``) is :meth:`Streams.telemetry` itself, bound in
    ``__init__``: it is called every step."""

    def __init__(self, spec: VehicleSpec, world: World, config: AutopilotConfig,
                 home_enu_m: tuple[float, float, float] | None = None) -> None:
        self.spec = spec
        self.kind = spec.kind
        self.world = world
        self.origin: GeoOrigin = world.origin
        self.config = config
        self.mav_type = mav_type(spec.kind)
        self.is_copter = spec.kind is VehicleKind.QUADROTOR
        self.mode = CopterMode.STABILIZE if self.is_copter else RoverMode.MANUAL
        self.armed = False
        self.home_enu_m = home_enu_m or (spec.start_m[0], spec.start_m[1], 0.0)
        #: where the local frame's origin is in the arena (m ENU)
        self.local_origin_enu_m = self.home_enu_m if config.origin_at_start else (0.0, 0.0, 0.0)
        self.mission = MissionServer(spec.kind, world, self.origin)
        rtl_alt_m = config.rtl_alt_m or spec.altitude_m or 1.0
        yaw_rate_deg = math.degrees(spec.max_yaw_rate_radps or math.radians(90.0))
        self.params = ParamServer(spec.kind, {
            "SYSID_THISMAV": config.sysid, "FS_GCS_TIMEOUT": config.gcs_timeout_s,
            "WPNAV_RADIUS": config.wp_radius_m * 100.0, "WP_RADIUS": config.wp_radius_m,
            "RTL_ALT": rtl_alt_m * 100.0, "DISARM_DELAY": config.disarm_delay_s,
            "WPNAV_SPEED": spec.max_speed_mps * 100.0, "WP_SPEED": spec.max_speed_mps,
            "CRUISE_SPEED": spec.max_speed_mps, "WP_PIVOT_ANGLE": DEFAULT_PIVOT_ANGLE_DEG,
            "WP_PIVOT_RATE": yaw_rate_deg, "PSC_POS_P": DEFAULT_POS_P})
        self.hold_enu_m: tuple[float, float, float] | None = None
        self.taking_off_to_m: float | None = None
        self.speed_override_mps: float | None = None
        self.rtl_phase_land = False
        self.landed_since_s: float | None = None
        self.counters = _Counters()
        self._last_setpoint = IDLE  # see setpoint_of
        #: Corrupt datagrams the owner of the link counted (reported in SYS_STATUS.errors_comm).
        self.bad_input_count = 0
        self.commands = Commands(self)
        self.guided_targets = GuidedTargets(self)
        self.mission_executor = MissionExecutor(self)
        self.streams = Streams(self, self.mission_executor.mission_current)
        self.gcs_failsafe = GcsFailsafe(self)
        self.telemetry = self.streams.telemetry  # no wrapper: called every step

    @property
    def mode(self) -> CopterMode | RoverMode:
        return self._mode

    @mode.setter
    def mode(self, mode: CopterMode | RoverMode) -> None:
        self._mode = mode
        self.mode_name = mode.name  # read every step, and an enum's name is a slow descriptor

    # -- the state of the parts, as attributes of the autopilot ---------------------------------
    guided = _PartAttribute("guided_targets", "current", "The GUIDED target in force.")
    run = _PartAttribute("mission_executor", "run", "Progress through the stored mission.")
    gcs_last_heartbeat_s = _PartAttribute("gcs_failsafe", "last_heartbeat_s",
                                          "When a GCS HEARTBEAT was last heard (None: never).")
    failsafe = _PartAttribute("gcs_failsafe", "triggered",
                              "The GCS failsafe has triggered and not yet cleared.")
    intervals_s = _PartAttribute("streams", "intervals_s",
                                 "Stream intervals by message id (0: off).")
    next_due_s = _PartAttribute("streams", "next_due_s",
                                "When each streamed message is next due, by message id.")

    # -- parameters in force ------------------------------------------------------------------
    @property
    def gcs_timeout_s(self) -> float:
        return self.params["FS_GCS_TIMEOUT"]

    @property
    def wp_radius_m(self) -> float:
        return self.params["WPNAV_RADIUS"] / 100.0 if self.is_copter else self.params["WP_RADIUS"]

    @property
    def cruise_speed_mps(self) -> float:
        """The speed of AUTO and GUIDED (a DO_CHANGE_SPEED overrides it): Copter's
        WPNAV_SPEED; Rover's WP_SPEED, or CRUISE_SPEED where WP_SPEED is 0 (as on ArduPilot)."""
        if self.is_copter:
            return self.params["WPNAV_SPEED"] / 100.0
        return self.params["WP_SPEED"] or self.params["CRUISE_SPEED"]

    @property
    def speed_mps(self) -> float:
        """The speed asked of the vehicle now: a DO_CHANGE_SPEED's, else the cruise speed."""
        return self.speed_override_mps or self.cruise_speed_mps

    @property
    def pivot_angle_rad(self) -> float:
        """Rover: the heading error past which it turns in place (WP_PIVOT_ANGLE)."""
        return math.radians(self.params["WP_PIVOT_ANGLE"]) if not self.is_copter else math.pi

    @property
    def pivot_rate_radps(self) -> float:
        """Rover: the yaw rate it turns in place at, at the most (WP_PIVOT_RATE)."""
        return math.radians(self.params["WP_PIVOT_RATE"]) if not self.is_copter else math.inf

    @property
    def pos_p_per_s(self) -> float:
        """Rover: the position gain, m/s of speed per m from the target (PSC_POS_P)."""
        return self.params["PSC_POS_P"] if not self.is_copter else DEFAULT_POS_P

    @property
    def disarm_delay_s(self) -> float:
        return self.params["DISARM_DELAY"] if self.is_copter else 0.0

    @property
    def rtl_alt_m(self) -> float:
        return self.params["RTL_ALT"] / 100.0 if self.is_copter else 0.0

    # ==========================================================================================
    # Inputs
    def handle(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """React to one received message; returns the messages to send in answer."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            return self.gcs_failsafe.on_heartbeat(msg, t_s)
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.config.sysid):
            return []
        comp = getattr(msg, "target_component", 0)
        if kind not in ("SET_MODE",) and comp not in (0, 1):
            return []
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self.commands.on_command(msg, t_s, nav)
        if kind == "SET_MODE":
            return self.commands.on_set_mode(msg, t_s, nav)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.current == 2 \
                and not self.mission.uploading:
            return self.guided_targets.on_mission_item(msg, t_s, nav)
        if kind.startswith("MISSION_"):
            return self.mission_executor.on_mission(msg, t_s, nav)
        if kind.startswith("PARAM_"):
            return self.params.handle(msg)
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            return self.guided_targets.on_position_target_local(msg, t_s, nav)
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            return self.guided_targets.on_position_target_global(msg, t_s, nav)
        if kind == "REQUEST_DATA_STREAM":
            self.streams.on_request_data_stream(msg, t_s)
        return []

    def set_mode(self, number: int, t_s: float, nav: NavState) -> tuple[bool, str]:
        """Change mode by ArduPilot number; returns (accepted, the reason or announcement)."""
        return self.commands.set_mode(number, t_s, nav)

    # ==========================================================================================
    # Per-step logic
    def setpoint(self, t_s: float, nav: NavState) -> Setpoint:
        """What the low-level controller tracks during the next physics step."""
        if not self.armed:
            return IDLE
        name = self.mode_name
        if name == "AUTO":
            return self.mission_executor.setpoint(nav)
        if name == "GUIDED":
            return self.guided_targets.setpoint(t_s, nav)
        if name == "RTL":
            return self.rtl_setpoint(nav)
        if name == "LAND":
            x, y, _ = self.hold_enu_m or nav.pos_enu_m
            return Setpoint(SetpointKind.LAND, (x, y, 0.0))
        return self.hold_setpoint(nav)

    def setpoint_of(self, kind: SetpointKind,
                    target_enu_m: tuple[float, float, float] | None = None,
                    vel_enu_mps: tuple[float, float, float] | None = None,
                    speed_mps: float | None = None) -> Setpoint:
        """The setpoint of these values: the previous one again when they are the very same
        objects (and the same speed), as they are for as long as a target holds (many
        steps)."""
        last = self._last_setpoint
        if last.kind is not kind or last.target_enu_m is not target_enu_m \
                or last.vel_enu_mps is not vel_enu_mps or last.speed_mps != speed_mps:
            last = self._last_setpoint = Setpoint(kind, target_enu_m, vel_enu_mps, speed_mps)
        return last

    def hold_setpoint(self, nav: NavState) -> Setpoint:
        """Copter: hover where the hold began; rover: stop (ArduPilot Rover HOLD)."""
        if not self.armed or not self.is_copter or (nav.on_ground and self.taking_off_to_m is None):
            return IDLE
        target = self.hold_enu_m or nav.pos_enu_m
        return self.setpoint_of(SetpointKind.POSITION, target)

    def rtl_setpoint(self, nav: NavState) -> Setpoint:
        """Home: a rover drives there; a copter flies there at ``RTL_ALT`` or above, then lands."""
        hx, hy, _ = self.home_enu_m
        if not self.is_copter:
            return Setpoint(SetpointKind.POSITION, (hx, hy, 0.0))
        if nav.on_ground:
            return IDLE
        if self.rtl_phase_land or math.hypot(nav.pos_enu_m[0] - hx, nav.pos_enu_m[1] - hy) \
                <= self.wp_radius_m:
            self.rtl_phase_land = True
            return Setpoint(SetpointKind.LAND, (hx, hy, 0.0))
        alt = max(nav.pos_enu_m[2], self.rtl_alt_m) if self.hold_enu_m is None \
            else max(self.hold_enu_m[2], self.rtl_alt_m)
        return Setpoint(SetpointKind.POSITION, (hx, hy, alt))

    def update(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """After a physics step: mission progress, take-off and landing, expiries, failsafes."""
        out: list[MAVLinkMessage] = []
        retry, note = self.mission.tick(t_s)
        out += retry
        if note:
            out += statustext(mavlink.MAV_SEVERITY_WARNING, note)
        if self.taking_off_to_m is not None and nav.pos_enu_m[2] >= self.taking_off_to_m - 0.1:
            self.taking_off_to_m = None
        if self.armed and self.mode_name == "AUTO":
            out += self.mission_executor.progress(t_s, nav)
        if self.armed and self.is_copter:
            out += self.mission_executor.landing_and_disarm(t_s, nav)
        out += self.gcs_failsafe.update(t_s, nav)
        return out

    def collided(self, t_s: float, obstacle_indices: tuple[int, ...],
                 nav: NavState) -> list[MAVLinkMessage]:
        """A collision began: count it, say so (severity CRITICAL); a rover goes to HOLD."""
        self.counters.collisions += 1
        x, y, _ = nav.pos_enu_m
        names = ",".join(str(i) for i in obstacle_indices)
        out = statustext(mavlink.MAV_SEVERITY_CRITICAL,
                         f"Collision: obstacle {names} at ({x:.2f},{y:.2f})")
        if not self.is_copter and self.mode != RoverMode.HOLD:  # as ArduPilot's crash check
            ok, note = self.commands.set_mode(RoverMode.HOLD, t_s, nav)
            out += note_statustext(note, ok)
        return out

    def take_reached(self) -> list[int]:
        """Mission items reached since the last call (for harness bookkeeping)."""
        return self.mission_executor.take_reached()

    # ==========================================================================================
    # Telemetry (streamed by ``telemetry``, bound in __init__)
    def build(self, msg_id: int, t_s: float, nav: NavState) -> MAVLinkMessage | None:
        """The current value of one message by id (None if this vehicle does not send it)."""
        return self.streams.build(msg_id, t_s, nav)
