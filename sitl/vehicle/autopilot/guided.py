"""GUIDED targets of the autopilot: SET_POSITION_TARGET_LOCAL_NED (local, offset and body frames),
SET_POSITION_TARGET_GLOBAL_INT, MAV_CMD_DO_REPOSITION and ArduPilot's "fly to here" MISSION_ITEM
with current = 2, each a position target inside the arena or a velocity target that expires after
``velocity_target_timeout_s`` (3 s by default), and the setpoint they make in GUIDED. A target
that is not finite (NaN or infinite: MAVLink floats can carry them) is refused, with a STATUSTEXT
(or the MISSION_ACK of a "fly to here"), and the one in force kept.

:class:`GuidedTargets` keeps no state: the target in force (a :class:`GuidedTarget`) is the
flight state's, read through the core's :class:`FlightView` and put in force with the core's
``set_guided``. Every time is simulated seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from vehicles.frames import geodetic_to_enu, ned_to_enu, yaw_enu_to_heading
from vehicles.mavlink import IGNORE_POSITION, IGNORE_VELOCITY, MAVLinkMessage, mavlink
from vehicles.scenario import World
from sitl.vehicle.mission import ARENA_TOLERANCE_M
from sitl.vehicle.autopilot.flight_state import (CommandHandler, CommandPosition, FlightView,
                                                 HoldAt, NavSetpoint, PositionEnuM, SetGuided,
                                                 SetpointOf)
from sitl.vehicle.autopilot.records import (IDLE, GuidedTarget, NavState, Setpoint, SetpointKind,
                                            statustext)


class GuidedTargets:
    """The GUIDED targets of one autopilot: what sets one, and what it makes the vehicle track.

    Its ports: ``flight`` (read only), ``set_guided`` and ``hold_at`` (the only state it
    changes), ``setpoint_of`` and ``hold_setpoint`` (the setpoints the core makes) and
    ``speed_mps`` (the speed asked now)."""

    def __init__(self, flight: FlightView, is_copter: bool, world: World,
                 local_origin_enu_m: PositionEnuM, velocity_target_timeout_s: float, *,
                 set_guided: SetGuided, hold_at: HoldAt, setpoint_of: SetpointOf,
                 hold_setpoint: NavSetpoint, speed_mps: Callable[[], float]) -> None:
        self.flight = flight
        self.is_copter = is_copter
        self.world = world
        self.origin = world.origin
        self.local_origin_enu_m = local_origin_enu_m
        self.velocity_target_timeout_s = velocity_target_timeout_s
        self._set_guided = set_guided
        self._hold_at = hold_at
        self._setpoint_of = setpoint_of
        self._hold_setpoint = hold_setpoint
        self._speed_mps = speed_mps

    def command_handlers(self) -> dict[int, CommandHandler]:
        """The command this part answers (handed on by :mod:`.commands`)."""
        return {mavlink.MAV_CMD_DO_REPOSITION: self._cmd_reposition}

    def allowed(self, nav: NavState) -> bool:
        flight = self.flight
        if flight.mode_name != "GUIDED" or not flight.armed:
            return False
        return not (self.is_copter and nav.on_ground and flight.taking_off_to_m is None)

    def _global_target(self, lat: float, lon: float, alt: float, frame: int,
                       nav: NavState) -> PositionEnuM | None:
        origin = self.origin
        e, n, _ = geodetic_to_enu(origin, lat, lon)
        if frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
            up = alt - origin.alt_m
        else:
            up = alt
        if not self.is_copter or (alt == 0 and frame != mavlink.MAV_FRAME_GLOBAL_INT):
            up = nav.pos_enu_m[2] if self.is_copter else 0.0
        if not self.world.contains(e, n, margin_m=-ARENA_TOLERANCE_M) or \
                not math.isfinite(up):  # a NaN latitude or longitude is outside the arena too
            return None
        return e, n, up

    def _accept_position(self, target: PositionEnuM) -> list[MAVLinkMessage]:
        """Track ``target`` if it is a place in the arena (a NaN or infinite coordinate, which
        a MAVLink float can hold, is refused: it would make the vehicle's state NaN)."""
        if not all(math.isfinite(v) for v in target):
            return statustext(mavlink.MAV_SEVERITY_WARNING, "Guided target not finite")
        if not self.world.contains(target[0], target[1], margin_m=-ARENA_TOLERANCE_M):
            return statustext(mavlink.MAV_SEVERITY_WARNING, "Guided target outside arena")
        self._set_guided(GuidedTarget(target_enu_m=target))
        return []

    def _accept_velocity(self, vel: tuple[float, float, float],
                         t_s: float) -> list[MAVLinkMessage]:
        """Track ``vel`` until it expires if it is finite (refused as :meth:`_accept_position`
        refuses a target that is not)."""
        if not self.is_copter:
            vel = (vel[0], vel[1], 0.0)
        if not all(math.isfinite(v) for v in vel):
            return statustext(mavlink.MAV_SEVERITY_WARNING, "Guided velocity not finite")
        self._set_guided(GuidedTarget(vel_enu_mps=vel,
                                      vel_expiry_s=t_s + self.velocity_target_timeout_s))
        return []

    # -- the messages and the command that set a target ---------------------------------------
    def on_position_target_local(self, msg: MAVLinkMessage, t_s: float,
                                 nav: NavState) -> list[MAVLinkMessage]:
        if not self.allowed(nav):
            return []
        mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
        heading = yaw_enu_to_heading(nav.yaw_rad)
        body = frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
        offset = frame in (mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED,
                           mavlink.MAV_FRAME_BODY_NED)
        if frame not in (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
                         mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED):
            return statustext(mavlink.MAV_SEVERITY_WARNING, f"Guided frame {frame} unsupported")

        def to_enu(n: float, e: float, d: float) -> tuple[float, float, float]:
            if body:  # body x forward, y right: rotate by the heading
                c, s = math.cos(heading), math.sin(heading)
                n, e = c * n - s * e, s * n + c * e
            return ned_to_enu(n, e, d)

        if mask & IGNORE_POSITION != IGNORE_POSITION:
            dx, dy, dz = to_enu(msg.x, msg.y, msg.z)
            if offset:
                x, y, z = nav.pos_enu_m
            else:  # the local frame's origin
                x, y, z = self.local_origin_enu_m
            target = (x + dx, y + dy, z + dz)
            if not self.is_copter:
                target = (target[0], target[1], 0.0)
            return self._accept_position(target)
        if mask & IGNORE_VELOCITY != IGNORE_VELOCITY:
            return self._accept_velocity(to_enu(msg.vx, msg.vy, msg.vz), t_s)
        return []

    def on_position_target_global(self, msg: MAVLinkMessage, t_s: float,
                                  nav: NavState) -> list[MAVLinkMessage]:
        if not self.allowed(nav):
            return []
        mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
        if mask & IGNORE_POSITION != IGNORE_POSITION:
            origin = self.origin
            e, n, _ = geodetic_to_enu(origin, msg.lat_int * 1e-7, msg.lon_int * 1e-7)
            up = msg.alt - origin.alt_m if frame in (mavlink.MAV_FRAME_GLOBAL,
                                                     mavlink.MAV_FRAME_GLOBAL_INT) else msg.alt
            return self._accept_position((e, n, up if self.is_copter else 0.0))
        if mask & IGNORE_VELOCITY != IGNORE_VELOCITY:
            return self._accept_velocity(ned_to_enu(msg.vx, msg.vy, msg.vz), t_s)
        return []

    def on_mission_item(self, msg: MAVLinkMessage, t_s: float,
                        nav: NavState) -> list[MAVLinkMessage]:
        """ArduPilot's "fly to here": a MISSION_ITEM(_INT) with current = 2 in GUIDED."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
        if not math.isfinite(msg.z):  # the altitude (param7) a MAVLink float may leave NaN
            return [mavlink.MAVLink_mission_ack_message(src[0], src[1],
                                                        mavlink.MAV_MISSION_INVALID_PARAM7)]
        target = None
        if self.allowed(nav):
            target = self._global_target(msg.x * scale, msg.y * scale, msg.z, int(msg.frame), nav)
        if target is None:
            return [mavlink.MAVLink_mission_ack_message(src[0], src[1], mavlink.MAV_MISSION_ERROR)]
        self._set_guided(GuidedTarget(target_enu_m=target))
        return [mavlink.MAVLink_mission_ack_message(src[0], src[1], mavlink.MAV_MISSION_ACCEPTED)]

    def reposition(self, pos: CommandPosition,
                   nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        """MAV_CMD_DO_REPOSITION to (lat, lon, alt, frame): the MAV_RESULT and any STATUSTEXT."""
        flight = self.flight
        if flight.mode_name != "GUIDED" or not flight.armed:
            return mavlink.MAV_RESULT_DENIED, []
        target = self._global_target(pos[0], pos[1], pos[2], pos[3], nav)
        if target is None:
            return mavlink.MAV_RESULT_DENIED, statustext(mavlink.MAV_SEVERITY_WARNING,
                                                         "Reposition outside arena")
        self._set_guided(GuidedTarget(target_enu_m=target))
        return mavlink.MAV_RESULT_ACCEPTED, []

    def _cmd_reposition(self, params: list[float], pos: CommandPosition, t_s: float,
                        nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        return self.reposition(pos, nav)

    # -- per step ---------------------------------------------------------------------------
    def setpoint(self, t_s: float, nav: NavState) -> Setpoint:
        """The setpoint in GUIDED: the velocity target until it expires (then hold where the
        vehicle is), the position target, or the hold."""
        flight = self.flight
        g = flight.guided
        if self.is_copter and nav.on_ground and flight.taking_off_to_m is None:
            return IDLE
        if g.vel_enu_mps is not None:
            if t_s <= g.vel_expiry_s:
                return self._setpoint_of(SetpointKind.VELOCITY, vel_enu_mps=g.vel_enu_mps)
            self._set_guided(GuidedTarget())
            self._hold_at(nav.pos_enu_m)
        if g.target_enu_m is not None:
            return self._setpoint_of(SetpointKind.POSITION, g.target_enu_m,
                                     speed_mps=self._speed_mps())
        return self._hold_setpoint(nav)
