"""The autopilot's records and constants: what it hands the low-level controller
(:class:`Setpoint` of a :class:`SetpointKind`, :data:`IDLE`), what it is told of its vehicle
(:class:`NavState`), the GUIDED target in force (:class:`GuidedTarget`), how it is configured
(:class:`AutopilotConfig`), its event counters, the mode sets and magic numbers of ArduPilot it
follows, and the STATUSTEXT messages it says things with (:func:`statustext`,
:func:`note_statustext`).

Every time is simulated seconds.
"""

from __future__ import annotations

import enum
import zlib
from dataclasses import dataclass

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mavlink

SW_VERSION = (0, 1, 0)
FORCE_ARM_MAGIC = 21196
VELOCITY_TARGET_TIMEOUT_S = 3.0


class SetpointKind(enum.Enum):
    IDLE = "idle"            # disarmed, or landed and waiting: no motion
    POSITION = "position"    # go to target_enu_m (rover: its x, y)
    VELOCITY = "velocity"    # track vel_enu_mps
    LAND = "land"            # quadrotor: descend over target_enu_m's x, y


@dataclass(frozen=True)
class Setpoint:
    kind: SetpointKind
    target_enu_m: tuple[float, float, float] | None = None
    vel_enu_mps: tuple[float, float, float] | None = None
    speed_mps: float | None = None


IDLE = Setpoint(SetpointKind.IDLE)


@dataclass(frozen=True)
class NavState:
    """What the autopilot knows of its vehicle (its EKF output on a real one)."""

    pos_enu_m: tuple[float, float, float]
    vel_enu_mps: tuple[float, float, float]
    yaw_rad: float
    yaw_rate_radps: float
    on_ground: bool


@dataclass(frozen=True)
class GuidedTarget:
    """The GUIDED target in force: a position, or a velocity until ``vel_expiry_s``; neither
    (the default) holds."""

    target_enu_m: tuple[float, float, float] | None = None
    vel_enu_mps: tuple[float, float, float] | None = None
    vel_expiry_s: float = 0.0


@dataclass(frozen=True)
class AutopilotConfig:
    sysid: int
    gcs_timeout_s: float = 5.0
    gcs_failsafe_rtl: bool = False
    wp_radius_m: float = 0.1
    disarm_delay_s: float = 10.0
    rtl_alt_m: float | None = None
    velocity_target_timeout_s: float = VELOCITY_TARGET_TIMEOUT_S
    #: the local frame (LOCAL_POSITION_NED, GPS_GLOBAL_ORIGIN, local GUIDED targets) starts at
    #: the vehicle's start, as ArduPilot's EKF origin does where it got its first fix; else at
    #: the arena's corner
    origin_at_start: bool = False


COPTER_ARMABLE = {CopterMode.STABILIZE, CopterMode.GUIDED, CopterMode.LOITER, CopterMode.BRAKE}
COPTER_HOLD_MODES = {CopterMode.STABILIZE, CopterMode.LOITER, CopterMode.BRAKE}
ROVER_HOLD_MODES = {RoverMode.MANUAL, RoverMode.HOLD, RoverMode.LOITER}


def statustext(severity: int, text: str) -> list[MAVLinkMessage]:
    """STATUSTEXT messages for ``text``: one, or 50-character chunks with a common id."""
    data = text.encode("utf-8", "replace")
    if len(data) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, data)]
    ident = (zlib.crc32(data) & 0xFFFE) + 1
    chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
    if len(chunks[-1]) == 50:
        chunks.append(b"")  # a full last chunk is followed by an empty one that ends the text
    return [mavlink.MAVLink_statustext_message(severity, c, ident, n) for n, c in enumerate(chunks)]


def note_statustext(note: str, ok: bool) -> list[MAVLinkMessage]:
    """The STATUSTEXT of a mode change's announcement (INFO) or refusal (WARNING); none for no
    note."""
    if not note:
        return []
    sev = mavlink.MAV_SEVERITY_INFO if ok else mavlink.MAV_SEVERITY_WARNING
    return statustext(sev, note)


@dataclass
class _Counters:
    """The autopilot's event counts (the core and the parts that count are given this one)."""

    commands: int = 0
    unsupported_commands: int = 0
    collisions: int = 0
    failsafes: int = 0
