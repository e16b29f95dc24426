"""The pure core of the lockstep clock master (the protocol is in :mod:`fusion.clock.protocol`).

:class:`Barrier` holds the expected participants, who is ready, each one's latest done, the
cumulative per-stream totals and the last grant, and says when the next grant may go out. It
does no I/O, starts no thread and never reads a clock: wall times (seconds on one monotonic
clock, ``wall_*_s``) are passed in. :class:`ClockStats` is what it tells of a run.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from fusion.clock.protocol import T_EPS_S, ClockError, RoundWall, check_name
from vehicles.clock import QUANTUM_S, round_time_s

__all__ = ["Barrier", "ClockStats", "GrantDelta"]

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
    #: each participant's rounds and where their wall time went (from its dones; the master
    #: fills it in)
    rounds: dict[str, RoundWall] = field(default_factory=dict)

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
