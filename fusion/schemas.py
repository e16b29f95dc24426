"""The zenoh messages of DESIGN section 5: one documented JSON Schema per message kind, and the
codecs between them and the typed records.

| key | kind | schema |
|---|---|---|
| ``coopnav/<vehicle>/obstacles`` | one sensor scan | :data:`SCAN_SCHEMA` |
| ``coopnav/truth/<vehicle>/pose`` | a SITL vehicle's true pose | :data:`POSE_SCHEMA` |
| ``coopnav/map/obstacles`` | the fused obstacle map | :data:`MAP_SCHEMA` |
| ``coopnav/gcs/mavlink/<sysid>/<NAME>`` | one MAVLink message the GCS sent or received | :data:`MAVLINK_SCHEMA` |
| ``coopnav/gcs/plan`` | the mission planner's current plan | :data:`PLAN_SCHEMA` |
| ``coopnav/gcs/roadmap`` | the planner's roadmap (nodes and free edges) | :data:`ROADMAP_SCHEMA` |
| ``coopnav/gcs/events`` | one mission event | :data:`EVENT_SCHEMA` |

:func:`kind_of_key` tells which kind a key carries (``None`` for keys with no schema of their
own, such as target tracks, which are recorded as plain JSON objects).

Local frame ENU metres, yaw radians counter-clockwise from east, stamps in simulated seconds.
Decoding checks a payload against its schema and raises :class:`SchemaError` (one line: the
message kind, the failing field, what was expected); it never raises anything else.
"""

from __future__ import annotations

import math
from typing import Any

import jsonschema
import numpy as np

from vehicles.sensors import Scan

#: the bus's keys (DESIGN section 5)
MAP_KEY = "coopnav/map/obstacles"
MAVLINK_PREFIX = "coopnav/gcs/mavlink"
PLAN_KEY = "coopnav/gcs/plan"
ROADMAP_KEY = "coopnav/gcs/roadmap"
EVENTS_KEY = "coopnav/gcs/events"

_NUMBER = {"type": "number"}
_POINT = {"type": "array", "items": _NUMBER, "minItems": 2, "maxItems": 2}

SCAN_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/obstacle_scan.json",
    "title": "coopnav.ObstacleScan",
    "description": "One sensor scan of obstacle points, published on coopnav/<vehicle>/obstacles.",
    "type": "object",
    "required": ["vehicle", "sensor", "seq", "stamp_s", "pose", "sigma_m", "points"],
    "additionalProperties": False,
    "properties": {
        "vehicle": {"type": "string", "minLength": 1, "description": "scenario vehicle name"},
        "sensor": {"type": "string", "minLength": 1, "description": "sensor id"},
        "seq": {"type": "integer", "minimum": 0, "description": "scan number, +1 per scan"},
        "stamp_s": {**_NUMBER, "description": "simulated time of the scan [s]"},
        "pose": {
            "type": "object", "description": "sensor pose when it measured (local ENU)",
            "required": ["x_m", "y_m", "z_m", "yaw_rad"], "additionalProperties": False,
            "properties": {"x_m": _NUMBER, "y_m": _NUMBER, "z_m": _NUMBER, "yaw_rad": _NUMBER},
        },
        "sigma_m": {"type": "number", "exclusiveMinimum": 0,
                    "description": "standard deviation of each point, per axis [m]"},
        "points": {"type": "array", "items": _POINT,
                   "description": "measured obstacle points [[x_m, y_m], ...]"},
        "view": {
            "type": "object",
            "description": "a ray sensor's sector (each ray returns its first hit): what it "
                           "did not hit there it saw free; absent for other sensors",
            "required": ["range_m", "fov_rad"], "additionalProperties": False,
            "properties": {"range_m": {"type": "number", "exclusiveMinimum": 0},
                           "fov_rad": {"type": "number", "exclusiveMinimum": 0,
                                       "maximum": 6.283185307179586}},
        },
    },
}

POSE_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/truth_pose.json",
    "title": "coopnav.TruthPose",
    "description": "A SITL vehicle's true pose, on coopnav/truth/<vehicle>/pose (recorded, "
                   "never read by the ground station or the fusion node).",
    "type": "object",
    "required": ["vehicle", "stamp_s", "x_m", "y_m", "z_m", "yaw_rad", "collisions"],
    "additionalProperties": False,
    "properties": {
        "vehicle": {"type": "string", "minLength": 1},
        "stamp_s": _NUMBER, "x_m": _NUMBER, "y_m": _NUMBER, "z_m": _NUMBER, "yaw_rad": _NUMBER,
        "collisions": {"type": "integer", "minimum": 0, "description": "collisions so far"},
    },
}

MAP_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/obstacle_map.json",
    "title": "coopnav.ObstacleMap",
    "description": "The fused obstacle map, on coopnav/map/obstacles.",
    "type": "object",
    "required": ["stamp_s", "policy", "scans_applied", "points_applied", "malformed",
                 "features"],
    "additionalProperties": False,
    "properties": {
        "stamp_s": _NUMBER,
        "policy": {"enum": ["kalman", "last"]},
        "scans_applied": {"type": "integer", "minimum": 0},
        "points_applied": {"type": "integer", "minimum": 0},
        "malformed": {"type": "integer", "minimum": 0,
                      "description": "scan payloads dropped as malformed so far"},
        "features": {"type": "array", "items": {
            "type": "object", "required": ["id", "x_m", "y_m", "cov_m2", "count", "sources"],
            "additionalProperties": False,
            "properties": {
                "id": {"type": "integer", "minimum": 0},
                "x_m": _NUMBER, "y_m": _NUMBER,
                "cov_m2": {"type": "array", "items": _POINT, "minItems": 2, "maxItems": 2,
                           "description": "2x2 covariance [[xx, xy], [yx, yy]] [m^2]"},
                "count": {"type": "integer", "minimum": 1},
                "sources": {"type": "array", "items": {"type": "string"}},
            },
        }},
    },
}

MAVLINK_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/mavlink_message.json",
    "title": "coopnav.MavlinkMessage",
    "description": "One MAVLink message the ground station sent to (out) or received from (in) "
                   "a vehicle, on coopnav/gcs/mavlink/<vehicle sysid>/<MESSAGE_NAME>.",
    "type": "object",
    "required": ["stamp_s", "direction", "vehicle", "sysid", "src_system", "src_component",
                 "name", "fields"],
    "additionalProperties": False,
    "properties": {
        "stamp_s": {**_NUMBER, "description": "simulated time it was sent or received [s]"},
        "direction": {"enum": ["in", "out"]},
        "vehicle": {"type": "string", "minLength": 1, "description": "the vehicle's name"},
        "sysid": {"type": "integer", "minimum": 0, "maximum": 255,
                  "description": "the vehicle's system id"},
        "src_system": {"type": "integer", "minimum": 0, "maximum": 255},
        "src_component": {"type": "integer", "minimum": 0, "maximum": 255},
        "name": {"type": "string", "minLength": 1, "description": "MAVLink message name"},
        "fields": {"type": "object", "description": "the message's fields, as pymavlink's "
                                                    "to_dict() gives them"},
    },
}

PLAN_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/plan.json",
    "title": "coopnav.Plan",
    "description": "The mission planner's plan for the UGV, on coopnav/gcs/plan, each time it "
                   "replans.",
    "type": "object",
    "required": ["stamp_s", "planner", "next_goal", "reachable", "path", "goal_vertices",
                 "velocity", "roadmap_nodes", "roadmap_edges", "replan_ms", "map_version"],
    "additionalProperties": False,
    "properties": {
        "stamp_s": _NUMBER,
        "planner": {"enum": ["adp", "potential", "oracle"]},
        "next_goal": {"type": "integer", "minimum": 0,
                      "description": "index (from 0) of the goal the UGV is heading for"},
        "reachable": {"type": "boolean"},
        "path": {"type": "array", "items": _POINT,
                 "description": "the path from the UGV through the goals [[x_m, y_m], ...]"},
        "goal_vertices": {"type": "array", "items": {"type": "integer", "minimum": 0},
                          "description": "the index in path of each goal still ahead"},
        "velocity": {"oneOf": [{"type": "null"}, _POINT],
                     "description": "a velocity target [vx, vy] m/s for velocity planners"},
        "roadmap_nodes": {"type": "integer", "minimum": 0},
        "roadmap_edges": {"type": "integer", "minimum": 0},
        "replan_ms": {**_NUMBER, "description": "wall time the plan took [ms]"},
        "map_version": {"type": "integer", "minimum": 0},
    },
}

ROADMAP_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/roadmap.json",
    "title": "coopnav.Roadmap",
    "description": "The planner's roadmap, on coopnav/gcs/roadmap when its free edges change.",
    "type": "object",
    "required": ["stamp_s", "nodes", "edges"],
    "additionalProperties": False,
    "properties": {
        "stamp_s": _NUMBER,
        "nodes": {"type": "array", "items": _POINT, "description": "[[x_m, y_m], ...]"},
        "edges": {"type": "array", "description": "free edges as node index pairs, each pair "
                                                  "once (either direction)",
                  "items": {"type": "array", "items": {"type": "integer", "minimum": 0},
                            "minItems": 2, "maxItems": 2}},
    },
}

EVENT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/event.json",
    "title": "coopnav.MissionEvent",
    "description": "One mission event of the ground station, on coopnav/gcs/events.",
    "type": "object",
    "required": ["stamp_s", "kind", "level", "text", "data"],
    "additionalProperties": False,
    "properties": {
        "stamp_s": _NUMBER,
        "kind": {"type": "string", "minLength": 1,
                 "description": "start, goal, end, unreachable, vehicle, link_lost, "
                                "link_regained, ..."},
        "level": {"enum": ["debug", "info", "warning", "error"]},
        "text": {"type": "string"},
        "data": {"type": "object", "description": "what the event is about, by kind: goal "
                                                  "{goal, t_s}; end {status, goals_reached, "
                                                  "completion_time_s, reason}; ..."},
    },
}

_SCHEMAS = {"scan": SCAN_SCHEMA, "pose": POSE_SCHEMA, "map": MAP_SCHEMA,
            "mavlink": MAVLINK_SCHEMA, "plan": PLAN_SCHEMA, "roadmap": ROADMAP_SCHEMA,
            "event": EVENT_SCHEMA}
_VALIDATORS = {name: jsonschema.Draft202012Validator(schema) for name, schema in _SCHEMAS.items()}


def schema_of(kind: str) -> dict[str, Any]:
    """The JSON Schema of a message kind (see :func:`kind_of_key`)."""
    return _SCHEMAS[kind]


def kind_of_key(key: str) -> str | None:
    """The message kind a zenoh key carries: "scan", "pose", "map", "mavlink", "plan",
    "roadmap", "event", or None for a key with no schema of its own."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != "coopnav":
        return None
    if parts[1] == "map":
        return "map" if parts[2:] == ["obstacles"] else None
    if parts[1] == "truth":
        return "pose" if len(parts) == 4 and parts[3] == "pose" else None
    if parts[1] == "gcs":
        if parts[2] == "mavlink":
            return "mavlink" if len(parts) == 5 else None
        return {"plan": "plan", "roadmap": "roadmap", "events": "event"}.get(parts[2]) \
            if len(parts) == 3 else None
    return "scan" if len(parts) == 3 and parts[2] == "obstacles" else None


class SchemaError(ValueError):
    """A payload that does not match its schema; one line naming the kind and the field."""


def validate(kind: str, obj: Any) -> None:
    """Check ``obj`` against the schema of ``kind`` (see :func:`kind_of_key`)."""
    error = jsonschema.exceptions.best_match(_VALIDATORS[kind].iter_errors(obj))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "(top)"
        raise SchemaError(f"{kind}: {where}: {error.message[:160]}")


def scan_to_json(scan: Scan) -> dict[str, Any]:
    x, y, z, yaw = (float(v) for v in scan.pose)
    return {"vehicle": scan.vehicle, "sensor": scan.sensor, "seq": int(scan.seq),
            "stamp_s": float(scan.stamp_s),
            "pose": {"x_m": x, "y_m": y, "z_m": z, "yaw_rad": yaw},
            "sigma_m": float(scan.sigma_m),
            "points": np.asarray(scan.points_m, dtype=float).reshape(-1, 2).tolist(),
            **({} if scan.view is None else
               {"view": {"range_m": float(scan.view[0]), "fov_rad": float(scan.view[1])}})}


_SCAN_FIELDS = frozenset(SCAN_SCHEMA["required"])
_VIEW_FIELDS = frozenset(("range_m", "fov_rad"))
_POSE_FIELDS = frozenset(SCAN_SCHEMA["properties"]["pose"]["required"])


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _plainly_a_scan(obj: Any) -> bool:
    """Whether ``obj`` is a scan by SCAN_SCHEMA, checked field by field: a fast path for the
    scans a fusion node reads many times a simulated second (the JSON Schema validator costs a
    millisecond a scan); anything it does not accept goes to the validator, for its reason."""
    if not isinstance(obj, dict) or obj.keys() - {"view"} != _SCAN_FIELDS:
        return False
    view = obj.get("view")
    if "view" in obj and not (isinstance(view, dict) and view.keys() == _VIEW_FIELDS and
                                 all(_number(v) and v > 0 for v in view.values()) and
                                 view["fov_rad"] <= 2 * math.pi):
        return False
    pose, points, seq = obj["pose"], obj["points"], obj["seq"]
    return (isinstance(obj["vehicle"], str) and obj["vehicle"] != ""
            and isinstance(obj["sensor"], str) and obj["sensor"] != ""
            and isinstance(seq, int) and not isinstance(seq, bool) and seq >= 0
            and _number(obj["stamp_s"]) and _number(obj["sigma_m"]) and obj["sigma_m"] > 0
            and isinstance(pose, dict) and pose.keys() == _POSE_FIELDS
            and all(_number(v) for v in pose.values())
            and isinstance(points, list)
            and all(isinstance(p, list) and len(p) == 2 and _number(p[0]) and _number(p[1])
                    for p in points))


def scan_from_json(obj: Any) -> Scan:
    """The Scan of a decoded payload; raises SchemaError."""
    if not _plainly_a_scan(obj):
        validate("scan", obj)
    p = obj["pose"]
    return Scan(obj["vehicle"], obj["sensor"], obj["seq"], float(obj["stamp_s"]),
                (float(p["x_m"]), float(p["y_m"]), float(p["z_m"]), float(p["yaw_rad"])),
                float(obj["sigma_m"]), np.array(obj["points"], dtype=float).reshape(-1, 2),
                None if "view" not in obj else (float(obj["view"]["range_m"]),
                                                float(obj["view"]["fov_rad"])))


def pose_to_json(vehicle: str, stamp_s: float, pose: tuple[float, float, float, float],
                 collisions: int) -> dict[str, Any]:
    x, y, z, yaw = (float(v) for v in pose)
    return {"vehicle": vehicle, "stamp_s": float(stamp_s), "x_m": x, "y_m": y, "z_m": z,
            "yaw_rad": yaw, "collisions": int(collisions)}


def map_to_json(stamp_s: float, policy: str, scans_applied: int, points_applied: int,
                malformed: int, features) -> dict[str, Any]:
    """The payload of ``coopnav/map/obstacles`` for a list of fusion Features."""
    return {"stamp_s": float(stamp_s), "policy": policy, "scans_applied": int(scans_applied),
            "points_applied": int(points_applied), "malformed": int(malformed),
            "features": [{"id": int(f.feature_id), "x_m": float(f.position_m[0]),
                          "y_m": float(f.position_m[1]),
                          "cov_m2": np.asarray(f.covariance_m2, dtype=float).tolist(),
                          "count": int(f.count), "sources": list(f.sources)}
                         for f in features]}


def map_from_json(obj: Any) -> tuple[float, np.ndarray, np.ndarray]:
    """The stamp, feature positions (N, 2) and covariances (N, 2, 2) of a map payload; raises
    SchemaError. Checked field by field rather than with the JSON Schema validator, which
    costs milliseconds on a map of a few hundred features, read twice a simulated second."""
    if not isinstance(obj, dict):
        raise SchemaError("map: (top): expected an object")
    for name in MAP_SCHEMA["required"]:
        if name not in obj:
            raise SchemaError(f"map: (top): {name!r} is a required property")
    stamp, features = obj["stamp_s"], obj["features"]
    if not isinstance(stamp, (int, float)) or isinstance(stamp, bool):
        raise SchemaError("map: stamp_s: expected a number")
    if not isinstance(features, list):
        raise SchemaError("map: features: expected an array")
    points = np.empty((len(features), 2))
    covariances = np.empty((len(features), 2, 2))
    for i, f in enumerate(features):
        try:
            x, y, cov = f["x_m"], f["y_m"], f["cov_m2"]
            ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (x, y)) \
                and isinstance(cov, list) and len(cov) == 2 and \
                all(isinstance(row, list) and len(row) == 2 and
                    all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
                    for row in cov)
        except (TypeError, KeyError):
            ok = False
        if not ok:
            raise SchemaError(f"map: features/{i}: expected x_m, y_m numbers and cov_m2 a 2x2 "
                              f"array of numbers")
        points[i] = (x, y)
        covariances[i] = cov
    if len(features) and not (np.isfinite(points).all() and np.isfinite(covariances).all()):
        raise SchemaError("map: features: expected finite numbers")
    return float(stamp), points, covariances
