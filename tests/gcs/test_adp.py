"""Q-learning (15) and the greedy policy (16) on hand-built graphs."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.adp import PESSIMISTIC, QConfig, greedy_path, q_learning, reaching


def _graph(edges):
    """Arrays sorted by source from (src, dst, reward) triples."""
    e = sorted(edges)
    src = np.array([a for a, _, _ in e])
    dst = np.array([b for _, b, _ in e])
    reward = np.array([r for _, _, r in e], dtype=float)
    return src, dst, reward


def _value_iteration(src, dst, reward, terminal, n, gamma, sweeps=10_000):
    """The reference: V(s) = max_a [R(s, a) + gamma V(s')], V = 0 at terminals, by plain
    Python loops over the edges (no numpy tricks); -inf where no path reaches a terminal."""
    v = [0.0 if terminal[i] else -np.inf for i in range(n)]
    for _ in range(sweeps):
        new = [0.0 if terminal[i] else -np.inf for i in range(n)]
        for s, d, r in zip(src, dst, reward):
            if not terminal[s] and v[d] > -np.inf:
                new[s] = max(new[s], r + gamma * v[d])
        if new == v:
            break
        v = new
    return np.array(v)


# a small roadmap: 0 -> 1 -> 3 (goal) costs 2 + 2; 0 -> 2 -> 3 costs 1 + 4; 1 <-> 2 a cycle;
# 2 -> 4 enters a pocket (4 <-> 5) with no way out
EDGES = [(0, 1, -2.0), (0, 2, -1.0), (1, 3, -2.0), (2, 3, -4.0), (1, 2, -0.5), (2, 1, -0.5),
         (4, 5, -1.0), (5, 4, -1.0), (2, 4, -0.1)]


@pytest.mark.parametrize("phi", [0.5, 0.9, 1.0])
@pytest.mark.parametrize("gamma", [0.9, 0.999])
def test_q_learning_converges_to_value_iteration(phi, gamma):
    src, dst, reward = _graph(EDGES)
    n = 6
    terminal = np.zeros(n, dtype=bool)
    terminal[3] = True
    ok = np.ones(len(src), dtype=bool)
    result = q_learning(src, dst, reward, ok, terminal, n, config=QConfig(gamma, phi, 1e-10))
    assert result.converged
    expected = _value_iteration(src, dst, reward, terminal, n, gamma)
    reach = np.isfinite(expected)
    assert reach.tolist() == [True, True, True, True, False, False]
    assert result.v[reach] == pytest.approx(expected[reach], abs=1e-8)
    assert np.all(result.v[~reach] == -np.inf)
    # Q(s, a) = R + gamma V(s') on every edge that leads somewhere
    live = np.isfinite(result.q)
    assert result.q[live] == pytest.approx(reward[live] + gamma * result.v[dst[live]], abs=1e-8)


def test_warm_start_from_either_side_reaches_the_same_values():
    src, dst, reward = _graph(EDGES)
    terminal = np.zeros(6, dtype=bool)
    terminal[3] = True
    ok = np.ones(len(src), dtype=bool)
    cold = q_learning(src, dst, reward, ok, terminal, 6)
    for start in (np.full(len(src), PESSIMISTIC), np.zeros(len(src)), cold.q + 3.0):
        warm = q_learning(src, dst, reward, ok, terminal, 6, start)
        assert warm.v[:4] == pytest.approx(cold.v[:4], abs=1e-5)
    again = q_learning(src, dst, reward, ok, terminal, 6, cold.q)
    assert again.sweeps <= 2  # already the fixed point


def test_greedy_policy_follows_the_best_edges_and_avoids_blocked_ones():
    src, dst, reward = _graph(EDGES)
    n = 6
    terminal = np.zeros(n, dtype=bool)
    terminal[3] = True
    offsets = np.searchsorted(src, np.arange(n + 1))
    ok = np.ones(len(src), dtype=bool)
    q = q_learning(src, dst, reward, ok, terminal, n, config=QConfig(gamma=1.0, phi=1.0)).q
    # 0 -> 2 -> 1 -> 3 costs 3.5, less than 0 -> 1 -> 3 (4) or 0 -> 2 -> 3 (5)
    assert greedy_path(q, offsets, dst, 0, terminal) == [0, 2, 1, 3]
    ok[(src == 1) & (dst == 3)] = False  # the short way is blocked
    q = q_learning(src, dst, reward, ok, terminal, n, config=QConfig(gamma=1.0, phi=1.0)).q
    assert greedy_path(q, offsets, dst, 0, terminal) == [0, 2, 3]
    assert greedy_path(q, offsets, dst, 4, terminal) == []  # the pocket leads nowhere


def test_reaching_marks_the_nodes_with_a_path_to_a_terminal():
    src, dst, _ = _graph(EDGES)
    terminal = np.zeros(6, dtype=bool)
    terminal[3] = True
    ok = np.ones(len(src), dtype=bool)
    assert reaching(src, dst, ok, terminal, 6).tolist() == [True, True, True, True, False, False]
    ok[dst == 3] = False
    assert reaching(src, dst, ok, terminal, 6).tolist() == [False, False, False, True, False,
                                                              False]
