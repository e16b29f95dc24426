"""The zenoh messages of DESIGN section 5: one documented JSON Schema per message kind, and the
codecs between them and the typed records.

| key | kind | schema |
|---|---|---|
| ``coopnav/<vehicle>/obstacles`` | one sensor scan | :data:`SCAN_SCHEMA` |
| ``coopnav/truth/<vehicle>/pose`` | a SITL vehicle's true pose | :data:`POSE_SCHEMA` |
| ``coopnav/map/obstacles`` | the fused obstacle map | :data:`MAP_SCHEMA` |

Local frame ENU metres, yaw radians counter-clockwise from east, stamps in simulated seconds.
Decoding checks a payload against its schema and raises :class:`SchemaError` (one line: the
message kind, the failing field, what was expected); it never raises anything else.
"""

from __future__ import annotations

from typing import Any

import jsonschema
import numpy as np

from vehicles.sensors import Scan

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

_VALIDATORS = {name: jsonschema.Draft202012Validator(schema) for name, schema in
               (("scan", SCAN_SCHEMA), ("pose", POSE_SCHEMA), ("map", MAP_SCHEMA))}


class SchemaError(ValueError):
    """A payload that does not match its schema; one line naming the kind and the field."""


def validate(kind: str, obj: Any) -> None:
    """Check ``obj`` against the schema of ``kind`` ("scan", "pose", "map")."""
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
            "points": np.asarray(scan.points_m, dtype=float).reshape(-1, 2).tolist()}


def scan_from_json(obj: Any) -> Scan:
    """The Scan of a decoded payload; raises SchemaError."""
    validate("scan", obj)
    p = obj["pose"]
    return Scan(obj["vehicle"], obj["sensor"], obj["seq"], float(obj["stamp_s"]),
                (float(p["x_m"]), float(p["y_m"]), float(p["z_m"]), float(p["yaw_rad"])),
                float(obj["sigma_m"]), np.array(obj["points"], dtype=float).reshape(-1, 2))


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
