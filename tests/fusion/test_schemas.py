"""The zenoh message schemas: round trips, and refusals that name the field."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.obstacle_map import Feature
from fusion.schemas import (SchemaError, map_to_json, pose_to_json, scan_from_json, scan_to_json,
                            validate)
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
    from fusion.schemas import map_from_json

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
    from fusion.schemas import map_from_json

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
    ("coopnav/gcs/events", "event"), ("coopnav/ugv/targets", None),
    ("coopnav/map/targets", None), ("coopnav/gcs/mavlink/1", None), ("other/ugv/obstacles", None),
])
def test_each_key_carries_its_kind(key, kind):
    from fusion.schemas import kind_of_key, schema_of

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
    from fusion.schemas import _plainly_a_scan

    if _plainly_a_scan(obj):
        validate("scan", obj)  # raises if the fast path let through a bad scan
