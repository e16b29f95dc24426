"""The autopilot's flight state, the read-only view of it its parts are given, and the narrow
callables (ports) through which they ask the core to change it.

:class:`FlightState` is what the modes share: the mode (and its name), the arming state, the hold
point, the take-off in progress, the GUIDED target in force, the speed override, the RTL landing
phase and since when the vehicle has been on the ground armed. The core (:mod:`.core`) owns it
and is the only one that writes it; a part reads it through a :class:`FlightView`, which has no
setters, and asks for a change through one of the callables typed here, passed in by the core
(mode changes only through ``set_mode``, :data:`SetMode`).
:class:`SetpointMemo` is the core's one cache of the setpoint last made. Every time is simulated
seconds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Protocol

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode
from sitl.vehicle.autopilot.records import IDLE, GuidedTarget, NavState, Setpoint, SetpointKind

#: a position in the arena (m ENU)
PositionEnuM = tuple[float, float, float]
#: a command's position: (lat, lon, alt, frame) of COMMAND_INT, or param5..7 of COMMAND_LONG
CommandPosition = tuple[float, float, float, int]

#: change mode by ArduPilot number at ``t_s``: (accepted, the reason or announcement)
SetMode = Callable[[int, float, NavState], tuple[bool, str]]
#: arm now (at ``t_s``, where ``nav`` is)
Arm = Callable[[float, NavState], None]
#: disarm now, saying why: the STATUSTEXT
Disarm = Callable[[str], list[MAVLinkMessage]]
#: take off to a target (its altitude is the take-off's)
TakeOff = Callable[[PositionEnuM], None]
#: hold at a position from now on
HoldAt = Callable[[PositionEnuM], None]
#: put a GUIDED target in force
SetGuided = Callable[[GuidedTarget], None]
#: override the speed (m/s), as a DO_CHANGE_SPEED does
SetSpeedOverride = Callable[[float], None]
#: the setpoint of a mode the core makes (hold, RTL) for the vehicle at ``nav``
NavSetpoint = Callable[[NavState], Setpoint]
#: a command handed on to the part that answers it: (param1..param4, the position, t_s, nav) to
#: (the MAV_RESULT, any messages to send with the COMMAND_ACK)
CommandHandler = Callable[[list[float], CommandPosition, float, NavState],
                          tuple[int, list[MAVLinkMessage]]]


class SetpointOf(Protocol):
    """Make the setpoint of these values (see :class:`SetpointMemo`)."""

    def __call__(self, kind: SetpointKind, target_enu_m: PositionEnuM | None = None,
                 vel_enu_mps: tuple[float, float, float] | None = None,
                 speed_mps: float | None = None) -> Setpoint: ...


@dataclass
class FlightState:
    """What the autopilot's modes share; written by the core alone."""

    mode: CopterMode | RoverMode
    armed: bool = False
    #: where the vehicle holds (None: where it is)
    hold_enu_m: PositionEnuM | None = None
    #: the altitude of the take-off in progress (m; None: none)
    taking_off_to_m: float | None = None
    guided: GuidedTarget = field(default_factory=GuidedTarget)
    #: a DO_CHANGE_SPEED's speed (None: the cruise speed)
    speed_override_mps: float | None = None
    #: RTL has reached home and lands
    rtl_phase_land: bool = False
    #: since when the vehicle has been on the ground armed (None: it is not)
    landed_since_s: float | None = None
    #: ``mode.name``, kept with it by the core: read every step, and an enum's name is a slow
    #: descriptor
    mode_name: str = field(init=False)

    def __post_init__(self) -> None:
        self.mode_name = self.mode.name


def read_only(path: str) -> property:
    """A property that reads ``self.<path>`` (a dotted path of attributes) and has no setter:
    how a view, or the core, shows a state it does not let its reader write."""
    return property(attrgetter(path), doc=f"``{path}``, read-only")


class FlightView:
    """A :class:`FlightState` as a part sees it: every field can be read, none written (each
    field below is the state's own, typed as there)."""

    __slots__ = ("_state",)

    def __init__(self, state: FlightState) -> None:
        self._state = state

    mode: CopterMode | RoverMode = read_only("_state.mode")  # type: ignore[assignment]
    mode_name: str = read_only("_state.mode_name")  # type: ignore[assignment]
    armed: bool = read_only("_state.armed")  # type: ignore[assignment]
    hold_enu_m: PositionEnuM | None = read_only("_state.hold_enu_m")  # type: ignore[assignment]
    taking_off_to_m: float | None = read_only("_state.taking_off_to_m")  # type: ignore[assignment]
    guided: GuidedTarget = read_only("_state.guided")  # type: ignore[assignment]
    speed_override_mps: float | None = read_only(
        "_state.speed_override_mps")  # type: ignore[assignment]
    rtl_phase_land: bool = read_only("_state.rtl_phase_land")  # type: ignore[assignment]
    landed_since_s: float | None = read_only("_state.landed_since_s")  # type: ignore[assignment]


class SetpointMemo:
    """Makes setpoints: the previous one again when its values are the very same objects (and
    the same speed), as they are for as long as a target holds (many steps)."""

    def __init__(self) -> None:
        self._last = IDLE

    def __call__(self, kind: SetpointKind, target_enu_m: PositionEnuM | None = None,
                 vel_enu_mps: tuple[float, float, float] | None = None,
                 speed_mps: float | None = None) -> Setpoint:
        last = self._last
        if last.kind is not kind or last.target_enu_m is not target_enu_m \
                or last.vel_enu_mps is not vel_enu_mps or last.speed_mps != speed_mps:
            last = self._last = Setpoint(kind, target_enu_m, vel_enu_mps, speed_mps)
        return last
