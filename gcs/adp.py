"""Approximate dynamic programming over the roadmap (paper (15)-(16)).

States xi are roadmap nodes, actions the out-edges of a node (transitions are deterministic: the
roadmap's adjacency). Reaching a node of the current C-target ends the episode (V = 0 there).
The Q-learning rule (15), as synchronous sweeps over every edge at once:

    Q(s, a) <- (1 - phi) Q(s, a) + phi [R(s, a) + gamma V(s')],   V(s) = max_a Q(s, a)   (15)

and the greedy policy (16): from s take argmax_a Q(s, a). The immediate reward is the potential
of (13) as a potential-based shaping term on the travel time of the edge,

    R(s, a) = -t(s, s') + gamma Phi(s') - Phi(s),   Phi = -U,

which keeps the roadmap's optimal paths (Ng, Harada and Russell 1999) while the potential steers
the sweeps. The sweeps run until no Q moves more than ``tol``; started from the previous solution
after the map changed, they only have to carry the change.

Arrays: E edges sorted by source node, N nodes; ``src``, ``dst``, ``reward``, ``edge_ok`` (E,);
``terminal`` (N,) bool.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

UNREACHABLE = -np.inf


@dataclass(frozen=True)
class QConfig:
    gamma: float = 0.999
    phi: float = 0.9
    tol: float = 1e-6
    max_sweeps: int = 5000


@dataclass(frozen=True, eq=False)
class QResult:
    """Q (E,) per edge (-inf on edges that are not usable or lead nowhere), V (N,) per node,
    the sweeps run, the last sweep's largest change, and whether it got below ``tol``."""

    q: np.ndarray
    v: np.ndarray
    sweeps: int
    residual: float
    converged: bool


def reaching(src: np.ndarray, dst: np.ndarray, edge_ok: np.ndarray, terminal: np.ndarray,
             n_nodes: int) -> np.ndarray:
    """(N,) True for the nodes from which some usable path reaches a terminal node (a search
    of the reversed graph from a virtual node joined to every terminal)."""
    ok = np.flatnonzero(edge_ok)
    term = np.flatnonzero(terminal)
    rows = np.concatenate([dst[ok], np.full(len(term), n_nodes)])
    cols = np.concatenate([src[ok], term])
    rev = csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)),
                     shape=(n_nodes + 1, n_nodes + 1))
    order = breadth_first_order(rev, n_nodes, directed=True, return_predecessors=False)
    out = np.zeros(n_nodes + 1, dtype=bool)
    out[order] = True
    return out[:n_nodes]


def q_learning(src: np.ndarray, dst: np.ndarray, reward: np.ndarray, edge_ok: np.ndarray,
               terminal: np.ndarray, n_nodes: int, q0: np.ndarray | None = None,
               config: QConfig | None = None) -> QResult:
    """Solve (15) by synchronous sweeps, warm-started from ``q0`` (E,) when given."""
    config = config or QConfig()
    alive = reaching(src, dst, edge_ok, terminal, n_nodes)
    active = edge_ok & alive[dst] & alive[src] & ~terminal[src]
    act = np.flatnonzero(active)
    q = np.full(len(src), UNREACHABLE)
    v = np.where(terminal, 0.0, UNREACHABLE)
    if not len(act):
        return QResult(q, v, 0, 0.0, True)
    qa = np.zeros(len(act)) if q0 is None else np.where(np.isfinite(q0[act]), q0[act], 0.0)
    ra, da = reward[act], dst[act]
    sa = src[act]
    starts = np.flatnonzero(np.r_[True, sa[1:] != sa[:-1]])
    owners = sa[starts]
    residual, sweeps = np.inf, 0
    phi, gamma = config.phi, config.gamma
    while sweeps < config.max_sweeps:
        v[owners] = np.maximum.reduceat(qa, starts)  # V(s) = max_a Q(s, a)
        # (15): Q <- (1 - phi) Q + phi (R + gamma V(s'))
        new = (1.0 - phi) * qa + phi * (ra + gamma * v[da])
        residual = float(np.max(np.abs(new - qa)))
        qa = new
        sweeps += 1
        if residual < config.tol:
            break
    v[owners] = np.maximum.reduceat(qa, starts)
    q[act] = qa
    return QResult(q, v, sweeps, residual, residual < config.tol)


#: the value given to state-actions whose old value can no longer be trusted (below any path)
PESSIMISTIC = -1e6


def invalidate_stale(q: np.ndarray, src: np.ndarray, dst: np.ndarray, edge_ok: np.ndarray,
                     was_ok: np.ndarray, terminal: np.ndarray, n_nodes: int,
                     changed_nodes: np.ndarray | None = None) -> np.ndarray:
    """A warm start (E,) from an old solution ``q`` after the usable edges changed from
    ``was_ok`` to ``edge_ok``.

    Where the old greedy policy (16) runs through a node with an edge that changed, the values
    of every node upstream of it may be too high, and sweeps would only bring them down slowly
    (each lap of a cycle costs its travel time). Those nodes start from PESSIMISTIC instead,
    and rise to their new values as the sweeps carry them in from their neighbours.
    """
    q = q.copy()
    finite = np.isfinite(q)
    if not finite.any():
        return q
    best = np.full(n_nodes, -1, dtype=np.int64)  # each node's greedy edge in the old solution
    masked = np.where(finite, q, -np.inf)
    starts = np.flatnonzero(np.r_[True, src[1:] != src[:-1]])
    owners = src[starts]
    top = np.maximum.reduceat(masked, starts)
    has = np.isfinite(top)
    # the first edge of each owner achieving its maximum
    is_best = masked == np.repeat(top, np.diff(np.r_[starts, len(src)]))
    first_best = np.flatnonzero(is_best)
    first_of_owner = first_best[np.r_[True, src[first_best][1:] != src[first_best][:-1]]]
    best[src[first_of_owner]] = first_of_owner
    best[owners[~has]] = -1
    succ = np.where(best >= 0, dst[np.maximum(best, 0)], -1)
    stale = np.zeros(n_nodes, dtype=bool)
    stale[src[edge_ok != was_ok]] = True
    if changed_nodes is not None:
        stale |= changed_nodes
    stale &= ~terminal
    for _ in range(n_nodes):  # everything whose greedy chain reaches a stale node is stale
        grow = stale | ((succ >= 0) & stale[np.maximum(succ, 0)] & ~terminal)
        if np.array_equal(grow, stale):
            break
        stale = grow
    q[stale[src] & finite] = PESSIMISTIC
    return q


def greedy_path(q: np.ndarray, offsets: np.ndarray, dst: np.ndarray, start: int,
                terminal: np.ndarray) -> list[int]:
    """The greedy policy (16) from node ``start``: argmax_a Q(s, a) until a terminal node.
    ``offsets`` (N + 1,) slice the out-edges of each node. Empty if ``start`` leads nowhere."""
    path = [int(start)]
    seen = {int(start)}
    s = int(start)
    while not terminal[s]:
        lo, hi = offsets[s], offsets[s + 1]
        if hi <= lo:
            return []
        e = lo + int(np.argmax(q[lo:hi]))
        if not np.isfinite(q[e]):
            return []
        s = int(dst[e])
        if s in seen:  # not converged: a cycle instead of a path
            return []
        seen.add(s)
        path.append(s)
    return path
