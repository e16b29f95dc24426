"""Simulated time (DESIGN section 2): seconds since a run's start epoch, ``speedup`` times faster
than the wall clock. Every process of a run is given the same epoch and speedup."""

from __future__ import annotations

import time
from dataclasses import dataclass, field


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


def round_start_s(lockstep: bool, previous_s: float | None, now_s: float) -> float | None:
    """The simulated time at which a participant does a round's work: on the lockstep clock the
    start of the round, the previous grant (None for grant 0, which has no work: it only starts
    the world); on the wall clock, now."""
    return previous_s if lockstep else now_s
