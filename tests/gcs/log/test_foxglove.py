"""The Foxglove views: every message matches its schema, geometry and units are right, and
convert never raises on a bad payload."""

from __future__ import annotations

import math
from types import SimpleNamespace

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.bus.codecs import map_to_json, pose_to_json
from gcs.log import foxglove as fx, foxglove_schemas as fxs

VALIDATORS = {name: jsonschema.Draft202012Validator(s) for name, s in fxs.SCHEMAS.items()}
SYSIDS = {1: "uav", 2: "ugv"}


def _check(topic, msg):
    VALIDATORS[fxs.channel_schema(topic)].validate(msg)


def _feature(fid, sigma, sources, x=1.0, y=2.0):
    return SimpleNamespace(feature_id=fid, position_m=np.array([x, y]),
                           covariance_m2=np.eye(2) * sigma ** 2, count=3, sources=tuple(sources))


def _map(features, t=2.5):
    return map_to_json(t, "kalman", 4, 40, 0, features)


ROADMAP = {"stamp_s": 1.0, "nodes": [[0, 0], [1, 0], [1, 1]], "edges": [[0, 1], [1, 2]]}
PLAN = {"stamp_s": 3.0, "planner": "adp", "next_goal": 0, "reachable": True,
        "path": [[0, 0], [1, 0], [1, 0], [1, 2]], "goal_vertices": [3], "velocity": None,
        "roadmap_nodes": 3, "roadmap_edges": 2, "replan_ms": 1.2, "map_version": 1}
EVENT = {"stamp_s": 4.0, "kind": "goal", "level": "warning", "text": "goal 1 reached",
         "data": {"goal": 0}}


def _track(tid, x, y, cov_xy):
    cov = np.eye(4)
    cov[:2, :2] = cov_xy
    return {"id": tid, "x_m": x, "y_m": y, "vx_mps": 0.05, "vy_mps": 0.0, "cov": cov.tolist(),
            "hits": 5, "first_seen_s": 1.0, "last_seen_s": 6.0, "sources": ["uav", "ugv"]}


TRUTH_TARGETS = {"stamp_s": 6.5, "targets": [
    {"index": 0, "x_m": 2.0, "y_m": 3.0, "vx_mps": 0.1, "vy_mps": 0.0, "radius_m": 0.15},
    {"index": 1, "x_m": 7.0, "y_m": 1.0, "vx_mps": 0.0, "vy_mps": 0.05, "radius_m": 0.25}]}
TRACKS = {"stamp_s": 6.0, "scans_applied": 30, "detections_applied": 12, "malformed": 0,
          "tracks": [_track(4, 2.1, 3.0, np.diag([0.04, 0.01])),
                     _track(7, 7.0, 1.2, [[0.05, 0.02], [0.02, 0.03]])]}
CONE = [[2.0, 3.0], [3.0, 2.5], [3.2, 3.0], [3.0, 3.5]]
PLAN_CTARGETS = {**PLAN, "ctargets": [{"id": 4, "outline": CONE}]}


def _gpi(direction="in", name="GLOBAL_POSITION_INT", sysid=1):
    return {"stamp_s": 5.25, "direction": direction, "vehicle": SYSIDS.get(sysid, "other"),
            "sysid": sysid, "src_system": sysid,
            "src_component": 1, "name": name,
            "fields": {"mavpackettype": name, "time_boot_ms": 5250, "lat": 350841000,
                       "lon": -1066198000, "alt": 1602500, "relative_alt": 2500, "vx": 0,
                       "vy": 0, "vz": 0, "hdg": 4500}}


def _rotate(q, v):
    """v rotated by the unit quaternion q (dict x, y, z, w)."""
    u, w = np.array([q["x"], q["y"], q["z"]]), q["w"]
    v = np.asarray(v, dtype=float)
    return 2 * u.dot(v) * u + (w * w - u.dot(u)) * v + 2 * w * np.cross(u, v)


def _xy(points):
    return np.array([[p["x"], p["y"]] for p in points])


# --------------------------------------------------------------------------------------------


def test_schemas_are_valid_and_named():
    assert set(fxs.SCHEMAS) == {"foxglove.SceneUpdate", "foxglove.PosesInFrame",
                               "foxglove.FrameTransform", "foxglove.LocationFix", "foxglove.Log"}
    for name, schema in fxs.SCHEMAS.items():
        jsonschema.Draft202012Validator.check_schema(schema)
        assert schema["title"] == name
    for ch in fxs.CHANNELS:
        assert fxs.channel_schema(ch.topic) == ch.schema_name in fxs.SCHEMAS
    assert fxs.channel_schema("/foxglove/uav/location") == "foxglove.LocationFix"
    with pytest.raises(KeyError):
        fxs.channel_schema("/foxglove/nope")


def test_every_builder_validates(paper):
    _check("/foxglove/obstacles", fx.scene_obstacles(paper, 0.0))
    _check("/foxglove/map", fx.scene_map(_map([_feature(0, 0.1, ["uav"]),
                                               _feature(1, 0.02, ["uav", "ugv"])])))
    _check("/foxglove/map", fx.scene_map(_map([])))
    _check("/foxglove/roadmap", fx.scene_roadmap(ROADMAP))
    _check("/foxglove/plan/path", fx.path_poses(PLAN))
    _check("/foxglove/log", fx.log_entry(EVENT))
    _check("/foxglove/uav/location", fx.location_fix(_gpi(), "uav"))
    for name in paper.vehicles:
        pose = pose_to_json(name, 1.5, (1.0, 2.0, 2.0 if name == "uav" else 0.0, 0.3), 0)
        _check("/tf", fx.vehicle_transform(pose))
        _check("/foxglove/vehicles", fx.scene_vehicles(paper, pose))


def test_scene_entities_carry_every_array(paper):
    arrays = {"metadata", "arrows", "cubes", "spheres", "cylinders", "lines", "triangles",
              "texts", "models"}
    for entity in fx.scene_obstacles(paper)["entities"]:
        assert arrays <= set(entity) and all(isinstance(entity[a], list) for a in arrays)


@settings(max_examples=300)
@given(st.floats(min_value=0.0, max_value=1e6, allow_nan=False))
def test_timestamp_round_trip(t):
    ts = fxs.timestamp(t)
    assert isinstance(ts["sec"], int) and isinstance(ts["nsec"], int)
    assert 0 <= ts["nsec"] < 1_000_000_000
    assert abs(ts["sec"] + ts["nsec"] / 1e9 - t) <= 1e-9


def test_timestamp_carries_and_rejects():
    assert fxs.timestamp(1.9999999999) == {"sec": 2, "nsec": 0}
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            fxs.timestamp(bad)


def test_yaw_90_rotates_x_onto_y_and_transform_is_the_pose():
    pose = pose_to_json("ugv", 7.0, (1.0, 2.0, 0.5, math.pi / 2), 0)
    tf = fx.vehicle_transform(pose)
    assert np.allclose(_rotate(tf["rotation"], [1, 0, 0]), [0, 1, 0])
    assert tf["child_frame_id"] == "ugv" and tf["parent_frame_id"] == fx.FIXED_FRAME
    assert tf["translation"] == {"x": 1.0, "y": 2.0, "z": 0.5}
    assert tf["timestamp"] == {"sec": 7, "nsec": 0}


def test_path_poses_point_along_the_path():
    poses = fx.path_poses(PLAN)["poses"]
    assert len(poses) == len(PLAN["path"])
    assert np.allclose(_xy([p["position"] for p in poses]), PLAN["path"])
    headings = [_rotate(p["orientation"], [1, 0, 0])[:2] for p in poses]
    assert np.allclose(headings, [[1, 0], [1, 0], [0, 1], [0, 1]])  # repeat and end keep it


def test_roadmap_is_one_line_list_of_the_nodes_and_two_indices_per_edge():
    entity, = fx.scene_roadmap(ROADMAP)["entities"]
    line, = entity["lines"]
    assert line["type"] == 2 and len(line["points"]) == len(ROADMAP["nodes"])
    assert line["indices"] == [0, 1, 1, 2]  # each edge a pair into the points
    segments = np.array(_xy(line["points"]))[line["indices"]]
    assert np.allclose(segments, [[0, 0], [1, 0], [1, 0], [1, 1]])
    assert all(p["z"] == 0.01 for p in line["points"])


def test_map_colours_by_source_and_size_grows_with_sigma():
    feats = [_feature(0, 0.05, ["uav"]), _feature(1, 0.01, ["ugv"]),
             _feature(2, 0.02, ["ugv", "uav"]), _feature(3, 0.2, ["uav"])]
    entity, = fx.scene_map(_map(feats))["entities"]
    assert entity["id"] == "fused_map" and entity["frame_id"] == fx.FIXED_FRAME
    rgb = [(s["color"]["r"], s["color"]["g"], s["color"]["b"]) for s in entity["spheres"]]
    magenta, blue, green = rgb[0], rgb[1], rgb[2]
    assert magenta[0] > 0.8 and magenta[2] > 0.8 and magenta[1] < 0.2
    assert blue[2] > 0.8 and blue[0] < 0.2 and blue[1] < 0.5
    assert green[1] > 0.5 and green[0] < 0.2 and green[2] < 0.2
    assert rgb[3] == magenta
    sizes = [s["size"]["x"] for s in entity["spheres"]]
    assert sizes == pytest.approx([0.2, 0.04, 0.08, 0.8])  # 2 x (2 sigma)
    assert entity["spheres"][0]["pose"]["position"]["x"] == 1.0


def test_obstacles_one_entity_each_and_numbered_goals(paper):
    entities = {e["id"]: e for e in fx.scene_obstacles(paper)["entities"]}
    obstacles = [e for i, e in entities.items() if i.startswith("obstacle_")]
    assert len(obstacles) == len(paper.obstacles)
    for i, obstacle in enumerate(paper.obstacles):
        tri, = entities[f"obstacle_{i}"]["triangles"]
        pts = np.array([[p["x"], p["y"], p["z"]] for p in tri["points"]])
        assert len(pts) % 3 == 0 and tri["color"]["r"] == tri["color"]["g"] == 0.0
        assert {round(z, 9) for z in pts[:, 2]} == {0.0, 0.5}
        # the top faces tile the polygon exactly
        top = pts.reshape(-1, 3, 3)
        top = top[(top[:, :, 2] == 0.5).all(axis=1)]
        u, v = top[:, 1, :2] - top[:, 0, :2], top[:, 2, :2] - top[:, 0, :2]
        area = np.sum(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])) / 2
        assert area == pytest.approx(obstacle.polygon().area, rel=1e-9)
    goals = entities["goals"]
    assert [t["text"] for t in goals["texts"]] == [str(n) for n in
                                                   range(1, len(paper.goals) + 1)]
    assert np.allclose(_xy([s["pose"]["position"] for s in goals["spheres"]]),
                       [g.position_m for g in paper.goals])
    arena, = entities["arena"]["lines"]
    assert arena["type"] == 1 and len(arena["points"]) == 4


def test_fields_of_view(paper):
    ugv, uav = paper.vehicles["ugv"], paper.vehicles["uav"]
    e, = fx.scene_vehicles(paper, pose_to_json("ugv", 1.0, (3, 3, 0, 1.0), 0))["entities"]
    assert e["id"] == e["frame_id"] == "ugv" and e["frame_locked"] is True
    assert e["cylinders"][0]["size"]["x"] == pytest.approx(2 * ugv.radius_m)
    assert e["cylinders"][0]["size"]["z"] == pytest.approx(0.2)
    wedge, = e["lines"]
    xy = _xy(wedge["points"])
    assert wedge["type"] == 1 and np.allclose(xy[0], 0.0)
    arc = xy[1:]
    assert np.allclose(np.hypot(*arc.T), ugv.sensor.range_m)
    angles = np.arctan2(arc[:, 1], arc[:, 0])
    assert angles.min() == pytest.approx(-ugv.sensor.fov_rad / 2)
    assert angles.max() == pytest.approx(ugv.sensor.fov_rad / 2)

    e, = fx.scene_vehicles(paper, pose_to_json("uav", 1.0, (3, 3, 2.0, 0.0), 0))["entities"]
    circle, = e["lines"]
    xy = _xy(circle["points"])
    assert circle["type"] == 1 and np.allclose(np.hypot(*xy.T), uav.sensor.range_m)
    assert all(p["z"] == pytest.approx(-2.0, abs=0.02) for p in circle["points"])
    fill, = e["triangles"]
    assert len(fill["indices"]) % 3 == 0 and max(fill["indices"]) < len(fill["points"])


def test_location_fix_units_and_filter():
    fix = fx.location_fix(_gpi(), "uav")
    assert fix["latitude"] == pytest.approx(35.0841)
    assert fix["longitude"] == pytest.approx(-106.6198)
    assert fix["altitude"] == pytest.approx(1602.5)
    assert fix["frame_id"] == "uav" and fix["position_covariance_type"] == 0
    assert fix["position_covariance"] == [0.0] * 9
    assert fx.location_fix(_gpi(direction="out"), "uav") is None
    assert fx.location_fix(_gpi(name="ATTITUDE"), "uav") is None


def test_log_levels():
    levels = {lv: fx.log_entry({**EVENT, "level": lv})["level"]
              for lv in ("debug", "info", "warning", "error")}
    assert levels == {"debug": 1, "info": 2, "warning": 3, "error": 4}
    log = fx.log_entry(EVENT)
    assert log["name"] == "coopnav.gcs" and log["message"] == EVENT["text"]


def test_convert_dispatches_each_kind(paper):
    cases = {
        "coopnav/map/obstacles": (_map([_feature(0, 0.1, ["uav"])]), ["/foxglove/map"]),
        "coopnav/gcs/roadmap": (ROADMAP, ["/foxglove/roadmap"]),
        "coopnav/gcs/plan": (PLAN, ["/foxglove/plan/path"]),
        "coopnav/truth/ugv/pose": (pose_to_json("ugv", 1, (1, 1, 0, 0), 0),
                                   ["/tf", "/foxglove/vehicles"]),
        "coopnav/gcs/mavlink/1/GLOBAL_POSITION_INT": (_gpi(), ["/foxglove/uav/location"]),
        "coopnav/gcs/events": (EVENT, ["/foxglove/log"]),
    }
    for key, (payload, topics) in cases.items():
        out = fx.convert(key, payload, paper, SYSIDS)
        assert [t for t, _ in out] == topics, key
        for topic, msg in out:
            _check(topic, msg)
    assert fx.convert("coopnav/gcs/mavlink/1/GLOBAL_POSITION_INT", _gpi("out"), paper,
                      SYSIDS) == []
    assert fx.convert("coopnav/gcs/mavlink/9/GLOBAL_POSITION_INT", _gpi(sysid=9), paper,
                      SYSIDS) == []
    assert fx.convert("coopnav/gcs/mavlink/1/HEARTBEAT", _gpi(name="HEARTBEAT"), paper,
                      SYSIDS) == []
    assert fx.convert("coopnav/uav/obstacles", {}, paper, SYSIDS) == []
    assert fx.convert("other/key", EVENT, paper, SYSIDS) == []
    unknown = fx.convert("coopnav/truth/ghost/pose", pose_to_json("ghost", 1, (0, 0, 0, 0), 0),
                         paper, SYSIDS)
    assert [t for t, _ in unknown] == ["/tf"]


def test_convert_rejects_malformed_payloads(paper):
    bad = [
        ("coopnav/map/obstacles", {"features": [{"x_m": 1}]}),
        ("coopnav/gcs/roadmap", {**ROADMAP, "edges": [[0, 7]]}),
        ("coopnav/gcs/plan", {**PLAN, "path": "nope"}),
        ("coopnav/truth/uav/pose", {**pose_to_json("uav", 1, (0, 0, 0, 0), 0),
                                    "x_m": math.nan}),
        ("coopnav/truth/uav/pose", {**pose_to_json("uav", -1, (0, 0, 0, 0), 0)}),
        ("coopnav/gcs/mavlink/1/GLOBAL_POSITION_INT", {**_gpi(), "fields": {"lat": 1}}),
        ("coopnav/gcs/events", {**EVENT, "level": "loud"}),
        ("coopnav/gcs/events", None),
        ("coopnav/gcs/roadmap", {**ROADMAP, "edges": [[0.5, 1.0]]}),
        ("coopnav/truth/uav/pose", {**pose_to_json("uav", 1, (0, 0, 0, 0), 0), "vehicle": 3}),
        ("coopnav/gcs/mavlink/1/GLOBAL_POSITION_INT", {**_gpi(), "sysid": True}),
        ("coopnav/map/obstacles", _map([_feature(0, 0.1, "uav")]) | {"features": [
            {"id": 0, "x_m": 1, "y_m": 1, "cov_m2": [[1, 0, 0], [0, 1, 0]], "count": 1,
             "sources": []}]}),
    ]
    for key, payload in bad:
        assert fx.convert(key, payload, paper, SYSIDS) == [], key


_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
                     lambda kids: st.lists(kids, max_size=4)
                     | st.dictionaries(st.text(max_size=8), kids, max_size=4), max_leaves=12)
_KEYS = st.sampled_from(["coopnav/map/obstacles", "coopnav/gcs/roadmap", "coopnav/gcs/plan",
                         "coopnav/truth/uav/pose", "coopnav/gcs/mavlink/1/GLOBAL_POSITION_INT",
                         "coopnav/gcs/events", "coopnav/truth/targets", "coopnav/map/targets"])
_FIELDS = ["stamp_s", "features", "nodes", "edges", "path", "vehicle", "x_m", "y_m", "z_m",
           "yaw_rad", "direction", "sysid", "name", "fields", "level", "text", "kind",
           "targets", "tracks", "ctargets"]


@settings(max_examples=300, deadline=None)
@given(_KEYS, st.dictionaries(st.sampled_from(_FIELDS) | st.text(max_size=6), _JSON,
                              max_size=8))
def test_convert_never_raises_on_arbitrary_dicts(paper, key, payload):
    out = fx.convert(key, payload, paper, SYSIDS)
    assert isinstance(out, list)
    for topic, msg in out:
        _check(topic, msg)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(["uav", "ugv"]), st.floats(0, 1e5), st.floats(-50, 50),
       st.floats(-50, 50), st.floats(0, 10), st.floats(-10, 10))
def test_any_valid_pose_converts(paper, name, t, x, y, z, yaw):
    out = fx.convert(f"coopnav/truth/{name}/pose", pose_to_json(name, t, (x, y, z, yaw), 0),
                     paper, SYSIDS)
    assert [t for t, _ in out] == ["/tf", "/foxglove/vehicles"]
    for topic, msg in out:
        _check(topic, msg)


_VALID = {"coopnav/map/obstacles": _map([_feature(0, 0.1, ["uav"]), _feature(1, 0.1, ["ugv"])]),
          "coopnav/gcs/roadmap": ROADMAP, "coopnav/gcs/plan": PLAN_CTARGETS,
          "coopnav/gcs/events": EVENT,
          "coopnav/truth/uav/pose": pose_to_json("uav", 1.0, (1, 1, 2, 0), 0),
          "coopnav/gcs/mavlink/1/GLOBAL_POSITION_INT": _gpi(),
          "coopnav/truth/targets": TRUTH_TARGETS, "coopnav/map/targets": TRACKS}


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(sorted(_VALID)), st.data())
def test_convert_survives_one_mangled_field(paper, key, data):
    """A valid payload with one field (top level or one level down) replaced by arbitrary JSON
    or removed gives valid messages or []."""
    payload = {k: (list(v) if isinstance(v, list) else dict(v) if isinstance(v, dict) else v)
               for k, v in _VALID[key].items()}
    field = data.draw(st.sampled_from(sorted(payload)))
    target = payload
    inner = payload[field]
    if isinstance(inner, dict) and inner and data.draw(st.booleans()):
        target, field = inner, data.draw(st.sampled_from(sorted(inner)))
    elif isinstance(inner, list) and inner and data.draw(st.booleans()):
        target, field = inner, data.draw(st.integers(0, len(inner) - 1))
    if isinstance(target, dict) and data.draw(st.booleans()):
        del target[field]
    else:
        target[field] = data.draw(_JSON)
    out = fx.convert(key, payload, paper, SYSIDS)
    for topic, msg in out:
        _check(topic, msg)


# ------------------------------------------------------------------------------ targets


def test_target_scenes_validate():
    _check("/foxglove/targets/truth", fx.scene_truth_targets(TRUTH_TARGETS))
    _check("/foxglove/targets/truth", fx.scene_truth_targets({**TRUTH_TARGETS, "targets": []}))
    _check("/foxglove/targets/tracks", fx.scene_tracks(TRACKS))
    _check("/foxglove/targets/tracks", fx.scene_tracks({**TRACKS, "tracks": []}))
    _check("/foxglove/plan/ctargets", fx.scene_ctargets(PLAN_CTARGETS))
    _check("/foxglove/plan/ctargets", fx.scene_ctargets({**PLAN, "ctargets": []}))
    assert fx.scene_ctargets(PLAN) is None


def _deletes_all(scene):
    deletion, = scene["deletions"]
    return deletion["type"] == 1


def test_truth_targets_are_cylinders_of_their_radius():
    scene = fx.scene_truth_targets(TRUTH_TARGETS)
    assert _deletes_all(scene)
    entities = {e["id"]: e for e in scene["entities"]}
    assert set(entities) == {"target_0", "target_1"}
    for t in TRUTH_TARGETS["targets"]:
        body, = entities[f"target_{t['index']}"]["cylinders"]
        assert body["size"]["x"] == body["size"]["y"] == pytest.approx(2 * t["radius_m"])
        assert body["pose"]["position"]["x"] == t["x_m"]
        assert body["pose"]["position"]["y"] == t["y_m"]
        assert body["pose"]["position"]["z"] == pytest.approx(body["size"]["z"] / 2)
    assert entities["target_1"]["texts"][0]["text"] == "T1"


def test_tracks_replace_the_scene_and_a_lost_track_disappears():
    scene = fx.scene_tracks(TRACKS)
    assert _deletes_all(scene)
    assert [e["id"] for e in scene["entities"]] == ["track_4", "track_7"]
    track = scene["entities"][0]
    assert track["texts"][0]["text"] == "4"
    mean, = track["spheres"]
    assert (mean["pose"]["position"]["x"], mean["pose"]["position"]["y"]) == (2.1, 3.0)
    assert {m["key"]: m["value"] for m in track["metadata"]}["sources"] == "uav,ugv"
    later = fx.scene_tracks({**TRACKS, "stamp_s": 7.0, "tracks": TRACKS["tracks"][1:]})
    assert _deletes_all(later) and [e["id"] for e in later["entities"]] == ["track_7"]
    assert fx.scene_tracks(TRACKS) == scene  # deterministic


def _ellipse(track):
    """The (N, 2) ellipse of a one-track scene, relative to the track's mean."""
    entity, = fx.scene_tracks({**TRACKS, "tracks": [track]})["entities"]
    line, = entity["lines"]
    assert line["type"] == 0 and line["points"][0] == line["points"][-1]  # a closed strip
    return _xy(line["points"]) - [track["x_m"], track["y_m"]]


def test_track_ellipse_is_2_sigma_along_the_axes_of_a_diagonal_covariance():
    d = _ellipse(_track(1, 2.0, 3.0, np.diag([0.09, 0.01])))
    assert np.abs(d[:, 0]).max() == pytest.approx(0.6)   # 2 x 0.3
    assert np.abs(d[:, 1]).max() == pytest.approx(0.2)   # 2 x 0.1


def test_track_ellipse_is_2_sigma_along_the_principal_axes_of_a_rotated_covariance():
    a = math.radians(60)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    cov = rot @ np.diag([0.16, 0.0025]) @ rot.T
    d = _ellipse(_track(1, 2.0, 3.0, cov))
    assert np.abs(d @ rot[:, 0]).max() == pytest.approx(0.8)   # 2 x 0.4
    assert np.abs(d @ rot[:, 1]).max() == pytest.approx(0.1)   # 2 x 0.05
    # not the extents along x and y
    assert np.abs(d[:, 0]).max() < 0.5


def test_ctargets_are_closed_outlines_per_track():
    scene = fx.scene_ctargets(PLAN_CTARGETS)
    assert _deletes_all(scene)
    entity, = scene["entities"]
    assert entity["id"] == "ctarget_4"
    line, = entity["lines"]
    xy = _xy(line["points"])
    assert line["type"] == 0 and np.allclose(xy, [*CONE, CONE[0]])
    assert all(p["z"] == pytest.approx(fx.CTARGET_Z_M) for p in line["points"])


def test_convert_dispatches_the_target_messages(paper):
    cases = {
        "coopnav/truth/targets": (TRUTH_TARGETS, ["/foxglove/targets/truth"]),
        "coopnav/map/targets": (TRACKS, ["/foxglove/targets/tracks"]),
        "coopnav/gcs/plan": (PLAN_CTARGETS, ["/foxglove/plan/path", "/foxglove/plan/ctargets"]),
        "coopnav/uav/targets": ({"vehicle": "uav", "stamp_s": 1.0, "detections": []}, []),
    }
    for key, (payload, topics) in cases.items():
        out = fx.convert(key, payload, paper, SYSIDS)
        assert [t for t, _ in out] == topics, key
        for topic, msg in out:
            _check(topic, msg)
    # a bad cone costs the plan its cones only, a bad path its path only
    bad_cone = {**PLAN_CTARGETS, "ctargets": [{"id": "4", "outline": CONE}]}
    assert [t for t, _ in fx.convert("coopnav/gcs/plan", bad_cone, paper, SYSIDS)] == \
        ["/foxglove/plan/path"]
    bad_path = {**PLAN_CTARGETS, "path": "nope"}
    assert [t for t, _ in fx.convert("coopnav/gcs/plan", bad_path, paper, SYSIDS)] == \
        ["/foxglove/plan/ctargets"]


def test_convert_rejects_malformed_target_payloads(paper):
    track = TRACKS["tracks"][0]
    bad = [
        ("coopnav/truth/targets", {**TRUTH_TARGETS, "targets": "nope"}),
        ("coopnav/truth/targets", {**TRUTH_TARGETS, "stamp_s": -1.0}),
        ("coopnav/truth/targets", {"stamp_s": 1.0, "targets": [
            {**TRUTH_TARGETS["targets"][0], "radius_m": math.inf}]}),
        ("coopnav/map/targets", {**TRACKS, "tracks": [{**track, "cov": [[1, 0], [0, 1]]}]}),
        ("coopnav/map/targets", {**TRACKS, "tracks": [{**track, "id": 1.5}]}),
        ("coopnav/map/targets", {"tracks": []}),
    ]
    for key, payload in bad:
        assert fx.convert(key, payload, paper, SYSIDS) == [], key
