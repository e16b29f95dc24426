"""gcs.log.targets: the per-target measures on hand-made truth, looks and frames (each value
worked out by hand in the comments), the 2-sigma ellipse, and the payload readers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.bus.schemas import SchemaError
from vehicles.detection import TargetScan

from gcs.log.targets import (TargetMeasures, TrackFrame, TruthSample,
                             TruthSeries, ellipse_m, look_from_json, summary, target_measures,
                             track_frame_from_json, truth_sample_from_json, truth_series)

START_S, END_S = 1.0, 5.0
RADII = np.array([0.2, 0.2])


def _truth() -> TruthSeries:
    """Target 0 moves east at 1 m/s from (0, 0); target 1 stands at (5, 5)."""
    t = np.arange(0.0, 10.5, 1.0)
    xy = np.stack([np.column_stack([t, np.zeros_like(t)]),
                   np.tile([5.0, 5.0], (len(t), 1))], axis=1)
    return TruthSeries(t, xy, RADII)


def _look(vehicle: str, t_s: float, detections=(), pose=(0.0, 0.0, 0.0, 0.0),
          view=(0.75, math.radians(45)), sigma_m: float = 0.1) -> TargetScan:
    return TargetScan(vehicle, "camera", 0, t_s, pose, sigma_m, view,
                      np.asarray(detections, dtype=float).reshape(-1, 2))


def _frame(t_s: float, tracks) -> TrackFrame:
    """tracks: [(id, (x, y), 2x2 cov)]."""
    return TrackFrame(t_s, np.array([i for i, _, _ in tracks], dtype=int),
                      np.array([xy for _, xy, _ in tracks], dtype=float).reshape(-1, 2),
                      np.array([c for _, _, c in tracks], dtype=float).reshape(-1, 2, 2))


def _measure(looks=(), frames=()) -> tuple[TargetMeasures, ...]:
    return target_measures(_truth(), list(looks), list(frames), "ugv", START_S, END_S)


# ------------------------------------------------------------------------------ the truth


def test_truth_interpolates_and_clamps():
    truth = _truth()
    assert truth.at(2.5) == pytest.approx(np.array([[2.5, 0.0], [5.0, 5.0]]))
    assert truth.at(-3.0)[0] == pytest.approx([0.0, 0.0])      # before the first sample
    assert truth.at(99.0)[0] == pytest.approx([10.0, 0.0])     # after the last
    assert truth.at(4.0).shape == (2, 2)


def test_truth_refuses_bad_shapes():
    with pytest.raises(ValueError):
        TruthSeries(np.array([0.0, 0.0]), np.zeros((2, 1, 2)), np.array([0.1]))
    with pytest.raises(ValueError):
        TruthSeries(np.array([0.0, 1.0]), np.zeros((2, 2, 2)), np.array([0.1]))
    with pytest.raises(ValueError):
        TruthSeries(np.array([]), np.zeros((0, 1, 2)), np.array([0.1]))


# ------------------------------------------------------------------------------ detections


def test_first_detection_is_the_first_look_within_3_sigma_plus_radius():
    looks = [
        _look("uav", 0.5, [[0.5, 0.0]]),     # exactly on target 0, but before the start
        _look("uav", 1.5, [[3.5, 0.0]]),     # 2.0 m from target 0 (at 1.5, 0): too far
        _look("uav", 2.0, [[2.4, 0.0]]),     # 0.4 m <= 3 * 0.1 + 0.2 from (2, 0): detected
        _look("ugv", 3.0, [[3.0, 0.0]]),     # later, on it
        _look("uav", 2.5, [[5.0, 5.51]]),    # 0.51 m > 0.5 from target 1: not detected
    ]
    m0, m1 = _measure(looks)
    assert m0.index == 0 and m1.index == 1
    assert m0.first_detection_s == pytest.approx(2.0 - START_S)
    assert m0.detected
    assert m1.first_detection_s is None and not m1.detected


def test_a_look_after_the_end_is_not_counted():
    m0, _ = _measure([_look("uav", END_S + 0.5, [[5.5, 0.0]])])
    assert m0.first_detection_s is None


def test_looks_count_in_stamp_order_whatever_their_order_in_the_log():
    m0, _ = _measure([_look("uav", 4.0, [[4.0, 0.0]]), _look("uav", 3.0, [[3.0, 0.0]])])
    assert m0.first_detection_s == pytest.approx(3.0 - START_S)


def test_the_ugv_measures_a_target_when_its_view_meets_the_target_disk():
    looks = [
        # target 0 at (2.5, 0); the UGV 0.5 m west of it facing away (yaw pi): not in view
        _look("ugv", 2.5, pose=(2.0, 0.0, 0.0, math.pi)),
        # the UAV's circle covers it, but the UAV is not the UGV
        _look("uav", 2.8, pose=(2.8, 0.0, 2.0, 0.0), view=(1.5, 2 * math.pi)),
        # target 0 at (3, 0); the UGV 0.6 m west facing it, 0.75 m range: in view
        _look("ugv", 3.0, pose=(2.4, 0.0, 0.0, 0.0)),
        # target 1 at (5, 5), 0.9 m due north of a UGV facing east: 67.5 deg beyond the
        # beam's edge (0.83 m from it, radius 0.2): not in view
        _look("ugv", 3.5, pose=(5.0, 4.1, 0.0, 0.0)),
    ]
    m0, m1 = _measure(looks)
    assert m0.ugv_measured_s == pytest.approx(3.0 - START_S) and m0.ugv_measured
    assert m1.ugv_measured_s is None and not m1.ugv_measured
    assert m0.first_detection_s is None  # a look without a detection detects nothing


# ------------------------------------------------------------------------------ tracks


def test_tracked_fraction_and_rms_over_the_frames_in_the_mission():
    small = np.eye(2) * 0.01   # sigma 0.1
    frames = [
        _frame(0.5, [(1, (0.5, 0.0), small)]),                 # before the start: not counted
        _frame(1.0, [(1, (1.1, 0.0), small)]),                 # d = 1: tracked, error 0.1
        _frame(2.0, [(1, (2.0, 0.2), small)]),                 # d = 2: tracked, error 0.2
        _frame(3.0, [(1, (3.5, 0.0), small)]),                 # d = 5: too far
        _frame(4.0, []),                                       # no track
        # A is nearer (0.2 m) but sure of itself (sigma 0.01, d = 20); B at 0.4 m with
        # sigma 0.2 (d = 2) is the one that tracks, error 0.4
        _frame(5.0, [(2, (5.2, 0.0), np.eye(2) * 1e-4), (3, (5.4, 0.0), np.eye(2) * 0.04)]),
    ]
    m0, m1 = _measure(frames=frames)
    assert m0.tracked_fraction == pytest.approx(3 / 5)
    assert m0.track_rmse_m == pytest.approx(math.sqrt((0.1 ** 2 + 0.2 ** 2 + 0.4 ** 2) / 3))
    assert m1.tracked_fraction == 0.0 and m1.track_rmse_m is None


def test_the_gate_uses_the_whole_covariance():
    """A track elongated along the north-east diagonal (sigma 0.5 along it, 0.05 across)."""
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    rot = np.array([[c, -s], [s, c]])
    cov = rot @ np.diag([0.25, 0.0025]) @ rot.T
    # truth (2, 0) at t = 2; the track 0.707 m from it along the long axis: d = 1.41
    along = _measure(frames=[_frame(2.0, [(1, (1.5, -0.5), cov)])])[0]
    # the same distance across it: d = 14.1
    across = _measure(frames=[_frame(2.0, [(1, (1.5, 0.5), cov)])])[0]
    assert along.tracked_fraction == 1.0
    assert along.track_rmse_m == pytest.approx(math.sqrt(0.5))
    assert across.tracked_fraction == 0.0 and across.track_rmse_m is None


def test_a_track_that_has_lost_its_target_tracks_nothing():
    """A coasting track (sigma 2 m) holds the truth 1 m away within 3 sigma, but does not
    know where its target is: not under track (TRACK_SIGMA_MAX_M)."""
    wide = _measure(frames=[_frame(2.0, [(1, (3.0, 0.0), np.eye(2) * 4.0)])])[0]
    sure = _measure(frames=[_frame(2.0, [(1, (2.3, 0.0), np.eye(2) * 0.04)])])[0]
    assert wide.tracked_fraction == 0.0 and wide.track_rmse_m is None
    assert sure.tracked_fraction == 1.0 and sure.track_rmse_m == pytest.approx(0.3)


def test_a_singular_covariance_tracks_nothing():
    m0, _ = _measure(frames=[_frame(2.0, [(1, (2.0, 0.0), np.zeros((2, 2)))])])
    assert m0.tracked_fraction == 0.0


def test_a_mission_without_frames_is_never_tracked():
    m0, m1 = _measure([_look("uav", 2.0, [[2.0, 0.0]])])
    assert (m0.tracked_fraction, m0.track_rmse_m) == (0.0, None)
    assert (m1.tracked_fraction, m1.track_rmse_m) == (0.0, None)
    assert m0.detected


# ------------------------------------------------------------------------------ summary


def test_summary_of_three_targets():
    ms = (TargetMeasures(0, 2.0, 5.0, 0.5, 0.1), TargetMeasures(1, 4.0, None, 0.25, 0.3),
          TargetMeasures(2, None, None, 0.0, None))
    s = summary(ms)
    assert s["detected_fraction"] == pytest.approx(2 / 3)
    assert s["ugv_measured_fraction"] == pytest.approx(1 / 3)
    assert s["first_detection_s_median"] == pytest.approx(3.0)
    assert s["tracked_fraction_median"] == pytest.approx(0.25)
    assert s["track_rmse_m_median"] == pytest.approx(0.2)


def test_summary_without_values_is_none():
    assert set(summary(()).values()) == {None}
    s = summary((TargetMeasures(0, None, None, 0.0, None),))
    assert s["detected_fraction"] == 0.0 and s["tracked_fraction_median"] == 0.0
    assert s["first_detection_s_median"] is None and s["track_rmse_m_median"] is None


# ------------------------------------------------------------------------------ ellipse


def test_ellipse_of_a_diagonal_covariance_reaches_2_sigma_on_each_axis():
    pts = ellipse_m(np.array([1.0, 2.0]), np.diag([0.04, 0.01]), segments=64)
    assert pts.shape == (65, 2) and np.array_equal(pts[0], pts[-1])
    d = pts - [1.0, 2.0]
    assert np.abs(d[:, 0]).max() == pytest.approx(0.4)
    assert np.abs(d[:, 1]).max() == pytest.approx(0.2)


def test_ellipse_of_a_rotated_covariance_lies_on_the_2_sigma_contour():
    a = math.radians(30)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    cov = rot @ np.diag([0.09, 0.0016]) @ rot.T
    pts = ellipse_m(np.zeros(2), cov, n_sigma=2.0, segments=72)
    d2 = np.einsum("ni,ij,nj->n", pts, np.linalg.inv(cov), pts)
    assert d2 == pytest.approx(np.full(len(pts), 4.0))
    along, across = pts @ rot[:, 0], pts @ rot[:, 1]
    assert np.abs(along).max() == pytest.approx(0.6)     # 2 x 0.3
    assert np.abs(across).max() == pytest.approx(0.08)   # 2 x 0.04


# ------------------------------------------------------------------------------ payloads

LOOK = {"vehicle": "ugv", "sensor": "camera", "seq": 7, "stamp_s": 3.5,
        "pose": {"x_m": 1.0, "y_m": 2.0, "z_m": 0.0, "yaw_rad": 0.5}, "sigma_m": 0.05,
        "view": {"range_m": 0.75, "fov_rad": 0.785}, "detections": [[1.5, 2.2]]}
TRACKS = {"stamp_s": 4.0, "scans_applied": 10, "detections_applied": 3, "malformed": 0,
          "tracks": [{"id": 4, "x_m": 1.0, "y_m": 2.0, "vx_mps": 0.1, "vy_mps": 0.0,
                      "cov": [[0.04, 0.01, 0, 0], [0.01, 0.09, 0, 0], [0, 0, 1, 0],
                              [0, 0, 0, 1]], "hits": 3, "first_seen_s": 1.0,
                      "last_seen_s": 4.0, "sources": ["uav"]}]}
TRUTH = {"stamp_s": 2.0, "targets": [
    {"index": 1, "x_m": 5.0, "y_m": 5.0, "vx_mps": 0.0, "vy_mps": 0.0, "radius_m": 0.3},
    {"index": 0, "x_m": 1.0, "y_m": 0.0, "vx_mps": 0.1, "vy_mps": 0.0, "radius_m": 0.2}]}


def test_payloads_read_as_records():
    look = look_from_json(LOOK)
    assert look.same_as(TargetScan("ugv", "camera", 7, 3.5, (1.0, 2.0, 0.0, 0.5), 0.05,
                                   (0.75, 0.785), np.array([[1.5, 2.2]])))
    assert look_from_json({**LOOK, "detections": []}).points_m.shape == (0, 2)
    frame = track_frame_from_json(TRACKS)
    assert frame.ids.tolist() == [4] and frame.xy_m.tolist() == [[1.0, 2.0]]
    assert frame.cov_m2.tolist() == [[[0.04, 0.01], [0.01, 0.09]]]
    assert track_frame_from_json({**TRACKS, "tracks": []}).cov_m2.shape == (0, 2, 2)
    sample = truth_sample_from_json(TRUTH)
    assert sample.index.tolist() == [0, 1]  # in index order
    assert sample.xy_m.tolist() == [[1.0, 0.0], [5.0, 5.0]]
    assert sample.radii_m.tolist() == [0.2, 0.3]


@pytest.mark.parametrize("reader, payload", [
    (look_from_json, {**LOOK, "detections": [[1.0]]}),
    (look_from_json, {**LOOK, "sigma_m": 0.0}),
    (look_from_json, {**LOOK, "pose": {"x_m": 1.0}}),
    (look_from_json, {**LOOK, "seq": True}),
    (track_frame_from_json, {**TRACKS, "tracks": [{**TRACKS["tracks"][0], "cov": [[1.0]]}]}),
    (track_frame_from_json, {**TRACKS, "tracks": [{**TRACKS["tracks"][0], "x_m": math.nan}]}),
    (truth_sample_from_json, {**TRUTH, "targets": [TRUTH["targets"][0]] * 2}),
    (truth_sample_from_json, {"stamp_s": 1.0}),
    (truth_sample_from_json, None),
])
def test_malformed_payloads_raise_a_schema_error(reader, payload):
    with pytest.raises(SchemaError):
        reader(payload)


_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
                     lambda kids: st.lists(kids, max_size=4)
                     | st.dictionaries(st.text(max_size=8), kids, max_size=4), max_leaves=12)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([(look_from_json, LOOK), (track_frame_from_json, TRACKS),
                        (truth_sample_from_json, TRUTH)]), st.data())
def test_a_mangled_field_gives_a_record_or_a_schema_error(case, data):
    reader, valid = case
    payload = dict(valid)
    key = data.draw(st.sampled_from(sorted(payload)))
    if data.draw(st.booleans()):
        del payload[key]
    else:
        payload[key] = data.draw(_JSON)
    try:
        reader(payload)
    except SchemaError:
        pass


def test_truth_series_drops_odd_samples_and_keeps_the_last_at_a_stamp():
    def sample(t, xs):
        return TruthSample(t, np.arange(len(xs)), np.array([[x, 0.0] for x in xs]),
                           np.full(len(xs), 0.2))

    series, dropped = truth_series([sample(1.0, [1.0, 5.0]), sample(0.0, [0.0, 5.0]),
                                    sample(2.0, [9.0]), sample(1.0, [1.5, 5.0])])
    assert dropped == 2  # the one-target sample and the first at t = 1
    assert series is not None and series.t_s.tolist() == [0.0, 1.0]
    assert series.at(1.0)[0] == pytest.approx([1.5, 0.0])
    assert series.indices == (0, 1)
    assert truth_series([]) == (None, 0)
    assert truth_series([sample(0.0, [])]) == (None, 1)


def test_measures_carry_the_truth_indices():
    """Targets 4 and 9 of the truth messages (others ended) are measured under those indices."""
    sample = truth_sample_from_json({"stamp_s": 2.0, "targets": [
        {"index": 9, "x_m": 5.0, "y_m": 5.0, "vx_mps": 0.0, "vy_mps": 0.0, "radius_m": 0.2},
        {"index": 4, "x_m": 2.0, "y_m": 0.0, "vx_mps": 0.0, "vy_mps": 0.0, "radius_m": 0.2}]})
    series, _ = truth_series([sample])
    assert series is not None and series.indices == (4, 9)
    m4, m9 = target_measures(series, [_look("uav", 2.0, [[2.0, 0.1]])], [], "ugv", 0.0, 9.0)
    assert (m4.index, m4.first_detection_s) == (4, 2.0)
    assert (m9.index, m9.first_detection_s) == (9, None)
