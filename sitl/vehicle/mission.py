"""The vehicle side of the MAVLink mission protocol (mavlink.io "Mission Protocol").

Upload, download, clear and set-current of the MISSION type, with item 0 as home as on
ArduPilot. An upload is a transaction: the items are checked as they arrive and the stored
mission is replaced only when the last one is accepted, so a refused or timed-out upload keeps the
previous mission (and the vehicle says so with MISSION_ACK and STATUSTEXT). Timeouts are in
simulated seconds, ArduPilot's (MissionItemProtocol): an item not come within 1 s is asked
for again, and an upload silent for 8 s is abandoned.

No I/O: :meth:`MissionServer.handle` and :meth:`MissionServer.tick` take decoded messages and the
simulated time and return the messages to send.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from vehicles.frames import enu_to_geodetic, geodetic_to_enu
from vehicles.mavlink import GLOBAL_FRAMES, MAVLinkMessage, mavlink
from vehicles.scenario import GeoOrigin, VehicleKind, World

#: simulated seconds before a requested item is asked for again, and the requests made again
#: before the upload is abandoned (ArduPilot: 1 s, and 8 s without an item)
ITEM_TIMEOUT_S = 1.0
MAX_RETRIES = 7
MAX_ITEMS = 700
#: How far outside the arena a position may resolve and still count as inside: one unit of
#: 1e-7 degrees is 1.1 cm, so a point on the edge may round to just beyond it.
ARENA_TOLERANCE_M = 0.015

LOCAL_FRAMES = {mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_ENU}
ABSOLUTE_ALT_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT}
SUPPORTED_FRAMES = GLOBAL_FRAMES | LOCAL_FRAMES | {mavlink.MAV_FRAME_MISSION}

NAV_COMMANDS = {
    VehicleKind.QUADROTOR: {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF,
                            mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH},
    VehicleKind.ROVER: {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH},
}
DO_COMMANDS = {mavlink.MAV_CMD_DO_CHANGE_SPEED}
POSITIONLESS = {mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_DO_CHANGE_SPEED}


@dataclass(frozen=True)
class MissionItem:
    """One stored mission item, kept in MISSION_ITEM_INT form for download.

    ``x``/``y`` are degrees * 1e7 in the global frames and metres * 1e4 in the local ones, as in
    MISSION_ITEM_INT. ``target_enu_m`` is the resolved local position (None: "here", for items
    without a position or with lat = lon = 0).
    """

    seq: int
    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    target_enu_m: tuple[float, float, float] | None


class MissionItemError(ValueError):
    """An item the vehicle refuses; ``result`` is the MAV_MISSION_RESULT to answer with."""

    def __init__(self, result: int, reason: str) -> None:
        self.result = result
        super().__init__(reason)


def item_from_message(msg: MAVLinkMessage, origin: GeoOrigin, world: World,
                      kind: VehicleKind) -> MissionItem:
    """Check a MISSION_ITEM(_INT) against this vehicle and the arena; raises MissionItemError."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    frame, command = int(msg.frame), int(msg.command)
    if command not in NAV_COMMANDS[kind] | DO_COMMANDS:
        raise MissionItemError(mavlink.MAV_MISSION_UNSUPPORTED,
                               f"Item {msg.seq}: command {command} unsupported")
    if frame not in SUPPORTED_FRAMES:
        raise MissionItemError(mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
                               f"Item {msg.seq}: frame {frame} unsupported")
    params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
    if not all(math.isfinite(p) or math.isnan(p) for p in params) or not math.isfinite(msg.z):
        raise MissionItemError(mavlink.MAV_MISSION_INVALID, f"Item {msg.seq}: bad value")
    if not is_int:  # MISSION_ITEM's x and y are floats: NaN or infinite is no place at all
        for value, result in ((msg.x, mavlink.MAV_MISSION_INVALID_PARAM5_X),
                              (msg.y, mavlink.MAV_MISSION_INVALID_PARAM6_Y)):
            if not math.isfinite(value):
                raise MissionItemError(result, f"Item {msg.seq}: position not finite")
    if frame in GLOBAL_FRAMES:
        x = int(msg.x) if is_int else int(round(float(msg.x) * 1e7))
        y = int(msg.y) if is_int else int(round(float(msg.y) * 1e7))
    else:
        x = int(msg.x) if is_int else int(round(float(msg.x) * 1e4))
        y = int(msg.y) if is_int else int(round(float(msg.y) * 1e4))
    z = float(msg.z)
    target = _resolve(frame, command, x, y, z, origin)
    if target is not None and command not in POSITIONLESS:
        if not world.contains(target[0], target[1], margin_m=-ARENA_TOLERANCE_M):
            w, h = world.size_m
            field = mavlink.MAV_MISSION_INVALID_PARAM5_X if not 0 <= target[1] <= h \
                else mavlink.MAV_MISSION_INVALID_PARAM6_Y
            raise MissionItemError(field, f"Item {msg.seq} outside arena "
                                          f"({target[0]:.1f},{target[1]:.1f})")
    return MissionItem(int(msg.seq), frame, command, int(msg.autocontinue), params, x, y, z, target)


def _resolve(frame: int, command: int, x: int, y: int, z: float,
             origin: GeoOrigin) -> tuple[float, float, float] | None:
    if command in POSITIONLESS or frame == mavlink.MAV_FRAME_MISSION:
        return None
    if frame in GLOBAL_FRAMES:
        if x == 0 and y == 0:
            return None
        e, n, _ = geodetic_to_enu(origin, x * 1e-7, y * 1e-7)
        up = z - origin.alt_m if frame in ABSOLUTE_ALT_FRAMES else z
        return e, n, up
    if frame == mavlink.MAV_FRAME_LOCAL_NED:
        return y * 1e-4, x * 1e-4, -z
    return x * 1e-4, y * 1e-4, z  # MAV_FRAME_LOCAL_ENU


def home_item(home_enu_m: tuple[float, float, float], origin: GeoOrigin) -> MissionItem:
    lat, lon, alt = enu_to_geodetic(origin, *home_enu_m)
    return MissionItem(0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 1,
                       (0.0, 0.0, 0.0, 0.0), int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
                       home_enu_m)


def item_message(item: MissionItem, target: tuple[int, int], as_int: bool,
                 current: int) -> MAVLinkMessage:
    """MISSION_ITEM_INT (or the float MISSION_ITEM) for a download."""
    p1, p2, p3, p4 = item.params
    if as_int:
        return mavlink.MAVLink_mission_item_int_message(
            target[0], target[1], item.seq, item.frame, item.command, current, item.autocontinue,
            p1, p2, p3, p4, item.x, item.y, item.z, mavlink.MAV_MISSION_TYPE_MISSION)
    scale = 1e-7 if item.frame in GLOBAL_FRAMES else 1e-4
    return mavlink.MAVLink_mission_item_message(
        target[0], target[1], item.seq, item.frame, item.command, current, item.autocontinue,
        p1, p2, p3, p4, item.x * scale, item.y * scale, item.z, mavlink.MAV_MISSION_TYPE_MISSION)


def _ack(target: tuple[int, int], result: int, mission_type: int = 0) -> MAVLinkMessage:
    return mavlink.MAVLink_mission_ack_message(target[0], target[1], result, mission_type)


@dataclass(frozen=True)
class MissionReplaced:
    """Emitted when an upload or clear commits: the new items, without home (item 0)."""

    items: tuple[MissionItem, ...]


@dataclass
class _Upload:
    partner: tuple[int, int]
    count: int
    items: list[MissionItem]
    deadline_s: float
    retries: int = 0

    @property
    def expected(self) -> int:
        return len(self.items)


class MissionServer:
    """Mission store and protocol state machine of one vehicle (MISSION type only)."""

    def __init__(self, kind: VehicleKind, world: World, origin: GeoOrigin,
                 item_timeout_s: float = ITEM_TIMEOUT_S, max_retries: int = MAX_RETRIES) -> None:
        self.kind = kind
        self.world = world
        self.origin = origin
        self.item_timeout_s = item_timeout_s
        self.max_retries = max_retries
        self.items: tuple[MissionItem, ...] = ()  # without home; seq 1..n
        self._upload: _Upload | None = None
        #: the partner and item count of the last upload accepted: its last item sent again
        #: (the MISSION_ACK was lost) is answered with the ACK again, as the protocol asks
        self._accepted: tuple[tuple[int, int], int] | None = None
        self.refused_uploads = 0

    @property
    def count(self) -> int:
        """Items as the protocol counts them: home plus the stored items."""
        return len(self.items) + 1

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def handle(self, msg: MAVLinkMessage, t_s: float, home_enu_m: tuple[float, float, float],
               current_seq: int) -> tuple[list[MAVLinkMessage], MissionReplaced | None, str | None]:
        """Answer one mission-protocol message.

        Returns (messages to send, the committed mission if this message completed an upload or
        clear, a STATUSTEXT-worthy note or None).
        """
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        mission_type = getattr(msg, "mission_type", 0)
        if kind == "MISSION_COUNT":
            return self._on_count(msg, src, t_s, mission_type)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, src, t_s)
        if kind == "MISSION_REQUEST_LIST":
            if mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
                return [mavlink.MAVLink_mission_count_message(src[0], src[1], 0, mission_type)], \
                    None, None
            return [mavlink.MAVLink_mission_count_message(src[0], src[1], self.count, 0)], None, None
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if mission_type != mavlink.MAV_MISSION_TYPE_MISSION or not 0 <= msg.seq < self.count:
                return [_ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)], None, None
            item = home_item(home_enu_m, self.origin) if msg.seq == 0 else self.items[msg.seq - 1]
            current = 1 if msg.seq == current_seq else 0
            return [item_message(item, src, kind == "MISSION_REQUEST_INT", current)], None, None
        if kind == "MISSION_CLEAR_ALL":
            if mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
                return [_ack(src, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)], None, None
            self._upload = None
            self.items = ()
            return [_ack(src, mavlink.MAV_MISSION_ACCEPTED)], MissionReplaced(()), "Mission cleared"
        return [], None, None  # MISSION_ACK of a download, or not a mission message

    def tick(self, t_s: float) -> tuple[list[MAVLinkMessage], str | None]:
        """Retry or abandon an upload whose next item is overdue."""
        up = self._upload
        if up is None or t_s < up.deadline_s:
            return [], None
        if up.retries >= self.max_retries:
            self._upload = None
            self.refused_uploads += 1
            return [_ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED)], \
                f"Mission upload timed out at item {up.expected}; mission kept"
        up.retries += 1
        up.deadline_s = t_s + self.item_timeout_s
        return [self._request(up)], None

    # -- upload ---------------------------------------------------------------------------
    def _request(self, up: _Upload) -> MAVLinkMessage:
        return mavlink.MAVLink_mission_request_int_message(up.partner[0], up.partner[1],
                                                           up.expected, 0)

    def _on_count(self, msg: MAVLinkMessage, src: tuple[int, int], t_s: float, mission_type: int):
        if mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
            return [_ack(src, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)], None, None
        if self._upload is not None and self._upload.partner != src:
            return [_ack(src, mavlink.MAV_MISSION_DENIED)], None, "Mission upload busy"
        count = int(msg.count)
        if count == 0:
            self._upload = None
            self.items = ()
            return [_ack(src, mavlink.MAV_MISSION_ACCEPTED)], MissionReplaced(()), "Mission cleared"
        if count > MAX_ITEMS:
            return [_ack(src, mavlink.MAV_MISSION_NO_SPACE)], None, \
                f"Mission of {count} items refused: at most {MAX_ITEMS}"
        self._upload = _Upload(src, count, [], t_s + self.item_timeout_s)
        self._accepted = None
        return [self._request(self._upload)], None, None

    def _on_item(self, msg: MAVLinkMessage, src: tuple[int, int], t_s: float):
        up = self._upload
        if up is None and self._accepted == (src, int(msg.seq) + 1) and \
                getattr(msg, "mission_type", 0) == 0:
            return [_ack(src, mavlink.MAV_MISSION_ACCEPTED)], None, None  # the ACK was lost
        if up is None or up.partner != src or getattr(msg, "mission_type", 0) != 0:
            return [], None, None  # a late duplicate of a finished upload
        if msg.seq != up.expected:
            up.deadline_s = t_s + self.item_timeout_s
            return [self._request(up)], None, None  # duplicate or out of order: ask again
        if msg.seq == 0:  # home: ArduPilot keeps its own home, the item only holds the place
            item = home_item((0.0, 0.0, 0.0), self.origin)
        else:
            try:
                item = item_from_message(msg, self.origin, self.world, self.kind)
            except MissionItemError as exc:
                self._upload = None
                self.refused_uploads += 1
                return [_ack(src, exc.result)], None, f"{exc}; mission kept"
        up.items.append(replace(item, seq=int(msg.seq)))
        up.retries = 0
        if up.expected < up.count:
            up.deadline_s = t_s + self.item_timeout_s
            return [self._request(up)], None, None
        self._upload = None
        self._accepted = (src, up.count)
        self.items = tuple(up.items[1:])
        return [_ack(src, mavlink.MAV_MISSION_ACCEPTED)], MissionReplaced(self.items), None
