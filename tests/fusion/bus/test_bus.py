"""fusion.bus: JSON over two real zenoh sessions in one process, on free loopback ports.

Deliveries are awaited by polling (never a fixed sleep). Before publishing, a test waits until
the publishing session sees a matching subscriber (zenoh's publisher matching status), so no
message is lost to a subscription that has not propagated yet.
"""

from __future__ import annotations

import json

import logging
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from fusion.bus.session import (Bus, PayloadError, decode_payload, encode_payload,
                                wait_for_subscriber)
from fusion.bus.config import BusConfig, BusError
from sitl.run.launcher import free_port

pytestmark = pytest.mark.timeout(30)

REPO = Path(__file__).resolve().parents[3]
OBSTACLES = "coopnav/*/obstacles"


# --------------------------------------------------------------------------- helpers


def wait_until(predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Poll ``predicate`` every 10 ms until it holds or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while True:
        if predicate():
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)


class Inbox:
    """A thread-safe bus callback that records ``(key, obj)`` and can be waited on."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._messages: list[tuple[str, dict[str, Any]]] = []

    def __call__(self, key: str, obj: dict[str, Any]) -> None:
        with self._cond:
            self._messages.append((key, obj))
            self._cond.notify_all()

    def wait_for(self, n: int, timeout_s: float = 5.0) -> list[tuple[str, dict[str, Any]]]:
        with self._cond:
            ok = self._cond.wait_for(lambda: len(self._messages) >= n, timeout_s)
            assert ok, f"received {len(self._messages)} of {n} messages: {self._messages}"
            return list(self._messages)


def wait_routed(bus: Bus, key: str, timeout_s: float = 20.0) -> None:
    """Wait until ``bus`` knows of a subscriber matching ``key``."""
    assert wait_for_subscriber(bus, key, timeout_s), \
        f"no subscriber matching {key} reached the publisher in {timeout_s} s"


@pytest.fixture
def pair() -> Iterator[tuple[Bus, Bus]]:
    """Two open peer buses: A listens on a free loopback port, B connects to it."""
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    a = Bus(BusConfig(mode="peer", listen=(endpoint,)))
    b = Bus(BusConfig(mode="peer", connect=(endpoint,), listen=("tcp/127.0.0.1:0",)))
    try:
        a.open()
        b.open()
        yield a, b
    finally:
        b.close()
        a.close()


# --------------------------------------------------------------------------- payloads


def test_encode_is_compact_json_with_numpy_values_converted():
    data = encode_payload({"t": np.float64(1.5), "n": np.int32(-3), "ok": np.bool_(True),
                           "xy": np.array([[1, 2], [3, 4]], dtype=np.int16),
                           "p": np.float32(0.25), "name": "é"})
    assert data == '{"t":1.5,"n":-3,"ok":true,"xy":[[1,2],[3,4]],"p":0.25,"name":"é"}'.encode()


@pytest.mark.parametrize("payload", [[1, 2], {"x": float("nan")}, {"x": np.array([np.inf])},
                                     {"x": object()}, {"x": np.complex128(1j)}])
def test_encode_rejects_what_json_cannot_hold(payload):
    with pytest.raises(PayloadError):
        encode_payload(payload)


@pytest.mark.parametrize("data, reason", [
    (b"\xff\xfe", "not UTF-8"),
    (b"not json", "invalid JSON"),
    (b"[1,2]", "JSON array is not an object"),
    (b'"text"', "JSON string is not an object"),
    (b"", "invalid JSON"),
])
def test_decode_rejects_with_a_short_reason(data, reason):
    with pytest.raises(PayloadError, match=reason):
        decode_payload(data)


# --------------------------------------------------------------------------- configuration


def test_config_keys_reach_zenoh():
    cfg = BusConfig(mode="client", connect=("tcp/127.0.0.1:17000",), listen=["tcp/127.0.0.1:0"],
                    multicast_scouting=False)
    assert cfg.listen == ("tcp/127.0.0.1:0",)  # a list is stored as a tuple
    z = cfg.to_zenoh()
    assert isinstance(z, zenoh.Config)
    assert z.get_json("mode") == '"client"'
    assert z.get_json("connect/endpoints") == '["tcp/127.0.0.1:17000"]'
    assert z.get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    assert z.get_json("scouting/multicast/enabled") == "false"
    assert BusConfig(multicast_scouting=True).to_zenoh().get_json(
        "scouting/multicast/enabled") == "true"


@pytest.mark.parametrize("kwargs", [
    {"connect": ("nonsense",)},
    {"listen": ("tcp/",)},
    {"connect": "tcp/127.0.0.1:17000"},  # a string, not a tuple of strings
    {"mode": "router"},
])
def test_invalid_config_raises_bus_error(kwargs):
    with pytest.raises(BusError) as info:
        BusConfig(**kwargs)
    assert "\n" not in str(info.value)


@pytest.mark.integration
@pytest.mark.parametrize("cfg, reason", [
    (BusConfig(listen=("foo/bar",)), "Unicast not supported for foo protocol"),
    (BusConfig(listen=("tcp/127.0.0.1",)), "invalid socket address"),
    (BusConfig(mode="client"), "No peer specified"),
])
def test_session_that_cannot_open_raises_bus_error(cfg, reason):
    bus = Bus(cfg)
    with pytest.raises(BusError, match=reason) as info:
        bus.open()
    assert "\n" not in str(info.value)
    assert not bus.is_open
    bus.close()


@pytest.mark.integration
def test_client_without_reachable_router_raises_bus_error():
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"  # nobody listens there
    with pytest.raises(BusError, match="Unable to connect"):
        Bus(BusConfig(mode="client", connect=(endpoint,))).open()


@pytest.mark.integration
def test_port_in_use_raises_bus_error():
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    with Bus(BusConfig(listen=(endpoint,))):
        with pytest.raises(BusError, match="Address already in use"):
            Bus(BusConfig(listen=(endpoint,))).open()


@pytest.mark.integration
def test_two_peers_without_listen_do_not_collide():
    # a peer without a listen endpoint takes an ephemeral port on loopback: nothing to share
    assert json.loads(BusConfig().to_zenoh().get_json("listen/endpoints")) == \
        ["tcp/127.0.0.1:0"]
    with Bus(BusConfig()) as first, Bus(BusConfig()) as second:
        assert first.is_open and second.is_open


# --------------------------------------------------------------------------- lifecycle


@pytest.mark.integration
def test_lifecycle_errors_and_idempotent_close():
    bus = Bus(BusConfig(listen=("tcp/127.0.0.1:0",)))
    with pytest.raises(BusError, match="not open"):
        bus.publish("coopnav/x", {"a": 1})
    try:
        assert bus.open() is bus
        bus.open()  # no-op on an open bus
        with pytest.raises(BusError, match="cannot subscribe"):
            bus.subscribe("coopnav//bad", Inbox())
        with pytest.raises(BusError, match="cannot publish"):
            bus.publish("coopnav/x/", {"a": 1})  # trailing slash: not a key expression
        with pytest.raises(PayloadError):
            bus.publish("coopnav/x", {"a": object()})
        bus.subscribe("coopnav/**", Inbox())
    finally:
        bus.close()
    bus.close()
    assert not bus.is_open
    with pytest.raises(BusError, match="closed"):
        bus.publish("coopnav/x", {"a": 1})
    with pytest.raises(BusError, match="closed"):
        bus.open()


# --------------------------------------------------------------------------- delivery


@pytest.mark.integration
def test_dict_published_by_a_arrives_at_b_with_numpy_converted(pair):
    a, b = pair
    inbox = Inbox()
    b.subscribe(OBSTACLES, inbox)
    wait_routed(a, "coopnav/uav/obstacles")
    a.publish("coopnav/uav/obstacles", {
        "vehicle": "uav", "t_s": np.float64(12.5), "seq": np.int64(7),
        "cells": np.array([[3, 4], [5, 6]], dtype=np.int32), "confidence": np.float32(0.75),
        "seen": np.bool_(True), "none": None, "nested": {"r_m": [np.float64(1.0), 2]},
    })
    [(key, obj)] = inbox.wait_for(1)
    assert key == "coopnav/uav/obstacles"
    assert obj == {"vehicle": "uav", "t_s": 12.5, "seq": 7, "cells": [[3, 4], [5, 6]],
                   "confidence": 0.75, "seen": True, "none": None, "nested": {"r_m": [1.0, 2]}}
    assert b.malformed == {} and b.callback_errors == {}


@pytest.mark.integration
def test_published_sample_has_json_encoding(pair):
    a, b = pair
    raw = b.session.declare_subscriber("coopnav/uav/obstacles")  # a FIFO, no callback thread
    try:
        wait_routed(a, "coopnav/uav/obstacles")
        a.publish("coopnav/uav/obstacles", {"x": 1})
        samples: list[zenoh.Sample] = []

        def poll() -> bool:
            sample = raw.try_recv()
            if sample is not None:
                samples.append(sample)
            return bool(samples)

        assert wait_until(poll)
        assert samples[0].encoding == zenoh.Encoding.APPLICATION_JSON
        assert samples[0].payload.to_bytes() == b'{"x":1}'
    finally:
        raw.undeclare()


@pytest.mark.integration
def test_malformed_payloads_are_counted_and_later_messages_delivered(pair, caplog):
    a, b = pair
    inbox = Inbox()
    b.subscribe(OBSTACLES, inbox)
    wait_routed(a, "coopnav/ugv/obstacles")
    caplog.set_level(logging.WARNING, logger="fusion.bus")
    a.session.put("coopnav/ugv/obstacles", b"\xff\xfe")
    a.session.put("coopnav/ugv/obstacles", b"not json")
    a.session.put("coopnav/uav/obstacles", b"[1,2]")
    a.publish("coopnav/ugv/obstacles", {"ok": True})

    assert inbox.wait_for(1) == [("coopnav/ugv/obstacles", {"ok": True})]
    assert wait_until(lambda: sum(b.malformed.values()) == 3)
    assert b.malformed == {"coopnav/ugv/obstacles": 2, "coopnav/uav/obstacles": 1}
    reasons = b.malformed_reasons
    assert reasons["coopnav/ugv/obstacles"].startswith("invalid JSON")  # the last one
    assert reasons["coopnav/uav/obstacles"] == "JSON array is not an object"
    assert b.callback_errors == {}
    warnings = [r.getMessage() for r in caplog.records
                if r.name == "fusion.bus.session" and r.levelno == logging.WARNING]
    assert len(warnings) == 3
    assert "coopnav/ugv/obstacles" in warnings[0] and "not UTF-8" in warnings[0]
    assert "coopnav/ugv/obstacles" in warnings[1] and "invalid JSON" in warnings[1]
    assert "coopnav/uav/obstacles" in warnings[2] and "JSON array" in warnings[2]


@pytest.mark.integration
def test_callback_exception_is_counted_and_subscriber_survives(pair, caplog):
    a, b = pair
    inbox = Inbox()
    calls = 0

    def flaky(key: str, obj: dict[str, Any]) -> None:
        nonlocal calls
        calls += 1
        if calls == 1:
            raise RuntimeError("first message breaks the callback")
        inbox(key, obj)

    b.subscribe(OBSTACLES, flaky)
    wait_routed(a, "coopnav/uav/obstacles")
    caplog.set_level(logging.ERROR, logger="fusion.bus")
    a.publish("coopnav/uav/obstacles", {"n": 1})
    a.publish("coopnav/uav/obstacles", {"n": 2})

    assert inbox.wait_for(1) == [("coopnav/uav/obstacles", {"n": 2})]
    assert b.callback_errors == {"coopnav/uav/obstacles": 1}
    assert b.malformed == {}
    [record] = [r for r in caplog.records if r.name == "fusion.bus.session"]
    assert "coopnav/uav/obstacles" in record.getMessage()
    assert record.exc_info is not None and record.exc_info[0] is RuntimeError


@pytest.mark.integration
def test_close_from_inside_a_callback(pair):
    a, b = pair
    closed = threading.Event()

    def close_bus(key: str, obj: dict[str, Any]) -> None:
        b.close()
        closed.set()

    b.subscribe(OBSTACLES, close_bus)
    wait_routed(a, "coopnav/uav/obstacles")
    a.publish("coopnav/uav/obstacles", {"stop": True})
    assert closed.wait(5.0)
    assert not b.is_open


# --------------------------------------------------------------------------- interpreter exit

EXIT_SCRIPT = """
import sys
from fusion.bus.config import BusConfig
from fusion.bus.session import Bus
bus = Bus(BusConfig(listen=(sys.argv[1],)))
with bus:
    bus.subscribe("coopnav/**", lambda key, obj: None)
    bus.publish("coopnav/uav/obstacles", {"a": 1})
bus.close()
print("closed", flush=True)
"""


@pytest.mark.integration
def test_interpreter_exits_after_close():
    # Without close() the subscriber's non-daemon callback thread keeps the interpreter from
    # exiting; the timeout turns such a hang into a failure.
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    result = subprocess.run([sys.executable, "-c", EXIT_SCRIPT, endpoint], cwd=REPO,
                            capture_output=True, text=True, timeout=20)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip() == "closed"


def test_a_bus_waits_for_a_subscriber_of_a_key_and_says_when_there_is_none(pair):
    a, b = pair
    # nobody subscribes to it: no, once the time is up
    assert not wait_for_subscriber(b, "coopnav/nobody/listens", 0.2)
    inbox = Inbox()
    a.subscribe("coopnav/uav/*", inbox)
    assert wait_for_subscriber(b, "coopnav/uav/obstacles", 20.0)
    b.publish("coopnav/uav/obstacles", {"seq": 1})
    assert inbox.wait_for(1)[0][1] == {"seq": 1}
