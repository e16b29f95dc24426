"""Simulated time (DESIGN section 2): seconds since a run's start epoch, ``speedup`` times faster
than the wall clock. Every process of a run is given the same epoch and speedup."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable


@dataclass(frozen=True)
class SimClock:
    """t_sim = (t_wall - epoch_wall_s) * speedup."""

    speedup: float = 1.0
    epoch_wall_s: float = field(default_factory=time.time)

    def __post_init__(self) -> None:
        if not self.speedup > 0:
            raise ValueError(f"speedup must be > 0, got {self.speedup}")

    def now(self) -> float:
        return (time.time() - self.epoch_wall_s) * self.speedup

    def wall_seconds(self, sim_s: float) -> float:
        """How long ``sim_s`` simulated seconds last on the wall clock."""
        return sim_s / self.speedup

    def sleep_until(self, t_s: float) -> None:
        delay = self.wall_seconds(t_s - self.now())
        if delay > 0:
            time.sleep(delay)


#: simulated seconds of one lockstep round (DESIGN section 2): every process of a run advances
#: by this much per grant, and messages sent in one round are handled in the next; the
#: deterministic harness steps the same rounds
QUANTUM_S = 0.1


def round_time_s(index: int, quantum_s: float = QUANTUM_S) -> float:
    """Simulated time at the end of round ``index``: computed, not summed, and rounded to the
    nanosecond, so that the clock master, every process and the harness agree to the bit."""
    return round(index * quantum_s, 9)


def reached_by_s(t_s: float, quantum_s: float = QUANTUM_S) -> float:
    """``t_s`` rounded up to the round: the end of the round in which a moment between two
    samples fell, the first time at which the state shows it (a goal crossed at t = 59.72 s is
    reached by t = 59.8 s, and the scene at 59.8 s shows the vehicle inside the goal). This is
    how every goal time is shown, so that a time read anywhere can be looked up anywhere."""
    # the 1e-6 keeps a time already on a round's end (59.8 computed as 59.8000000001) on it
    return round_time_s(math.ceil(t_s / quantum_s - 1e-6), quantum_s)


def goal_times_text(times_s) -> str:
    """Goal times as every output shows them: ``27.5, 59.8 s`` (each :func:`reached_by_s`),
    ``-`` for none."""
    shown = [f"{reached_by_s(t):.1f}" for t in times_s]
    return f"{', '.join(shown)} s" if shown else "-"


def completion_text(mission_s: float, start_s: float) -> str:
    """A mission-relative time said as one: ``97.1 s after the start at t = 9.5 s``."""
    return f"{mission_s:.1f} s after the start at t = {start_s:.1f} s"


def round_start_s(lockstep: bool, previous_s: float | None, now_s: float) -> float | None:
    """The simulated time at which a participant does a round's work: on the lockstep clock the
    start of the round, the previous grant (None for grant 0, which has no work: it only starts
    the world); on the wall clock, now."""
    return previous_s if lockstep else now_s


#: simulated seconds a vehicle's clock is carried on past its latest report (between two reports
#: it runs at the speedup asked of it; a vehicle that goes silent, or slows under load, holds
#: the time within this of its last word)
VEHICLE_LEAD_S = 0.25


class VehicleTime:
    """Simulated time taken from a vehicle's own clock (``--clock vehicle``).

    Each :meth:`observe` is the vehicle's time (its ``time_boot_ms``, in seconds) as it was
    heard; :meth:`now` is the latest one, carried on at ``speedup`` for at most ``lead_s``
    simulated seconds, and never less than it returned before. Before the first report the
    time is 0. ``wall_seconds`` converts as :class:`SimClock` does, so a clock can wait on
    it the same way. Thread-safe: reports may come on any thread.
    """

    def __init__(self, speedup: float = 1.0, lead_s: float = VEHICLE_LEAD_S,
                 wall: Callable[[], float] = time.monotonic) -> None:
        if not speedup > 0 or speedup == float("inf"):
            raise ValueError(f"speedup must be a finite number > 0, got {speedup}")
        self.speedup = float(speedup)
        self.lead_s = float(lead_s)
        self._wall = wall
        self._lock = threading.Lock()
        self._heard_s: float | None = None
        self._heard_wall_s = 0.0
        self._last_s = 0.0
        #: reports taken, and those older than the latest (ignored)
        self.reports = 0
        self.stale = 0

    @property
    def heard_s(self) -> float | None:
        """The latest vehicle time heard (None: none yet)."""
        with self._lock:
            return self._heard_s

    def observe(self, t_s: float) -> bool:
        """The vehicle's time ``t_s`` heard now; False (ignored) when not finite or not later
        than the latest heard."""
        if not (isinstance(t_s, (int, float)) and t_s == t_s and abs(t_s) < 1e12):
            return False
        with self._lock:
            if self._heard_s is not None and t_s <= self._heard_s:
                if t_s < self._heard_s:
                    self.stale += 1
                return False
            self._heard_s = float(t_s)
            self._heard_wall_s = self._wall()
            self.reports += 1
            return True

    def now(self) -> float:
        with self._lock:
            if self._heard_s is None:
                return self._last_s
            ahead = (self._wall() - self._heard_wall_s) * self.speedup
            t = self._heard_s + min(max(ahead, 0.0), self.lead_s)
            self._last_s = max(self._last_s, t)
            return self._last_s

    def wall_seconds(self, sim_s: float) -> float:
        return sim_s / self.speedup
