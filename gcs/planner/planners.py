"""The UGV's mission planners, behind one interface: ``plan(request) -> Plan``.

- ``adp``: the paper's Section IV. C-obstacles from the fused (Kalman) map, the roadmap repaired
  as they change, the potential (13)-(14) as shaped reward, Q-learning (15) per goal leg
  warm-started from the last solution, and the greedy policy (16) through every remaining goal.
- ``potential``: the paper's simplified potential-field UGV on the "last measurement only" map
  (Section V): a velocity down the gradient of (13), every measured point repelling on its own.
  It is kept as the paper ran it, local minima and all (Fig. 3).
- ``oracle``: the true obstacles and the shortest collision-free path through the goals in
  order (networkx Dijkstra on a fine roadmap, corners cut): the limit the others are measured
  against.

Each planner is built from a :class:`PlannerSetup` (what the ground station knows before the
run; only the oracle is also handed the truth) and keeps what it learned between calls (the
roadmap, the Q tables), so a call after a small map change costs little.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol, Sequence

import networkx as nx
import numpy as np
from shapely.geometry.base import BaseGeometry

from fusion.mapping.policy import Policy
from gcs.planner.adp import (PESSIMISTIC, Adjacency, QConfig, greedy_path, q_learning, warm_start,
                             warm_up as _warm_up_adp)
from gcs.planner.cspace import (CObstacles, CSpaceConfig, CTarget, DiskCTarget,
                                warm_up as _warm_up_cspace)
from gcs.planner.decisions import SAME_GATE_M, DecisionConfig, approach, choose_tests
from gcs.planner.reach import map_free_space, piece_of, shortest_way
from gcs.planner.potential import PotentialParams, attractive, point_field_gradient, repulsive
from gcs.planner.roadmap import (Roadmap, RoadmapChange, RoadmapConfig, polyline_length_m,
                                 project_onto, shortcut, warm_up as _warm_up_roadmap)
from gcs.planner.records import (Plan, PlanError, PlannerKind, PlannerSetup, PlanRequest,
                                 TestDecision)
from gcs.planner.pursuit import Pursuit
from gcs.planner.targets import ConeConfig
from vehicles.scenario import Obstacle, Scenario, VehicleKind


class Planner(Protocol):
    kind: PlannerKind
    #: the fused map this planner plans on (None: it needs none)
    map_policy: Policy | None

    def plan(self, request: PlanRequest) -> Plan:
        ...


def warm_up() -> None:
    """Load (or compile, the first time on a machine) the planners' compiled collision checks,
    roadmap searches and sweeps, once per process, so that the first plan does not pay for
    them."""
    _warm_up_cspace()
    _warm_up_roadmap()
    _warm_up_adp()


def straight_route(ugv_xy_m: Sequence[float], goals_m: Sequence[Sequence[float]]
                   ) -> tuple[np.ndarray, tuple[int, ...]]:
    """The polyline from the UGV through the goals, and each goal's vertex index."""
    path = np.vstack([np.asarray(ugv_xy_m, dtype=float).reshape(1, 2),
                      np.asarray(goals_m, dtype=float).reshape(-1, 2)])
    return path, tuple(range(1, len(path)))


# ------------------------------------------------------------------------------------------
# adp


@dataclass(frozen=True)
class AdpConfig:
    roadmap: RoadmapConfig = RoadmapConfig()
    cspace: CSpaceConfig = CSpaceConfig()
    potential: PotentialParams = PotentialParams()
    q: QConfig = QConfig()
    #: goal legs solved on every call: the current one, and the next ones while the path so
    #: far is shorter than ``lookahead_m`` (the UAV pre-flies that far ahead of the UGV), at
    #: most ``legs_ahead``; later legs join the plan as straight lines until they come up
    legs_ahead: int = 2
    lookahead_m: float = 3.0
    #: start each leg's sweeps from its last solution (True, see _warm_start) or afresh from
    #: below every value (False)
    warm_start: bool = True
    #: test decisions (:mod:`gcs.planner.decisions`) when the map closes every way to the goal
    #: (None: none; the setup must also name the UGV's sensor); their ``cspace`` is this one's
    tests: DecisionConfig | None = DecisionConfig()
    #: a test's C-target: the roadmap nodes within this of its viewpoint
    test_reach_m: float = 0.2
    #: the grid on which a way through an opening narrower than the roadmap's cells is found
    thread_cell_m: float = 0.05
    #: the way is looked for this much inside the free space first, then closer to its edge
    thread_keep_m: tuple[float, ...] = (0.06, 0.03, 0.0)
    #: the path of a test ends with a leg this long along the viewpoint's heading (into it, or
    #: out of it where C-free allows no other), so that the rover, which turns to each
    #: waypoint, faces what it looks at
    test_look_m: float = 0.2
    #: the C-targets of moving targets and the value of pursuing one (:mod:`gcs.planner.targets`)
    cones: ConeConfig = ConeConfig()
    #: a pursuit's path ends this share of the UGV sensor's range short of the target, facing it
    pursuit_stand_off_share: float = 0.4
    #: a search point (``PlanRequest.sweep_xy_m``: a fixed pattern's, or the UGV's own search
    #: when it is alone) is reached within
    sweep_reach_m: float = 0.3


class AdpPlanner:
    """Roadmap + potentials + Q-learning (paper Section IV)."""

    kind = PlannerKind.ADP
    map_policy = Policy.KALMAN

    def __init__(self, setup: PlannerSetup, config: AdpConfig | None = None) -> None:
        self.setup = setup
        self.config = config or AdpConfig()
        self.targets = setup.targets()
        self.roadmap = Roadmap(setup.size_m, setup.radius_m, setup.goals_m, self.config.roadmap)
        self._known = CObstacles.build(setup.size_m, setup.radius_m, known=setup.known_obstacles,
                                       config=self.config.cspace)
        rm = self.roadmap
        self._terminal = []
        #: per leg: U_att (14) of its target at every node (the targets do not move)
        self._u_att = []
        for target in self.targets:
            term = np.zeros(rm.n_nodes, dtype=bool)
            term[rm.tagged(target)] = True
            self._terminal.append(term)
            self._u_att.append(attractive(target.distance_m(rm.pos_m), target.info_value,
                                          self.config.potential))
        self._time_cost = rm.length_m / setup.max_speed_mps  # t(s, s') of every edge
        #: every node's clearance from the C-obstacles as far as the repulsion reaches (d0;
        #: inf beyond), repaired with the roadmap
        self._clearance = np.full(rm.n_nodes, np.inf)
        #: per leg: the last Q and the Phi it was solved with
        self._q: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._adjacency = Adjacency(rm.src, rm.dst, rm.n_nodes)
        #: the test under way: the goal it is for, its decision and where its path ends
        self._held_test: tuple[int, TestDecision, np.ndarray] | None = None
        #: the pursuit of target tracks (:mod:`gcs.planner.pursuit`)
        self.pursuit = Pursuit(setup, self.config.cones, self.config.pursuit_stand_off_share)

    def cobstacles(self, request: PlanRequest) -> CObstacles:
        """The known obstacles (inflated once) with the disks of the request's map."""
        return self._known.with_features(request.map_points_m, request.map_covariances_m2,
                                         self.config.cspace)

    def plan(self, request: PlanRequest) -> Plan:
        rm = self.roadmap
        cob = self.cobstacles(request)
        self._clearance = repaired_clearance(self._clearance, cob, rm.update(cob), rm,
                                              self.config.potential.d0_m)
        gamma = self.config.q.gamma
        # the repulsive part of (13) at every node, shared by all legs
        u_rep = repulsive(self._clearance, self.config.potential)
        path = [np.asarray(request.ugv_xy_m, dtype=float)]
        goal_vertices: list[int] = []
        sweeps = 0
        reachable = True
        start: int | None = None
        map_free: BaseGeometry | None = None
        map_way_found: bool | None = None  # the map's own way on the fine grid, once sought
        for leg in range(request.next_goal, len(self.targets)):
            target = self.targets[leg]
            if leg >= request.next_goal + self.config.legs_ahead or (
                    leg > request.next_goal and
                    polyline_length_m(np.array(path)) > self.config.lookahead_m):
                path.append(np.asarray(target.centre_m, dtype=float))
                goal_vertices.append(len(path) - 1)
                continue
            # Phi = -U, U = U_att (14) of this leg's target + U_rep; R = -t + gamma Phi' - Phi
            phi = -(self._u_att[leg] + u_rep)
            reward = -self._time_cost + gamma * phi[rm.dst] - phi[rm.src]
            terminal = self._terminal[leg]
            q0, first = self._warm_start(leg, phi, terminal)
            # the warm start gives no estimate to a node that reaches no terminal: no pruning
            result = q_learning(rm.src, rm.dst, reward, rm.edge_free, terminal, rm.n_nodes,
                                q0, self.config.q, self._adjacency, prune=False, first=first)
            self._q[leg] = (result.q, phi)
            sweeps += result.sweeps
            prefix = path[-1][None]  # where the leg's roadmap path is joined from
            if start is None:
                start = self._entry(request.ugv_xy_m, result.v, gamma)
            nodes = [] if start is None else greedy_path(result.q, self._adjacency.offsets,
                                                         rm.dst, start, terminal)
            if not nodes and leg == request.next_goal:
                map_free = map_free_space(self.setup, request, self.config.cspace)  # thread, test
                threaded, map_way_found = self._thread(request, result.v, gamma, map_free)
                if threaded is not None:
                    prefix, start = threaded
                    nodes = greedy_path(result.q, self._adjacency.offsets, rm.dst, start,
                                        terminal)
            if not nodes:
                reachable = False
                break
            # the first leg starts at the UGV, the others at the goal the last one ended on
            leg_path = np.vstack([prefix, rm.pos_m[nodes if leg == request.next_goal
                                                    else nodes[1:]]])
            goal_xy = np.asarray(target.centre_m, dtype=float)
            if nodes[-1] != rm.goal_nodes[leg] and \
                    cob.segments_free(leg_path[-1][None], goal_xy[None])[0]:
                leg_path = np.vstack([leg_path, goal_xy[None]])  # on to the goal point itself
            leg_path = shortcut(leg_path, cob)
            path += list(leg_path[1:])
            goal_vertices.append(len(path) - 1)
            start = nodes[-1]
        cones = self.pursuit.cones(request)
        if goal_vertices or request.next_goal >= len(self.targets):
            # the goals' way is open (or none is left): is a target worth more?
            pursued = self.pursuit.choose(request, cones, path, goal_vertices,
                                          lambda c: self._leg_to(request, cob, u_rep, c),
                                          cob.segments_free)
            if pursued is not None:
                pursuit_path, track_id, pursuit_sweeps = pursued
                return Plan(np.array(pursuit_path).reshape(-1, 2), (), True,
                            roadmap_nodes=rm.n_nodes, roadmap_edges=rm.n_free_edges,
                            sweeps=sweeps + pursuit_sweeps, pursuit=track_id, ctargets=cones)
        if request.next_goal >= len(self.targets) and request.sweep_xy_m is not None:
            # no goal left and no target to pursue: on to the search's next point
            swept = self._leg_to(request, cob, u_rep,
                                 DiskCTarget(request.sweep_xy_m, self.config.sweep_reach_m))
            if swept is not None:
                path = list(swept[0])
                sweeps += swept[1]
            return Plan(np.array(path).reshape(-1, 2), (), swept is not None,
                        roadmap_nodes=rm.n_nodes, roadmap_edges=rm.n_free_edges,
                        sweeps=sweeps, ctargets=cones)
        test = None
        if not goal_vertices and request.next_goal < len(self.targets):
            # the map closes the way to the next goal: a test decision?
            found = self._test(request, cob, u_rep, map_free, map_way_found)
            if found is not None:
                path, test, test_sweeps = found
                sweeps += test_sweeps
        return Plan(np.array(path).reshape(-1, 2), tuple(goal_vertices), reachable,
                    roadmap_nodes=rm.n_nodes, roadmap_edges=rm.n_free_edges, sweeps=sweeps,
                    test=test, ctargets=cones)

    def _leg_to(self, request: PlanRequest, cob: CObstacles, u_rep: np.ndarray,
                target: CTarget, solve_inside: bool = False) -> tuple[np.ndarray, int] | None:
        """The UGV's path (K, 2) into ``target``, solved as a goal's leg is (U_att (14) with its
        H), and the sweeps it took; the UGV alone when already in it (unless ``solve_inside``:
        a test's leg joins a node of it first); None when no node of it can be reached."""
        rm, gamma = self.roadmap, self.config.q.gamma
        ugv = np.asarray(request.ugv_xy_m, dtype=float)
        if target.contains(ugv[None])[0] and not solve_inside:
            return ugv[None], 0
        terminal = np.zeros(rm.n_nodes, dtype=bool)
        terminal[rm.tagged(target)] = True
        if not terminal.any():
            return None
        # Phi = -U, U = U_att (14) of the C-target, H = its information, + U_rep
        phi = -(attractive(target.distance_m(rm.pos_m), target.info_value,
                           self.config.potential) + u_rep)
        reward = -self._time_cost + gamma * phi[rm.dst] - phi[rm.src]
        result = q_learning(rm.src, rm.dst, reward, rm.edge_free, terminal, rm.n_nodes,
                            np.full(len(rm.src), PESSIMISTIC), self.config.q,
                            self._adjacency, prune=False)
        start = self._entry(request.ugv_xy_m, result.v, gamma)
        nodes = [] if start is None else greedy_path(result.q, self._adjacency.offsets,
                                                     rm.dst, start, terminal)
        if not nodes:
            return None
        return shortcut(np.vstack([ugv[None], rm.pos_m[nodes]]), cob), result.sweeps

    def _thread(self, request: PlanRequest, v: np.ndarray, gamma: float,
                map_free: BaseGeometry) -> tuple[tuple[np.ndarray, int] | None, bool | None]:
        """A way through an opening the map leaves open but narrower than the roadmap's cells
        (whose nodes and edges then miss it): the shortest way on a fine grid through the
        map's free space (:func:`~gcs.planner.reach.shortest_way`, the C-obstacles as shapely
        disks, ``map_free``) from the UGV, followed until a point of it joins, in a straight
        line, a node that reaches the goal; its points from the UGV (K, 2) and that node, or
        None. Also whether the way through the whole of the UGV's piece (no room kept) reaches
        the goal, when it was sought (else None), for the test decisions to reuse."""
        setup = self.setup
        mine = piece_of(map_free, request.ugv_xy_m)
        goal = setup.goals_m[request.next_goal]
        if mine is None:
            return None, None
        # the way through the middle where the opening leaves room, hugging its sides if not
        found: bool | None = None
        for keep_m in self.config.thread_keep_m:
            way = shortest_way(mine.buffer(-keep_m) if keep_m else mine, request.ugv_xy_m,
                               goal, setup.goal_tolerance_m, self.config.thread_cell_m)
            if not keep_m:
                found = way is not None
            if way is not None:
                break
        else:
            return None, found
        for k in range(1, len(way)):
            nodes, lengths, free_line = self.roadmap.connect(way[k])
            if not free_line or not len(nodes):
                continue
            # the greedy step (16) from the way's point, as from the UGV in _entry
            score = -lengths / setup.max_speed_mps + gamma * v[nodes]
            best = int(np.argmax(score))
            if np.isfinite(score[best]) and score[best] > PESSIMISTIC / 2:
                start = np.asarray(request.ugv_xy_m, dtype=float)[None]
                return (np.vstack([start, way[1:k + 1]]), int(nodes[best])), found
        return None, found

    def _test(self, request: PlanRequest, cob: CObstacles, u_rep: np.ndarray,
              map_free: BaseGeometry | None = None, map_way_found: bool | None = None
              ) -> tuple[list[np.ndarray], TestDecision, int] | None:
        """The path of the most valuable test decision with a positive value whose viewpoint
        the UGV can reach on the map (its free space ``map_free`` and whether a way through it
        on the threading grid reaches the goal, when already known), its decision and the
        sweeps it took; None when there is none. Its leg is solved as a goal's is, with the
        test's C-target (the nodes about its viewpoint) attracting by (14) with its expected
        information as the value H."""
        config, sensor = self.config.tests, self.setup.sensor
        if config is None or sensor is None:
            return None
        config = replace(config, cspace=self.config.cspace)
        if config.cell_m != self.config.thread_cell_m:
            map_way_found = None  # sought on another grid
        candidates = [t for t in choose_tests(self.setup, request, sensor, config, map_free,
                                              map_way_found)
                      if t.value_s > 0.0]
        held = self._held_test
        if held is not None and held[0] == request.next_goal:
            # the gate under test is looked at until its tests run out (its features measured
            # as far as the UGV can), the test under way until the UGV is there
            same = [t for t in candidates if math.dist(t.gate_xy_m, held[1].gate_xy_m)
                    <= SAME_GATE_M]
            if same:
                if math.dist(request.ugv_xy_m, held[2]) > self.config.test_look_m:
                    same.insert(0, held[1])
                candidates = same + [t for t in candidates if t not in same]
        self._held_test = None
        for test in candidates:
            # its leg: the test's C-target attracting by (14), H = its information
            found = self._leg_to(request, cob, u_rep, DiskCTarget(
                test.viewpoint_xy_m, self.config.test_reach_m, test.info_nats),
                solve_inside=True)
            if found is None:
                continue
            leg, test_sweeps = found
            leg = np.vstack([leg, approach(test, leg[-1], cob, self.config.test_look_m)])
            self._held_test = (request.next_goal, test, leg[-1])
            return list(leg), test, test_sweeps
        return None

    def _warm_start(self, leg: int, phi: np.ndarray, terminal: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Where the sweeps of a leg start, and the edges the first sweep covers (None: all):
        from below every value the first time (or without ``warm_start``), else its last
        solution moved to the new Phi and edges, exact where the paths behind it are intact
        and reset where they broke (:func:`~gcs.planner.adp.warm_start`), so the sweeps only raise
        values and only where the map changed."""
        rm = self.roadmap
        if leg not in self._q or not self.config.warm_start:
            return np.full(len(rm.src), PESSIMISTIC), None
        q_old, phi_old = self._q[leg]
        return warm_start(q_old, phi - phi_old, self.config.q.gamma, rm.edge_free, terminal,
                          self._adjacency, self.config.q.tol)

    def _entry(self, xy: Sequence[float], v: np.ndarray, gamma: float) -> int | None:
        """The node the UGV joins the roadmap at: argmax over the nodes it reaches in a straight
        line of -t + gamma V (the greedy step (16) from off the roadmap)."""
        nodes, lengths, _ = self.roadmap.connect(xy)
        if not len(nodes):
            return None
        score = -lengths / self.setup.max_speed_mps + gamma * v[nodes]
        best = int(np.argmax(score))
        return int(nodes[best]) if np.isfinite(score[best]) else None


def repaired_clearance(clearance_m: np.ndarray, cob: CObstacles, change: RoadmapChange,
                       rm: Roadmap, d0_m: float) -> np.ndarray:
    """The nodes' clearance (N,) from the C-obstacles as far as the repulsion reaches (d0; inf
    beyond) brought in line with ``cob``: all of it after a full update of the roadmap, else
    only where a disk that appeared or went away is within r + d0 (a node further from every
    changed disk has the same clearance below d0 as before)."""
    if change.full:
        return cob.clearance_m(rm.pos_m, within_m=d0_m)
    if len(change.disks_m):
        nodes = rm.nodes_near(change.disks_m[:, :2], float(change.disks_m[:, 2].max()) + d0_m)
        clearance_m = clearance_m.copy()
        clearance_m[nodes] = cob.clearance_m(rm.pos_m[nodes], within_m=d0_m)
    return clearance_m


# ------------------------------------------------------------------------------------------
# potential


@dataclass(frozen=True)
class PotentialFieldConfig:
    potential: PotentialParams = PotentialParams()
    #: the gradient magnitude at and above which the UGV drives at full speed
    full_speed_gradient: float = 0.2
    #: the least speed, as a share of the top speed, while the gradient is not zero (so the
    #: UGV enters the C-target rather than creeping toward its edge, where rho -> 0)
    min_speed_share: float = 0.2


class PotentialFieldPlanner:
    """The paper's simplified potential-field UGV: a velocity down the gradient of U on the
    "last measurement only" map."""

    kind = PlannerKind.POTENTIAL
    map_policy = Policy.LAST

    def __init__(self, setup: PlannerSetup, config: PotentialFieldConfig | None = None) -> None:
        self.setup = setup
        self.config = config or PotentialFieldConfig()
        self.targets = setup.targets()

    def plan(self, request: PlanRequest) -> Plan:
        path, goal_vertices = straight_route(request.ugv_xy_m,
                                             self.setup.goals_m[request.next_goal:])
        if request.next_goal >= len(self.targets):
            return Plan(path, goal_vertices, True, (0.0, 0.0))
        grad = point_field_gradient(request.ugv_xy_m, self.targets[request.next_goal],
                                    request.map_points_m, self.setup.radius_m,
                                    self.config.potential)
        g = float(np.hypot(*grad))
        if g < 1e-12:
            return Plan(path, goal_vertices, True, (0.0, 0.0))
        # v = v_max clip(|grad U| / g_sat, v_min share, 1) (-grad U / |grad U|)
        share = min(1.0, max(g / self.config.full_speed_gradient, self.config.min_speed_share))
        speed = self.setup.max_speed_mps * share
        v = -grad / g * speed
        return Plan(path, goal_vertices, True, (float(v[0]), float(v[1])))


# ------------------------------------------------------------------------------------------
# oracle


@dataclass(frozen=True)
class OracleConfig:
    roadmap: RoadmapConfig = RoadmapConfig(resolution_m=0.1)
    #: clearance kept from the true obstacles beyond the vehicle radius
    margin_m: float = 0.05


class OraclePlanner:
    """Full knowledge of the true obstacles: the shortest collision-free path from the start
    through the goals in order, computed once; each call returns what is left of it."""

    kind = PlannerKind.ORACLE
    map_policy = None  # it knows the truth

    def __init__(self, setup: PlannerSetup, true_obstacles: Sequence[Obstacle],
                 start_xy_m: Sequence[float], config: OracleConfig | None = None) -> None:
        self.setup = setup
        self.config = config or OracleConfig()
        self.cobstacles = CObstacles.build(setup.size_m, setup.radius_m, known=true_obstacles,
                                           config=CSpaceConfig(0.0, self.config.margin_m))
        rm = Roadmap(setup.size_m, setup.radius_m, setup.goals_m, self.config.roadmap)
        rm.update(self.cobstacles)
        self.roadmap = rm
        self.path_m, self.goal_vertices = self._shortest(start_xy_m)

    @classmethod
    def for_scenario(cls, scenario: Scenario) -> "OraclePlanner":
        """The oracle of ``scenario``'s rover, from its start; raises PlanError if no path."""
        ugv = scenario.vehicle_of_kind(VehicleKind.ROVER)
        return cls(PlannerSetup.from_scenario(scenario, ugv.name), scenario.obstacles,
                   ugv.start_m)

    def _shortest(self, start_xy_m: Sequence[float]) -> tuple[np.ndarray, tuple[int, ...]]:
        rm = self.roadmap
        start = np.asarray(start_xy_m, dtype=float)
        nodes, lengths, _ = rm.connect(start)
        if not len(nodes):
            raise PlanError(f"oracle: the start ({start[0]:g}, {start[1]:g}) joins no roadmap "
                            "node")
        graph = rm.graph.copy()
        source = -1  # the start joins the graph as a node of its own
        graph.add_node(source)
        graph.add_edges_from((source, int(n), {"length": float(d)}) for n, d in zip(nodes, lengths))
        path = [start]
        goal_vertices = []
        here = source
        for number, goal in enumerate(rm.goal_nodes, start=1):
            try:
                legs = nx.shortest_path(graph, here, int(goal), weight="length")
            except nx.NetworkXNoPath:
                x, y = rm.pos_m[goal]
                raise PlanError(f"the oracle finds no collision-free path to goal {number} at "
                                f"({x:g}, {y:g})") from None
            leg = np.vstack([path[-1][None], rm.pos_m[legs[1:]]])
            leg = shortcut(leg, self.cobstacles)
            path += list(leg[1:])
            goal_vertices.append(len(path) - 1)
            here = int(goal)
        return np.array(path), tuple(goal_vertices)

    @property
    def length_m(self) -> float:
        return polyline_length_m(self.path_m)

    @property
    def time_s(self) -> float:
        """The oracle's time: its path length at the UGV's top speed (DESIGN section 7)."""
        return self.length_m / self.setup.max_speed_mps

    def plan(self, request: PlanRequest) -> Plan:
        # the rest of the path from the goal the UGV heads for, joined at its nearest point
        first = self.goal_vertices[request.next_goal - 1] if request.next_goal > 0 else 0
        if request.next_goal >= len(self.goal_vertices):
            return Plan(np.asarray(request.ugv_xy_m, dtype=float).reshape(1, 2), (), True)
        last = self.goal_vertices[request.next_goal]
        piece = self.path_m[first:last + 1]
        s = project_onto(piece, request.ugv_xy_m)
        seg = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(piece, axis=0).T))])
        ahead = int(np.searchsorted(seg, s + 1e-6))
        rest = np.vstack([np.asarray(request.ugv_xy_m, dtype=float)[None], piece[ahead:],
                          self.path_m[last + 1:]])
        # rest = [ugv, piece[ahead:], the later legs]: the next goal, piece[-1], is at
        # len(piece) - ahead, and every later vertex v of path_m moves by the same amount
        offset = len(piece) - ahead
        goal_vertices = tuple(v - last + offset for v in self.goal_vertices[request.next_goal:])
        return Plan(rest, goal_vertices, True, roadmap_nodes=self.roadmap.n_nodes,
                    roadmap_edges=self.roadmap.n_free_edges)


def map_policy_of(kind: PlannerKind | str) -> Policy | None:
    """The fused map a planner of ``kind`` plans on (None: none, it knows the truth)."""
    return {PlannerKind.ADP: AdpPlanner, PlannerKind.POTENTIAL: PotentialFieldPlanner,
            PlannerKind.ORACLE: OraclePlanner}[PlannerKind(kind)].map_policy


def make_planner(kind: PlannerKind | str, setup: PlannerSetup,
                 true_obstacles: Sequence[Obstacle] = (),
                 start_xy_m: Sequence[float] = (0.0, 0.0)) -> Planner:
    """The planner of ``kind``; the oracle also needs the truth and the UGV's start."""
    try:
        kind = PlannerKind(kind)
    except ValueError:
        raise PlanError(f"planner {kind!r}: expected one of "
                        f"{', '.join(k.value for k in PlannerKind)}") from None
    if kind is PlannerKind.ADP:
        return AdpPlanner(setup)
    if kind is PlannerKind.POTENTIAL:
        return PotentialFieldPlanner(setup)
    return OraclePlanner(setup, true_obstacles, start_xy_m)

