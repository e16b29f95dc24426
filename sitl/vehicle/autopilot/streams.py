"""The autopilot's message streams: which messages it sends on its own and how often, set with
SET_MESSAGE_INTERVAL (MAV_CMD_SET_MESSAGE_INTERVAL, asked back with MAV_CMD_GET_MESSAGE_INTERVAL)
and REQUEST_DATA_STREAM, and the builders of the telemetry messages (HEARTBEAT, SYS_STATUS,
positions, attitude, home, origin, AUTOPILOT_VERSION; MISSION_CURRENT comes from the mission
executor).

:class:`Streams` owns the intervals and the next-due times; it builds from a read-only view of the
autopilot (:class:`AutopilotView`), asks the GCS failsafe whether it has triggered and the mission
executor for MISSION_CURRENT through callables the core passes. Every time is simulated seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from vehicles.frames import enu_to_geodetic, enu_to_ned, yaw_enu_to_heading
from vehicles.mavlink import (CopterMode, MAVLinkMessage, RoverMode, mavlink, message_id,
                              message_name)
from vehicles.scenario import GeoOrigin, VehicleSpec
from sitl.vehicle.autopilot.flight_state import CommandHandler, CommandPosition
from sitl.vehicle.autopilot.records import SW_VERSION, AutopilotConfig, NavState

#: the largest int32, MESSAGE_INTERVAL.interval_us's type [us]
INT32_MAX = 2 ** 31 - 1

#: Streamed messages and their default intervals (simulated seconds; 0 = off).
DEFAULT_INTERVALS_S: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 1.0,
    "MISSION_CURRENT": 1.0,
    "GLOBAL_POSITION_INT": 0.25,
    "LOCAL_POSITION_NED": 0.25,
    "ATTITUDE": 0.25,
    "VFR_HUD": 0.5,
    "HOME_POSITION": 5.0,
    "GPS_GLOBAL_ORIGIN": 5.0,
    "EKF_STATUS_REPORT": 1.0,
}

#: REQUEST_DATA_STREAM groups, as ArduPilot maps them.
DATA_STREAMS: dict[int, tuple[str, ...]] = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
}
DATA_STREAMS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    name for group in list(DATA_STREAMS.values()) for name in group)

#: The messages this vehicle can send, by id, and the method suffix that builds each.
_BUILDERS: dict[int, str] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat",
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: "sys_status",
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: "gps_raw_int",
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: "mission_current",
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_int",
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position_ned",
    mavlink.MAVLINK_MSG_ID_ATTITUDE: "attitude",
    mavlink.MAVLINK_MSG_ID_VFR_HUD: "vfr_hud",
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: "home_position",
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: "gps_global_origin",
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "autopilot_version",
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: "ekf_status_report",
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: "system_time",
}
#: EKF_STATUS_REPORT.flags of a healthy EKF using its GPS (what ArduPilot's says once it flies)
EKF_HEALTHY_FLAGS = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ |
                     mavlink.EKF_VELOCITY_VERT | mavlink.EKF_POS_HORIZ_REL |
                     mavlink.EKF_POS_HORIZ_ABS | mavlink.EKF_POS_VERT_ABS |
                     mavlink.EKF_PRED_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_ABS)


class AutopilotView(Protocol):
    """What the telemetry reads of the autopilot (and never writes)."""

    spec: VehicleSpec
    config: AutopilotConfig
    origin: GeoOrigin
    mav_type: int
    home_enu_m: tuple[float, float, float]
    local_origin_enu_m: tuple[float, float, float]
    bad_input_count: int

    @property
    def mode(self) -> CopterMode | RoverMode: ...

    @property
    def mode_name(self) -> str: ...

    @property
    def armed(self) -> bool: ...


class Streams:
    """The streamed messages of one autopilot: their intervals, when each is next due, and how
    each message is built.

    Its ports: ``autopilot`` (read only), ``mission_current`` (MISSION_CURRENT, built by the
    mission executor) and ``failsafe`` (whether the GCS failsafe has triggered)."""

    def __init__(self, autopilot: AutopilotView, *,
                 mission_current: Callable[[], MAVLinkMessage],
                 failsafe: Callable[[], bool]) -> None:
        self.ap = autopilot
        self._mission_current = mission_current
        self._failsafe = failsafe
        self.intervals_s = {message_id(n): v for n, v in DEFAULT_INTERVALS_S.items()}
        self.next_due_s: dict[int, float] = {}
        self._earliest_due_s = -math.inf

    def command_handlers(self) -> dict[int, CommandHandler]:
        """The commands this part answers (handed on by :mod:`.commands`)."""
        R = mavlink
        return {R.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_interval,
                R.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_interval,
                R.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
                R.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home_position,
                R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_autopilot_capabilities}

    # -- commands -----------------------------------------------------------------------------
    def _cmd_set_interval(self, params: list[float], pos: CommandPosition, t_s: float,
                          nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        return self.set_interval(int(params[0]), params[1], t_s), []

    def _cmd_get_interval(self, params: list[float], pos: CommandPosition, t_s: float,
                          nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        return self.get_interval(int(params[0]))

    def _cmd_request_message(self, params: list[float], pos: CommandPosition, t_s: float,
                             nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        msg = self.build(int(params[0]), t_s, nav)
        return (mavlink.MAV_RESULT_ACCEPTED, [msg]) if msg is not None \
            else (mavlink.MAV_RESULT_UNSUPPORTED, [])

    def _cmd_get_home_position(self, params: list[float], pos: CommandPosition, t_s: float,
                               nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        return mavlink.MAV_RESULT_ACCEPTED, [self.build(mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                                                        t_s, nav)]

    def _cmd_autopilot_capabilities(self, params: list[float], pos: CommandPosition, t_s: float,
                                    nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        return mavlink.MAV_RESULT_ACCEPTED, [self.build(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                                        t_s, nav)]

    # -- intervals ----------------------------------------------------------------------------
    def set_interval(self, msg_id: int, interval_us: float, t_s: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 the default, else microseconds; the
        MAV_RESULT."""
        name = message_name(msg_id)
        if name is None or (name not in DEFAULT_INTERVALS_S and not self._buildable(msg_id)):
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.intervals_s[msg_id] = 0.0
        elif interval_us == 0:
            self.intervals_s[msg_id] = DEFAULT_INTERVALS_S.get(name, 0.0)
        else:
            self.intervals_s[msg_id] = interval_us * 1e-6
        self.next_due_s[msg_id] = t_s
        self._earliest_due_s = t_s
        return mavlink.MAV_RESULT_ACCEPTED

    def get_interval(self, mid: int) -> tuple[int, list[MAVLinkMessage]]:
        """MAV_CMD_GET_MESSAGE_INTERVAL: the MAV_RESULT and the MESSAGE_INTERVAL answer."""
        R = mavlink
        if message_name(mid) is None:
            return R.MAV_RESULT_FAILED, []
        iv = self.intervals_s.get(mid)  # MESSAGE_INTERVAL: -1 off, 0 not sent by this vehicle
        # an interval longer than MESSAGE_INTERVAL's int32 holds is said as the longest it does
        us = 0 if iv is None else (-1 if iv <= 0 else min(int(iv * 1e6), INT32_MAX))
        return R.MAV_RESULT_ACCEPTED, [R.MAVLink_message_interval_message(mid, us)]

    def on_request_data_stream(self, msg: MAVLinkMessage, t_s: float) -> None:
        names = DATA_STREAMS.get(int(msg.req_stream_id), ())
        rate = float(msg.req_message_rate)
        for name in names:
            mid = message_id(name)
            if msg.start_stop == 0 or rate <= 0:
                self.intervals_s[mid] = 0.0
            else:
                self.intervals_s[mid] = 1.0 / rate
                self.next_due_s[mid] = t_s
                self._earliest_due_s = t_s

    # -- telemetry ----------------------------------------------------------------------------
    def telemetry(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """The streamed messages that are due at ``t_s``."""
        if t_s + 1e-9 < self._earliest_due_s:
            return []
        out = []
        earliest = math.inf
        for mid, interval in self.intervals_s.items():
            if interval <= 0:
                continue
            due = self.next_due_s.get(mid, t_s)
            if t_s + 1e-9 >= due:
                msg = self.build(mid, t_s, nav)
                if msg is not None:
                    out.append(msg)
                due = due + interval if due + interval > t_s else t_s + interval
                self.next_due_s[mid] = due
            if due < earliest:
                earliest = due
        self._earliest_due_s = earliest
        return out

    def _buildable(self, msg_id: int) -> bool:
        return msg_id in _BUILDERS

    def build(self, msg_id: int, t_s: float, nav: NavState) -> MAVLinkMessage | None:
        """The current value of one message by id (None if this vehicle does not send it)."""
        name = _BUILDERS.get(msg_id)
        if name is None:
            return None
        if name == "mission_current":
            return self._mission_current()
        return getattr(self, f"_msg_{name}")(t_s, nav)

    # -- the message builders ---------------------------------------------------------------
    def _msg_heartbeat(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        R = mavlink
        ap = self.ap
        base = R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if ap.armed:
            base |= R.MAV_MODE_FLAG_SAFETY_ARMED
        if ap.mode_name in ("AUTO", "GUIDED", "RTL", "LAND"):
            base |= R.MAV_MODE_FLAG_GUIDED_ENABLED | R.MAV_MODE_FLAG_STABILIZE_ENABLED
        if ap.mode_name == "AUTO":
            base |= R.MAV_MODE_FLAG_AUTO_ENABLED
        if self._failsafe():
            status = R.MAV_STATE_CRITICAL
        else:
            status = R.MAV_STATE_ACTIVE if ap.armed else R.MAV_STATE_STANDBY
        return R.MAVLink_heartbeat_message(ap.mav_type, R.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                           int(ap.mode), status, 3)

    def _time_boot_ms(self, t_s: float) -> int:
        return int(t_s * 1000) & 0xFFFFFFFF

    def _msg_sys_status(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        R = mavlink
        sensors = R.MAV_SYS_STATUS_SENSOR_GPS | R.MAV_SYS_STATUS_SENSOR_3D_GYRO | \
            R.MAV_SYS_STATUS_AHRS | R.MAV_SYS_STATUS_PREARM_CHECK
        errors = min(self.ap.bad_input_count, 0xFFFF)
        return R.MAVLink_sys_status_message(sensors, sensors, sensors, 0, 0xFFFF, -1, -1, 0,
                                            errors, 0, 0, 0, 0)

    def _geodetic(self, nav: NavState) -> tuple[float, float, float]:
        return enu_to_geodetic(self.ap.origin, *nav.pos_enu_m)

    def _msg_global_position_int(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        lat, lon, alt = self._geodetic(nav)
        vn, ve, vd = enu_to_ned(*nav.vel_enu_mps)
        hdg = int(round(math.degrees(yaw_enu_to_heading(nav.yaw_rad)) * 100)) % 36000
        rel = nav.pos_enu_m[2] - self.ap.home_enu_m[2]
        return mavlink.MAVLink_global_position_int_message(
            self._time_boot_ms(t_s), int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt * 1000)), int(round(rel * 1000)), int(round(vn * 100)),
            int(round(ve * 100)), int(round(vd * 100)), hdg)

    def _local_enu_m(self, pos_enu_m: tuple[float, float, float]
                     ) -> tuple[float, float, float]:
        """A position of the arena in the local frame (which starts at the local origin)."""
        ox, oy, oz = self.ap.local_origin_enu_m
        return pos_enu_m[0] - ox, pos_enu_m[1] - oy, pos_enu_m[2] - oz

    def _msg_local_position_ned(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        n, e, d = enu_to_ned(*self._local_enu_m(nav.pos_enu_m))
        vn, ve, vd = enu_to_ned(*nav.vel_enu_mps)
        return mavlink.MAVLink_local_position_ned_message(self._time_boot_ms(t_s), n, e, d,
                                                          vn, ve, vd)

    def _msg_gps_raw_int(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        lat, lon, alt = self._geodetic(nav)
        vx, vy, _ = nav.vel_enu_mps
        speed = math.hypot(vx, vy)
        cog = int(round(math.degrees(math.atan2(vx, vy)) * 100)) % 36000 if speed > 0.01 else 0
        return mavlink.MAVLink_gps_raw_int_message(
            int(t_s * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
            int(round(lon * 1e7)), int(round(alt * 1000)), 30, 50, int(round(speed * 100)), cog, 12)

    def _msg_attitude(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        yaw_ned = math.atan2(math.sin(yaw_enu_to_heading(nav.yaw_rad)),
                             math.cos(yaw_enu_to_heading(nav.yaw_rad)))
        return mavlink.MAVLink_attitude_message(self._time_boot_ms(t_s), 0.0, 0.0, yaw_ned,
                                                0.0, 0.0, -nav.yaw_rate_radps)

    def _msg_vfr_hud(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        vx, vy, vz = nav.vel_enu_mps
        speed = math.hypot(vx, vy)
        heading = int(round(math.degrees(yaw_enu_to_heading(nav.yaw_rad)))) % 360
        throttle = 0 if not self.ap.armed else min(100, int(30 + 70 * speed /
                                                            max(self.ap.spec.max_speed_mps, 1e-6)))
        return mavlink.MAVLink_vfr_hud_message(speed, speed, heading, throttle,
                                               self.ap.origin.alt_m + nav.pos_enu_m[2], vz)

    def _msg_home_position(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        home_enu_m = self.ap.home_enu_m
        lat, lon, alt = enu_to_geodetic(self.ap.origin, *home_enu_m)
        n, e, d = enu_to_ned(*self._local_enu_m(home_enu_m))
        return mavlink.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), n, e, d,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t_s * 1e6))

    def _msg_gps_global_origin(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        lat, lon, alt = enu_to_geodetic(self.ap.origin, *self.ap.local_origin_enu_m)
        return mavlink.MAVLink_gps_global_origin_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(t_s * 1e6))

    def _msg_ekf_status_report(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        return mavlink.MAVLink_ekf_status_report_message(EKF_HEALTHY_FLAGS, 0.01, 0.01, 0.01,
                                                         0.0, 0.0, 0.0)

    def _msg_system_time(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        return mavlink.MAVLink_system_time_message(0, self._time_boot_ms(t_s))

    def _msg_autopilot_version(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        R = mavlink
        caps = (R.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | R.MAV_PROTOCOL_CAPABILITY_MISSION_INT |
                R.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT |
                R.MAV_PROTOCOL_CAPABILITY_COMMAND_INT |
                R.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED |
                R.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT |
                R.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        major, minor, patch = SW_VERSION
        version = (major << 24) | (minor << 16) | (patch << 8) | R.FIRMWARE_VERSION_TYPE_DEV
        return R.MAVLink_autopilot_version_message(caps, version, 0, 0, 0, [0] * 8, [0] * 8,
                                                   [0] * 8, 0, 0, self.ap.config.sysid)
