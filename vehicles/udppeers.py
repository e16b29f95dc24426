"""Whose datagrams a UDP MAVLink link takes.

pymavlink takes a datagram from anyone on a UDP port: ``udpout`` from any sender, ``udpin``
from any sender, which it then also sends to. Anyone on the network can so put datagrams into
a link. Signing refuses their content, but on the lockstep clock of a run every datagram a link
takes is counted against what its peer said it sent, so one datagram from outside would set a
link's count off for the rest of the run. :class:`PeerFilter` takes, in place of pymavlink's
``recv``, only the datagrams of the link's peers: an ``udpout`` link's destination; on an
``udpin`` link each sender whose first datagram holds a valid MAVLink frame (its CRC, and with
signing its signature, checked), and, until it has a peer, any sender's (a peer's first
datagram may have been corrupted on its way: it is taken, as bad data). Every other datagram is
dropped and counted in :attr:`PeerFilter.foreign`.
"""

from __future__ import annotations

import errno
import socket
import time
from collections.abc import Callable

#: the largest datagram read
UDP_MAX_DATAGRAM = 65535


class PeerFilter:
    """The ``recv`` of a pymavlink ``mavudp`` connection ``conn`` that takes only its peers'
    datagrams; ``valid(data)`` says whether a new sender's datagram is a MAVLink peer's."""

    def __init__(self, conn, valid: Callable[[bytes], bool]) -> None:
        self.conn = conn
        self.valid = valid
        self.peers: set[tuple[str, int]] = set()
        if not conn.udp_server:
            host, port = conn.destination_addr
            self.peers.add((socket.gethostbyname(host), port))
        #: datagrams dropped: from a sender that is not a peer
        self.foreign = 0

    def recv(self, n: int | None = None) -> bytes:
        """The next datagram of a peer, or b"" when none is waiting."""
        conn = self.conn
        while True:
            try:
                data, addr = conn.port.recvfrom(UDP_MAX_DATAGRAM)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return b""
                raise
            if addr not in self.peers and conn.udp_server and self.valid(data):
                self.peers.add(addr)
            if addr not in self.peers and (self.peers or not conn.udp_server):
                self.foreign += 1
                continue
            if conn.udp_server:  # as pymavlink's: where its sends go
                conn.clients.add(addr)
                conn.clients_last_alive[addr] = time.time()
            return data
