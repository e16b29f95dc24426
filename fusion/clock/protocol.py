"""The lockstep clock's wire protocol: its keys, records, parsers and errors (DESIGN section 2).

The clocks that speak it are in :mod:`fusion.clock.participant` (which re-exports every name here), the
master in :mod:`fusion.clock.master`.

The lockstep protocol
---------------------
A run has one *master* (:class:`fusion.clock.master.ClockMaster`, inside ``coopnav run``)
and named *participants* ("uav", "ugv", "fusion", "gcs", "record", ...). They speak three zenoh
keys, with JSON payloads:

``coopnav/clock/ready/<name>`` ``{"name": str, "subscribes": [key_expr, ...]}``
    A participant is loaded, connected and subscribed (it declares every subscription before
    it says ready). zenoh may drop a put made before the master's subscription has reached the
    participant's session, so the participant repeats it every :data:`READY_REPEAT_WALL_S` wall
    seconds until it has seen its first grant.

``coopnav/clock/done/<name>`` ``{"name": str, "t_s": float, "sent": {stream: count}, "wall": {...}}``
    The participant has done all its work up to simulated ``t_s``. ``sent`` holds the
    *cumulative* number of messages it has sent on each *stream*, only for the streams whose
    count changed since its previous done. ``wall`` (optional, for measuring only: nothing
    depends on it) holds the participant's cumulative ``rounds`` and the wall seconds it has
    spent waiting for grants and inputs (``wait_s``), working (``work_s``) and publishing
    (``send_s``) in them (:class:`RoundWall`). A stream is a zenoh key it published on (every
    coopnav key has exactly one publisher; the ``coopnav/clock/**`` keys are not streams) or a
    named MAVLink stream such as ``mavlink/ugv/up`` that the caller counts itself.

``coopnav/clock/grant`` ``{"t_s": float, "totals": {stream: count}}``
    From the master: every participant may advance up to ``t_s``. ``totals`` are the cumulative
    counts of all dones received so far, only for the streams that changed since the previous
    grant; a receiver keeps the cumulative dictionary (merging is a per-stream maximum, so a
    repeated grant changes nothing).

``coopnav/clock/join/<name>`` ``{"name": str, "t_s": float, "totals": {stream: count}}``
    From the master, to a participant started again under the same name (``--rejoin``) after
    its process ended: the world holds for it meanwhile (it stays live, its last done behind
    the last grant). Once it says ready and every other participant has done the last grant's
    round, the join goes out: ``t_s`` is the last grant, to work up to, and ``totals`` every
    stream's cumulative count so far, every message sent before the join. The joiner takes
    those as gone (what it has received of them too) and counts its own sends on from its
    predecessor's, so the others' counts go on; it takes no grant before its join, and the
    master sends the join again for each repeated ready until its first done.

``coopnav/clock/trim/<name>`` ``{"name": str, "t_s": float, "totals": {stream: count}}``
    From the master, to every participant, when ``name``'s process ended and is being
    started again: ``totals`` are the counts of the streams it sent on, as far as its dones
    counted them. What a participant holds of those streams beyond them (sent by the dead
    process in its last round, never to be counted) is dropped, so that the joiner's messages
    are the next ones taken; a MAVLink stream's reader drops them from its link
    (:attr:`fusion.clock.participant.LockstepClock.on_trim`).

Grant 0 (``t_s`` = 0.0) goes out when every expected participant is ready; start-up takes no
simulated time. Grant n+1 = grant n + quantum (0.1 s by default) goes out when every live
participant's done ``t_s`` has reached grant n and, at a finite speedup K, not before the wall
time ``wall(grant 0) + t_s / K``; at ``--speedup max`` at once. A participant whose process exits
is dropped and the world goes on without it.

Determinism: a message sent while a participant works up to grant n is counted in its done for
grant n, hence in the totals of grant n+1. :meth:`fusion.clock.participant.LockstepClock.advance` to grant
n+1 waits until every subscribed stream has delivered its total and then calls the handlers for
exactly those messages, sorted by key, first-in first-out within a key (with two subscriptions
matching one key, each message goes to both in the order they were subscribed). So a receiver
handles the messages of quantum n from quantum n+1, never from the same one, in an order that
does not depend on thread scheduling, load or speedup. Messages beyond the totals stay queued for
a later advance. MAVLink streams are read by the caller: it reads its link until it has
:meth:`fusion.clock.participant.LockstepClock.expected` messages.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "CLOCK_PREFIX",
    "DONE_KEYS",
    "GRANT_KEY",
    "Join",
    "READY_KEYS",
    "READY_REPEAT_WALL_S",
    "TRIM_KEYS",
    "T_EPS_S",
    "ClockError",
    "Done",
    "RoundWall",
    "Grant",
    "MalformedClockMessage",
    "Ready",
    "check_counts",
    "check_name",
    "check_time",
    "done_key",
    "join_key",
    "is_clock_key",
    "mavlink_stream",
    "parse_done",
    "parse_grant",
    "parse_join",
    "parse_ready",
    "proxied_stream",
    "ready_key",
    "trim_key",
    "VEHICLE_TIME_KEY",
    "parse_vehicle_time",
    "vehicle_time_to_json",
]

CLOCK_PREFIX = "coopnav/clock/"
GRANT_KEY = "coopnav/clock/grant"
READY_KEYS = "coopnav/clock/ready/*"
TRIM_KEYS = "coopnav/clock/trim/*"
DONE_KEYS = "coopnav/clock/done/*"
#: the vehicles' own time (``--clock vehicle``): ``{t_s, vehicle}``, put out by the processes
#: that hear it over MAVLink (the ground station, ``coopnav sensors``) for those that do not
VEHICLE_TIME_KEY = "coopnav/clock/vehicle"
#: wall seconds between repeats of a participant's ready, until it sees its first grant
READY_REPEAT_WALL_S = 0.5
#: simulated seconds of tolerance when comparing a done or a grant with another grant
T_EPS_S = 1e-9


class ClockError(Exception):
    """Misuse of a clock (done before the first grant, a subscription after ready, a bad name
    or value), or nonsense given to the master's barrier."""


class MalformedClockMessage(ClockError):
    """A ready, done or grant payload that does not follow the protocol."""


# --------------------------------------------------------------------------- keys

_BAD_NAME_CHARS = frozenset("/*$?#")


def check_name(name: object) -> str:
    """``name`` if it can be a participant name: a non-empty string that is one key chunk (no
    ``/`` and no zenoh wildcard or special character). Raises :class:`ClockError` otherwise."""
    if not isinstance(name, str) or not name or _BAD_NAME_CHARS.intersection(name):
        raise ClockError(f"a participant name must be a non-empty key chunk without "
                         f"'/', '*', '$', '?' or '#', not {name!r}")
    return name


def ready_key(name: str) -> str:
    """``coopnav/clock/ready/<name>``."""
    return f"{CLOCK_PREFIX}ready/{check_name(name)}"


def done_key(name: str) -> str:
    """``coopnav/clock/done/<name>``."""
    return f"{CLOCK_PREFIX}done/{check_name(name)}"


def join_key(name: str) -> str:
    """``coopnav/clock/join/<name>``."""
    return f"{CLOCK_PREFIX}join/{check_name(name)}"


def trim_key(name: str) -> str:
    """``coopnav/clock/trim/<name>``."""
    return f"{CLOCK_PREFIX}trim/{check_name(name)}"


def mavlink_stream(vehicle: str, direction: str, proxied: bool = False) -> str:
    """The stream name of a vehicle's MAVLink link: ``mavlink/<vehicle>/up`` from the vehicle
    to the ground station, ``.../down`` the other way; ``proxied``, what a lockstep
    ``coopnav linkproxy`` in the link passes on of it (:func:`proxied_stream`)."""
    stream = f"mavlink/{check_name(vehicle)}/{direction}"
    return proxied_stream(stream) if proxied else stream


def proxied_stream(stream: str) -> str:
    """The stream a lockstep link proxy forwards of ``stream`` (``<stream>/proxied``): the one
    the receiver counts when the link goes through a proxy."""
    return f"{stream}/proxied"


def is_clock_key(key: str) -> bool:
    """Whether ``key`` is one of the clock's own keys (``coopnav/clock/**``: not a stream)."""
    return key.startswith(CLOCK_PREFIX)


# --------------------------------------------------------------------------- protocol messages


@dataclass(frozen=True)
class Ready:
    """A participant's ready: its name and the key expressions it subscribes to."""

    name: str
    subscribes: tuple[str, ...] = ()


@dataclass(frozen=True)
class RoundWall:
    """Where a participant's wall time went, cumulative: ``rounds`` advanced, and the wall
    seconds spent waiting in them (for the grant and the inputs it counts), working (its own
    computation) and sending (its publishes, its done's included)."""

    rounds: int
    wait_s: float
    work_s: float
    send_s: float

    def per_round_ms(self) -> dict[str, float]:
        """``wait_ms``, ``work_ms`` and ``send_ms``: each, per round, in wall milliseconds."""
        n = max(self.rounds, 1)
        return {"wait_ms": 1e3 * self.wait_s / n, "work_ms": 1e3 * self.work_s / n,
                "send_ms": 1e3 * self.send_s / n}


@dataclass(frozen=True)
class Done:
    """A participant's done: all its work up to simulated ``t_s`` is done; ``sent`` holds
    cumulative per-stream message counts (only changed streams); ``wall`` its time so far."""

    name: str
    t_s: float
    sent: dict[str, int] = field(default_factory=dict)
    wall: RoundWall | None = None


@dataclass(frozen=True)
class Grant:
    """A grant: participants may advance up to simulated ``t_s``; ``totals`` holds cumulative
    per-stream message counts over all dones so far (only streams changed since the previous
    grant)."""

    t_s: float
    totals: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Join:
    """A join: the rejoining participant ``name`` may work up to ``t_s``; ``totals`` holds
    every stream's cumulative count so far."""

    name: str
    t_s: float
    totals: dict[str, int] = field(default_factory=dict)


def check_time(value: object, what: str) -> float:
    """``value`` as a float if it is a finite number >= 0 (a ``t_s`` field called ``what``).
    Raises :class:`MalformedClockMessage` otherwise."""
    try:
        finite = not isinstance(value, bool) and isinstance(value, (int, float)) and \
            math.isfinite(value) and value >= 0
    except OverflowError:  # an int no float holds
        finite = False
    if not finite:
        raise MalformedClockMessage(f"{what} must be a finite number >= 0, not "
                                    f"{repr(value)[:40]}")
    return float(value)


def check_counts(value: object, what: str) -> dict[str, int]:
    """``value`` itself if it is a dictionary of integers >= 0 (the per-stream counts of a field
    called ``what``). Raises :class:`MalformedClockMessage` otherwise."""
    if not isinstance(value, dict):
        raise MalformedClockMessage(f"{what} must be an object, not {type(value).__name__}")
    for stream, count in value.items():
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise MalformedClockMessage(f"{what}[{stream!r}] must be an integer >= 0, "
                                        f"not {count!r}")
    return value


def _payload_name(key: str, obj: Mapping[str, Any]) -> str:
    name = obj.get("name")
    try:
        check_name(name)
    except ClockError as exc:
        raise MalformedClockMessage(str(exc)) from None
    if key.rsplit("/", 1)[-1] != name:
        raise MalformedClockMessage(f"name {name!r} does not match the key {key}")
    return name  # type: ignore[return-value]


def parse_ready(key: str, obj: Mapping[str, Any]) -> Ready:
    """The :class:`Ready` in a payload received on ``key``.

    Raises:
        MalformedClockMessage: a missing or wrong field, or a name other than the key's.
    """
    name = _payload_name(key, obj)
    subscribes = obj.get("subscribes", [])
    if not isinstance(subscribes, list) or not all(isinstance(s, str) for s in subscribes):
        raise MalformedClockMessage(f"subscribes must be a list of strings, not {subscribes!r}")
    return Ready(name, tuple(subscribes))


def parse_done(key: str, obj: Mapping[str, Any]) -> Done:
    """The :class:`Done` in a payload received on ``key``.

    Raises:
        MalformedClockMessage: a missing or wrong field, or a name other than the key's.
    """
    name = _payload_name(key, obj)
    return Done(name, check_time(obj.get("t_s"), "t_s"), check_counts(obj.get("sent", {}), "sent"),
                _round_wall(obj.get("wall")))


def _round_wall(value: object) -> RoundWall | None:
    """A done's optional ``wall`` field as a :class:`RoundWall` (None when absent)."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise MalformedClockMessage(f"wall must be an object, not {type(value).__name__}")
    rounds = check_counts({"rounds": value.get("rounds")}, "wall")["rounds"]
    seconds = [check_time(value.get(k), f"wall[{k!r}]") for k in ("wait_s", "work_s", "send_s")]
    return RoundWall(rounds, *seconds)


def parse_grant(obj: Mapping[str, Any]) -> Grant:
    """The :class:`Grant` in a payload.

    Raises:
        MalformedClockMessage: a missing or wrong field.
    """
    return Grant(check_time(obj.get("t_s"), "t_s"), check_counts(obj.get("totals", {}), "totals"))


def parse_join(key: str, obj: Mapping[str, Any]) -> Join:
    """The :class:`Join` in a payload received on ``key``.

    Raises:
        MalformedClockMessage: a missing or wrong field, or a name other than the key's.
    """
    name = _payload_name(key, obj)
    return Join(name, check_time(obj.get("t_s"), "t_s"),
                check_counts(obj.get("totals", {}), "totals"))


def vehicle_time_to_json(t_s: float, vehicle: str) -> dict[str, Any]:
    """A ``coopnav/clock/vehicle`` payload: the time ``t_s`` the vehicle ``vehicle`` said."""
    return {"t_s": float(t_s), "vehicle": vehicle}


def parse_vehicle_time(obj: Mapping[str, Any]) -> tuple[float, str]:
    """The (t_s, vehicle) of a ``coopnav/clock/vehicle`` payload.

    Raises:
        MalformedClockMessage: a missing or wrong field.
    """
    vehicle = obj.get("vehicle")
    if not isinstance(vehicle, str) or not vehicle:
        raise MalformedClockMessage(f"vehicle: expected a vehicle name, got {vehicle!r}")
    return check_time(obj.get("t_s"), "t_s"), vehicle
