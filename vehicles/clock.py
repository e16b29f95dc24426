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
