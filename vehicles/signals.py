"""SIGINT and SIGTERM as a flag that a process's main loop checks (every coopnav process ends
cleanly on either), the heap settling every long-running process does after start-up, and how
long its start-up took."""

from __future__ import annotations

import contextlib
import gc
import math
import os
import signal
from pathlib import Path


class StopRequested(Exception):
    """SIGINT or SIGTERM arrived during a wait that :meth:`StopFlag.interrupting` guards."""


class StopFlag:
    """Set by SIGINT or SIGTERM while active; the previous handlers come back on exit, unless a
    stop was requested (then the process is ending, and further signals only set the flag).

    A main loop checks :attr:`requested`; a long wait inside it (a heartbeat, a take-off, a
    landing) is wrapped in :meth:`interrupting`, so the signal ends the wait at once."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, object] = {}
        self._raise = False

    def _handler(self, signum: int, frame: object) -> None:
        self.requested = True
        if self._raise:
            self._raise = False  # once: the code that handles it may wait again
            raise StopRequested(signal.Signals(signum).name)

    @contextlib.contextmanager
    def interrupting(self):
        """Within the block, the signal raises StopRequested (at once if it came already)."""
        if self.requested:
            raise StopRequested("stop requested")
        self._raise = True
        try:
            yield self
        finally:
            self._raise = False

    def __enter__(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.requested:
            # the process is shutting down: a signal that follows the first (a parent's death
            # can bring several) must not kill it half way through closing its log or session
            return
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def freeze_heap() -> None:
    """Move every object alive now out of the garbage collector's view (``gc.freeze``): a
    process calls it once its start-up objects (modules, the planner's roadmap) are built, so
    the collector's full passes during the run do not walk them again and again (each such
    pass over a planner's graph stalled a ground station's control loop for tens of ms)."""
    gc.collect()
    gc.freeze()


def process_age_s() -> float:
    """Wall seconds since this process started (Linux /proc; nan elsewhere): how long a
    process took to be ready."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        uptime_s = float(Path("/proc/uptime").read_text().split()[0])
        return uptime_s - int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return math.nan
