"""Polyline queries on plain floats give exactly what the vectorised formulas give."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner.cspace import segment_projection
from gcs.planner.roadmap import Polyline, point_along, project_onto


def _point_along_vectorised(path_m: np.ndarray, s_m: float) -> np.ndarray:
    p = np.asarray(path_m, dtype=float).reshape(-1, 2)
    if len(p) == 1:
        return p[0].copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = min(max(s_m, 0.0), float(cum[-1]))
    i = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
    t = 0.0 if seg[i] == 0 else (s - cum[i]) / seg[i]
    return p[i] + t * (p[i + 1] - p[i])


def _project_vectorised(path_m: np.ndarray, point_m) -> float:
    p = np.asarray(path_m, dtype=float).reshape(-1, 2)
    if len(p) == 1:
        return 0.0
    q = np.repeat(np.asarray(point_m, dtype=float).reshape(1, 2), len(p) - 1, axis=0)
    t, d = segment_projection(q, p[:-1], p[1:])
    i = int(np.argmin(d))
    seg = np.hypot(*np.diff(p, axis=0).T)
    return float(np.sum(seg[:i]) + t[i] * seg[i])


def _paths(rng: np.random.Generator):
    """Random paths, and the roadmap's kind: grid points, repeated vertices, doubling back."""
    for trial in range(600):
        k = int(rng.integers(1, 30))
        path = rng.uniform(0.0, 10.0, (k, 2))
        if trial % 3 == 0:
            path = np.round(path * 5.0) / 5.0
        if trial % 4 == 0 and k > 2:
            path[1] = path[0]
        if trial % 5 == 0 and k > 3:
            path[3] = path[1]
        yield path


def _points(rng: np.random.Generator, path: np.ndarray):
    for _ in range(8):
        yield rng.uniform(-2.0, 12.0, 2)
    for v in path[rng.integers(len(path), size=4)]:
        yield v  # on a vertex: the segments either side tie
        yield v + rng.normal(0.0, 1e-9, 2)
    if len(path) > 1:
        mid = 0.5 * (path[0] + path[1])
        yield mid
        yield mid + np.array([path[1, 1] - path[0, 1], path[0, 0] - path[1, 0]])


def test_projection_is_bit_for_bit_the_vectorised_formula():
    rng = np.random.default_rng(7)
    for path in _paths(rng):
        line = Polyline(path)
        for q in _points(rng, path):
            want = _project_vectorised(path, q)
            assert line.project((float(q[0]), float(q[1]))) == want
            assert project_onto(path, q) == want


def test_point_at_is_bit_for_bit_the_vectorised_formula():
    rng = np.random.default_rng(8)
    for path in _paths(rng):
        line = Polyline(path)
        total = float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        for s in [*rng.uniform(-1.0, total + 1.0, 8), 0.0, total, *cum]:
            want = _point_along_vectorised(path, float(s))
            assert np.array_equal(np.array(line.point_at(float(s))), want)
            assert np.array_equal(point_along(path, float(s)), want)


def test_a_near_tie_between_segments_is_settled_as_argmin_settles_it():
    # a point beyond a corner is as near the end of one segment as the start of the next
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    line = Polyline(path)
    for q in ((1.5, -0.5), (1.0, 0.0), (2.0, -1e-12)):
        assert line.project(q) == _project_vectorised(path, q)
    # equidistant from two legs of a path that doubles back: the first one wins
    back = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert Polyline(back).project((1.0, 0.5)) == _project_vectorised(back, (1.0, 0.5)) == 1.0


def test_single_vertex_and_degenerate_paths():
    one = Polyline(np.array([[2.0, 3.0]]))
    assert one.project((5.0, 5.0)) == 0.0
    assert one.point_at(4.0) == (2.0, 3.0)
    still = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    assert Polyline(still).project((0.0, 0.0)) == _project_vectorised(still, (0.0, 0.0))
    assert Polyline(still).point_at(1.0) == (1.0, 1.0)
    assert math.isnan(Polyline(np.array([[0.0, 0.0], [1.0, 0.0]])).project((math.nan, 0.0)))


@pytest.mark.parametrize("s, want", [(-1.0, (0.0, 0.0)), (1.5, (1.5, 0.0)), (3.0, (2.0, 1.0)),
                                     (10.0, (2.0, 2.0))])
def test_point_at_clamps_to_the_ends(s, want):
    assert Polyline(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])).point_at(s) == want
