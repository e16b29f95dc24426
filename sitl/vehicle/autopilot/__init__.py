"""An ArduPilot-style autopilot for a simulated quadrotor or rover (DESIGN section 4).

Modes in ArduPilot numbering, arming, COMMAND_LONG / COMMAND_INT with COMMAND_ACK, take-off, land,
RTL, the mission protocol (:mod:`sitl.vehicle.mission`) and mission execution with
MISSION_CURRENT and MISSION_ITEM_REACHED, GUIDED position and velocity targets (velocity targets
expire after 3 s), message streams settable with SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM,
STATUSTEXT events and the GCS failsafe. Every time is simulated seconds.

No I/O: the :class:`Autopilot` is fed decoded MAVLink messages and the vehicle's navigation state
with the simulated time, and returns the messages to send and the setpoint the low-level
controller should track.

The wiring: the core (:mod:`.core`) owns the :class:`FlightState` (mode, arming, hold point,
take-off, GUIDED target, speed override, RTL phase, time landed) and is its only writer. Each
part is built by the core and given a read-only :class:`FlightView` of it and the core's narrow
callables for the changes it may ask for (``set_mode``: only the core changes mode; ``disarm``,
``hold_at``, ...); the commands part is also given the other parts' command handlers. No part
imports the core or a sibling, or holds either. The modules, one responsibility each:

- :mod:`.core`: the :class:`Autopilot`, which builds and wires the parts, routes each message
  to its part, changes mode and runs the per-step logic (setpoint, landing and disarm,
  collisions), and its ``Flight``, the writer of the flight state (entering a mode, arming,
  take-off, ...) with the hold, RTL and land setpoints;
- :mod:`.commands`: SET_MODE, COMMAND_LONG / COMMAND_INT, arming, take-off, land, RTL;
- :mod:`.guided`: the GUIDED position and velocity targets;
- :mod:`.mission_execution`: AUTO through the stored mission, MISSION_CURRENT /
  MISSION_ITEM_REACHED;
- :mod:`.streams`: message intervals, SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM and the
  telemetry message builders;
- :mod:`.failsafe`: the GCS failsafe;
- at the bottom, importing none of the above: :mod:`.flight_state` (the flight state, its
  read-only view, the ports' types), :mod:`.tuning` (the parameters in force) and
  :mod:`.records` (setpoints, the navigation state, the configuration, constants, STATUSTEXT).
"""

from sitl.vehicle.autopilot.core import Autopilot
from sitl.vehicle.autopilot.flight_state import FlightState, FlightView
from sitl.vehicle.autopilot.records import (COPTER_ARMABLE, COPTER_HOLD_MODES, FORCE_ARM_MAGIC,
                                            IDLE, ROVER_HOLD_MODES, SW_VERSION,
                                            VELOCITY_TARGET_TIMEOUT_S, AutopilotConfig,
                                            GuidedTarget, NavState, Setpoint, SetpointKind,
                                            statustext)
from sitl.vehicle.autopilot.streams import DATA_STREAMS, DEFAULT_INTERVALS_S

__all__ = ["Autopilot", "AutopilotConfig", "NavState", "Setpoint", "SetpointKind", "IDLE",
           "statustext", "SW_VERSION", "FORCE_ARM_MAGIC", "VELOCITY_TARGET_TIMEOUT_S",
           "COPTER_ARMABLE", "COPTER_HOLD_MODES", "ROVER_HOLD_MODES", "DEFAULT_INTERVALS_S",
           "DATA_STREAMS", "GuidedTarget", "FlightState", "FlightView"]
