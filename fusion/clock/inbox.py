"""The receiving side of a lockstep participant (:class:`fusion.clock.participant.LockstepClock`).

An :class:`Inbox` holds the clock's subscriptions, queues what zenoh's threads deliver on them
and, from the grants' cumulative totals (:mod:`fusion.clock.protocol`), says when every subscribed
stream has delivered its total and which messages are then due, in dispatch order: sorted by
key, first-in first-out within a key, each message to every subscription matching its key in the
order they were subscribed. The clock calls the handlers; the inbox only stores them.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import zenoh

from fusion.bus.session import Bus
from fusion.clock.protocol import ClockError, is_clock_key

__all__ = ["Due", "Handler", "Inbox", "Subscription"]

Handler = Callable[..., None]
"""``handler(key, obj)``: a message received on ``key``, called on the ``advance`` thread (for a
subscription ``with_bytes``, ``handler(key, obj, data)`` with the payload's bytes as well)."""


@dataclass
class Subscription:
    """A clock subscription: its index (in the order subscribed), key expression (as given and
    parsed) and handler."""

    index: int
    key_expr: str
    handler: Handler
    zkey: zenoh.KeyExpr
    with_bytes: bool = False


Due = tuple[Subscription, str, tuple[dict[str, Any], bytes | None]]
"""A message to dispatch: its subscription, its key and its (payload, bytes)."""


class Inbox:
    """The receiving side of a :class:`fusion.clock.participant.LockstepClock`: its subscriptions, the
    messages received on them and not yet dispatched (those beyond the totals wait for a later
    round), and the grants' cumulative totals that say which messages are due.

    It subscribes on the clock's ``bus`` (for the participant ``name``) and shares the clock's
    condition ``cond``: :meth:`subscribe` and the receivers take it (a receiver, on zenoh's
    threads, notifies it when a message arrives on a stream still short of its total); every
    other method is called with it held.
    """

    def __init__(self, bus: Bus, name: str, cond: threading.Condition) -> None:
        self._bus = bus
        self._name = name
        self._cond = cond
        self._subs: list[Subscription] = []
        # per (subscription index, key): messages received not yet dispatched, received count,
        # dispatched count
        self._queues: dict[tuple[int, str], deque[tuple[dict[str, Any], bytes | None]]] = {}
        self._received: dict[tuple[int, str], int] = {}
        self._dispatched: dict[tuple[int, str], int] = {}
        self._matches: dict[str, tuple[int, ...]] = {}  # key -> subscriptions intersecting it
        self.totals: dict[str, int] = {}  # cumulative, from the grants
        self._pending: set[str] = set()  # subscribed keys whose total is beyond the dispatched
        self._frozen = False  # the subscriptions were told the master: no more
        self.closed = False
        """Set when the clock is closed: later messages are ignored."""

    def subscribe(self, key_expr: str, handler: Handler, with_bytes: bool = False) -> None:
        """:meth:`fusion.clock.participant.LockstepClock.subscribe` (``cond`` not held).

        Raises:
            ClockError: after :meth:`freeze` or on an invalid key expression.
            BusError: the bus cannot subscribe.
        """
        try:
            zkey = zenoh.KeyExpr(key_expr)
        except zenoh.ZError as exc:
            raise ClockError(f"invalid key expression {key_expr!r}: {exc}") from exc
        with self._cond:
            if self._frozen:
                raise ClockError(f"{self._name}: subscribe {key_expr!r} after ready()")
            sub = Subscription(len(self._subs), key_expr, handler, zkey, with_bytes)
            self._subs.append(sub)
            self._matches.clear()
        self._bus.subscribe(key_expr, self._receiver(sub.index), with_bytes=with_bytes)

    def freeze(self) -> list[str]:
        """Take no more subscriptions (the participant says ready with them); the subscribed key
        expressions, in the order they were subscribed."""
        self._frozen = True
        return [s.key_expr for s in self._subs]

    def _receiver(self, index: int) -> Callable[..., None]:
        def on_message(key: str, obj: dict[str, Any], data: bytes | None = None
                       ) -> None:  # a zenoh thread
            if is_clock_key(key):
                return
            slot = (index, key)
            with self._cond:
                if self.closed:
                    return
                queue = self._queues.get(slot)
                if queue is None:
                    queue = self._queues[slot] = deque()
                queue.append((obj, data))
                self._received[slot] = self._received.get(slot, 0) + 1
                if key in self._pending:
                    self._cond.notify_all()

        return on_message

    def _matching(self, key: str) -> tuple[int, ...]:
        """Indexes of the subscriptions whose key expression intersects ``key`` (cached)."""
        found = self._matches.get(key)
        if found is None:
            try:
                zkey = zenoh.KeyExpr(key)
            except zenoh.ZError:
                found = ()  # a stream name that is no key expression: never subscribed
            else:
                found = tuple(s.index for s in self._subs if s.zkey.intersects(zkey))
            self._matches[key] = found
        return found

    def add_totals(self, totals: Mapping[str, int]) -> None:
        """Merge a grant's totals into the cumulative ones (a per-stream maximum); a subscribed
        stream whose total grew becomes due."""
        for stream, total in totals.items():
            if total > self.totals.get(stream, 0):
                self.totals[stream] = total
                if self._matching(stream):
                    self._pending.add(stream)

    def rebase(self, totals: Mapping[str, int]) -> None:
        """A rejoining participant's start: what ``totals`` count was sent before it joined and
        is gone for it, and so is what it has received so far (the world held for its join,
        so every message sent before is in the totals: the ones it has are among them)."""
        for stream, total in totals.items():
            self.totals[stream] = max(self.totals.get(stream, 0), total)
            for index in self._matching(stream):
                slot = (index, stream)
                self._queues.pop(slot, None)
                self._dispatched[slot] = self._received[slot] = total
        self._pending.clear()

    def trim(self, totals: Mapping[str, int]) -> None:
        """Drop what was received of each stream beyond its total in ``totals`` (the last
        words of a process that ended, never to be counted)."""
        for stream, total in totals.items():
            for index in self._matching(stream):
                slot = (index, stream)
                extra = self._received.get(slot, 0) - max(total, self._dispatched.get(slot, 0))
                queue = self._queues.get(slot)
                for _ in range(min(extra, len(queue or ()))):
                    queue.pop()
                    self._received[slot] -= 1

    def all_received(self) -> bool:
        """Whether every subscription has received the totals of its streams."""
        for stream in self._pending:
            total = self.totals[stream]
            for index in self._matching(stream):
                if self._received.get((index, stream), 0) < total:
                    return False
        return True

    def take_due(self) -> list[Due]:
        """Pop the messages within the totals, in dispatch order."""
        batch: list[Due] = []
        for stream in sorted(self._pending):
            total = self.totals[stream]
            lanes = []
            for index in self._matching(stream):
                slot = (index, stream)
                count = total - self._dispatched.get(slot, 0)
                if count > 0:
                    lanes.append((self._subs[index], self._queues[slot], count))
                    self._dispatched[slot] = total
            for i in range(max((c for _, _, c in lanes), default=0)):
                for sub, queue, count in lanes:
                    if i < count:
                        batch.append((sub, stream, queue.popleft()))
        self._pending.clear()
        return batch

    def take_all(self) -> list[Due]:
        """Pop every message still queued, within the totals or not (sorted by key, FIFO within
        a key)."""
        batch = []
        for (index, key), queue in sorted(self._queues.items(), key=lambda kv: kv[0][1]):
            while queue:
                batch.append((self._subs[index], key, queue.popleft()))
            self._dispatched[(index, key)] = self._received.get((index, key), 0)
        return batch

    def waiting_for(self) -> dict[str, tuple[int, int]]:
        """Subscribed streams still short of the totals: key -> (received, total), the smallest
        receive count over the matching subscriptions."""
        short: dict[str, tuple[int, int]] = {}
        for stream in sorted(self._pending):
            total = self.totals[stream]
            got = min(self._received.get((i, stream), 0) for i in self._matching(stream))
            if got < total:
                short[stream] = (got, total)
        return short

    def queued(self) -> dict[str, int]:
        """Key -> messages received and not yet dispatched (all subscriptions)."""
        out: dict[str, int] = {}
        for (_, key), queue in self._queues.items():
            if queue:
                out[key] = out.get(key, 0) + len(queue)
        return out


def call_handler(handler: Handler, with_bytes: bool, key: str, obj: dict[str, Any],
          data: bytes | None) -> None:
    """Call a subscription's handler with the payload, and its bytes if it asked for them."""
    if with_bytes:
        handler(key, obj, data)
    else:
        handler(key, obj)


def handler_name(handler: Handler) -> str:
    """A handler's name for a log line."""
    return getattr(handler, "__qualname__", repr(handler))
