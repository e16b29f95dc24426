"""fusion.bus and fusion.bus.config: per-run zenoh credentials on real sessions over loopback TCP,
and the user's zenoh configuration file.

Every absence is checked against a positive control: a session with the run's credentials, opened
at the same time and connecting to the same endpoint as the intruder, must get through (its
message, put *after* the intruder's, arrives; what the run publishes reaches it) before the
intruder's silence is asserted. Nothing waits for a fixed time: each wait is for an event, with a
generous deadline for a busy machine.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from fusion.bus.session import Bus
from fusion.bus.config import (GOSSIP_STRATEGY, GOSSIP_STRATEGY_KEY, BusConfig, BusError,
                               ZenohCredentials, read_credentials_file, write_credentials_file)
from fusion.bus.options import bus_config, zenoh_arguments

pytestmark = pytest.mark.timeout(60)

DEADLINE_S = 20.0
KEYS = "authtest/**"


# --------------------------------------------------------------------------- helpers


def free_tcp_endpoint() -> str:
    """A zenoh endpoint on a loopback TCP port that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def wait_until(predicate: Callable[[], bool], timeout_s: float = DEADLINE_S) -> bool:
    """Poll ``predicate`` every 10 ms until it holds or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


class Inbox:
    """A thread-safe bus callback recording ``(key, obj)``, waitable by key."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.messages: list[tuple[str, dict[str, Any]]] = []

    def __call__(self, key: str, obj: dict[str, Any]) -> None:
        with self._cond:
            self.messages.append((key, obj))
            self._cond.notify_all()

    def keys(self) -> set[str]:
        with self._cond:
            return {key for key, _ in self.messages}

    def wait_for(self, key: str, timeout_s: float = DEADLINE_S) -> None:
        with self._cond:
            ok = self._cond.wait_for(lambda: any(k == key for k, _ in self.messages),
                                     timeout_s)
            assert ok, f"{key} did not arrive in {timeout_s} s; got {self.messages}"


def wait_matched(bus: Bus, key: str) -> None:
    """Wait until ``bus`` knows of a subscriber matching ``key`` elsewhere."""
    publisher = bus.session.declare_publisher(key)
    try:
        assert wait_until(lambda: publisher.matching_status.matching), \
            f"no subscriber matching {key} reached the publisher in {DEADLINE_S} s"
    finally:
        publisher.undeclare()


def publish_until_received(bus: Bus, key: str, *inboxes: Inbox) -> None:
    """Put on ``key`` from ``bus`` every 50 ms until each of ``inboxes`` has it: peers meet by
    gossip, so a member that has just joined may not yet route to every other one."""
    n = 0

    def received() -> bool:
        nonlocal n
        if all(key in inbox.keys() for inbox in inboxes):
            return True
        bus.publish(key, {"n": n})
        n += 1
        time.sleep(0.05)
        return False

    assert wait_until(received), f"{key} did not reach every inbox in {DEADLINE_S} s"


def peers(bus: Bus) -> set[str]:
    """The zenoh ids of the sessions ``bus`` has a transport with."""
    return {str(zid) for zid in bus.session.info.peers_zid()}


def zid(bus: Bus) -> str:
    return str(bus.session.zid())


@pytest.fixture
def open_bus() -> Iterator[Callable[..., tuple[Bus, Inbox]]]:
    """``open_bus(**BusConfig fields)``: an open bus subscribed to ``authtest/**`` and its inbox;
    every bus is closed at teardown, pass or fail."""
    opened: list[Bus] = []

    def open_one(**fields: Any) -> tuple[Bus, Inbox]:
        bus = Bus(BusConfig(**fields))
        opened.append(bus)
        bus.open()
        inbox = Inbox()
        bus.subscribe(KEYS, inbox)
        return bus, inbox

    try:
        yield open_one
    finally:
        for bus in reversed(opened):
            bus.close()


@pytest.fixture
def run_credentials(tmp_path: Path) -> Path:
    return _credentials(tmp_path / "run.cred")


def _credentials(path: Path, credentials: ZenohCredentials | None = None) -> Path:
    write_credentials_file(path, credentials)
    return path


def _intruder_credentials(kind: str, run_file: Path, tmp_path: Path) -> Path | None:
    if kind == "none":
        return None
    run = read_credentials_file(run_file)
    if kind == "wrong password":
        return _credentials(tmp_path / "wrong-password.cred",
                            ZenohCredentials(run.user, run.password + "x"))
    return _credentials(tmp_path / "other-run.cred")  # another run's: both parts differ


# --------------------------------------------------------------------------- sessions


@pytest.mark.integration
def test_sessions_with_the_run_credentials_exchange_messages(open_bus, run_credentials):
    endpoint = free_tcp_endpoint()
    a, a_inbox = open_bus(listen=(endpoint,), credentials=run_credentials)
    b, b_inbox = open_bus(connect=(endpoint,), credentials=run_credentials)
    wait_matched(b, "authtest/b")
    b.publish("authtest/b", {"n": 1})  # matched: the first put arrives
    a_inbox.wait_for("authtest/b")
    wait_matched(a, "authtest/a")
    a.publish("authtest/a", {"n": 2})
    b_inbox.wait_for("authtest/a")
    assert peers(a) == {zid(b)}


@pytest.mark.integration
@pytest.mark.parametrize("intruder", ["none", "wrong password", "other run"])
def test_a_session_without_the_run_credentials_cannot_join(open_bus, run_credentials,
                                                           tmp_path, intruder):
    endpoint = free_tcp_endpoint()
    a, a_inbox = open_bus(listen=(endpoint,), credentials=run_credentials)
    b, b_inbox = open_bus(connect=(endpoint,), credentials=run_credentials)
    # the intruder and a late member of the run connect to the same endpoint at the same time
    bad, bad_inbox = open_bus(connect=(endpoint,),
                              credentials=_intruder_credentials(intruder, run_credentials,
                                                                tmp_path))
    late, late_inbox = open_bus(connect=(endpoint,), credentials=run_credentials)
    wait_matched(late, "authtest/late")  # the late member has joined ...
    for n in range(3):
        bad.publish("authtest/intruder", {"n": n})
    # ... and its control, put after the intruder's, reaches the run
    publish_until_received(late, "authtest/late", a_inbox, b_inbox)
    publish_until_received(a, "authtest/a", late_inbox)  # and the run's reach it
    assert "authtest/intruder" not in a_inbox.keys() | b_inbox.keys() | late_inbox.keys()
    assert bad_inbox.keys() <= {"authtest/intruder"}  # its own puts, delivered locally
    assert peers(bad) == set()  # no transport with any session of the run
    assert zid(bad) not in peers(a) | peers(b) | peers(late)
    assert peers(a) == {zid(b), zid(late)}


@pytest.mark.integration
def test_a_session_with_credentials_does_not_join_an_unsecured_listener(open_bus,
                                                                       run_credentials):
    endpoint = free_tcp_endpoint()
    u, u_inbox = open_bus(listen=(endpoint,))
    s, s_inbox = open_bus(connect=(endpoint,), credentials=run_credentials)
    u2, u2_inbox = open_bus(connect=(endpoint,))  # the control: an unsecured one joins
    wait_matched(u2, "authtest/u2")
    s.publish("authtest/secured", {"n": 0})
    publish_until_received(u2, "authtest/u2", u_inbox)
    publish_until_received(u, "authtest/u", u2_inbox)
    assert "authtest/secured" not in u_inbox.keys() | u2_inbox.keys()
    assert s_inbox.keys() <= {"authtest/secured"}  # its own put, delivered locally
    assert peers(s) == set()


@pytest.mark.integration
def test_the_ephemeral_listener_of_a_peer_requires_the_credentials_too(open_bus,
                                                                      run_credentials,
                                                                      tmp_path):
    # B is configured to connect only; coopnav makes it listen on an ephemeral loopback port,
    # which zenoh gossips to the run's other peers. Its admin space (enabled through a user's
    # zenoh config file, on top of which coopnav's settings still apply) tells the port.
    admin = tmp_path / "admin.json5"
    admin.write_text("{ adminspace: { enabled: true } }\n")
    endpoint = free_tcp_endpoint()
    a, a_inbox = open_bus(listen=(endpoint,), credentials=run_credentials)
    b, b_inbox = open_bus(connect=(endpoint,), credentials=run_credentials, zenoh_config=admin)
    replies = [r.ok for r in b.session.get(f"@/{zid(b)}/peer") if r.ok is not None]
    assert len(replies) == 1
    locators = json.loads(replies[0].payload.to_string())["locators"]
    assert len(locators) == 1 and locators[0].startswith("tcp/127.0.0.1:")
    assert not locators[0].endswith(":0")
    # gossip: a member that connects to A only is told of B and opens a transport with it
    c, _ = open_bus(connect=(endpoint,), credentials=run_credentials)
    assert wait_until(lambda: zid(b) in peers(c)), "no transport C-B by gossip"
    # an intruder connects straight to B's ephemeral port, with a member of the run as control
    bad, bad_inbox = open_bus(connect=tuple(locators))
    friend, _ = open_bus(connect=tuple(locators), credentials=run_credentials)
    assert wait_until(lambda: zid(b) in peers(friend)), "the control did not reach B"
    wait_matched(friend, "authtest/friend")
    bad.publish("authtest/intruder", {"n": 0})
    publish_until_received(friend, "authtest/friend", b_inbox, a_inbox)
    publish_until_received(b, "authtest/b", a_inbox)
    assert "authtest/intruder" not in a_inbox.keys() | b_inbox.keys()
    assert bad_inbox.keys() <= {"authtest/intruder"}  # its own puts, delivered locally
    assert peers(bad) == set()


# --------------------------------------------------------------------------- credentials files


def test_credentials_file_is_created_owner_only_and_read_back(tmp_path):
    path = tmp_path / "run.cred"
    made = write_credentials_file(path)
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert path.read_text() == f"{made.user}:{made.password}\n"
    assert read_credentials_file(path) == made
    assert made.user.startswith("coopnav-") and len(made.password) >= 40
    other = write_credentials_file(tmp_path / "other.cred")
    assert (other.user, other.password) != (made.user, made.password)  # random each time
    with pytest.raises(BusError, match="already exists"):
        write_credentials_file(path)  # never overwritten
    assert read_credentials_file(path) == made


def test_password_never_in_a_repr(tmp_path):
    path = tmp_path / "run.cred"
    made = write_credentials_file(path)
    cfg = BusConfig(credentials=path)
    for text in (repr(made), str(made), repr(cfg), repr(Bus(cfg))):
        assert made.password not in text
    assert str(path) in repr(cfg)


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o620])
def test_credentials_file_open_to_group_or_others_is_refused(tmp_path, mode):
    path = _credentials(tmp_path / "run.cred")
    os.chmod(path, mode)
    with pytest.raises(BusError) as info:
        BusConfig(credentials=path)
    message = str(info.value)
    assert str(path) in message and f"{mode:04o}" in message and "owner-only" in message
    assert "\n" not in message


@pytest.mark.parametrize("content", ["", "user\n", "user:\n", ":password\n", "a:b:c\n",
                                     "us er:password\n", "user:pass word\n",
                                     "user:password\nother:password\n", "user:password\n\n"])
def test_malformed_credentials_file_is_refused_without_echoing_it(tmp_path, content):
    path = tmp_path / "bad.cred"
    fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    os.write(fd, content.encode())
    os.close(fd)
    with pytest.raises(BusError, match="expected one line user:password") as info:
        BusConfig(credentials=path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    if content.strip():
        assert "password\n" not in str(info.value)


def test_missing_credentials_file_is_refused(tmp_path):
    with pytest.raises(BusError, match="No such file") as info:
        BusConfig(credentials=tmp_path / "absent.cred")
    assert "absent.cred" in str(info.value)


def test_credentials_reach_zenoh_both_ways(tmp_path):
    path = _credentials(tmp_path / "run.cred")
    made = read_credentials_file(path)
    z = BusConfig(credentials=str(path)).to_zenoh()
    assert json.loads(z.get_json("transport/auth/usrpwd/user")) == made.user
    assert json.loads(z.get_json("transport/auth/usrpwd/password")) == made.password
    assert json.loads(z.get_json("transport/auth/usrpwd/dictionary_file")) == str(path)
    assert json.loads(BusConfig().to_zenoh().get_json("transport/auth/usrpwd/user")) is None
    # only one side of a gossiped pair opens the transport (see fusion.bus.config.GOSSIP_STRATEGY)
    assert json.loads(z.get_json(GOSSIP_STRATEGY_KEY)) == GOSSIP_STRATEGY
    assert json.loads(BusConfig().to_zenoh().get_json(GOSSIP_STRATEGY_KEY)) is None
    user = tmp_path / "always.json5"
    user.write_text('{ scouting: { gossip: { autoconnect_strategy: "always" } } }')
    assert json.loads(BusConfig(credentials=path, zenoh_config=user).to_zenoh().get_json(
        GOSSIP_STRATEGY_KEY)) == "always"  # the user's file wins


# ------------------------------------------------------------------------- the user's zenoh config


def _file(path: Path, text: str, mode: int = 0o644) -> Path:
    path.write_text(text)
    os.chmod(path, mode)
    return path


def test_user_zenoh_config_wins_where_it_sets_a_key(tmp_path):
    user = _file(tmp_path / "zenoh.json5",
                 '{ mode: "client", // a router elsewhere\n'
                 '  connect: { endpoints: ["tcp/127.0.0.1:17447"] },\n'
                 '  adminspace: { enabled: true } }\n')
    cfg = BusConfig(mode="peer", connect=("tcp/127.0.0.1:17000",), zenoh_config=user)
    z = cfg.to_zenoh()
    assert json.loads(z.get_json("mode")) == "client"
    assert json.loads(z.get_json("connect/endpoints")) == ["tcp/127.0.0.1:17447"]
    assert json.loads(z.get_json("adminspace/enabled")) is True
    assert json.loads(z.get_json("scouting/multicast/enabled")) is False  # coopnav's, unset
    # unset in the file: coopnav's values, the loopback listen of a peer included
    z = BusConfig(listen=("tcp/127.0.0.1:0",), connect=("tcp/127.0.0.1:17000",),
                  zenoh_config=_file(tmp_path / "tls.json5",
                                     "{ transport: { link: { tx: { lease: 20000 } } } }")
                  ).to_zenoh()
    assert json.loads(z.get_json("mode")) == "peer"
    assert json.loads(z.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(z.get_json("connect/endpoints")) == ["tcp/127.0.0.1:17000"]
    assert json.loads(z.get_json("transport/link/tx/lease")) == 20000


@pytest.mark.integration
def test_open_logs_which_values_the_user_file_replaced(tmp_path, caplog):
    user = _file(tmp_path / "zenoh.json", '{"scouting": {"multicast": {"enabled": false}}, '
                                          '"listen": {"endpoints": ["tcp/127.0.0.1:0"]}}')
    caplog.set_level(logging.INFO, logger="fusion.bus")
    with Bus(BusConfig(listen=(free_tcp_endpoint(),), zenoh_config=user)) as bus:
        assert bus.is_open
    assert "sets listen/endpoints" in caplog.text


@pytest.mark.parametrize("name, text, reason", [
    ("broken.json5", '{ mode: "client", ', "line 1, column 19: expected identifier"),
    ("mode.json5", '{ mode: "banana" }', "unknown variant `banana`"),
    ("field.json5", "{ nonsense: 1 }", "unknown field `nonsense`"),
    ("config.txt", "{}", "Unsupported file type"),
])
def test_invalid_user_zenoh_config_is_one_line_naming_the_file(tmp_path, name, text, reason):
    path = _file(tmp_path / name, text)
    with pytest.raises(BusError, match=reason) as info:
        BusConfig(zenoh_config=path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    assert "expected a zenoh configuration" in str(info.value)


def test_missing_user_zenoh_config_is_refused(tmp_path):
    with pytest.raises(BusError, match="cannot read: No such file"):
        BusConfig(zenoh_config=tmp_path / "absent.json5")


def test_user_zenoh_config_holding_a_password_must_be_owner_only(tmp_path):
    text = '{ transport: { auth: { usrpwd: { user: "u", password: "SECRET-PW" } } } }'
    path = _file(tmp_path / "auth.json5", text, 0o644)
    with pytest.raises(BusError, match="owner-only") as info:
        BusConfig(zenoh_config=path)
    assert "SECRET-PW" not in str(info.value)
    os.chmod(path, 0o600)
    assert json.loads(BusConfig(zenoh_config=path).to_zenoh().get_json(
        "transport/auth/usrpwd/user")) == "u"
    # zenoh's own check quotes the whole config, password included: coopnav does not repeat it
    path = _file(tmp_path / "no-user.json5",
                 '{ transport: { auth: { usrpwd: { password: "SECRET-PW" } } } }', 0o600)
    with pytest.raises(BusError, match="Invalid configuration") as info:
        BusConfig(zenoh_config=path)
    assert "SECRET-PW" not in str(info.value) and "\n" not in str(info.value)


def test_credentials_and_a_user_file_with_usrpwd_conflict(tmp_path):
    user = _file(tmp_path / "auth.json5",
                 '{ transport: { auth: { usrpwd: { dictionary_file: "/x" } } } }')
    with pytest.raises(BusError, match="use one of them"):
        BusConfig(credentials=_credentials(tmp_path / "run.cred"), zenoh_config=user)


# --------------------------------------------------------------------------- command line


def test_zenoh_options_reach_the_bus_config(tmp_path):
    cred = _credentials(tmp_path / "run.cred")
    user = _file(tmp_path / "zenoh.json5", "{}")
    p = argparse.ArgumentParser()
    zenoh_arguments(p)
    args = p.parse_args(["--zenoh-connect", "tcp/127.0.0.1:17000", "--zenoh-credentials",
                         str(cred), "--zenoh-config", str(user)])
    cfg = bus_config(args)
    assert cfg.credentials == cred and cfg.zenoh_config == user
    assert cfg.connect == ("tcp/127.0.0.1:17000",)
    plain = bus_config(p.parse_args([]))
    assert plain.credentials is None and plain.zenoh_config is None
