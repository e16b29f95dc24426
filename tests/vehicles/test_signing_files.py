"""MAVLink 2 signing keys in owner-only files, and what a signing MavlinkEndpoint refuses.

The endpoint tests use real UDP sockets on loopback: a receiving endpoint signing with key A, and
senders signing with A, with another key, or not at all. A replay is the exact bytes of a signed
datagram captured on its way (a plain UDP socket between sender and receiver), sent twice.
Every wait is for a datagram to be handled, with a generous deadline.
"""

from __future__ import annotations

import argparse
import os
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from vehicles.cliargs import signing_arguments, signing_key_file
from vehicles.mavlink import Codec, MavlinkEndpoint, mavlink
from vehicles.secretfiles import (SecretFileError, read_signing_key_file,
                                  write_signing_key_file)

pytestmark = pytest.mark.timeout(60)

DEADLINE_S = 20.0
KEY_A = bytes(range(32))
KEY_B = bytes(range(100, 132))


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def heartbeat() -> mavlink.MAVLink_message:
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                             0, 0, mavlink.MAV_STATE_ACTIVE, 3)


def _key_file(path: Path, text: str, mode: int) -> Path:
    fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, mode)
    os.write(fd, text.encode())
    os.close(fd)
    os.chmod(path, mode)
    return path


# --------------------------------------------------------------------------- key files


def test_key_file_is_created_owner_only_and_read_back(tmp_path):
    path = tmp_path / "mavlink.key"
    key = write_signing_key_file(path)
    assert len(key) == 32
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert path.read_text() == key.hex() + "\n"
    assert read_signing_key_file(path) == key
    assert write_signing_key_file(tmp_path / "other.key") != key  # random each time
    with pytest.raises(SecretFileError, match="already exists"):
        write_signing_key_file(path)
    assert read_signing_key_file(path) == key


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o602])
def test_key_file_open_to_group_or_others_is_refused(tmp_path, mode):
    path = _key_file(tmp_path / "open.key", KEY_A.hex(), mode)
    with pytest.raises(SecretFileError) as info:
        read_signing_key_file(path)
    message = str(info.value)
    assert str(path) in message and f"{mode:04o}" in message and "owner-only" in message
    assert "\n" not in message and KEY_A.hex() not in message


@pytest.mark.parametrize("text, reason", [
    ("ab" * 31, "got 62 characters"),
    ("ab" * 33, "got 66 characters"),
    ("zz" * 32, "not hex digits"),
    ("", "got 0 characters"),
    (" ".join(["ab"] * 32), "got 95 characters"),
])
def test_key_file_that_is_not_64_hex_digits_is_refused(tmp_path, text, reason):
    path = _key_file(tmp_path / "bad.key", text + "\n", 0o600)
    with pytest.raises(SecretFileError, match=reason) as info:
        read_signing_key_file(path)
    assert str(path) in str(info.value) and "64 hex digits" in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_or_odd_key_file_is_refused(tmp_path):
    with pytest.raises(SecretFileError, match="No such file"):
        read_signing_key_file(tmp_path / "absent.key")
    with pytest.raises(SecretFileError, match="not a regular file"):
        read_signing_key_file(tmp_path)


# --------------------------------------------------------------------------- command line


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="coopnav sitl")
    signing_arguments(p)
    return p


def test_signing_key_file_option_gives_the_key(tmp_path):
    path = tmp_path / "mavlink.key"
    key = write_signing_key_file(path)
    assert _parser().parse_args(["--signing-key-file", str(path)]).signing_key == key
    assert _parser().parse_args(["--signing-key", KEY_A.hex()]).signing_key == KEY_A
    assert _parser().parse_args([]).signing_key is None
    assert signing_key_file(str(path)) == key


def test_signing_key_options_are_exclusive_and_errors_are_one_line(tmp_path, capsys):
    path = tmp_path / "mavlink.key"
    write_signing_key_file(path)
    with pytest.raises(SystemExit):
        _parser().parse_args(["--signing-key", KEY_A.hex(), "--signing-key-file", str(path)])
    assert "not allowed with argument" in capsys.readouterr().err
    os.chmod(path, 0o644)
    with pytest.raises(SystemExit):
        _parser().parse_args(["--signing-key-file", str(path)])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("coopnav sitl: error: argument --signing-key-file: ")
    assert str(path) in err and "0644" in err
    with pytest.raises(SystemExit):
        _parser().parse_args(["--signing-key", "abc"])
    assert "expected 64 hex digits" in capsys.readouterr().err


def test_signing_key_help_warns_that_a_command_line_is_visible():
    text = _parser().format_help()
    assert "/proc" in text and "--signing-key-file" in text


# --------------------------------------------------------------------------- a signing endpoint


class Receiver:
    """A MavlinkEndpoint on a free loopback UDP port, signing with KEY_A, and what it took."""

    def __init__(self) -> None:
        self.port = free_udp_port()
        self.endpoint = MavlinkEndpoint(f"udpin:127.0.0.1:{self.port}", 1, 1, signing_key=KEY_A)
        self.messages: list[mavlink.MAVLink_message] = []

    def handled(self) -> int:
        """Datagrams handled so far: messages taken, bad datagrams counted, and datagrams of
        senders that are not its peers dropped."""
        return len(self.messages) + self.endpoint.bad_data + self.endpoint.peers.foreign

    def wait_handled(self, n: int) -> None:
        """Poll until ``n`` datagrams have been handled in all."""
        deadline = time.monotonic() + DEADLINE_S
        while self.handled() < n:
            assert time.monotonic() < deadline, f"handled {self.handled()} of {n} datagrams"
            if self.endpoint.readable(0.05):
                self.messages.extend(self.endpoint.poll())

    def close(self) -> None:
        self.endpoint.close()


@pytest.fixture
def opened() -> Iterator[Callable]:
    """``opened(x)`` returns x, closed at teardown (endpoints, receivers, sockets)."""
    things: list = []

    def keep(thing):
        things.append(thing)
        return thing

    try:
        yield keep
    finally:
        for thing in reversed(things):
            thing.close()


class Tap:
    """A socket between a signing sender and ``rx``: what the sender sends it passes on, and
    it can put any bytes of its own on the same path (it is the receiver's peer)."""

    def __init__(self, rx: Receiver) -> None:
        self.rx = rx
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(DEADLINE_S)
        self.sender = MavlinkEndpoint(f"udpout:127.0.0.1:{self.sock.getsockname()[1]}", 255,
                                      190, signing_key=KEY_A)

    def relay(self) -> bytes:
        """One message of the sender's, passed on to the receiver; its bytes."""
        assert self.sender.send(heartbeat())
        data, _ = self.sock.recvfrom(4096)
        self.put(data)
        return data

    def put(self, data: bytes) -> None:
        self.sock.sendto(data, ("127.0.0.1", self.rx.port))

    def close(self) -> None:
        self.sender.close()
        self.sock.close()


@pytest.mark.integration
def test_signing_endpoint_accepts_its_key_and_refuses_the_rest(opened):
    rx = opened(Receiver())
    tap = opened(Tap(rx))
    tap.relay()
    rx.wait_handled(1)
    assert [m.get_type() for m in rx.messages] == ["HEARTBEAT"]
    assert rx.messages[0].get_srcSystem() == 255
    assert rx.endpoint.signature_rejects == 0 and rx.endpoint.bad_data == 0

    unsigned = Codec(254, 190)
    tap.put(unsigned.encode(heartbeat()))  # from its peer: refused by signing
    rx.wait_handled(2)
    assert rx.endpoint.signature_rejects == 1 and rx.endpoint.bad_data == 1

    other_key = mavlink.MAVLink(None, srcSystem=253, srcComponent=190)
    other_key.signing.secret_key, other_key.signing.sign_outgoing = KEY_B, True
    tap.put(bytes(heartbeat().pack(other_key)))
    rx.wait_handled(3)
    assert rx.endpoint.signature_rejects == 2 and rx.endpoint.bad_data == 2
    assert rx.endpoint.bad_reasons == {"Invalid signature": 2}

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:  # not a peer: dropped
        stranger.sendto(unsigned.encode(heartbeat()), ("127.0.0.1", rx.port))
        rx.wait_handled(4)
    assert rx.endpoint.peers.foreign == 1 and rx.endpoint.signature_rejects == 2
    assert len(rx.messages) == 1  # only the message signed with its key

    tap.relay()  # the signed sender still gets through
    rx.wait_handled(5)
    assert len(rx.messages) == 2


@pytest.mark.integration
def test_a_replayed_datagram_is_refused(opened):
    rx = opened(Receiver())
    tap = opened(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
    tap.bind(("127.0.0.1", 0))
    tap.settimeout(DEADLINE_S)
    sender = opened(MavlinkEndpoint(f"udpout:127.0.0.1:{tap.getsockname()[1]}", 255, 190,
                                    signing_key=KEY_A))
    assert sender.send(heartbeat())
    captured, _ = tap.recvfrom(4096)
    assert captured[2] & mavlink.MAVLINK_IFLAG_SIGNED
    tap.sendto(captured, ("127.0.0.1", rx.port))  # passed on once: accepted
    rx.wait_handled(1)
    assert len(rx.messages) == 1 and rx.endpoint.signature_rejects == 0
    tap.sendto(captured, ("127.0.0.1", rx.port))  # the very same bytes again: refused
    rx.wait_handled(2)
    assert len(rx.messages) == 1
    assert rx.endpoint.signature_rejects == 1 and rx.endpoint.bad_data == 1
    assert sender.send(heartbeat())  # a fresh message of the same stream is accepted
    fresh, _ = tap.recvfrom(4096)
    tap.sendto(fresh, ("127.0.0.1", rx.port))
    rx.wait_handled(3)
    assert len(rx.messages) == 2


@pytest.mark.integration
def test_a_forged_future_timestamp_does_not_silence_the_stream(opened):
    # pymavlink alone stores a frame's timestamp before checking its signature: a forged frame
    # far in the future would make every later authentic frame of its stream "old"
    rx = opened(Receiver())
    tap = opened(Tap(rx))
    tap.relay()
    rx.wait_handled(1)
    sender = tap.sender
    forger = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    forger.signing.secret_key = KEY_B
    forger.signing.sign_outgoing = True
    forger.signing.link_id = sender.conn.mav.signing.link_id  # the sender's very stream
    forger.signing.timestamp = sender.conn.mav.signing.timestamp + 10**12
    tap.put(bytes(heartbeat().pack(forger)))  # on the sender's path
    rx.wait_handled(2)
    assert rx.endpoint.signature_rejects == 1
    tap.relay()
    rx.wait_handled(3)
    assert len(rx.messages) == 2 and rx.endpoint.signature_rejects == 1
