"""fusion.clock.participant: the protocol messages, the lockstep participant on an in-memory bus, the wall
clock, and Bus.sent_counts on a real zenoh session.

The master and several participants on real zenoh sessions are tested in
tests/sitl/test_clockmaster.py. Nothing here sleeps a fixed time: conditions are awaited with
generous deadlines.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh

from fusion.bus.session import Bus, PayloadError
from fusion.bus.config import BusConfig, BusError
from fusion.clock.participant import LockstepClock, ParticipantClock
from fusion.clock.wall import WallClock
from fusion.clock.protocol import (GRANT_KEY, READY_REPEAT_WALL_S, ClockError, Done, Grant,
                                   MalformedClockMessage, Ready, check_name, done_key, is_clock_key,
                                   parse_done, parse_grant, parse_ready, ready_key,
                                   RoundWall)
from sitl.run.launcher import free_port, wait_for

pytestmark = pytest.mark.timeout(60)


def wait_until(predicate: Callable[[], bool], timeout_s: float = 20.0) -> bool:
    """``predicate()`` polled every 5 ms until it holds, at most ``timeout_s`` wall seconds."""
    return wait_for(predicate, timeout_s, period_s=0.005)


class FakeBus:
    """An in-memory stand-in for fusion.bus.session.Bus: publish delivers synchronously (a JSON copy)
    to every matching subscription, counts per key, and records what was published."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.subs: list[tuple[zenoh.KeyExpr, Callable[..., None], bool]] = []
        self.published: list[tuple[str, dict[str, Any]]] = []
        self._sent: dict[str, int] = {}
        self.publish_wall_s = 0.0  # the wall seconds spent publishing, as the Bus keeps them

    def subscribe(self, key_expr: str, callback: Callable[..., None], with_bytes: bool = False
                  ) -> None:
        with self._lock:
            self.subs.append((zenoh.KeyExpr(key_expr), callback, with_bytes))

    def publish(self, key: str, payload: dict[str, Any]) -> None:
        wall0 = time.perf_counter()
        data = json.dumps(payload)
        with self._lock:
            self.published.append((key, json.loads(data)))
            self._sent[key] = self._sent.get(key, 0) + 1
            self.publish_wall_s += time.perf_counter() - wall0
        self.deliver(key, json.loads(data))

    def deliver(self, key: str, obj: dict[str, Any]) -> None:
        """A message from elsewhere, as if received on ``key``."""
        with self._lock:
            targets = [(cb, raw) for ke, cb, raw in self.subs if ke.intersects(zenoh.KeyExpr(key))]
        for callback, raw in targets:
            if raw:
                callback(key, obj, json.dumps(obj).encode())
            else:
                callback(key, obj)

    def sent_counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._sent)

    def on(self, key: str) -> list[dict[str, Any]]:
        with self._lock:
            return [obj for k, obj in self.published if k == key]


class Recorder:
    """A handler recording (key, obj) and the thread it ran on."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, dict[str, Any]]] = []
        self.threads: set[int] = set()

    def __call__(self, key: str, obj: dict[str, Any]) -> None:
        self.calls.append((key, obj))
        self.threads.add(threading.get_ident())


def grant(bus: FakeBus, t_s: float, totals: dict[str, int] | None = None) -> None:
    bus.deliver(GRANT_KEY, {"t_s": t_s, "totals": totals or {}})


@pytest.fixture
def fake() -> FakeBus:
    return FakeBus()


@pytest.fixture
def clock(fake: FakeBus) -> Iterator[LockstepClock]:
    c = LockstepClock(fake, "fusion")  # type: ignore[arg-type]
    try:
        yield c
    finally:
        c.close()


# --------------------------------------------------------------------------- protocol messages


def test_keys_and_names():
    assert ready_key("uav") == "coopnav/clock/ready/uav"
    assert done_key("uav") == "coopnav/clock/done/uav"
    assert is_clock_key(GRANT_KEY) and is_clock_key(done_key("gcs"))
    assert not is_clock_key("coopnav/uav/obstacles")
    for bad in ("", "a/b", "*", "x$", None, 3):
        with pytest.raises(ClockError):
            check_name(bad)


def test_parse_valid_messages():
    assert parse_ready("coopnav/clock/ready/uav", {"name": "uav", "subscribes": ["a/*"]}) \
        == Ready("uav", ("a/*",))
    assert parse_done("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.3, "sent": {"k": 2}}) \
        == Done("uav", 0.3, {"k": 2})
    assert parse_grant({"t_s": 1, "totals": {"k": 5}}) == Grant(1.0, {"k": 5})
    wall = {"rounds": 4, "wait_s": 0.02, "work_s": 0.01, "send_s": 0.004}
    done = parse_done("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.3, "wall": wall})
    assert done.wall == RoundWall(4, 0.02, 0.01, 0.004)
    assert done.wall.per_round_ms() == pytest.approx({"wait_ms": 5.0, "work_ms": 2.5,
                                                      "send_ms": 1.0})


@pytest.mark.parametrize("key, obj", [
    ("coopnav/clock/done/uav", {"name": "ugv", "t_s": 0.0, "sent": {}}),  # name != key
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": "0", "sent": {}}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": -1.0, "sent": {}}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": True, "sent": {}}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.0, "sent": {"k": -1}}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.0, "sent": {"k": 1.5}}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.0, "sent": []}),
    ("coopnav/clock/done/uav", {"t_s": 0.0}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.0, "wall": [1, 2]}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.0,
                                "wall": {"rounds": 1.5, "wait_s": 0, "work_s": 0, "send_s": 0}}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.0,
                                "wall": {"rounds": 1, "wait_s": -1, "work_s": 0, "send_s": 0}}),
    ("coopnav/clock/done/uav", {"name": "uav", "t_s": 0.0, "wall": {"rounds": 1}}),
])
def test_parse_done_rejects_nonsense(key, obj):
    with pytest.raises(MalformedClockMessage):
        parse_done(key, obj)


@pytest.mark.parametrize("obj", [{}, {"t_s": None}, {"t_s": 1.0, "totals": {"k": "3"}},
                                 {"t_s": 1.0, "totals": 4}])
def test_parse_grant_rejects_nonsense(obj):
    with pytest.raises(MalformedClockMessage):
        parse_grant(obj)


def test_parse_ready_rejects_nonsense():
    with pytest.raises(MalformedClockMessage):
        parse_ready("coopnav/clock/ready/uav", {"name": "uav", "subscribes": "a/*"})


def test_both_clocks_are_participant_clocks(fake):
    clocks: list[ParticipantClock] = [LockstepClock(fake, "a"),  # type: ignore[arg-type]
                                      WallClock(None)]
    for c in clocks:
        assert c.now_s is None
        c.close()


# --------------------------------------------------------------------------- lockstep, in memory


def test_ready_lists_subscriptions_and_repeats_until_the_first_grant(fake, clock):
    clock.subscribe("coopnav/*/obstacles", Recorder())
    clock.subscribe("coopnav/gcs/plan", Recorder())
    clock.ready()
    ready = fake.on("coopnav/clock/ready/fusion")
    assert ready[0] == {"name": "fusion",
                        "subscribes": ["coopnav/*/obstacles", "coopnav/gcs/plan"]}
    assert wait_until(lambda: len(fake.on("coopnav/clock/ready/fusion")) >= 2,
                      timeout_s=20 * READY_REPEAT_WALL_S)
    grant(fake, 0.0)
    thread = clock._repeater._thread
    assert thread is not None
    thread.join(timeout=20)
    assert not thread.is_alive()
    with pytest.raises(ClockError, match="after ready"):
        clock.subscribe("coopnav/x", Recorder())


def test_subscribe_rejects_an_invalid_key_expression(clock):
    with pytest.raises(ClockError, match="invalid key expression"):
        clock.subscribe("coopnav//x", Recorder())


def test_advance_and_done_need_ready_and_a_grant(fake, clock):
    with pytest.raises(ClockError, match="before ready"):
        clock.advance()
    clock.ready()
    with pytest.raises(ClockError, match="before the first advance"):
        clock.done(0.0)
    grant(fake, 0.0)
    assert clock.advance() == 0.0
    assert clock.now_s == 0.0
    with pytest.raises(ClockError, match="beyond the last grant"):
        clock.done(0.1)
    with pytest.raises(ClockError):
        clock.done(0.0, sent={"mavlink/x": -1})


def test_done_reports_changed_cumulative_counts_without_clock_keys(fake, clock):
    clock.ready()
    grant(fake, 0.0)
    assert clock.advance() == 0.0
    fake.publish("coopnav/fusion/a", {"i": 1})
    fake.publish("coopnav/fusion/a", {"i": 2})
    fake.publish("coopnav/fusion/b", {"i": 1})
    clock.done(0.0, sent={"mavlink/gcs/up": 3})
    done = fake.on("coopnav/clock/done/fusion")[-1]
    assert done.pop("wall")["rounds"] == 1  # where its time went, up to the last advance
    assert done == {"name": "fusion", "t_s": 0.0,
                    "sent": {"coopnav/fusion/a": 2, "coopnav/fusion/b": 1, "mavlink/gcs/up": 3}}
    grant(fake, 0.1)
    assert clock.advance() == 0.1
    fake.publish("coopnav/fusion/b", {"i": 2})
    clock.done(0.1, sent={"mavlink/gcs/up": 3})
    assert fake.on("coopnav/clock/done/fusion")[-1]["sent"] == {"coopnav/fusion/b": 2}
    grant(fake, 0.2)
    clock.advance()
    clock.done(0.2)
    assert fake.on("coopnav/clock/done/fusion")[-1]["sent"] == {}


def test_handlers_get_exactly_the_totals_sorted_by_key_fifo_within(fake, clock):
    rec = Recorder()
    clock.subscribe("coopnav/*/obstacles", rec)
    clock.subscribe("coopnav/gcs/plan", rec)
    clock.ready()
    grant(fake, 0.0)
    assert clock.advance() == 0.0
    assert rec.calls == []
    for i in range(3):
        fake.deliver("coopnav/uav/obstacles", {"i": i})
    fake.deliver("coopnav/gcs/plan", {"i": 0})
    fake.deliver("coopnav/ugv/obstacles", {"i": 0})
    # the totals say 2 of uav's 3 and the plan; ugv's is not counted yet
    grant(fake, 0.1, {"coopnav/uav/obstacles": 2, "coopnav/gcs/plan": 1})
    assert clock.advance() == 0.1
    assert rec.calls == [("coopnav/gcs/plan", {"i": 0}), ("coopnav/uav/obstacles", {"i": 0}),
                         ("coopnav/uav/obstacles", {"i": 1})]
    assert rec.threads == {threading.get_ident()}
    assert clock.queued() == {"coopnav/uav/obstacles": 1, "coopnav/ugv/obstacles": 1}
    grant(fake, 0.2, {"coopnav/uav/obstacles": 3, "coopnav/ugv/obstacles": 1})
    assert clock.advance() == 0.2
    assert rec.calls[3:] == [("coopnav/uav/obstacles", {"i": 2}),
                             ("coopnav/ugv/obstacles", {"i": 0})]
    assert clock.queued() == {}
    assert clock.expected("coopnav/uav/obstacles") == 3
    assert clock.expected("nothing") == 0


def test_advance_waits_for_the_messages_the_totals_promise(fake, clock):
    rec = Recorder()
    clock.subscribe("coopnav/uav/obstacles", rec)
    clock.ready()
    grant(fake, 0.0)
    clock.advance()
    grant(fake, 0.1, {"coopnav/uav/obstacles": 2, "mavlink/uav/down": 4})
    result: list[float | None] = []
    waiter = threading.Thread(target=lambda: result.append(clock.advance()))
    waiter.start()
    try:
        fake.deliver("coopnav/uav/obstacles", {"i": 0})
        assert wait_until(lambda: clock.waiting_for() == {"coopnav/uav/obstacles": (1, 2)})
        assert not result and waiter.is_alive()
        fake.deliver("coopnav/uav/obstacles", {"i": 1})
        waiter.join(timeout=20)
        assert result == [0.1]
        assert [obj["i"] for _, obj in rec.calls] == [0, 1]
        # a stream the participant does not subscribe to is only reported
        assert clock.expected("mavlink/uav/down") == 4
    finally:
        clock.close()
        waiter.join(timeout=20)


def test_two_subscriptions_on_one_key_each_get_every_message(fake, clock):
    order: list[tuple[str, int]] = []
    clock.subscribe("coopnav/**", lambda k, o: order.append(("all", o["i"])))
    clock.subscribe("coopnav/uav/obstacles", lambda k, o: order.append(("uav", o["i"])))
    clock.ready()
    grant(fake, 0.0)
    clock.advance()
    fake.deliver("coopnav/uav/obstacles", {"i": 0})
    fake.deliver("coopnav/uav/obstacles", {"i": 1})
    fake.deliver(GRANT_KEY, {"t_s": 0.05, "totals": {"coopnav/uav/obstacles": 2}})  # the grant
    assert clock.advance() == 0.05
    assert order == [("all", 0), ("uav", 0), ("all", 1), ("uav", 1)]  # clock keys never queued
    assert clock.queued() == {}


def test_a_subscription_with_bytes_gets_the_payload_too(fake, clock):
    got: list[tuple[str, dict[str, Any], bytes]] = []
    clock.subscribe("coopnav/**", lambda key, obj, data: got.append((key, obj, data)),
                    with_bytes=True)
    clock.ready()
    grant(fake, 0.0)
    clock.advance()
    fake.deliver("coopnav/uav/obstacles", {"i": 0})
    grant(fake, 0.1, {"coopnav/uav/obstacles": 1})
    assert clock.advance() == 0.1
    assert got == [("coopnav/uav/obstacles", {"i": 0}, b'{"i": 0}')]


def test_done_first_says_done_before_the_handlers_run(fake, clock):
    dones_seen: list[int] = []
    clock.subscribe("coopnav/**", lambda key, obj: dones_seen.append(
        len(fake.on("coopnav/clock/done/fusion"))))
    clock.ready()
    grant(fake, 0.0)
    assert clock.advance(done_first=True) == 0.0
    fake.deliver("coopnav/uav/obstacles", {"i": 0})
    grant(fake, 0.1, {"coopnav/uav/obstacles": 1})
    assert clock.advance(done_first=True) == 0.1
    # the handler of the round's one message ran after the round's done went out
    assert dones_seen == [2] and [d["t_s"] for d in fake.on("coopnav/clock/done/fusion")] == \
        [0.0, 0.1]


def test_a_malformed_grant_is_dropped_and_counted(fake, clock, caplog):
    clock.ready()
    fake.deliver(GRANT_KEY, {"t_s": "zero"})
    fake.deliver(GRANT_KEY, {"t_s": 0.0, "totals": {"k": None}})
    assert clock.malformed_grants == 2
    assert "malformed grant" in caplog.text
    assert clock.granted_s is None
    grant(fake, 0.0)
    assert clock.advance() == 0.0


def test_a_repeated_grant_does_not_advance(fake, clock):
    clock.ready()
    grant(fake, 0.0)
    assert clock.advance() == 0.0
    grant(fake, 0.0)  # the master repeats grant 0 to a participant that repeated its ready
    assert clock.advance(stop=lambda: True, poll_wall_s=0.01) is None
    assert clock.now_s == 0.0


def test_a_handler_error_is_counted_and_dispatch_goes_on(fake, clock):
    rec = Recorder()

    def bad(key: str, obj: dict[str, Any]) -> None:
        raise RuntimeError("boom")

    clock.subscribe("coopnav/a", bad)
    clock.subscribe("coopnav/b", rec)
    clock.ready()
    grant(fake, 0.0)
    clock.advance()
    fake.deliver("coopnav/a", {"i": 0})
    fake.deliver("coopnav/b", {"i": 0})
    grant(fake, 0.1, {"coopnav/a": 1, "coopnav/b": 1})
    assert clock.advance() == 0.1
    assert clock.handler_errors == 1
    assert rec.calls == [("coopnav/b", {"i": 0})]


def test_stop_and_close_end_a_waiting_advance(fake, clock):
    clock.ready()
    stopping = threading.Event()
    assert clock.advance(stop=lambda: True) is None
    result: list[float | None] = []
    waiter = threading.Thread(target=lambda: result.append(
        clock.advance(stop=stopping.is_set, poll_wall_s=0.01)))
    waiter.start()
    stopping.set()
    waiter.join(timeout=20)
    assert result == [None]
    waiter = threading.Thread(target=lambda: result.append(clock.advance()))
    waiter.start()
    clock.close()
    waiter.join(timeout=20)
    assert result == [None, None]
    assert not waiter.is_alive()


# --------------------------------------------------------------------------- the bus's counts


def test_bus_counts_what_it_publishes_per_key():
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    with Bus(BusConfig(listen=(endpoint,))) as bus:
        assert bus.sent_counts() == {}
        for _ in range(3):
            bus.publish("coopnav/test/a", {"x": 1})
        bus.publish("coopnav/test/b", {"x": 1})
        with pytest.raises(BusError):
            bus.publish("coopnav/test/", {"x": 1})  # not a key expression: not counted
        with pytest.raises(PayloadError):
            bus.publish("coopnav/test/a", {"x": object()})  # not JSON: not counted
        counts = bus.sent_counts()
        assert counts == {"coopnav/test/a": 3, "coopnav/test/b": 1}
        counts["coopnav/test/a"] = 0  # a snapshot
        assert bus.sent_counts()["coopnav/test/a"] == 3


def test_bus_counts_are_thread_safe():
    with Bus(BusConfig()) as bus:
        def burst() -> None:
            for _ in range(200):
                bus.publish("coopnav/test/c", {"x": 1})

        threads = [threading.Thread(target=burst) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=30)
        assert bus.sent_counts() == {"coopnav/test/c": 800}


# --------------------------------------------------------------------------- wall clock


def test_wall_clock_advances_in_periods_of_simulated_time():
    with WallClock(None, speedup=10.0, period_s=0.02) as clock:
        times = [clock.advance() for _ in range(20)]
    assert all(t is not None for t in times)
    assert times == sorted(times)
    later = [t for t in times[1:] if t is not None]
    # each advance after the first waits for the next multiple of the period
    for before, after in zip(times, later):
        assert after >= (math.floor(before / 0.02 + 1e-9) + 1) * 0.02 - 1e-9


def test_wall_clock_time_follows_the_epoch_and_speedup():
    epoch = time.time() - 100.0
    with WallClock(None, speedup=2.0, epoch_wall_s=epoch) as clock:
        t = clock.advance()
    assert t is not None and t >= 200.0
    assert clock.sim.speedup == 2.0
    assert clock.expected("anything") == 0
    clock.ready()
    clock.done(t)


def test_wall_clock_wakes_early_when_wake_says_so():
    calls: list[float] = []

    def wake(timeout_wall_s: float) -> bool:
        calls.append(timeout_wall_s)
        return True

    # 1 simulated s per 1000 wall s: only wake can end the wait
    with WallClock(None, speedup=0.001, period_s=1.0, wake=wake) as clock:
        first = clock.advance()
        second = clock.advance()
    assert first is not None and second is not None and second >= first
    assert len(calls) == 1 and 0 < calls[0] <= 0.05


def test_wall_clock_stop_and_close():
    clock = WallClock(None, speedup=0.001, period_s=1.0)
    assert clock.advance() is not None
    assert clock.advance(stop=lambda: True) is None
    result: list[float | None] = []
    waiter = threading.Thread(target=lambda: result.append(clock.advance()))
    waiter.start()
    clock.close()
    waiter.join(timeout=20)
    assert result == [None]


def test_wall_clock_rejects_bad_settings():
    for kwargs in ({"speedup": 0.0}, {"speedup": math.inf}, {"period_s": -1.0}):
        with pytest.raises(ClockError):
            WallClock(None, **kwargs)
    with pytest.raises(ClockError):
        WallClock(None).subscribe("coopnav/x", Recorder())


def test_wall_clock_dispatches_bus_messages_on_the_caller_thread():
    rec = Recorder()
    with Bus(BusConfig()) as bus, \
            WallClock(bus, speedup=0.001, period_s=1.0) as clock:  # only messages wake it
        clock.subscribe("coopnav/test/**", rec)
        raw: list[bytes] = []
        clock.subscribe("coopnav/test/a", lambda key, obj, data: raw.append(data),
                        with_bytes=True)
        first = clock.advance()
        assert first is not None
        bus.publish(GRANT_KEY, {"t_s": 1.0, "totals": {}})  # a clock key: never dispatched
        bus.publish("coopnav/test/a", {"i": 1})  # delivered locally by zenoh, in order
        deadline = time.monotonic() + 30
        times = [first]
        while not (rec.calls and raw):  # two subscriptions: two zenoh threads deliver it
            t = clock.advance(stop=lambda: time.monotonic() > deadline)
            assert t is not None, "the message never came"
            times.append(t)
        assert times == sorted(times)
        assert rec.calls == [("coopnav/test/a", {"i": 1})]
        assert rec.threads == {threading.get_ident()}
        assert raw == [b'{"i":1}']


def test_the_vehicles_time_is_its_latest_report_carried_on_a_little_at_the_speedup():
    from vehicles.clock import VehicleTime

    wall = [100.0]
    vt = VehicleTime(speedup=5.0, lead_s=0.25, wall=lambda: wall[0])
    assert vt.now() == 0.0 and vt.heard_s is None
    assert vt.observe(20.0)
    wall[0] += 0.02  # 0.1 simulated s at 5x
    assert vt.now() == pytest.approx(20.1)
    wall[0] += 10.0  # the vehicle went silent (or slowed): the time holds within the lead
    assert vt.now() == pytest.approx(20.25)
    assert not vt.observe(19.0) and vt.stale == 1  # an older report is not taken
    assert vt.now() == pytest.approx(20.25)  # and the time never goes back
    assert vt.observe(21.0) and vt.now() == pytest.approx(21.0)
    assert not vt.observe(float("nan"))


def test_a_round_timer_splits_the_wall_time_into_waiting_working_and_sending():
    from fusion.clock.participant import RoundTimer

    class Sends:
        publish_wall_s = 0.0

    bus = Sends()
    timer = RoundTimer(bus)  # type: ignore[arg-type]
    since = timer.waiting()
    time.sleep(0.02)                      # waiting for the grant
    timer.working(since)
    time.sleep(0.01)                      # working
    bus.publish_wall_s += 0.004           # of which 4 ms in the bus's publish
    time.sleep(0.004)
    timer.waiting()
    assert timer.rounds == 1
    assert timer.wait_s >= 0.02 and timer.send_s == pytest.approx(0.004)
    assert timer.work_s >= 0.01 - 1e-3  # the round's span less what it spent sending
    wall = timer.as_wall()
    assert wall["rounds"] == 1 and wall["send_s"] == pytest.approx(0.004)
