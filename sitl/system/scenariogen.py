"""Random scenarios in the format of DESIGN section 8, each checked feasible with the oracle.

A scenario keeps the vehicles, sensors, origin and mission settings of a base scenario (``paper``)
and draws new obstacles and goals: a mix of rectangles, circles, concave traps (a cup open toward
the route, like the paper's C-shape) and narrow passages (a wall with a gap a little wider than
the UGV needs), kept apart from each other and from the start; goals with clearance from every
obstacle and from each other. A draw is kept only when it parses as a scenario file and the
oracle finds a collision-free path through its goals in order.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Iterator

import numpy as np
from shapely.geometry import Point
from shapely.ops import unary_union

from gcs.planner.planners import OraclePlanner, PlanError
from vehicles.scenario import (CircleObstacle, Goal, Obstacle, PolygonObstacle,
                               RectangleObstacle, Scenario, VehicleKind, load_scenario,
                               parse_scenario)

KINDS = ("rectangle", "circle", "trap", "passage")
#: obstacles keep this far from each other and from the vehicles' start
SEPARATION_M = 0.6
#: goals keep this far from every obstacle, and twice this from each other and the start
GOAL_CLEARANCE_M = 0.5
#: a narrow passage's gap, beyond the UGV's diameter
PASSAGE_SLACK_M = (0.3, 0.5)
MAX_DRAWS = 200


class GenerationError(RuntimeError):
    """No feasible scenario within the allowed number of draws."""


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


def draw(rng: np.random.Generator, base: Scenario, name: str) -> Scenario:
    """One candidate scenario (not yet checked feasible)."""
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
        for _ in range(30):
            if kind == "rectangle":
                new: list[Obstacle] = [_rectangle(rng, w, h)]
            elif kind == "circle":
                new = [_circle(rng, w, h)]
            elif kind == "trap":
                new = [_trap(rng, w, h)]
            else:
                new = list(_passage(rng, w, h, ugv.radius_m))
            shapes = unary_union([o.polygon() for o in new])
            minx, miny, maxx, maxy = shapes.bounds
            if minx < 0.3 or miny < 0.3 or maxx > w - 0.3 or maxy > h - 0.3:
                continue
            if shapes.distance(start) < 1.0 + SEPARATION_M:
                continue
            if taken is not None and shapes.distance(taken) < SEPARATION_M:
                continue
            obstacles += new
            taken = shapes if taken is None else unary_union([taken, shapes])
            break
    goals: list[Goal] = []
    for _ in range(200):
        if len(goals) >= int(rng.integers(3, 5)) and len(goals) >= 3:
            break
        p = Point(float(rng.uniform(0.6, w - 0.6)), float(rng.uniform(0.6, h - 0.6)))
        if taken is not None and taken.distance(p) < GOAL_CLEARANCE_M:
            continue
        if p.distance(start) < 2 * GOAL_CLEARANCE_M or any(
                p.distance(Point(g.position_m)) < 4 * GOAL_CLEARANCE_M for g in goals):
            continue
        goals.append(Goal((_mm(p.x), _mm(p.y))))
    seed = int(rng.integers(0, 2 ** 31 - 1))
    mission = replace(base.mission, seed=seed, known_obstacles=())
    return replace(base, name=name, description=f"generated: {', '.join(kinds)}",
                   obstacles=tuple(obstacles), goals=tuple(goals), mission=mission)


def feasible(scenario: Scenario) -> OraclePlanner | None:
    """The oracle of ``scenario`` if it finds a path through every goal, else None."""
    if len(scenario.goals) < 3:
        return None
    try:
        return OraclePlanner.for_scenario(scenario)
    except PlanError:
        return None


def generate(count: int, seed: int, base: Scenario | None = None) -> Iterator[Scenario]:
    """``count`` feasible scenarios, the same ones for the same seed."""
    base = base or load_scenario("paper")
    rng = np.random.default_rng(seed)
    for i in range(count):
        for _ in range(MAX_DRAWS):
            candidate = draw(rng, base, f"random-{seed}-{i:03d}")
            text = scenario_toml(candidate)
            checked = parse_scenario(text, source=candidate.name)  # what a file of it reads as
            if feasible(checked) is not None:
                yield checked
                break
        else:
            raise GenerationError(f"scenario {i}: no feasible draw in {MAX_DRAWS} tries")


def write_scenarios(count: int, seed: int, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario in generate(count, seed):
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
                  f"rate = {_num(sensor.rate_hz)} }}", ""]
    m = s.mission
    lines += ["[mission]", f"ordered_goals = {'true' if m.ordered_goals else 'false'}",
              f"goal_tolerance = {_num(m.goal_tolerance_m)}",
              f"time_limit = {_num(m.time_limit_s)}",
              f"known_obstacles = [{', '.join(str(i) for i in m.known_obstacles)}]",
              f"seed = {m.seed}", ""]
    return "\n".join(lines)


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
