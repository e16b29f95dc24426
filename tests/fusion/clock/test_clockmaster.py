"""fusion.clock.master: the pure Barrier, the ClockMaster on an in-memory bus, and a master with
LockstepClock participants on real zenoh sessions over loopback (one session listens on a free
port, the others connect), each participant in a thread of this process.

No test sleeps a fixed time or asserts a wall-clock duration from above: conditions are awaited
with generous deadlines (the machine may be a busy 2-core one).
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import pytest
import zenoh

from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.clock.participant import LockstepClock
from fusion.clock.protocol import GRANT_KEY, ClockError
from fusion.clock.master import ClockMaster, Rejoins
from fusion.clock.barrier import Barrier
from sitl.run.launcher import free_port, wait_for

pytestmark = pytest.mark.timeout(60)

Q = 0.1


def t_(n: int) -> float:
    """Grant n at the default quantum."""
    return round(n * Q, 9)


def wait_until(predicate: Callable[[], bool], timeout_s: float = 30.0) -> bool:
    """``predicate()`` polled every 5 ms until it holds, at most ``timeout_s`` wall seconds."""
    return wait_for(predicate, timeout_s, period_s=0.005)


# --------------------------------------------------------------------------- Barrier


def ready_all(b: Barrier, wall_s: float = 0.0) -> None:
    for name in sorted(b.expected):
        b.on_ready(name, ())
    assert b.next_grant(wall_s) == (0.0, {})


def test_barrier_rejects_nonsense_settings():
    for args in (([], math.inf), (["a", "a"], math.inf), (["a/b"], math.inf), (["a"], 0.0),
                 (["a"], -1.0), (["a"], math.nan)):
        with pytest.raises(ClockError):
            Barrier(*args)
    for quantum in (0.0, -0.1, math.inf):
        with pytest.raises(ClockError):
            Barrier(["a"], math.inf, quantum)


def test_grant_0_only_when_every_participant_is_ready():
    b = Barrier(["uav", "ugv", "gcs"], math.inf, wall_start_s=100.0)
    assert not b.started and b.granted_s is None
    assert b.held_by() == ["gcs", "uav", "ugv"]
    assert b.on_ready("uav", ["coopnav/gcs/plan"])
    assert not b.on_ready("uav", ["coopnav/gcs/plan"])  # a repeat
    assert not b.on_ready("stranger")  # logged, ignored
    b.on_ready("ugv")
    assert b.next_grant(101.0) is None
    assert b.held_by() == ["gcs"]
    assert b.held_wall_s(101.5) == pytest.approx(1.5)
    b.on_ready("gcs")
    assert b.next_grant(102.0) == (0.0, {})
    assert b.started and b.granted_s == 0.0 and b.grants == 1
    assert b.next_grant(102.0) is None  # nobody is done yet
    assert b.subscribes["uav"] == ("coopnav/gcs/plan",)


def test_next_grant_when_every_done_reached_the_last_grant():
    b = Barrier(["a", "b"], math.inf)
    ready_all(b)
    assert b.on_done("a", 0.0)
    assert b.next_grant(1.0) is None
    assert b.held_by() == ["b"]
    b.on_done("b", 0.0)
    assert b.next_grant(1.0) == (0.1, {})
    b.on_done("a", 0.1)
    b.on_done("b", 0.05)  # behind the last grant: still holds
    assert b.next_grant(1.0) is None and b.held_by() == ["b"]
    b.on_done("b", 0.1)
    assert b.next_grant(1.0) == (0.2, {})
    for n in range(3, 40):  # grants are multiples of the quantum, without drift
        b.on_done("a", t_(n - 1))
        b.on_done("b", t_(n - 1))
        assert b.next_grant(1.0) == (t_(n), {})
    assert b.granted_s == 3.9 and b.grants == 40


def test_max_speedup_grants_at_once_and_finite_speedup_paces_by_wall_time():
    fast = Barrier(["a"], math.inf)
    ready_all(fast, wall_s=50.0)
    fast.on_done("a", 0.0)
    assert fast.wall_due() is None
    assert fast.next_grant(50.0) == (0.1, {})  # no wall time has passed

    slow = Barrier(["a"], 2.0)  # 0.1 simulated s = 0.05 wall s
    assert slow.wall_due() is None  # grant 0 is not paced
    ready_all(slow, wall_s=50.0)
    slow.on_done("a", 0.0)
    assert slow.pending()
    assert slow.wall_due() == pytest.approx(50.05)
    assert slow.next_grant(50.04) is None
    assert slow.next_grant(50.05) == (0.1, {})
    slow.on_done("a", 0.1)
    assert slow.wall_due() == pytest.approx(50.1)  # from grant 0, not from the last grant
    assert slow.next_grant(50.12) == (0.2, {})  # a little late (less than a round): at once ...
    slow.on_done("a", 0.2)
    assert slow.wall_due() == pytest.approx(50.15)  # ... and the pace is kept
    assert slow.next_grant(51.0) == (0.3, {})  # held for most of a second: at once ...
    slow.on_done("a", 0.3)
    assert slow.wall_due() == pytest.approx(51.05)  # ... and the pace goes on from there, no burst
    assert slow.next_grant(51.04) is None
    stats = slow.stats()
    assert stats.grants == 4 and stats.granted_s == 0.3 and stats.wall_s == pytest.approx(1.0)
    assert stats.grants_per_wall_s == pytest.approx(3.0)


def test_dropping_the_last_holder_releases_the_world():
    b = Barrier(["a", "b", "c"], math.inf)
    ready_all(b)
    b.on_done("a", 0.0)
    b.on_done("b", 0.0)
    assert b.held_by() == ["c"] and b.next_grant(0.0) is None
    assert b.drop("c")
    assert not b.drop("c")  # already dropped
    assert b.live == {"a", "b"}
    assert b.next_grant(0.0) == (0.1, {})
    assert not b.on_done("c", 0.1)  # a late done from the dropped one is ignored
    with pytest.raises(ClockError):
        b.drop("nobody")


def test_a_restarted_participant_holds_the_world_until_it_has_joined_and_counts_on():
    b = Barrier(["fusion", "gcs"], math.inf)
    rejoins = Rejoins(b)
    assert not rejoins.expect("fusion")  # before grant 0 there is nothing to rejoin
    ready_all(b)
    b.on_done("fusion", 0.0, {"coopnav/map/obstacles": 3})
    b.on_done("gcs", 0.0)
    assert b.next_grant(0.0) == (0.1, {"coopnav/map/obstacles": 3})
    assert not rejoins.due("fusion")  # not expected to rejoin
    assert rejoins.expect("fusion") and not rejoins.expect("nobody")
    assert not rejoins.due("fusion")  # gcs is still in the round: its messages uncounted
    b.on_done("gcs", 0.1, {"coopnav/gcs/events": 2})
    assert b.held_by() == ["fusion"] and b.next_grant(0.0) is None  # the world holds
    assert rejoins.due("fusion") and b.sent_by("fusion") == {"coopnav/map/obstacles": 3}
    assert b.totals == {"coopnav/map/obstacles": 3, "coopnav/gcs/events": 2}  # in its join
    b.on_done("fusion", 0.1, {"coopnav/map/obstacles": 4})  # its predecessor's 3, and one
    rejoins.done("fusion")
    assert not rejoins.due("fusion")  # joined
    assert b.next_grant(0.0) == (0.2, {"coopnav/map/obstacles": 4, "coopnav/gcs/events": 2})


def test_dropping_an_unready_participant_lets_grant_0_out():
    b = Barrier(["a", "b"], math.inf)
    b.on_ready("a")
    assert b.next_grant(0.0) is None
    b.drop("b")
    assert b.next_grant(0.0) == (0.0, {})
    b.drop("a")  # nobody left: nothing to clock
    assert b.next_grant(0.0) is None and b.held_by() == [] and not b.pending()


def test_totals_are_cumulative_and_grants_carry_only_changed_streams():
    b = Barrier(["uav", "gcs"], math.inf)
    ready_all(b)
    b.on_done("uav", 0.0, {"coopnav/uav/obstacles": 2, "mavlink/uav/down": 5})
    b.on_done("gcs", 0.0, {"mavlink/uav/up": 1})
    assert b.next_grant(0.0) == (0.1, {"coopnav/uav/obstacles": 2, "mavlink/uav/down": 5,
                                       "mavlink/uav/up": 1})
    b.on_done("uav", 0.1, {"coopnav/uav/obstacles": 3})
    b.on_done("gcs", 0.1, {})
    assert b.next_grant(0.0) == (0.2, {"coopnav/uav/obstacles": 3})
    b.on_done("uav", 0.2, {"coopnav/uav/obstacles": 3})  # unchanged: not in the next grant
    b.on_done("gcs", 0.2)
    assert b.next_grant(0.0) == (0.3, {})
    # one stream reported by two participants adds up
    b.on_done("gcs", 0.3, {"coopnav/uav/obstacles": 1})
    b.on_done("uav", 0.3)
    assert b.next_grant(0.0) == (0.4, {"coopnav/uav/obstacles": 4})
    assert b.totals == {"coopnav/uav/obstacles": 4, "mavlink/uav/down": 5, "mavlink/uav/up": 1}


def test_nonsense_dones():
    b = Barrier(["a"], math.inf)
    assert not b.on_done("a", 0.0)  # before grant 0: ignored
    ready_all(b)
    assert not b.on_done("stranger", 0.0)  # unknown: ignored
    for t_s, sent in ((math.nan, {}), (-1.0, {}), (0.0, {"k": -1}), (0.0, {"k": 1.5}),
                      (0.0, {"k": True})):
        with pytest.raises(ClockError):
            b.on_done("a", t_s, sent)
    b.on_done("a", 0.0, {"k": 3})
    with pytest.raises(ClockError, match="went down"):
        b.on_done("a", 0.0, {"k": 2})
    assert b.totals == {"k": 3}
    assert b.on_done("a", 5.0)  # beyond the last grant: logged, recorded
    assert b.done_s["a"] == 5.0
    b.on_done("a", 0.0)  # going back does not lower the done time
    assert b.done_s["a"] == 5.0


# --------------------------------------------------------------------------- master, in memory


class FakeBus:
    """An in-memory stand-in for fusion.bus.session.Bus: publish delivers synchronously (a JSON copy)
    to every matching subscription and records what was published."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.subs: list[tuple[zenoh.KeyExpr, Callable[[str, dict[str, Any]], None]]] = []
        self.published: list[tuple[str, dict[str, Any]]] = []

    def subscribe(self, key_expr: str, callback: Callable[[str, dict[str, Any]], None]) -> None:
        with self._lock:
            self.subs.append((zenoh.KeyExpr(key_expr), callback))

    def publish(self, key: str, payload: dict[str, Any]) -> None:
        with self._lock:
            self.published.append((key, json.loads(json.dumps(payload))))
        self.deliver(key, json.loads(json.dumps(payload)))

    def deliver(self, key: str, obj: dict[str, Any]) -> None:
        with self._lock:
            targets = [cb for ke, cb in self.subs if ke.intersects(zenoh.KeyExpr(key))]
        for callback in targets:
            callback(key, obj)

    def sent_counts(self) -> dict[str, int]:
        return {}

    def grants(self) -> list[dict[str, Any]]:
        with self._lock:
            return [obj for k, obj in self.published if k == GRANT_KEY]


def say_ready(bus: FakeBus, name: str, subscribes: list[str] | None = None) -> None:
    bus.deliver(f"coopnav/clock/ready/{name}", {"name": name, "subscribes": subscribes or []})


def say_done(bus: FakeBus, name: str, t_s: float, sent: Mapping[str, int] | None = None) -> None:
    bus.deliver(f"coopnav/clock/done/{name}", {"name": name, "t_s": t_s,
                                               "sent": dict(sent or {})})


@pytest.fixture
def fake() -> FakeBus:
    return FakeBus()


def test_master_grants_from_the_callbacks(fake):
    with ClockMaster(fake, ["a", "b"], math.inf) as master:  # type: ignore[arg-type]
        assert not master.started and master.held_by() == ["a", "b"]
        assert master.held_wall_s() >= 0.0
        say_ready(fake, "a", ["coopnav/b/data"])
        say_ready(fake, "b")
        assert fake.grants() == [{"t_s": 0.0, "totals": {}}]
        assert master.started and master.granted_s == 0.0
        assert master.subscribes == {"a": ("coopnav/b/data",), "b": ()}
        say_ready(fake, "a")  # a repeat before its first grant was seen: grant 0 again
        assert fake.grants()[-1] == {"t_s": 0.0, "totals": {}} and master.grants == 1
        say_done(fake, "a", 0.0)
        say_done(fake, "b", 0.0, {"coopnav/b/data": 2})
        assert fake.grants()[-1] == {"t_s": 0.1, "totals": {"coopnav/b/data": 2}}
        say_ready(fake, "a")  # after grant 0 moved on, a repeat changes nothing
        assert len(fake.grants()) == 3
        say_done(fake, "a", 0.1)
        assert master.held_by() == ["b"]
        assert master.drop("b")
        assert fake.grants()[-1] == {"t_s": 0.2, "totals": {}}
        assert master.grants == 3 and master.live == {"a"}


def test_master_counts_malformed_payloads_and_goes_on(fake, caplog):
    with ClockMaster(fake, ["a"], math.inf) as master:  # type: ignore[arg-type]
        fake.deliver("coopnav/clock/ready/a", {"name": "b"})  # name is not the key's
        fake.deliver("coopnav/clock/ready/a", {"name": "a", "subscribes": 3})
        assert not master.started
        say_ready(fake, "a")
        fake.deliver("coopnav/clock/done/a", {"name": "a", "t_s": "soon"})
        say_done(fake, "a", 0.0, {"k": 2})
        say_done(fake, "a", 0.1, {"k": 1})  # a count going down: dropped
        say_done(fake, "stranger", 0.0)  # unknown name: logged, ignored, not malformed
        assert master.malformed == {"coopnav/clock/ready/a": 2, "coopnav/clock/done/a": 2}
        assert master.granted_s == 0.1
        assert "malformed" in caplog.text and "stranger" in caplog.text


def test_master_paces_grants_by_the_wall_clock(fake):
    speedup = 20.0  # 0.1 simulated s every 5 ms of wall time
    with ClockMaster(fake, ["a"], speedup) as master:  # type: ignore[arg-type]
        say_ready(fake, "a")
        start = time.monotonic()
        for n in range(10):
            assert wait_until(lambda: master.granted_s == t_(n)), master
            say_done(fake, "a", t_(n))
        assert master.wait_granted(t_(10), timeout_wall_s=30)
        assert time.monotonic() - start >= 1.0 / speedup - 1e-3
        stats = master.stats()
        assert stats.grants == 11 and stats.wall_s >= 1.0 / speedup - 1e-3


def test_master_close_stops_granting(fake):
    master = ClockMaster(fake, ["a"], 5.0)  # type: ignore[arg-type]
    say_ready(fake, "a")
    master.close()
    master.close()
    say_done(fake, "a", 0.0)
    assert master.granted_s == 0.0
    assert not master.wait_granted(0.1, timeout_wall_s=0.01)


# --------------------------------------------------------------------------- on real zenoh


class Network:
    """Buses on loopback (the first listens on a free port, the others connect to it), the
    clocks, master and participant threads made with it; all closed at teardown."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        self.buses: list[Bus] = []
        self.clocks: list[LockstepClock] = []
        self.masters: list[ClockMaster] = []
        self.runners: list[Runner] = []

    def bus(self) -> Bus:
        if not self.buses:
            config = BusConfig(listen=(self.endpoint,))
        else:
            config = BusConfig(connect=(self.endpoint,))
        bus = Bus(config).open()
        self.buses.append(bus)
        return bus

    def master(self, participants: list[str], speedup: float = math.inf) -> ClockMaster:
        master = ClockMaster(self.bus(), participants, speedup)
        self.masters.append(master)
        return master

    def clock(self, name: str, rejoin: bool = False) -> LockstepClock:
        clock = LockstepClock(self.bus(), name, rejoin)
        self.clocks.append(clock)
        return clock

    def close(self) -> None:
        for clock in self.clocks:
            clock.close()  # a waiting advance returns None
        for runner in self.runners:
            runner.thread.join(timeout=20)
        for master in self.masters:
            master.close()
        for bus in reversed(self.buses):
            bus.close()


Step = Callable[[LockstepClock, float], Mapping[str, int] | None]


class Runner:
    """A participant's main loop in a thread: ready, then advance / step / done until
    ``until_s``; with ``hold_at_s`` it stops calling done from that grant on."""

    def __init__(self, net: Network, clock: LockstepClock, until_s: float,
                 step: Step | None = None, hold_at_s: float | None = None) -> None:
        self.clock, self.until_s, self.step, self.hold_at_s = clock, until_s, step, hold_at_s
        self.times: list[float] = []
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name=f"runner-{clock.name}",
                                       daemon=True)
        net.runners.append(self)

    def start(self) -> "Runner":
        self.thread.start()
        return self

    def _run(self) -> None:
        try:
            self.clock.ready()
            while (t := self.clock.advance()) is not None:
                self.times.append(t)
                sent = self.step(self.clock, t) if self.step else None
                if self.hold_at_s is not None and t >= self.hold_at_s - 1e-9:
                    return  # stops calling done: holds the world
                self.clock.done(t, sent)
                if t >= self.until_s - 1e-9:
                    return
        except BaseException as exc:  # reported by join()
            self.error = exc

    def join(self, timeout_s: float = 45.0) -> None:
        self.thread.join(timeout=timeout_s)
        assert not self.thread.is_alive(), \
            f"{self.clock.name} still running at {self.clock.now_s}, waiting for " \
            f"{self.clock.waiting_for()}"
        if self.error is not None:
            raise self.error


@pytest.fixture
def net() -> Iterator[Network]:
    network = Network()
    try:
        yield network
    finally:
        network.close()


def test_three_participants_step_50_quanta_at_max_speed(net):
    names = ["uav", "ugv", "fusion"]
    master = net.master(names)
    runners = [Runner(net, net.clock(name), until_s=t_(50)).start() for name in names]
    for runner in runners:
        runner.join()
    expected = [t_(n) for n in range(51)]
    for runner in runners:
        assert runner.times == expected
    assert master.wait_granted(t_(51), timeout_wall_s=30)  # every done(5.0) arrived
    assert master.grants == 52 and master.held_by() == sorted(names)  # all behind 5.1
    assert master.malformed == {}
    stats = master.stats()
    assert stats.grants == 52 and stats.wall_s > 0


def test_messages_are_handled_from_the_next_quantum_in_order(net):
    """uav sends 0-2 scans per quantum (and counts a MAVLink stream), gcs one event per quantum;
    fusion (and uav itself, on its own key) handle each message exactly one quantum after it
    was sent, in a fixed order."""
    master = net.master(["uav", "gcs", "fusion"])
    uav, gcs, fusion = net.clock("uav"), net.clock("gcs"), net.clock("fusion")
    seen: dict[str, list[tuple[float, str, dict[str, Any]]]] = {"uav": [], "fusion": []}

    def recorder(clock: LockstepClock, into: list[tuple[float, str, dict[str, Any]]]):
        def handle(key: str, obj: dict[str, Any]) -> None:
            assert clock.now_s is not None
            into.append((clock.now_s, key, obj))
        return handle

    fusion.subscribe("coopnav/*/obstacles", recorder(fusion, seen["fusion"]))
    fusion.subscribe("coopnav/gcs/events", recorder(fusion, seen["fusion"]))
    uav.subscribe("coopnav/uav/obstacles", recorder(uav, seen["uav"]))
    mavlink_sent = {"n": 0}
    expected_up: list[tuple[float, int]] = []
    sent_before: dict[float, int] = {}

    def uav_step(clock: LockstepClock, t: float) -> Mapping[str, int]:
        n = round(t / Q)
        for j in range(n % 3):
            clock._bus.publish("coopnav/uav/obstacles", {"t": t, "j": j})
        mavlink_sent["n"] += n % 2  # as if it sent n % 2 MAVLink messages
        sent_before[round(t + Q, 9)] = mavlink_sent["n"]
        return {"mavlink/uav/up": mavlink_sent["n"]}

    def gcs_step(clock: LockstepClock, t: float) -> None:
        clock._bus.publish("coopnav/gcs/events", {"t": t})
        expected_up.append((t, clock.expected("mavlink/uav/up")))

    until = t_(50)
    runners = [Runner(net, uav, until, uav_step).start(), Runner(net, gcs, until, gcs_step).start(),
               Runner(net, fusion, until).start()]
    for runner in runners:
        runner.join()

    sent_scans = [(t_(n), j) for n in range(50) for j in range(n % 3)]  # before the last
    for who in ("fusion", "uav"):
        scans = [(now, obj) for now, key, obj in seen[who] if key == "coopnav/uav/obstacles"]
        assert [(obj["t"], obj["j"]) for _, obj in scans] == sent_scans  # all, in order
        assert all(now == round(obj["t"] + Q, 9) for now, obj in scans)  # the next quantum
    events = [(now, obj) for now, key, obj in seen["fusion"] if key == "coopnav/gcs/events"]
    assert [obj["t"] for _, obj in events] == [t_(n) for n in range(50)]
    assert all(now == round(obj["t"] + Q, 9) for now, obj in events)
    # within one advance: sorted by key (events before obstacles), FIFO within a key
    for now in {now for now, _, _ in seen["fusion"]}:
        keys = [key for at, key, _ in seen["fusion"] if at == now]
        assert keys == sorted(keys)
    # the MAVLink stream's expected count is what uav had sent before that quantum
    for t, count in expected_up:
        assert count == sent_before.get(t, 0), t
    assert master.wait_granted(t_(51), timeout_wall_s=30)  # the dones for 5.0 are in
    assert master.totals["coopnav/uav/obstacles"] == len(sent_scans) + 50 % 3  # with t = 5.0
    # only what was sent in the last quantum (t = 5.0: 2 scans, 1 event) may still be queued
    queued = fusion.queued()
    assert queued.get("coopnav/uav/obstacles", 0) <= 2 and queued.get("coopnav/gcs/events", 0) <= 1


def test_a_participant_that_stops_holds_the_world_until_dropped(net):
    master = net.master(["a", "b", "c"])
    a, b = Runner(net, net.clock("a"), t_(30)), Runner(net, net.clock("b"), t_(30))
    c = Runner(net, net.clock("c"), t_(30), hold_at_s=t_(10))
    for runner in (a, b, c):
        runner.start()
    c.join()  # c returned at grant 10 without its done
    assert wait_until(lambda: master.held_by() == ["c"]), master
    assert master.granted_s == t_(10)
    assert wait_until(lambda: a.clock.granted_s == t_(10) and b.clock.granted_s == t_(10))
    assert a.times[-1] == t_(10) and b.times[-1] == t_(10)
    assert master.held_wall_s() >= 0.0
    assert master.drop("c")
    for runner in (a, b):
        runner.join()
        assert runner.times == [t_(n) for n in range(31)]
    assert master.held_by() in ([], ["a"], ["b"], ["a", "b"])  # the last grant may be out
    assert master.wait_granted(t_(31), timeout_wall_s=30)


def test_paced_run_on_zenoh_follows_the_wall_clock(net):
    speedup = 10.0  # 1 simulated s takes at least 0.1 wall s
    master = net.master(["a", "b"], speedup)
    runners = [Runner(net, net.clock(name), t_(10)).start() for name in ("a", "b")]
    for runner in runners:
        runner.join()
        assert runner.times == [t_(n) for n in range(11)]
    assert master.wait_granted(t_(11), timeout_wall_s=30)
    assert master.stats().wall_s >= 1.1 / speedup - 1e-3


def test_a_restarted_participant_rejoins_skips_what_it_missed_and_counts_on(net):
    """fusion publishes a message a quantum and gcs handles each; fusion's first clock is
    closed mid-run (its process ended) and a new one of the same name rejoins: the world
    holds for it, it takes no grant before its join, and gcs goes on handling its messages,
    counted on from the first one's, each a quantum after it was sent."""
    master = net.master(["fusion", "gcs"])
    got: list[tuple[float, int]] = []
    gcs = net.clock("gcs")
    gcs.subscribe("test/fusion/map", lambda key, obj: got.append((gcs.now_s, obj["n"])))

    def publish(clock: LockstepClock, t: float) -> None:
        clock._bus.publish("test/fusion/map", {"n": round(t * 10)})

    first = net.clock("fusion")
    Runner(net, gcs, until_s=t_(30)).start()
    Runner(net, first, until_s=t_(10), step=publish).start().join()
    first.close()
    assert wait_until(lambda: master.granted_s == t_(11) and master.held_by() == ["fusion"])
    assert master.expect_rejoin("fusion")
    second = net.clock("fusion", rejoin=True)
    new = Runner(net, second, until_s=t_(30), step=publish).start()
    new.join()
    assert new.times[0] == t_(11)  # the world held: it joins at the grant it missed
    assert wait_until(lambda: len(got) >= 11 + len(new.times) - 1)
    handled = {n: t for t, n in got}
    assert sorted(handled) == list(range(30))  # every message once, none lost, none twice
    assert all(abs(t - (n + 1) * Q) < 1e-6 for n, t in handled.items())
    assert master.malformed == {}
