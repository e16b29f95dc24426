"""Random scenarios in the format of DESIGN section 8, each checked feasible with the oracle.

A scenario keeps the vehicles, sensors, origin and mission settings of a base scenario (``paper``)
and draws new obstacles and goals: a mix of rectangles, circles, concave traps (a cup open toward
the route, like the paper's C-shape) and narrow passages (a wall with a gap a little wider than
the UGV needs), kept apart from each other and from the start; goals with clearance from every
obstacle and from each other. A draw is kept only when it parses as a scenario file and the
oracle finds a collision-free path through its goals in order.

Two families of draws (:class:`Family`): ``passage``, a straight wall across the whole arena
with exactly one opening a little wider than the UGV needs, the rover's start on one side and
goals on both, so that every mission passes the opening; and ``mixed`` (``random:N``), the draws
above with a ``passage`` draw mixed in at a share of ``PASSAGE_SHARE``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from gcs.planner.planners import OraclePlanner
from gcs.planner.records import PlanError
from vehicles.scenario import (CircleObstacle, Goal, Obstacle, PolygonObstacle,
                               RectangleObstacle, Scenario, SensorSpec, TargetSpec, VehicleKind,
                               load_scenario, parse_scenario)

KINDS = ("rectangle", "circle", "trap", "passage")
#: obstacles keep this far from each other and from the vehicles' start
SEPARATION_M = 0.6
#: goals keep this far from every obstacle, and twice this from each other and the start
GOAL_CLEARANCE_M = 0.5
#: a narrow passage's gap, beyond the UGV's diameter
PASSAGE_SLACK_M = (0.3, 0.5)
MAX_DRAWS = 200
#: the passage family's wall: its thickness, and where it crosses the arena (fractions of the
#: arena's extent across the wall)
WALL_THICKNESS_M = (0.2, 0.4)
WALL_BAND = (0.35, 0.65)
#: the centre of its one opening, as fractions of the wall's length (away from the wall's ends)
OPENING_BAND = (0.2, 0.8)
#: the other obstacles keep this far from the opening (and SEPARATION_M from the wall)
OPENING_CLEARANCE_M = 1.2
#: the share of the ``mixed`` family's draws that are ``passage`` draws
PASSAGE_SHARE = 0.2


class GenerationError(RuntimeError):
    """No feasible scenario within the allowed number of draws."""


class Family(enum.Enum):
    """What a generated scenario's obstacles are."""

    #: rectangles, circles, traps and short passages, and a share of ``PASSAGE``'s walls
    #: (``random-<seed>-<i>``)
    MIXED = "mixed"
    PASSAGE = "passage"  #: a wall across the arena with one opening (``passage-<seed>-<i>``)
    #: a ``mixed`` draw with two moving targets and one stationary (``targets-<seed>-<i>``)
    TARGETS = "targets"


class FamilyError(ValueError):
    """A scenario family that is not one of :class:`Family`."""


def family_of(value: Family | str) -> Family:
    """``value`` as a :class:`Family`; raises FamilyError naming the choices."""
    if isinstance(value, Family):
        return value
    try:
        return Family(value)
    except ValueError:
        raise FamilyError(f"scenario family {value!r}: expected one of "
                          f"{', '.join(f.value for f in Family)}") from None


def _mm(x: float) -> float:
    """Drawn lengths are kept to the millimetre (and yaws to a thousandth of a degree), so a
    scenario reads back from its file exactly as drawn."""
    return round(float(x), 3)


def _yaw(deg: float) -> float:
    return math.radians(round(float(deg), 3))


def _rectangle(rng: np.random.Generator, w: float, h: float) -> RectangleObstacle:
    size = (_mm(rng.uniform(0.4, 1.6)), _mm(rng.uniform(0.3, 0.9)))
    c = (_mm(rng.uniform(1.0, w - 1.0)), _mm(rng.uniform(1.0, h - 1.0)))
    return RectangleObstacle(c, size, _yaw(rng.uniform(0.0, 180.0)))


def _circle(rng: np.random.Generator, w: float, h: float) -> CircleObstacle:
    r = _mm(rng.uniform(0.25, 0.7))
    return CircleObstacle((_mm(rng.uniform(1.0, w - 1.0)), _mm(rng.uniform(1.0, h - 1.0))), r)


def _trap(rng: np.random.Generator, w: float, h: float) -> PolygonObstacle:
    """A C-shaped cup: inner width and depth about a metre, walls 0.3-0.4 m thick, open in a
    random direction."""
    inner_w, depth, t = rng.uniform(0.9, 1.4), rng.uniform(0.9, 1.4), rng.uniform(0.3, 0.4)
    outer_w = inner_w + 2 * t
    # the cup open toward +x, its back wall at x = depth .. depth + t, centred on the origin
    local = [(0.0, -outer_w / 2), (depth + t, -outer_w / 2), (depth + t, outer_w / 2),
             (0.0, outer_w / 2), (0.0, inner_w / 2), (depth, inner_w / 2),
             (depth, -inner_w / 2), (0.0, -inner_w / 2)]
    yaw = rng.uniform(0.0, 2 * math.pi)
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy = rng.uniform(2.0, w - 2.0), rng.uniform(2.0, h - 2.0)
    return PolygonObstacle(tuple((_mm(cx + c * x - s * y), _mm(cy + s * x + c * y))
                                 for x, y in local))


def _passage(rng: np.random.Generator, w: float, h: float, ugv_radius_m: float
             ) -> list[RectangleObstacle]:
    """Two wall pieces in line with a gap between them just wider than the UGV needs."""
    gap = 2 * ugv_radius_m + rng.uniform(*PASSAGE_SLACK_M)
    length = _mm(rng.uniform(1.0, 2.0))
    thick = _mm(rng.uniform(0.2, 0.4))
    yaw = _yaw(rng.uniform(0.0, 180.0))
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy = rng.uniform(2.0, w - 2.0), rng.uniform(2.0, h - 2.0)
    out = []
    for side in (-1, 1):
        u = side * (gap / 2 + length / 2)
        out.append(RectangleObstacle((_mm(cx + c * u), _mm(cy + s * u)), (length, thick), yaw))
    return out


def _make(kind: str, rng: np.random.Generator, w: float, h: float, ugv_radius_m: float
          ) -> list[Obstacle]:
    if kind == "rectangle":
        return [_rectangle(rng, w, h)]
    if kind == "circle":
        return [_circle(rng, w, h)]
    if kind == "trap":
        return [_trap(rng, w, h)]
    return list(_passage(rng, w, h, ugv_radius_m))


def _place(make: Callable[[], list[Obstacle]], w: float, h: float, start: Point,
           taken: BaseGeometry | None) -> tuple[list[Obstacle], BaseGeometry | None]:
    """Up to 30 draws of ``make`` until one keeps 0.3 m inside the arena, clear of the start
    and SEPARATION_M from what is ``taken``; that one (or none) and what is taken now."""
    for _ in range(30):
        new = make()
        shapes = unary_union([o.polygon() for o in new])
        minx, miny, maxx, maxy = shapes.bounds
        if minx < 0.3 or miny < 0.3 or maxx > w - 0.3 or maxy > h - 0.3:
            continue
        if shapes.distance(start) < 1.0 + SEPARATION_M:
            continue
        if taken is not None and shapes.distance(taken) < SEPARATION_M:
            continue
        return new, shapes if taken is None else unary_union([taken, shapes])
    return [], taken


def _goal_fits(p: Point, taken: BaseGeometry | None, start: Point, goals: list[Goal]) -> bool:
    """A goal's clearance from the obstacles, the start and the other goals."""
    if taken is not None and taken.distance(p) < GOAL_CLEARANCE_M:
        return False
    return not (p.distance(start) < 2 * GOAL_CLEARANCE_M or any(
        p.distance(Point(g.position_m)) < 4 * GOAL_CLEARANCE_M for g in goals))


def _with_draw(base: Scenario, rng: np.random.Generator, name: str, description: str,
               obstacles: list[Obstacle], goals: list[Goal]) -> Scenario:
    """``base`` with the drawn obstacles and goals and a mission seed drawn last."""
    seed = int(rng.integers(0, 2 ** 31 - 1))
    mission = replace(base.mission, seed=seed, known_obstacles=())
    return replace(base, name=name, description=description, obstacles=tuple(obstacles),
                   goals=tuple(goals), mission=mission)


def draw_mixed(rng: np.random.Generator, base: Scenario, name: str) -> Scenario | None:
    """One candidate scenario of the ``mixed`` family (not yet checked feasible): one in
    ``1 / PASSAGE_SHARE`` is a ``passage`` draw (:func:`draw_passage`), the others
    :func:`draw`'s."""
    if rng.random() < PASSAGE_SHARE:
        return draw_passage(rng, base, name)
    return draw(rng, base, name)


def draw(rng: np.random.Generator, base: Scenario, name: str) -> Scenario:
    """One candidate scenario of obstacles of every kind (not yet checked feasible)."""
    w, h = base.world.size_m
    ugv = base.vehicle_of_kind(VehicleKind.ROVER)
    start = Point(ugv.start_m)
    n = int(rng.integers(4, 8))
    kinds = list(rng.choice(KINDS, size=n))
    if "trap" not in kinds:
        kinds[0] = "trap"
    if "passage" not in kinds:
        kinds[-1] = "passage"
    obstacles: list[Obstacle] = []
    taken = None
    for kind in kinds:
        new, taken = _place(partial(_make, kind, rng, w, h, ugv.radius_m), w, h, start, taken)
        obstacles += new
    goals: list[Goal] = []
    for _ in range(200):
        if len(goals) >= int(rng.integers(3, 5)) and len(goals) >= 3:
            break
        p = Point(float(rng.uniform(0.6, w - 0.6)), float(rng.uniform(0.6, h - 0.6)))
        if _goal_fits(p, taken, start, goals):
            goals.append(Goal((_mm(p.x), _mm(p.y))))
    return _with_draw(base, rng, name, f"generated: {', '.join(kinds)}", obstacles, goals)


@dataclass(frozen=True)
class Wall:
    """A straight wall across the whole arena, axis-aligned: along y at x = ``at_m`` when
    ``vertical`` (from y = 0 to the arena's height), else along x at y = ``at_m``; its one
    opening runs from ``opening_m[0]`` to ``opening_m[1]`` along the wall."""

    vertical: bool
    at_m: float
    thickness_m: float
    opening_m: tuple[float, float]
    length_m: float

    def _xy(self, u: float, v: float) -> tuple[float, float]:
        """A point ``u`` along the wall and ``v`` across it, in the arena's frame."""
        return (v, u) if self.vertical else (u, v)

    def _band(self, u0: float, u1: float) -> tuple[tuple[float, float], ...]:
        half = self.thickness_m / 2
        lo, hi = round(self.at_m - half, 4), round(self.at_m + half, 4)
        return tuple(self._xy(u, v) for u, v in ((u0, lo), (u1, lo), (u1, hi), (u0, hi)))

    def pieces(self) -> tuple[PolygonObstacle, PolygonObstacle]:
        """The wall as two obstacles, from each end of the wall to the opening."""
        return (PolygonObstacle(self._band(0.0, self.opening_m[0])),
                PolygonObstacle(self._band(self.opening_m[1], self.length_m)))

    def strip(self) -> Polygon:
        """The whole wall, its opening included."""
        return Polygon(self._band(0.0, self.length_m))

    def opening(self) -> Polygon:
        return Polygon(self._band(*self.opening_m))

    def beyond(self, xy: tuple[float, float], start: tuple[float, float]) -> bool:
        """True when ``xy`` lies on the other side of the wall from ``start``."""
        v, v0 = (xy[0], start[0]) if self.vertical else (xy[1], start[1])
        return (v > self.at_m) != (v0 > self.at_m)


def _wall(rng: np.random.Generator, w: float, h: float, ugv_radius_m: float) -> Wall:
    vertical = bool(rng.integers(0, 2))
    length, across = (h, w) if vertical else (w, h)
    width = _mm(2 * ugv_radius_m + rng.uniform(*PASSAGE_SLACK_M))
    centre = rng.uniform(*OPENING_BAND) * length
    lo = _mm(centre - width / 2)
    return Wall(vertical, _mm(rng.uniform(*WALL_BAND) * across),
                _mm(rng.uniform(*WALL_THICKNESS_M)), (lo, _mm(lo + width)), length)


def draw_passage(rng: np.random.Generator, base: Scenario, name: str) -> Scenario | None:
    """One candidate scenario of the ``passage`` family (not yet checked feasible): the wall,
    two to four rectangles and circles clear of it, of its opening and of the start, and three
    or four goals on both sides of the wall, at least one beyond it; None when no wall clears
    the start or a goal finds no room on its side."""
    w, h = base.world.size_m
    ugv = base.vehicle_of_kind(VehicleKind.ROVER)
    start = Point(ugv.start_m)
    for _ in range(30):
        wall = _wall(rng, w, h, ugv.radius_m)
        if wall.strip().distance(start) >= 1.0 + SEPARATION_M:
            break
    else:
        return None
    keep_out = wall.opening().buffer(OPENING_CLEARANCE_M - SEPARATION_M)
    taken: BaseGeometry | None = unary_union([wall.strip(), keep_out])
    obstacles: list[Obstacle] = list(wall.pieces())
    kinds = []
    for kind in rng.choice(("rectangle", "circle"), size=int(rng.integers(2, 5))):
        new, taken = _place(partial(_make, kind, rng, w, h, ugv.radius_m), w, h, start, taken)
        obstacles += new
        kinds += [str(kind)] if new else []
    n = int(rng.integers(3, 5))
    beyond = [bool(b) for b in rng.integers(0, 2, size=n)]
    if all(beyond) or not any(beyond):  # goals on both sides of the wall
        beyond[int(rng.integers(0, n))] = not beyond[0]
    goals: list[Goal] = []
    for side in beyond:
        for _ in range(200):
            p = Point(_mm(rng.uniform(0.6, w - 0.6)), _mm(rng.uniform(0.6, h - 0.6)))
            if wall.beyond((p.x, p.y), ugv.start_m) == side and _goal_fits(p, taken, start,
                                                                          goals):
                goals.append(Goal((p.x, p.y)))
                break
        else:
            return None
    width = wall.opening_m[1] - wall.opening_m[0]
    where = f"x = {wall.at_m:g}" if wall.vertical else f"y = {wall.at_m:g}"
    description = (f"generated passage: wall at {where} m, opening {width:.3f} m wide; "
                   f"{', '.join(kinds) or 'no other obstacle'}")
    return _with_draw(base, rng, name, description, obstacles, goals)


#: the targets of the ``targets`` family: how many move and how many stand, their radius,
#: speeds (m/s), dwells (s), clearance from the obstacles and distance from the start (m), and
#: the mission time they are given
MOVING_TARGETS, STATIONARY_TARGETS = 2, 1
TARGET_RADIUS_M = 0.15
TARGET_SPEED_MPS = (0.03, 0.08)
TARGET_DWELL_S = (10.0, 25.0)
TARGET_CLEARANCE_M = 0.4
TARGET_START_M = 2.0
TARGETS_TIME_LIMIT_S = 600.0


def with_targets(rng: np.random.Generator, scenario: Scenario) -> Scenario | None:
    """``scenario`` with the ``targets`` family's targets drawn into its free space (None:
    no room for them in 200 draws): MOVING_TARGETS moving, STATIONARY_TARGETS standing, each
    TARGET_CLEARANCE_M clear of the obstacles and of each other and TARGET_START_M from the
    UGV's start; its time limit at least TARGETS_TIME_LIMIT_S."""
    w, h = scenario.world.size_m
    start = Point(scenario.vehicle_of_kind(VehicleKind.ROVER).start_m)
    taken = unary_union([o.polygon() for o in scenario.obstacles]) if scenario.obstacles \
        else None
    targets: list[TargetSpec] = []
    for _ in range(200):
        if len(targets) == MOVING_TARGETS + STATIONARY_TARGETS:
            break
        m = TARGET_RADIUS_M + TARGET_CLEARANCE_M
        p = Point(float(rng.uniform(m, w - m)), float(rng.uniform(m, h - m)))
        if (taken is not None and taken.distance(p) < m) or p.distance(start) < TARGET_START_M \
                or any(p.distance(Point(t.start_m)) < 2 * m for t in targets):
            continue
        moving = len(targets) < MOVING_TARGETS
        targets.append(TargetSpec((_mm(p.x), _mm(p.y)), TARGET_RADIUS_M,
                                  TARGET_SPEED_MPS if moving else (0.0, 0.0),
                                  TARGET_DWELL_S, math.radians(round(float(rng.uniform(0, 360))))))
    else:
        return None
    mission = replace(scenario.mission,
                      time_limit_s=max(scenario.mission.time_limit_s, TARGETS_TIME_LIMIT_S))
    return replace(scenario, targets=tuple(targets), mission=mission)


def draw_targets(rng: np.random.Generator, base: Scenario, name: str) -> Scenario | None:
    """One candidate scenario of the ``targets`` family: a ``mixed`` draw
    (:func:`draw_mixed`) with targets (:func:`with_targets`)."""
    drawn = draw_mixed(rng, base, name)
    return None if drawn is None else with_targets(rng, drawn)


def feasible(scenario: Scenario) -> OraclePlanner | None:
    """The oracle of ``scenario`` if it finds a path through every goal, else None."""
    if len(scenario.goals) < 3:
        return None
    try:
        return OraclePlanner.for_scenario(scenario)
    except PlanError:
        return None


#: a family's draw of one candidate scenario (None: draw again)
Draw = Callable[[np.random.Generator, Scenario, str], "Scenario | None"]
#: each family's draw and the prefix of its scenarios' names
_FAMILIES: dict[Family, tuple[Draw, str]] = {Family.MIXED: (draw_mixed, "random"),
                                             Family.PASSAGE: (draw_passage, "passage"),
                                             Family.TARGETS: (draw_targets, "targets")}


def generate(count: int, seed: int, base: Scenario | None = None,
             family: Family | str = Family.MIXED) -> Iterator[Scenario]:
    """``count`` feasible scenarios of ``family``, the same ones for the same seed; an unknown
    family raises FamilyError at once."""
    draw_one, prefix = _FAMILIES[family_of(family)]
    return _generate(count, seed, base or load_scenario("paper"), draw_one, prefix)


def _generate(count: int, seed: int, base: Scenario, draw_one: Draw, prefix: str
              ) -> Iterator[Scenario]:
    rng = np.random.default_rng(seed)
    for i in range(count):
        for _ in range(MAX_DRAWS):
            candidate = draw_one(rng, base, f"{prefix}-{seed}-{i:03d}")
            if candidate is None:
                continue
            text = scenario_toml(candidate)
            checked = parse_scenario(text, source=candidate.name)  # what a file of it reads as
            if feasible(checked) is not None:
                yield checked
                break
        else:
            raise GenerationError(f"{prefix} scenario {i}: no feasible draw in {MAX_DRAWS} "
                                  "tries")


def write_scenarios(count: int, seed: int, out_dir: Path,
                    family: Family | str = Family.MIXED) -> list[Path]:
    scenarios = generate(count, seed, family=family)  # an unknown family before any folder
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario in scenarios:
        path = out_dir / f"{scenario.name}.toml"
        path.write_text(scenario_toml(scenario), encoding="utf-8")
        paths.append(path)
    return paths


# ------------------------------------------------------------------------------------------
# TOML


def _num(x: float) -> str:
    return repr(round(float(x), 6))


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def scenario_toml(s: Scenario) -> str:
    """The scenario as a TOML file of DESIGN section 8 (yaw in degrees)."""
    o = s.world.origin
    lines = [f"name = {_quote(s.name)}", f"description = {_quote(s.description)}", "",
             "[world]", f"size = {_vec(s.world.size_m)}",
             f"origin = {{ lat = {_num(o.lat_deg)}, lon = {_num(o.lon_deg)}, "
             f"alt = {_num(o.alt_m)} }}", ""]
    for ob in s.obstacles:
        lines.append("[[obstacles]]")
        if isinstance(ob, RectangleObstacle):
            lines += ['type = "rectangle"', f"center = {_vec(ob.center_m)}",
                      f"size = {_vec(ob.size_m)}", f"yaw = {_num(math.degrees(ob.yaw_rad))}"]
        elif isinstance(ob, CircleObstacle):
            lines += ['type = "circle"', f"center = {_vec(ob.center_m)}",
                      f"radius = {_num(ob.radius_m)}"]
        else:
            lines += ['type = "polygon"',
                      "points = [" + ", ".join(_vec(p) for p in ob.points_m) + "]"]
        lines.append("")
    for g in s.goals:
        lines += ["[[goals]]", f"position = {_vec(g.position_m)}", ""]
    for t in s.targets:
        lines += ["[[targets]]", f"start = {_vec(t.start_m)}", f"radius = {_num(t.radius_m)}",
                  f"speed = {_vec(t.speed_mps)}", f"dwell = {_vec(t.dwell_s)}",
                  f"heading = {_num(math.degrees(t.heading_rad))}", ""]
    for name, v in s.vehicles.items():
        sensor = v.sensor
        lines += [f"[vehicles.{name}]", f"kind = {_quote(v.kind.value)}",
                  f"start = {_vec((*v.start_m, math.degrees(v.start_yaw_rad)))}"]
        if v.altitude_m is not None:
            lines.append(f"altitude = {_num(v.altitude_m)}")
        lines += [f"radius = {_num(v.radius_m)}", f"max_speed = {_num(v.max_speed_mps)}"]
        if v.max_yaw_rate_radps is not None:
            lines.append(f"max_yaw_rate = {_num(math.degrees(v.max_yaw_rate_radps))}")
        lines += [f"sensor = {{ range = {_num(sensor.range_m)}, fov = "
                  f"{_num(math.degrees(sensor.fov_rad))}, sigma = {_num(sensor.sigma_m)}, "
                  f"rate = {_num(sensor.rate_hz)}{_detection(sensor)} }}", ""]
    m = s.mission
    lines += ["[mission]", f"ordered_goals = {'true' if m.ordered_goals else 'false'}",
              f"goal_tolerance = {_num(m.goal_tolerance_m)}",
              f"time_limit = {_num(m.time_limit_s)}",
              f"known_obstacles = [{', '.join(str(i) for i in m.known_obstacles)}]",
              f"seed = {m.seed}", ""]
    return "\n".join(lines)


def _detection(sensor: SensorSpec) -> str:
    """The sensor's detection characteristics as TOML keys, where they are not the defaults."""
    default = SensorSpec(sensor.range_m, sensor.fov_rad, sensor.sigma_m, sensor.rate_hz)
    out = ""
    if (sensor.p_detect_near, sensor.p_detect_far) != (default.p_detect_near,
                                                       default.p_detect_far):
        out += f", p_detect = {_vec((sensor.p_detect_near, sensor.p_detect_far))}"
    if sensor.false_alarms_per_scan != default.false_alarms_per_scan:
        out += f", false_alarm_rate = {_num(sensor.false_alarms_per_scan)}"
    return out


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
