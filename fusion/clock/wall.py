"""The wall clock of a process running on its own (``--clock wall``) and the vehicles' own time
(``--clock vehicle``): the same :class:`fusion.clock.participant.ParticipantClock` interface as
the lockstep participant.

:class:`WallClock`: t = (wall - epoch) x speedup (:class:`vehicles.clock.SimClock`); ``advance``
returns at the next multiple of ``period_s`` of simulated time, or earlier when a subscribed
message or the caller's ``wake`` (e.g. a MAVLink socket becoming readable) says there is
something to do. ``ready`` and ``done`` do nothing and :meth:`WallClock.expected` is 0.
:class:`VehicleTimeFeed` keeps a wall clock on the reference vehicle's ``time_boot_ms``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import Any, Self

from fusion.bus.session import Bus
from fusion.bus.config import BusError
from fusion.clock.inbox import Handler, call_handler, handler_name
from fusion.clock.protocol import (T_EPS_S, ClockError, MalformedClockMessage, is_clock_key,
                                   VEHICLE_TIME_KEY, parse_vehicle_time, vehicle_time_to_json)
from vehicles.clock import SimClock, VehicleTime

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- wall clock


class WallClock:
    """The :class:`ParticipantClock` of a process on its own: t = (wall - epoch) x ``speedup``.

    ``bus`` may be None when nothing is subscribed. ``epoch_wall_s`` is a ``time.time()`` value
    (now by default). :meth:`advance` returns at the next multiple of ``period_s`` simulated
    seconds after the last time it returned, or earlier when a subscribed message arrives or
    ``wake(timeout_wall_s)`` (called to wait at most ``timeout_wall_s``) returns True.

    With ``source`` (a :class:`~vehicles.clock.VehicleTime`: ``--clock vehicle``) the time is
    the vehicle's own instead, as its reports arrive; ``speedup`` and ``epoch_wall_s`` are then
    the source's.

    Raises:
        ClockError: ``speedup`` or ``period_s`` is not a finite number > 0.
    """

    def __init__(self, bus: Bus | None, speedup: float = 1.0, epoch_wall_s: float | None = None,
                 period_s: float = 0.02, wake: Callable[[float], bool] | None = None,
                 source: VehicleTime | None = None) -> None:
        for what, value in (("speedup", speedup), ("period_s", period_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ClockError(f"{what} must be a finite number > 0, not {value!r}")
        self._bus = bus
        self._sim: SimClock | VehicleTime = source if source is not None else SimClock(
            float(speedup), time.time() if epoch_wall_s is None else float(epoch_wall_s))
        self.period_s = float(period_s)
        self._wake = wake
        self._cond = threading.Condition()
        self._queue: deque[tuple[Handler, bool, str, dict[str, Any], bytes | None]] = deque()
        self._now_s: float | None = None
        self._closed = False
        self.handler_errors = 0
        """Exceptions raised by handlers (logged with their traceback; dispatch goes on)."""

    @property
    def sim(self) -> SimClock | VehicleTime:
        """The wall-to-simulated mapping (or the vehicle's time)."""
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
                call_handler(handler, with_bytes, key, obj, data)
            except Exception:
                self.handler_errors += 1
                log.exception("wall clock: handler %s raised on %s", handler_name(handler), key)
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


# --------------------------------------------------------------------------- vehicle clock


class VehicleTimeFeed:
    """The vehicles' own time on the bus (``--clock vehicle``): a process that hears the
    reference vehicle over MAVLink :meth:`hear` s its ``time_boot_ms`` and puts it out on
    ``coopnav/clock/vehicle`` (at most every ``period_s`` simulated seconds); every process
    follows what the others put out there. A malformed payload is counted and dropped."""

    def __init__(self, time: VehicleTime, bus: Bus | None, vehicle: str | None = None,
                 period_s: float = 0.05) -> None:
        self.time, self._bus, self.vehicle, self.period_s = time, bus, vehicle, period_s
        self._published_s = -math.inf
        self.malformed = 0
        if bus is not None:
            bus.subscribe(VEHICLE_TIME_KEY, self._on_time)

    def _on_time(self, key: str, obj: dict[str, Any]) -> None:  # a zenoh thread
        try:
            t_s, _ = parse_vehicle_time(obj)
        except MalformedClockMessage as exc:
            self.malformed += 1
            log.warning("dropped a vehicle time on %s: %s", key, exc)
            return
        self.time.observe(t_s)

    def hear(self, vehicle: str, t_s: float) -> None:
        """The vehicle ``vehicle`` said its time is ``t_s``: taken (and put out) if it is the
        reference vehicle."""
        if vehicle != self.vehicle or not self.time.observe(t_s):
            return
        if self._bus is not None and t_s - self._published_s >= self.period_s:
            self._published_s = t_s
            try:
                self._bus.publish(VEHICLE_TIME_KEY, vehicle_time_to_json(t_s, vehicle))
            except BusError as exc:
                log.debug("vehicle time not published: %s", exc)


def vehicle_clock(bus: Bus | None, speedup: float, period_s: float,
                  wake: Callable[[float], bool] | None = None,
                  vehicle: str | None = None) -> tuple[WallClock, VehicleTimeFeed]:
    """A clock on the vehicles' own time (``--clock vehicle``), and the feed that keeps it:
    ``vehicle`` is the reference vehicle whose time this process hears (None: it hears none,
    and follows the bus)."""
    source = VehicleTime(speedup)
    feed = VehicleTimeFeed(source, bus, vehicle)
    return WallClock(bus, speedup, None, period_s, wake, source=source), feed
