"""A vehicle made ready before the mission: its parameters set, its frames known, its checks passed.

A vehicle that coopnav did not start is not ready at once: ArduPilot takes 20-40 s of its own
time for a GPS fix, its EKF origin, home and its pre-arm checks, and refuses to arm until then.
:class:`Preparation` is what the ground station does with one vehicle between its first
heartbeat and the mission's start:

- writes the parameters of its autopilot's table (:mod:`gcs.station.vehicleparams`): each read
  first, written, and read back from the PARAM_VALUE echo, told as an event;
- asks for HOME_POSITION and GPS_GLOBAL_ORIGIN until they have come (the origin of the
  vehicle's local frame, which :class:`~gcs.station.telemetry.VehicleTelemetry` moves to the
  arena's);
- waits until the vehicle says it can fly (:func:`not_ready`), telling what it still waits for
  whenever that changes.

Nothing here waits: :meth:`Preparation.step` is called once a period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from vehicles.mavlink import mavlink
from vehicles.scenario import Scenario, VehicleSpec

from gcs.station import procedures
from gcs.station.exchanges import Exchange
from gcs.station.mavclient import VehicleClient
from gcs.station.telemetry import VehicleState
from gcs.station.vehicleparams import ParamSetting, autopilot_kind, param_settings

__all__ = ["EKF_NEEDED", "Preparation", "ParamOutcome", "not_ready"]

#: the EKF_STATUS_REPORT flags a vehicle must have to fly a mission: attitude, horizontal
#: velocity and absolute horizontal and vertical position (ArduPilot's EKF has them once it
#: "is using GPS")
EKF_NEEDED = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_ABS |
              mavlink.EKF_POS_VERT_ABS)
#: ... and none of these
EKF_BAD = mavlink.EKF_CONST_POS_MODE | mavlink.EKF_UNINITIALIZED
#: simulated seconds between requests for a message that has not come
REQUEST_PERIOD_S = 2.0
#: a parameter read back counts as the value written within this (float32 rounding)
PARAM_REL_TOL = 1e-5

Note = Callable[..., None]


def not_ready(state: VehicleState) -> tuple[str, ...]:
    """What ``state`` says the vehicle still lacks to fly a mission (empty: ready)."""
    missing = []
    if state.gps_fix_type is None or state.gps_fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
        missing.append("GPS 3D fix")
    flags = state.ekf_flags
    if flags is None or flags & EKF_NEEDED != EKF_NEEDED or flags & EKF_BAD:
        missing.append("EKF position")
    if state.home is None:
        missing.append("home")
    if state.origin is None:
        missing.append("EKF origin")
    if state.prearm_ok is False:
        missing.append("pre-arm checks")
    return tuple(missing)


@dataclass(frozen=True)
class ParamOutcome:
    """One parameter as the preparation left it: the value before, the value read back
    (None: no answer), and whether it is the value asked."""

    setting: ParamSetting
    before: float | None
    after: float | None

    @property
    def ok(self) -> bool:
        return self.after is not None and math.isclose(self.after, self.setting.value,
                                                       rel_tol=PARAM_REL_TOL, abs_tol=1e-6)


class Preparation:
    """One vehicle readied for the mission (see the module docstring); ``note(t_s, kind,
    text, **data)`` tells events, ``only_frames``: a mission taken over, whose vehicles fly
    already (only their origin and home are asked for)."""

    def __init__(self, name: str, client: VehicleClient, spec: VehicleSpec, scenario: Scenario,
                 note: Note, only_frames: bool = False) -> None:
        self.name, self.client, self.spec, self.scenario = name, client, spec, scenario
        self.note = note
        self.only_frames = only_frames
        self._params: list[tuple[ParamSetting, Exchange, Exchange | None]] = []
        self._params_begun = only_frames
        self.outcomes: list[ParamOutcome] = []
        self._asked_s: dict[str, float] = {}
        self._told: tuple[str, ...] | None = None
        self._texts_told = 0
        #: when the vehicle was first found ready (simulated s; None: not yet)
        self.ready_s: float | None = None

    # -- the period's work ---------------------------------------------------------------------
    def step(self, t_s: float) -> bool:
        """The period's work at ``t_s``; True once the vehicle is ready and its parameters
        are set."""
        self.tell_texts(t_s)
        self._begin_params(t_s)
        self._follow_params(t_s)
        state = self.client.state
        self._ask("HOME_POSITION", state.home is None, t_s)
        self._ask("GPS_GLOBAL_ORIGIN", state.origin is None, t_s)
        if self.only_frames:
            missing: tuple[str, ...] = () if state.origin is not None else ("EKF origin",)
        else:
            missing = not_ready(state)
        if missing != self._told:
            self._told = missing
            if missing:
                self.note(t_s, "waiting", f"{self.name}: waiting for {', '.join(missing)}",
                          vehicle=self.name, missing=list(missing))
        if missing or self._params:
            return False
        if self.ready_s is None:
            self.ready_s = t_s
            self.note(t_s, "ready", f"{self.name}: ready to fly", vehicle=self.name)
        return True

    def missing(self) -> tuple[str, ...]:
        """What the vehicle still lacks, and the parameters not yet set."""
        out = not_ready(self.client.state) if not self.only_frames else ()
        if self._params:
            out += ("its parameters set",)
        return out

    def tell_texts(self, t_s: float, max_severity: int = mavlink.MAV_SEVERITY_DEBUG) -> None:
        """The vehicle's status texts since the last call of at most ``max_severity``
        (MAV_SEVERITY: the lower, the graver), each an event."""
        state = self.client.state
        new = min(state.statustext_count - self._texts_told, len(state.statustexts))
        self._texts_told = state.statustext_count
        for severity, text in state.statustexts[len(state.statustexts) - new:]:
            if severity > max_severity:
                continue
            self.note(t_s, "statustext", f"{self.name} says: {text}", vehicle=self.name,
                      severity=severity)

    def _ask(self, message: str, needed: bool, t_s: float) -> None:
        if not needed or t_s - self._asked_s.get(message, -math.inf) < REQUEST_PERIOD_S:
            return
        if self.client.pending(what=f"request {message}"):
            return
        self._asked_s[message] = t_s
        self.client.begin_request_message(message)

    # -- parameters ----------------------------------------------------------------------------
    def _begin_params(self, t_s: float) -> None:
        if self._params_begun or self.client.state.last_heartbeat_s is None:
            return
        self._params_begun = True
        table = autopilot_kind(self.client.state.autopilot, self.spec.kind)
        if table is None:
            self.note(t_s, "param", f"{self.name}: no parameter table for its autopilot "
                      f"({self.client.state.autopilot}); its own tuning is kept",
                      vehicle=self.name)
            return
        for setting in param_settings(table, self.spec, self.scenario):
            read = self.client.submit(procedures.param_read(setting.name))
            self._params.append((setting, read, None))

    def _follow_params(self, t_s: float) -> None:
        still = []
        for setting, read, write in self._params:
            if write is None:
                if not read.finished:
                    still.append((setting, read, None))
                elif not read.ok:
                    self._told_param(t_s, ParamOutcome(setting, None, None), str(read.error))
                else:
                    write = self.client.submit(procedures.param_write(setting.name,
                                                                      setting.value))
                    still.append((setting, read, write))
                continue
            if not write.finished:
                still.append((setting, read, write))
                continue
            before = float(read.result.param_value)
            after = float(write.result.param_value) if write.ok else None
            self._told_param(t_s, ParamOutcome(setting, before, after),
                             None if write.ok else str(write.error))
        self._params = still

    def _told_param(self, t_s: float, outcome: ParamOutcome, error: str | None) -> None:
        self.outcomes.append(outcome)
        s = outcome.setting
        if outcome.ok:
            text = f"{self.name}: {s.name} = {outcome.after:g} (was {outcome.before:g}; {s.why})"
        elif outcome.after is not None:
            text = (f"{self.name}: {s.name} kept {outcome.after:g}, not {s.value:g} "
                    f"(the vehicle refused it)")
        else:
            text = f"{self.name}: {s.name} not set: {error}"
        self.note(t_s, "param", text, vehicle=self.name, param=s.name, value=s.value,
                  before=outcome.before, after=outcome.after, ok=outcome.ok)
