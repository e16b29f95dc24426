"""The parameter protocol (PARAM_REQUEST_LIST / _READ / PARAM_SET) for the few ArduPilot
parameters that this SITL's behaviour depends on, under their ArduPilot names and units, so
MAVProxy's ``param`` commands and QGroundControl's parameter download work.

No I/O: :meth:`ParamServer.handle` takes a decoded message and returns the answers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.mavlink import MAVLinkMessage, mavlink
from vehicles.scenario import VehicleKind


@dataclass(frozen=True)
class ParamSpec:
    name: str
    minimum: float
    maximum: float
    writable: bool = True
    integer: bool = False


COPTER_PARAMS = (
    ParamSpec("SYSID_THISMAV", 1, 254, writable=False, integer=True),
    ParamSpec("FS_GCS_TIMEOUT", 2, 120),        # s
    ParamSpec("WPNAV_RADIUS", 5, 1000),         # cm
    ParamSpec("RTL_ALT", 30, 30000),            # cm
    ParamSpec("DISARM_DELAY", 0, 127, integer=True),  # s, 0 = never
    ParamSpec("WPNAV_SPEED", 10, 2000),         # cm/s: AUTO's and GUIDED's speed
)
ROVER_PARAMS = (
    ParamSpec("SYSID_THISMAV", 1, 254, writable=False, integer=True),
    ParamSpec("FS_GCS_TIMEOUT", 2, 120),        # s
    ParamSpec("WP_RADIUS", 0.05, 100),          # m
    ParamSpec("WP_SPEED", 0, 100),              # m/s: AUTO's speed (0: CRUISE_SPEED)
    ParamSpec("CRUISE_SPEED", 0, 100),          # m/s
    ParamSpec("WP_PIVOT_ANGLE", 0, 360),        # deg: turn in place past this heading error
    ParamSpec("WP_PIVOT_RATE", 0, 360),         # deg/s: yaw rate turning in place
    ParamSpec("PSC_POS_P", 0.1, 10),            # 1/s: m/s of speed per m from the target
)


class ParamServer:
    """Parameter values of one vehicle, in ArduPilot units."""

    def __init__(self, kind: VehicleKind, values: dict[str, float]) -> None:
        self.specs = COPTER_PARAMS if kind is VehicleKind.QUADROTOR else ROVER_PARAMS
        self.values = {s.name: float(values[s.name]) for s in self.specs}
        self.refused_sets = 0

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def _value_msg(self, index: int) -> MAVLinkMessage:
        spec = self.specs[index]
        kind = mavlink.MAV_PARAM_TYPE_INT32 if spec.integer else mavlink.MAV_PARAM_TYPE_REAL32
        return mavlink.MAVLink_param_value_message(spec.name.encode(), self.values[spec.name],
                                                   kind, len(self.specs), index)

    def _index(self, name: str) -> int | None:
        for i, spec in enumerate(self.specs):
            if spec.name == name:
                return i
        return None

    def handle(self, msg: MAVLinkMessage) -> list[MAVLinkMessage]:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [self._value_msg(i) for i in range(len(self.specs))]
        if kind == "PARAM_REQUEST_READ":
            index = msg.param_index if msg.param_index >= 0 else self._index(_name(msg.param_id))
            if index is None or not 0 <= index < len(self.specs):
                return []  # ArduPilot stays silent for an unknown parameter
            return [self._value_msg(index)]
        if kind == "PARAM_SET":
            index = self._index(_name(msg.param_id))
            if index is None:
                self.refused_sets += 1
                return []
            spec = self.specs[index]
            value = float(msg.param_value)
            if spec.writable and math.isfinite(value) and spec.minimum <= value <= spec.maximum:
                self.values[spec.name] = float(round(value)) if spec.integer else value
            else:
                self.refused_sets += 1
            return [self._value_msg(index)]  # the value now in force, changed or not
        return []


def _name(raw: bytes | str) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else raw
    return text.rstrip("\x00")
