"""The bus's keys and messages: one documented JSON Schema per message kind (their codecs
to and from the typed records are in :mod:`fusion.bus.codecs`).

| key | kind | schema |
|---|---|---|
| ``coopnav/<vehicle>/obstacles`` | one sensor scan | :data:`SCAN_SCHEMA` |
| ``coopnav/<vehicle>/targets`` | one look for targets | :data:`DETECTIONS_SCHEMA` |
| ``coopnav/truth/<vehicle>/pose`` | a SITL vehicle's true pose | :data:`POSE_SCHEMA` |
| ``coopnav/truth/targets`` | the SITL targets' true states | :data:`TRUTH_TARGETS_SCHEMA` |
| ``coopnav/map/obstacles`` | the fused obstacle map | :data:`MAP_SCHEMA` |
| ``coopnav/map/targets`` | the fused target tracks | :data:`TRACKS_SCHEMA` |
| ``coopnav/gcs/mavlink/<sysid>/<NAME>`` | one MAVLink message the GCS sent or received | :data:`MAVLINK_SCHEMA` |
| ``coopnav/gcs/plan`` | the mission planner's current plan | :data:`PLAN_SCHEMA` |
| ``coopnav/gcs/roadmap`` | the planner's roadmap (nodes and free edges) | :data:`ROADMAP_SCHEMA` |
| ``coopnav/gcs/events`` | one mission event | :data:`EVENT_SCHEMA` |

:func:`kind_of_key` tells which kind a key carries (``None`` for keys with no schema of their
own, which are recorded as plain JSON objects).

Local frame ENU metres, yaw radians counter-clockwise from east, stamps in simulated seconds.
Decoding checks a payload against its schema and raises :class:`SchemaError` (one line: the
message kind, the failing field, what was expected); it never raises anything else. The
decoders also refuse a number that is not finite, and an integer too large for a float (JSON
Schema can say neither; a NaN can reach them in process, or in a JSON text that was not strict,
and JSON integers have no bound). Integer fields (sequence numbers, ids, counts) are at most
:data:`MAX_INTEGER`. Whether a well-formed scan is plausible (its pose, sigma and points) is
the fusion's to judge (:func:`fusion.fuser.implausible`), not the schema's.
"""

from __future__ import annotations

from typing import Any

import jsonschema

#: the bus's keys (DESIGN section 5)
MAP_KEY = "coopnav/map/obstacles"
#: every vehicle's target detections (:func:`detections_key`), the fused tracks and the truth
TARGETS_KEY_PATTERN = "coopnav/*/targets"
TRACKS_KEY = "coopnav/map/targets"
TRUTH_TARGETS_KEY = "coopnav/truth/targets"
MAVLINK_PREFIX = "coopnav/gcs/mavlink"
PLAN_KEY = "coopnav/gcs/plan"
ROADMAP_KEY = "coopnav/gcs/roadmap"
EVENTS_KEY = "coopnav/gcs/events"

_NUMBER = {"type": "number"}
#: the largest integer field (a sequence number, an id, a count) a payload may carry: an int64,
#: so that every one is a float and an int64 array element exactly as it is a JSON integer
MAX_INTEGER = 2 ** 63 - 1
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
        "seq": {"type": "integer", "minimum": 0, "maximum": MAX_INTEGER,
                "description": "scan number, +1 per scan"},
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
        "source": {"type": "string", "description": "where the pose comes from, when not a "
                                                    "coopnav SITL vehicle: simstate (ArduPilot "
                                                    "SITL's simulator) or reports (the "
                                                    "vehicle's own)"},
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
                      "description": "scan payloads dropped as malformed, or refused as no "
                                     "sensor's (fusion.fuser.implausible), so far"},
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
        "pursuit": {"oneOf": [{"type": "null"}, {"type": "integer", "minimum": 1}],
                    "description": "the id of the target track the path pursues, if any"},
        "ctargets": {"type": "array", "description": "the C-targets (Proposition 4.2) of the "
                     "tracks the planner weighed: where each target can be over its horizon",
                     "items": {"type": "object", "required": ["id", "outline"],
                               "additionalProperties": False,
                               "properties": {"id": {"type": "integer", "minimum": 1},
                                              "outline": {"type": "array", "items": _POINT}}}},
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

_POSE = SCAN_SCHEMA["properties"]["pose"]
_VIEW = SCAN_SCHEMA["properties"]["view"]

DETECTIONS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/target_detections.json",
    "title": "coopnav.TargetDetections",
    "description": "One look of a sensor for targets, published on coopnav/<vehicle>/targets: "
                   "the targets it detected in its view (paper (10)); none says it saw no "
                   "target there. Numbers finite.",
    "type": "object",
    "required": ["vehicle", "sensor", "seq", "stamp_s", "pose", "sigma_m", "view",
                 "detections"],
    "additionalProperties": False,
    "properties": {
        "vehicle": {"type": "string", "minLength": 1, "description": "scenario vehicle name"},
        "sensor": {"type": "string", "minLength": 1, "description": "sensor id"},
        "seq": {"type": "integer", "minimum": 0, "maximum": MAX_INTEGER,
                "description": "look number, +1 per look of the vehicle"},
        "stamp_s": {**_NUMBER, "description": "simulated time of the look [s]"},
        "pose": {**_POSE, "description": "sensor pose when it looked (local ENU)"},
        "sigma_m": {"type": "number", "exclusiveMinimum": 0,
                    "description": "standard deviation of each detection, per axis [m]"},
        "view": {**_VIEW, "description": "the field of view: range and full angle about the "
                                         "yaw (2 pi for the UAV's downward footprint)"},
        "detections": {"type": "array", "items": _POINT,
                       "description": "detected target positions [[x_m, y_m], ...]"},
    },
}

_COV4 = {"type": "array", "minItems": 4, "maxItems": 4,
         "items": {"type": "array", "items": _NUMBER, "minItems": 4, "maxItems": 4}}

TRACKS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/target_tracks.json",
    "title": "coopnav.TargetTracks",
    "description": "The fused target tracks, on coopnav/map/targets, predicted to stamp_s. "
                   "Numbers finite.",
    "type": "object",
    "required": ["stamp_s", "scans_applied", "detections_applied", "malformed", "tracks"],
    "additionalProperties": False,
    "properties": {
        "stamp_s": _NUMBER,
        "scans_applied": {"type": "integer", "minimum": 0,
                          "description": "target looks applied so far"},
        "detections_applied": {"type": "integer", "minimum": 0},
        "malformed": {"type": "integer", "minimum": 0,
                      "description": "payloads dropped as malformed, and looks refused as no "
                                     "sensor's (fusion.fuser.implausible), so far"},
        "tracks": {"type": "array", "items": {
            "type": "object",
            "required": ["id", "x_m", "y_m", "vx_mps", "vy_mps", "cov", "hits",
                         "first_seen_s", "last_seen_s", "sources"],
            "additionalProperties": False,
            "properties": {
                "id": {"type": "integer", "minimum": 1, "maximum": MAX_INTEGER,
                       "description": "track id, from 1, never reused"},
                "x_m": _NUMBER, "y_m": _NUMBER, "vx_mps": _NUMBER, "vy_mps": _NUMBER,
                "cov": {**_COV4, "description": "4x4 state covariance, order x, y, vx, vy "
                                                "[m^2, m^2/s, m^2/s^2]"},
                "hits": {"type": "integer", "minimum": 1, "maximum": MAX_INTEGER,
                         "description": "detections that updated it"},
                "first_seen_s": {**_NUMBER, "description": "stamp of its first detection"},
                "last_seen_s": {**_NUMBER, "description": "stamp of its last detection"},
                "sources": {"type": "array", "items": {"type": "string"},
                            "description": "vehicles whose detections updated it"},
            },
        }},
    },
}

TRUTH_TARGETS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://coopnav.invalid/schemas/truth_targets.json",
    "title": "coopnav.TruthTargets",
    "description": "The SITL targets' true states, on coopnav/truth/targets (recorded, never "
                   "read by the ground station or the fusion node). Numbers finite.",
    "type": "object",
    "required": ["stamp_s", "targets"],
    "additionalProperties": False,
    "properties": {
        "stamp_s": _NUMBER,
        "targets": {"type": "array", "items": {
            "type": "object",
            "required": ["index", "x_m", "y_m", "vx_mps", "vy_mps", "radius_m"],
            "additionalProperties": False,
            "properties": {
                "index": {"type": "integer", "minimum": 0, "maximum": MAX_INTEGER,
                          "description": "the target's index in the scenario"},
                "x_m": _NUMBER, "y_m": _NUMBER, "vx_mps": _NUMBER, "vy_mps": _NUMBER,
                "radius_m": {"type": "number", "exclusiveMinimum": 0},
            },
        }},
    },
}

_SCHEMAS = {"scan": SCAN_SCHEMA, "pose": POSE_SCHEMA, "map": MAP_SCHEMA,
            "mavlink": MAVLINK_SCHEMA, "plan": PLAN_SCHEMA, "roadmap": ROADMAP_SCHEMA,
            "event": EVENT_SCHEMA, "detections": DETECTIONS_SCHEMA, "tracks": TRACKS_SCHEMA,
            "truth_targets": TRUTH_TARGETS_SCHEMA}
_VALIDATORS = {name: jsonschema.Draft202012Validator(schema) for name, schema in _SCHEMAS.items()}


def schema_of(kind: str) -> dict[str, Any]:
    """The JSON Schema of a message kind (see :func:`kind_of_key`)."""
    return _SCHEMAS[kind]


def kind_of_key(key: str) -> str | None:
    """The message kind a zenoh key carries: "scan", "detections", "pose", "truth_targets",
    "map", "tracks", "mavlink", "plan", "roadmap", "event", or None for a key with no schema
    of its own."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != "coopnav":
        return None
    if parts[1] == "map":
        return {"obstacles": "map", "targets": "tracks"}.get(parts[2]) \
            if len(parts) == 3 else None
    if parts[1] == "truth":
        if len(parts) == 3:
            return "truth_targets" if parts[2] == "targets" else None
        return "pose" if len(parts) == 4 and parts[3] == "pose" else None
    if parts[1] == "gcs":
        if parts[2] == "mavlink":
            return "mavlink" if len(parts) == 5 else None
        return {"plan": "plan", "roadmap": "roadmap", "events": "event"}.get(parts[2]) \
            if len(parts) == 3 else None
    if len(parts) != 3:
        return None
    return {"obstacles": "scan", "targets": "detections"}.get(parts[2])


class SchemaError(ValueError):
    """A payload that does not match its schema; one line naming the kind and the field."""


def validate(kind: str, obj: Any) -> None:
    """Check ``obj`` against the schema of ``kind`` (see :func:`kind_of_key`)."""
    error = jsonschema.exceptions.best_match(_VALIDATORS[kind].iter_errors(obj))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "(top)"
        raise SchemaError(f"{kind}: {where}: {error.message[:160]}")
