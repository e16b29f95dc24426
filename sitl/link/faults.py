"""What a faulty link does to each datagram: loss, duplication, reordering, delay, corruption.

The pure core of ``coopnav linkproxy`` (:mod:`sitl.link.proxy`): no socket and no clock.
:func:`fates` decides, with the variates :func:`draws` gives each datagram of a seeded link,
what becomes of one datagram that reached the link at ``t_s``; :class:`DelayLine` holds what is on its way and hands out what is due.
The proxy runs them on the lockstep clock of a run (simulated seconds: a run with faults is as
reproducible as one without) or on the wall clock (a tool between any ground station and any
vehicle). Each direction of a link has its own variates and its own line.

The faults, each drawn independently for every datagram (probabilities in [0, 1]):

* ``loss``: the datagram is dropped.
* ``dup``: it arrives twice (the copy right behind the original).
* ``reorder``: it is held back by REORDER_HOLD_S more than the others, so that what follows
  overtakes it.
* ``delay_s``: every datagram takes that long (a fixed latency).
* ``corrupt``: one bit past the MAVLink header is flipped, so the frame fails its CRC (or its
  signature) at the receiver: one bad datagram, counted there.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

#: seconds a reordered datagram is held back beyond the link's delay
REORDER_HOLD_S = 0.25
#: bytes of a MAVLink 2 header (magic, length, flags, sequence, ids, message id): a flipped bit
#: past it breaks the frame's CRC without changing how long the frame is
MAVLINK2_HEADER_LEN = 10


class LinkFaultsError(ValueError):
    """A fault setting out of its range (the message names it)."""


@dataclass(frozen=True)
class LinkFaults:
    """The faults of one direction of a link (module documentation)."""

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_s: float = 0.0
    corrupt: float = 0.0

    def __post_init__(self) -> None:
        for name in ("loss", "dup", "reorder", "corrupt"):
            p = getattr(self, name)
            if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
                raise LinkFaultsError(f"{name} must be a probability in [0, 1], not {p!r}")
        d = self.delay_s
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) \
                or d < 0:
            raise LinkFaultsError(f"delay must be a finite number of seconds >= 0, not {d!r}")

    @property
    def any(self) -> bool:
        """Whether the link does anything to its datagrams."""
        return bool(self.loss or self.dup or self.reorder or self.delay_s or self.corrupt)

    def describe(self) -> str:
        parts = [f"{name} {getattr(self, name):g}" for name in ("loss", "dup", "reorder",
                                                                 "corrupt") if getattr(self, name)]
        if self.delay_s:
            parts.append(f"delay {self.delay_s * 1000:g} ms")
        return ", ".join(parts) or "no faults"


@dataclass
class FaultCounts:
    """What one direction of a link did: datagrams in, out, and by fault."""

    received: int = 0
    forwarded: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    corrupted: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def corrupted(data: bytes, where: float, bit: float) -> bytes:
    """``data`` with one bit flipped past the MAVLink 2 header (anywhere in a datagram no longer
    than a header): the byte at fraction ``where`` in [0, 1) of that span, bit ``8 * bit``."""
    if not data:
        return data
    start = MAVLINK2_HEADER_LEN if len(data) > MAVLINK2_HEADER_LEN else 0
    out = bytearray(data)
    i = start + min(int(where * (len(out) - start)), len(out) - start - 1)
    out[i] ^= 1 << min(int(bit * 8), 7)
    return bytes(out)


@dataclass(frozen=True, order=True)
class Delivery:
    """A datagram on its way: due at ``due_s``, ``seq`` keeping the order of equal times."""

    due_s: float
    seq: int
    data: bytes = field(compare=False)


def draws(seed: int, direction: int, index: int) -> np.ndarray:
    """The six uniform variates in [0, 1) that decide the fate of datagram ``index`` (0, 1, ...)
    of a ``direction`` (0 or 1) of a link seeded ``seed``: drawn from a generator seeded with
    all three (numpy's SeedSequence hashes them), so that no datagram's fate is tied to
    another's, however regular the traffic (the fates of a stream drawn one after another
    from one generator showed runs far longer than chance on periodic traffic). Shape (6,)."""
    return np.random.default_rng((seed, direction, index)).random(6)


def fates(data: bytes, t_s: float, faults: LinkFaults, u: np.ndarray,
          counts: FaultCounts) -> list[tuple[float, bytes]]:
    """What becomes of ``data``, received at ``t_s``, with the variates ``u`` of
    :func:`draws` (shape (6,)): the (due time, bytes) of each copy that comes out of the link
    (none when it is lost)."""
    lose, dup, reorder, corrupt, where, bit = u
    counts.received += 1
    if lose < faults.loss:
        counts.lost += 1
        return []
    due_s = t_s + faults.delay_s
    if reorder < faults.reorder:
        counts.reordered += 1
        due_s += REORDER_HOLD_S
    if corrupt < faults.corrupt:
        counts.corrupted += 1
        data = corrupted(data, where, bit)
    out = [(due_s, data)]
    if dup < faults.dup:
        counts.duplicated += 1
        out.append((due_s, data))
    return out


class DelayLine:
    """The datagrams of one direction on their way, handed out in due order (first in, first
    out among equal times)."""

    def __init__(self) -> None:
        self._heap: list[Delivery] = []
        self._seq = 0

    def __len__(self) -> int:
        return len(self._heap)

    def put(self, due_s: float, data: bytes) -> None:
        heapq.heappush(self._heap, Delivery(due_s, self._seq, data))
        self._seq += 1

    def next_due_s(self) -> float:
        """When the next datagram is due (math.inf when none is on its way)."""
        return self._heap[0].due_s if self._heap else math.inf

    def due(self, t_s: float) -> list[bytes]:
        """Every datagram due by ``t_s``, in order, taken off the line."""
        out = []
        while self._heap and self._heap[0].due_s <= t_s + 1e-9:
            out.append(heapq.heappop(self._heap).data)
        return out


@dataclass
class FaultyDirection:
    """One direction (0 or 1) of a link seeded ``seed``: its faults, counts and delay line."""

    faults: LinkFaults
    seed: int
    direction: int
    counts: FaultCounts = field(default_factory=FaultCounts)
    line: DelayLine = field(default_factory=DelayLine)

    def receive(self, data: bytes, t_s: float) -> None:
        """A datagram came into the link at ``t_s``."""
        u = draws(self.seed, self.direction, self.counts.received)
        for due_s, copy in fates(data, t_s, self.faults, u, self.counts):
            self.line.put(due_s, copy)

    def release(self, t_s: float) -> list[bytes]:
        """What leaves the link by ``t_s`` (counted as forwarded)."""
        out = self.line.due(t_s)
        self.counts.forwarded += len(out)
        return out


def directions(faults: LinkFaults, seed: int) -> tuple[FaultyDirection, FaultyDirection]:
    """The two directions of a link with the same faults, seeded ``seed``: (from the
    listening side to the other, and back)."""
    return FaultyDirection(faults, seed, 0), FaultyDirection(faults, seed, 1)
