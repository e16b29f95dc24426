"""An ArduPilot-style autopilot for a simulated quadrotor or rover (DESIGN section 4).

Modes in ArduPilot numbering, arming, COMMAND_LONG / COMMAND_INT with COMMAND_ACK, take-off, land,
RTL, the mission protocol (:mod:`sitl.vehicle.mission`) and mission execution with MISSION_CURRENT and
MISSION_ITEM_REACHED, GUIDED position and velocity targets (velocity targets expire after 3 s),
message streams settable with SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM, STATUSTEXT events and
the GCS failsafe. Every time is simulated seconds.

No I/O: the :class:`Autopilot` is fed decoded MAVLink messages and the vehicle's navigation state
with the simulated time, and returns the messages to send and the setpoint the low-level
controller should track.

The parts, one responsibility a module:

- :mod:`.core`: the :class:`Autopilot` state machine (mode, arming, the per-mode setpoints, the
  per-step logic) that routes each message to its part;
- :mod:`.commands`: SET_MODE, COMMAND_LONG / COMMAND_INT, arming, take-off, land, RTL;
- :mod:`.guided`: the GUIDED position and velocity targets;
- :mod:`.mission_execution`: AUTO through the stored mission, MISSION_CURRENT /
  MISSION_ITEM_REACHED, landing and disarm;
- :mod:`.streams`: message intervals, SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM and the
  telemetry message builders;
- :mod:`.failsafe`: the GCS failsafe;
- :mod:`.records`: setpoints, the navigation state, the configuration, constants, STATUSTEXT.
"""

from sitl.vehicle.autopilot.core import Autopilot
from sitl.vehicle.autopilot.guided import _Guided
from sitl.vehicle.autopilot.records import (COPTER_ARMABLE, COPTER_HOLD_MODES, FORCE_ARM_MAGIC,
                                            IDLE, ROVER_HOLD_MODES, SW_VERSION,
                                            VELOCITY_TARGET_TIMEOUT_S, AutopilotConfig,
                                            NavState, Setpoint, SetpointKind, statustext)
from sitl.vehicle.autopilot.streams import DATA_STREAMS, DEFAULT_INTERVALS_S

__all__ = ["Autopilot", "AutopilotConfig", "NavState", "Setpoint", "SetpointKind", "IDLE",
           "statustext", "SW_VERSION", "FORCE_ARM_MAGIC", "VELOCITY_TARGET_TIMEOUT_S",
           "COPTER_ARMABLE", "COPTER_HOLD_MODES", "ROVER_HOLD_MODES", "DEFAULT_INTERVALS_S",
           "DATA_STREAMS", "_Guided"]
