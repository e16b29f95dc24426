"""MAVLink 2 signing set up on a vehicle, as a ground station does it (SETUP_SIGNING).

An ArduPilot vehicle stores the key it is sent in SETUP_SIGNING and from then on signs what it
sends and ignores unsigned input, on every link but its first MAVLink channel (a board's USB
port, which ArduPilot always trusts). :func:`setup_signing` sends the key over an unsigned link,
then checks the setup took: over a signed link the vehicle is heard again (only signed messages
get through), and on another of its links an unsigned request goes unanswered. Blocking, wall
time: it runs before the mission.
"""

from __future__ import annotations

import logging
import time

from vehicles.mavlink import GCS_COMPONENT, GCS_SYSID, MavlinkEndpoint, mavlink

__all__ = ["SigningError", "setup_signing"]

log = logging.getLogger(__name__)

#: seconds since the Unix epoch of MAVLink signing's epoch (2015-01-01)
SIGNING_EPOCH_UNIX_S = 1420070400
#: wall seconds to wait for an answer before sending again
ANSWER_WALL_S = 2.0


class SigningError(Exception):
    """Signing could not be set up on a vehicle (one line)."""


def _heard(endpoint: MavlinkEndpoint, sysid: int, kind: str, wait_wall_s: float) -> bool:
    deadline = time.monotonic() + wait_wall_s
    while time.monotonic() < deadline:
        if any(m.get_type() == kind and m.get_srcSystem() == sysid for m in endpoint.poll()):
            return True
        endpoint.readable(0.05)
    return False


def setup_signing(connection: str, key: bytes, sysid: int, check: str | None = None,
                  timeout_wall_s: float = 60.0, name: str = "vehicle") -> None:
    """Send ``key`` (32 bytes) to the vehicle of ``sysid`` at ``connection`` and check that
    it signs from then on and, on the link ``check`` (another of its ports: ArduPilot takes
    unsigned input on its first one always), ignores unsigned requests.

    Raises:
        SigningError: the vehicle was not heard, or did not take the key, in time.
    """
    deadline = time.monotonic() + timeout_wall_s
    stamp = int((time.time() - SIGNING_EPOCH_UNIX_S) * 1e5)
    while time.monotonic() < deadline:
        with MavlinkEndpoint(connection, GCS_SYSID, GCS_COMPONENT) as plain:
            if not _heard(plain, sysid, "HEARTBEAT", min(ANSWER_WALL_S * 5,
                                                        deadline - time.monotonic())):
                continue
            plain.send(mavlink.MAVLink_setup_signing_message(sysid, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                                              list(key), stamp))
        with MavlinkEndpoint(connection, GCS_SYSID, GCS_COMPONENT, key) as signed:
            if not _heard(signed, sysid, "HEARTBEAT", ANSWER_WALL_S):
                continue  # the key did not take (or the heartbeat was lost): again
        if check is not None:
            _refuses_unsigned(check, sysid, name)
        log.info("%s: MAVLink 2 signing set up (SETUP_SIGNING)%s", name,
                 f"; unsigned requests on {check} go unanswered" if check else "")
        return
    raise SigningError(f"{name}: signing not set up on {connection} within "
                       f"{timeout_wall_s:g} s")


def _refuses_unsigned(connection: str, sysid: int, name: str) -> None:
    with MavlinkEndpoint(connection, GCS_SYSID, GCS_COMPONENT) as plain:
        if not _heard(plain, sysid, "HEARTBEAT", ANSWER_WALL_S * 5):  # its address
            raise SigningError(f"{name}: nothing heard on {connection}")
        plain.send(mavlink.MAVLink_param_request_read_message(
            sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, b"SYSID_THISMAV", -1))
        plain.send(mavlink.MAVLink_param_request_read_message(
            sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, b"MAV_SYSID", -1))
        if _heard(plain, sysid, "PARAM_VALUE", ANSWER_WALL_S):
            raise SigningError(f"{name}: signing set up, but an unsigned request is still "
                               f"answered on {connection}")
