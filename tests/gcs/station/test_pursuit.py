"""gcs.station.pursuit: the mission's book of target tracks, and what it tells the planner."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.bus.tracks import Track
from gcs.station.missionrecords import MissionRecord, MissionRecorder, TrackSnapshot
from gcs.planner.targets import TargetMotion
from gcs.station.pursuit import TargetBook


def track(track_id, xy, v=(0.0, 0.0), sources=("uav",), t_s=10.0, first_s=None):
    """A track put out at ``t_s``, first detected at ``first_s`` (``t_s``) and last at
    ``t_s``."""
    cov = np.diag([0.01, 0.01, 0.0004, 0.0004])
    cov[0, 2] = cov[2, 0] = cov[1, 3] = cov[3, 1] = 0.001
    return Track(track_id, t_s, np.array([*xy, *v]), cov, 5, t_s if first_s is None else first_s,
                 t_s, tuple(sources))


def book(n_targets=2):
    record = MissionRecord()
    return TargetBook(n_targets, "ugv", MissionRecorder(record)), record


def test_new_tracks_and_the_ugv_measuring_them_are_events_until_all_are_measured():
    targets, record = book()
    assert not targets.done and not targets.all_found
    assert targets.follow(10.0, TrackSnapshot(10.0, (track(1, (2.0, 3.0)),), 1))
    assert not targets.follow(10.2, TrackSnapshot(10.0, (track(1, (2.0, 3.0)),), 1))  # same
    targets.follow(11.0, TrackSnapshot(11.0, (track(1, (2.1, 3.0), sources=("uav", "ugv")),
                                              track(2, (7.0, 7.0))), 2), ugv_xy_m=(1.5, 3.0))
    kinds = [e.kind for e in record.events]
    assert kinds == ["target_detected", "target_measured", "target_detected"]
    assert targets.all_found and not targets.done
    far = TrackSnapshot(12.0, (track(2, (7.0, 7.0), sources=("ugv",)),), 3)
    targets.follow(12.0, far, ugv_xy_m=(1.5, 3.0))  # the UGV's detection, but far away
    assert not targets.done
    targets.follow(13.0, TrackSnapshot(13.0, far.tracks, 4), ugv_xy_m=(6.5, 7.0))
    assert targets.done  # track 1 gone from the tracks, but measured all the same
    assert record.events[-1].data["track"] == 2


def test_a_track_lost_before_the_ugv_measured_it_is_to_be_found_again():
    targets, _ = book()
    targets.follow(10.0, TrackSnapshot(10.0, (track(1, (2.0, 3.0), sources=("ugv",)),
                                              track(2, (7.0, 7.0))), 1), ugv_xy_m=(2.0, 2.5))
    assert targets.all_found
    targets.follow(60.0, TrackSnapshot(60.0, (), 2))  # both lost; only 1 was measured
    assert not targets.all_found and not targets.done


def test_the_planner_gets_each_track_moved_on_to_the_time_of_the_plan():
    targets, _ = book()
    moving = track(1, (2.0, 3.0), v=(0.1, -0.05))
    targets.follow(10.0, TrackSnapshot(10.0, (moving,), 1))
    (est,) = targets.estimates(12.0)
    assert est.position_m == pytest.approx((2.2, 2.9))
    assert est.velocity_mps == pytest.approx((0.1, -0.05))
    # P_xx(t) = P_xx + dt (P_xv + P_vx) + dt^2 P_vv
    assert est.cov_m2[0, 0] == pytest.approx(0.01 + 2 * 2.0 * 0.001 + 4.0 * 0.0004)
    assert not est.ugv_measured
    assert targets.position_of(1, 12.0) == pytest.approx((2.2, 2.9))
    assert targets.position_of(7, 12.0) is None


def test_a_mission_without_targets_has_them_all_done():
    targets, record = book(n_targets=0)
    assert targets.done and targets.all_found and targets.estimates(5.0) == ()
    assert not record.events


def test_a_lost_measured_target_found_again_is_not_counted_twice():
    record = MissionRecord()
    targets = TargetBook(2, "ugv", MissionRecorder(record),
                         motion=TargetMotion(0.1, 10.0, 0.15))
    targets.follow(10.0, TrackSnapshot(10.0, (track(1, (2.0, 3.0), sources=("ugv",)),), 1),
                   ugv_xy_m=(2.0, 2.5))
    assert targets.targets_measured == 1
    targets.follow(20.0, TrackSnapshot(20.0, (), 2))  # lost
    # 10 s later, 0.8 m away: where its target can have got to (v_max 0.1 m/s)
    targets.follow(30.0, TrackSnapshot(30.0, (track(2, (2.8, 3.0), t_s=30.0),), 3))
    assert 2 in targets.measured and targets.same_as == {2: 1}
    assert targets.targets_measured == 1 and not targets.done
    assert "taken for the target of track 1" in record.events[-1].text
    (est,) = targets.estimates(30.0)
    assert est.ugv_measured  # not to be pursued again
    # one far from anywhere the lost one can be: another target
    targets.follow(31.0, TrackSnapshot(31.0, (track(3, (8.0, 8.0), t_s=31.0),), 4))
    assert 3 not in targets.measured and targets.all_found


def test_a_track_found_again_far_from_where_it_was_lost_counts_only_once_it_cannot_be_it():
    # the UGV measures track 1, which is lost; 60 s later track 2 is born 2.9 m away: further
    # than the 1 m that takes it for track 1's target, so it is pursued and measured, but its
    # target (v_max 0.1 m/s: 6 m in 60 s) may be track 1's: the station does not claim two
    record = MissionRecord()
    targets = TargetBook(2, "ugv", MissionRecorder(record),
                         motion=TargetMotion(0.1, 10.0, 0.15))
    ugv = ("ugv",)
    targets.follow(10.0, TrackSnapshot(10.0, (track(1, (2.0, 3.0), sources=ugv),), 1),
                   ugv_xy_m=(2.0, 2.5))
    targets.follow(20.0, TrackSnapshot(20.0, (), 2))
    targets.follow(80.0, TrackSnapshot(80.0, (track(2, (4.9, 3.0), sources=ugv, t_s=80.0),),
                                       3), ugv_xy_m=(4.5, 3.0))
    assert targets.measured == {1, 2} and not targets.same_as
    assert targets.targets_measured == 1 and not targets.done
    assert "(1 of 2)" in record.events[-1].text
    # a third track live beside track 2, seen apart from it, measured too: two targets
    both = (track(2, (4.9, 3.0), sources=ugv, t_s=81.0), track(3, (6.5, 3.0), sources=ugv,
                                                              t_s=81.0))
    targets.follow(81.0, TrackSnapshot(81.0, both, 4), ugv_xy_m=(5.7, 3.0))
    assert targets.targets_measured == 2 and targets.done


def test_two_tracks_live_at_once_but_never_apart_may_be_one_target_tracked_twice():
    # a static target's track coasting off on a wrong velocity (undetected since t = 40 s)
    # and a new one born where the UGV measured the first: one target
    targets, _ = book(n_targets=2)
    first = track(1, (5.65, 3.26), sources=("ugv",), t_s=40.0, first_s=17.0)
    targets.follow(40.0, TrackSnapshot(40.0, (first,), 1), ugv_xy_m=(5.5, 3.0))
    drifted = Track(1, 51.0, np.array([4.2, 3.9, -0.1, 0.05]), np.diag([0.04, 0.04, 0.01, 0.01]),
                    5, 17.0, 40.0, ("ugv",))
    twins = (drifted, track(4, (5.67, 3.35), sources=("ugv",), t_s=51.0))
    targets.follow(51.0, TrackSnapshot(51.0, twins, 2), ugv_xy_m=(5.5, 3.0))
    assert targets.measured == {1, 4}
    assert targets.targets_measured == 1 and not targets.done
    # two tracks detected at once, far apart: two targets
    targets.follow(52.0, TrackSnapshot(52.0, (track(4, (5.67, 3.35), sources=("ugv",), t_s=52.0,
                                                    first_s=51.0),
                                              track(6, (6.6, 3.35), sources=("ugv",), t_s=52.0)),
                                       3), ugv_xy_m=(6.1, 3.3))
    assert targets.targets_measured == 2 and targets.done


def test_the_fewest_targets_of_tracks_is_a_minimum_path_cover_of_their_lives():
    from gcs.station.pursuit import TrackLife, fewest_targets

    def life(t0, p0, t1, p1):
        return TrackLife(t0, np.array(p0, float), 0.05, t1, np.array(p1, float), 0.05)

    a = life(0.0, (0, 0), 10.0, (1, 0))
    b = life(20.0, (2, 0), 30.0, (3, 0))      # 1 m on in 10 s: a's target again
    c = life(25.0, (9, 9), 40.0, (9, 9))      # live beside b, and seen apart from it: another
    d = life(50.0, (3.5, 0), 60.0, (4, 0))    # after b or c: one of them again

    def fewest(lives, apart=frozenset({(2, 3)}), v_max=0.1, within_s=120.0):
        return fewest_targets(dict(enumerate(lives, 1)), set(apart), v_max, within_s, 0.3)

    assert fewest([]) == 0 and fewest([a]) == 1
    assert fewest([a, b]) == 1
    assert fewest([a, b, c, d]) == 2
    assert fewest([a, b], v_max=0.01) == 2      # too far for a slow target
    assert fewest([a, b], within_s=5.0) == 2    # found again too long after
    assert fewest([a, b, c], apart=()) == 1     # b and c never seen apart: maybe one, twice


def _lawnmower_search():
    from gcs.planner.records import PlannerSetup
    from gcs.station.missionrecords import ManagerConfig, SearchMode
    from gcs.station.pursuit import TargetSearch
    from vehicles.scenario import SensorSpec

    sensor = SensorSpec(1.0, np.radians(45.0), 0.05, 5.0)
    setup = PlannerSetup((10.0, 10.0), 0.15, 0.25, ((2.0, 2.0),), 0.2, (), sensor, 1,
                         TargetMotion(0.08, 10.0, 0.15))
    config = ManagerConfig(search=SearchMode.LAWNMOWER)
    return TargetSearch(setup, config, MissionRecorder(MissionRecord()), "ugv", True, 2.0), config


def test_the_lawnmower_ugv_takes_a_sweep_point_as_reached_where_its_plan_and_autopilot_end():
    # the plan ends within sweep_reach_m of the point, the autopilot within its waypoint
    # radius of that: 0.38 m short of the point is reached, and the sweep goes on
    search, config = _lawnmower_search()
    first = search.search_point(True, (0.0, 0.0))
    x, y = first
    near = (x - (config.sweep_reach_m + 0.08), y)
    assert search.search_point(True, near) != first
    search2, _ = _lawnmower_search()
    far = (x - (config.sweep_reach_m + config.waypoint_reached_m + 0.05), y)
    assert search2.search_point(True, far) == first


def test_the_lawnmower_uav_scouts_the_ugvs_unseen_way_ahead_before_it_sweeps():
    from gcs.planner.roadmap import Polyline
    from gcs.station.scout import Coverage

    search, config = _lawnmower_search()
    path = Polyline(np.array([[1.0, 5.0], [9.0, 5.0]]))
    coverage = Coverage((10.0, 10.0), 1.2)
    ahead = search.uav_point(10.0, None, path, (1.0, 5.0), (5.0, 9.0, 2.0), coverage)
    assert ahead[1] == pytest.approx(5.0) and 1.0 <= ahead[0] <= 1.0 + config.uav_scout_m
    for x in np.arange(0.0, 10.01, 0.25):  # the whole way seen: the sweep's point
        coverage.see((float(x), 5.0))
    swept = search.uav_point(11.0, None, path, (1.0, 5.0), (5.0, 9.0, 2.0), coverage)
    assert swept == search.uav_sweep.current
