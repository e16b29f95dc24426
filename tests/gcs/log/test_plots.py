"""The figures' marks and legend: what is drawn is named, what a flight did not fly is not drawn."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from gcs.log.plots import draw_route, draw_stall, draw_targets


def _labels(ax) -> list[str]:
    return ax.get_legend_handles_labels()[1]


def test_a_flight_over_waypoints_draws_them_numbered_and_not_the_scenarios_goals(paper):
    fig, ax = plt.subplots()
    try:
        draw_route(ax, paper, {"ugv": np.array([[0.5, 0.5], [1.0, 2.0]])},
                   [(1.0, 2.0), (2.2, 4.5)])
        assert _labels(ax) == ["waypoints, numbered in order", "ugv's path"]
        assert [t.get_text() for t in ax.texts] == ["1", "2"]
    finally:
        plt.close(fig)
    fig, ax = plt.subplots()
    try:
        draw_route(ax, paper, {})                       # no waypoints: the goals
        assert _labels(ax) == ["goals, numbered in order"]
        assert len(ax.texts) == len(paper.goals)
    finally:
        plt.close(fig)


def test_targets_tracks_ellipses_and_a_stall_each_have_a_mark_and_a_name():
    fig, ax = plt.subplots()
    try:
        outline = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        draw_targets(ax, [np.array([[1.0, 1.0], [2.0, 1.0]])],
                     {7: np.array([[1.1, 1.0]])}, {7: outline}, numbers=[3])
        draw_stall(ax, (4.0, 4.0))
        assert _labels(ax) == ["targets' true paths (o: start, Tn: target n)",
                               "fused target tracks (#n: track n)",
                               "a track's 2-sigma ellipse", "stalled here (the mission ended)"]
        assert {t.get_text() for t in ax.texts} == {"T3", "#7"}
    finally:
        plt.close(fig)
