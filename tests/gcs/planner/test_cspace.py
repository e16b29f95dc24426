"""C-obstacles (inflation by radius, margin and k sigma) and C-targets."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from gcs.planner.cspace import CObstacles, CSpaceConfig, DiskCTarget
from vehicles.scenario import CircleObstacle, RectangleObstacle

ARENA = (10.0, 10.0)


def _one_feature(sigma):
    return CObstacles.build(ARENA, 0.15, np.array([[5.0, 5.0]]),
                            np.eye(2)[None] * sigma ** 2, config=CSpaceConfig(3.0, 0.05))


def test_inflation_grows_with_sigma():
    radii = [float(_one_feature(s).radii_m[0]) for s in (0.005, 0.02, 0.05, 0.15)]
    assert radii == pytest.approx([0.15 + 0.05 + 3 * s for s in (0.005, 0.02, 0.05, 0.15)])
    # a point the UGV-accurate estimate lets through, the UAV-coarse one does not
    probe = np.array([[5.0, 5.0 + 0.28]])
    assert _one_feature(0.02).points_free(probe)[0]
    assert not _one_feature(0.05).points_free(probe)[0]


def test_segments_against_disks_polygons_and_the_fence():
    cob = CObstacles.build(ARENA, 0.15, np.array([[5.0, 5.0]]), np.eye(2)[None] * 1e-4,
                           known=(RectangleObstacle((2.0, 2.0), (1.0, 1.0), 0.0),),
                           config=CSpaceConfig(3.0, 0.05))
    a = np.array([[4.0, 5.0], [4.0, 5.5], [1.0, 1.0], [1.0, 0.2], [0.05, 5.0], [3.0, 3.0]])
    b = np.array([[6.0, 5.0], [6.0, 5.5], [3.0, 3.0], [3.0, 0.2], [0.05, 6.0], [3.0, 3.0]])
    assert cob.segments_free(a, b).tolist() == [False, True, False, True, False, True]
    assert cob.points_free(np.array([[2.0, 2.0], [2.0, 2.75], [5.0, 5.1]])).tolist() == \
        [False, True, False]


def test_segment_check_agrees_with_shapely(paper):
    rng = np.random.default_rng(3)
    cob = CObstacles.build(ARENA, 0.15, known=paper.obstacles, config=CSpaceConfig(3.0, 0.05))
    shapes = [Point(o.center_m).buffer(o.radius_m + 0.2, 64) if isinstance(o, CircleObstacle)
              else o.polygon().buffer(0.2, 64) for o in paper.obstacles]
    a = rng.uniform(0.5, 9.5, (400, 2))
    b = a + rng.normal(0, 0.5, (400, 2))
    b = np.clip(b, 0.5, 9.5)
    free = cob.segments_free(a, b)
    for i in range(len(a)):
        line = LineString([a[i], b[i]]) if not np.allclose(a[i], b[i]) else Point(a[i])
        truth = not any(line.intersects(s) for s in shapes)
        assert free[i] == truth or min(line.distance(s) for s in shapes) < 1e-2, i


def test_clearance_is_signed():
    cob = _one_feature(0.0)
    d = cob.clearance_m(np.array([[5.0, 6.0], [5.0, 5.1]]))
    assert d[0] == pytest.approx(1.0 - 0.15 - 0.05)
    assert d[1] < 0


def test_disk_c_target():
    t = DiskCTarget((2.0, 3.0), 0.2)
    p = np.array([[2.0, 3.1], [2.0, 4.0], [5.0, 7.0]])
    assert t.contains(p).tolist() == [True, False, False]
    assert t.distance_m(p) == pytest.approx([0.0, 0.8, 4.8])


def test_clearance_within_a_distance_is_exact_below_it_and_inf_beyond():
    rng = np.random.default_rng(5)
    pts = rng.uniform(1.0, 9.0, (40, 2))
    cov = np.eye(2)[None] * (rng.uniform(0.01, 0.15, 40) ** 2)[:, None, None]
    cob = CObstacles.build(ARENA, 0.15, pts, cov,
                           known=(RectangleObstacle((2.0, 7.0), (1.0, 0.5), 0.3),))
    probe = rng.uniform(0.5, 9.5, (500, 2))
    # the exact distance: every disk, and the polygon's boundary (negative inside)
    d_disk = np.min(np.hypot(*(probe[:, None] - cob.centres_m[None]).transpose(2, 0, 1))
                    - cob.radii_m, axis=1)
    d_poly = np.array([cob.polygons[0].boundary.distance(Point(p)) *
                       (-1.0 if cob.polygons[0].contains(Point(p)) else 1.0) for p in probe])
    exact = np.minimum(d_disk, d_poly)
    near = cob.clearance_m(probe, within_m=0.6)
    below = exact < 0.6
    assert 50 < below.sum() < len(probe)
    assert near[below] == pytest.approx(exact[below], abs=1e-9)
    assert np.all(near[~below] == np.inf)


def _tree_segments_free(cob, a, b):
    """The disks' part of segments_free by the tree search and the vectorised projection (the
    reference the compiled check must agree with, segment for segment)."""
    from scipy.spatial import cKDTree

    from gcs.planner.cspace import segment_projection
    free = cob.in_arena(a) & cob.in_arena(b)
    for i in range(len(a)):
        near = cKDTree(cob.centres_m).query_ball_point(0.5 * (a[i] + b[i]),
                                                       0.5 * np.hypot(*(b[i] - a[i])) +
                                                       cob.max_radius_m)
        if near:
            _, d = segment_projection(cob.centres_m[near], np.repeat(a[i][None], len(near), 0),
                                      np.repeat(b[i][None], len(near), 0))
            free[i] &= not np.any(d < cob.radii_m[near])
    return free


def test_compiled_segment_check_agrees_with_the_tree_search():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0.5, 9.5, (150, 2))
    cov = np.eye(2)[None] * rng.uniform(0.01, 0.15, 150)[:, None, None] ** 2
    cob = CObstacles.build(ARENA, 0.15, pts, cov)
    a = rng.uniform(0.0, 10.0, (400, 2))
    b = a + rng.normal(0.0, 0.6, (400, 2))
    b[:20] = a[:20]  # points as well as segments
    free = cob.segments_free(a, b)
    np.testing.assert_array_equal(free, _tree_segments_free(cob, a, b))
    assert free.any() and not free.all()


def test_compiled_clearance_is_the_tree_search_distance_bit_for_bit():
    rng = np.random.default_rng(4)
    pts = rng.uniform(0.5, 9.5, (120, 2))
    cov = np.eye(2)[None] * rng.uniform(0.01, 0.15, 120)[:, None, None] ** 2
    cob = CObstacles.build(ARENA, 0.15, pts, cov)
    q = rng.uniform(0.0, 10.0, (500, 2))
    got = cob.clearance_m(q, within_m=0.6)
    i, j, dist = cob.disks_near(q, 0.6 + cob.max_radius_m)
    want = np.full(len(q), np.inf)
    np.minimum.at(want, i, dist - cob.radii_m[j])
    want = np.where(want < 0.6, want, np.inf)
    np.testing.assert_array_equal(got, want)
    assert np.isfinite(got).any() and np.isinf(got).any()
