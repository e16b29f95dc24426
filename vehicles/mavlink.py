"""MAVLink conventions shared by the vehicles and the ground station.

Imports pymavlink with MAVLink 2 and the ``ardupilotmega`` dialect (the one ArduPilot, MAVProxy
and QGroundControl speak), and fixes the ArduPilot flight-mode numbers of DESIGN section 4.
Everything that touches MAVLink imports the dialect from here, so both sides agree.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import os
from collections import deque
from typing import Callable

os.environ["MAVLINK20"] = "1"  # must precede the first import of pymavlink.mavutil

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from vehicles.scenario import VehicleKind  # noqa: E402
from vehicles.udppeers import PeerFilter  # noqa: E402

mavutil.set_dialect("ardupilotmega")

MAVLinkMessage = mavlink.MAVLink_message

#: Default component ids: the autopilot of a vehicle, and a mission-planner GCS.
AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
GCS_COMPONENT = mavlink.MAV_COMP_ID_MISSIONPLANNER
GCS_SYSID = 255

#: Mission/command frames whose x, y are latitude and longitude (1e-7 degrees in the _INT forms).
GLOBAL_FRAMES_INT = frozenset({
    mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
GLOBAL_FRAMES = GLOBAL_FRAMES_INT | {
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}

#: SET_POSITION_TARGET_* type_mask bits of each group of fields (a set bit: ignore the field)
IGNORE_POSITION = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE |
                   mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE |
                   mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)
IGNORE_VELOCITY = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE |
                   mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE |
                   mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
IGNORE_ACCELERATION = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE |
                       mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE |
                       mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
IGNORE_YAW_RATE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
#: a target of the position only, and of the velocity only
POSITION_ONLY_MASK = IGNORE_VELOCITY | IGNORE_ACCELERATION | IGNORE_YAW | IGNORE_YAW_RATE
VELOCITY_ONLY_MASK = IGNORE_POSITION | IGNORE_ACCELERATION | IGNORE_YAW | IGNORE_YAW_RATE


class CopterMode(enum.IntEnum):
    """ArduPilot Copter custom_mode numbers (the subset this SITL flies)."""

    STABILIZE = 0
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


class RoverMode(enum.IntEnum):
    """ArduPilot Rover custom_mode numbers (the subset this SITL drives)."""

    MANUAL = 0
    HOLD = 4
    LOITER = 5
    AUTO = 10
    RTL = 11
    GUIDED = 15


ModeEnum = type[CopterMode] | type[RoverMode]


def mode_enum(kind: VehicleKind) -> ModeEnum:
    return CopterMode if kind is VehicleKind.QUADROTOR else RoverMode


def mav_type(kind: VehicleKind) -> int:
    """HEARTBEAT.type of a vehicle kind."""
    if kind is VehicleKind.QUADROTOR:
        return mavlink.MAV_TYPE_QUADROTOR
    return mavlink.MAV_TYPE_GROUND_ROVER


def mode_name(mav_type_id: int, custom_mode: int) -> str:
    """The ArduPilot name of a custom mode for a HEARTBEAT.type, as pymavlink names it."""
    mapping = mavutil.mode_mapping_bynumber(mav_type_id) or {}
    return mapping.get(custom_mode, f"Mode({custom_mode})")


def mode_number(mav_type_id: int, name: str) -> int | None:
    """The ArduPilot custom mode number for a mode name (pymavlink's table), or None."""
    mapping = mavutil.mode_mapping_byname(mav_type_id) or {}
    return mapping.get(name.upper())


def message_id(name: str) -> int:
    """MAVLink message id of a message name such as ``GLOBAL_POSITION_INT``."""
    return getattr(mavlink, f"MAVLINK_MSG_ID_{name}")


def message_name(msg_id: int) -> str | None:
    cls = mavlink.mavlink_map.get(msg_id)
    return None if cls is None else cls.msgname


class Codec:
    """MAVLink 2 packing and parsing with no socket: bytes in, messages out.

    Used where messages cross an in-memory link (the deterministic harness) so that they are
    encoded and decoded exactly as on the wire. Corrupt input is counted in ``bad_data``.
    """

    class _Sink:
        def __init__(self) -> None:
            self.chunks: list[bytes] = []

        def write(self, data: bytes) -> None:
            self.chunks.append(bytes(data))

    def __init__(self, source_system: int, source_component: int) -> None:
        self._sink = Codec._Sink()
        self.mav = mavlink.MAVLink(self._sink, srcSystem=source_system,
                                   srcComponent=source_component)
        self.mav.robust_parsing = True
        self.bad_data = 0

    def encode(self, msg: MAVLinkMessage) -> bytes:
        self.mav.send(msg)
        return self._sink.chunks.pop()

    def decode(self, data: bytes) -> list[MAVLinkMessage]:
        if self._is_whole_frame(data):
            return self._decode_frame(data)
        out = []
        for m in self.mav.parse_buffer(data) or []:
            if m.get_type() == "BAD_DATA":
                self.bad_data += 1
            else:
                out.append(m)
        return out

    def _is_whole_frame(self, data: bytes) -> bool:
        """``data`` is exactly one MAVLink 2 frame (by its length field) with no partial input
        pending and no unknown incompat flag: what one encode() gives."""
        mav = self.mav
        if len(data) < 3 or data[0] != mavlink.PROTOCOL_MARKER_V2 or mav.buf_len() != 0:
            return False
        flags = data[2]
        if flags & ~mavlink.MAVLINK_IFLAG_SIGNED:
            return False
        signature = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if flags & mavlink.MAVLINK_IFLAG_SIGNED \
            else 0
        return len(data) == mavlink.HEADER_LEN_V2 + data[1] + 2 + signature

    def _decode_frame(self, data: bytes) -> list[MAVLinkMessage]:
        """One whole frame decoded as parse_buffer would, without its byte-by-byte framing
        (a few microseconds a message): the same checks (CRC, length, signature), counters and
        BAD_DATA accounting."""
        mav = self.mav
        mav.total_bytes_received += len(data)
        mav.total_packets_received += 1
        try:
            msg = mav.decode(bytearray(data))
        except mavlink.MAVError:
            mav.total_receive_errors += 1
            self.bad_data += 1
            return []
        return [msg]


def _valid_frame(data: bytes, signing_key: bytes | None) -> bool:
    """Whether ``data`` starts with a valid MAVLink frame: its CRC right and, with
    ``signing_key``, signed with it (a parser of its own, so the link's is left as it was)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    if signing_key is not None:
        parser.signing.secret_key = signing_key
        parser.signing.allow_unsigned_callback = lambda mav, msg_id: False
    try:
        msgs = parser.parse_buffer(data) or []
    except mavlink.MAVError:
        return False
    return any(m.get_type() != "BAD_DATA" for m in msgs)


class MavlinkEndpoint:
    """A pymavlink connection (any connection string) with counted bad input.

    ``poll()`` drains what has arrived; corrupt or foreign datagrams (BAD_DATA: bad prefix, CRC or
    length, or a refused signature) are counted in ``bad_data`` and dropped, never raised. With a
    ``signing_key`` outgoing messages are signed, and unsigned, wrongly signed or replayed input is
    refused (counted in ``signature_rejects`` too; see :func:`_signature_before_timestamp`).
    This is the only socket code of the MAVLink side; vehicles and ground station both use it.
    """

    def __init__(self, connection: str, source_system: int, source_component: int,
                 signing_key: bytes | None = None) -> None:
        try:
            self.conn = mavutil.mavlink_connection(connection, source_system=source_system,
                                                   source_component=source_component,
                                                   dialect="ardupilotmega", autoreconnect=True)
        except (OSError, ValueError) as exc:
            raise MavlinkConnectionError(connection, str(exc)) from None
        self.connection = connection
        self.conn.robust_parsing = True
        self.conn.mav.robust_parsing = True
        self.conn.first_byte = False  # stay on MAVLink 2 whatever arrives first
        self.bad_data = 0
        self.bad_reasons: dict[str, int] = {}
        self._datagrams = isinstance(self.conn, mavutil.mavudp)
        #: messages handed to the transport (a lockstep round's count of what it sent)
        self.sent = 0
        #: what :meth:`take` has read and not yet handed out: a message, or None for bad data
        self._inbox: deque[MAVLinkMessage | None] = deque()
        #: messages and bad datagrams handed out by :meth:`take`
        self.taken = 0
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=lambda mav, msg_id: False)
            self.conn.mav.check_signature = _signature_before_timestamp(self.conn.mav)
        #: a UDP link takes only its peers' datagrams (:mod:`vehicles.udppeers`)
        self.peers = PeerFilter(self.conn, lambda data: _valid_frame(data, signing_key)) \
            if self._datagrams else None
        if self.peers is not None:
            self.conn.recv = self.peers.recv

    @property
    def signature_rejects(self) -> int:
        """Messages refused by signing: unsigned, wrongly signed, or replayed (a timestamp not
        after the last one of its stream). Each refused message counts once (it is also one
        ``bad_data``, reason "Invalid signature"); 0 without a signing key."""
        s = self.conn.mav.signing
        # with allow_unsigned_callback set, every refused message passes through reject_count
        # (badsig_count counts the wrongly signed ones a second time)
        return s.reject_count if s.secret_key is not None else 0

    def poll(self, limit: int = 1000) -> list[MAVLinkMessage]:
        """Every message that has arrived (at most ``limit``), without blocking."""
        out: list[MAVLinkMessage] = []
        for _ in range(limit):
            try:
                m = self.conn.recv_msg()
            except (OSError, mavlink.MAVError) as exc:
                self._count_bad(type(exc).__name__)
                continue
            if m is None:
                self._drop_truncated_frame()
                if not self.readable(0.0):
                    break
                continue
            if m.get_type() == "BAD_DATA":
                self._count_bad(str(getattr(m, "reason", "bad data")).split(" in ")[0])
                continue
            out.append(m)
        return out

    def _drop_truncated_frame(self) -> None:
        """Over UDP a frame never spans datagrams: what the parser holds after a datagram's last
        whole frame is the start of a truncated one, and kept, it would swallow the frames of
        the next datagram. It is counted and dropped. (On a stream link it is kept: the rest
        of the frame is still to come.)"""
        mav = self.conn.mav
        if self._datagrams and mav.buf_len():
            self._count_bad("truncated frame")
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
            mav.have_prefix_error = False

    def _count_bad(self, reason: str) -> None:
        self.bad_data += 1
        self.bad_reasons[reason] = self.bad_reasons.get(reason, 0) + 1

    def readable(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` wall seconds for input; True when some is there."""
        import select

        fd = getattr(self.conn, "fd", None)
        if fd is None:
            return False
        try:
            ready, _, _ = select.select([fd], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return False
        return bool(ready)

    def send(self, msg: MAVLinkMessage) -> bool:
        """Send ``msg``; False when it could not go anywhere: a ``udpin`` end that has not yet
        heard from its peer (so does not know where it is), or a transport error (nobody
        listening yet on ``udpout``, TCP reconnecting: MAVLink is lossy anyway)."""
        if self._datagrams and self.conn.udp_server and not self.conn.clients:
            return False
        try:
            self.conn.mav.send(msg)
        except OSError:
            return False
        self.sent += 1
        return True

    def take(self, total: int | None = None, stop: Callable[[], bool] | None = None,
             poll_wall_s: float = 0.05) -> list[MAVLinkMessage] | None:
        """What has arrived, in order (``total`` None); or, for a lockstep round, exactly
        what makes ``total`` messages and bad datagrams taken since the start, waiting for
        them (the peer counted them as sent, so they are on their way). None if ``stop()``
        becomes true first (checked every ``poll_wall_s`` wall seconds)."""
        while total is not None and self.taken + len(self._inbox) < total:
            if stop is not None and stop():
                return None
            if self.readable(poll_wall_s):
                self._fill()
        if total is None:
            self._fill()
        n = len(self._inbox) if total is None else total - self.taken
        out = [self._inbox.popleft() for _ in range(n)]
        self.taken += n
        return [m for m in out if m is not None]

    def skip_to(self, total: int) -> None:
        """Count ``total`` messages taken so far (a restarted participant's link: what its
        predecessor took is gone); what has arrived and not been taken stays next."""
        self.taken = max(self.taken, total)

    def trim_to(self, total: int) -> int:
        """Drop what has arrived beyond ``total`` messages in all (the last words of a peer
        process that ended, which its peer's count never took in); how many were dropped."""
        self._fill()
        extra = self.taken + len(self._inbox) - max(total, self.taken)
        for _ in range(max(extra, 0)):
            self._inbox.pop()
        return max(extra, 0)

    def _fill(self) -> None:
        bad = self.bad_data
        self._inbox.extend(self.poll())
        self._inbox.extend([None] * (self.bad_data - bad))

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> "MavlinkEndpoint":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _signature_before_timestamp(mav: "mavlink.MAVLink") -> Callable[[bytearray, int, int], bool]:
    """``mav.check_signature`` that checks a signed frame's signature before its timestamp.

    pymavlink's own check (2.4.50) stores a frame's timestamp as the newest of its stream
    (link id, system, component) *before* it compares the signature, so one forged frame with the
    stream's ids and a far-future timestamp, however wrongly signed, makes every later authentic
    frame of that stream "old" and refused: anyone who can send a datagram could silence a
    link. Here the signature is compared first (in constant time), as the MAVLink C library
    does, and only an authentic frame reaches pymavlink's timestamp rules (a replayed or
    older frame refused; a new stream accepted within a minute of the newest timestamp seen).
    """
    check_timestamp = mav.check_signature

    def check(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        key = mav.signing.secret_key
        if key is None:
            return check_timestamp(msgbuf, src_system, src_component)
        digest = hashlib.sha256(bytes(key) + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return False
        return check_timestamp(msgbuf, src_system, src_component)

    return check


def any_readable(endpoints: "list[MavlinkEndpoint]", timeout_s: float) -> bool:
    """Wait up to ``timeout_s`` wall seconds for input on any of ``endpoints``."""
    import select

    fds = [fd for e in endpoints if (fd := getattr(e.conn, "fd", None)) is not None]
    if not fds:
        return False
    try:
        return bool(select.select(fds, [], [], max(timeout_s, 0.0))[0])
    except (OSError, ValueError):
        return False


class MavlinkConnectionError(OSError):
    """A connection string that could not be opened."""

    def __init__(self, connection: str, reason: str) -> None:
        super().__init__(f"MAVLink connection {connection!r}: {reason}")
