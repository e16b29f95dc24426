"""The zenoh messages of DESIGN section 5: one documented JSON Schema per message kind, and the
codecs between them and the typed records.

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

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import jsonschema
import numpy as np

from vehicles.detection import TargetScan
from vehicles.sensors import Scan

if TYPE_CHECKING:  # imported where a Track is made: filterpy costs a second to load, and most
    from fusion.tracker import Track  # processes that speak these messages never track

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


def _finite(kind: str, where: str, values: Any) -> np.ndarray:
    """``values`` (numbers, or rectangular lists of them, as a schema has checked them) as a
    float array; raises SchemaError unless every number is finite (an integer too large for a
    float, which JSON allows, is not)."""
    try:
        arr = np.asarray(values, dtype=float)
    except OverflowError:
        raise SchemaError(f"{kind}: {where}: expected finite numbers (an integer too large "
                          f"for a float)") from None
    if not np.isfinite(arr).all():
        if arr.ndim == 2:  # rows of a list: name the first bad one
            where = f"{where}/{int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])}"
        raise SchemaError(f"{kind}: {where}: expected finite numbers")
    return arr


def _plainly_a_look(obj: Any, required: frozenset[str], points: str) -> bool:
    """Whether ``obj`` is a sensor look (a scan, or target detections) of exactly the fields
    ``required`` (and an optional ``view`` where it is not among them), its points under
    ``points``, checked field by field: a fast path for the looks a fusion node reads many
    times a simulated second (the JSON Schema validator costs a millisecond a look); anything
    it does not accept goes to the validator, for its reason."""
    if not isinstance(obj, dict) or obj.keys() - ({"view"} - required) != required:
        return False
    view = obj.get("view")
    if "view" in obj and not (isinstance(view, dict) and view.keys() == _VIEW_FIELDS and
                                 all(_number(v) and v > 0 for v in view.values()) and
                                 view["fov_rad"] <= 2 * math.pi):
        return False
    pose, pts, seq = obj["pose"], obj[points], obj["seq"]
    return (isinstance(obj["vehicle"], str) and obj["vehicle"] != ""
            and isinstance(obj["sensor"], str) and obj["sensor"] != ""
            and isinstance(seq, int) and not isinstance(seq, bool) and 0 <= seq <= MAX_INTEGER
            and _number(obj["stamp_s"]) and _number(obj["sigma_m"]) and obj["sigma_m"] > 0
            and isinstance(pose, dict) and pose.keys() == _POSE_FIELDS
            and all(_number(v) for v in pose.values())
            and isinstance(pts, list)
            and all(isinstance(p, list) and len(p) == 2 and _number(p[0]) and _number(p[1])
                    for p in pts))


def _plainly_a_scan(obj: Any) -> bool:
    """Whether ``obj`` is a scan by SCAN_SCHEMA (:func:`_plainly_a_look`)."""
    return _plainly_a_look(obj, _SCAN_FIELDS, "points")


def scan_from_json(obj: Any) -> Scan:
    """The Scan of a decoded payload; raises SchemaError (also for a number that is not
    finite)."""
    if not _plainly_a_scan(obj):
        validate("scan", obj)
    stamp, pose, sigma, view = _look_numbers("scan", obj)
    points = _finite("scan", "points", obj["points"]).reshape(-1, 2)
    return Scan(obj["vehicle"], obj["sensor"], int(obj["seq"]), stamp, pose, sigma, points,
                view)


def _look_numbers(kind: str, obj: dict[str, Any]
                  ) -> tuple[float, tuple[float, float, float, float], float,
                             tuple[float, float] | None]:
    """The stamp, pose, sigma and view (None: none) of a look (a scan, or target detections)
    that matches its schema, each checked finite (:func:`_finite`)."""
    p = obj["pose"]
    stamp = float(_finite(kind, "stamp_s", obj["stamp_s"]))
    x, y, z, yaw = _finite(kind, "pose", (p["x_m"], p["y_m"], p["z_m"], p["yaw_rad"])).tolist()
    sigma = float(_finite(kind, "sigma_m", obj["sigma_m"]))
    view = None
    if "view" in obj:
        range_m, fov_rad = _finite(kind, "view", (obj["view"]["range_m"],
                                                  obj["view"]["fov_rad"])).tolist()
        view = (range_m, fov_rad)
    return stamp, (x, y, z, yaw), sigma, view


def pose_to_json(vehicle: str, stamp_s: float, pose: tuple[float, float, float, float],
                 collisions: int, source: str | None = None) -> dict[str, Any]:
    x, y, z, yaw = (float(v) for v in pose)
    out = {"vehicle": vehicle, "stamp_s": float(stamp_s), "x_m": x, "y_m": y, "z_m": z,
           "yaw_rad": yaw, "collisions": int(collisions)}
    if source is not None:
        out["source"] = source
    return out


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
    stamp = float(_finite("map", "stamp_s", stamp))
    if not isinstance(features, list):
        raise SchemaError("map: features: expected an array")
    positions, covs = [], []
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
        positions.append((x, y))
        covs.append(cov)
    points = _finite("map", "features", positions).reshape(-1, 2)
    covariances = _finite("map", "features", covs).reshape(-1, 2, 2)
    return stamp, points, covariances


# --------------------------------------------------------------------------- targets

_DETECTIONS_FIELDS = frozenset(DETECTIONS_SCHEMA["required"])


def detections_key(vehicle: str) -> str:
    """The key of ``vehicle``'s target detections."""
    return f"coopnav/{vehicle}/targets"


def detections_to_json(scan: TargetScan) -> dict[str, Any]:
    """The payload of ``coopnav/<vehicle>/targets`` for one look (``true_target``, simulation
    bookkeeping, is not sent)."""
    x, y, z, yaw = (float(v) for v in scan.pose)
    return {"vehicle": scan.vehicle, "sensor": scan.sensor, "seq": int(scan.seq),
            "stamp_s": float(scan.stamp_s),
            "pose": {"x_m": x, "y_m": y, "z_m": z, "yaw_rad": yaw},
            "sigma_m": float(scan.sigma_m),
            "view": {"range_m": float(scan.view[0]), "fov_rad": float(scan.view[1])},
            "detections": np.asarray(scan.points_m, dtype=float).reshape(-1, 2).tolist()}


def detections_from_json(obj: Any) -> TargetScan:
    """The TargetScan of a detections payload (``true_target`` all -1: unknown); raises
    SchemaError."""
    if not _plainly_a_look(obj, _DETECTIONS_FIELDS, "detections"):
        validate("detections", obj)
    stamp, pose, sigma, view = _look_numbers("detections", obj)
    assert view is not None  # required by the schema
    points = _finite("detections", "detections", obj["detections"]).reshape(-1, 2)
    return TargetScan(obj["vehicle"], obj["sensor"], int(obj["seq"]), stamp, pose, sigma, view,
                      points, np.full(len(points), -1, dtype=np.int64))


def tracks_to_json(stamp_s: float, tracks: Sequence[Track], scans_applied: int,
                   detections_applied: int, malformed: int) -> dict[str, Any]:
    """The payload of ``coopnav/map/targets``: the tracks (predicted to ``stamp_s``) and the
    tracker's counts (``malformed``: payloads dropped so far)."""
    return {"stamp_s": float(stamp_s), "scans_applied": int(scans_applied),
            "detections_applied": int(detections_applied), "malformed": int(malformed),
            "tracks": [{"id": int(t.track_id),
                        "x_m": float(t.state[0]), "y_m": float(t.state[1]),
                        "vx_mps": float(t.state[2]), "vy_mps": float(t.state[3]),
                        "cov": np.asarray(t.cov, dtype=float).reshape(4, 4).tolist(),
                        "hits": int(t.hits), "first_seen_s": float(t.first_seen_s),
                        "last_seen_s": float(t.last_seen_s), "sources": list(t.sources)}
                       for t in tracks]}


def tracks_from_json(obj: Any) -> tuple[float, tuple[Track, ...]]:
    """The stamp and the tracks (each at that stamp) of a tracks payload; raises SchemaError."""
    from fusion.tracker import Track  # see the imports above

    validate("tracks", obj)
    stamp = float(_finite("tracks", "stamp_s", obj["stamp_s"]))
    out = []
    for i, t in enumerate(obj["tracks"]):
        where = f"tracks/{i}"
        state = _finite("tracks", f"{where}/state", (t["x_m"], t["y_m"], t["vx_mps"],
                                                     t["vy_mps"]))
        cov = _finite("tracks", f"{where}/cov", [v for row in t["cov"] for v in row]
                      ).reshape(4, 4)
        first = float(_finite("tracks", f"{where}/first_seen_s", t["first_seen_s"]))
        last = float(_finite("tracks", f"{where}/last_seen_s", t["last_seen_s"]))
        out.append(Track(int(t["id"]), stamp, state, cov, int(t["hits"]), first, last,
                         tuple(t["sources"])))
    return stamp, tuple(out)


def truth_targets_to_json(stamp_s: float, positions_m: np.ndarray, velocities_mps: np.ndarray,
                          radii_m: np.ndarray) -> dict[str, Any]:
    """The payload of ``coopnav/truth/targets``: target i's position (T, 2), velocity (T, 2)
    and radius (T,), indexed 0 .. T-1.

    Raises:
        SchemaError: the three do not describe the same targets.
    """
    pos = np.asarray(positions_m, dtype=float).reshape(-1, 2)
    vel = np.asarray(velocities_mps, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii_m, dtype=float).reshape(-1)
    if not len(pos) == len(vel) == len(radii):
        raise SchemaError(f"truth_targets: (top): {len(pos)} positions, {len(vel)} velocities "
                          f"and {len(radii)} radii do not agree")
    return {"stamp_s": float(stamp_s),
            "targets": [{"index": i, "x_m": float(p[0]), "y_m": float(p[1]),
                         "vx_mps": float(v[0]), "vy_mps": float(v[1]), "radius_m": float(r)}
                        for i, (p, v, r) in enumerate(zip(pos, vel, radii))]}


def truth_targets_from_json(obj: Any) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The stamp, positions (T, 2), velocities (T, 2) and radii (T,) of a truth payload, in the
    order of the targets' indices; raises SchemaError (also for an index given twice)."""
    validate("truth_targets", obj)
    stamp = float(_finite("truth_targets", "stamp_s", obj["stamp_s"]))
    targets = obj["targets"]
    rows = _finite("truth_targets", "targets",
                   [[t["x_m"], t["y_m"], t["vx_mps"], t["vy_mps"], t["radius_m"]]
                    for t in targets]).reshape(-1, 5)
    indices = np.array([int(t["index"]) for t in targets], dtype=np.int64)
    if len(np.unique(indices)) != len(indices):
        raise SchemaError("truth_targets: targets: an index given twice")
    rows = rows[np.argsort(indices, kind="stable")]
    return stamp, rows[:, :2].copy(), rows[:, 2:4].copy(), rows[:, 4].copy()
