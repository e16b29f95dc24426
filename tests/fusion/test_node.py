"""The fusion node with real processes and real zenoh sessions on loopback: both SITL vehicles
fly a short pass, the node publishes a fused map, and a malformed payload is counted; a
vehicle's target detections come back as tracks, on the wall clock and on the lockstep clock."""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

from vehicles.clock import SimClock
from vehicles.geometry import ObstacleField
from vehicles.scenario import VehicleKind
from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.clock.participant import LockstepClock
from fusion.bus.schemas import MAP_KEY, TRACKS_KEY, TRUTH_TARGETS_KEY, SchemaError, validate
from fusion.bus.codecs import detections_key, detections_to_json, truth_targets_to_json
from gcs.station.link import EndpointLink
from gcs.station.mavclient import ClientGroup, VehicleClient
from gcs.station.missionitems import waypoints_from_enu
from fusion.clock.master import ClockMaster
from sitl.run.launcher import coopnav_argv, free_port, sitl_argv
from vehicles.detection import TargetScan

pytestmark = pytest.mark.integration

SPEEDUP = 10.0
SIGMA = {"uav": 0.15, "ugv": 0.05}


class Latest:
    """What the test hears on the bus; every payload the processes send is checked against
    its schema (the malformed ones the test injects itself are set aside)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.map = None
        self.scans = {"uav": 0, "ugv": 0}
        self.poses = {"uav": 0, "ugv": 0}
        self.invalid: list[str] = []
        self.injecting = False

    def check(self, kind, obj):
        try:
            validate(kind, obj)
            return True
        except SchemaError as exc:
            if not self.injecting:
                self.invalid.append(str(exc))
            return False

    def on_map(self, key, obj):
        if self.check("map", obj):
            with self.lock:
                self.map = obj

    def on_scan(self, key, obj):
        if key != "coopnav/map/obstacles" and self.check("scan", obj):
            with self.lock:
                self.scans[obj["vehicle"]] += 1

    def on_pose(self, key, obj):
        if self.check("pose", obj):
            with self.lock:
                self.poses[obj["vehicle"]] += 1


def wait(condition, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def test_fusion_node_maps_both_vehicles_scans(paper, processes):
    zport = free_port(socket.SOCK_STREAM)
    endpoint = f"tcp/127.0.0.1:{zport}"
    clock = SimClock(SPEEDUP, time.time())
    processes.start("fusion", coopnav_argv("fusion", "--zenoh-listen", endpoint, "--speedup",
                                           f"{SPEEDUP:g}", "--epoch", repr(clock.epoch_wall_s)))
    ports = {"uav": free_port(), "ugv": free_port()}
    for name, kind, sysid in (("uav", VehicleKind.QUADROTOR, 1), ("ugv", VehicleKind.ROVER, 2)):
        processes.start(name, sitl_argv(kind, "paper", sysid, f"udpout:127.0.0.1:{ports[name]}",
                                        SPEEDUP, clock.epoch_wall_s,
                                        extra=("--zenoh-connect", endpoint)))
    latest = Latest()
    group = ClientGroup()
    links = [EndpointLink(f"udpin:127.0.0.1:{ports[n]}", clock) for n in ("uav", "ugv")]
    with Bus(BusConfig(connect=(endpoint,))) as bus:
        try:
            bus.subscribe("coopnav/map/obstacles", latest.on_map)
            bus.subscribe("coopnav/*/obstacles", latest.on_scan)
            bus.subscribe("coopnav/truth/*/pose", latest.on_pose)
            uav, ugv = (VehicleClient(l, sysid=i, group=group) for l, i in zip(links, (1, 2)))
            uav.wait_heartbeat(60.0)
            ugv.wait_heartbeat(60.0)
            origin = paper.world.origin
            uav.upload_mission(waypoints_from_enu(origin, [(2.6, 1.8), (3.2, 6.2)], 2.0))
            ugv.upload_mission(waypoints_from_enu(origin, [(1.0, 1.2), (1.55, 1.2)], 0.0))
            uav.take_off_to(2.0)
            ugv.arm()
            uav.set_mode("AUTO")
            ugv.set_mode("AUTO")
            group.wait_until(lambda: set(uav.state.reached) >= {1, 2}
                             and set(ugv.state.reached) >= {1, 2}, 120.0, "the pass")
            uav.poll(2.0)  # a little more of both vehicles' scans

            def has_both():
                with latest.lock:
                    m = latest.map
                return m is not None and any("ugv" in f["sources"] for f in m["features"]) \
                    and any("uav" in f["sources"] for f in m["features"])

            assert wait(has_both, 20.0), latest.map and len(latest.map["features"])
            with latest.lock:
                fused = latest.map
            assert latest.scans["uav"] > 0 and latest.scans["ugv"] > 0  # both on the bus
            assert latest.poses["uav"] > 0 and latest.poses["ugv"] > 0
            assert latest.invalid == []  # everything sent matches its schema
            field = ObstacleField(paper.obstacles)
            pts = np.array([[f["x_m"], f["y_m"]] for f in fused["features"]])
            d = field.boundary_distances_m(pts)
            # within 3 sigma of the coarsest sensor that measured it
            sigma = np.array([max(SIGMA[s] for s in f["sources"]) for f in fused["features"]])
            assert np.all(d <= 3 * sigma), sorted(zip(d / sigma, d))[-5:]
            # a malformed payload is counted and the node keeps publishing
            stamp = fused["stamp_s"]
            latest.injecting = True
            bus.session.put("coopnav/uav/obstacles", b"\xff\xfe not json")
            bus.publish("coopnav/ugv/obstacles", {"vehicle": "ugv", "seq": "seven"})
            assert wait(lambda: latest.map["malformed"] >= 2 and latest.map["stamp_s"] > stamp,
                        20.0), latest.map["malformed"]
        finally:
            for link in links:
                link.close()
    fusion = processes.processes[0]
    assert fusion.stop() == 0
    log = fusion.log_path.read_text()
    assert "Traceback" not in log and "dropped a payload" in log


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_fusion_node_ends_cleanly_on_signals(processes, sig):
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    heard = threading.Event()
    with Bus(BusConfig(listen=(endpoint,))) as bus:  # subscribed before the node connects
        bus.subscribe("coopnav/map/obstacles", lambda key, obj: heard.set())
        node = processes.start("fusion", coopnav_argv("fusion", "--zenoh-connect", endpoint))
        assert heard.wait(60.0)  # it publishes an empty map from the start
    os.kill(node.pid, sig)
    assert node.popen.wait(15) == 0
    assert "Traceback" not in node.log_path.read_text()


def a_look(seq: int, stamp_s: float, x_m: float) -> TargetScan:
    """A look of the UGV's forward sensor detecting one target at (x_m, 3.0)."""
    return TargetScan("ugv", "forward_range", seq, stamp_s, (1.5, 3.0, 0.0, 0.0), 0.05,
                      (0.75, math.radians(45.0)), np.array([[x_m, 3.0]]))


class Tracks:
    """Every tracks payload heard, each checked against its schema (the test's own malformed
    payloads are on another key)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.payloads: list[dict] = []
        self.maps = 0
        self.invalid: list[str] = []

    def on_tracks(self, key, obj):
        try:
            validate("tracks", obj)
        except SchemaError as exc:
            self.invalid.append(str(exc))
            return
        with self.lock:
            self.payloads.append(obj)

    def on_map(self, key, obj):
        with self.lock:
            self.maps += 1

    def first(self, condition):
        with self.lock:
            return next((p for p in self.payloads if condition(p)), None)


def test_fusion_node_tracks_a_vehicles_detections(processes):
    """Ten looks of the UGV at a target moving at 0.05 m/s make one confirmed track on
    coopnav/map/targets; the SITL truth on coopnav/truth/targets (which the node's subscription
    matches) is passed over; a malformed look is counted and the node goes on."""
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    clock = SimClock(SPEEDUP, time.time())
    node = processes.start("fusion", coopnav_argv("fusion", "--zenoh-listen", endpoint,
                                                  "--speedup", f"{SPEEDUP:g}", "--epoch",
                                                  repr(clock.epoch_wall_s)))
    heard = Tracks()
    with Bus(BusConfig(connect=(endpoint,))) as bus:
        bus.subscribe(TRACKS_KEY, heard.on_tracks)
        bus.subscribe(MAP_KEY, heard.on_map)
        assert wait(lambda: heard.maps > 0, 60.0)  # up: its first map goes out at once
        assert heard.first(lambda p: True) is None  # no tracks before a look
        t0 = clock.now()
        for seq in range(10):  # 0.2 s apart, the last 0.2 s ago
            bus.publish(detections_key("ugv"),
                        detections_to_json(a_look(seq, t0 - 2.0 + 0.2 * seq, 2.0 + 0.01 * seq)))
        bus.publish(TRUTH_TARGETS_KEY, truth_targets_to_json(t0, [[2.1, 3.0]], [[0.05, 0.0]],
                                                             [0.1]))

        def tracked(p):
            return p["scans_applied"] == 10 and len(p["tracks"]) == 1

        assert wait(lambda: heard.first(tracked) is not None, 20.0), heard.payloads[-3:]
        obj = heard.first(tracked)
        (track,) = obj["tracks"]
        assert track["id"] == 1 and track["sources"] == ["ugv"] and track["hits"] == 10
        assert abs(track["x_m"] - 2.1) < 0.3 and abs(track["y_m"] - 3.0) < 0.1
        assert obj["detections_applied"] == 10 and obj["malformed"] == 0
        assert obj["stamp_s"] >= track["last_seen_s"] == pytest.approx(t0 - 0.2)
        # a malformed look, and a payload that is no JSON: counted, and the node goes on
        stamp = heard.payloads[-1]["stamp_s"]
        bus.publish(detections_key("uav"), {"vehicle": "uav", "seq": "seven"})
        bus.session.put(detections_key("uav"), b"\xff\xfe not json")
        assert wait(lambda: heard.first(lambda p: p["malformed"] >= 2 and p["stamp_s"] > stamp)
                    is not None, 20.0), heard.payloads[-1]
        assert heard.payloads[-1]["scans_applied"] == 10  # nothing else was applied
        stamps = [p["stamp_s"] for p in heard.payloads]
        assert all(b - a >= 1.0 - 1e-6 for a, b in zip(stamps, stamps[1:]))  # once a second
        assert heard.invalid == []
    assert node.stop() == 0
    log = node.log_path.read_text()
    assert "Traceback" not in log and "dropped a payload on coopnav/uav/targets" in log


def test_fusion_node_tracks_on_the_lockstep_clock(processes):
    """The node as a participant of a lockstep run (a master and a UGV here, in the test): the
    UGV's looks of each round are tracked from the next, and the tracks go out once a simulated
    second, stamped at the round they were made in, from the first look on; the UGV, which
    subscribes them, waits for each, so the world holds unless the node's second subscription
    and its output are in the round."""
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    heard: list[tuple[float, dict]] = []
    with Bus(BusConfig(listen=(endpoint,))) as master_bus, \
            Bus(BusConfig(connect=(endpoint,))) as ugv_bus:
        master = ClockMaster(master_bus, ["fusion", "ugv"], math.inf)
        ugv = LockstepClock(ugv_bus, "ugv")
        try:
            node = processes.start("fusion", coopnav_argv("fusion", "--zenoh-connect", endpoint,
                                                          "--clock", "lockstep"))
            ugv.subscribe(TRACKS_KEY, lambda key, obj: heard.append((ugv.now_s, obj)))
            ugv.ready()
            deadline = time.monotonic() + 90.0
            looks = 0
            while not heard or heard[-1][1]["stamp_s"] < 3.0 - 1e-9:
                t = ugv.advance(lambda: time.monotonic() > deadline)
                assert t is not None, (ugv.waiting_for(), heard[-1:])
                if looks < 10:  # rounds 0.0 .. 0.9
                    ugv_bus.publish(detections_key("ugv"),
                                    detections_to_json(a_look(looks, t, 2.0 + 0.01 * looks)))
                    looks += 1
                elif looks == 10:
                    ugv_bus.publish(detections_key("ugv"), {"vehicle": "ugv", "seq": "ten"})
                    looks += 1
                ugv.done(t)
        finally:
            ugv.close()
            master.close()
    for _, obj in heard:
        validate("tracks", obj)
    stamps = [obj["stamp_s"] for _, obj in heard]
    assert stamps == pytest.approx([0.0, 1.0, 2.0, 3.0], abs=1e-9)
    # each heard in the round after the one the node made it in
    assert [at for at, _ in heard] == pytest.approx([0.2, 1.2, 2.2, 3.2], abs=1e-9)
    first, second = heard[0][1], heard[1][1]
    assert first["tracks"] == [] and first["scans_applied"] == 1
    # at 1.0 the node had the looks of rounds 0.0 .. 0.9 and the malformed one of 1.0
    assert second["scans_applied"] == 10 and second["malformed"] == 1
    (track,) = second["tracks"]
    assert track["id"] == 1 and track["hits"] == 10 and track["last_seen_s"] == \
        pytest.approx(0.9)
    assert abs(track["x_m"] - 2.1) < 0.1 and abs(track["vx_mps"] - 0.1) < 0.1
    assert node.stop() == 0
    assert "Traceback" not in node.log_path.read_text()
