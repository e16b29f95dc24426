"""The clocks of a coopnav process: the lockstep participant and the wall clock (DESIGN section 2).

Both implement :class:`ParticipantClock`, so a process's main loop is written once::

    clock.subscribe("coopnav/*/obstacles", on_scan)   # handlers run on this thread, in advance()
    clock.ready()
    while (t_s := clock.advance(stop=stopping)) is not None:
        ...                                            # all the work up to simulated t_s
        clock.done(t_s, sent={"mavlink/ugv/up": n_up})

The lockstep protocol
---------------------
A run has one *master* (:class:`sitl.system.clockmaster.ClockMaster`, inside ``coopnav run``) and named
*participants* ("uav", "ugv", "fusion", "gcs", "record", ...). They speak three zenoh keys, with
JSON payloads:

``coopnav/clock/ready/<name>`` ``{"name": str, "subscribes": [key_expr, ...]}``
    A participant is loaded, connected and subscribed (it declares every subscription before
    it says ready). zenoh may drop a put made before the master's subscription has reached the
    participant's session, so the participant repeats it every :data:`READY_REPEAT_WALL_S` wall
    seconds until it has seen its first grant.

``coopnav/clock/done/<name>`` ``{"name": str, "t_s": float, "sent": {stream: count}}``
    The participant has done all its work up to simulated ``t_s``. ``sent`` holds the
    *cumulative* number of messages it has sent on each *stream*, only for the streams whose
    count changed since its previous done. A stream is a zenoh key it published on (every
    coopnav key has exactly one publisher; the ``coopnav/clock/**`` keys are not streams) or a
    named MAVLink stream such as ``mavlink/ugv/up`` that the caller counts itself.

``coopnav/clock/grant`` ``{"t_s": float, "totals": {stream: count}}``
    From the master: every participant may advance up to ``t_s``. ``totals`` are the cumulative
    counts of all dones received so far, only for the streams that changed since the previous
    grant; a receiver keeps the cumulative dictionary (merging is a per-stream maximum, so a
    repeated grant changes nothing).

Grant 0 (``t_s`` = 0.0) goes out when every expected participant is ready; start-up takes no
simulated time. Grant n+1 = grant n + quantum (0.1 s by default) goes out when every live
participant's done ``t_s`` has reached grant n and, at a finite speedup K, not before the wall
time ``wall(grant 0) + t_s / K``; at ``--speedup max`` at once. A participant whose process exits
is dropped and the world goes on without it.

Determinism: a message sent while a participant works up to grant n is counted in its done for
grant n, hence in the totals of grant n+1. :meth:`LockstepClock.advance` to grant n+1 waits until
every subscribed stream has delivered its total and then calls the handlers for exactly those
messages, sorted by key, first-in first-out within a key (with two subscriptions matching one
key, each message goes to both in the order they were subscribed). So a receiver handles the
messages of quantum n from quantum n+1, never from the same one, in an order that does not depend
on thread scheduling, load or speedup. Messages beyond the totals stay queued for a later
advance. MAVLink streams are read by the caller: it reads its link until it has
:meth:`LockstepClock.expected` messages.

The wall clock
--------------
:class:`WallClock` is the same interface for a process running on its own (``--clock wall``):
t = (wall - epoch) x speedup (:class:`vehicles.clock.SimClock`); ``advance`` returns at the next
multiple of ``period_s`` of simulated time, or earlier when a subscribed message or the caller's
``wake`` (e.g. a MAVLink socket becoming readable) says there is something to do. ``ready`` and
``done`` do nothing and :meth:`WallClock.expected` is 0.

A round's work is stamped :func:`vehicles.clock.round_start_s`: on the lockstep clock the
previous grant (the round the dispatched messages were sent in), on the wall clock now.

Threads: the bus calls back on zenoh's threads; the clocks only queue there. Handlers always run
on the thread that calls ``advance``. Messages on ``coopnav/clock/**`` are never delivered
through a clock subscription (subscribe on the bus directly to see them).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Protocol, Self

import zenoh

from fusion.bus import Bus, BusError
from vehicles.clock import SimClock

__all__ = [
    "CLOCK_PREFIX",
    "DONE_KEYS",
    "GRANT_KEY",
    "READY_KEYS",
    "READY_REPEAT_WALL_S",
    "T_EPS_S",
    "ClockError",
    "Done",
    "Grant",
    "Handler",
    "LockstepClock",
    "MalformedClockMessage",
    "ParticipantClock",
    "Ready",
    "WallClock",
    "check_name",
    "done_key",
    "is_clock_key",
    "parse_done",
    "parse_grant",
    "parse_ready",
    "ready_key",
]

log = logging.getLogger(__name__)

CLOCK_PREFIX = "coopnav/clock/"
GRANT_KEY = "coopnav/clock/grant"
READY_KEYS = "coopnav/clock/ready/*"
DONE_KEYS = "coopnav/clock/done/*"
#: wall seconds between repeats of a participant's ready, until it sees its first grant
READY_REPEAT_WALL_S = 0.5
#: simulated seconds of tolerance when comparing a done or a grant with another grant
T_EPS_S = 1e-9

Handler = Callable[..., None]
"""``handler(key, obj)``: a message received on ``key``, called on the ``advance`` thread (for a
subscription ``with_bytes``, ``handler(key, obj, data)`` with the payload's bytes as well)."""


class ClockError(Exception):
    """Misuse of a clock (done before the first grant, a subscription after ready, a bad name
    or value), or nonsense given to the master's barrier."""


class MalformedClockMessage(ClockError):
    """A ready, done or grant payload that does not follow the protocol."""


# --------------------------------------------------------------------------- protocol messages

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


def is_clock_key(key: str) -> bool:
    """Whether ``key`` is one of the clock's own keys (``coopnav/clock/**``: not a stream)."""
    return key.startswith(CLOCK_PREFIX)


@dataclass(frozen=True)
class Ready:
    """A participant's ready: its name and the key expressions it subscribes to."""

    name: str
    subscribes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Done:
    """A participant's done: all its work up to simulated ``t_s`` is done; ``sent`` holds
    cumulative per-stream message counts (only changed streams)."""

    name: str
    t_s: float
    sent: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Grant:
    """A grant: participants may advance up to simulated ``t_s``; ``totals`` holds cumulative
    per-stream message counts over all dones so far (only streams changed since the previous
    grant)."""

    t_s: float
    totals: dict[str, int] = field(default_factory=dict)


def _time(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0:
        raise MalformedClockMessage(f"{what} must be a finite number >= 0, not {value!r}")
    return float(value)


def _counts(value: object, what: str) -> dict[str, int]:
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
    return Done(name, _time(obj.get("t_s"), "t_s"), _counts(obj.get("sent", {}), "sent"))


def parse_grant(obj: Mapping[str, Any]) -> Grant:
    """The :class:`Grant` in a payload.

    Raises:
        MalformedClockMessage: a missing or wrong field.
    """
    return Grant(_time(obj.get("t_s"), "t_s"), _counts(obj.get("totals", {}), "totals"))


# --------------------------------------------------------------------------- the interface


class ParticipantClock(Protocol):
    """What a process's main loop uses, whichever clock drives it (module documentation)."""

    @property
    def now_s(self) -> float | None:
        """The simulated time (s) the last :meth:`advance` returned; None before the first."""
        ...

    def subscribe(self, key_expr: str, handler: Handler, with_bytes: bool = False) -> None:
        """Deliver messages on keys matching ``key_expr`` to ``handler`` inside :meth:`advance`
        (with the payload's bytes as a third argument, ``with_bytes``)."""
        ...

    def ready(self) -> None:
        """Say the process is loaded, connected and subscribed."""
        ...

    def advance(self, stop: Callable[[], bool] | None = None, poll_wall_s: float = 0.05
                ) -> float | None:
        """Wait for the next simulated time (s) to work up to and dispatch the messages due by
        then; None if ``stop()`` became true (checked every ``poll_wall_s`` wall s) or the clock
        was closed."""
        ...

    def expected(self, stream: str) -> int:
        """How many messages ``stream`` has carried by the current time, as far as known."""
        ...

    def drain(self) -> int:
        """Dispatch every message still queued (a participant that is stopping); how many."""
        ...

    def done(self, t_s: float, sent: Mapping[str, int] | None = None) -> None:
        """Say all work up to simulated ``t_s`` is done; ``sent``: cumulative counts of the
        caller's own (MAVLink) streams."""
        ...

    def close(self) -> None:
        """Stop; an :meth:`advance` waiting on another thread returns None."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None: ...


@dataclass
class _Subscription:
    index: int
    key_expr: str
    handler: Handler
    zkey: zenoh.KeyExpr
    with_bytes: bool = False


def _call(handler: Handler, with_bytes: bool, key: str, obj: dict[str, Any],
          data: bytes | None) -> None:
    if with_bytes:
        handler(key, obj, data)
    else:
        handler(key, obj)


def _handler_name(handler: Handler) -> str:
    return getattr(handler, "__qualname__", repr(handler))


# --------------------------------------------------------------------------- lockstep


class LockstepClock:
    """A lockstep participant named ``name`` on ``bus`` (module documentation).

    The bus is the caller's: it is neither opened nor closed here, and must be open. Subscribe
    every key first, then call :meth:`ready`; then loop on :meth:`advance` and :meth:`done`.
    """

    def __init__(self, bus: Bus, name: str) -> None:
        self.name = check_name(name)
        self._bus = bus
        self._cond = threading.Condition()
        self._subs: list[_Subscription] = []
        # per (subscription index, key): messages received not yet dispatched, received count,
        # dispatched count
        self._queues: dict[tuple[int, str], deque[tuple[dict[str, Any], bytes | None]]] = {}
        self._received: dict[tuple[int, str], int] = {}
        self._dispatched: dict[tuple[int, str], int] = {}
        self._matches: dict[str, tuple[int, ...]] = {}  # key -> subscriptions intersecting it
        self._totals: dict[str, int] = {}  # cumulative, from the grants
        self._pending: set[str] = set()  # subscribed keys whose total is beyond the dispatched
        self._granted_s: float | None = None
        #: rounds advanced, and the wall seconds spent waiting in :meth:`advance` (for grants
        #: and inputs) and working between two calls of it: where a participant's time goes
        self.rounds = 0
        self.wait_wall_s = 0.0
        self.work_wall_s = 0.0
        self._left_wall_s: float | None = None
        self._now_s: float | None = None
        self._reported: dict[str, int] = {}  # the counts of the streams sent in dones so far
        self._ready = False
        self._closed = False
        self._first_grant = threading.Event()
        self._ready_thread: threading.Thread | None = None
        self._stop_ready = threading.Event()
        self.malformed_grants = 0
        """Grant payloads dropped as malformed."""
        self.handler_errors = 0
        """Exceptions raised by handlers (logged with their traceback; dispatch goes on)."""
        bus.subscribe(GRANT_KEY, self._on_grant)

    # ---------------------------------------------------------------- subscriptions

    def subscribe(self, key_expr: str, handler: Handler, with_bytes: bool = False) -> None:
        """Queue every message received on a key matching ``key_expr`` (zenoh wildcards
        allowed), for ``handler(key, obj)`` inside :meth:`advance` (``handler(key, obj, data)``
        with the payload's bytes, ``with_bytes``: for a recorder storing payloads as they came).

        Raises:
            ClockError: after :meth:`ready` (the master was told the subscriptions) or on an
                invalid key expression.
            BusError: the bus cannot subscribe.
        """
        try:
            zkey = zenoh.KeyExpr(key_expr)
        except zenoh.ZError as exc:
            raise ClockError(f"invalid key expression {key_expr!r}: {exc}") from exc
        with self._cond:
            if self._ready:
                raise ClockError(f"{self.name}: subscribe {key_expr!r} after ready()")
            sub = _Subscription(len(self._subs), key_expr, handler, zkey, with_bytes)
            self._subs.append(sub)
            self._matches.clear()
        self._bus.subscribe(key_expr, self._receiver(sub.index), with_bytes=with_bytes)

    def _receiver(self, index: int) -> Callable[..., None]:
        def on_message(key: str, obj: dict[str, Any], data: bytes | None = None
                       ) -> None:  # a zenoh thread
            if is_clock_key(key):
                return
            slot = (index, key)
            with self._cond:
                if self._closed:
                    return
                queue = self._queues.get(slot)
                if queue is None:
                    queue = self._queues[slot] = deque()
                queue.append((obj, data))
                self._received[slot] = self._received.get(slot, 0) + 1
                if key in self._pending:
                    self._cond.notify_all()

        return on_message

    def _matching(self, key: str) -> tuple[int, ...]:
        """Indexes of the subscriptions whose key expression intersects ``key`` (cached)."""
        found = self._matches.get(key)
        if found is None:
            try:
                zkey = zenoh.KeyExpr(key)
            except zenoh.ZError:
                found = ()  # a stream name that is no key expression: never subscribed
            else:
                found = tuple(s.index for s in self._subs if s.zkey.intersects(zkey))
            self._matches[key] = found
        return found

    # ---------------------------------------------------------------- grants

    def _on_grant(self, key: str, obj: dict[str, Any]) -> None:  # a zenoh thread
        try:
            grant = parse_grant(obj)
        except MalformedClockMessage as exc:
            with self._cond:
                self.malformed_grants += 1
            log.warning("clock %s: dropped malformed grant %s: %s", self.name, obj, exc)
            return
        with self._cond:
            if self._closed:
                return
            if self._granted_s is None or grant.t_s > self._granted_s:
                self._granted_s = grant.t_s
            for stream, total in grant.totals.items():
                if total > self._totals.get(stream, 0):
                    self._totals[stream] = total
                    if self._matching(stream):
                        self._pending.add(stream)
            self._cond.notify_all()
        if not self._first_grant.is_set():
            self._first_grant.set()
            self._stop_ready.set()

    def _all_received(self) -> bool:
        for stream in self._pending:
            total = self._totals[stream]
            for index in self._matching(stream):
                if self._received.get((index, stream), 0) < total:
                    return False
        return True

    def _granted_beyond_now(self) -> bool:
        return self._granted_s is not None and (
            self._now_s is None or self._granted_s > self._now_s + T_EPS_S)

    def _take_due(self) -> list[tuple[_Subscription, str, tuple[dict[str, Any], bytes | None]]]:
        """Pop the messages within the totals, in dispatch order (lock held)."""
        batch: list[tuple[_Subscription, str, tuple[dict[str, Any], bytes | None]]] = []
        for stream in sorted(self._pending):
            total = self._totals[stream]
            lanes = []
            for index in self._matching(stream):
                slot = (index, stream)
                count = total - self._dispatched.get(slot, 0)
                if count > 0:
                    lanes.append((self._subs[index], self._queues[slot], count))
                    self._dispatched[slot] = total
            for i in range(max((c for _, _, c in lanes), default=0)):
                for sub, queue, count in lanes:
                    if i < count:
                        batch.append((sub, stream, queue.popleft()))
        self._pending.clear()
        return batch

    # ---------------------------------------------------------------- the loop

    def ready(self) -> None:
        """Publish ready (with the subscribed key expressions) now, and again every
        :data:`READY_REPEAT_WALL_S` wall s on a background thread until the first grant is
        seen or the clock is closed. A second call does nothing.

        Raises:
            BusError: the first publish failed.
        """
        with self._cond:
            if self._ready or self._closed:
                return
            self._ready = True
            payload = {"name": self.name, "subscribes": [s.key_expr for s in self._subs]}
        key = ready_key(self.name)
        self._bus.publish(key, payload)
        thread = threading.Thread(target=self._repeat_ready, args=(key, payload),
                                  name=f"clock-ready-{self.name}", daemon=True)
        self._ready_thread = thread
        thread.start()

    def _repeat_ready(self, key: str, payload: dict[str, Any]) -> None:
        while not self._stop_ready.wait(READY_REPEAT_WALL_S):
            try:
                self._bus.publish(key, payload)
            except BusError as exc:
                log.debug("clock %s: repeating ready failed: %s", self.name, exc)
                return

    def advance(self, stop: Callable[[], bool] | None = None, poll_wall_s: float = 0.05,
                done_first: bool = False) -> float | None:
        """Block until a grant beyond :attr:`now_s` has arrived (the first call returns 0.0,
        grant 0) and every subscribed stream has delivered the grant's total; then set
        :attr:`now_s` to the grant, call the handlers for the messages within the totals (sorted
        by key, FIFO within a key; handlers see the new :attr:`now_s`) and return it (simulated s).

        With ``done_first``, the done for the new grant is published before the handlers run:
        for a participant whose work feeds nobody in the run (the recorder), so that its work
        is off the world's critical path; it still holds the world when it is stopped or falls
        a round behind.

        Returns None when ``stop()`` becomes true (checked every ``poll_wall_s`` wall s) or the
        clock is closed. A handler's exception is logged and counted in :attr:`handler_errors`;
        the other messages are still dispatched.

        Raises:
            ClockError: :meth:`ready` was not called.
        """
        if not poll_wall_s > 0:
            raise ClockError(f"poll_wall_s must be > 0, not {poll_wall_s!r}")
        wall0 = time.perf_counter()
        if self._left_wall_s is not None:
            self.work_wall_s += wall0 - self._left_wall_s
        with self._cond:
            if not self._ready:
                raise ClockError(f"{self.name}: advance() before ready()")
            while not (self._granted_beyond_now() and self._all_received()):
                if self._closed or (stop is not None and stop()):
                    return None
                self._cond.wait(poll_wall_s if stop is not None else None)
            if self._closed:
                return None
            batch = self._take_due()
            assert self._granted_s is not None
            self._now_s = now = self._granted_s
        self._left_wall_s = time.perf_counter()
        self.wait_wall_s += self._left_wall_s - wall0
        self.rounds += 1
        if done_first:
            self.done(now)
        for sub, key, (obj, data) in batch:
            try:
                _call(sub.handler, sub.with_bytes, key, obj, data)
            except Exception:
                self.handler_errors += 1
                log.exception("clock %s: handler %s raised on %s", self.name,
                              _handler_name(sub.handler), key)
        return now

    def drain(self) -> int:
        """Call the handlers for every message still queued, within the totals or not (sorted
        by key, FIFO within a key): for a participant that is stopping, so that what its peers
        sent last (a ground station's last events, say) is not lost. Returns how many."""
        with self._cond:
            batch = []
            for (index, key), queue in sorted(self._queues.items(), key=lambda kv: kv[0][1]):
                while queue:
                    batch.append((self._subs[index], key, queue.popleft()))
                self._dispatched[(index, key)] = self._received.get((index, key), 0)
        for sub, key, (obj, data) in batch:
            try:
                _call(sub.handler, sub.with_bytes, key, obj, data)
            except Exception:
                self.handler_errors += 1
                log.exception("clock %s: handler %s raised on %s", self.name,
                              _handler_name(sub.handler), key)
        return len(batch)

    def expected(self, stream: str) -> int:
        """The cumulative total of ``stream`` in the grants received so far (0 if none): how
        many messages the caller must have read from a stream it reads itself (MAVLink)."""
        with self._cond:
            return self._totals.get(stream, 0)

    def done(self, t_s: float, sent: Mapping[str, int] | None = None) -> None:
        """Publish done for simulated ``t_s`` with this bus's per-key sent counts (without the
        clock keys) and the caller's cumulative ``sent`` counts (its MAVLink streams; a name in
        both takes the caller's), only the entries that changed since the previous done.

        Raises:
            ClockError: before the first :meth:`advance`, ``t_s`` beyond the last grant, or a
                count that is not an integer >= 0.
            BusError: the publish failed (the counts are sent again with the next done).
        """
        with self._cond:
            granted = self._granted_s
            if self._now_s is None or granted is None:
                raise ClockError(f"{self.name}: done() before the first advance()")
        try:
            t = _time(t_s, "t_s")
        except MalformedClockMessage as exc:
            raise ClockError(f"{self.name}: {exc}") from None
        if t > granted + T_EPS_S:
            raise ClockError(f"{self.name}: done at t_s={t} beyond the last grant {granted}")
        counts = {k: n for k, n in self._bus.sent_counts().items() if not is_clock_key(k)}
        if sent:
            try:
                counts.update(_counts(dict(sent), "sent"))
            except MalformedClockMessage as exc:
                raise ClockError(f"{self.name}: {exc}") from None
        reported = self._reported
        delta = {k: n for k, n in counts.items() if reported.get(k) != n}
        self._bus.publish(done_key(self.name), {"name": self.name, "t_s": t, "sent": delta})
        reported.update(delta)

    # ---------------------------------------------------------------- state

    @property
    def now_s(self) -> float | None:
        """The grant (simulated s) the last :meth:`advance` returned; None before the first."""
        return self._now_s

    @property
    def granted_s(self) -> float | None:
        """The latest grant received (simulated s); None before grant 0."""
        return self._granted_s

    def waiting_for(self) -> dict[str, tuple[int, int]]:
        """Subscribed streams still short of the latest totals: key -> (received, total), the
        smallest receive count over the matching subscriptions (for diagnosing a held world)."""
        with self._cond:
            short: dict[str, tuple[int, int]] = {}
            for stream in sorted(self._pending):
                total = self._totals[stream]
                got = min(self._received.get((i, stream), 0) for i in self._matching(stream))
                if got < total:
                    short[stream] = (got, total)
            return short

    def queued(self) -> dict[str, int]:
        """Key -> messages received and not yet dispatched (all subscriptions)."""
        with self._cond:
            out: dict[str, int] = {}
            for (_, key), queue in self._queues.items():
                if queue:
                    out[key] = out.get(key, 0) + len(queue)
            return out

    def close(self) -> None:
        """Stop repeating ready and wake a waiting :meth:`advance` (it returns None). Later
        messages are ignored. The bus stays open (it is the caller's). Idempotent."""
        with self._cond:
            if not self._closed and self.rounds:
                log.info("clock %s: %d rounds, %.2f s wall waiting, %.2f s working", self.name,
                         self.rounds, self.wait_wall_s, self.work_wall_s)
            self._closed = True
            self._cond.notify_all()
        self._stop_ready.set()
        thread = self._ready_thread
        if thread is not None and thread is not threading.current_thread():
            thread.join()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LockstepClock({self.name!r}, now_s={self._now_s}, granted_s={self._granted_s})"


# --------------------------------------------------------------------------- wall clock


class WallClock:
    """The :class:`ParticipantClock` of a process on its own: t = (wall - epoch) x ``speedup``.

    ``bus`` may be None when nothing is subscribed. ``epoch_wall_s`` is a ``time.time()`` value
    (now by default). :meth:`advance` returns at the next multiple of ``period_s`` simulated
    seconds after the last time it returned, or earlier when a subscribed message arrives or
    ``wake(timeout_wall_s)`` (called to wait at most ``timeout_wall_s``) returns True.

    Raises:
        ClockError: ``speedup`` or ``period_s`` is not a finite number > 0.
    """

    def __init__(self, bus: Bus | None, speedup: float = 1.0, epoch_wall_s: float | None = None,
                 period_s: float = 0.02, wake: Callable[[float], bool] | None = None) -> None:
        for what, value in (("speedup", speedup), ("period_s", period_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ClockError(f"{what} must be a finite number > 0, not {value!r}")
        self._bus = bus
        self._sim = SimClock(float(speedup), time.time() if epoch_wall_s is None
                             else float(epoch_wall_s))
        self.period_s = float(period_s)
        self._wake = wake
        self._cond = threading.Condition()
        self._queue: deque[tuple[Handler, bool, str, dict[str, Any], bytes | None]] = deque()
        self._now_s: float | None = None
        self._closed = False
        self.handler_errors = 0
        """Exceptions raised by handlers (logged with their traceback; dispatch goes on)."""

    @property
    def sim(self) -> SimClock:
        """The wall-to-simulated mapping."""
        return self._sim

    @property
    def now_s(self) -> float | None:
        """The simulated time (s) the last :meth:`advance` returned; None before the first."""
        return self._now_s

    def subscribe(self, key_expr: str, handler: Handler, with_bytes: bool = False) -> None:
        """Queue every message on a key matching ``key_expr`` for ``handler(key, obj)`` inside
        :meth:`advance` (in arrival order; ``handler(key, obj, data)`` with the payload's bytes,
        ``with_bytes``).

        Raises:
            ClockError: the clock has no bus.
            BusError: the bus cannot subscribe.
        """
        if self._bus is None:
            raise ClockError("a WallClock without a bus cannot subscribe")

        def on_message(key: str, obj: dict[str, Any], data: bytes | None = None
                       ) -> None:  # a zenoh thread
            if is_clock_key(key):
                return
            with self._cond:
                if self._closed:
                    return
                self._queue.append((handler, with_bytes, key, obj, data))
                self._cond.notify_all()

        self._bus.subscribe(key_expr, on_message, with_bytes=with_bytes)

    def ready(self) -> None:
        """Nothing to say: no master."""

    def done(self, t_s: float, sent: Mapping[str, int] | None = None) -> None:
        """Nothing to say: no master."""

    def expected(self, stream: str) -> int:
        """0: nobody counts messages."""
        return 0

    def advance(self, stop: Callable[[], bool] | None = None, poll_wall_s: float = 0.05
                ) -> float | None:
        """Wait until the next multiple of ``period_s`` after the last returned time (the first
        call does not wait), a subscribed message, or ``wake`` returning True; dispatch every
        queued message on this thread and return the simulated time (s), never less than the
        previous one. None when ``stop()`` becomes true (checked every ``poll_wall_s`` wall s)
        or the clock is closed. With ``wake`` given, a bus message is noticed when ``wake``
        returns (it is called for at most ``poll_wall_s`` or the rest of the period)."""
        if not poll_wall_s > 0:
            raise ClockError(f"poll_wall_s must be > 0, not {poll_wall_s!r}")
        last = self._now_s
        target = None if last is None else \
            (math.floor(last / self.period_s + T_EPS_S) + 1) * self.period_s
        speedup = self._sim.speedup
        while True:
            with self._cond:
                if self._closed:
                    return None
                queued = bool(self._queue)
            now = self._sim.now()
            if target is None or queued or now >= target:
                break
            if stop is not None and stop():
                return None
            timeout = min(poll_wall_s, (target - now) / speedup)
            if self._wake is not None:
                if self._wake(timeout):
                    break
            else:
                with self._cond:
                    if not self._queue and not self._closed:
                        self._cond.wait(timeout)
        now = self._sim.now()
        if last is not None and now < last:
            now = last
        self._now_s = now
        self.drain()
        return now

    def drain(self) -> int:
        """Call the handlers for every queued message, in the order they came; how many."""
        with self._cond:
            batch, self._queue = self._queue, deque()
        for handler, with_bytes, key, obj, data in batch:
            try:
                _call(handler, with_bytes, key, obj, data)
            except Exception:
                self.handler_errors += 1
                log.exception("wall clock: handler %s raised on %s", _handler_name(handler), key)
        return len(batch)

    def close(self) -> None:
        """Wake a waiting :meth:`advance` (it returns None); later messages are ignored."""
        with self._cond:
            self._closed = True
            self._queue.clear()
            self._cond.notify_all()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"WallClock(speedup={self._sim.speedup}, period_s={self.period_s}, "
                f"now_s={self._now_s})")
