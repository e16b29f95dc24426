"""Q-learning (15) and the greedy policy (16) on hand-built graphs."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planner.adp import (PESSIMISTIC, Adjacency, QConfig, _follow_greedy, greedy_path, q_learning,
                     reaching, warm_start)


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


# ------------------------------------------------------------------------------------------
# frontier sweeps and warm starts on a grid roadmap


def _grid(n=9, seed=0):
    """An n x n 8-connected grid (arrays sorted by source), its edge lengths and positions."""
    rng = np.random.default_rng(seed)
    idx = np.arange(n * n).reshape(n, n)
    src, dst = [], []
    for di, dj in ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)):
        i0, i1, j0, j1 = max(0, -di), n - max(0, di), max(0, -dj), n - max(0, dj)
        src.append(idx[i0:i1, j0:j1].ravel())
        dst.append(idx[i0 + di:i1 + di, j0 + dj:j1 + dj].ravel())
    src, dst = np.concatenate(src), np.concatenate(dst)
    order = np.lexsort((dst, src))
    src, dst = src[order], dst[order]
    pos = np.column_stack([idx.ravel() // n, idx.ravel() % n]).astype(float)
    length = np.hypot(*(pos[dst] - pos[src]).T) * rng.uniform(1.0, 1.3, len(src))
    return src, dst, length, pos


def _shaped(length, phi, src, dst, gamma):
    """R = -t + gamma Phi(s') - Phi(s)."""
    return -length + gamma * phi[dst] - phi[src]


@pytest.mark.parametrize("phi", [0.5, 1.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frontier_sweeps_reach_value_iteration_on_a_grid_with_walls_and_a_pocket(phi, seed):
    src, dst, length, pos = _grid(9, seed)
    n = len(pos)
    rng = np.random.default_rng(seed)
    gamma = 0.999
    potential = rng.normal(0.0, 1.0, n)
    reward = _shaped(length, potential, src, dst, gamma)
    terminal = np.zeros(n, dtype=bool)
    terminal[[n - 1, n - 2]] = True
    ok = rng.random(len(src)) > 0.2
    # a pocket: the corner cell only leads into itself and its neighbour
    corner = (src == 0) | (dst == 0)
    ok[corner & (dst != 1) & (src != 1)] = False
    ok[(src == 1) & (dst != 0)] = False
    result = q_learning(src, dst, reward, ok, terminal, n, config=QConfig(gamma, phi, 1e-11))
    assert result.converged
    expected = _value_iteration(src, dst, np.where(ok, reward, -np.inf), terminal, n, gamma,
                                sweeps=200_000)
    reach = np.isfinite(expected)
    assert not reach[0] and not reach[1]
    assert np.array_equal(np.isfinite(result.v), reach)
    assert result.v[reach] == pytest.approx(expected[reach], abs=1e-7)
    live = np.isfinite(result.q)
    assert np.array_equal(live, ok & reach[src] & reach[dst] & ~terminal[src])
    assert result.q[live] == pytest.approx(reward[live] + gamma * result.v[dst[live]], abs=1e-7)


def _change(rng, ok, potential, terminal):
    """A map change: some edges blocked, some opened, the potential moved (terminals too)."""
    ok = ok.copy()
    ok[rng.random(len(ok)) < 0.08] = False
    ok[rng.random(len(ok)) < 0.05] = True
    moved = potential + rng.normal(0.0, 0.3, len(potential)) * (rng.random(len(potential)) < 0.3)
    moved[terminal] += rng.normal(0.0, 0.5, int(terminal.sum()))
    return ok, moved


@pytest.mark.parametrize("seed", range(6))
def test_a_warm_start_after_a_map_change_starts_below_and_ends_at_the_cold_solution(seed):
    src, dst, length, pos = _grid(10, seed)
    n = len(pos)
    rng = np.random.default_rng(100 + seed)
    gamma, config = 0.999, QConfig(tol=1e-9)
    adj = Adjacency(src, dst, n)
    terminal = np.zeros(n, dtype=bool)
    terminal[rng.choice(n, 3, replace=False)] = True
    ok = rng.random(len(src)) > 0.15
    potential = rng.normal(0.0, 1.0, n)
    old = q_learning(src, dst, _shaped(length, potential, src, dst, gamma), ok, terminal, n,
                     config=config, adjacency=adj)
    for _ in range(4):  # a run of changes, each warm-started from the last solution
        new_ok, new_potential = _change(rng, ok, potential, terminal)
        reward = _shaped(length, new_potential, src, dst, gamma)
        cold = q_learning(src, dst, reward, new_ok, terminal, n, config=config, adjacency=adj)
        q0, first = warm_start(old.q, new_potential - potential, gamma, new_ok, terminal, adj,
                               config.tol)
        # every estimate of the start is the return of a usable path: none above the optimum
        usable = new_ok & ~terminal[src]
        start_v = np.append(np.where(usable, q0, -np.inf), -np.inf)[adj.out_t].max(axis=0)
        has = start_v > PESSIMISTIC
        assert np.all(start_v[has] <= cold.v[has] + 1e-7)
        warm = q_learning(src, dst, reward, new_ok, terminal, n, q0, config, adj, prune=False,
                          first=first)
        assert warm.converged
        assert np.array_equal(np.isfinite(warm.v), np.isfinite(cold.v))
        live = np.isfinite(cold.v)
        assert warm.v[live] == pytest.approx(cold.v[live], abs=1e-7)
        assert np.array_equal(np.isfinite(warm.q), np.isfinite(cold.q))
        old, ok, potential = warm, new_ok, new_potential


def test_an_unchanged_map_needs_no_sweep_and_a_change_off_every_path_one():
    src, dst, length, pos = _grid(8, 4)
    n = len(pos)
    gamma = 0.999
    adj = Adjacency(src, dst, n)
    terminal = np.zeros(n, dtype=bool)
    terminal[n - 1] = True
    ok = np.ones(len(src), dtype=bool)
    reward = _shaped(length, np.zeros(n), src, dst, gamma)
    solved = q_learning(src, dst, reward, ok, terminal, n, adjacency=adj)
    q0, first = warm_start(solved.q, np.zeros(n), gamma, ok, terminal, adj, 1e-6)
    assert len(first) == 0
    again = q_learning(src, dst, reward, ok, terminal, n, q0, adjacency=adj, prune=False,
                       first=first)
    assert again.sweeps == 0 and np.array_equal(again.q, solved.q)
    # block an edge no greedy path uses (out of the goal's corner, against the flow)
    best = adj.greedy_edges(solved.q)
    unused = np.setdiff1d(np.flatnonzero(~terminal[src]), best[best >= 0])[0]
    blocked = ok.copy()
    blocked[unused] = False
    q0, first = warm_start(solved.q, np.zeros(n), gamma, blocked, terminal, adj, 1e-6)
    warm = q_learning(src, dst, reward, blocked, terminal, n, q0, adjacency=adj, prune=False,
                      first=first)
    assert warm.sweeps == 0
    assert np.array_equal(warm.v, solved.v)


def test_pruning_drops_the_estimates_of_nodes_that_reach_no_terminal():
    src, dst, reward = _graph(EDGES)
    terminal = np.zeros(6, dtype=bool)
    terminal[3] = True
    ok = np.ones(len(src), dtype=bool)
    # a start that gives the pocket (4 <-> 5) a value: pruned, it does not keep the sweeps
    # going while the pocket's values decay lap by lap
    result = q_learning(src, dst, reward, ok, terminal, 6, np.zeros(len(src)))
    assert result.converged and result.sweeps < 20
    assert np.all(result.v[4:] == -np.inf)


def test_the_walk_along_the_greedy_paths_finds_ends_hops_and_stale_paths():
    # 0 -> 1 -> 2 (terminal); 3 -> 4 -> 3 circles; 5 -> 6, and 6 has no usable value (dead end);
    # 7 -> 1 over an edge that is no longer usable
    src, dst, _ = _graph([(0, 1, 0.0), (1, 2, 0.0), (3, 4, 0.0), (4, 3, 0.0), (5, 6, 0.0),
                          (6, 0, 0.0), (7, 1, 0.0)])
    q = np.array([-1.0, -1.0, -1.0, -1.0, -1.0, -np.inf, -1.0])
    terminal = np.zeros(8, dtype=bool)
    terminal[2] = True
    edge_ok = np.ones(7, dtype=bool)
    edge_ok[6] = False  # 7 -> 1
    adj = Adjacency(src, dst, 8)
    best, has, end, hops, stale = _follow_greedy(q, adj.offsets, dst, edge_ok, terminal)
    assert list(has) == [True, True, False, True, True, True, False, True]
    assert (end[0], hops[0], end[1], hops[1]) == (2, 2, 2, 1)
    assert list(stale) == [False, False, False, True, True, True, True, True]
