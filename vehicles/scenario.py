"""Scenario files (TOML): typed, immutable records and a strict loader.

The format is fixed by DESIGN section 8; ``sitl/scenarios/paper.toml`` is the reference. Every
field is read and checked; a file that breaks the format raises :class:`ScenarioError` whose
message is one line naming the file, the field and what was expected, e.g.::

    paper.toml: obstacles[2].points: expected a simple polygon (its edges cross)

Frames: local ENU metres, origin at the arena's bottom-left corner; yaw is given in degrees in the
file and held in radians in the records (``yaw_rad``).
"""

from __future__ import annotations

import enum
import json
import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import shapely
from shapely.geometry import Point, Polygon


class ScenarioError(ValueError):
    """A scenario file that breaks the format; ``str()`` is one line: file, field, expectation."""

    def __init__(self, source: str, field: str, expected: str) -> None:
        self.source = source
        self.field = field
        self.expected = expected
        super().__init__(f"{source}: {field}: {expected}")


class VehicleKind(enum.Enum):
    QUADROTOR = "quadrotor"
    ROVER = "rover"


@dataclass(frozen=True)
class GeoOrigin:
    """Geodetic point (WGS-84 degrees, metres above mean sea level) of local (0, 0, 0)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class World:
    size_m: tuple[float, float]
    origin: GeoOrigin

    def contains(self, x_m: float, y_m: float, margin_m: float = 0.0) -> bool:
        """True when (x, y) lies inside the arena shrunk by ``margin_m``."""
        w, h = self.size_m
        return margin_m <= x_m <= w - margin_m and margin_m <= y_m <= h - margin_m


@dataclass(frozen=True)
class RectangleObstacle:
    center_m: tuple[float, float]
    size_m: tuple[float, float]
    yaw_rad: float

    def polygon(self) -> Polygon:
        cx, cy = self.center_m
        hw, hh = self.size_m[0] / 2.0, self.size_m[1] / 2.0
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        corners = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
        return Polygon([(cx + c * u - s * v, cy + s * u + c * v) for u, v in corners])


@dataclass(frozen=True)
class PolygonObstacle:
    points_m: tuple[tuple[float, float], ...]

    def polygon(self) -> Polygon:
        return Polygon(self.points_m)


@dataclass(frozen=True)
class CircleObstacle:
    center_m: tuple[float, float]
    radius_m: float

    def polygon(self, quad_segs: int = 32) -> Polygon:
        """A polygon inscribed in the circle (``quad_segs`` segments per quarter)."""
        return Point(self.center_m).buffer(self.radius_m, quad_segs=quad_segs)


Obstacle = RectangleObstacle | PolygonObstacle | CircleObstacle


@dataclass(frozen=True)
class Goal:
    position_m: tuple[float, float]


@dataclass(frozen=True)
class TargetSpec:
    """A moving target of paper Section III-B (Markov motion model (11)-(12))."""

    start_m: tuple[float, float]
    radius_m: float
    speed_mps: tuple[float, float]
    dwell_s: tuple[float, float]
    heading_rad: float


@dataclass(frozen=True)
class SensorSpec:
    """A vehicle's sensor: field of view S_i (``range_m``, ``fov_rad``), measurement noise
    ``sigma_m`` and scan rate; and its target detection characteristics lambda_i of paper (10):
    the probability of detecting a target whose geometry the field of view intersects, at zero
    range (``p_detect_near``) and at ``range_m`` (``p_detect_far``), and the expected number of
    false detections per scan (``false_alarms_per_scan``)."""

    range_m: float
    fov_rad: float
    sigma_m: float
    rate_hz: float
    p_detect_near: float = 0.95
    p_detect_far: float = 0.6
    false_alarms_per_scan: float = 0.01


@dataclass(frozen=True)
class VehicleSpec:
    name: str
    kind: VehicleKind
    start_m: tuple[float, float]
    start_yaw_rad: float
    radius_m: float
    max_speed_mps: float
    sensor: SensorSpec
    altitude_m: float | None = None
    max_yaw_rate_radps: float | None = None


@dataclass(frozen=True)
class MissionSpec:
    ordered_goals: bool
    goal_tolerance_m: float
    time_limit_s: float
    known_obstacles: tuple[int, ...]
    seed: int


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    world: World
    obstacles: tuple[Obstacle, ...]
    goals: tuple[Goal, ...]
    targets: tuple[TargetSpec, ...]
    vehicles: Mapping[str, VehicleSpec]
    mission: MissionSpec
    source: str

    def vehicle_of_kind(self, kind: VehicleKind) -> VehicleSpec:
        """The first vehicle of ``kind``; raises ScenarioError when there is none."""
        for spec in self.vehicles.values():
            if spec.kind is kind:
                return spec
        raise ScenarioError(self.source, "vehicles", f"a vehicle with kind = {kind.value!r}")


# --------------------------------------------------------------------------------------------
# Loading


def builtin_scenarios() -> tuple[str, ...]:
    """Names accepted by :func:`load_scenario` in place of a path (files in sitl/scenarios)."""
    folder = resources.files("sitl.scenarios")
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A path as given, or the shipped file for a built-in name such as ``paper``."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists() or len(path.parts) > 1:
        return path
    shipped = resources.files("sitl.scenarios").joinpath(f"{name_or_path}.toml")
    if not shipped.is_file():
        known = ", ".join(builtin_scenarios())
        raise ScenarioError(str(name_or_path), "scenario", f"a .toml file or one of: {known}")
    return Path(str(shipped))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and check a scenario file (or a built-in name); raises ScenarioError."""
    path = resolve_scenario(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(path), "file", f"a readable file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ScenarioError(str(path), "file", "UTF-8 text") from None
    return parse_scenario(text, source=str(path))


def parse_scenario(text: str, source: str = "<scenario>") -> Scenario:
    """Parse TOML text into a checked Scenario; raises ScenarioError."""
    try:
        doc = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of more digits than int() reads
        raise ScenarioError(source, "toml", f"valid TOML, which this is not: {exc}") from None
    return _Reader(source).scenario(doc)


#: a TOML bare key: what a vehicle's name must be (it is also one chunk of the zenoh keys the
#: vehicle publishes on, coopnav/<vehicle>/...)
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key(name: str) -> str:
    """A table key as TOML writes it: bare where it can be, else quoted, so that the name of a
    field in an error stays one unambiguous line whatever the key holds."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


_OBSTACLE_FIELDS = {
    "rectangle": {"type", "center", "size", "yaw"},
    "polygon": {"type", "points"},
    "circle": {"type", "center", "radius"},
}


class _Fields:
    """The primitive fields of a scenario file, read one by one, each failing with an error that
    names the file, the field and what was expected."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, expected: str) -> ScenarioError:
        return ScenarioError(self.source, field, expected)

    # -- primitives -----------------------------------------------------------------------
    def table(self, doc: Any, field: str) -> dict[str, Any]:
        if not isinstance(doc, dict):
            raise self.fail(field, "a table")
        return doc

    def get(self, doc: dict[str, Any], key: str, field: str) -> Any:
        if key not in doc:
            raise self.fail(field, "a value (missing)")
        return doc[key]

    def only(self, doc: dict[str, Any], allowed: set[str], field: str) -> None:
        extra = sorted(set(doc) - allowed)
        if extra:
            where = f"{field}.{_key(extra[0])}" if field else _key(extra[0])
            raise self.fail(where, f"no such field (known: {', '.join(sorted(allowed))})")

    def number(self, value: Any, field: str, *, positive: bool = False,
               non_negative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f"a number, got {type(value).__name__}")
        try:
            value = float(value)
        except OverflowError:  # an integer no float holds (tomllib's integers have no bound)
            raise self.fail(field, "a finite number") from None
        if not math.isfinite(value):
            raise self.fail(field, "a finite number")
        if positive and value <= 0.0:
            raise self.fail(field, f"a number > 0, got {value:g}")
        if non_negative and value < 0.0:
            raise self.fail(field, f"a number >= 0, got {value:g}")
        return value

    def integer(self, value: Any, field: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, f"an integer, got {type(value).__name__}")
        return value

    def boolean(self, value: Any, field: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(field, f"true or false, got {type(value).__name__}")
        return value

    def string(self, value: Any, field: str) -> str:
        if not isinstance(value, str):
            raise self.fail(field, f"a string, got {type(value).__name__}")
        return value

    def vector(self, value: Any, n: int, field: str, **kw: bool) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(field, f"an array of {n} numbers")
        return tuple(self.number(v, f"{field}[{i}]", **kw) for i, v in enumerate(value))

    def interval(self, value: Any, field: str) -> tuple[float, float]:
        lo, hi = self.vector(value, 2, field, non_negative=True)
        if lo > hi:
            raise self.fail(field, f"[min, max] with min <= max, got [{lo:g}, {hi:g}]")
        return lo, hi


class _Reader(_Fields):
    """Field-by-field reader of a scenario file's tables (the primitives in :class:`_Fields`)."""

    # -- sections -------------------------------------------------------------------------
    def scenario(self, doc: dict[str, Any]) -> Scenario:
        self.only(doc, {"name", "description", "world", "obstacles", "goals", "targets",
                        "vehicles", "mission"}, "")
        name = self.string(self.get(doc, "name", "name"), "name")
        description = self.string(self.get(doc, "description", "description"), "description")
        world = self.world(self.get(doc, "world", "world"))
        obstacles = tuple(self.obstacle(o, f"obstacles[{i}]")
                          for i, o in enumerate(self.array(doc.get("obstacles", []), "obstacles")))
        goals_doc = self.array(self.get(doc, "goals", "goals"), "goals")
        if not goals_doc:
            raise self.fail("goals", "at least one [[goals]] entry")
        goals = tuple(self.goal(g, f"goals[{i}]") for i, g in enumerate(goals_doc))
        targets = tuple(self.target(t, f"targets[{i}]")
                        for i, t in enumerate(self.array(doc.get("targets", []), "targets")))
        vehicles = self.vehicles(self.get(doc, "vehicles", "vehicles"))
        mission = self.mission(self.get(doc, "mission", "mission"), len(obstacles))
        self.check_placement(world, obstacles, goals, targets, vehicles)
        return Scenario(name=name, description=description, world=world, obstacles=obstacles,
                        goals=goals, targets=targets, vehicles=MappingProxyType(vehicles),
                        mission=mission, source=self.source)

    def array(self, value: Any, field: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(field, "an array of tables ([[...]])")
        return value

    def world(self, value: Any) -> World:
        doc = self.table(value, "world")
        self.only(doc, {"size", "origin"}, "world")
        size = self.vector(self.get(doc, "size", "world.size"), 2, "world.size", positive=True)
        origin_doc = self.table(self.get(doc, "origin", "world.origin"), "world.origin")
        self.only(origin_doc, {"lat", "lon", "alt"}, "world.origin")
        lat = self.number(self.get(origin_doc, "lat", "world.origin.lat"), "world.origin.lat")
        lon = self.number(self.get(origin_doc, "lon", "world.origin.lon"), "world.origin.lon")
        alt = self.number(self.get(origin_doc, "alt", "world.origin.alt"), "world.origin.alt")
        if not -89.0 <= lat <= 89.0:
            raise self.fail("world.origin.lat", f"a latitude in [-89, 89] degrees, got {lat:g}")
        if not -180.0 <= lon <= 180.0:
            raise self.fail("world.origin.lon", f"a longitude in [-180, 180] degrees, got {lon:g}")
        return World(size_m=(size[0], size[1]), origin=GeoOrigin(lat, lon, alt))

    def obstacle(self, value: Any, field: str) -> Obstacle:
        doc = self.table(value, field)
        kind = self.string(self.get(doc, "type", f"{field}.type"), f"{field}.type")
        if kind not in _OBSTACLE_FIELDS:
            raise self.fail(f"{field}.type", f"one of rectangle, polygon, circle, got {kind!r}")
        self.only(doc, _OBSTACLE_FIELDS[kind], field)
        if kind == "rectangle":
            center = self.vector(self.get(doc, "center", f"{field}.center"), 2, f"{field}.center")
            size = self.vector(self.get(doc, "size", f"{field}.size"), 2, f"{field}.size",
                               positive=True)
            yaw = self.number(self.get(doc, "yaw", f"{field}.yaw"), f"{field}.yaw")
            return RectangleObstacle((center[0], center[1]), (size[0], size[1]), math.radians(yaw))
        if kind == "circle":
            center = self.vector(self.get(doc, "center", f"{field}.center"), 2, f"{field}.center")
            radius = self.number(self.get(doc, "radius", f"{field}.radius"), f"{field}.radius",
                                 positive=True)
            return CircleObstacle((center[0], center[1]), radius)
        raw = self.get(doc, "points", f"{field}.points")
        if not isinstance(raw, list) or len(raw) < 3:
            raise self.fail(f"{field}.points", "an array of at least 3 [x, y] points")
        points = tuple(self.vector(p, 2, f"{field}.points[{i}]") for i, p in enumerate(raw))
        pts = tuple((p[0], p[1]) for p in points)
        ring = shapely.LinearRing(pts)
        if not ring.is_simple:
            raise self.fail(f"{field}.points", "a simple polygon (its edges cross or touch)")
        if Polygon(pts).area <= 0.0:
            raise self.fail(f"{field}.points", "a polygon with a positive area")
        return PolygonObstacle(pts)

    def goal(self, value: Any, field: str) -> Goal:
        doc = self.table(value, field)
        self.only(doc, {"position"}, field)
        pos = self.vector(self.get(doc, "position", f"{field}.position"), 2, f"{field}.position")
        return Goal((pos[0], pos[1]))

    def target(self, value: Any, field: str) -> TargetSpec:
        doc = self.table(value, field)
        self.only(doc, {"start", "radius", "speed", "dwell", "heading"}, field)
        start = self.vector(self.get(doc, "start", f"{field}.start"), 2, f"{field}.start")
        radius = self.number(self.get(doc, "radius", f"{field}.radius"), f"{field}.radius",
                             positive=True)
        speed = self.interval(self.get(doc, "speed", f"{field}.speed"), f"{field}.speed")
        dwell = self.interval(self.get(doc, "dwell", f"{field}.dwell"), f"{field}.dwell")
        heading = self.number(self.get(doc, "heading", f"{field}.heading"), f"{field}.heading")
        return TargetSpec((start[0], start[1]), radius, speed, dwell, math.radians(heading))

    def sensor(self, value: Any, field: str) -> SensorSpec:
        doc = self.table(value, field)
        self.only(doc, {"range", "fov", "sigma", "rate", "p_detect", "false_alarm_rate"}, field)
        rng = self.number(self.get(doc, "range", f"{field}.range"), f"{field}.range", positive=True)
        fov = self.number(self.get(doc, "fov", f"{field}.fov"), f"{field}.fov", positive=True)
        if fov > 360.0:
            raise self.fail(f"{field}.fov", f"an angle in (0, 360] degrees, got {fov:g}")
        sigma = self.number(self.get(doc, "sigma", f"{field}.sigma"), f"{field}.sigma",
                            non_negative=True)
        rate = self.number(self.get(doc, "rate", f"{field}.rate"), f"{field}.rate", positive=True)
        return SensorSpec(rng, math.radians(fov), sigma, rate, *_detection(self, doc, field))

    def vehicles(self, value: Any) -> dict[str, VehicleSpec]:
        doc = self.table(value, "vehicles")
        if not doc:
            raise self.fail("vehicles", "at least one [vehicles.<name>] table")
        out: dict[str, VehicleSpec] = {}
        for name, sub in doc.items():
            if not _BARE_KEY.fullmatch(name):
                raise self.fail(f"vehicles.{_key(name)}", "a vehicle name of letters, digits, "
                                "'_' and '-' (one chunk of its zenoh keys)")
            out[name] = self.vehicle(name, sub, f"vehicles.{name}")
        return out

    def vehicle(self, name: str, value: Any, field: str) -> VehicleSpec:
        doc = self.table(value, field)
        kind_s = self.string(self.get(doc, "kind", f"{field}.kind"), f"{field}.kind")
        try:
            kind = VehicleKind(kind_s)
        except ValueError:
            raise self.fail(f"{field}.kind", f"one of quadrotor, rover, got {kind_s!r}") from None
        common = {"kind", "start", "radius", "max_speed", "sensor"}
        extra = {"altitude"} if kind is VehicleKind.QUADROTOR else {"max_yaw_rate"}
        self.only(doc, common | extra, field)
        start = self.vector(self.get(doc, "start", f"{field}.start"), 3, f"{field}.start")
        radius = self.number(self.get(doc, "radius", f"{field}.radius"), f"{field}.radius",
                             positive=True)
        max_speed = self.number(self.get(doc, "max_speed", f"{field}.max_speed"),
                                f"{field}.max_speed", positive=True)
        sensor = self.sensor(self.get(doc, "sensor", f"{field}.sensor"), f"{field}.sensor")
        altitude = yaw_rate = None
        if kind is VehicleKind.QUADROTOR:
            altitude = self.number(self.get(doc, "altitude", f"{field}.altitude"),
                                   f"{field}.altitude", positive=True)
        else:
            yaw_rate = math.radians(self.number(self.get(doc, "max_yaw_rate", f"{field}.max_yaw_rate"),
                                                f"{field}.max_yaw_rate", positive=True))
        return VehicleSpec(name=name, kind=kind, start_m=(start[0], start[1]),
                           start_yaw_rad=math.radians(start[2]), radius_m=radius,
                           max_speed_mps=max_speed, sensor=sensor, altitude_m=altitude,
                           max_yaw_rate_radps=yaw_rate)

    def mission(self, value: Any, n_obstacles: int) -> MissionSpec:
        doc = self.table(value, "mission")
        self.only(doc, {"ordered_goals", "goal_tolerance", "time_limit", "known_obstacles", "seed"},
                  "mission")
        ordered = self.boolean(self.get(doc, "ordered_goals", "mission.ordered_goals"),
                               "mission.ordered_goals")
        tol = self.number(self.get(doc, "goal_tolerance", "mission.goal_tolerance"),
                          "mission.goal_tolerance", positive=True)
        limit = self.number(self.get(doc, "time_limit", "mission.time_limit"),
                            "mission.time_limit", positive=True)
        raw = self.get(doc, "known_obstacles", "mission.known_obstacles")
        if not isinstance(raw, list):
            raise self.fail("mission.known_obstacles", "an array of obstacle indices")
        known = tuple(self.integer(v, f"mission.known_obstacles[{i}]") for i, v in enumerate(raw))
        for i, k in enumerate(known):
            if not 0 <= k < n_obstacles:
                raise self.fail(f"mission.known_obstacles[{i}]",
                                f"an obstacle index in [0, {n_obstacles - 1}], got {k}")
        seed = self.integer(self.get(doc, "seed", "mission.seed"), "mission.seed")
        if seed < 0:  # numpy's random generators take no negative seed
            raise self.fail("mission.seed", f"an integer >= 0, got {seed}")
        return MissionSpec(ordered, tol, limit, known, seed)

    def check_placement(self, world: World, obstacles: tuple[Obstacle, ...],
                        goals: tuple[Goal, ...], targets: tuple[TargetSpec, ...],
                        vehicles: dict[str, VehicleSpec]) -> None:
        shapes = [o.polygon() for o in obstacles]
        for i, o in enumerate(obstacles):
            minx, miny, maxx, maxy = shapes[i].bounds
            if not (world.contains(minx, miny) and world.contains(maxx, maxy)):
                raise self.fail(f"obstacles[{i}]", "an obstacle inside the arena "
                                f"[0, {world.size_m[0]:g}] x [0, {world.size_m[1]:g}]")

        def inside(x: float, y: float) -> int | None:
            p = Point(x, y)
            for j, s in enumerate(shapes):
                if s.covers(p):
                    return j
            return None

        def check_point(field: str, xy: tuple[float, float], what: str) -> None:
            if not world.contains(*xy):
                raise self.fail(field, f"{what} inside the arena [0, {world.size_m[0]:g}] x "
                                f"[0, {world.size_m[1]:g}], got ({xy[0]:g}, {xy[1]:g})")
            j = inside(*xy)
            if j is not None:
                raise self.fail(field, f"{what} outside every obstacle, got ({xy[0]:g}, "
                                f"{xy[1]:g}) inside obstacles[{j}]")

        for i, g in enumerate(goals):
            check_point(f"goals[{i}].position", g.position_m, "a goal")
        for i, t in enumerate(targets):
            check_point(f"targets[{i}].start", t.start_m, "a target start")
            problem = _target_problem(t, world, obstacles, shapes, vehicles)
            if problem is not None:
                raise self.fail(f"targets[{i}].{problem[0]}", problem[1])
        for name, v in vehicles.items():
            check_point(f"vehicles.{name}.start", v.start_m, "a start")


def _detection(reader: _Reader, doc: dict[str, Any], field: str) -> tuple[float, float, float]:
    """A sensor table's optional target detection characteristics lambda_i of paper (10):
    ``p_detect = [p_near, p_far]`` and ``false_alarm_rate`` (per scan), else the defaults."""
    p_near, p_far = SensorSpec.p_detect_near, SensorSpec.p_detect_far
    if "p_detect" in doc:
        p_near, p_far = reader.vector(doc["p_detect"], 2, f"{field}.p_detect")
        if not 0.0 <= p_far <= p_near <= 1.0:
            raise reader.fail(f"{field}.p_detect", "[p_near, p_far] with 0 <= p_far <= p_near "
                              f"<= 1, got [{p_near:g}, {p_far:g}]")
    false_alarms = SensorSpec.false_alarms_per_scan
    if "false_alarm_rate" in doc:
        false_alarms = reader.number(doc["false_alarm_rate"], f"{field}.false_alarm_rate",
                                     non_negative=True)
    return p_near, p_far, false_alarms


def _target_problem(target: TargetSpec, world: World, obstacles: tuple[Obstacle, ...],
                    shapes: list[Polygon], vehicles: dict[str, VehicleSpec]
                    ) -> tuple[str, str] | None:
    """What is wrong with a target, as (its field, what was expected), or None: its dwell
    times are positive, it is slower than every vehicle (so the sensors can catch it), and its
    disk starts inside the arena and clear of the obstacles (its motion keeps it so)."""
    t_min, t_max = target.dwell_s
    if t_min <= 0.0:
        return "dwell", f"[t_min, t_max] with 0 < t_min <= t_max, got [{t_min:g}, {t_max:g}]"
    v_max = target.speed_mps[1]
    for name, v in vehicles.items():
        if v_max >= v.max_speed_mps:
            return "speed", ("a top speed below the sensors' top speed "
                             f"(vehicles.{name}.max_speed = {v.max_speed_mps:g}), got {v_max:g}")
    (x, y), r = target.start_m, target.radius_m
    if not world.contains(x, y, margin_m=r):
        return "start", (f"a target disk of radius {r:g} inside the arena [0, "
                         f"{world.size_m[0]:g}] x [0, {world.size_m[1]:g}], got ({x:g}, {y:g})")
    centre = Point(x, y)
    for j, (ob, shape) in enumerate(zip(obstacles, shapes)):
        # a circle exactly: its polygon() is inscribed
        gap = math.hypot(x - ob.center_m[0], y - ob.center_m[1]) - ob.radius_m \
            if isinstance(ob, CircleObstacle) else shape.distance(centre)
        if gap < r:
            return "start", (f"a target disk of radius {r:g} clear of every obstacle, got "
                             f"({x:g}, {y:g}) overlapping obstacles[{j}]")
    return None
