"""The multi-target tracker on simulated detections: accuracy against the truth, one track per
target, false alarms, crossing and turning targets, birth and death, repeats, and independence
from the order of two vehicles' scans of one instant.

The targets move by the paper's piecewise-constant Markov model (11)-(12); two sensors look
for them at 5 Hz with the project's measurement model (10) (:func:`vehicles.detection.detect`):
a coarse one (sigma 0.15 m) seeing the whole arena, as the UAV's would from high up, and a fine
one (sigma 0.05 m) seeing 0.75 m around a rover that trails target 0, both with missed
detections and false alarms. Every simulation has a fixed seed. Errors are 2-D distances;
"below the sensor's sigma" compares their RMS with the sensor's per-axis sigma (a detection's
own 2-D RMS error is sqrt(2) sigma).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest

from fusion.tracking.tracker import (ACCEL_PSD_M2PS3, TargetTracker, TrackerConfig, TrackerError,
                                     cv_process_noise, cv_transition)
from fusion.bus.tracks import Track
from vehicles.detection import TargetScan, detect
from vehicles.scenario import SensorSpec

RATE_HZ = 5.0
#: the coarse sensor: from the arena's centre it sees all of the 10 m x 10 m arena and around it
COARSE = SensorSpec(range_m=15.0, fov_rad=2 * math.pi, sigma_m=0.15, rate_hz=RATE_HZ,
                    p_detect_near=0.9, p_detect_far=0.8, false_alarms_per_scan=0.05)
COARSE_POSE = (5.0, 5.0, 0.0)
#: the fine sensor, on a rover 0.42 m from target 0
FINE = SensorSpec(range_m=0.75, fov_rad=2 * math.pi, sigma_m=0.05, rate_hz=RATE_HZ,
                  p_detect_near=0.9, p_detect_far=0.7, false_alarms_per_scan=0.02)
FINE_OFFSET_M = (0.3, -0.3)
RADIUS_M = 0.1


@dataclass(frozen=True)
class Leg:
    """One interval of (11)-(12): heading and speed held for ``duration_s``."""

    duration_s: float
    heading_rad: float
    speed_mps: float


@dataclass(frozen=True)
class Path:
    start_m: tuple[float, float]
    legs: tuple[Leg, ...]

    def at(self, t_s: float) -> np.ndarray:
        """(2,) the position at ``t_s``: (12), x(t) = x_j + v_j (t - t_j) (cos, sin)(theta_j),
        the last leg held on."""
        xy = np.array(self.start_m, dtype=float)
        t0 = 0.0
        for leg in self.legs:
            dt = min(leg.duration_s, max(t_s - t0, 0.0))
            xy += leg.speed_mps * dt * np.array([math.cos(leg.heading_rad),
                                                 math.sin(leg.heading_rad)])
            t0 += leg.duration_s
        return xy + max(t_s - t0, 0.0) * self.legs[-1].speed_mps * np.array(
            [math.cos(self.legs[-1].heading_rad), math.sin(self.legs[-1].heading_rad)])


def markov_path(rng: np.random.Generator, start_m: tuple[float, float], heading_rad: float,
                seconds: float) -> Path:
    """The paper's model: dwell U[4, 12] s, then a heading change U(-pi/2, pi/2) and a speed
    U[0.02, 0.15] m/s."""
    legs, total = [], 0.0
    while total < seconds:
        if legs:
            heading_rad += rng.uniform(-math.pi / 2, math.pi / 2)
        legs.append(Leg(rng.uniform(4.0, 12.0), heading_rad, rng.uniform(0.02, 0.15)))
        total += legs[-1].duration_s
    return Path(start_m, tuple(legs))


def look(vehicle: str, seq: int, t_s: float, sensor: SensorSpec,
         pose: tuple[float, float, float], xy_m: np.ndarray,
         rng: np.random.Generator) -> TargetScan:
    points, truth = detect(pose, sensor, xy_m, np.full(len(xy_m), RADIUS_M), rng)
    return TargetScan(vehicle, "targets", seq, t_s, (pose[0], pose[1], 0.0, pose[2]),
                      sensor.sigma_m, (sensor.range_m, sensor.fov_rad), points, truth)


def simulate(paths: list[Path], seconds: float, seed: int, fine: bool = True,
             visible_until_s: float = math.inf, coarse: SensorSpec = COARSE
             ) -> list[tuple[float, np.ndarray, list[TargetScan]]]:
    """Per instant (every 1/RATE_HZ s): the time, the true positions (T, 2) and the scans of
    that instant (the ``coarse`` sensor's, then the fine one's). After ``visible_until_s`` the
    targets are out of every view (the sensors still look)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(int(round(seconds * RATE_HZ))):
        t = k / RATE_HZ
        xy = np.array([p.at(t) for p in paths]).reshape(-1, 2)
        seen = xy if t <= visible_until_s else np.empty((0, 2))
        scans = [look("uav", k, t, coarse, COARSE_POSE, seen, rng)]
        if fine and len(xy):
            pose = (xy[0, 0] + FINE_OFFSET_M[0], xy[0, 1] + FINE_OFFSET_M[1], 0.0)
            scans.append(look("ugv", k, t, FINE, pose, seen, rng))
        out.append((t, xy, scans))
    return out


def feed(tracker: TargetTracker, instants, every_s: float = 1.0
         ) -> list[tuple[float, np.ndarray, tuple[Track, ...]]]:
    """Apply every scan; the truth and the tracks at each whole ``every_s``."""
    samples = []
    for t, xy, scans in instants:
        for scan in scans:
            tracker.update(scan)
        if abs(t / every_s - round(t / every_s)) < 1e-9:
            samples.append((t, xy, tracker.tracks(t)))
    return samples


def nearest_ids(xy: np.ndarray, tracks: tuple[Track, ...]) -> list[int]:
    return [min(tracks, key=lambda tr: float(np.hypot(*(tr.position_m - p)))).track_id
            for p in xy]


# ============================================================================ the model


def test_the_process_noise_grows_the_velocity_variance_by_q_per_second_in_state_order():
    """(T3): var = q / dt, so a step of dt adds q dt to each velocity's variance however the
    time is cut; the state order is [x, y, vx, vy] (x couples with vx only)."""
    q = ACCEL_PSD_M2PS3
    for dt in (0.05, 0.2, 3.0):
        big = cv_process_noise(dt, q)
        assert big[2, 2] == pytest.approx(q * dt) and big[3, 3] == pytest.approx(q * dt)
        assert big[0, 2] == pytest.approx(q * dt ** 2 / 2) and big[0, 2] == big[2, 0]
        assert big[0, 1] == big[0, 3] == big[1, 2] == big[2, 3] == 0.0
    # two steps of dt against one of 2 dt: the same velocity variance
    dt = 0.2
    f = cv_transition(dt)
    two = f @ cv_process_noise(dt, q) @ f.T + cv_process_noise(dt, q)
    assert two[2:, 2:] == pytest.approx(cv_process_noise(2 * dt, q)[2:, 2:])
    assert cv_transition(0.5) @ np.array([1.0, 2.0, 0.1, -0.2]) == pytest.approx(
        [1.05, 1.9, 0.1, -0.2])


def test_the_defaults_are_the_designs():
    """99 % gate for 2 dof, 3 detections within 5 s to confirm, 40 s unobserved to die; the
    merge bounds 50 % and 99 % for 4 dof."""
    from scipy.stats import chi2

    cfg = TrackerConfig()
    assert cfg.gate_chi2 == pytest.approx(chi2.ppf(0.99, 2))
    assert (cfg.birth_hits, cfg.birth_window_s, cfg.death_s) == (3, 5.0, 40.0)
    assert cfg.merge_chi2 == pytest.approx(chi2.ppf(0.5, 4))
    assert cfg.coast_merge_chi2 == pytest.approx(chi2.ppf(0.99, 4))


@pytest.mark.parametrize("change", [dict(birth_hits=0), dict(gate_chi2=float("nan")),
                                    dict(death_s=-1.0), dict(accel_psd_m2ps3=0.0),
                                    dict(birth_hits=2.5)])
def test_a_config_that_cannot_work_is_refused(change):
    with pytest.raises(TrackerError, match=f"TrackerConfig.{next(iter(change))}"):
        TrackerConfig(**change)


# ============================================================================ tracking


def test_two_markov_targets_get_one_track_each_within_the_sensor_sigma():
    """After 10 s of convergence, at every second: exactly the two confirmed tracks 1 and 2,
    each on its own target; the RMS error of target 0 (both sensors) below the fine sensor's
    sigma, of target 1 (the coarse sensor only) below the coarse sensor's. Measured with this
    seed: 0.039 m and 0.081 m (13 seeds: at most 0.045 m and 0.104 m)."""
    rng = np.random.default_rng(11)
    paths = [markov_path(rng, (3.0, 3.0), 0.3, 120.0), markov_path(rng, (7.0, 6.0), 2.5, 120.0)]
    tracker = TargetTracker()
    samples = feed(tracker, simulate(paths, 120.0, seed=12))
    errors, nees, owners = [[], []], [[], []], set()
    for t, xy, tracks in samples:
        if t < 10.0:
            continue
        assert [tr.track_id for tr in tracks] == [1, 2], t
        owner = nearest_ids(xy, tracks)
        owners.add(tuple(owner))
        for i, track_id in enumerate(owner):
            track = tracks[track_id - 1]
            e = track.position_m - xy[i]
            errors[i].append(float(np.hypot(*e)))
            nees[i].append(float(e @ np.linalg.solve(track.position_cov_m2, e)))
    assert len(owners) == 1 and sorted(owners.pop()) == [1, 2]  # each its own, all along
    rms = [math.sqrt(float(np.mean(np.square(e)))) for e in errors]
    assert rms[0] < FINE.sigma_m, rms
    assert rms[1] < COARSE.sigma_m, rms
    # the covariance says how far off a track is: e^T P^-1 e averages 2 (2 dof) for a
    # consistent filter (measured over 13 seeds: 1.3 to 2.1), and exceeds the 99 % gate rarely
    for d2 in nees:
        assert 1.0 < np.mean(d2) < 3.0 and np.mean(np.array(d2) > 9.21) < 0.05, np.mean(d2)
    final = samples[-1][2]
    assert {tr.sources for tr in final} == {("uav", "ugv"), ("uav",)}
    assert all(np.hypot(*tr.velocity_mps) < 0.3 for tr in final)
    assert tracker.scans_applied == 2 * 600
    assert tracker.detections_applied == sum(len(s.points_m) for _, _, scans in
                                             simulate(paths, 120.0, seed=12) for s in scans)


def test_false_alarms_alone_confirm_no_track():
    """Two minutes of false alarms only, 0.2 a scan over the coarse view (four times the other
    tests' rate) and 0.02 a scan over the fine one, on a rover driving a circle at 0.3 m/s:
    tentative tracks start and die, none is confirmed, no id is used. (A statistical property:
    over 13 seeds one run confirmed one false track, of three fine-sensor false alarms in 0.4 s.)
    """
    coarse = dataclasses.replace(COARSE, false_alarms_per_scan=0.2)
    rng = np.random.default_rng(5)
    tracker = TargetTracker()
    none = np.empty((0, 2))
    alarms = 0
    for k in range(600):
        t = k / RATE_HZ
        angle = 0.3 * t / 2.0
        rover = (5.0 + 2.0 * math.cos(angle), 5.0 + 2.0 * math.sin(angle), angle + math.pi / 2)
        for scan in (look("uav", k, t, coarse, COARSE_POSE, none, rng),
                     look("ugv", k, t, FINE, rover, none, rng)):
            alarms += len(scan.points_m)
            tracker.update(scan)
        assert tracker.tracks(t) == ()
    assert alarms > 60  # there were false alarms to refuse (132 expected)
    # no id went to a false alarm: the first target seen is track 1
    for k in range(600, 605):
        tracker.update(look("uav", k, k / RATE_HZ, COARSE, COARSE_POSE, np.array([[5.0, 5.0]]),
                            rng))
    assert [tr.track_id for tr in tracker.tracks(121.0)] == [1]


def test_crossing_targets_keep_their_own_tracks_through_the_crossing():
    """An X: two targets at 0.1 and 0.12 m/s cross at 80 degrees, 1.5 s apart, each having
    turned before and turning after; both in the fine sensor's view there. At every instant
    from 2 s on: exactly tracks 1 and 2, each target nearest to the same one throughout (where
    they are more than 0.3 m apart). Over 13 seeds all kept them; one confirmed a false track
    of the fine sensor's false alarms for a while."""
    half = math.radians(40.0)
    paths = []
    for i, (speed, lag) in enumerate(((0.10, 0.0), (0.12, 1.5))):
        heading = math.pi / 2 + (half if i else -half)
        reach_s = 30.0 + lag
        before = heading + (0.5 if i else -0.5)
        # 12 s on ``before``, then on ``heading`` through the crossing point (5, 5) at reach_s
        end = np.array([5.0, 5.0]) - speed * (reach_s - 12.0) * np.array(
            [math.cos(heading), math.sin(heading)])
        start = end - speed * 12.0 * np.array([math.cos(before), math.sin(before)])
        paths.append(Path((float(start[0]), float(start[1])),
                          (Leg(12.0, before, speed), Leg(reach_s - 12.0 + 8.0, heading, speed),
                           Leg(30.0, heading + (-1.2 if i else 1.2), speed))))
    samples = feed(TargetTracker(), simulate(paths, 70.0, seed=3), every_s=0.2)
    gap = [float(np.hypot(*(xy[0] - xy[1]))) for _, xy, _ in samples]
    assert min(gap) < 0.2  # they do cross
    owners = set()
    for t, xy, tracks in samples:
        if t < 2.0:
            continue
        assert [tr.track_id for tr in tracks] == [1, 2], t
        if np.hypot(*(xy[0] - xy[1])) > 0.3:  # identity where it is defined
            owners.add(tuple(nearest_ids(xy, tracks)))
    assert len(owners) == 1, owners


@pytest.mark.parametrize("fine", [False, True])
def test_a_target_turning_by_a_right_angle_stays_on_its_track(fine):
    """The fastest target (0.15 m/s) turns by +pi/2, -pi/2, -pi/2 and -pi/2, 15 s apart: one
    track, id 1, all along; its RMS error below the coarse sensor's sigma (with the fine
    sensor too, below 0.06 m), and never off by more than 0.4 m (measured over 13 seeds: RMS
    0.09-0.11 m and at most 0.35 m with the coarse sensor alone, RMS 0.04-0.05 m and at most
    0.23 m with both)."""
    legs = tuple(Leg(15.0, h, 0.15) for h in (0.0, math.pi / 2, 0.0, -math.pi / 2, -math.pi))
    samples = feed(TargetTracker(), simulate([Path((2.0, 3.0), legs)], 80.0, seed=7, fine=fine),
                   every_s=0.2)
    errors = []
    for t, xy, tracks in samples:
        if t < 2.0:
            continue
        assert [tr.track_id for tr in tracks] == [1], t
        errors.append(float(np.hypot(*(tracks[0].position_m - xy[0]))))
    rms = math.sqrt(float(np.mean(np.square(errors))))
    assert rms < (0.06 if fine else COARSE.sigma_m), rms
    assert max(errors) < 0.4, max(errors)


def test_birth_needs_three_detections_within_the_window():
    """Confirmed at the third detection within 5 s of the first; two detections, or three
    spread over more than 5 s, confirm nothing; ids count from 1."""
    def scan(seq, t_s, points):
        return TargetScan("uav", "targets", seq, t_s, (0.0, 0.0, 2.0, 0.0), 0.15,
                          (15.0, 2 * math.pi), np.array(points, dtype=float).reshape(-1, 2))

    tracker = TargetTracker()
    tracker.update(scan(0, 0.0, [(1.0, 1.0)]))
    tracker.update(scan(1, 1.0, [(1.02, 1.0)]))
    assert tracker.tracks(1.0) == ()
    tracker.update(scan(2, 2.0, [(1.01, 1.03)]))
    (track,) = tracker.tracks(2.0)
    assert track.track_id == 1 and track.hits == 3
    assert (track.first_seen_s, track.last_seen_s, track.sources) == (0.0, 2.0, ("uav",))
    # elsewhere: three detections 3 s apart never make a track
    far = TargetTracker()
    for seq, t in enumerate((0.0, 3.0, 6.0)):
        far.update(scan(seq, t, [(6.0, 6.0)]))
    assert far.tracks(6.0) == ()
    tracker.update(scan(3, 3.0, [(1.03, 1.02), (8.0, 8.0)]))
    tracker.update(scan(4, 4.0, [(1.04, 1.05), (8.02, 8.01)]))
    tracker.update(scan(5, 10.0, [(1.1, 1.1), (8.0, 8.0)]))  # the second one's window is over
    assert [tr.track_id for tr in tracker.tracks(10.0)] == [1]


def test_a_track_dies_after_death_s_unobserved_and_its_id_is_not_reused():
    """Seen for 10 s by the coarse sensor (without false alarms, so that nothing else updates
    the track), then no look at all: the track is there until death_s after its last
    detection, gone after; the target seen again is a new track with a new id. (Its
    uncertainty would drop it before, lost_sigma_m: set wide here.)"""
    path = Path((3.0, 3.0), (Leg(100.0, 0.4, 0.05),))
    tracker = TargetTracker(TrackerConfig(lost_sigma_m=100.0))
    clean = dataclasses.replace(COARSE, false_alarms_per_scan=0.0)
    samples = feed(tracker, simulate([path], 10.2, seed=2, fine=False, coarse=clean),
                   every_s=0.2)
    (track,) = samples[-1][2]
    last = track.last_seen_s
    assert 9.0 < last <= 10.2 and track.track_id == 1
    death = tracker.config.death_s
    assert [tr.track_id for tr in tracker.tracks(last + death - 0.01)] == [1]
    assert tracker.tracks(last + death + 0.01) == ()
    # predicted to the time asked for, without changing the filter
    (at_last,) = tracker.tracks(last)
    ahead = tracker.tracks(last + 5.0)[0]
    assert at_last.t_s == last and ahead.t_s == last + 5.0
    assert np.trace(ahead.cov) > np.trace(at_last.cov)
    tracker.tracks(last + 30.0)
    again = tracker.tracks(last + 5.0)[0]
    assert np.array_equal(again.state, ahead.state) and np.array_equal(again.cov, ahead.cov)
    # the target comes back after it died: a new track, a new id
    back = Path((4.0, 4.0), (Leg(100.0, 0.0, 0.05),))
    t0 = last + death + 1.0
    rng = np.random.default_rng(9)
    for k in range(50):
        t = t0 + k / RATE_HZ
        tracker.update(look("uav", 1000 + k, t, COARSE, COARSE_POSE, back.at(k / RATE_HZ)[None],
                            rng))
    assert [tr.track_id for tr in tracker.tracks(t0 + 10.0)] == [2]


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_a_displaced_target_is_one_track_again_the_old_one_seen_missing(seed):
    """The target's detections jump by 1.5 m (it was mislocated, or moved unseen): a new track
    takes them up, and the old one, which the coarse sensor's unoccluded view holds without a
    detection, is dropped after miss_limit instants (step 2b): one track again within a few
    seconds, long before the old one would die unobserved."""
    tracker = TargetTracker()
    rng = np.random.default_rng(seed)
    here, there = np.array([[3.0, 3.0]]), np.array([[4.5, 3.0]])
    for k in range(50):  # 10 s here
        tracker.update(look("uav", k, k / RATE_HZ, COARSE, COARSE_POSE, here, rng))
    counts, ids = [], set()
    for k in range(50, 200):  # 30 s there
        t = k / RATE_HZ
        tracker.update(look("uav", k, t, COARSE, COARSE_POSE, there, rng))
        counts.append(len(tracker.tracks(t)))
        ids |= {tr.track_id for tr in tracker.tracks(t)}
    assert max(counts) <= 2 and counts[50:] == [1] * 100  # one track within 10 s, for good
    (track,) = tracker.tracks(40.0)
    assert track.position_m == pytest.approx(there[0], abs=0.25)  # 3 sigma of the track
    assert 1 not in {tr.track_id for tr in tracker.tracks(15.0)} or counts[25] == 1
    assert ids <= {1, 2}


def test_a_coasting_track_does_not_swallow_a_target_a_metre_away():
    """Targets A and B, 1 m apart, seen by the coarse sensor for 10 s, then A by nothing (a
    sector sensor looks at B, and A is out of its range): A's track coasts, its covariance
    growing to cover B, but the two never merge (merge_distance_m; without it they do, T6 on
    a coasting track): two targets, two tracks, until A's dies unobserved (lost_sigma_m, which
    would drop it sooner, set wide)."""
    tracker = TargetTracker(TrackerConfig(lost_sigma_m=100.0))
    rng = np.random.default_rng(3)
    a, b = np.array([[3.0, 3.0]]), np.array([[3.0, 4.0]])
    clean = dataclasses.replace(COARSE, false_alarms_per_scan=0.0)
    sector = SensorSpec(range_m=1.5, fov_rad=math.radians(30.0), sigma_m=0.05,
                        rate_hz=RATE_HZ, p_detect_near=0.95, p_detect_far=0.9,
                        false_alarms_per_scan=0.0)
    pose = (3.0, 5.0, -math.pi / 2)  # looking south at B; A 2 m away, out of range
    for k in range(50):
        tracker.update(look("uav", k, k / RATE_HZ, clean, COARSE_POSE, np.vstack([a, b]), rng))
    for k in range(50, 201):  # to 40 s
        t = k / RATE_HZ
        tracker.update(look("ugv", k, t, sector, pose, np.vstack([a, b]), rng))
    tracks = sorted(tracker.tracks(40.0), key=lambda tr: -tr.position_cov_m2[0, 0])
    assert len(tracks) == 2
    coasting, seen = tracks
    assert seen.position_m == pytest.approx(b[0], abs=0.1)
    assert np.hypot(*(coasting.position_m - b[0])) > 0.5
    assert np.sqrt(coasting.position_cov_m2[0, 0]) > 1.0  # uncertain enough to reach B


def test_repeated_scans_change_nothing():
    rng = np.random.default_rng(21)
    paths = [markov_path(rng, (3.0, 3.0), 0.3, 30.0), markov_path(rng, (7.0, 6.0), 2.5, 30.0)]
    instants = simulate(paths, 30.0, seed=22)
    once, twice = TargetTracker(), TargetTracker()
    for _, _, scans in instants:
        for scan in scans:
            assert once.update(scan)
            assert twice.update(scan)
            assert not twice.update(scan)  # at once
    for _, _, scans in instants[::7]:  # and long after
        for scan in scans:
            assert not twice.update(scan)
    assert (twice.scans_applied, twice.detections_applied) == (once.scans_applied,
                                                                once.detections_applied)
    a, b = once.tracks(30.0), twice.tracks(30.0)
    assert len(a) == 2 and [t.track_id for t in a] == [t.track_id for t in b]
    for x, y in zip(a, b):
        assert np.array_equal(x.state, y.state) and np.array_equal(x.cov, y.cov)
        assert (x.hits, x.first_seen_s, x.last_seen_s, x.sources) == \
            (y.hits, y.first_seen_s, y.last_seen_s, y.sources)


@pytest.mark.parametrize("seed", [31, 32])
def test_two_vehicles_scans_of_one_instant_give_the_same_tracks_in_either_order(seed):
    rng = np.random.default_rng(seed)
    paths = [markov_path(rng, (3.0, 3.0), 0.3, 60.0), markov_path(rng, (7.0, 6.0), 2.5, 60.0)]
    forward, backward = TargetTracker(), TargetTracker()
    for t, _, scans in simulate(paths, 60.0, seed=seed + 100):
        for scan in scans:
            forward.update(scan)
        for scan in reversed(scans):
            backward.update(scan)
        a, b = forward.tracks(t), backward.tracks(t)
        assert [x.track_id for x in a] == [y.track_id for y in b], t
        for x, y in zip(a, b):
            assert x.state == pytest.approx(y.state, abs=1e-9)
            assert x.cov == pytest.approx(y.cov, abs=1e-12)
            assert (x.hits, x.first_seen_s, x.last_seen_s, x.sources) == \
                (y.hits, y.first_seen_s, y.last_seen_s, y.sources)
    assert len(forward.tracks(60.0)) == 2


def test_a_late_scan_is_applied_at_the_tracks_time():
    """A scan stamped before a track's time does not predict it backwards: the track keeps its
    time and takes the detection there."""
    def scan(seq, t_s, xy, vehicle="uav"):
        return TargetScan(vehicle, "targets", seq, t_s, (0.0, 0.0, 2.0, 0.0), 0.15,
                          (15.0, 2 * math.pi), np.array([xy], dtype=float))

    tracker = TargetTracker()
    for seq, t in enumerate((0.0, 0.2, 0.4, 0.6)):
        tracker.update(scan(seq, t, (2.0 + 0.02 * seq, 2.0)))
    (before,) = tracker.tracks(0.6)
    assert tracker.update(scan(0, 0.3, (2.05, 2.0), vehicle="ugv"))
    (after,) = tracker.tracks(0.6)
    assert after.t_s == 0.6 and after.hits == before.hits + 1
    assert after.sources == ("uav", "ugv") and after.last_seen_s == 0.6
    assert np.trace(after.position_cov_m2) < np.trace(before.position_cov_m2)


def test_a_target_gone_from_an_unoccluded_view_is_dropped_after_miss_limit_instants():
    """Seen by the coarse (full-circle) sensor for 10 s, then gone from its view while it
    still looks: step 2b drops the track after miss_limit instants without a detection, not
    death_s; a sector sensor's empty looks drop nothing (it may be occluded)."""
    path = Path((3.0, 3.0), (Leg(100.0, 0.4, 0.05),))
    clean = dataclasses.replace(COARSE, false_alarms_per_scan=0.0)
    tracker = TargetTracker()
    samples = feed(tracker, simulate([path], 20.0, seed=2, fine=False, visible_until_s=10.0,
                                     coarse=clean), every_s=0.2)
    alive = [t for t, _, tracks in samples if tracks]
    limit = tracker.config.miss_limit / RATE_HZ
    assert 10.0 + limit - 0.5 <= max(alive) <= 10.0 + limit + 0.5
    # the same looks from a sector sensor: the track lives on to death_s
    sector = dataclasses.replace(clean, fov_rad=math.radians(300.0))
    tracker = TargetTracker()
    samples = feed(tracker, simulate([path], 20.0, seed=2, fine=False, visible_until_s=10.0,
                                     coarse=sector), every_s=0.2)
    assert samples[-1][2] and samples[-1][2][0].track_id == 1


def test_a_track_that_no_longer_knows_where_its_target_is_is_dropped():
    """Unobserved, a track's position uncertainty grows; past lost_sigma_m it is dropped, long
    before death_s (its gate would take any target's detections)."""
    path = Path((3.0, 3.0), (Leg(100.0, 0.4, 0.05),))
    clean = dataclasses.replace(COARSE, false_alarms_per_scan=0.0)
    tracker = TargetTracker()
    feed(tracker, simulate([path], 10.2, seed=2, fine=False, coarse=clean), every_s=0.2)
    (track,) = tracker.tracks(10.2)
    cfg = tracker.config
    gone = next(t for t in np.arange(10.2, 60.0, 0.2) if not tracker.tracks(float(t)))
    assert gone - track.last_seen_s < cfg.death_s
    (before,) = tracker.tracks(float(gone) - 0.2)
    assert np.linalg.eigvalsh(before.position_cov_m2).max() <= cfg.lost_sigma_m ** 2


def test_a_coasting_track_takes_no_detection_beyond_reacquire_m():
    """A track unobserved for 15 s has a gate metres wide; a target's detections 1.5 m from its
    prediction make a track of their own (step 4b) rather than drag the old one there (which
    the unoccluded view then misses and drops), and detections within reacquire_m take the
    old one up again."""
    clean = dataclasses.replace(COARSE, false_alarms_per_scan=0.0)
    rng = np.random.default_rng(7)
    for where, ids in (((4.5, 3.0), [2]), ((3.5, 3.0), [1])):
        tracker = TargetTracker(TrackerConfig(lost_sigma_m=100.0))
        for k in range(50):
            tracker.update(look("uav", k, k / RATE_HZ, clean, COARSE_POSE,
                                np.array([[3.0, 3.0]]), rng))
        for k in range(125, 160):  # 15 s later, elsewhere
            tracker.update(look("uav", k, k / RATE_HZ, clean, COARSE_POSE,
                                np.array([where]), rng))
        tracks = tracker.tracks(32.0)
        assert [tr.track_id for tr in tracks] == ids
        assert np.hypot(*(tracks[0].position_m - np.array(where))) < 0.3
