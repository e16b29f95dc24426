"""A UDP MAVLink link takes only its peers' datagrams (real sockets on loopback)."""

from __future__ import annotations

import socket
import time

import pytest

from vehicles.mavlink import Codec, MavlinkEndpoint, mavlink

pytestmark = pytest.mark.integration

DEADLINE_S = 30.0


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _heartbeat() -> bytes:
    return Codec(9, 1).encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))


def _until(endpoint: MavlinkEndpoint, done) -> list:
    got = []
    deadline = time.monotonic() + DEADLINE_S
    while not done(got):
        assert time.monotonic() < deadline
        if endpoint.readable(0.05):
            got += endpoint.poll()
    return got


def test_an_udpout_link_takes_its_destinations_datagrams_only():
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    with peer, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger, \
            MavlinkEndpoint(f"udpout:127.0.0.1:{peer.getsockname()[1]}", 1, 1) as link:
        assert link.send(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3))
        _, where = peer.recvfrom(4096)  # the link's own port
        stranger.sendto(_heartbeat(), where)
        peer.sendto(_heartbeat(), where)
        got = _until(link, lambda got: got)
        assert [m.get_srcSystem() for m in got] == [9] and link.peers.foreign == 1
        assert link.bad_data == 0


def test_an_udpin_link_takes_a_new_sender_only_with_a_valid_frame():
    port = _port()
    with MavlinkEndpoint(f"udpin:127.0.0.1:{port}", 1, 1) as link, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as junk, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        bad = bytearray(_heartbeat())
        bad[-1] ^= 1
        vehicle.sendto(bytes(bad), ("127.0.0.1", port))  # before it has a peer: taken, bad
        vehicle.sendto(_heartbeat(), ("127.0.0.1", port))  # a valid frame: a peer
        got = _until(link, lambda got: got)
        assert [m.get_srcSystem() for m in got] == [9] and link.bad_data == 1
        junk.sendto(b"\xfd\x09 not a frame", ("127.0.0.1", port))  # now: foreign, dropped
        vehicle.sendto(bytes(bad), ("127.0.0.1", port))  # a peer's bad datagram: counted bad
        other.sendto(_heartbeat(), ("127.0.0.1", port))  # another with a valid frame: a peer
        got = _until(link, lambda got: got)
        assert [m.get_srcSystem() for m in got] == [9] and link.bad_data == 2
        assert link.peers.foreign == 1 and len(link.peers.peers) == 2
