"""Foxglove views of coopnav's bus messages: pure functions from bus payloads (JSON dicts, see
:mod:`fusion.bus.schemas`) to JSON messages of Foxglove's well-known schemas, and one JSON Schema per
Foxglove type used (:data:`gcs.log.foxglove_schemas.SCHEMAS`), so that an MCAP log opens in Foxglove with a 3D scene.

The recorder calls :func:`convert` for every bus message it records and writes the pairs it
returns on extra channels: schema name as in :data:`~gcs.log.foxglove_schemas.SCHEMAS` (encoding ``jsonschema``), message
encoding ``json``. Nothing here does I/O.

| topic | schema | from |
|---|---|---|
| ``/foxglove/obstacles`` | ``foxglove.SceneUpdate`` | the scenario (:func:`scene_obstacles`) |
| ``/foxglove/map`` | ``foxglove.SceneUpdate`` | ``coopnav/map/obstacles`` |
| ``/foxglove/roadmap`` | ``foxglove.SceneUpdate`` | ``coopnav/gcs/roadmap`` |
| ``/foxglove/plan/path`` | ``foxglove.PosesInFrame`` | ``coopnav/gcs/plan`` |
| ``/tf`` | ``foxglove.FrameTransform`` | ``coopnav/truth/<vehicle>/pose`` |
| ``/foxglove/vehicles`` | ``foxglove.SceneUpdate`` | ``coopnav/truth/<vehicle>/pose`` |
| ``/foxglove/<vehicle>/location`` | ``foxglove.LocationFix`` | GLOBAL_POSITION_INT received |
| ``/foxglove/log`` | ``foxglove.Log`` | ``coopnav/gcs/events`` |
| ``/foxglove/targets/truth`` | ``foxglove.SceneUpdate`` | ``coopnav/truth/targets`` |
| ``/foxglove/targets/tracks`` | ``foxglove.SceneUpdate`` | ``coopnav/map/targets`` |
| ``/foxglove/plan/ctargets`` | ``foxglove.SceneUpdate`` | ``coopnav/gcs/plan`` (its ``ctargets``) |

The target scenes (:func:`scene_truth_targets`, :func:`scene_tracks`, :func:`scene_ctargets`)
each start with an ``ALL`` deletion (Foxglove applies a message's deletions before its
entities), then give the whole current set, one entity per target, track or C-target under an id
made of its index or track id: a track or cone that is gone disappears with the next message.

Frames: the fixed frame ``world`` is coopnav's local ENU frame in metres (x east, y north, z up,
origin at the arena's bottom-left corner); each vehicle has a frame named after it (``/tf``), at
its true position, x along its heading. Yaw is radians counter-clockwise from east, orientation
the quaternion (0, 0, sin(yaw/2), cos(yaw/2)). Timestamps are simulated seconds since the run's
start, as Foxglove ``{"sec", "nsec"}``. Colours are RGBA in 0..1.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient
from shapely.ops import triangulate

from fusion.bus.schemas import kind_of_key
from vehicles.scenario import Scenario, VehicleKind

from gcs.log.targets import (TRACKS_KEY, TRUTH_TARGETS_KEY, ellipse_m, track_frame_from_json,
                             truth_sample_from_json)
from gcs.log.foxglove_schemas import location_topic, timestamp

FIXED_FRAME = "world"
OBSTACLE_HEIGHT_M = 0.5
_ARC_SEGMENTS = 48  # segments of a full circle of field of view

# --------------------------------------------------------------------------------------------
# JSON Schemas (Draft 2020-12), following the field layout of docs.foxglove.dev


# --------------------------------------------------------------------------------------------
# Building blocks


_ZERO = {"sec": 0, "nsec": 0}


def _num(d: dict[str, Any], key: str) -> float:
    """A finite number field of a payload (TypeError / ValueError otherwise; bools refused)."""
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{key}: expected a finite number, got {v!r}")
    return float(v)


def _text(d: dict[str, Any], key: str) -> str:
    v = d[key]
    if not isinstance(v, str) or not v:
        raise ValueError(f"{key}: expected a non-empty string, got {v!r}")
    return v


def _xy_array(v: Any) -> np.ndarray:
    """(N, 2) float array of a [[x, y], ...] list (ValueError for anything else)."""
    if not isinstance(v, list) or any(isinstance(q, bool) for p in v for q in p):
        raise ValueError("expected [[x, y], ...]")
    a = np.asarray(v, dtype=float) if v else np.zeros((0, 2))
    if a.ndim != 2 or a.shape[1] != 2 or not np.isfinite(a).all():
        raise ValueError("expected [[x, y], ...] of finite numbers")
    return a


def _vec(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def _quat(yaw_rad: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw_rad / 2.0), "w": math.cos(yaw_rad / 2.0)}


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw_rad: float = 0.0) -> dict:
    return {"position": _vec(x, y, z), "orientation": _quat(yaw_rad)}


def _rgba(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def _points(xyz: np.ndarray) -> list[dict[str, float]]:
    """Point3 list of an (N, 3) array."""
    return [{"x": x, "y": y, "z": z}
            for x, y, z in np.asarray(xyz, dtype=float).reshape(-1, 3).tolist()]


def _line(kind: int, xyz: np.ndarray, color: dict, thickness: float = 0.02) -> dict[str, Any]:
    """LinePrimitive (kind 0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST) through (N, 3) points,
    thickness in metres."""
    return {"type": kind, "pose": _pose(), "thickness": thickness, "scale_invariant": False,
            "points": _points(xyz), "color": color, "colors": [], "indices": []}


def _triangles(xyz: np.ndarray, color: dict) -> dict[str, Any]:
    """TriangleListPrimitive of (3T, 3) vertices, one triangle per consecutive triple."""
    return {"pose": _pose(), "points": _points(xyz), "color": color, "colors": [],
            "indices": []}


def _sphere(x: float, y: float, z: float, diameter_m: float, color: dict) -> dict[str, Any]:
    return {"pose": _pose(x, y, z), "size": _vec(diameter_m, diameter_m, diameter_m),
            "color": color}


def _label(x: float, y: float, z: float, text: str, color: dict, font_size: float = 14.0
           ) -> dict[str, Any]:
    """TextPrimitive facing the camera at (x, y, z), ``font_size`` in pixels."""
    return {"pose": _pose(x, y, z), "billboard": True, "font_size": font_size,
            "scale_invariant": True, "color": color, "text": text}


def _entity(entity_id: str, stamp: dict, frame_id: str = FIXED_FRAME,
            frame_locked: bool = False, metadata: dict[str, str] | None = None,
            **primitives: list) -> dict[str, Any]:
    """SceneEntity with every primitive array present (empty unless given)."""
    entity = {"timestamp": stamp, "frame_id": frame_id, "id": entity_id, "lifetime": dict(_ZERO),
              "frame_locked": frame_locked,
              "metadata": [{"key": k, "value": str(v)} for k, v in (metadata or {}).items()]}
    for name in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models"):
        entity[name] = primitives.pop(name, [])
    if primitives:
        raise TypeError(f"unknown primitive arrays: {sorted(primitives)}")
    return entity


def _scene(*entities: dict[str, Any]) -> dict[str, Any]:
    """SceneUpdate; an entity replaces the earlier one of the same id on its topic."""
    return {"deletions": [], "entities": list(entities)}


def _replacing_scene(stamp: dict, entities: list[dict[str, Any]]) -> dict[str, Any]:
    """SceneUpdate that removes every entity of its topic (an ``ALL`` deletion, applied first)
    and shows ``entities`` instead."""
    return {"deletions": [{"timestamp": stamp, "type": 1, "id": ""}], "entities": entities}


# --------------------------------------------------------------------------------------------
# Builders


def _triangulate(polygon: Polygon) -> list[Polygon]:
    """Triangles tiling ``polygon``: constrained Delaunay (shapely >= 2.1), else the Delaunay
    triangles of its vertices whose centre lies inside it (exact for convex polygons)."""
    if hasattr(shapely, "constrained_delaunay_triangles"):
        return list(shapely.constrained_delaunay_triangles(polygon).geoms)
    return [t for t in triangulate(polygon) if polygon.contains(t.centroid)]


def _prism(polygon: Polygon, height_m: float) -> np.ndarray:
    """(3T, 3) triangle vertices of a prism over ``polygon`` from z = 0 to ``height_m``: top and
    bottom (see :func:`_triangulate`) and two triangles per boundary edge, all facing out."""
    polygon = orient(polygon, 1.0)
    tris = []
    for tri in _triangulate(polygon):
        a, b, c = np.asarray(tri.exterior.coords)[:3]
        if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) < 0:
            b, c = c, b  # counter-clockwise seen from above
        tris += [(a, b, c, height_m), (a, c, b, 0.0)]
    verts = [[(*p, z) for p in t] for *t, z in tris]
    for ring in (polygon.exterior, *polygon.interiors):
        xy = np.asarray(ring.coords)
        for (x0, y0), (x1, y1) in zip(xy[:-1], xy[1:]):
            lo0, lo1 = (x0, y0, 0.0), (x1, y1, 0.0)
            hi0, hi1 = (x0, y0, height_m), (x1, y1, height_m)
            verts += [[lo0, lo1, hi1], [lo0, hi1, hi0]]
    return np.asarray(verts, dtype=float).reshape(-1, 3)


def scene_obstacles(scenario: Scenario, t_s: float = 0.0) -> dict[str, Any]:
    """SceneUpdate for ``/foxglove/obstacles``: one entity ``obstacle_<i>`` per true obstacle (a
    black prism 0.5 m high), one entity ``goals`` (gold spheres numbered "1".."N" in mission
    order) and one entity ``arena`` (its outline, a LINE_LOOP)."""
    stamp = timestamp(t_s)
    black, gold = _rgba(0.0, 0.0, 0.0), _rgba(1.0, 0.84, 0.0)
    entities = [_entity(f"obstacle_{i}", stamp, metadata={"type": type(o).__name__},
                        triangles=[_triangles(_prism(o.polygon(), OBSTACLE_HEIGHT_M), black)])
                for i, o in enumerate(scenario.obstacles)]
    goals = [g.position_m for g in scenario.goals]
    entities.append(_entity(
        "goals", stamp, spheres=[_sphere(x, y, 0.1, 0.2, gold) for x, y in goals],
        texts=[_label(x, y, 0.45, str(n), gold, font_size=18.0)
               for n, (x, y) in enumerate(goals, start=1)]))
    w, h = scenario.world.size_m
    outline = np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], dtype=float)
    entities.append(_entity("arena", stamp, lines=[_line(1, outline, _rgba(0.6, 0.6, 0.6))]))
    return _scene(*entities)


_SOURCE_COLORS = {frozenset({"uav"}): _rgba(1.0, 0.0, 1.0, 0.8),
                  frozenset({"ugv"}): _rgba(0.0, 0.3, 1.0, 0.8),
                  frozenset({"uav", "ugv"}): _rgba(0.0, 0.8, 0.0, 0.8)}
_OTHER_SOURCES = _rgba(0.5, 0.5, 0.5, 0.8)
MAP_Z_M = 0.25  # height of the map's spheres (mid-height of the obstacle prisms)


def scene_map(map_payload: dict[str, Any]) -> dict[str, Any]:
    """SceneUpdate for ``/foxglove/map``: entity ``fused_map`` (replacing the previous one), a
    sphere per feature of diameter 4 sigma (a 2-sigma radius, sigma = sqrt(trace(P)/2)),
    magenta when only the UAV saw it, blue when only the UGV, green when both."""
    spheres = []
    for f in map_payload["features"]:
        cov = _xy_array(f["cov_m2"])
        sources = f["sources"]
        if cov.shape != (2, 2) or not all(isinstance(v, str) for v in sources):
            raise ValueError("map: expected a 2x2 cov_m2 and a list of vehicle names")
        sigma = math.sqrt(max(float(np.trace(cov)), 0.0) / 2.0)
        color = _SOURCE_COLORS.get(frozenset(sources), _OTHER_SOURCES)
        spheres.append(_sphere(_num(f, "x_m"), _num(f, "y_m"), MAP_Z_M, 4.0 * sigma, color))
    meta = {k: map_payload[k] for k in ("policy", "scans_applied") if k in map_payload}
    return _scene(_entity("fused_map", timestamp(_num(map_payload, "stamp_s")),
                          metadata={**meta, "features": len(spheres)}, spheres=spheres))


def scene_roadmap(roadmap_payload: dict[str, Any]) -> dict[str, Any]:
    """SceneUpdate for ``/foxglove/roadmap``: entity ``roadmap``, one thin grey LINE_LIST of the
    free edges at z = 0.01 m: the nodes as its points once, each edge a pair of indices into
    them (a tenth of the JSON of two points per edge)."""
    nodes = _xy_array(roadmap_payload["nodes"])
    edges = np.asarray(roadmap_payload["edges"])
    edges = edges.reshape(0, 2) if edges.size == 0 else edges
    if edges.ndim != 2 or edges.shape[1] != 2 or (edges.size and edges.dtype.kind not in "iu"):
        raise ValueError("roadmap: expected edges [[i, j], ...] of node indices")
    if edges.size and (edges.min() < 0 or edges.max() >= len(nodes)):
        raise IndexError("roadmap: an edge names a node that does not exist")
    xyz = np.column_stack([nodes, np.full(len(nodes), 0.01)])
    line = _line(2, xyz, _rgba(0.6, 0.6, 0.6, 0.6), 0.01)
    line["indices"] = edges.reshape(-1).tolist()
    return _scene(_entity("roadmap", timestamp(_num(roadmap_payload, "stamp_s")),
                          metadata={"nodes": len(nodes), "edges": len(edges)}, lines=[line]))


def path_poses(plan_payload: dict[str, Any]) -> dict[str, Any]:
    """PosesInFrame for ``/foxglove/plan/path``: a pose per path point at z = 0.02 m, heading
    along the segment leaving it (the last point and repeated points keep the previous one)."""
    xy = _xy_array(plan_payload["path"])
    poses, yaw = [], 0.0
    for i, (x, y) in enumerate(xy):
        j = min(i + 1, len(xy) - 1)
        dx, dy = xy[j] - xy[i]
        if j != i and (dx or dy):
            yaw = math.atan2(dy, dx)
        poses.append(_pose(x, y, 0.02, yaw))
    return {"timestamp": timestamp(_num(plan_payload, "stamp_s")), "frame_id": FIXED_FRAME,
            "poses": poses}


def vehicle_transform(pose_payload: dict[str, Any]) -> dict[str, Any]:
    """FrameTransform for ``/tf``: the vehicle's frame (named after it) in ``world``."""
    p = pose_payload
    return {"timestamp": timestamp(_num(p, "stamp_s")), "parent_frame_id": FIXED_FRAME,
            "child_frame_id": _text(p, "vehicle"),
            "translation": _vec(_num(p, "x_m"), _num(p, "y_m"), _num(p, "z_m")),
            "rotation": _quat(_num(p, "yaw_rad"))}


def fov_outline(range_m: float, fov_rad: float) -> np.ndarray:
    """(N, 2) outline of a field of view in the sensor's frame, centred on +x: a circle of
    ``range_m`` for fov >= 360 deg (N = 48), else the wedge from the origin out to the arc."""
    if fov_rad >= 2.0 * math.pi - 1e-9:
        a = np.linspace(0.0, 2.0 * math.pi, _ARC_SEGMENTS, endpoint=False)
        return range_m * np.column_stack([np.cos(a), np.sin(a)])
    n = max(2, math.ceil(_ARC_SEGMENTS * fov_rad / (2.0 * math.pi)) + 1)
    a = np.linspace(-fov_rad / 2.0, fov_rad / 2.0, n)
    return np.vstack([[0.0, 0.0], range_m * np.column_stack([np.cos(a), np.sin(a)])])


def scene_vehicles(scenario: Scenario, pose_payload: dict[str, Any]) -> dict[str, Any]:
    """SceneUpdate for ``/foxglove/vehicles``: entity ``<vehicle>`` in the vehicle's own frame
    (frame_locked): its body (a cylinder of its radius; a rover 0.2 m high standing on its frame,
    a quadrotor flat) and its field of view on the ground (z = -z_m of the pose, + 1 cm) as a
    LINE_LOOP (the UGV's wedge, the UAV's circle) over a semi-transparent fill."""
    name = _text(pose_payload, "vehicle")
    spec = scenario.vehicles[name]
    rover = spec.kind is VehicleKind.ROVER
    height = 0.2 if rover else 0.04
    color = _rgba(0.0, 0.8, 0.8) if rover else _rgba(1.0, 0.5, 0.0)
    body = {"pose": _pose(0.0, 0.0, height / 2.0 if rover else 0.0),
            "size": _vec(2 * spec.radius_m, 2 * spec.radius_m, height), "bottom_scale": 1.0,
            "top_scale": 1.0, "color": color}
    ground = 0.01 - _num(pose_payload, "z_m")
    outline = fov_outline(spec.sensor.range_m, spec.sensor.fov_rad)
    xyz = np.column_stack([outline, np.full(len(outline), ground)])
    wedge = spec.sensor.fov_rad < 2.0 * math.pi - 1e-9  # outline[0] is then the apex
    fill = xyz if wedge else np.vstack([[0.0, 0.0, ground], xyz])
    n = len(fill) - 1  # triangles (0, i, i + 1) fan out from point 0 over the arc
    fan = {**_triangles(fill, {**color, "a": 0.15}),
           "indices": [k for i in range(1, n + (0 if wedge else 1))
                       for k in (0, i, i % n + 1)]}
    return _scene(_entity(
        name, timestamp(_num(pose_payload, "stamp_s")), frame_id=name, frame_locked=True,
        metadata={"kind": spec.kind.value, "collisions": pose_payload.get("collisions", 0)},
        cylinders=[body], lines=[_line(1, xyz, {**color, "a": 0.9})],
        triangles=[fan]))


TARGET_HEIGHT_M = 0.3       # the true targets' cylinders, standing on the ground
TRACK_Z_M = 0.05            # height of the tracks' ellipses and means
TRACK_SPHERE_M = 0.08       # diameter of a track's mean
CTARGET_Z_M = 0.02          # height of the C-target outlines
_TARGET_COLOR = _rgba(0.9, 0.1, 0.1, 0.6)
_TRACK_COLOR = _rgba(1.0, 0.55, 0.0, 0.9)
_CTARGET_COLOR = _rgba(0.9, 0.1, 0.1, 0.8)


def _flat(xy_m: np.ndarray, z_m: float) -> np.ndarray:
    """(N, 3) points of (N, 2) ``xy_m`` at height ``z_m``."""
    return np.column_stack([xy_m, np.full(len(xy_m), z_m)])


def _closed(xy_m: np.ndarray) -> np.ndarray:
    """The outline (N, 2) with its first point repeated at the end (unless it is already)."""
    return xy_m if len(xy_m) < 2 or np.array_equal(xy_m[0], xy_m[-1]) \
        else np.vstack([xy_m, xy_m[:1]])


def scene_truth_targets(truth_payload: dict[str, Any]) -> dict[str, Any]:
    """SceneUpdate for ``/foxglove/targets/truth``: an ``ALL`` deletion, then an entity
    ``target_<index>`` per true target, a red cylinder of its radius, 0.3 m high, standing on
    the ground at its position, labelled ``T<index>``."""
    sample = truth_sample_from_json(truth_payload)
    stamp = timestamp(sample.stamp_s)
    entities = []
    for i, (x, y), r in zip(sample.index.tolist(), sample.xy_m.tolist(),
                            sample.radii_m.tolist()):
        body = {"pose": _pose(x, y, TARGET_HEIGHT_M / 2.0),
                "size": _vec(2.0 * r, 2.0 * r, TARGET_HEIGHT_M), "bottom_scale": 1.0,
                "top_scale": 1.0, "color": _TARGET_COLOR}
        entities.append(_entity(f"target_{i}", stamp, metadata={"index": i, "radius_m": r},
                                cylinders=[body],
                                texts=[_label(x, y, TARGET_HEIGHT_M + 0.15, f"T{i}",
                                              _TARGET_COLOR)]))
    return _replacing_scene(stamp, entities)


def scene_tracks(tracks_payload: dict[str, Any]) -> dict[str, Any]:
    """SceneUpdate for ``/foxglove/targets/tracks``: an ``ALL`` deletion (tracks that are gone
    disappear), then an entity ``track_<id>`` per fused track: its 2-sigma ellipse of the
    position covariance (a closed LINE_STRIP, :func:`gcs.log.targets.ellipse_m`), a small
    sphere at its mean and its id as text, all at z = 0.05 m."""
    frame = track_frame_from_json(tracks_payload)
    stamp = timestamp(frame.stamp_s)
    entities = []
    for raw, track_id, xy, cov in zip(tracks_payload["tracks"], frame.ids.tolist(),
                                      frame.xy_m, frame.cov_m2):
        x, y = float(xy[0]), float(xy[1])
        outline = _flat(ellipse_m(xy, cov, n_sigma=2.0), TRACK_Z_M)
        meta = {k: raw[k] for k in ("hits", "first_seen_s", "last_seen_s") if k in raw}
        if isinstance(raw.get("sources"), list):
            meta["sources"] = ",".join(str(v) for v in raw["sources"])
        entities.append(_entity(
            f"track_{track_id}", stamp, metadata=meta,
            spheres=[_sphere(x, y, TRACK_Z_M, TRACK_SPHERE_M, _TRACK_COLOR)],
            lines=[_line(0, outline, _TRACK_COLOR)],
            texts=[_label(x, y, TRACK_Z_M + 0.2, str(track_id), _TRACK_COLOR)]))
    return _replacing_scene(stamp, entities)


def scene_ctargets(plan_payload: dict[str, Any]) -> dict[str, Any] | None:
    """SceneUpdate for ``/foxglove/plan/ctargets`` from a plan's ``ctargets`` (the C-target
    cones of Proposition 4.2 of the tracks the planner considered): an ``ALL`` deletion, then an
    entity ``ctarget_<track id>`` per cone, its outline as a closed LINE_STRIP at z = 0.02 m.
    None for a plan without the field (one from a planner that knows no targets)."""
    if "ctargets" not in plan_payload:
        return None
    cones = plan_payload["ctargets"]
    if not isinstance(cones, list):
        raise ValueError("plan: expected ctargets [{id, outline}, ...]")
    stamp = timestamp(_num(plan_payload, "stamp_s"))
    entities = []
    for cone in cones:
        track_id = cone["id"]
        if type(track_id) is not int:
            raise ValueError(f"ctargets: expected an integer track id, got {track_id!r}")
        outline = _closed(_xy_array(cone["outline"]))
        entities.append(_entity(f"ctarget_{track_id}", stamp, metadata={"track": track_id},
                                lines=[_line(0, _flat(outline, CTARGET_Z_M), _CTARGET_COLOR)]))
    return _replacing_scene(stamp, entities)


def location_fix(mavlink_payload: dict[str, Any], vehicle_name: str) -> dict[str, Any] | None:
    """LocationFix for ``/foxglove/<vehicle>/location`` from a received GLOBAL_POSITION_INT (lat,
    lon 1e-7 deg; alt mm above mean sea level); None for any other message."""
    m = mavlink_payload
    if m.get("direction") != "in" or m.get("name") != "GLOBAL_POSITION_INT":
        return None
    f = m["fields"]
    return {"timestamp": timestamp(_num(m, "stamp_s")), "frame_id": vehicle_name,
            "latitude": _num(f, "lat") * 1e-7, "longitude": _num(f, "lon") * 1e-7,
            "altitude": _num(f, "alt") * 1e-3, "position_covariance": [0.0] * 9,
            "position_covariance_type": 0}


_LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4}


def log_entry(event_payload: dict[str, Any]) -> dict[str, Any]:
    """Log for ``/foxglove/log`` of a mission event (name ``coopnav.gcs``, message its text)."""
    e = event_payload
    if not isinstance(e["text"], str):
        raise ValueError("event: expected a text string")
    return {"timestamp": timestamp(_num(e, "stamp_s")), "level": _LOG_LEVELS[e["level"]],
            "message": e["text"], "name": "coopnav.gcs", "file": "", "line": 0}


def _each(views: list[tuple[str, Callable[[dict[str, Any]], dict[str, Any] | None]]],
          payload: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """The (topic, message) of each view of one payload that reads it (None or an error: none)."""
    out = []
    for topic, view in views:
        try:
            msg = view(payload)
        except Exception:  # this view's fields are bad; the others may still be good
            continue
        if msg is not None:
            out.append((topic, msg))
    return out


def convert(topic: str, payload: dict[str, Any], scenario: Scenario | None,
            vehicle_names_by_sysid: dict[int, str],
            wanted: Callable[[str], bool] | None = None) -> list[tuple[str, dict[str, Any]]]:
    """The (Foxglove topic, message) pairs one bus message yields: [] for a key with no Foxglove
    view or a payload that lacks, or mistypes, a field its view reads (payloads are not checked
    against the whole bus schema, so that new bus fields never hide a view); never raises.
    A truth pose of a vehicle the scenario does not know yields its transform only. A plan
    yields its path and, when it carries ``ctargets``, its cones, each view alone if the other's
    fields are bad. With ``wanted``, the scenes of the fused map and of the vehicles are made
    only when ``wanted(topic)`` (the costly ones, which a recorder thins)."""
    want = wanted or (lambda _: True)
    try:
        if not isinstance(payload, dict):
            return []
        if topic == TRUTH_TARGETS_KEY:
            return [("/foxglove/targets/truth", scene_truth_targets(payload))]
        if topic == TRACKS_KEY:
            return [("/foxglove/targets/tracks", scene_tracks(payload))]
        kind = kind_of_key(topic)
        if kind in (None, "scan"):
            return []
        out: list[tuple[str, dict[str, Any]]] = []
        if kind == "map":
            out = [("/foxglove/map", scene_map(payload))] if want("/foxglove/map") else []
        elif kind == "roadmap":
            out = [("/foxglove/roadmap", scene_roadmap(payload))]
        elif kind == "plan":  # the path and the cones apart: either may be there alone
            out = _each([("/foxglove/plan/path", path_poses),
                         ("/foxglove/plan/ctargets", scene_ctargets)], payload)
        elif kind == "event":
            out = [("/foxglove/log", log_entry(payload))]
        elif kind == "pose":
            out = [("/tf", vehicle_transform(payload))]
            if scenario is not None and payload["vehicle"] in scenario.vehicles and \
                    want("/foxglove/vehicles"):
                out.append(("/foxglove/vehicles", scene_vehicles(scenario, payload)))
        elif kind == "mavlink" and type(payload["sysid"]) is int \
                and payload["sysid"] in vehicle_names_by_sysid:
            name = vehicle_names_by_sysid[payload["sysid"]]
            fix = location_fix(payload, name)
            out = [] if fix is None else [(location_topic(name), fix)]
        return out  # every number in it came through _num or _xy_array: finite
    except Exception:  # a bad payload must not stop the recorder
        return []
