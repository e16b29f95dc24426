"""The fusion node with real processes and real zenoh sessions on loopback: both SITL vehicles
fly a short pass, the node publishes a fused map, and a malformed payload is counted."""

from __future__ import annotations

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
from fusion.bus import Bus, BusConfig
from fusion.schemas import SchemaError, validate
from gcs.station.link import EndpointLink
from gcs.station.mavclient import ClientGroup, VehicleClient, waypoints_from_enu
from sitl.system.launcher import coopnav_argv, free_port, sitl_argv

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
    node = processes.start("fusion", coopnav_argv("fusion", "--zenoh-listen", endpoint))
    heard = threading.Event()
    with Bus(BusConfig(connect=(endpoint,))) as bus:
        bus.subscribe("coopnav/map/obstacles", lambda key, obj: heard.set())
        assert heard.wait(20.0)  # it publishes an empty map from the start
    os.kill(node.pid, sig)
    assert node.popen.wait(15) == 0
    assert "Traceback" not in node.log_path.read_text()
