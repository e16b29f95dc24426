"""Approximate dynamic programming over the roadmap (paper (15)-(16)).

States xi are roadmap nodes, actions the out-edges of a node (transitions are deterministic: the
roadmap's adjacency). Reaching a node of the current C-target ends the episode (V = 0 there).
The Q-learning rule (15), as synchronous sweeps over the edges:

    Q(s, a) <- (1 - phi) Q(s, a) + phi [R(s, a) + gamma V(s')],   V(s) = max_a Q(s, a)   (15)

and the greedy policy (16): from s take argmax_a Q(s, a). The immediate reward is the potential
of (13) as a potential-based shaping term on the travel time of the edge,

    R(s, a) = -t(s, s') + gamma Phi(s') - Phi(s),   Phi = -U,

which keeps the roadmap's optimal paths (Ng, Harada and Russell 1999) while the potential steers
the sweeps.

Each sweep applies (15) to the edges whose update is not a no-op to the tolerance (a frontier,
vectorised over the edges): an edge is swept again when V(s') has moved by ``tol`` or more since
the edge last read it, or (phi < 1) when the edge itself still moved by ``tol`` or more. Every
other edge would move by less than ``tol`` in a full sweep (gamma times the part of V(s') it has
not read, plus, for phi < 1, (1 - phi) times its last move), so the sweeps stop at the same
tolerance as full ones, "no Q would move by ``tol`` or more", at the cost of the edges that
change rather than of all of them.

Started from below the fixed point (the returns of real paths, such as the previous solution
with the upstream of every broken path reset, :func:`warm_start`), the values only rise: with
phi = 1, after k sweeps every node holds the best return over the paths of at most k hops onto
the values it started from, and the sweeps stop one pass after the longest optimal path that
had to be relearned.

Arrays: E edges sorted by source node, N nodes; ``src``, ``dst``, ``reward``, ``edge_ok`` (E,);
``terminal`` (N,) bool.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

UNREACHABLE = -np.inf

#: the value of a state-action with no estimate yet (below any path's return)
PESSIMISTIC = -1e6


@dataclass(frozen=True)
class QConfig:
    """gamma and phi of (15), the tolerance the sweeps run to, and a cap on the sweeps.

    phi = 1: the transitions and rewards are deterministic and known exactly, so (15) has no
    sampling noise to average out and its full step is the Bellman backup; the fixed point is
    the same for every phi in (0, 1], but only with phi = 1 is an edge settled as soon as V(s')
    stops moving (after k sweeps from below, every path of up to k hops is exact), which the
    frontier sweeps rely on to sweep only the edges that change. Any phi in (0, 1] converges.
    """

    gamma: float = 0.999
    phi: float = 1.0
    tol: float = 1e-6
    max_sweeps: int = 5000


@dataclass(frozen=True, eq=False)
class QResult:
    """Q (E,) per edge (-inf on edges that are not usable or lead nowhere), V (N,) per node,
    the sweeps run, the largest change of the last one, and whether the sweeps converged (no Q
    would move by ``tol`` or more in another sweep)."""

    q: np.ndarray
    v: np.ndarray
    sweeps: int
    residual: float
    converged: bool


class Adjacency:
    """The out- and in-edges of every node of a fixed edge list ``src``, ``dst`` (E,) sorted by
    source, built once for the sweeps to gather through.

    ``out`` (N, D_out) and ``into`` (N, D_in) hold each node's out- and in-edge indices in a
    row, padded to the largest degree with the sentinel edge E (give it Q = -inf); ``out_t`` is
    ``out`` transposed, (D_out, N), so that a max over each node's edges runs over contiguous
    rows (several times faster than along the short axis). ``offsets`` (N + 1,) slice the
    out-edges of node n as ``offsets[n]:offsets[n + 1]``; ``in_order`` (E,) lists the edges by
    destination and ``in_offsets`` (N + 1,) slice it the same way.
    """

    def __init__(self, src: np.ndarray, dst: np.ndarray, n_nodes: int) -> None:
        src = np.asarray(src, dtype=np.int64)
        dst = np.asarray(dst, dtype=np.int64)
        if np.any(np.diff(src) < 0):
            raise ValueError("edges must be sorted by source node")
        n_edges = len(src)
        self.src, self.dst = src, dst
        self.n_nodes = n_nodes
        self.n_edges = n_edges
        edges = np.arange(n_edges)
        self.offsets = np.searchsorted(src, np.arange(n_nodes + 1))
        self.in_order = np.argsort(dst, kind="stable")
        self.in_offsets = np.searchsorted(dst[self.in_order], np.arange(n_nodes + 1))
        out_deg = np.diff(self.offsets)
        in_deg = np.diff(self.in_offsets)
        self.out = np.full((n_nodes, max(int(out_deg.max(initial=0)), 1)), n_edges)
        self.out[src, edges - self.offsets[src]] = edges
        self.out_t = np.ascontiguousarray(self.out.T)
        self.into = np.full((n_nodes, max(int(in_deg.max(initial=0)), 1)), n_edges)
        by_dst = dst[self.in_order]
        self.into[by_dst, edges - self.in_offsets[by_dst]] = self.in_order
        self._src_by_dst = src[self.in_order]
        self._dst_by_dst = by_dst

    def reaching(self, edge_ok: np.ndarray, terminal: np.ndarray) -> np.ndarray:
        """(N,) True for the nodes from which some usable path reaches a terminal node (a search
        of the reversed graph from a virtual node N joined to every terminal)."""
        n = self.n_nodes
        ok = edge_ok[self.in_order]
        term = np.flatnonzero(terminal)
        # the reversed graph in CSR form: row d lists the sources of d's usable in-edges
        counts = np.bincount(self._dst_by_dst[ok], minlength=n)
        indptr = np.concatenate([[0], np.cumsum(counts), [ok.sum() + len(term)]])
        indices = np.concatenate([self._src_by_dst[ok], term])
        rev = csr_matrix((np.ones(len(indices), dtype=np.int8), indices, indptr),
                         shape=(n + 1, n + 1))
        order = breadth_first_order(rev, n, directed=True, return_predecessors=False)
        out = np.zeros(n + 1, dtype=bool)
        out[order] = True
        return out[:n]

    def greedy_edges(self, q: np.ndarray) -> np.ndarray:
        """(N,) each node's greedy edge (16) under ``q`` (E,), the first of equal ones; -1 where
        every out-edge has Q = -inf (or there is none)."""
        q_ext = np.append(q, UNREACHABLE)
        pad = q_ext[self.out]
        col = np.argmax(pad, axis=1)
        rows = np.arange(self.n_nodes)
        best = self.out[rows, col]
        return np.where(np.isfinite(pad[rows, col]), best, -1)


def warm_up() -> None:
    """Load (or compile, the first time on a machine) the compiled sweeps, once per process."""
    src, dst = np.array([0, 1]), np.array([1, 2])
    terminal = np.array([False, False, True])
    ok = np.ones(2, dtype=bool)
    adj = Adjacency(src, dst, 3)
    result = q_learning(src, dst, -np.ones(2), ok, terminal, 3, adjacency=adj)
    warm_start(result.q, np.zeros(3), 0.9, ok, terminal, adj)


def reaching(src: np.ndarray, dst: np.ndarray, edge_ok: np.ndarray, terminal: np.ndarray,
             n_nodes: int) -> np.ndarray:
    """(N,) True for the nodes from which some usable path reaches a terminal node."""
    return Adjacency(src, dst, n_nodes).reaching(edge_ok, terminal)


def q_learning(src: np.ndarray, dst: np.ndarray, reward: np.ndarray, edge_ok: np.ndarray,
               terminal: np.ndarray, n_nodes: int, q0: np.ndarray | None = None,
               config: QConfig | None = None, adjacency: Adjacency | None = None,
               prune: bool = True, first: np.ndarray | None = None) -> QResult:
    """Solve (15) by synchronous frontier sweeps, warm-started from ``q0`` (E,) when given.

    A Q at or below PESSIMISTIC (or not finite) in ``q0`` is no estimate, and without ``q0``
    there is none: the sweeps then start from below every value. A node whose Q are all no
    estimate has none either, and an edge into it is not swept until it has one ((15) would
    only carry PESSIMISTIC's own discounting, which no path's return depends on). So a node
    from which no usable path reaches a terminal never gets an estimate from the sweeps; with
    ``prune`` the estimates ``q0`` may give such nodes are dropped first (a search of the
    graph), without it the caller vouches there are none (as from :func:`warm_start`).

    The first sweep covers every usable edge whose successor has an estimate, or only the
    edges ``first`` when the caller knows the others already satisfy (15) to the tolerance
    (Q = R + gamma V(s'), as :func:`warm_start` tells). ``adjacency`` of (src, dst) is built
    when not given.
    """
    config = config or QConfig()
    adj = adjacency or Adjacency(src, dst, n_nodes)
    phi, gamma, tol = config.phi, config.gamma, config.tol
    n_edges = len(src)
    usable = edge_ok & ~terminal[src]  # the episode ends at a terminal: V = 0 there
    if prune and q0 is not None:
        alive = adj.reaching(edge_ok, terminal)
        usable &= alive[src] & alive[dst]
    # Q of every edge and of the sentinel edge E (-inf) that pads the adjacency
    q = np.full(n_edges + 1, UNREACHABLE)
    if q0 is None:
        q[:n_edges][usable] = PESSIMISTIC
    else:
        q[:n_edges][usable] = np.maximum(np.nan_to_num(q0[usable], nan=PESSIMISTIC,
                                                       neginf=PESSIMISTIC), PESSIMISTIC)
    v = np.where(terminal, 0.0, q[adj.out_t].max(axis=0))  # V(s) = max_a Q(s, a)
    # the first sweep: the usable edges (or those of ``first``) whose successor has an estimate
    edges = np.flatnonzero(usable) if first is None else np.asarray(first, dtype=np.intp)
    edges = edges[usable[edges] & (v[dst[edges]] > PESSIMISTIC)]
    q, v, sweeps, residual, left = _frontier_sweeps(
        q, v, np.ascontiguousarray(reward, dtype=float), adj.src, adj.dst, adj.offsets,
        adj.in_order, adj.in_offsets, usable, edges.astype(np.int64), gamma, phi, tol,
        config.max_sweeps)
    # no estimate left at the end: no usable path to a terminal
    q = q[:n_edges]
    q[q <= PESSIMISTIC] = UNREACHABLE
    v[v <= PESSIMISTIC] = UNREACHABLE
    return QResult(q, v, sweeps, residual, left == 0)


@njit(cache=True, error_model="numpy")
def _frontier_sweeps(q: np.ndarray, v: np.ndarray, reward: np.ndarray, src: np.ndarray,
                     dst: np.ndarray, offsets: np.ndarray, in_order: np.ndarray,
                     in_offsets: np.ndarray, usable: np.ndarray, edges: np.ndarray, gamma: float,
                     phi: float, tol: float, max_sweeps: int):
    """The synchronous frontier sweeps of :func:`q_learning`, compiled: ``q`` (E + 1,) and ``v``
    (N,) are updated in place from the first sweep's ``edges`` (F,). Each sweep computes every
    swept edge's (15) from the V(s') of before the sweep, so the order of the edges within a
    sweep does not change any value. Returns q, v, the sweeps, the largest change of the last
    sweep and the number of edges left for another sweep (0: converged)."""
    n_nodes = len(v)
    n_edges = len(src)
    v_read = v.copy()  # the V(s') the in-edges of each node were last swept with
    cur = np.empty(n_edges, dtype=np.int64)
    nxt = np.empty(n_edges, dtype=np.int64)
    new = np.empty(n_edges)
    qe = np.empty(n_edges)
    owners = np.empty(n_nodes, dtype=np.int64)
    swept = np.zeros(n_nodes, dtype=np.bool_)
    queued = np.zeros(n_edges, dtype=np.bool_)
    m = len(edges)
    cur[:m] = edges
    sweeps = 0
    residual = 0.0
    while m > 0 and sweeps < max_sweeps:
        residual = 0.0
        for k in range(m):
            e = cur[k]
            qe[k] = q[e]
            # (15): Q <- (1 - phi) Q + phi (R + gamma V(s')), with phi = 1 Q <- R + gamma V(s')
            target = reward[e] + gamma * v[dst[e]]
            new[k] = target if phi >= 1.0 else (1.0 - phi) * qe[k] + phi * target
            residual = max(residual, abs(new[k] - qe[k]))
        n_owners = 0
        for k in range(m):
            e = cur[k]
            q[e] = new[k]
            s = src[e]
            if not swept[s]:
                swept[s] = True
                owners[n_owners] = s
                n_owners += 1
        sweeps += 1
        # the next sweep: the usable in-edges of the nodes whose V moved by tol since those
        # edges read it (an edge left out would move by less than gamma tol), and, for phi < 1,
        # the edges that still moved by tol (left out, one would move by (1 - phi) of its
        # last move)
        n_next = 0
        for k in range(n_owners):
            s = owners[k]
            swept[s] = False
            best = -np.inf  # V(s) = max_a Q(s, a)
            for e in range(offsets[s], offsets[s + 1]):
                if q[e] > best:
                    best = q[e]
            v[s] = best
            if abs(best - v_read[s]) >= tol:
                v_read[s] = best
                for i in range(in_offsets[s], in_offsets[s + 1]):
                    e = in_order[i]
                    if usable[e] and not queued[e]:
                        queued[e] = True
                        nxt[n_next] = e
                        n_next += 1
        if phi < 1.0:
            for k in range(m):
                e = cur[k]
                if abs(new[k] - qe[k]) >= tol and not queued[e]:
                    queued[e] = True
                    nxt[n_next] = e
                    n_next += 1
        for k in range(n_next):
            queued[nxt[k]] = False
        cur, nxt = nxt, cur
        m = n_next
    return q, v, sweeps, residual, m


def warm_start(q: np.ndarray, d_phi: np.ndarray, gamma: float, edge_ok: np.ndarray,
               terminal: np.ndarray, adjacency: Adjacency, tol: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """A start (E,) for the sweeps from an old solution ``q`` (E,) after Phi moved by ``d_phi``
    (N,) and the usable edges became ``edge_ok``, and the edges (F,) the first sweep must
    cover: every other estimate satisfies (15) as in the old solution, to ``tol``.

    The start is exact where the old greedy path (16) behind a value is intact, and no estimate
    (PESSIMISTIC) where it is broken, so nothing starts above the new fixed point and the sweeps
    only relearn what the change broke or improved. A shaped return is the unshaped one moved
    by the potentials at its ends: for a path s_0 .. s_K into a terminal, sum_k gamma^k R_k =
    sum_k gamma^k (-t_k) + gamma^K Phi(s_K) - Phi(s_0). So an edge s -> s' whose successor's
    greedy path still runs on usable edges, in K(s') hops, to the terminal tau(s'), moves to

        Q(s, a) - dPhi(s) + gamma^(1 + K(s')) dPhi(tau(s')),

    the return of that path under the new Phi: no more than the new optimum (a new edge can
    only raise it). Where a greedy path runs into an edge that is no longer usable, the old
    values upstream may be too high, and sweeps would bring them down only slowly (a region
    holds itself up through its cycles, and each lap costs only its travel time); the edges
    from and into those nodes start from PESSIMISTIC instead, and the nodes rise to their new
    values as the sweeps carry them in from their neighbours.

    The first sweep covers the usable edges with no estimate into a node with one (new edges,
    the edges out of the reset nodes), and, where the terminals' Phi moved unevenly enough that
    a node's best edge now beats its path by ``tol`` or more, that node's in-edges.

    The greedy paths are followed in a compiled walk (:func:`_follow_greedy`).
    """
    src, dst = adjacency.src, adjacency.dst
    finite = np.isfinite(q)
    best, has, succ, hops, stale = _follow_greedy(q, adjacency.offsets, dst, edge_ok, terminal)
    # c(x) = gamma^K(x) dPhi(tau(x)), so an edge into x moves by gamma c(x)
    c = np.where(stale, 0.0, np.power(gamma, hops) * d_phi[succ])
    q0 = q - d_phi[src] + gamma * c[dst]
    reset = stale[src] | stale[dst] | ~finite
    q0[reset] = PESSIMISTIC
    usable = edge_ok & ~terminal[src]
    first = usable & ~stale[dst] & reset
    if np.any(c[terminal] != 0.0):
        # the nodes whose best usable edge now beats their path: V rose, the in-edges must
        # read it
        nodes = np.flatnonzero(has & ~stale)
        top = np.append(np.where(usable, q0, UNREACHABLE), UNREACHABLE)[
            np.take(adjacency.out_t, nodes, axis=1)].max(axis=0)
        rose = np.take(adjacency.into, nodes[top - q0[best[nodes]] >= tol], axis=0)
        first[rose[rose < len(src)]] = True
    return q0, np.flatnonzero(first & usable)


@njit(cache=True, error_model="numpy")
def _follow_greedy(q: np.ndarray, offsets: np.ndarray, dst: np.ndarray, edge_ok: np.ndarray,
                   terminal: np.ndarray):
    """Every node's greedy edge (16) under ``q`` (E,) and where its greedy path ends.

    Returns, per node (N,): ``best``, the greedy edge (the first of equal ones; 0 where there is
    none), ``has``, whether there is one (some out-edge with a finite Q, and not a terminal),
    ``end``, the node the path ends on, ``hops``, its length, and ``stale``: the path is broken
    (runs on an edge that is not ``edge_ok``), ends off a terminal, or circles (the old
    solution had not converged). ``end`` and ``hops`` are exact where the path is not stale.
    Each node's answer is its successor's plus one hop, found once (memoised along the walk).
    """
    n = len(offsets) - 1
    best = np.zeros(n, dtype=np.int64)
    has = np.zeros(n, dtype=np.bool_)
    for s in range(n):
        if terminal[s]:
            continue
        top = -np.inf
        for e in range(offsets[s], offsets[s + 1]):
            if q[e] > top:
                top = q[e]
                best[s] = e
        has[s] = np.isfinite(top)
    end = np.arange(n)
    hops = np.zeros(n, dtype=np.int64)
    stale = np.zeros(n, dtype=np.bool_)
    state = np.zeros(n, dtype=np.int8)  # 0 not seen, 1 on the current walk, 2 done
    walk = np.empty(n, dtype=np.int64)
    for s0 in range(n):
        if state[s0] == 2:
            continue
        depth = 0
        s = s0
        # walk ahead to a node whose answer is known, a path's end or a node of this walk
        while state[s] == 0 and has[s]:
            state[s] = 1
            walk[depth] = s
            depth += 1
            s = dst[best[s]]
        if state[s] == 1:  # a cycle: everything on this walk circles
            for k in range(depth):
                x = walk[k]
                stale[x] = True
                state[x] = 2
            continue
        if state[s] == 0:  # the path's end: a terminal, or a node with no greedy edge
            state[s] = 2
            stale[s] = not terminal[s]
        # back along the walk, each node one hop more than its successor
        for k in range(depth - 1, -1, -1):
            x = walk[k]
            y = dst[best[x]]
            end[x] = end[y]
            hops[x] = hops[y] + 1
            stale[x] = stale[y] or not edge_ok[best[x]]
            state[x] = 2
    return best, has, end, hops, stale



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
