"""The autopilot state machine of one simulated vehicle (DESIGN section 4), the core of the
autopilot and the only writer of its flight state.

:class:`Flight` owns the :class:`FlightState` (the mode in ArduPilot numbering, the arming state
and what the modes share: the hold position, the take-off in progress, the GUIDED target, the
speed override, the RTL phase, the time landed) and makes every change to it (entering a mode
and what that resets, arming, disarming, take-off, ...), and the setpoints of the modes that
have no part (hold, RTL, land here). :class:`Autopilot` holds it and the event counters, changes
mode (entering AUTO only when the mission executor allows it), hands each received message to
the part that answers it, and runs the per-step logic: the setpoint of each mode (GUIDED and
AUTO from their parts), take-off done, mission progress, landing and disarm, the GCS failsafe,
and collisions.

Its parts, each in its own module and each owning only its own state: :mod:`.commands` (SET_MODE
and commands), :mod:`.guided` (GUIDED targets), :mod:`.mission_execution` (AUTO through the
stored mission), :mod:`.streams` (message intervals and telemetry) and :mod:`.failsafe` (the GCS
failsafe). The core wires them: each is given a read-only :class:`FlightView` of the flight state
and the core's narrow callables it needs (``set_mode``, ``disarm``, ``hold_at``, ...), and
:mod:`.commands` the other parts' command handlers; no part knows the core or another part. The
mission protocol is :mod:`sitl.vehicle.mission`, the parameters :mod:`sitl.vehicle.params` (in
force: :mod:`.tuning`). Every time is simulated seconds.

No I/O: the :class:`Autopilot` is fed decoded MAVLink messages and the vehicle's navigation state
with the simulated time, and returns the messages to send and the setpoint the low-level
controller should track.
"""

from __future__ import annotations

import math

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mav_type, mavlink
from vehicles.scenario import GeoOrigin, VehicleKind, VehicleSpec, World
from sitl.vehicle.mission import MissionServer
from sitl.vehicle.autopilot.commands import Commands
from sitl.vehicle.autopilot.failsafe import GcsFailsafe
from sitl.vehicle.autopilot.flight_state import (FlightState, FlightView, PositionEnuM, read_only,
                                                 SetpointMemo)
from sitl.vehicle.autopilot.guided import GuidedTargets
from sitl.vehicle.autopilot.mission_execution import MissionExecutor
from sitl.vehicle.autopilot.records import (IDLE, AutopilotConfig, GuidedTarget, NavState,
                                            Setpoint, SetpointKind, _Counters, note_statustext,
                                            statustext)
from sitl.vehicle.autopilot.streams import Streams
from sitl.vehicle.autopilot.tuning import Tuning, default_params


class Flight:
    """The flight state of one autopilot, its changes and the setpoints made of it alone.

    The :class:`Autopilot` passes its bound methods to the parts as their narrow callables
    (``disarm``, ``hold_at``, ``set_guided``, ...) and its :attr:`view` as what they read."""

    def __init__(self, mode: CopterMode | RoverMode, is_copter: bool,
                 home_enu_m: PositionEnuM, tuning: Tuning) -> None:
        self.state = FlightState(mode)
        #: the read-only view the parts are given
        self.view = FlightView(self.state)
        self.is_copter = is_copter
        self.home_enu_m = home_enu_m
        self.tuning = tuning
        self.setpoint_of = SetpointMemo()

    # -- changes of the flight state ----------------------------------------------------------
    def be_in(self, mode: CopterMode | RoverMode) -> None:
        """Be in ``mode`` (without what entering it resets: see :meth:`enter`)."""
        self.state.mode = mode
        self.state.mode_name = mode.name

    def be_armed(self, armed: bool) -> None:
        """Be armed or not (without what :meth:`arm` and :meth:`disarm` do)."""
        self.state.armed = armed

    def enter(self, mode: CopterMode | RoverMode, nav: NavState) -> None:
        """Enter ``mode``: drop the GUIDED target, end the RTL landing, hold where the vehicle
        is and (but in GUIDED) end the take-off."""
        self.be_in(mode)
        state = self.state
        state.guided = GuidedTarget()
        state.rtl_phase_land = False
        state.hold_enu_m = nav.pos_enu_m
        if mode.name != "GUIDED":
            state.taking_off_to_m = None

    def arm(self, t_s: float, nav: NavState) -> None:
        """Arm, holding where the vehicle is (on the ground since now)."""
        state = self.state
        state.armed = True
        state.landed_since_s = t_s
        state.hold_enu_m = nav.pos_enu_m

    def disarm(self, why: str) -> list[MAVLinkMessage]:
        """Disarm now (a command, a landing, the failsafe), saying ``why``."""
        state = self.state
        state.armed = False
        state.taking_off_to_m = None
        state.guided = GuidedTarget()
        return statustext(mavlink.MAV_SEVERITY_INFO, why)

    def take_off(self, target_enu_m: PositionEnuM) -> None:
        """Take off in GUIDED to ``target_enu_m`` (its altitude the take-off's)."""
        self.state.taking_off_to_m = target_enu_m[2]
        self.state.guided = GuidedTarget(target_enu_m=target_enu_m)

    def hold_at(self, pos_enu_m: PositionEnuM) -> None:
        self.state.hold_enu_m = pos_enu_m

    def set_guided(self, target: GuidedTarget) -> None:
        self.state.guided = target

    def set_speed_override(self, speed_mps: float) -> None:
        self.state.speed_override_mps = speed_mps

    def end_rtl_landing(self) -> None:
        self.state.rtl_phase_land = False

    def set_landed_since(self, t_s: float | None) -> None:
        """The vehicle has been on the ground armed since ``t_s`` (None: it is not)."""
        self.state.landed_since_s = t_s

    def update(self, nav: NavState) -> None:
        """After a physics step: the take-off ends at its altitude."""
        state = self.state
        if state.taking_off_to_m is not None and nav.pos_enu_m[2] >= state.taking_off_to_m - 0.1:
            state.taking_off_to_m = None

    # -- what the state asks of the vehicle ---------------------------------------------------
    def speed_mps(self) -> float:
        """The speed asked of the vehicle now: a DO_CHANGE_SPEED's, else the cruise speed."""
        return self.state.speed_override_mps or self.tuning.cruise_speed_mps

    def hold_setpoint(self, nav: NavState) -> Setpoint:
        """Copter: hover where the hold began; rover: stop (ArduPilot Rover HOLD)."""
        state = self.state
        if not state.armed or not self.is_copter or \
                (nav.on_ground and state.taking_off_to_m is None):
            return IDLE
        target = state.hold_enu_m or nav.pos_enu_m
        return self.setpoint_of(SetpointKind.POSITION, target)

    def land_setpoint(self, nav: NavState) -> Setpoint:
        """LAND: descend where the hold began."""
        x, y, _ = self.state.hold_enu_m or nav.pos_enu_m
        return Setpoint(SetpointKind.LAND, (x, y, 0.0))

    def rtl_setpoint(self, nav: NavState) -> Setpoint:
        """Home: a rover drives there; a copter flies there at ``RTL_ALT`` or above, then lands."""
        hx, hy, _ = self.home_enu_m
        if not self.is_copter:
            return Setpoint(SetpointKind.POSITION, (hx, hy, 0.0))
        if nav.on_ground:
            return IDLE
        state = self.state
        if state.rtl_phase_land or math.hypot(nav.pos_enu_m[0] - hx, nav.pos_enu_m[1] - hy) \
                <= self.tuning.wp_radius_m:
            state.rtl_phase_land = True
            return Setpoint(SetpointKind.LAND, (hx, hy, 0.0))
        rtl_alt_m = self.tuning.rtl_alt_m
        alt = max(nav.pos_enu_m[2], rtl_alt_m) if state.hold_enu_m is None \
            else max(state.hold_enu_m[2], rtl_alt_m)
        return Setpoint(SetpointKind.POSITION, (hx, hy, alt))


class Autopilot:
    """The autopilot state machine of one simulated vehicle.

    Its state: :attr:`flight` (the flight state and its changes; :attr:`mode`, :attr:`armed`,
    :attr:`guided` and :attr:`speed_override_mps` are fields of it) and :attr:`counters`. Its
    parts: :attr:`commands`, :attr:`guided_targets`, :attr:`mission_executor`, :attr:`streams`
    and :attr:`gcs_failsafe`. ``telemetry(t_s, nav)`` (the streamed messages due at ``t_s``) is
    :meth:`Streams.telemetry` itself, bound in ``__init__``: it is called every step."""

    def __init__(self, spec: VehicleSpec, world: World, config: AutopilotConfig,
                 home_enu_m: PositionEnuM | None = None) -> None:
        self.spec = spec
        self.kind = spec.kind
        self.world = world
        self.origin: GeoOrigin = world.origin
        self.config = config
        self.mav_type = mav_type(spec.kind)
        self.is_copter = is_copter = spec.kind is VehicleKind.QUADROTOR
        self.home_enu_m = home_enu_m or (spec.start_m[0], spec.start_m[1], 0.0)
        #: where the local frame's origin is in the arena (m ENU)
        self.local_origin_enu_m = self.home_enu_m if config.origin_at_start else (0.0, 0.0, 0.0)
        self.mission = MissionServer(spec.kind, world, self.origin)
        self.params = default_params(spec, config)
        self.tuning = tuning = Tuning(self.params, is_copter)
        self.flight = fl = Flight(CopterMode.STABILIZE if is_copter else RoverMode.MANUAL,
                                  is_copter, self.home_enu_m, tuning)
        self._state = fl.state  # read here, written through self.flight only
        view = fl.view
        self.counters = _Counters()
        #: Corrupt datagrams the owner of the link counted (reported in SYS_STATUS.errors_comm).
        self.bad_input_count = 0
        takeoff_alt_m = spec.altitude_m or 1.0
        self.guided_targets = GuidedTargets(
            view, is_copter, world, self.local_origin_enu_m, config.velocity_target_timeout_s,
            set_guided=fl.set_guided, hold_at=fl.hold_at, setpoint_of=fl.setpoint_of,
            hold_setpoint=fl.hold_setpoint, speed_mps=fl.speed_mps)
        self.mission_executor = MissionExecutor(
            view, tuning, is_copter, self.mission, self.home_enu_m, takeoff_alt_m,
            set_mode=self.set_mode, hold_at=fl.hold_at, set_speed_override=fl.set_speed_override,
            end_rtl_landing=fl.end_rtl_landing, setpoint_of=fl.setpoint_of,
            hold_setpoint=fl.hold_setpoint, rtl_setpoint=fl.rtl_setpoint, speed_mps=fl.speed_mps)
        self.gcs_failsafe = GcsFailsafe(view, tuning, is_copter, config.gcs_failsafe_rtl,
                                        self.counters, disarm=fl.disarm, set_mode=self.set_mode)
        self.streams = Streams(self, mission_current=self.mission_executor.mission_current,
                               failsafe=self.gcs_failsafe.triggered)
        self.commands = Commands(
            view, is_copter, takeoff_alt_m, self.counters, set_mode=self.set_mode, arm=fl.arm,
            disarm=fl.disarm, take_off=fl.take_off, set_speed_override=fl.set_speed_override,
            handlers={**self.guided_targets.command_handlers(),
                      **self.mission_executor.command_handlers(),
                      **self.streams.command_handlers()})
        #: the stream intervals by message id (0: off): the streams' own table, to read
        self.intervals_s = self.streams.intervals_s
        self.telemetry = self.streams.telemetry  # no wrapper: called every step

    # -- the flight state (read by the vehicle, the harness and tests) ------------------------
    @property
    def mode(self) -> CopterMode | RoverMode:
        return self._state.mode

    @mode.setter
    def mode(self, mode: CopterMode | RoverMode) -> None:
        """Be in ``mode`` (without what entering it resets: that is :meth:`set_mode`)."""
        self.flight.be_in(mode)

    mode_name: str = read_only("_state.mode_name")  # type: ignore[assignment]

    @property
    def armed(self) -> bool:
        return self._state.armed

    @armed.setter
    def armed(self, armed: bool) -> None:
        """Be armed or not (without what arming or disarming does)."""
        self.flight.be_armed(armed)

    @property
    def guided(self) -> GuidedTarget:
        """The GUIDED target in force."""
        return self._state.guided

    @guided.setter
    def guided(self, target: GuidedTarget) -> None:
        self.flight.set_guided(target)

    speed_override_mps: float | None = read_only(
        "_state.speed_override_mps")  # type: ignore[assignment]

    # -- parameters in force (read by the vehicle's controller) --------------------------------
    wp_radius_m: float = read_only("tuning.wp_radius_m")  # type: ignore[assignment]
    pivot_angle_rad: float = read_only("tuning.pivot_angle_rad")  # type: ignore[assignment]
    pivot_rate_radps: float = read_only("tuning.pivot_rate_radps")  # type: ignore[assignment]
    pos_p_per_s: float = read_only("tuning.pos_p_per_s")  # type: ignore[assignment]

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

    # ==========================================================================================
    # Mode changes (the parts ask for them through this)
    def set_mode(self, number: int, t_s: float, nav: NavState) -> tuple[bool, str]:
        """Change mode by ArduPilot number; returns (accepted, the reason or announcement).
        Entering a mode resets what :meth:`Flight.enter` resets; AUTO resumes the mission."""
        modes = CopterMode if self.is_copter else RoverMode
        try:
            mode = modes(number)
        except ValueError:
            return False, f"Mode change to {number} failed: unknown mode"
        if mode == self._state.mode:
            return True, ""
        if mode.name == "AUTO":
            ok, why = self.mission_executor.can_enter_auto(nav)
            if not ok:
                return False, why
        self.flight.enter(mode, nav)
        if mode.name == "AUTO":
            self.mission_executor.enter_auto(nav)
        return True, f"Mode {mode.name}"

    # ==========================================================================================
    # Per-step logic
    def setpoint(self, t_s: float, nav: NavState) -> Setpoint:
        """What the low-level controller tracks during the next physics step."""
        state = self._state
        if not state.armed:
            return IDLE
        name = state.mode_name
        if name == "AUTO":
            return self.mission_executor.setpoint(nav)
        if name == "GUIDED":
            return self.guided_targets.setpoint(t_s, nav)
        if name == "RTL":
            return self.flight.rtl_setpoint(nav)
        if name == "LAND":
            return self.flight.land_setpoint(nav)
        return self.flight.hold_setpoint(nav)

    def update(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """After a physics step: mission progress, take-off and landing, expiries, failsafes."""
        out: list[MAVLinkMessage] = []
        retry, note = self.mission.tick(t_s)
        out += retry
        if note:
            out += statustext(mavlink.MAV_SEVERITY_WARNING, note)
        self.flight.update(nav)
        state = self._state
        if state.armed and state.mode_name == "AUTO":
            out += self.mission_executor.progress(t_s, nav)
        if state.armed and self.is_copter:
            out += self._landing_and_disarm(t_s, nav)
        out += self.gcs_failsafe.update(t_s, nav)
        return out

    def _landing_and_disarm(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """Copter: disarm after a landing, or after ``DISARM_DELAY`` seconds armed on the
        ground."""
        state, flight = self._state, self.flight
        if not nav.on_ground or state.taking_off_to_m is not None:
            flight.set_landed_since(None)
            return []
        run = self.mission_executor.run
        auto = state.mode_name == "AUTO"
        landing = state.mode_name in ("LAND", "RTL") or run.landing or \
            (auto and run.complete and state.rtl_phase_land)
        if auto and self.mission_executor.at_takeoff():
            flight.set_landed_since(None)
            return []
        if landing and nav.vel_enu_mps[2] >= -1e-3:
            return flight.disarm("Land complete: disarming")
        if state.landed_since_s is None:
            flight.set_landed_since(t_s)
        delay_s = self.tuning.disarm_delay_s
        if delay_s > 0 and t_s - state.landed_since_s >= delay_s:
            return flight.disarm("Auto disarmed")
        return []

    def collided(self, t_s: float, obstacle_indices: tuple[int, ...],
                 nav: NavState) -> list[MAVLinkMessage]:
        """A collision began: count it, say so (severity CRITICAL); a rover goes to HOLD."""
        self.counters.collisions += 1
        x, y, _ = nav.pos_enu_m
        names = ",".join(str(i) for i in obstacle_indices)
        out = statustext(mavlink.MAV_SEVERITY_CRITICAL,
                         f"Collision: obstacle {names} at ({x:.2f},{y:.2f})")
        if not self.is_copter and self._state.mode != RoverMode.HOLD:  # as ArduPilot's crash check
            ok, note = self.set_mode(RoverMode.HOLD, t_s, nav)
            out += note_statustext(note, ok)
        return out

    def take_reached(self) -> list[int]:
        """Mission items reached since the last call (for harness bookkeeping)."""
        return self.mission_executor.take_reached()

    def build(self, msg_id: int, t_s: float, nav: NavState) -> MAVLinkMessage | None:
        """The current value of one message by id (None if this vehicle does not send it)."""
        return self.streams.build(msg_id, t_s, nav)
