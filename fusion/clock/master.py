"""The lockstep clock master of a run: the other end of :mod:`fusion.clock.participant`.

:class:`ClockMaster` puts a :class:`fusion.clock.barrier.Barrier` on the bus: it subscribes
``coopnav/clock/ready/*`` and ``coopnav/clock/done/*`` and publishes ``coopnav/clock/grant``. A
grant is issued on the zenoh thread of the ready or done that allows it (the lowest latency), or,
at a finite speedup when the world waits for the wall clock, by a small pacing thread.
:class:`Rejoins` keeps the participants being started again.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Iterable
from dataclasses import replace
from types import TracebackType
from typing import Any, Self

from fusion.bus.session import Bus
from fusion.bus.config import BusError
from fusion.clock.protocol import (DONE_KEYS, GRANT_KEY, READY_KEYS, T_EPS_S, ClockError,
                                   MalformedClockMessage, RoundWall, join_key, parse_done,
                                   parse_ready, trim_key)
from vehicles.clock import QUANTUM_S
from fusion.clock.barrier import Barrier, ClockStats

__all__ = ["ClockMaster", "Rejoins"]

log = logging.getLogger(__name__)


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
        self._walls: dict[str, RoundWall] = {}  # each participant's last done's time split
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
            if done.wall is not None:
                self._walls[done.name] = done.wall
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
        """Grants, last grant, wall seconds from grant 0 to the last grant, and where each
        participant's wall time went (as of its last done; a restarted one's counts anew)."""
        with self._cond:
            return replace(self._barrier.stats(), rounds=dict(self._walls))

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
