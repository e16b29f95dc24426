"""``coopnav linkproxy`` as a process between two real UDP sockets on loopback (wall clock)."""

from __future__ import annotations

import select
import socket
import subprocess
import sys
import time

import pytest

from sitl.run.launcher import coopnav_argv, free_port, wait_for
from sitl.link.faults import LinkFaults, directions

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

DEADLINE_WALL_S = 60.0


def _socket(port: int = 0) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    return s


def _receive(sock: socket.socket, until) -> list[tuple[bytes, tuple[str, int]]]:
    """(datagram, sender) on ``sock`` until ``until(datagrams)`` or the deadline."""
    got: list[tuple[bytes, tuple[str, int]]] = []
    deadline = time.monotonic() + DEADLINE_WALL_S
    while not until([d for d, _ in got]) and time.monotonic() < deadline:
        if select.select([sock], [], [], 0.05)[0]:
            got.append(sock.recvfrom(65535))
    return got


@pytest.fixture
def link(processes):
    """``start(*fault options)``: a linkproxy listening for ``sender`` and sending to
    ``receiver``, once its log says it has opened both sides."""
    listen = ("127.0.0.1", free_port())
    to_port = free_port()
    sender, receiver = _socket(), _socket(to_port)

    def start(*options: str) -> None:
        proc = processes.start("linkproxy", coopnav_argv(
            "linkproxy", "--listen", f"udpin:127.0.0.1:{listen[1]}", "--to",
            f"udpout:127.0.0.1:{to_port}", *options))
        assert wait_for(lambda: "linkproxy udpin" in proc.log_path.read_text() or
                        not proc.alive(), DEADLINE_WALL_S) and proc.alive()
    try:
        yield sender, receiver, listen, start
    finally:
        sender.close()
        receiver.close()


def test_it_passes_datagrams_both_ways_in_order(link):
    sender, receiver, listen, start = link
    start()
    sent = [f"datagram {i}".encode() for i in range(100)]
    for data in sent:
        sender.sendto(data, listen)
    got = _receive(receiver, lambda got: len(got) >= len(sent))
    assert [d for d, _ in got] == sent
    receiver.sendto(b"answer", got[0][1])  # back to the proxy, which knows the sender
    assert [d for d, _ in _receive(sender, lambda got: b"answer" in got)] == [b"answer"]


def test_its_losses_are_the_ones_its_seed_draws(link):
    sender, receiver, listen, start = link
    start("--loss", "0.5", "--seed", "3")
    core, _ = directions(LinkFaults(loss=0.5), 3)  # the same faults and seed, in process
    sent = [f"datagram {i}".encode() for i in range(200)]
    for data in sent:
        core.receive(data, 0.0)
    expected = core.release(1.0)
    while True:  # an end marker, sent again until the core says one passes
        core.receive(b"end", 0.0)
        sent.append(b"end")
        if core.release(1.0):
            break
    for data in sent:
        sender.sendto(data, listen)
    got = [d for d, _ in _receive(receiver, lambda got: b"end" in got)]
    assert got == expected + [b"end"] and 60 < len(expected) < 140


def test_a_side_that_is_not_udp_is_one_clear_line():
    out = subprocess.run([sys.executable, "-m", "sitl", "linkproxy", "--listen", "tcp:x:1",
                          "--to", "udpout:127.0.0.1:9"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "coopnav: error: linkproxy: 'tcp:x:1' is not a UDP connection string: expected "
        "udpin:HOST:PORT, udp:HOST:PORT or udpout:HOST:PORT"]
