"""The lockstep clock master of a run (DESIGN section 2; the protocol is in
:mod:`fusion.clockproto`).

:class:`Barrier` is the pure core: it holds the expected participants, who is ready, each one's
latest done, the cumulative per-stream totals and the last grant, and says when the next grant may
go out. It does no I/O, starts no thread and never reads a clock: wall times (seconds on one
monotonic clock, ``wall_*_s``) are passed in.

:class:`ClockMaster` puts a :class:`Barrier` on the bus: it subscribes ``coopnav/clock/ready/*``
and ``coopnav/clock/done/*`` and publishes ``coopnav/clock/grant``. A grant is issued on the zenoh
thread of the ready or done that allows it (the lowest latency), or, at a finite speedup when the
world waits for the wall clock, by a small pacing thread.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Self

from fusion.bus import Bus, BusError
from fusion.clocks import (DONE_KEYS, GRANT_KEY, READY_KEYS, T_EPS_S, ClockError,
                           MalformedClockMessage, check_name, join_key, parse_done,
                           parse_ready, trim_key)
from vehicles.clock import QUANTUM_S, round_time_s

__all__ = ["Barrier", "ClockError", "ClockMaster", "ClockStats", "GrantDelta"]

log = logging.getLogger(__name__)

GrantDelta = tuple[float, dict[str, int]]
"""A grant to publish: its simulated ``t_s`` and the totals of the streams changed since the
previous grant."""


@dataclass(frozen=True)
class ClockStats:
    """How far a run's clock went: ``grants`` issued (grant 0 included), the last grant
    ``granted_s`` (simulated s, None before grant 0) and ``wall_s``, the wall seconds from grant 0
    to the last grant."""

    grants: int
    granted_s: float | None
    wall_s: float

    @property
    def grants_per_wall_s(self) -> float:
        """Grants after grant 0 per wall second (nan before two grants)."""
        return (self.grants - 1) / self.wall_s if self.grants > 1 and self.wall_s > 0 \
            else math.nan

    @property
    def sim_per_wall(self) -> float:
        """Simulated seconds per wall second: the speedup achieved (nan before two grants)."""
        return self.granted_s / self.wall_s if self.granted_s and self.wall_s > 0 else math.nan


class Barrier:
    """The grant rule of the lockstep clock, without I/O.

    ``participants``: the names expected to say ready. ``speedup``: K > 0, ``math.inf`` for as
    fast as the participants go. ``quantum_s``: simulated seconds between grants.
    ``wall_start_s``: when the master started (wall s), for :meth:`held_wall_s` before grant 0.

    Grant n is at ``round_time_s(n, quantum_s)`` (``n * quantum_s`` rounded to 1e-9 s, so 0.3
    is 0.3, as every process and the harness compute it). Grant 0 is allowed once
    every live participant is ready; grant n+1 once every live participant's done has reached
    grant n and, at a finite speedup, ``wall_now_s >= wall(grant 0) + t / speedup``. A grant
    later than that by more than a round (a participant held the world) moves the pace on by as
    much: the world goes on at K simulated seconds per wall second, not in a burst to catch up.
    With no live participant left, no grant is allowed.

    Raises:
        ClockError: no participant, a duplicate or invalid name, ``speedup`` or ``quantum_s``
            not > 0 (``quantum_s`` finite).
    """

    def __init__(self, participants: Iterable[str], speedup: float,
                 quantum_s: float = QUANTUM_S, wall_start_s: float = 0.0) -> None:
        names = list(participants)
        for name in names:
            check_name(name)
        if not names:
            raise ClockError("a lockstep clock needs at least one participant")
        if len(set(names)) != len(names):
            raise ClockError(f"duplicate participant names in {names}")
        if isinstance(speedup, bool) or not isinstance(speedup, (int, float)) \
                or not speedup > 0:  # nan fails too
            raise ClockError(f"speedup must be > 0 (math.inf for max), not {speedup!r}")
        if isinstance(quantum_s, bool) or not isinstance(quantum_s, (int, float)) \
                or not (math.isfinite(quantum_s) and quantum_s > 0):
            raise ClockError(f"quantum_s must be a finite number > 0, not {quantum_s!r}")
        self.speedup = float(speedup)
        self.quantum_s = float(quantum_s)
        self._expected = frozenset(names)
        self._live: set[str] = set(names)
        self._ready: set[str] = set()
        self._subscribes: dict[str, tuple[str, ...]] = {}
        self._done_s: dict[str, float] = {}
        self._sent: dict[str, dict[str, int]] = {name: {} for name in names}
        self._totals: dict[str, int] = {}
        self._dirty: set[str] = set()  # streams changed since the last grant
        self._grants = 0
        self._granted_s: float | None = None
        self._wall_grant0_s: float | None = None
        #: the wall time the pace counts from: grant 0's, moved on by each hold that made a
        #: grant later than a round, so that a held world goes on at its pace, not in a burst
        self._wall_anchor_s: float | None = None
        self._wall_last_s = float(wall_start_s)  # the last grant, or the start before grant 0
        self._warned: set[str] = set()  # unknown names already warned about

    # ---------------------------------------------------------------- inputs

    def _known(self, name: str, what: str) -> bool:
        if name in self._live:
            return True
        if name not in self._expected and name not in self._warned:
            self._warned.add(name)
            log.warning("clock: ignoring %s from unknown participant %r (expected %s)", what,
                        name, sorted(self._expected))
        elif name in self._expected:
            log.debug("clock: ignoring %s from dropped participant %r", what, name)
        return False

    def forget_done(self, name: str) -> None:
        """Take ``name`` as having done nothing of the last grant's round (it is being started
        again: it holds the world until its new process says done)."""
        self._done_s.pop(name, None)

    def sent_by(self, name: str) -> dict[str, int]:
        """The cumulative counts of the streams ``name`` sent on, as its dones gave them."""
        return dict(self._sent.get(name, {}))

    def on_ready(self, name: str, subscribes: Iterable[str] = ()) -> bool:
        """Record that ``name`` is ready (subscribed to ``subscribes``); True if it was not ready
        before. A ready from an unknown or dropped participant is logged and ignored."""
        if not self._known(name, "ready"):
            return False
        if name in self._ready:
            return False
        self._ready.add(name)
        self._subscribes[name] = tuple(subscribes)
        return True

    def on_done(self, name: str, t_s: float, sent: Mapping[str, int] | None = None) -> bool:
        """Record that ``name`` has done its work up to simulated ``t_s`` and sent the cumulative
        per-stream counts ``sent`` (only changed streams need be given); True if accepted.

        A done from an unknown or dropped participant, or one before grant 0, is logged and
        ignored; a ``t_s`` beyond the last grant is logged and recorded. A ``t_s`` below the
        participant's previous done leaves its done time as it was.

        Raises:
            ClockError: ``t_s`` not a finite number >= 0, a count not an integer >= 0, or a
                cumulative count below one the participant gave before (nothing is recorded).
        """
        if isinstance(t_s, bool) or not isinstance(t_s, (int, float)) \
                or not (math.isfinite(t_s) and t_s >= 0):
            raise ClockError(f"done t_s must be a finite number >= 0, not {t_s!r}")
        sent = dict(sent or {})
        for stream, count in sent.items():
            if not isinstance(stream, str) or isinstance(count, bool) \
                    or not isinstance(count, int) or count < 0:
                raise ClockError(f"done sent[{stream!r}] must be an integer >= 0, not {count!r}")
        if not self._known(name, "done"):
            return False
        if self._granted_s is None:
            log.warning("clock: ignoring done t_s=%s from %r before grant 0", t_s, name)
            return False
        mine = self._sent[name]
        for stream, count in sent.items():
            if count < mine.get(stream, 0):
                raise ClockError(f"{name}: cumulative count of {stream} went down from "
                                 f"{mine[stream]} to {count}")
        if t_s > self._granted_s + T_EPS_S:
            log.warning("clock: %r done at t_s=%s, beyond the last grant %s", name, t_s,
                        self._granted_s)
        if t_s > self._done_s.get(name, -math.inf):
            self._done_s[name] = float(t_s)
        for stream, count in sent.items():
            old = mine.get(stream, 0)
            if count != old:
                mine[stream] = count
                self._totals[stream] = self._totals.get(stream, 0) + count - old
                self._dirty.add(stream)
        return True

    def drop(self, name: str) -> bool:
        """Remove ``name`` from the live participants (its process exited); True if it was live.
        Its counted messages stay in the totals.

        Raises:
            ClockError: ``name`` was never expected.
        """
        if name not in self._expected:
            raise ClockError(f"cannot drop {name!r}: not a participant "
                             f"(expected {sorted(self._expected)})")
        if name not in self._live:
            return False
        self._live.discard(name)
        self._ready.discard(name)
        self._done_s.pop(name, None)
        return True

    # ---------------------------------------------------------------- the rule

    def _next_t_s(self) -> float:
        return round_time_s(self._grants, self.quantum_s)

    def pending(self) -> bool:
        """Whether nothing but (at a finite speedup) the wall clock holds the next grant."""
        if not self._live:
            return False
        if self._granted_s is None:
            return self._ready >= self._live
        floor = self._granted_s - T_EPS_S
        return all(self._done_s.get(name, -math.inf) >= floor for name in self._live)

    def wall_due(self) -> float | None:
        """The wall time (s) from which pacing allows the next grant; None when pacing does not
        constrain it (before grant 0, or at infinite speedup)."""
        if self._wall_anchor_s is None or math.isinf(self.speedup):
            return None
        return self._wall_anchor_s + self._next_t_s() / self.speedup

    def next_grant(self, wall_now_s: float) -> GrantDelta | None:
        """Issue the next grant if allowed at wall time ``wall_now_s``: returns its simulated
        ``t_s`` and the totals of the streams changed since the previous grant (to publish), or
        None when it is not allowed yet."""
        if not self.pending():
            return None
        due = self.wall_due()
        if due is not None and wall_now_s < due:
            return None
        t_s = self._next_t_s()
        delta = {stream: self._totals[stream] for stream in self._dirty}
        self._dirty.clear()
        self._grants += 1
        self._granted_s = t_s
        self._wall_last_s = float(wall_now_s)
        if self._wall_grant0_s is None:
            self._wall_grant0_s = self._wall_anchor_s = float(wall_now_s)
        elif due is not None and wall_now_s - due > self.quantum_s / self.speedup:
            self._wall_anchor_s += wall_now_s - due  # held: no catch-up after it
        return t_s, delta

    def held_by(self) -> list[str]:
        """Live participants holding the world (sorted): before grant 0 those not ready, then
        those whose done is behind the last grant."""
        if self._granted_s is None:
            return sorted(self._live - self._ready)
        floor = self._granted_s - T_EPS_S
        return sorted(n for n in self._live if self._done_s.get(n, -math.inf) < floor)

    def held_wall_s(self, wall_now_s: float) -> float:
        """Wall seconds since the last grant (since the start before grant 0)."""
        return wall_now_s - self._wall_last_s

    # ---------------------------------------------------------------- state

    @property
    def expected(self) -> frozenset[str]:
        """Every participant given at construction."""
        return self._expected

    @property
    def live(self) -> frozenset[str]:
        """The participants not dropped."""
        return frozenset(self._live)

    @property
    def ready(self) -> frozenset[str]:
        """The live participants that said ready."""
        return frozenset(self._ready)

    @property
    def subscribes(self) -> dict[str, tuple[str, ...]]:
        """Participant -> the key expressions its ready listed."""
        return dict(self._subscribes)

    @property
    def done_s(self) -> dict[str, float]:
        """Live participant -> its latest done t_s (simulated s)."""
        return dict(self._done_s)

    @property
    def totals(self) -> dict[str, int]:
        """Stream -> cumulative message count over every done received (a copy)."""
        return dict(self._totals)

    @property
    def granted_s(self) -> float | None:
        """The last grant (simulated s); None before grant 0."""
        return self._granted_s

    @property
    def grants(self) -> int:
        """Grants issued, grant 0 included."""
        return self._grants

    @property
    def started(self) -> bool:
        """Whether grant 0 was issued."""
        return self._granted_s is not None

    def stats(self) -> ClockStats:
        """Grants, last grant and wall seconds from grant 0 to the last grant."""
        wall = 0.0 if self._wall_grant0_s is None else self._wall_last_s - self._wall_grant0_s
        return ClockStats(self._grants, self._granted_s, wall)


class Rejoins:
    """The participants of a :class:`Barrier` being started again (their processes ended):
    each stays live, so the world holds for it, until the new one has joined and said done."""

    def __init__(self, barrier: Barrier) -> None:
        self.barrier = barrier
        self.names: set[str] = set()

    def expect(self, name: str) -> bool:
        """``name``'s process ended and is being started again; True if it was live after
        grant 0 (it holds the world: no grant past its last done)."""
        b = self.barrier
        if b.granted_s is None or name not in b.live:
            return False
        self.names.add(name)
        b.forget_done(name)  # ended after its done or before: it holds the world either way
        return True

    def due(self, name: str) -> bool:
        """Whether ``name``'s join can go out: it is expected to rejoin, and every other live
        participant has done the last grant's round, so everything sent before is counted."""
        b = self.barrier
        floor = (b.granted_s or 0.0) - T_EPS_S
        return name in self.names and all(b.done_s.get(n, -math.inf) >= floor
                                          for n in b.live - self.names)

    def done(self, name: str) -> None:
        """``name`` said done: if it was rejoining, it has joined."""
        self.names.discard(name)


class ClockMaster:
    """The lockstep clock master of a run on ``bus`` (open, the caller's; see the module
    documentation). ``speedup``: K > 0 or ``math.inf``. Wall times are ``time.monotonic()``.

    Malformed ready and done payloads (or values the :class:`Barrier` rejects) are dropped,
    counted per key in :attr:`malformed` and logged.

    Raises:
        ClockError: see :class:`Barrier`.
        BusError: the bus cannot subscribe.
    """

    def __init__(self, bus: Bus, participants: Iterable[str], speedup: float,
                 quantum_s: float = QUANTUM_S) -> None:
        self._bus = bus
        self._cond = threading.Condition()
        self._barrier = Barrier(participants, speedup, quantum_s, wall_start_s=time.monotonic())
        self._closed = False
        self._malformed: dict[str, int] = {}
        self._publish_errors = 0
        self._rejoins = Rejoins(self._barrier)
        self._joins_wanted: set[str] = set()  # readies of rejoiners whose join is not out
        self._pacer: threading.Thread | None = None
        bus.subscribe(READY_KEYS, self._on_ready)
        bus.subscribe(DONE_KEYS, self._on_done)
        if math.isfinite(self._barrier.speedup):
            self._pacer = threading.Thread(target=self._pace, name="clock-pacer", daemon=True)
            self._pacer.start()

    # ---------------------------------------------------------------- zenoh callbacks

    def _count_malformed(self, key: str, obj: dict[str, Any], reason: object) -> None:
        with self._cond:
            self._malformed[key] = self._malformed.get(key, 0) + 1
        log.warning("clock: dropped malformed payload on %s: %s (%s)", key, reason, obj)

    def _on_ready(self, key: str, obj: dict[str, Any]) -> None:
        try:
            ready = parse_ready(key, obj)
        except MalformedClockMessage as exc:
            self._count_malformed(key, obj, exc)
            return
        with self._cond:
            if self._closed:
                return
            barrier = self._barrier
            if ready.name in self._rejoins.names:  # a restarted one: its join, when due
                self._joins_wanted.add(ready.name)
                self._send_joins()
            elif barrier.on_ready(ready.name, ready.subscribes):
                log.debug("clock: %s ready (subscribes %s); waiting for %s", ready.name,
                          list(ready.subscribes), barrier.held_by())
                self._try_grant()
            elif barrier.grants == 1 and ready.name in barrier.ready:
                # it repeats ready until it sees a grant: grant 0 may not have reached it
                self._publish(0.0, {})

    def _on_done(self, key: str, obj: dict[str, Any]) -> None:
        try:
            done = parse_done(key, obj)
        except MalformedClockMessage as exc:
            self._count_malformed(key, obj, exc)
            return
        with self._cond:
            if self._closed:
                return
            try:
                accepted = self._barrier.on_done(done.name, done.t_s, done.sent)
            except ClockError as exc:
                self._malformed[key] = self._malformed.get(key, 0) + 1
                log.warning("clock: dropped done on %s: %s", key, exc)
                return
            if accepted:
                self._rejoins.done(done.name)
                self._send_joins()
                self._try_grant()

    # ---------------------------------------------------------------- granting

    def _publish(self, t_s: float, totals: dict[str, int]) -> None:
        """Publish a grant (lock held: grants go out in order)."""
        try:
            self._bus.publish(GRANT_KEY, {"t_s": t_s, "totals": totals})
        except BusError as exc:
            self._publish_errors += 1
            log.error("clock: cannot publish grant t_s=%s: %s", t_s, exc)

    def _send_joins(self) -> None:
        """Tell each participant that asked to rejoin, once its join is due, the last grant and
        every total (lock held); a repeated ready gets it again, until its first done."""
        barrier = self._barrier
        for name in sorted(self._joins_wanted):
            if name not in self._rejoins.names:
                self._joins_wanted.discard(name)  # it has joined: its done came
            elif self._rejoins.due(name):
                self._joins_wanted.discard(name)
                log.info("clock: %s rejoins at t_s=%s", name, barrier.granted_s)
                try:
                    self._bus.publish(join_key(name), {"name": name, "t_s": barrier.granted_s,
                                                       "totals": barrier.totals})
                except BusError as exc:
                    self._publish_errors += 1
                    log.error("clock: cannot publish the join of %s: %s", name, exc)

    def _try_grant(self) -> None:
        """Issue the next grant if the barrier allows it now, else wake the pacer if only the
        wall clock holds it (lock held)."""
        grant = self._barrier.next_grant(time.monotonic())
        if grant is not None:
            t_s, totals = grant
            if t_s == 0.0:
                log.info("clock: every participant is ready (%s); grant 0",
                         sorted(self._barrier.live))
            self._publish(t_s, totals)
            self._cond.notify_all()
        elif self._pacer is not None and self._barrier.pending():
            self._cond.notify_all()

    def _pace(self) -> None:
        """Issue the grants that wait for the wall clock (finite speedup)."""
        with self._cond:
            while not self._closed:
                barrier = self._barrier
                timeout: float | None = None
                if barrier.pending():
                    due = barrier.wall_due()
                    wait = 0.0 if due is None else due - time.monotonic()
                    if wait <= 0:
                        self._try_grant()
                        continue
                    timeout = wait
                self._cond.wait(timeout)

    # ---------------------------------------------------------------- control and state

    def drop(self, name: str) -> bool:
        """Go on without ``name`` (its process exited); True if it was live. If it was the last
        one holding the world, the next grant goes out now (or when the wall clock allows).

        Raises:
            ClockError: ``name`` is not a participant.
        """
        with self._cond:
            dropped = self._barrier.drop(name)
            if dropped:
                log.info("clock: dropped %s at t_s=%s", name, self._barrier.granted_s)
                if not self._closed:
                    self._try_grant()
            return dropped

    def expect_rejoin(self, name: str) -> bool:
        """``name``'s process ended and is being started again: the world holds for it until
        the new one (``--rejoin``) has joined and done the round (see :class:`Rejoins`);
        True if it was live."""
        with self._cond:
            if not self._rejoins.expect(name):
                return False
            try:  # the others drop what it sent beyond its counts: its last round's words
                self._bus.publish(trim_key(name), {"name": name, "t_s": self._barrier.granted_s,
                                                   "totals": self._barrier.sent_by(name)})
            except BusError as exc:
                self._publish_errors += 1
                log.error("clock: cannot publish the trim of %s: %s", name, exc)
            return True

    def held_by(self) -> list[str]:
        """Live participants holding the world (not ready yet, or done behind the last grant)."""
        with self._cond:
            return self._barrier.held_by()

    def held_wall_s(self) -> float:
        """Wall seconds since the last grant (since the master started, before grant 0)."""
        with self._cond:
            return self._barrier.held_wall_s(time.monotonic())

    def wait_granted(self, t_s: float, timeout_wall_s: float) -> bool:
        """Wait until a grant >= ``t_s`` (simulated s) is issued, at most ``timeout_wall_s``
        wall s; whether it was."""
        def reached() -> bool:
            granted = self._barrier.granted_s
            return granted is not None and granted >= t_s - T_EPS_S

        with self._cond:
            return self._cond.wait_for(lambda: reached() or self._closed, timeout_wall_s) \
                and reached()

    @property
    def granted_s(self) -> float | None:
        """The last grant (simulated s); None before grant 0."""
        return self._barrier.granted_s

    @property
    def grants(self) -> int:
        """Grants issued, grant 0 included."""
        return self._barrier.grants

    @property
    def started(self) -> bool:
        """Whether grant 0 was issued."""
        return self._barrier.started

    @property
    def live(self) -> frozenset[str]:
        """The participants not dropped."""
        with self._cond:
            return self._barrier.live

    @property
    def totals(self) -> dict[str, int]:
        """Stream -> cumulative message count over the dones received."""
        with self._cond:
            return self._barrier.totals

    @property
    def subscribes(self) -> dict[str, tuple[str, ...]]:
        """Participant -> the key expressions its ready listed."""
        with self._cond:
            return self._barrier.subscribes

    @property
    def malformed(self) -> dict[str, int]:
        """Key -> ready/done payloads dropped as malformed (a copy)."""
        with self._cond:
            return dict(self._malformed)

    @property
    def publish_errors(self) -> int:
        """Grants the bus failed to publish (logged)."""
        return self._publish_errors

    def stats(self) -> ClockStats:
        """Grants, last grant, wall seconds from grant 0 to the last grant."""
        with self._cond:
            return self._barrier.stats()

    def close(self) -> None:
        """Issue no more grants and stop the pacing thread. The bus stays open (it is the
        caller's); later readies and dones are ignored. Idempotent."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        pacer = self._pacer
        if pacer is not None and pacer is not threading.current_thread():
            pacer.join()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"ClockMaster(speedup={self._barrier.speedup}, quantum_s="
                f"{self._barrier.quantum_s}, granted_s={self._barrier.granted_s}, "
                f"held_by={self.held_by()})")
