"""The sensors of a vehicle coopnav does not simulate: the same readings as a simulated
vehicle's from the same pose, the pose from a vehicle's own messages, contacts counted once."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicles.frames import enu_to_geodetic, yaw_enu_to_heading
from vehicles.geometry import ObstacleField
from vehicles.mavlink import mavlink
from sitl.sensors.follow import FollowedVehicle, PoseSource
from sitl.sim.harness import Harness
from sitl.vehicle.sensing import ContactWatch, Sensing, vehicle_rng


def test_the_sensors_read_what_the_simulated_vehicle_reads_from_the_same_pose(paper):
    harness = Harness(paper)
    harness.run_for(1.0)
    for name, vehicle in harness.vehicles.items():
        scans = vehicle.take_scans()
        sysid = vehicle.autopilot.config.sysid
        sensing = Sensing(paper.vehicles[name], paper, vehicle_rng(paper.mission.seed, sysid))
        for scan in scans:
            again = sensing.scan(scan.stamp_s, scan.pose)
            assert np.array_equal(again.points_m, scan.points_m) and again.seq == scan.seq


def _msg(msg):
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=2, srcComponent=1)
    return msg


def test_the_pose_comes_from_simstate_where_sent_else_the_position_reports(paper):
    origin = paper.world.origin
    lat, lon, _ = enu_to_geodetic(origin, 2.0, 3.0)
    heading = yaw_enu_to_heading(math.radians(30.0))
    follow = FollowedVehicle("ugv", origin, ground=True)
    report = _msg(mavlink.MAVLink_global_position_int_message(
        0, int(round(lat * 1e7)), int(round(lon * 1e7)), 1600000, 1600000, 0, 0, 0,
        int(math.degrees(heading) * 100)))
    pose = follow.take(report, 1.0)
    assert pose.source is PoseSource.REPORTS
    assert pose.pose[:3] == pytest.approx((2.0, 3.0, 0.0), abs=0.02)
    assert pose.pose[3] == pytest.approx(math.radians(30.0), abs=0.01)
    lat2, lon2, _ = enu_to_geodetic(origin, 4.0, 1.0)
    truth = _msg(mavlink.MAVLink_simstate_message(0, 0, heading, 0, 0, 0, 0, 0, 0,
                                                  int(round(lat2 * 1e7)),
                                                  int(round(lon2 * 1e7))))
    pose = follow.take(truth, 1.1)
    assert pose.source is PoseSource.SIMSTATE and pose.pose[:2] == pytest.approx((4.0, 1.0),
                                                                               abs=0.02)
    assert follow.take(report, 1.2) is None  # the simulator's truth wins while it comes
    assert follow.take(report, 3.0).source is PoseSource.REPORTS
    nofix = _msg(mavlink.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert follow.take(nofix, 4.0) is None and follow.rejected == 1


def test_a_contact_counts_once_even_between_two_reports(paper):
    watch = ContactWatch(ObstacleField(paper.obstacles), 0.15)
    # obstacle 0: the rectangle centred (2.6, 1.2), 1.0 x 0.6; a jump across its south edge
    assert watch.update(0.0, 2.6, 0.5) is None
    contact = watch.update(0.5, 2.6, 1.2)  # a report 0.7 m on: the segment is checked
    assert contact is not None and contact.obstacles == (0,) and contact.pos_m[1] < 1.0
    assert watch.update(1.0, 2.6, 1.3) is None and len(watch.contacts) == 1
    watch.update(1.5, 2.6, 0.5)
    assert watch.update(2.0, 2.6, 0.95) is not None and len(watch.contacts) == 2
