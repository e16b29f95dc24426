"""One simulated vehicle's per-step shortcuts: each gives what the full computation gives."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.station.mavclient import ClientGroup
from sitl.vehicle.autopilot.records import GuidedTarget
from sitl.sim.harness import Harness
from sitl.vehicle.simvehicle import CONTACT_CLEAR_M, FreeDisk
from vehicles.mavlink import RoverMode


def test_nav_follows_every_new_state(paper):
    rover = Harness(paper).vehicles["ugv"]
    first = rover.nav()
    assert rover.nav() is first  # the same state: the same navigation state
    rover.state = replace(rover.state, x_m=3.0, speed_mps=0.2)
    nav = rover.nav()
    assert nav.pos_enu_m[0] == 3.0 and nav.vel_enu_mps[0] != 0.0 and nav is not first


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 10.0), st.floats(0.0, 10.0), st.floats(0.0, 10.0), st.floats(0.0, 10.0))
def test_free_disk_never_hides_an_obstacle(paper, x0, y0, x, y):
    rover = Harness(paper).vehicles["ugv"]
    rover.free_disk = FreeDisk(x0, y0, rover.obstacles.clearance_bound_m(x0, y0))  # from before
    reach = rover.spec.radius_m + CONTACT_CLEAR_M
    if rover._clear_of_obstacles(x, y):
        assert rover.obstacles.colliding(x, y, reach) == ()


def test_a_rover_moved_into_an_obstacle_collides(paper):
    h = Harness(paper)
    rover = h.vehicles["ugv"]
    rover.autopilot.armed, rover.autopilot.mode = True, RoverMode.GUIDED
    rover.autopilot.guided = GuidedTarget(target_enu_m=(0.5, 3.0, 0.0))
    for _ in range(10):  # driving in the open: the free disk covers it
        rover.step()
    assert rover.free_disk.radius_m > 0.5 and not rover.collisions
    rover.state = replace(rover.state, x_m=1.8, y_m=1.2)  # 0.3 m west of rectangle 0
    rover.autopilot.guided = GuidedTarget(target_enu_m=(3.0, 1.2, 0.0))
    while not rover.collisions and rover.t_s < 30.0:
        rover.step()
    assert len(rover.collisions) == 1 and rover.collisions[0].obstacles == (0,)
    assert rover.autopilot.mode is RoverMode.HOLD


def test_client_state_is_rebuilt_only_when_telemetry_changed_it(paper):
    h = Harness(paper)
    _, clients = ClientGroup.connect({n: h.link(n) for n in ("uav", "ugv")}, 5.0)
    ugv = clients["ugv"]
    ugv.poll(1.0)
    before = ugv.state
    assert ugv.state is before  # nothing arrived in between
    ugv.poll(0.5)
    after = ugv.state
    assert after is not before and after.pos_ned_m is not None
    assert np.allclose(after.pos_enu_m[:2], paper.vehicles["ugv"].start_m, atol=0.01)
