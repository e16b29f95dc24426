"""The fused obstacle map: Kalman values, gating, the "last measurement only" policy, and
independence from duplicates and from the order of the scans."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from fusion.mapping.obstacle_map import ObstacleMap
from fusion.mapping.config import MapConfig
from fusion.mapping.grouping import _two_boundaries
from fusion.mapping.policy import Policy
from vehicles.sensors import Scan


def scan(vehicle, seq, points, sigma, stamp=None):
    return Scan(vehicle, "s", seq, float(seq if stamp is None else stamp), (0, 0, 0, 0), sigma,
                np.asarray(points, dtype=float).reshape(-1, 2))


def test_one_feature_matches_sequential_filterpy_updates():
    zs = [(1.00, 2.00, 0.15), (1.10, 1.95, 0.15), (1.02, 2.03, 0.05), (0.98, 2.01, 0.05)]
    m = ObstacleMap(Policy.KALMAN, MapConfig(cell_m=1.0, feature_spacing_m=1.0))
    for i, (x, y, s) in enumerate(zs):
        m.apply(scan("uav" if s > 0.1 else "ugv", i, [(x, y)], s))
    (f,) = m.features()
    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.F, kf.H, kf.Q = np.eye(2), np.eye(2), np.zeros((2, 2))
    kf.x = np.array([[zs[0][0]], [zs[0][1]]])
    kf.P = np.eye(2) * zs[0][2] ** 2
    for x, y, s in zs[1:]:
        kf.update(np.array([x, y]), R=np.eye(2) * s ** 2)
    assert f.position_m == pytest.approx(kf.x.ravel())
    assert f.kalman_covariance_m2 == pytest.approx(kf.P)
    # by hand: P_K = (2/0.15^2 + 2/0.05^2)^-1 I, x = P_K sum z_i / sigma_i^2
    info = 2 / 0.15 ** 2 + 2 / 0.05 ** 2
    x = sum(np.array([a, b]) / s ** 2 for a, b, s in zs) / info
    assert f.position_m == pytest.approx(x)
    assert f.kalman_covariance_m2 == pytest.approx(np.eye(2) / info)
    # (K3): P = P_K + (b sigma_s)^2 I, sigma_s the points' sigma weighted by 1/sigma^2,
    # sum 1/sigma / sum 1/sigma^2, with each cell's sum 1/sigma bounded by sqrt(n sum 1/sigma^2):
    # cell (1, 2) holds the first UAV point and the first UGV one, (1, 1) the second UAV
    # point, (0, 2) the second UGV point
    mixed = math.sqrt(2 * (1 / 0.15 ** 2 + 1 / 0.05 ** 2))
    sigma_s = (mixed + 1 / 0.15 + 1 / 0.05) / info
    exact = (2 / 0.15 + 2 / 0.05) / info
    assert 0.05 < exact <= sigma_s < 0.15
    b = MapConfig().bias_fraction
    assert f.covariance_m2 == pytest.approx(np.eye(2) * (1 / info + (b * sigma_s) ** 2))
    assert f.count == 4 and f.sources == ("uav", "ugv")


def test_bias_allowance_scales_with_the_best_sensor_and_not_with_the_count():
    """(K3): the allowance (b sigma_s)^2 stays when measurements pile up (the Kalman part
    falls as 1/n), and is the UGV's where the UGV measured, the UAV's where only it did."""
    b = MapConfig().bias_fraction
    for sigma, vehicle in ((0.15, "uav"), (0.05, "ugv")):
        for n in (3, 30):
            m = ObstacleMap(Policy.KALMAN, MapConfig(cell_m=1.0, feature_spacing_m=1.0,
                                                     max_sigma_m=1.0))
            m.apply(scan(vehicle, 1, [(1.0, 1.0)] * n, sigma))
            (f,) = m.features()
            assert f.bias_var_m2 == pytest.approx((b * sigma) ** 2)
            assert f.kalman_covariance_m2 == pytest.approx(np.eye(2) * sigma ** 2 / n)
    last = ObstacleMap(Policy.LAST, MapConfig(min_count=1, max_sigma_m=1.0))
    last.apply(scan("uav", 1, [(1.0, 1.0)], 0.15))
    assert last.features()[0].bias_var_m2 == 0.0  # the paper's rule is kept as it ran


def test_gating_starts_a_new_feature_far_away():
    m = ObstacleMap(config=MapConfig(min_count=1))
    m.apply(scan("ugv", 1, [(1.0, 1.0)] * 3, 0.05))
    m.apply(scan("ugv", 2, [(1.0, 1.0 + 3.5 * 0.05)], 0.05))  # beyond the 99 % gate
    m.apply(scan("ugv", 3, [(1.0, 1.0 + 1.0 * 0.05)], 0.05))  # inside it
    counts = sorted(f.count for f in m.features())
    assert counts == [1, 4]
    tentative = ObstacleMap()  # by default a feature needs 3 measurements to be published
    for sc in (scan("ugv", 1, [(1.0, 1.0)] * 3, 0.05), scan("ugv", 2, [(1.0, 1.175)], 0.05)):
        tentative.apply(sc)
    assert [f.count for f in tentative.features()] == [3]


def test_duplicates_are_applied_once():
    m = ObstacleMap()
    s = scan("uav", 7, [(2.0, 2.0), (2.1, 2.0)], 0.15)
    assert m.apply(s) and not m.apply(s)
    assert m.points_applied == 2 and m.scans_applied == 1


def test_any_order_of_a_set_of_scans_gives_the_same_map():
    rng = np.random.default_rng(5)
    truth = np.column_stack([np.linspace(1, 3, 40), np.full(40, 2.0)])
    scans = [scan("uav", i, truth + rng.normal(0, 0.15, truth.shape), 0.15) for i in range(3)]
    scans += [scan("ugv", i, truth[10:20] + rng.normal(0, 0.05, (10, 2)), 0.05) for i in range(2)]
    maps = []
    for order in itertools.islice(itertools.permutations(scans), 0, 120, 17):
        m = ObstacleMap()
        for s in order + order[:2]:  # with duplicates too
            m.apply(s)
        maps.append(m.points())
    for pts, cov in maps[1:]:
        assert pts == pytest.approx(maps[0][0], abs=1e-12)
        assert cov == pytest.approx(maps[0][1], abs=1e-15)


def test_the_map_does_not_depend_on_when_it_was_read():
    # read after every scan (reusing what earlier reads computed) or once at the end
    rng = np.random.default_rng(9)
    wall = np.column_stack([np.linspace(1, 3, 40), np.full(40, 2.0)])
    post = np.column_stack([np.full(20, 6.0), np.linspace(5, 6, 20)])
    scans = [scan("uav", i, wall + rng.normal(0, 0.15, wall.shape), 0.15) for i in range(4)]
    scans += [scan("ugv", i, post + rng.normal(0, 0.05, post.shape), 0.05) for i in range(3)]
    often, once = ObstacleMap(), ObstacleMap()
    for s in scans:
        often.apply(s)
        often.points()
        once.apply(s)
    assert len(often.points()[0]) > 10
    assert often.points()[0] == pytest.approx(once.points()[0], abs=1e-12)
    assert often.points()[1] == pytest.approx(once.points()[1], abs=1e-15)


def test_last_policy_prefers_the_accurate_sensor_then_the_latest():
    m = ObstacleMap(Policy.LAST, MapConfig(cell_m=1.0, feature_spacing_m=1.0))
    m.apply(scan("uav", 1, [(1.2, 1.2)], 0.15, stamp=1.0))
    m.apply(scan("ugv", 1, [(1.1, 1.1)], 0.05, stamp=2.0))
    m.apply(scan("uav", 2, [(1.3, 1.3)], 0.15, stamp=3.0))   # later, but coarser: ignored
    m.apply(scan("ugv", 2, [(1.05, 1.05)], 0.05, stamp=4.0))  # later and as accurate: wins
    (f,) = m.features()
    assert f.position_m == pytest.approx((1.05, 1.05))
    assert f.covariance_m2 == pytest.approx(np.eye(2) * 0.05 ** 2)


def test_queries():
    m = ObstacleMap()
    m.apply(scan("ugv", 1, [(2.0, 2.0)] * 4, 0.05))
    assert m.nearest_distance_m(2.0, 3.0) == pytest.approx(1.0)
    blob = m.inflated(0.15, k_sigma=2.0)
    # sigma_f of (K3): the Kalman sigma 0.05 / sqrt(4) with the bias allowance b 0.05
    sigma = math.hypot(0.05 / 2, MapConfig().bias_fraction * 0.05)
    assert blob.contains(__import__("shapely").geometry.Point(2.0, 2.0 + 0.15 + 2 * sigma - 0.01))
    assert not blob.contains(__import__("shapely").geometry.Point(2.0, 2.0 + 0.15 + 2 * sigma + 0.01))
    assert ObstacleMap().nearest_distance_m(0, 0) == float("inf")


def test_two_overlapping_boundaries_are_shared_without_cutting_their_noise_bands():
    # the two faces of a 0.4 m wall seen by the UAV (sigma 0.15 m): their noise bands overlap,
    # and cutting them at the midline would pull each estimate outward by about 1.5 cm
    rng = np.random.default_rng(0)
    sigma = 0.15
    a = np.concatenate([rng.normal(0.0, sigma, 4000), rng.normal(0.4, sigma, 4000)])
    info = np.full(len(a), 1.0 / sigma ** 2)
    resp = _two_boundaries(a, info, np.ones(len(a)), np.full(len(a), sigma ** 2))
    assert resp.shape == (len(a), 2)
    assert np.allclose(resp.sum(axis=1), 1.0)
    means = (resp * a[:, None]).sum(axis=0) / resp.sum(axis=0)
    assert means == pytest.approx([0.0, 0.4], abs=0.007)
    assert resp.sum(axis=0) == pytest.approx([4000, 4000], rel=0.05)


def test_two_boundaries_need_cells_on_both_sides():
    assert _two_boundaries(np.zeros(5), np.ones(5), np.ones(5), np.ones(5)) is None


# -- free space seen by the UGV ------------------------------------------------------------

def _look(seq, pose=(1.0, 2.0, 0.0, 0.0), points=()):
    """A UGV forward scan from ``pose`` (facing +x) that measured ``points``."""
    return Scan("ugv", "forward_range", seq, float(seq), pose, 0.05,
                np.asarray(points, dtype=float).reshape(-1, 2), (0.75, math.radians(45.0)))


def _uav_noise(seq, where=(1.45, 2.0)):
    return scan("uav", seq, [where] * 3, 0.15)


def test_uav_points_where_the_ugv_saw_free_ground_are_cleared_and_a_ugv_point_keeps_them():
    m = ObstacleMap(Policy.KALMAN, MapConfig(min_count=1, max_sigma_m=1.0))
    m.apply(_uav_noise(1))
    assert len(m.features()) == 1
    for seq in (1, 2):
        m.apply(_look(seq))
    assert len(m.features()) == 1  # two looks are not yet enough
    m.apply(_look(3))
    assert m.features() == []  # three: the UAV's point was noise
    m.apply(_uav_noise(2))
    assert m.features() == []  # more of it lands on ground seen free
    m.apply(scan("ugv", 9, [(1.45, 2.0)], 0.05))  # the UGV itself measures a point there
    assert len(m.features()) == 1
    # the paper's rule keeps every cell
    last = ObstacleMap(Policy.LAST, MapConfig(min_count=1, max_sigma_m=1.0))
    for s in (_uav_noise(1), _look(1), _look(2), _look(3)):
        last.apply(s)
    assert len(last.features()) == 1


def test_a_boundary_the_ugv_measures_is_not_cleared_by_its_own_looks():
    wall = [(1.5, y) for y in np.arange(1.8, 2.21, 0.02)]
    m = ObstacleMap(Policy.KALMAN, MapConfig(min_count=1, max_sigma_m=1.0))
    m.apply(scan("uav", 1, wall, 0.15))
    for seq in range(1, 6):
        m.apply(_look(seq, points=wall))
    xs = np.array([f.position_m[0] for f in m.features()])
    assert len(xs) and np.all(np.abs(xs - 1.5) < 0.1)


@pytest.mark.parametrize("order", list(itertools.permutations(range(4))))
def test_looks_and_points_in_any_order_give_the_same_map(order):
    scans = [_uav_noise(1), _look(1), _look(2), _look(3)]
    m = ObstacleMap(Policy.KALMAN, MapConfig(min_count=1, max_sigma_m=1.0))
    for i in order:
        m.apply(scans[i])
    assert m.features() == []


def test_a_wall_only_the_uav_measured_stays_on_the_map_when_the_ugv_measures_another():
    # each noise band seeds its features against its own neighbourhood: the UGV's points, nine
    # times the information of the UAV's, measured elsewhere do not leave the UAV's wall unseeded
    rng = np.random.default_rng(4)
    y = np.arange(0.0, 3.0, 0.05)
    uav_wall = np.column_stack([np.full(len(y), 2.0), y + 2.0])
    ugv_wall = np.column_stack([np.full(len(y), 8.0), y + 2.0])
    m = ObstacleMap(Policy.KALMAN)
    seq = 0
    for _ in range(12):
        m.apply(scan("uav", seq, uav_wall + rng.normal(0.0, 0.15, uav_wall.shape), 0.15))
        seq += 1
    near_uav = lambda: [f for f in m.features() if abs(f.position_m[0] - 2.0) < 0.5]  # noqa: E731
    alone = len(near_uav())
    assert alone >= 10  # the 3 m wall, a feature every 0.1 m or so
    for _ in range(12):
        m.apply(scan("ugv", seq, ugv_wall + rng.normal(0.0, 0.05, ugv_wall.shape), 0.05))
        seq += 1
    assert any(abs(f.position_m[0] - 8.0) < 0.2 for f in m.features())
    assert len(near_uav()) == alone
