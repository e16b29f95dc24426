"""The Foxglove side of the log's extra channels: one JSON Schema per Foxglove well-known type
coopnav writes (:data:`SCHEMAS`), the fixed channels and their schemas (:data:`CHANNELS`,
:func:`channel_schema`), and Foxglove's time (:func:`timestamp`). The views that fill them are
in :mod:`gcs.log.foxglove`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


def _obj(title: str, description: str, **props: Any) -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": props,
            "required": list(props), "additionalProperties": False}


def _arr(items: dict[str, Any], n: int | None = None) -> dict[str, Any]:
    extra = {} if n is None else {"minItems": n, "maxItems": n}
    return {"type": "array", "items": items, **extra}


def _enum(title: str, *names: str) -> dict[str, Any]:
    return {"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


_NUM, _STR, _BOOL = {"type": "number"}, {"type": "string"}, {"type": "boolean"}
_UINT = {"type": "integer", "minimum": 0}
_TIME = _obj("time", "seconds and nanoseconds", sec=_UINT,
             nsec={"type": "integer", "minimum": 0, "maximum": 999_999_999})
_VEC3 = _obj("foxglove.Vector3", "a vector in 3D space", x=_NUM, y=_NUM, z=_NUM)
_POINT3 = _obj("foxglove.Point3", "a position in 3D space", x=_NUM, y=_NUM, z=_NUM)
_QUAT = _obj("foxglove.Quaternion", "an orientation in 3D space", x=_NUM, y=_NUM, z=_NUM, w=_NUM)
_POSE = _obj("foxglove.Pose", "a position and orientation", position=_VEC3, orientation=_QUAT)
_UNIT = {"type": "number", "minimum": 0, "maximum": 1}
_COLOR = _obj("foxglove.Color", "RGBA colour, each in 0..1", r=_UNIT, g=_UNIT, b=_UNIT, a=_UNIT)
_KV = _obj("foxglove.KeyValuePair", "a key and its value", key=_STR, value=_STR)
_SIZED = dict(pose=_POSE, size=_VEC3, color=_COLOR)
_ENTITY = _obj(
    "foxglove.SceneEntity", "a visual element of a 3D scene", timestamp=_TIME,
    frame_id=_STR, id=_STR, lifetime={**_TIME, "title": "duration"}, frame_locked=_BOOL,
    metadata=_arr(_KV),
    arrows=_arr(_obj("foxglove.ArrowPrimitive", "an arrow", pose=_POSE, shaft_length=_NUM,
                     shaft_diameter=_NUM, head_length=_NUM, head_diameter=_NUM, color=_COLOR)),
    cubes=_arr(_obj("foxglove.CubePrimitive", "a box", **_SIZED)),
    spheres=_arr(_obj("foxglove.SpherePrimitive", "a sphere or ellipsoid (size: diameters)",
                      **_SIZED)),
    cylinders=_arr(_obj("foxglove.CylinderPrimitive", "a cylinder or truncated cone",
                        **_SIZED, bottom_scale=_NUM, top_scale=_NUM)),
    lines=_arr(_obj("foxglove.LinePrimitive", "points joined by lines",
                    type=_enum("foxglove.LineType", "LINE_STRIP", "LINE_LOOP", "LINE_LIST"),
                    pose=_POSE, thickness=_NUM, scale_invariant=_BOOL, points=_arr(_POINT3),
                    color=_COLOR, colors=_arr(_COLOR), indices=_arr(_UINT))),
    triangles=_arr(_obj("foxglove.TriangleListPrimitive", "triangles (point triples)",
                        pose=_POSE, points=_arr(_POINT3), color=_COLOR, colors=_arr(_COLOR),
                        indices=_arr(_UINT))),
    texts=_arr(_obj("foxglove.TextPrimitive", "a text label", pose=_POSE, billboard=_BOOL,
                    font_size=_NUM, scale_invariant=_BOOL, color=_COLOR, text=_STR)),
    models=_arr(_obj("foxglove.ModelPrimitive", "a 3D model", pose=_POSE, scale=_VEC3,
                     color=_COLOR, override_color=_BOOL, url=_STR, media_type=_STR,
                     data={"type": "string", "contentEncoding": "base64"})),
)
_DELETION = _obj("foxglove.SceneEntityDeletion", "removes earlier entities", timestamp=_TIME,
                 type=_enum("foxglove.SceneEntityDeletionType", "MATCHING_ID", "ALL"), id=_STR)


def _top(schema: dict[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}


SCHEMAS: dict[str, dict[str, Any]] = {s["title"]: _top(s) for s in (
    _obj("foxglove.SceneUpdate", "an update to the entities of a 3D scene",
         deletions=_arr(_DELETION), entities=_arr(_ENTITY)),
    _obj("foxglove.PosesInFrame", "timestamped poses in one frame", timestamp=_TIME,
         frame_id=_STR, poses=_arr(_POSE)),
    _obj("foxglove.FrameTransform", "the pose of a child frame in its parent", timestamp=_TIME,
         parent_frame_id=_STR, child_frame_id=_STR, translation=_VEC3, rotation=_QUAT),
    _obj("foxglove.LocationFix", "a satellite navigation fix", timestamp=_TIME, frame_id=_STR,
         latitude=_NUM, longitude=_NUM, altitude=_NUM, position_covariance=_arr(_NUM, 9),
         position_covariance_type=_enum("foxglove.PositionCovarianceType", "UNKNOWN",
                                        "APPROXIMATED", "DIAGONAL_KNOWN", "KNOWN")),
    _obj("foxglove.Log", "a log message", timestamp=_TIME,
         level=_enum("foxglove.LogLevel", "UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR",
                     "FATAL"),
         message=_STR, name=_STR, file=_STR, line=_UINT),
)}


@dataclass(frozen=True)
class FoxgloveChannel:
    topic: str
    schema_name: str


CHANNELS: tuple[FoxgloveChannel, ...] = tuple(FoxgloveChannel(t, s) for t, s in (
    ("/foxglove/obstacles", "foxglove.SceneUpdate"), ("/foxglove/map", "foxglove.SceneUpdate"),
    ("/foxglove/roadmap", "foxglove.SceneUpdate"), ("/foxglove/plan/path", "foxglove.PosesInFrame"),
    ("/tf", "foxglove.FrameTransform"), ("/foxglove/vehicles", "foxglove.SceneUpdate"),
    ("/foxglove/log", "foxglove.Log"), ("/foxglove/targets/truth", "foxglove.SceneUpdate"),
    ("/foxglove/targets/tracks", "foxglove.SceneUpdate"),
    ("/foxglove/plan/ctargets", "foxglove.SceneUpdate")))
"""The fixed topics; each vehicle adds ``location_topic(name)`` (``foxglove.LocationFix``)."""
_TOPIC_SCHEMAS = {c.topic: c.schema_name for c in CHANNELS}


def location_topic(vehicle_name: str) -> str:
    return f"/foxglove/{vehicle_name}/location"


def channel_schema(topic: str) -> str:
    """The schema name of a Foxglove topic; KeyError for a topic this module never emits."""
    parts = topic.split("/")
    if len(parts) == 4 and parts[:2] == ["", "foxglove"] and parts[2] and parts[3] == "location":
        return "foxglove.LocationFix"
    return _TOPIC_SCHEMAS[topic]


def timestamp(t_s: float) -> dict[str, int]:
    """Foxglove time of ``t_s`` simulated seconds (>= 0): sec = floor, nsec = the rest rounded,
    carried so that nsec < 1e9. ValueError for a negative or non-finite time."""
    t = float(t_s)
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"timestamp: expected a finite time >= 0 s, got {t_s!r}")
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return {"sec": int(sec), "nsec": int(nsec)}
