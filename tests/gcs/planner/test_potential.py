"""The potentials (13)-(14) and the properties the paper states for (14)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planner.cspace import DiskCTarget
from gcs.planner.potential import (PotentialParams, attractive, attractive_slope, point_field_gradient,
                           repulsive, repulsive_slope)

P = PotentialParams()
RHO = np.linspace(0.0, 30.0, 601)


def test_i_attractive_increases_with_the_distance_to_the_c_target():
    u = attractive(RHO, 1.0, P)
    assert np.all(np.diff(u) > 0)
    assert np.all(attractive_slope(RHO[1:], 1.0, P) > 0)


def test_ii_all_targets_generate_the_same_potential_far_away():
    far = np.array([200.0])
    values = [float(attractive(far, h, P)[0]) for h in (0.2, 1.0, 5.0)]
    assert values == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    # ... while near they differ
    assert len({round(float(attractive(np.array([1.0]), h, P)[0]), 6) for h in (0.2, 1.0, 5.0)}) == 3


@pytest.mark.parametrize("rho", [0.5, 2.0, 5.0, 10.0])
def test_iii_higher_information_value_lower_potential_and_steeper_gradient(rho):
    low, high = 0.5, 2.0
    r = np.array([rho])
    assert attractive(r, high, P)[0] < attractive(r, low, P)[0]
    assert attractive_slope(r, high, P)[0] > attractive_slope(r, low, P)[0]


def test_slope_matches_the_potential():
    h = 1e-6
    for rho in (0.3, 3.0, 8.0):
        numeric = (attractive(np.array([rho + h]), 1.5, P) -
                   attractive(np.array([rho - h]), 1.5, P)) / (2 * h)
        assert attractive_slope(np.array([rho]), 1.5, P)[0] == pytest.approx(numeric[0], rel=1e-5)
        d = rho / 20.0 + 0.12
        numeric = (repulsive(np.array([d + h]), P) - repulsive(np.array([d - h]), P)) / (2 * h)
        assert repulsive_slope(np.array([d]), P)[0] == pytest.approx(numeric[0], rel=1e-4)


def test_repulsion_falls_to_zero_at_the_influence_distance():
    d = np.array([0.15, 0.3, P.d0_m - 1e-9, P.d0_m, 2.0])
    u = repulsive(d, P)
    assert u[0] > u[1] > u[2] >= 0.0
    assert u[3] == 0.0 and u[4] == 0.0


def test_field_gradient_points_toward_the_goal_and_away_from_a_point():
    goal = DiskCTarget((5.0, 0.0), 0.2)
    g = point_field_gradient((0.0, 0.0), goal, np.empty((0, 2)), 0.15, P)
    assert g[0] < 0 and abs(g[1]) < 1e-9  # descending it moves east, toward the goal
    # a measured point just north repels: the descent gains a southward part
    g2 = point_field_gradient((0.0, 0.0), goal, np.array([[0.0, 0.4]]), 0.15, P)
    assert g2[1] > 0
    # inside the C-target the attraction is spent
    assert np.allclose(point_field_gradient((5.0, 0.1), goal, np.empty((0, 2)), 0.15, P), 0.0)


def test_field_value_sums_attraction_and_repulsion():
    from gcs.planner.cspace import CObstacles
    from gcs.planner.potential import field_value

    goal = DiskCTarget((5.0, 5.0), 0.2)
    cob = CObstacles.build((10.0, 10.0), 0.15, np.array([[2.0, 5.0]]), np.eye(2)[None] * 1e-4)
    u = field_value(np.array([[5.0, 5.0], [8.0, 5.0], [2.5, 5.0], [2.0, 8.0]]), [goal], cob, P)
    assert u[0] < u[1]  # lowest at the goal
    assert u[2] > float(attractive(np.array([2.3]), 1.0, P)[0])  # repelled near the obstacle
    assert u[3] == pytest.approx(float(attractive(np.array([np.hypot(3.0, 3.0) - 0.2]), 1.0,
                                                  P)[0]))  # out of the obstacle's reach
