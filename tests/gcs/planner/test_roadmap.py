"""The roadmap: edges only in C-free, repaired incrementally, and the same as a fresh build."""

from __future__ import annotations

import numpy as np
from shapely.geometry import LineString, Point

from gcs.planner.cspace import CObstacles
from gcs.planner.roadmap import Roadmap, RoadmapConfig, point_along, project_onto, shortcut

ARENA = (6.0, 6.0)


def _features(rng, n=60):
    """Boundary points of a wall, with UAV-like and UGV-like covariances."""
    x = np.linspace(1.0, 5.0, n)
    pts = np.column_stack([x, 3.0 + rng.normal(0, 0.01, n)])
    sigma = np.where(x < 3.0, 0.05, 0.01)
    return pts, np.eye(2)[None] * (sigma ** 2)[:, None, None]


def test_edges_never_cross_an_inflated_obstacle():
    rng = np.random.default_rng(0)
    pts, cov = _features(rng)
    cob = CObstacles.build(ARENA, 0.15, pts, cov)
    rm = Roadmap(ARENA, 0.15, [(1.0, 1.0)], RoadmapConfig(0.25))
    rm.update(cob)
    disks = [Point(p).buffer(r, 64) for p, r in zip(cob.centres_m, cob.radii_m)]
    free = np.flatnonzero(rm.edge_free)
    assert len(free) > 100
    for e in free:
        seg = LineString([rm.pos_m[rm.src[e]], rm.pos_m[rm.dst[e]]])
        assert not any(seg.intersects(d) for d in disks if d.distance(seg) < 1e-9), e
    # ... and the graph holds exactly those edges
    assert rm.graph.number_of_edges() == len(free)
    u, v = int(rm.src[free[0]]), int(rm.dst[free[0]])
    assert rm.graph.has_edge(u, v) and rm.graph.edges[u, v]["length"] > 0


def test_incremental_repair_equals_a_fresh_build():
    rng = np.random.default_rng(1)
    pts, cov = _features(rng)
    rm = Roadmap(ARENA, 0.15, [(1.0, 1.0)], RoadmapConfig(0.25))
    rm.update(CObstacles.build(ARENA, 0.15, pts[:20], cov[:20]))
    first_graph = rm.graph  # read once, so the next changes are applied in place
    change = rm.update(CObstacles.build(ARENA, 0.15, pts, cov))
    assert not change.full and 0 < change.checked < len(rm.src)
    assert change.removed > 0
    fresh = Roadmap(ARENA, 0.15, [(1.0, 1.0)], RoadmapConfig(0.25))
    fresh.update(CObstacles.build(ARENA, 0.15, pts, cov))
    assert np.array_equal(rm.edge_free, fresh.edge_free)
    assert set(rm.graph.edges) == set(fresh.graph.edges)
    assert rm.graph is first_graph  # repaired, not rebuilt
    # the edges the longer wall took away come back when its features go away again
    short = Roadmap(ARENA, 0.15, [(1.0, 1.0)], RoadmapConfig(0.25))
    short.update(CObstacles.build(ARENA, 0.15, pts[:20], cov[:20]))
    change = rm.update(CObstacles.build(ARENA, 0.15, pts[:20], cov[:20]))
    assert change.added > 0
    assert np.array_equal(rm.edge_free, short.edge_free)
    assert set(rm.graph.edges) == set(short.graph.edges)


def test_a_wall_the_ugv_has_measured_opens_a_corridor():
    # two wall pieces 0.7 m apart: coarse (UAV) estimates close the gap, accurate ones do not
    left = np.column_stack([np.linspace(0.5, 2.65, 30), np.full(30, 3.0)])
    right = np.column_stack([np.linspace(3.35, 5.5, 30), np.full(30, 3.0)])
    pts = np.vstack([left, right])
    gate = (np.array([[3.0, 2.0]]), np.array([[3.0, 4.0]]))
    for sigma, open_ in ((0.07, False), (0.01, True)):
        cob = CObstacles.build(ARENA, 0.15, pts, np.eye(2)[None].repeat(len(pts), 0) * sigma ** 2)
        assert bool(cob.segments_free(*gate)[0]) is open_, sigma


def test_shortcut_and_polyline_helpers():
    cob = CObstacles.build(ARENA, 0.15, np.array([[3.0, 3.0]]), np.eye(2)[None] * 1e-4)
    zigzag = np.array([[1.0, 1.0], [1.5, 1.2], [2.0, 1.0], [2.5, 1.2], [3.0, 1.0]])
    assert shortcut(zigzag, cob).tolist() == [[1.0, 1.0], [3.0, 1.0]]
    around = np.array([[2.0, 3.0], [3.0, 3.6], [4.0, 3.0]])
    assert len(shortcut(around, cob)) == 3  # the straight line would cross the disk
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    assert point_along(path, 3.0).tolist() == [2.0, 1.0]
    assert point_along(path, 10.0).tolist() == [2.0, 2.0]
    assert project_onto(path, (2.5, 1.5)) == 3.5


def test_repairs_through_disks_that_shrink_move_and_go_stay_equal_to_fresh_builds():
    rng = np.random.default_rng(2)
    pts, cov = _features(rng)
    rm = Roadmap(ARENA, 0.15, [(1.0, 1.0)], RoadmapConfig(0.25))
    rm.update(CObstacles.build(ARENA, 0.15, pts, cov))
    for step in range(6):
        # the estimates settle (sigma falls), some move a little, some are dropped
        cov = cov * rng.uniform(0.5, 1.0, len(cov))[:, None, None]
        pts = pts + rng.normal(0.0, 0.005, pts.shape) * (rng.random(len(pts)) < 0.3)[:, None]
        keep = rng.random(len(pts)) > 0.05
        pts, cov = pts[keep], cov[keep]
        before = rm.cobstacles
        cob = CObstacles.build(ARENA, 0.15, pts, cov)
        change = rm.update(cob)
        fresh = Roadmap(ARENA, 0.15, [(1.0, 1.0)], RoadmapConfig(0.25))
        fresh.update(cob)
        assert np.array_equal(rm.edge_free, fresh.edge_free), step
        assert change.checked < len(rm.src)
        # the change names the disks that appeared and those that went away
        appeared = {tuple(d) for d in cob.disks_m(cob.disks_not_in(before))}
        gone = {tuple(d) for d in before.disks_m(before.disks_not_in(cob))}
        assert {tuple(d) for d in change.disks_m} == appeared | gone
        assert appeared and gone


def test_bucket_search_finds_what_a_tree_finds():
    from scipy.spatial import cKDTree
    rm = Roadmap(ARENA, 0.15, [(1.0, 1.0), (5.0, 5.0)], RoadmapConfig(resolution_m=0.2))
    rng = np.random.default_rng(5)
    centres = rng.uniform(-0.5, 6.5, (40, 2))
    for reach in (0.0, 0.13, 0.5, 1.7):
        want = np.unique(np.concatenate(
            [np.array(ix, dtype=np.intp) for ix in
             cKDTree(rm.pos_m).query_ball_point(centres, reach)] + [np.empty(0, np.intp)]))
        np.testing.assert_array_equal(rm.nodes_near(centres, reach), want)
    assert len(rm.nodes_near(np.empty((0, 2)), 1.0)) == 0
