"""The zenoh message schemas: round trips, and refusals that name the field (the obstacle
scans and maps, the target detections, tracks and truth)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.mapping.features import Feature
from fusion.bus.schemas import (TARGETS_KEY_PATTERN, TRACKS_KEY, TRUTH_TARGETS_KEY, SchemaError,
                                kind_of_key, validate)
from fusion.bus.codecs import (detections_from_json, detections_key, detections_to_json,
                               map_to_json, pose_to_json, scan_from_json, scan_to_json,
                               tracks_from_json, tracks_to_json, truth_targets_from_json,
                               truth_targets_to_json)
from fusion.bus.tracks import Track
from vehicles.detection import TargetScan
from vehicles.sensors import Scan

finite = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=100)
@given(seq=st.integers(0, 2**40), stamp=finite, pose=st.tuples(finite, finite, finite, finite),
       sigma=st.floats(1e-4, 5.0), pts=st.lists(st.tuples(finite, finite), max_size=30))
def test_scan_round_trip(seq, stamp, pose, sigma, pts):
    scan = Scan("ugv", "forward_range", seq, stamp, pose, sigma, np.array(pts).reshape(-1, 2))
    obj = scan_to_json(scan)
    validate("scan", obj)
    assert scan_from_json(obj).same_as(scan)


@settings(max_examples=100)
@given(view=st.tuples(st.floats(1e-3, 100.0), st.floats(1e-3, 6.283185307179586)),
       pts=st.lists(st.tuples(finite, finite), max_size=10))
def test_a_ray_sensors_view_round_trips_and_is_what_tells_it_apart(view, pts):
    scan = Scan("ugv", "forward_range", 3, 1.5, (1, 2, 0, 0.5), 0.05,
                np.array(pts).reshape(-1, 2), view)
    obj = scan_to_json(scan)
    validate("scan", obj)
    back = scan_from_json(obj)
    assert back.same_as(scan) and back.view == view
    assert not back.same_as(Scan(*(getattr(scan, f) for f in
                                   ("vehicle", "sensor", "seq", "stamp_s", "pose", "sigma_m",
                                    "points_m"))))


@pytest.mark.parametrize("view,field", [
    ({"range_m": 0.75}, "view"),
    ({"range_m": 0.0, "fov_rad": 0.8}, "view/range_m"),
    ({"range_m": 0.75, "fov_rad": 7.0}, "view/fov_rad"),
    ({"range_m": 0.75, "fov_rad": 0.8, "tilt": 1}, "view"),
])
def test_bad_views_name_the_field(view, field):
    obj = scan_to_json(Scan("ugv", "s", 1, 0.5, (0, 0, 0, 0), 0.05, np.array([[1.0, 2.0]]),
                            (0.75, 0.8)))
    obj["view"] = view
    with pytest.raises(SchemaError) as info:
        scan_from_json(obj)
    assert str(info.value).startswith(f"scan: {field}: ")


@pytest.mark.parametrize("change,field", [
    (lambda o: o.pop("seq"), "(top)"),
    (lambda o: o.update(seq=-1), "seq"),
    (lambda o: o.update(sigma_m=0), "sigma_m"),
    (lambda o: o["points"].append([1.0]), "points/1"),
    (lambda o: o["pose"].update(x_m="east"), "pose/x_m"),
    (lambda o: o.update(colour="red"), "(top)"),
])
def test_bad_scans_name_the_field(change, field):
    obj = scan_to_json(Scan("uav", "s", 1, 0.5, (0, 0, 2, 0), 0.15, np.array([[1.0, 2.0]])))
    change(obj)
    with pytest.raises(SchemaError) as info:
        scan_from_json(obj)
    assert str(info.value).startswith(f"scan: {field}: ") and "\n" not in str(info.value)


@settings(max_examples=150)
@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
                        st.sampled_from(["vehicle", "seq", "points", "pose", "x"]), kids,
                        max_size=5), max_leaves=12))
def test_arbitrary_json_is_refused_cleanly(obj):
    try:
        scan_from_json(obj)
    except SchemaError:
        pass


def test_pose_and_map_payloads_match_their_schemas():
    validate("pose", pose_to_json("ugv", 1.5, (1.0, 2.0, 0.0, 0.3), 0))
    f = Feature(0, np.array([1.0, 2.0]), np.eye(2) * 1e-3, 12, ("uav", "ugv"))
    obj = map_to_json(3.0, "kalman", 10, 500, 2, [f])
    validate("map", obj)
    assert obj["features"][0]["cov_m2"] == [[1e-3, 0.0], [0.0, 1e-3]]
    obj["policy"] = "best"
    with pytest.raises(SchemaError, match="map: policy"):
        validate("map", obj)


def test_map_from_json_gives_the_arrays_and_refuses_what_is_not_a_map():
    from fusion.bus.codecs import map_from_json

    feats = [Feature(i, np.array([i, 2.0 * i]), np.eye(2) * (i + 1) * 1e-3, 3, ("ugv",))
             for i in range(3)]
    stamp, points, covariances = map_from_json(map_to_json(4.0, "kalman", 1, 9, 0, feats))
    assert stamp == 4.0 and points.tolist() == [[0, 0], [1, 2], [2, 4]]
    assert covariances[2].tolist() == [[3e-3, 0.0], [0.0, 3e-3]]
    obj = map_to_json(4.0, "kalman", 1, 9, 0, feats)
    obj["features"][1]["cov_m2"] = [1.0, 2.0]
    with pytest.raises(SchemaError, match="map: features/1: "):
        map_from_json(obj)
    obj = map_to_json(4.0, "kalman", 1, 9, 0, feats)
    obj["features"][0]["x_m"] = float("nan")
    with pytest.raises(SchemaError, match="finite"):
        map_from_json(obj)


@settings(max_examples=150)
@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
                        st.sampled_from(["stamp_s", "features", "x_m", "y_m", "cov_m2",
                                         "policy"]), kids, max_size=6), max_leaves=14))
def test_arbitrary_json_is_refused_cleanly_as_a_map(obj):
    from fusion.bus.codecs import map_from_json

    base = {"policy": "kalman", "scans_applied": 0, "points_applied": 0, "malformed": 0}
    for candidate in (obj, {**base, **obj} if isinstance(obj, dict) else obj):
        try:
            map_from_json(candidate)
        except SchemaError:
            pass


@pytest.mark.parametrize("key, kind", [
    ("coopnav/ugv/obstacles", "scan"), ("coopnav/map/obstacles", "map"),
    ("coopnav/truth/uav/pose", "pose"), ("coopnav/gcs/mavlink/1/HEARTBEAT", "mavlink"),
    ("coopnav/gcs/plan", "plan"), ("coopnav/gcs/roadmap", "roadmap"),
    ("coopnav/gcs/events", "event"), ("coopnav/ugv/targets", "detections"),
    ("coopnav/map/targets", "tracks"), ("coopnav/truth/targets", "truth_targets"),
    ("coopnav/truth/ugv/targets", None), ("coopnav/map/targets/1", None),
    ("coopnav/gcs/mavlink/1", None), ("other/ugv/obstacles", None),
])
def test_each_key_carries_its_kind(key, kind):
    from fusion.bus.schemas import kind_of_key, schema_of

    assert kind_of_key(key) == kind
    if kind is not None:
        assert schema_of(kind)["title"].startswith("coopnav.")


@settings(max_examples=200)
@given(st.builds(
    lambda base, drop, over: {k: v for k, v in {**base, **over}.items() if k != drop},
    st.just(scan_to_json(Scan("uav", "s", 1, 0.5, (0, 0, 2, 0), 0.15, np.array([[1.0, 2.0]])))),
    st.sampled_from(["", "seq", "pose", "points"]),
    st.dictionaries(st.sampled_from(["vehicle", "seq", "sigma_m", "points", "pose", "extra",
                                     "view"]),
                    st.none() | st.booleans() | st.integers(-2, 2) | st.floats() |
                    st.text(max_size=2) | st.lists(st.lists(st.floats(), max_size=3),
                                                   max_size=2), max_size=2)))
def test_the_fast_scan_check_accepts_only_what_the_schema_accepts(obj):
    from fusion.bus.codecs import _plainly_a_scan

    if _plainly_a_scan(obj):
        validate("scan", obj)  # raises if the fast path let through a bad scan


# ============================================================================ targets

names = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1,
                max_size=8)
points = st.lists(st.tuples(finite, finite), max_size=12).map(
    lambda p: np.array(p, dtype=float).reshape(-1, 2))


def a_look(**change):
    fields = dict(vehicle="uav", sensor="down", seq=4, stamp_s=2.5, pose=(1.0, 2.0, 2.0, 0.3),
                  sigma_m=0.15, view=(1.5, 2 * np.pi), points_m=np.array([[3.0, 4.0]]),
                  true_target=np.array([0]))
    return TargetScan(**{**fields, **change})


def a_track(track_id=1, t_s=3.0, sources=("uav", "ugv")):
    cov = np.diag([0.01, 0.02, 0.003, 0.004])
    cov[0, 2] = cov[2, 0] = 0.001
    return Track(track_id, t_s, np.array([1.0, 2.0, 0.1, -0.05]), cov, 7, 0.4, 2.8, sources)


def test_the_target_keys():
    assert detections_key("ugv") == "coopnav/ugv/targets"
    assert kind_of_key(detections_key("uav")) == "detections"
    assert (TARGETS_KEY_PATTERN, TRACKS_KEY, TRUTH_TARGETS_KEY) == (
        "coopnav/*/targets", "coopnav/map/targets", "coopnav/truth/targets")
    assert kind_of_key(TRACKS_KEY) == "tracks" and kind_of_key(TRUTH_TARGETS_KEY) == \
        "truth_targets"
    for kind, title in (("detections", "coopnav.TargetDetections"),
                        ("tracks", "coopnav.TargetTracks"),
                        ("truth_targets", "coopnav.TruthTargets")):
        from fusion.bus.schemas import schema_of
        assert schema_of(kind)["title"] == title


@settings(max_examples=100)
@given(vehicle=names, sensor=names, seq=st.integers(0, 2**40), stamp=finite,
       pose=st.tuples(finite, finite, finite, finite), sigma=st.floats(1e-4, 5.0),
       view=st.tuples(st.floats(1e-3, 100.0), st.floats(1e-3, 6.283185307179586)), pts=points)
def test_detections_round_trip(vehicle, sensor, seq, stamp, pose, sigma, view, pts):
    look = TargetScan(vehicle, sensor, seq, stamp, pose, sigma, view, pts,
                      np.arange(len(pts)))  # the truth is not sent
    obj = detections_to_json(look)
    validate("detections", obj)
    back = detections_from_json(obj)
    assert back.same_as(look) and back.view == view and back.points_m.shape == (len(pts), 2)
    assert back.true_target.tolist() == [-1] * len(pts)
    assert set(obj) == {"vehicle", "sensor", "seq", "stamp_s", "pose", "sigma_m", "view",
                        "detections"}


def test_a_look_with_no_detection_round_trips():
    obj = detections_to_json(a_look(points_m=np.empty((0, 2)), true_target=np.empty(0, int)))
    assert obj["detections"] == []
    back = detections_from_json(obj)
    assert back.points_m.shape == (0, 2) and back.true_target.shape == (0,)


@pytest.mark.parametrize("change,field", [
    (lambda o: o.pop("view"), "(top)"),
    (lambda o: o.pop("detections"), "(top)"),
    (lambda o: o.update(points=[]), "(top)"),
    (lambda o: o.update(seq=-1), "seq"),
    (lambda o: o.update(seq=True), "seq"),
    (lambda o: o.update(vehicle=""), "vehicle"),
    (lambda o: o.update(sigma_m=0.0), "sigma_m"),
    (lambda o: o.update(stamp_s="now"), "stamp_s"),
    (lambda o: o.update(stamp_s=float("nan")), "stamp_s"),
    (lambda o: o.update(sigma_m=float("inf")), "sigma_m"),
    (lambda o: o["pose"].update(yaw_rad=float("nan")), "pose"),
    (lambda o: o["pose"].pop("z_m"), "pose"),
    (lambda o: o["view"].update(fov_rad=7.0), "view/fov_rad"),
    (lambda o: o["view"].update(range_m=-1.0), "view/range_m"),
    (lambda o: o["detections"].append([1.0, 2.0, 3.0]), "detections/1"),
    (lambda o: o["detections"].append(["a", 2.0]), "detections/1/0"),
    (lambda o: o["detections"].append([float("nan"), 2.0]), "detections/1"),
    (lambda o: o.update(detections=[1.0, 2.0]), "detections/1"),
])
def test_bad_detections_name_the_field(change, field):
    obj = detections_to_json(a_look())
    change(obj)
    with pytest.raises(SchemaError) as info:
        detections_from_json(obj)
    assert str(info.value).startswith(f"detections: {field}: "), str(info.value)
    assert "\n" not in str(info.value)


@settings(max_examples=60)
@given(rows=st.lists(st.tuples(st.integers(1, 10**6), st.tuples(*[finite] * 4),
                               st.lists(finite, min_size=16, max_size=16),
                               st.integers(1, 10**6), finite, finite,
                               st.lists(names, max_size=3)),
                     max_size=5),
       stamp=finite, counts=st.tuples(*[st.integers(0, 2**40)] * 3))
def test_tracks_round_trip(rows, stamp, counts):
    tracks = [Track(i, stamp, np.array(x), np.array(c).reshape(4, 4), hits, first, last,
                    tuple(src)) for i, x, c, hits, first, last, src in rows]
    obj = tracks_to_json(stamp, tracks, *counts)
    validate("tracks", obj)
    assert (obj["scans_applied"], obj["detections_applied"], obj["malformed"]) == counts
    back_stamp, back = tracks_from_json(obj)
    assert back_stamp == stamp and len(back) == len(tracks)
    for a, b in zip(tracks, back):
        assert b.t_s == stamp and b.track_id == a.track_id and b.hits == a.hits
        assert np.array_equal(b.state, a.state) and np.array_equal(b.cov, a.cov)
        assert (b.first_seen_s, b.last_seen_s, b.sources) == (a.first_seen_s, a.last_seen_s,
                                                              a.sources)
        assert b.position_m.tolist() == a.state[:2].tolist()
        assert b.velocity_mps.tolist() == a.state[2:].tolist()


def test_a_tracks_payload_holds_the_state_and_covariance_in_its_order():
    obj = tracks_to_json(3.0, [a_track()], 10, 14, 1)
    (t,) = obj["tracks"]
    assert (t["id"], t["x_m"], t["y_m"], t["vx_mps"], t["vy_mps"]) == (1, 1.0, 2.0, 0.1, -0.05)
    assert t["cov"][0] == [0.01, 0.0, 0.001, 0.0] and t["cov"][3][3] == 0.004
    assert (t["hits"], t["first_seen_s"], t["last_seen_s"], t["sources"]) == \
        (7, 0.4, 2.8, ["uav", "ugv"])
    assert tracks_to_json(3.0, [], 0, 0, 0)["tracks"] == []


@pytest.mark.parametrize("change,field", [
    (lambda o: o.pop("malformed"), "(top)"),
    (lambda o: o.update(stamp_s=None), "stamp_s"),
    (lambda o: o.update(stamp_s=float("nan")), "stamp_s"),
    (lambda o: o.update(scans_applied=-1), "scans_applied"),
    (lambda o: o["tracks"][0].update(id=0), "tracks/0/id"),
    (lambda o: o["tracks"][0].update(hits=0), "tracks/0/hits"),
    (lambda o: o["tracks"][0].pop("vx_mps"), "tracks/0"),
    (lambda o: o["tracks"][0].update(x_m="1"), "tracks/0/x_m"),
    (lambda o: o["tracks"][0].update(y_m=float("inf")), "tracks/0/state"),
    (lambda o: o["tracks"][0]["cov"].pop(), "tracks/0/cov"),
    (lambda o: o["tracks"][0]["cov"][1].append(0.0), "tracks/0/cov/1"),
    (lambda o: o["tracks"][0]["cov"][2].__setitem__(2, float("nan")), "tracks/0/cov"),
    (lambda o: o["tracks"][0].update(sources="uav"), "tracks/0/sources"),
    (lambda o: o["tracks"][0].update(last_seen_s=float("nan")), "tracks/0/last_seen_s"),
])
def test_bad_tracks_name_the_field(change, field):
    obj = tracks_to_json(3.0, [a_track()], 10, 14, 1)
    change(obj)
    with pytest.raises(SchemaError) as info:
        tracks_from_json(obj)
    assert str(info.value).startswith(f"tracks: {field}: "), str(info.value)


@settings(max_examples=60)
@given(rows=st.lists(st.tuples(finite, finite, finite, finite, st.floats(1e-3, 10.0)),
                     max_size=6),
       stamp=finite)
def test_truth_targets_round_trip(rows, stamp):
    arr = np.array(rows, dtype=float).reshape(-1, 5)
    obj = truth_targets_to_json(stamp, arr[:, :2], arr[:, 2:4], arr[:, 4])
    validate("truth_targets", obj)
    assert [t["index"] for t in obj["targets"]] == list(range(len(rows)))
    back = truth_targets_from_json(obj)
    assert back[0] == stamp
    assert back[1].shape == (len(rows), 2) and back[2].shape == (len(rows), 2)
    assert back[3].shape == (len(rows),)
    assert np.array_equal(back[1], arr[:, :2]) and np.array_equal(back[2], arr[:, 2:4])
    assert np.array_equal(back[3], arr[:, 4])


def test_truth_targets_come_back_in_the_order_of_their_indices():
    obj = truth_targets_to_json(1.0, [[1, 1], [2, 2], [3, 3]], [[0.1, 0], [0.2, 0], [0.3, 0]],
                                [0.1, 0.2, 0.3])
    obj["targets"].reverse()
    _, pos, vel, radii = truth_targets_from_json(obj)
    assert pos[:, 0].tolist() == [1, 2, 3] and vel[:, 0].tolist() == [0.1, 0.2, 0.3]
    assert radii.tolist() == [0.1, 0.2, 0.3]
    with pytest.raises(SchemaError, match="truth_targets: .*do not agree"):
        truth_targets_to_json(1.0, [[1, 1]], [[0, 0], [0, 0]], [0.1])


@pytest.mark.parametrize("change,field", [
    (lambda o: o.pop("targets"), "(top)"),
    (lambda o: o.update(stamp_s=float("nan")), "stamp_s"),
    (lambda o: o["targets"][0].update(index=-1), "targets/0/index"),
    (lambda o: o["targets"][0].update(index=1.5), "targets/0/index"),
    (lambda o: o["targets"][0].update(radius_m=0), "targets/0/radius_m"),
    (lambda o: o["targets"][0].pop("vy_mps"), "targets/0"),
    (lambda o: o["targets"][1].update(x_m=float("nan")), "targets/1"),
    (lambda o: o["targets"][1].update(index=0), "targets"),
    (lambda o: o.update(targets={"index": 0}), "targets"),
])
def test_bad_truth_targets_name_the_field(change, field):
    obj = truth_targets_to_json(1.0, [[1, 1], [2, 2]], [[0, 0], [0, 0]], [0.1, 0.2])
    change(obj)
    with pytest.raises(SchemaError) as info:
        truth_targets_from_json(obj)
    assert str(info.value).startswith(f"truth_targets: {field}: "), str(info.value)


_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() |
                     st.text(max_size=5),
                     lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
                         st.sampled_from(["stamp_s", "tracks", "targets", "detections", "pose",
                                          "view", "cov", "index", "x_m", "id"]), kids,
                         max_size=6), max_leaves=14)


@settings(max_examples=150)
@given(_json)
def test_arbitrary_json_is_refused_cleanly_as_a_target_message(obj):
    for decode in (detections_from_json, tracks_from_json, truth_targets_from_json):
        try:
            decode(obj)
        except SchemaError:
            pass


@settings(max_examples=200)
@given(st.builds(
    lambda base, drop, over: {k: v for k, v in {**base, **over}.items() if k != drop},
    st.just(detections_to_json(a_look())),
    st.sampled_from(["", "seq", "pose", "detections", "view"]),
    st.dictionaries(st.sampled_from(["vehicle", "seq", "sigma_m", "detections", "pose", "points",
                                     "view", "extra"]),
                    st.none() | st.booleans() | st.integers(-2, 2) | st.floats() |
                    st.text(max_size=2) | st.lists(st.lists(st.floats(), max_size=3),
                                                   max_size=2) |
                    st.fixed_dictionaries({"range_m": st.floats(), "fov_rad": st.floats()}),
                    max_size=2)))
def test_the_fast_detections_check_accepts_only_what_the_schema_accepts(obj):
    from fusion.bus.codecs import _DETECTIONS_FIELDS, _plainly_a_look

    if _plainly_a_look(obj, _DETECTIONS_FIELDS, "detections"):
        validate("detections", obj)  # raises if the fast path let through a bad look
