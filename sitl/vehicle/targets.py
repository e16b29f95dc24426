"""The true motion of a scenario's moving targets: the piecewise-constant Markov model of paper
Section III-B, (11)-(12).

A target's heading theta and speed v are constant over intervals Delta t_j whose lengths are
drawn uniform in the spec's ``dwell = [t_min, t_max]``; at each change the new heading is drawn
uniform in (theta - pi/2, theta + pi/2) about the current one and the new speed uniform in
``[v_min, v_max]`` (the Markov motion parameters P_j, each depending on P_{j-1} only). The first
interval keeps the spec's heading with a drawn speed. The target's disk stays in the arena
(reflected off its edges) and out of the true obstacles (its heading mirrored in the obstacle's
surface on contact, or turned round when that does not free it).

A trajectory is a pure function of (spec, world, obstacles, mission seed, target index) and
time: it is integrated at a fixed internal step from t = 0, cached and extended lazily as later
times are asked for, and read between steps by linear interpolation, so whatever order it is
queried in, and by whichever process, it gives the same positions. Each target draws from its
own stream, :func:`target_rng`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from vehicles.frames import wrap_pi
from vehicles.geometry import ObstacleField
from vehicles.scenario import CircleObstacle, Scenario, TargetSpec, World

#: the fixed internal integration step of every target trajectory (s)
INTERNAL_STEP_S = 0.02


def target_rng(seed: int, index: int) -> np.random.Generator:
    """The random numbers of target ``index`` in a mission of ``seed``: its own stream, the
    same in every process."""
    return np.random.default_rng([seed, 0x7A46, index])


@dataclass(frozen=True)
class TargetLeg:
    """The Markov motion parameters P_j of one interval: it starts at ``t0_s`` from
    (``x0_m``, ``y0_m``) with ``heading_rad`` and ``speed_mps`` and lasts ``duration_s``.
    Reflections off the arena's edges and the obstacles turn the heading within a leg; they
    are not new legs."""

    t0_s: float
    x0_m: float
    y0_m: float
    heading_rad: float
    speed_mps: float
    duration_s: float

    @property
    def end_s(self) -> float:
        return self.t0_s + self.duration_s


class TargetTrajectory:
    """The true track of target ``index`` of a scenario (see the module docstring).

    The track is integrated exactly at the internal steps k * INTERNAL_STEP_S, a leg change
    within a step taken at its own time; :meth:`position_m` interpolates linearly between the
    steps (within v_max * INTERNAL_STEP_S of the track in a step with a change or a bounce).
    At every step the target's disk is inside the arena and clear of every obstacle.
    """

    def __init__(self, spec: TargetSpec, world: World, obstacles: ObstacleField, seed: int,
                 index: int) -> None:
        if not 0.0 < spec.dwell_s[0] <= spec.dwell_s[1]:
            raise ValueError(f"target {index}: dwell [t_min, t_max] with 0 < t_min <= t_max, "
                             f"got {list(spec.dwell_s)}")
        self.spec = spec
        self.world = world
        self.obstacles = obstacles
        self.index = index
        self.step_s = INTERNAL_STEP_S
        self._rng = target_rng(seed, index)
        self._radius_m = spec.radius_m
        self._x_m, self._y_m = (float(v) for v in spec.start_m)
        self._heading_rad = wrap_pi(spec.heading_rad)
        self._speed_mps = 0.0
        self._legs: list[TargetLeg] = []
        self._polygons: dict[int, BaseGeometry] = {}  # obstacle index -> shapely polygon, as needed
        self._start_leg(0.0, first=True)
        #: per internal step k: the position and the velocity it moves on with from there
        self._pos: list[tuple[float, float]] = [(self._x_m, self._y_m)]
        self._vel: list[tuple[float, float]] = [self._velocity()]

    # -- queries ------------------------------------------------------------------------------
    def legs_until(self, t_s: float) -> list[TargetLeg]:
        """The legs that have started by ``t_s``, in order."""
        self._extend_to(t_s)
        return [leg for leg in self._legs if leg.t0_s <= t_s]

    def position_m(self, t_s: float) -> tuple[float, float]:
        """The target's centre (x_m, y_m) at ``t_s`` >= 0."""
        k, frac = self._extend_to(t_s)
        (x0, y0), (x1, y1) = self._pos[k], self._pos[k + 1]
        # linear between the internal steps: x(t) = x_k + (t / dt - k) (x_{k+1} - x_k)
        return x0 + frac * (x1 - x0), y0 + frac * (y1 - y0)

    def velocity_mps(self, t_s: float) -> tuple[float, float]:
        """The velocity (vx, vy) the target moves with from the last internal step at or
        before ``t_s``: (11), v (cos theta, sin theta), with theta as reflected by then."""
        k, _ = self._extend_to(t_s)
        return self._vel[k]

    # -- integration --------------------------------------------------------------------------
    def _extend_to(self, t_s: float) -> tuple[int, float]:
        """Integrate up to the internal step after ``t_s``; returns (k, t / dt - k) with
        k dt <= t < (k + 1) dt."""
        if not t_s >= 0.0:
            raise ValueError(f"a target's time must be >= 0 s, got {t_s!r}")
        scaled = t_s / self.step_s
        k = int(math.floor(scaled))
        while len(self._pos) < k + 2:
            self._step(len(self._pos) - 1)
        return k, scaled - k

    def _step(self, k: int) -> None:
        """From step k to k + 1, starting the legs whose change falls in between at their
        exact times."""
        t_s, end_s = k * self.step_s, (k + 1) * self.step_s
        while self._legs[-1].end_s <= end_s:
            change_s = self._legs[-1].end_s
            self._move(change_s - t_s)
            t_s = change_s
            self._start_leg(t_s, first=False)
        self._move(end_s - t_s)
        self._pos.append((self._x_m, self._y_m))
        self._vel.append(self._velocity())

    def _start_leg(self, t0_s: float, first: bool) -> None:
        """Draw P_j: the first leg keeps the spec's heading and draws its speed and duration;
        later ones draw, in this order, the heading offset, the speed and the duration."""
        v_min, v_max = self.spec.speed_mps
        t_min, t_max = self.spec.dwell_s
        if not first:
            # theta_j ~ U(theta - pi/2, theta + pi/2), theta the heading in force now
            self._heading_rad = wrap_pi(self._heading_rad
                                        + self._rng.uniform(-math.pi / 2, math.pi / 2))
        # v_j ~ U[v_min, v_max]
        self._speed_mps = float(self._rng.uniform(v_min, v_max))
        # Delta t_j ~ U[t_min, t_max]
        duration_s = float(self._rng.uniform(t_min, t_max))
        self._legs.append(TargetLeg(t0_s, self._x_m, self._y_m, self._heading_rad,
                                    self._speed_mps, duration_s))

    def _velocity(self) -> tuple[float, float]:
        # (11): x_dot = v (cos theta, sin theta)
        return (self._speed_mps * math.cos(self._heading_rad),
                self._speed_mps * math.sin(self._heading_rad))

    def _move(self, dt_s: float) -> None:
        """Advance by ``dt_s`` (at most one internal step) on the current velocity (12),
        reflected off the arena's edges; into an obstacle: the velocity mirrored in its surface
        instead, else reversed, else (wedged) the target turns round where it is."""
        if dt_s <= 0.0 or self._speed_mps == 0.0:
            return
        x0, y0, r = self._x_m, self._y_m, self._radius_m
        vx, vy = self._velocity()
        # (12): x(t) = x_j + v_j (t - t_j) (cos theta_j, sin theta_j)
        x, y, vx, vy, turned = self._in_arena(x0 + vx * dt_s, y0 + vy * dt_s, vx, vy)
        hits = self.obstacles.colliding(x, y, r)
        if hits:
            nx, ny = self._surface_normal(hits, x0, y0, vx, vy)
            dot = vx * nx + vy * ny
            # mirrored in the surface: v' = v - 2 (v . n) n
            for ux, uy in ((vx - 2.0 * dot * nx, vy - 2.0 * dot * ny), (-vx, -vy)):
                x, y, vx_t, vy_t, _ = self._in_arena(x0 + ux * dt_s, y0 + uy * dt_s, ux, uy)
                if not self.obstacles.colliding(x, y, r):
                    break
            else:
                x, y = x0, y0
            vx, vy, turned = vx_t, vy_t, True
        self._x_m, self._y_m = x, y
        if turned:
            self._heading_rad = wrap_pi(math.atan2(vy, vx))

    def _in_arena(self, x: float, y: float, vx: float, vy: float
                  ) -> tuple[float, float, float, float, bool]:
        """(x, y) reflected back into the arena shrunk by the target's radius, the velocity's
        component normal to a wall it crossed turned inward; and whether it was reflected."""
        w, h = self.world.size_m
        r = self._radius_m
        turned = False
        if x < r:
            x, vx, turned = 2.0 * r - x, abs(vx), True
        elif x > w - r:
            x, vx, turned = 2.0 * (w - r) - x, -abs(vx), True
        if y < r:
            y, vy, turned = 2.0 * r - y, abs(vy), True
        elif y > h - r:
            y, vy, turned = 2.0 * (h - r) - y, -abs(vy), True
        return min(max(x, r), w - r), min(max(y, r), h - r), vx, vy, turned

    def _surface_normal(self, hits: tuple[int, ...], x_m: float, y_m: float, vx: float,
                        vy: float) -> tuple[float, float]:
        """The outward unit normal of the nearest of the obstacles ``hits`` at its boundary
        point nearest to (x, y) (a free position): n = (p - q) / |p - q|; against the velocity
        when p lies on the boundary."""
        best, normal = math.inf, (0.0, 0.0)
        for i in hits:
            ob = self.obstacles.obstacles[i]
            if isinstance(ob, CircleObstacle):
                cx, cy = ob.center_m
                dx, dy = x_m - cx, y_m - cy
                norm = math.hypot(dx, dy)
                gap = norm - ob.radius_m
            else:
                poly = self._polygons.get(i)
                if poly is None:
                    poly = self._polygons[i] = ob.polygon()
                (qx, qy), _ = shapely.shortest_line(poly, Point(x_m, y_m)).coords
                dx, dy = x_m - qx, y_m - qy
                norm = gap = math.hypot(dx, dy)
            if gap < best:
                best = gap
                normal = (dx / norm, dy / norm) if norm > 0.0 else (0.0, 0.0)
        if normal == (0.0, 0.0):
            speed = math.hypot(vx, vy)
            normal = (-vx / speed, -vy / speed)
        return normal


class TargetTruth:
    """The true tracks of all the targets of a scenario in a mission of ``seed``."""

    def __init__(self, scenario: Scenario, seed: int) -> None:
        field = ObstacleField(scenario.obstacles)
        self.trajectories = tuple(TargetTrajectory(spec, scenario.world, field, seed, i)
                                  for i, spec in enumerate(scenario.targets))
        #: (T,) the targets' radii
        self.radii_m = np.array([spec.radius_m for spec in scenario.targets], dtype=float)

    @classmethod
    def of(cls, scenario: Scenario, seed: int) -> "TargetTruth | None":
        """The targets' truth, None for a scenario without targets."""
        return cls(scenario, seed) if scenario.targets else None

    def __len__(self) -> int:
        return len(self.trajectories)

    def state_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The targets' positions (T, 2) and velocities (T, 2) at ``t_s`` >= 0."""
        pos = np.array([tr.position_m(t_s) for tr in self.trajectories], dtype=float)
        vel = np.array([tr.velocity_mps(t_s) for tr in self.trajectories], dtype=float)
        return pos.reshape(-1, 2), vel.reshape(-1, 2)
