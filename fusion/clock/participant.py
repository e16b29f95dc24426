"""The clocks of a coopnav process: the lockstep participant and the wall clock (DESIGN section 2).

Both implement :class:`ParticipantClock`, so a process's main loop is written once::

    clock.subscribe("coopnav/*/obstacles", on_scan)   # handlers run on this thread, in advance()
    clock.ready()
    while (t_s := clock.advance(stop=stopping)) is not None:
        ...                                            # all the work up to simulated t_s
        clock.done(t_s, sent={"mavlink/ugv/up": n_up})

The lockstep protocol
---------------------
A run has one *master* (:class:`fusion.clock.master.ClockMaster`, inside ``coopnav run``)
and named *participants*, a :class:`LockstepClock` each; they speak three zenoh keys (ready, done,
grant). The keys, their records and parsers, the rules of the grants and why a run is
deterministic are in :mod:`fusion.clock.protocol`, whose names are all re-exported here; a clock's
receiving side (its subscriptions and queued messages) is :class:`fusion.clock.inbox.Inbox`.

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
import threading
import time
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import Any, Protocol, Self

from fusion.bus.session import Bus
from fusion.bus.config import BusError
from fusion.clock.inbox import Due, Handler, Inbox, call_handler, handler_name
from fusion.clock.protocol import (GRANT_KEY, TRIM_KEYS, READY_REPEAT_WALL_S, T_EPS_S, ClockError,
                                   MalformedClockMessage, check_counts, check_name, check_time,
                                   done_key, is_clock_key, join_key, parse_grant, parse_join,
                                   ready_key)

__all__ = ["LockstepClock", "ParticipantClock", "ReadyRepeater", "RoundTimer"]

log = logging.getLogger(__name__)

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


def _changed_counts(name: str, bus: Bus, sent: Mapping[str, int] | None,
                    base: Mapping[str, int], reported: Mapping[str, int]) -> dict[str, int]:
    """A done's counts: the bus's per-key sent counts (not the clock's keys) and the caller's
    ``sent`` (a name in both takes the caller's), each on from ``base`` (a rejoiner's: its
    predecessor's), those that changed since ``reported``."""
    counts = {k: n for k, n in bus.sent_counts().items() if not is_clock_key(k)}
    if sent:
        try:
            counts.update(check_counts(dict(sent), "sent"))
        except MalformedClockMessage as exc:
            raise ClockError(f"{name}: {exc}") from None
    counts = {k: n + base.get(k, 0) for k, n in counts.items()}
    return {k: n for k, n in counts.items() if reported.get(k) != n}


# --------------------------------------------------------------------------- lockstep


class ReadyRepeater:
    """A participant's ready on ``coopnav/clock/ready/<name>``: published at :meth:`start`,
    and again every READY_REPEAT_WALL_S wall seconds on a thread of its own until
    :meth:`stop` (zenoh may drop a put made before the master's subscription reached us)."""

    def __init__(self, bus: Bus, name: str) -> None:
        self._bus, self._key, self._name = bus, ready_key(name), name
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, payload: dict[str, Any]) -> None:
        """Publish ``payload`` now and keep repeating it.

        Raises:
            BusError: the first publish failed.
        """
        self._bus.publish(self._key, payload)
        self._thread = threading.Thread(target=self._repeat, args=(payload,),
                                        name=f"clock-ready-{self._name}", daemon=True)
        self._thread.start()

    def _repeat(self, payload: dict[str, Any]) -> None:
        while not self._stop.wait(READY_REPEAT_WALL_S):
            try:
                self._bus.publish(self._key, payload)
            except BusError as exc:
                log.debug("clock %s: repeating ready failed: %s", self._name, exc)
                return

    def stop(self, wait: bool = True) -> None:
        """Stop repeating; with ``wait``, wait for the thread (unless called on it). Idempotent."""
        self._stop.set()
        thread = self._thread
        if wait and thread is not None and thread is not threading.current_thread():
            thread.join()


class RoundTimer:
    """Where a participant's wall time goes: its rounds, and the wall seconds spent waiting in
    :meth:`LockstepClock.advance` (for the grant and its inputs), and working and sending
    (``bus``'s publish wall seconds meanwhile, dones included) between two calls of it."""

    def __init__(self, bus: Bus) -> None:
        self._bus = bus
        self.rounds = 0
        self.wait_s = self.work_s = self.send_s = 0.0
        self._left_s: float | None = None
        self._send_mark_s = 0.0  # the bus's publish wall seconds when the round's work began

    def waiting(self) -> float:
        """A round's work is over and the wait begins: returns the wall time (perf_counter)."""
        now = time.perf_counter()
        if self._left_s is not None:
            sent_s = self._bus.publish_wall_s - self._send_mark_s
            self.send_s += sent_s
            self.work_s += now - self._left_s - sent_s
        return now

    def working(self, waiting_since: float) -> None:
        """The wait begun at ``waiting_since`` is over: a round's work begins."""
        self._left_s = time.perf_counter()
        self._send_mark_s = self._bus.publish_wall_s
        self.wait_s += self._left_s - waiting_since
        self.rounds += 1

    def as_wall(self) -> dict[str, float | int]:
        """A done's ``wall`` field: the rounds and their split up to the last
        :meth:`LockstepClock.advance` (:class:`fusion.clock.protocol.RoundWall`)."""
        return {"rounds": self.rounds, "wait_s": round(self.wait_s, 6),
                "work_s": round(self.work_s, 6), "send_s": round(self.send_s, 6)}


class LockstepClock:
    """A lockstep participant named ``name`` on ``bus`` (module documentation).

    The bus is the caller's: it is neither opened nor closed here, and must be open. Subscribe
    every key first, then call :meth:`ready`; then loop on :meth:`advance` and :meth:`done`.
    """

    def __init__(self, bus: Bus, name: str, rejoin: bool = False) -> None:
        self.name = check_name(name)
        self._bus = bus
        self._cond = threading.Condition()
        # the receiving side: subscriptions, queued messages and the totals that say what is due
        self._inbox = Inbox(bus, self.name, self._cond)
        self._granted_s: float | None = None
        #: where the participant's wall time goes, round by round
        self.timer = RoundTimer(bus)
        self._now_s: float | None = None
        self._reported: dict[str, int] = {}  # the counts of the streams sent in dones so far
        self._ready = False
        self._closed = False
        self._first_grant = threading.Event()
        self._repeater = ReadyRepeater(bus, self.name)
        self.malformed_grants = 0
        """Grant payloads dropped as malformed."""
        self.handler_errors = 0
        """Exceptions raised by handlers (logged with their traceback; dispatch goes on)."""
        #: a restarted participant (``rejoin``): it takes no grant before its join, and counts
        #: its sends on from what its predecessor's were (:mod:`fusion.clock.protocol`)
        self.rejoin = rejoin
        self._joined = False
        self._sent_base: dict[str, int] = {}
        #: ``on_trim(totals)``, called in :meth:`advance` for a trim (:mod:`fusion.clock.protocol`)
        self.on_trim: Callable[[dict[str, int]], None] | None = None
        self._trims: list[dict[str, int]] = []
        bus.subscribe(GRANT_KEY, self._on_grant)
        bus.subscribe(TRIM_KEYS, self._on_grant)
        if rejoin:
            bus.subscribe(join_key(self.name), self._on_grant)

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
        self._inbox.subscribe(key_expr, handler, with_bytes)

    # ---------------------------------------------------------------- grants

    def _on_grant(self, key: str, obj: dict[str, Any]) -> None:  # a zenoh thread
        """A grant; or (on ``coopnav/clock/join/<name>``) a rejoiner's join, a grant that also
        says what was sent before it; or a trim (:mod:`fusion.clock.protocol`)."""
        join = key != GRANT_KEY
        try:
            grant = parse_join(key, obj) if join else parse_grant(obj)
            trim = key.startswith(TRIM_KEYS[:-1])
        except MalformedClockMessage as exc:
            with self._cond:
                self.malformed_grants += 1
            log.warning("clock %s: dropped malformed grant %s: %s", self.name, obj, exc)
            return
        with self._cond:
            if trim:  # what it holds of a process that ended, beyond its counts, goes
                self._inbox.trim(grant.totals)
                self._trims.append(dict(grant.totals))
                return self._cond.notify_all()
            if self._closed or (self.rejoin and self._joined == join):
                return  # a grant before the join, or a repeated join
            if join:
                self._joined = True
                self._sent_base = dict(grant.totals)
                self._inbox.rebase(grant.totals)
                log.info("clock %s: joined the run at t_s=%s", self.name, grant.t_s)
            if self._granted_s is None or grant.t_s > self._granted_s:
                self._granted_s = grant.t_s
            self._inbox.add_totals(grant.totals)
            self._cond.notify_all()
        if not self._first_grant.is_set():
            self._first_grant.set()
            self._repeater.stop(wait=False)

    def _granted_beyond_now(self) -> bool:
        return self._granted_s is not None and (
            self._now_s is None or self._granted_s > self._now_s + T_EPS_S)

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
            payload = {"name": self.name, "subscribes": self._inbox.freeze()}
        self._repeater.start(payload)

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
        wall0 = self.timer.waiting()
        with self._cond:
            if not self._ready:
                raise ClockError(f"{self.name}: advance() before ready()")
            while not (self._granted_beyond_now() and self._inbox.all_received()):
                if self._closed or (stop is not None and stop()):
                    return None
                for totals in self._trims if self.on_trim is not None else ():
                    self.on_trim(totals)
                self._trims.clear()
                self._cond.wait(poll_wall_s if stop is not None else None)
            if self._closed:
                return None
            batch = self._inbox.take_due()
            assert self._granted_s is not None
            self._now_s = now = self._granted_s
        self.timer.working(wall0)
        if done_first:
            self.done(now)
        self._dispatch(batch)
        return now

    def drain(self) -> int:
        """Call the handlers for every message still queued, within the totals or not (sorted
        by key, FIFO within a key): for a participant that is stopping, so that what its peers
        sent last (a ground station's last events, say) is not lost. Returns how many."""
        with self._cond:
            batch = self._inbox.take_all()
        self._dispatch(batch)
        return len(batch)

    def _dispatch(self, batch: list[Due]) -> None:
        """Call the handlers for ``batch`` in its order; an exception is logged and counted in
        :attr:`handler_errors`, and the others are still called."""
        for sub, key, (obj, data) in batch:
            try:
                call_handler(sub.handler, sub.with_bytes, key, obj, data)
            except Exception:
                self.handler_errors += 1
                log.exception("clock %s: handler %s raised on %s", self.name,
                              handler_name(sub.handler), key)

    def expected(self, stream: str) -> int:
        """The cumulative total of ``stream`` in the grants received so far (0 if none): how
        many messages the caller must have read from a stream it reads itself (MAVLink)."""
        with self._cond:
            return self._inbox.totals.get(stream, 0)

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
            t = check_time(t_s, "t_s")
        except MalformedClockMessage as exc:
            raise ClockError(f"{self.name}: {exc}") from None
        if t > granted + T_EPS_S:
            raise ClockError(f"{self.name}: done at t_s={t} beyond the last grant {granted}")
        delta = _changed_counts(self.name, self._bus, sent, self._sent_base, self._reported)
        self._bus.publish(done_key(self.name), {"name": self.name, "t_s": t, "sent": delta,
                                                "wall": self.timer.as_wall()})
        self._reported.update(delta)

    # ---------------------------------------------------------------- state

    @property
    def now_s(self) -> float | None:
        """The grant (simulated s) the last :meth:`advance` returned; None before the first."""
        return self._now_s

    @property
    def granted_s(self) -> float | None:
        """The latest grant received (simulated s); None before grant 0."""
        return self._granted_s

    @property
    def join_totals(self) -> dict[str, int] | None:
        """A rejoined participant's join: every stream's count before it joined (what it
        missed); None before its join, or for one that did not rejoin."""
        with self._cond:
            return dict(self._sent_base) if self._joined else None

    def waiting_for(self) -> dict[str, tuple[int, int]]:
        """Subscribed streams still short of the latest totals: key -> (received, total), the
        smallest receive count over the matching subscriptions (for diagnosing a held world)."""
        with self._cond:
            return self._inbox.waiting_for()

    def queued(self) -> dict[str, int]:
        """Key -> messages received and not yet dispatched (all subscriptions)."""
        with self._cond:
            return self._inbox.queued()

    def close(self) -> None:
        """Stop repeating ready and wake a waiting :meth:`advance` (it returns None). Later
        messages are ignored. The bus stays open (it is the caller's). Idempotent."""
        with self._cond:
            timer = self.timer
            if not self._closed and timer.rounds:
                log.info("clock %s: %d rounds, %.2f s wall waiting, %.2f s working, %.2f s "
                         "sending", self.name, timer.rounds, timer.wait_s, timer.work_s,
                         timer.send_s)
            self._closed = True
            self._inbox.closed = True
            self._cond.notify_all()
        self._repeater.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LockstepClock({self.name!r}, now_s={self._now_s}, granted_s={self._granted_s})"
