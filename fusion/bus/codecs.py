"""The codecs between the bus's JSON messages (:mod:`fusion.bus.schemas`) and the typed
records: scans, looks for targets, poses, the fused map, target tracks and the truth's targets.

Local frame ENU metres, yaw radians counter-clockwise from east, stamps in simulated seconds.
Decoding checks a payload against its schema and raises :class:`SchemaError` (one line: the
message kind, the failing field, what was expected); it never raises anything else. The
decoders also refuse a number that is not finite, and an integer too large for a float.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vehicles.detection import TargetScan
from vehicles.sensors import Scan
from fusion.bus.schemas import (DETECTIONS_SCHEMA, MAP_SCHEMA, MAX_INTEGER, SCAN_SCHEMA,
                                SchemaError, validate)
from fusion.bus.tracks import Track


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
