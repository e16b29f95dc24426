"""gcs.log.reports.check_track on hand-made report tracks."""

from __future__ import annotations

import numpy as np

from gcs.log.reports import check_track


def _reports(points) -> np.ndarray:
    """(t_s, x_m, y_m, speed) rows at 4 Hz along ``points``."""
    return np.array([(0.25 * k, x, y, 0.25) for k, (x, y) in enumerate(points)], dtype=float)


def test_goals_count_within_the_tolerance_and_the_margin_in_order(paper):
    g1, g2 = (g.position_m for g in paper.goals[:2])
    # straight through goal 1, then past goal 2 at 0.21 m (the tolerance is 0.2)
    track = _reports([(0.5, 0.5), g1, (g2[0], g2[1] - 0.21), (g2[0] + 0.5, g2[1] - 0.21)])
    strict = check_track(track, paper, "ugv", goals_m=[g1, g2])
    assert strict.goal_distances_m[0] == 0.0
    assert 0.2 < strict.goal_distances_m[1] <= 0.21 and not strict.goals_in_order
    assert check_track(track, paper, "ugv", goals_m=[g1, g2], margin_m=0.05).goals_in_order
