"""``coopnav linkproxy``: a MAVLink datagram proxy with faults, between any ground station and any
vehicle.

    coopnav linkproxy --listen udpin:127.0.0.1:14560 --to udpout:127.0.0.1:14550 \\
                      [--loss P] [--dup P] [--reorder P] [--delay MS] [--corrupt P] [--seed N]

Datagrams that arrive on the ``--listen`` side go out of the ``--to`` side and back, each
through :mod:`sitl.link.faults` with its own seeded generator. A side is a pymavlink
UDP connection string: ``udpin:HOST:PORT`` (or ``udp:``) binds there and answers whoever sent
last, as pymavlink does; ``udpout:HOST:PORT`` sends there from a port of its own and takes the
answers. The proxy does not parse MAVLink: signed frames pass untouched (a duplicated one is a
replay the receiver's signing refuses).

On the wall clock (the default) a datagram is held for its delay in wall seconds. On the
lockstep clock of ``coopnav run`` (``--clock lockstep``, a participant named ``--name``) it is a
participant like any other: each round it takes exactly the datagrams each side counted as sent
on its stream (``--streams UP,DOWN``: what the ``--listen`` side sends, what the ``--to`` side
sends), passes them through the faults at the round's start, and counts what it forwards as the
streams ``UP/proxied`` and ``DOWN/proxied``, which the receivers read instead
(:func:`fusion.clock.protocol.mavlink_stream`). So a run with faults is reproducible, and a
proxied link carries one round (a quantum) more latency than a direct one.
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import time
from dataclasses import dataclass
from typing import Callable

from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.clock.protocol import proxied_stream
from fusion.clock.participant import LockstepClock
from vehicles.clock import round_start_s
from vehicles.signals import StopFlag
from sitl.link.faults import FaultyDirection, LinkFaults, directions

log = logging.getLogger(__name__)

#: the largest datagram read (a MAVLink 2 frame is at most 280 bytes)
MAX_DATAGRAM = 65535
#: wall seconds between checks of a stop while waiting
POLL_WALL_S = 0.05


class LinkProxyError(Exception):
    """A side that cannot be opened, or a connection string that is not a UDP one (one line)."""


@dataclass(frozen=True)
class Side:
    """One side of the proxy, from a pymavlink UDP connection string."""

    connection: str
    host: str
    port: int
    listens: bool

    @staticmethod
    def parse(connection: str) -> "Side":
        """``udpin:HOST:PORT``, ``udp:HOST:PORT`` (listen there) or ``udpout:HOST:PORT`` (send
        there).

        Raises:
            LinkProxyError: anything else, naming what was expected.
        """
        kind, _, rest = connection.partition(":")
        host, _, port = rest.rpartition(":")
        if kind not in ("udpin", "udp", "udpout") or not host or not port.isdigit() \
                or not 0 < int(port) < 65536:
            raise LinkProxyError(f"linkproxy: {connection!r} is not a UDP connection string: "
                                 "expected udpin:HOST:PORT, udp:HOST:PORT or udpout:HOST:PORT")
        return Side(connection, host, int(port), kind != "udpout")


class Port:
    """The socket of a :class:`Side`: what it received, what it sent (``sent`` counts the
    datagrams that went out)."""

    def __init__(self, side: Side) -> None:
        self.side = side
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if side.listens:
                self.sock.bind((side.host, side.port))
                self.peer: tuple[str, int] | None = None
            else:
                self.sock.bind(("127.0.0.1" if side.host.startswith("127.") else "0.0.0.0", 0))
                self.peer = (side.host, side.port)
        except OSError as exc:
            self.sock.close()
            raise LinkProxyError(f"linkproxy: cannot open {side.connection}: {exc}") from None
        self.sock.setblocking(False)
        self.sent = 0
        self.received = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def drain(self) -> list[bytes]:
        """Every datagram waiting, without blocking (a listening side answers the last sender)."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # an ICMP "port unreachable" of an earlier send: nobody there yet
                continue
            if self.side.listens:
                self.peer = addr
            self.received += 1
            out.append(data)

    def take(self, total: int, inbox: list[bytes], stop: Callable[[], bool]) -> list[bytes] | None:
        """The datagrams that make ``total`` received in all, from ``inbox`` (what was read
        before, kept in order) and the socket, waiting for them; None if ``stop()`` first."""
        while self.received < total:
            if stop():
                return None
            ready, _, _ = select.select([self.sock], [], [], POLL_WALL_S)
            if ready:
                inbox.extend(self.drain())
        n = len(inbox) - (self.received - total)
        out, inbox[:] = inbox[:n], inbox[n:]
        return out

    def trim(self, total: int, inbox: list[bytes]) -> None:
        """Drop what has arrived beyond ``total`` datagrams in all (a peer process that ended:
        its last words, never counted), from ``inbox`` and the socket."""
        inbox.extend(self.drain())
        extra = min(self.received - total, len(inbox))
        if extra > 0:
            del inbox[len(inbox) - extra:]
            self.received -= extra

    def send(self, data: bytes) -> bool:
        """Send one datagram to the peer; False when there is none yet (a listening side before
        its first datagram) or the send failed."""
        if self.peer is None:
            return False
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        self.sock.close()


@dataclass(frozen=True)
class ProxyOptions:
    listen: str
    to: str
    faults: LinkFaults = LinkFaults()
    seed: int = 0
    #: on the lockstep clock of a run (needs ``bus``): the participant's name, and the streams
    #: the listening side and the other side send on
    lockstep: bool = False
    name: str = "linkproxy"
    streams: tuple[str, str] = ("", "")
    bus: BusConfig | None = None


class LinkProxy:
    """The two ports and the two faulty directions between them (a context manager)."""

    def __init__(self, opts: ProxyOptions) -> None:
        self.opts = opts
        a, b = Side.parse(opts.listen), Side.parse(opts.to)
        self.a = Port(a)
        try:
            self.b = Port(b)
        except LinkProxyError:
            self.a.close()
            raise
        #: a -> b, and b -> a
        self.ab, self.ba = directions(opts.faults, opts.seed)

    def pass_on(self, t_s: float) -> None:
        """Send what is due by ``t_s`` in each direction."""
        for direction, port in ((self.ab, self.b), (self.ba, self.a)):
            for data in direction.release(t_s):
                port.send(data)

    def run_wall(self, stop: Callable[[], bool]) -> None:
        """Forward until ``stop()``, delays in wall seconds."""
        wall0 = time.monotonic()
        while not stop():
            now_s = time.monotonic() - wall0
            wait_s = min(self.ab.line.next_due_s(), self.ba.line.next_due_s()) - now_s
            ready, _, _ = select.select([self.a, self.b], [], [],
                                        min(max(wait_s, 0.0), POLL_WALL_S))
            now_s = time.monotonic() - wall0
            for port, direction in ((self.a, self.ab), (self.b, self.ba)):
                if port in ready:
                    for data in port.drain():
                        direction.receive(data, now_s)
            self.pass_on(now_s)

    def run_lockstep(self, clock: LockstepClock, stop: Callable[[], bool]) -> None:
        """Forward a round at a time on the run's clock (module documentation)."""
        up, down = self.opts.streams
        inbox_a: list[bytes] = []
        inbox_b: list[bytes] = []
        clock.on_trim = lambda totals: [port.trim(totals[stream], inbox)
                                        for port, inbox, stream in ((self.a, inbox_a, up),
                                                                    (self.b, inbox_b, down))
                                        if stream in totals]
        clock.ready()
        while not stop():
            before = clock.now_s
            t_s = clock.advance(stop)
            if t_s is None:
                return
            start_s = round_start_s(True, before, t_s) or 0.0
            for port, inbox, stream, direction in ((self.a, inbox_a, up, self.ab),
                                                   (self.b, inbox_b, down, self.ba)):
                got = port.take(clock.expected(stream), inbox, stop)
                if got is None:
                    return
                for data in got:
                    direction.receive(data, start_s)
            self.pass_on(t_s)
            clock.done(t_s, {proxied_stream(up): self.b.sent, proxied_stream(down): self.a.sent})

    def report(self) -> str:
        """What each direction did, one line."""
        def side(d: FaultyDirection) -> str:
            c = d.counts
            return (f"{c.received} in, {c.forwarded} out, {c.lost} lost, {c.duplicated} "
                    f"duplicated, {c.reordered} reordered, {c.corrupted} corrupted")
        return (f"{self.opts.listen} -> {self.opts.to}: {side(self.ab)}; back: {side(self.ba)}")

    def close(self) -> None:
        self.a.close()
        self.b.close()

    def __enter__(self) -> "LinkProxy":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_linkproxy(opts: ProxyOptions) -> int:
    """Run the proxy until SIGINT/SIGTERM; returns the exit status."""
    with contextlib.ExitStack() as stack:
        proxy = stack.enter_context(LinkProxy(opts))
        stop = stack.enter_context(StopFlag())
        log.info("linkproxy %s <-> %s: %s, seed %d%s", opts.listen, opts.to,
                 opts.faults.describe(), opts.seed, ", lockstep" if opts.lockstep else "")
        try:
            if opts.lockstep:
                if opts.bus is None:
                    raise LinkProxyError("linkproxy: the lockstep clock needs a zenoh endpoint")
                bus = stack.enter_context(Bus(opts.bus))
                clock = stack.enter_context(LockstepClock(bus, opts.name))
                proxy.run_lockstep(clock, lambda: stop.requested)
            else:
                proxy.run_wall(lambda: stop.requested)
        finally:
            log.info("linkproxy: %s", proxy.report())
    return 0
