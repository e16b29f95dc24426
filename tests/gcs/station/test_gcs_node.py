"""The ground station's shell: its bus payloads, the MAVLink mirror, the map inbox, the link
watch, and its command line."""

from __future__ import annotations

import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from fusion.mapping.features import Feature
from fusion.bus.schemas import validate
from fusion.bus.codecs import map_to_json
from gcs.station.missionrecords import MissionEvent
from gcs.planner.targets import ConeCTarget
from gcs.station.messages import (event_to_json, mavlink_key, mavlink_to_json, plan_to_json,
                          roadmap_to_json)
from gcs.station.node import MirroredLink, Publisher
from gcs.station.core import LINK_LOSS_S, GcsError, LinkWatch, MapInbox, vehicle_names
from gcs.planner.records import Plan
from gcs.planner.roadmap import Roadmap
from vehicles.mavlink import mavlink
from vehicles.scenario import load_scenario

MAV = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)


def _msgs():
    yield mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GROUND_ROVER,
                                            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 10, 4, 3)
    yield mavlink.MAVLink_statustext_message(6, b"Mission: 4 items")
    yield mavlink.MAVLink_command_long_message(2, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0,
                                               math.nan, math.nan, math.nan, 2.0)
    yield mavlink.MAVLink_global_position_int_message(1000, 350841000, -1066198000, 1600000,
                                                      0, 1, 2, 3, 9000)


@pytest.mark.parametrize("msg", list(_msgs()), ids=lambda m: m.get_type())
def test_mirrored_mavlink_messages_match_their_schema(msg):
    msg.pack(MAV)
    obj = mavlink_to_json(12.5, "in", "ugv", 2, msg)
    validate("mavlink", obj)
    assert obj["name"] == msg.get_type() and obj["src_system"] == 2
    assert mavlink_key(2, obj["name"]) == f"coopnav/gcs/mavlink/2/{msg.get_type()}"
    if msg.get_type() == "COMMAND_LONG":
        assert obj["fields"]["param4"] is None and obj["fields"]["param7"] == 2.0
    if msg.get_type() == "STATUSTEXT":
        assert obj["fields"]["text"] == "Mission: 4 items"


def test_plans_roadmaps_and_events_match_their_schemas():
    plan = Plan(np.array([[0.5, 0.5], [2.0, 1.0], [2.2, 4.5]]), (2,), True,
                roadmap_nodes=10, roadmap_edges=30)
    obj = plan_to_json(3.0, "adp", 0, plan, 4.2, 7)
    validate("plan", obj)
    assert obj["path"][1] == [2.0, 1.0] and obj["velocity"] is None
    validate("plan", plan_to_json(3.0, "potential", 1, Plan(plan.path_m, (2,), True,
                                                             (0.1, -0.2)), 0.1, 7))
    cone = ConeCTarget(4, (3.0, 3.0), 0.5, math.pi / 2, 0.4, 0.3, 0.375, 0.8)
    pursuit = plan_to_json(3.0, "adp", 4, Plan(plan.path_m, (), True, pursuit=4,
                                               ctargets=(cone,)), 2.0, 7)
    validate("plan", pursuit)
    assert pursuit["pursuit"] == 4 and pursuit["ctargets"][0]["id"] == 4
    assert len(pursuit["ctargets"][0]["outline"]) > 8
    roadmap = Roadmap((2.0, 2.0), 0.15)
    roadmap.edge_free[:] = True
    obj = roadmap_to_json(1.0, roadmap)
    validate("roadmap", obj)
    assert 2 * len(obj["edges"]) == len(roadmap.src)  # each free pair once
    for kind, data, level in (("goal", {"goal": 1, "mission_time_s": 20.0}, "info"),
                              ("link_lost", {"vehicle": "ugv"}, "warning"),
                              ("end", {"status": "failed", "stalled_at_m": [1.0, 2.0]},
                               "warning"),
                              ("end", {"status": "succeeded"}, "info")):
        obj = event_to_json(MissionEvent(5.0, kind, "text", data))
        validate("event", obj)
        assert obj["level"] == level and obj["data"] == data


class FakeBus:
    def __init__(self):
        self.sent = []

    def publish(self, key, payload):
        self.sent.append((key, payload))


class FakeLink:
    def __init__(self, incoming):
        self.incoming = list(incoming)
        self.sent = []

    def now(self):
        return 1.0

    def send(self, msg):
        self.sent.append(msg)

    def recv(self, timeout_s):
        return self.incoming.pop(0) if self.incoming else None

    def close(self):
        pass


def test_the_mirror_puts_every_message_both_ways_on_its_key():
    bus = FakeBus()
    publisher = Publisher(bus, lambda: 0.0)
    heartbeat, text = list(_msgs())[:2]
    for m in (heartbeat, text):
        m.pack(MAV)
    link = MirroredLink(FakeLink([heartbeat]), publisher.mirror_for("ugv"))
    link.client = SimpleNamespace(sysid=None)  # not locked onto a vehicle yet
    assert link.recv(0.1) is heartbeat and link.recv(0.1) is None
    link.client.sysid = 2
    link.send(text)
    (k_in, p_in), (k_out, p_out) = bus.sent
    assert k_in == "coopnav/gcs/mavlink/2/HEARTBEAT" and p_in["direction"] == "in"
    assert k_out == "coopnav/gcs/mavlink/2/STATUSTEXT" and p_out["direction"] == "out"
    assert p_in["vehicle"] == p_out["vehicle"] == "ugv"


def test_a_malformed_map_is_dropped_and_the_last_good_one_kept():
    inbox = MapInbox()
    good = map_to_json(2.0, "kalman", 1, 10, 0,
                       [Feature(0, np.array([1.0, 2.0]), np.eye(2) * 1e-3, 4, ("uav",))])
    inbox.on_map("coopnav/map/obstacles", good)
    inbox.on_map("coopnav/map/obstacles", {**good, "features": [{"x_m": "east"}]})
    inbox.on_map("coopnav/map/obstacles", {"stamp_s": 3.0})
    snap = inbox.snapshot()
    assert inbox.malformed == 2 and snap.version == 1
    assert snap.points_m.tolist() == [[1.0, 2.0]] and snap.covariances_m2.shape == (1, 2, 2)


def test_the_link_watch_reports_each_loss_and_return_once():
    state = SimpleNamespace(last_heartbeat_s=0.0)
    watch = LinkWatch({"ugv": SimpleNamespace(state=state)})
    assert watch.update(1.0) == [] and watch.update(LINK_LOSS_S - 0.1) == []
    lost_s = LINK_LOSS_S + 0.5
    assert watch.update(lost_s) == [("ugv", True)] and watch.update(lost_s + 0.5) == []
    state.last_heartbeat_s = lost_s + 1.0
    assert watch.update(lost_s + 1.1) == [("ugv", False)] and watch.lost == set()


def test_the_vehicles_are_checked_against_the_scenario():
    paper = load_scenario("paper")
    assert vehicle_names(paper, {"ugv": "udpin:0.0.0.0:1", "uav": "udpin:0.0.0.0:2"}) == \
        ("ugv", "uav")
    assert vehicle_names(paper, {"ugv": "udpin:0.0.0.0:1"}) == ("ugv", None)
    with pytest.raises(GcsError, match="has no vehicle 'car'"):
        vehicle_names(paper, {"car": "udpin:0.0.0.0:1"})
    with pytest.raises(GcsError, match="--vehicle ugv=CONNECTION is required"):
        vehicle_names(paper, {"uav": "udpin:0.0.0.0:1"})


@pytest.mark.parametrize("args, message", [
    (["--vehicle", "ugv"], "argument --vehicle: expected NAME=CONNECTION"),
    (["--vehicle", "car=udpin:127.0.0.1:0"], "--vehicle car: the scenario has no vehicle"),
    (["--vehicle", "ugv=udpin:127.0.0.1:0", "--planner", "best"], "argument --planner"),
    (["--vehicle", "ugv=nonsense:x", "--connect-timeout", "0.5"], "nonsense:x"),
])
def test_bad_gcs_arguments_are_one_line(args, message):
    done = subprocess.run([sys.executable, "-m", "sitl", "gcs", "--scenario", "paper", *args],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert message in last and "Traceback" not in done.stderr
