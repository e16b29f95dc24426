"""SIGINT and SIGTERM as a flag that a process's main loop checks (every coopnav process ends
cleanly on either), and the heap settling every long-running process does after start-up."""

from __future__ import annotations

import gc
import signal


class StopFlag:
    """Set by SIGINT or SIGTERM while active; the previous handlers come back on exit."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, object] = {}

    def _handler(self, signum: int, frame: object) -> None:
        self.requested = True

    def __enter__(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def freeze_heap() -> None:
    """Move every object alive now out of the garbage collector's view (``gc.freeze``): a
    process calls it once its start-up objects (modules, the planner's roadmap) are built, so
    the collector's full passes during the run do not walk them again and again (each such
    pass over a planner's graph stalled a ground station's control loop for tens of ms)."""
    gc.collect()
    gc.freeze()
