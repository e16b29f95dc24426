"""The compiled inner loops of the map's feature extraction (numba).

Two steps of :mod:`fusion.mapping.obstacle_map` are iterations that each seed or each feature runs on
its own, to convergence, over a few dozen neighbours: the ridge mean shift and the two-boundary
mixture fit. As numpy they spend their time building and discarding small arrays; here each is a
plain loop, compiled once (and cached next to this file). The maths is documented where the
steps are used, in :mod:`fusion.mapping.obstacle_map`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def ridge_shift_some(seeds: np.ndarray, z: np.ndarray, info: np.ndarray, point_var: np.ndarray,
                     grid: np.ndarray, grid_origin: np.ndarray, square_m: float, reach_m: float,
                     kernel_scale: float, gain: float, tol_m: float, iterations: int,
                     todo: np.ndarray):
    """Subspace-constrained mean shift of every seed, each until its step is below ``tol_m``.

    ``seeds`` (S, 2) start positions; ``z`` (Q, 2), ``info`` (Q,), ``point_var`` (Q,) the
    squares of measurement density; ``grid`` (GX, GY) the index of the square at grid cell
    ``grid_origin + (i, j)`` (-1 for none), cells of ``square_m``. The kernel reaches
    ``reach_m``. Returns the moved seeds (S, 2), the unit normals (S, 2) of the last
    evaluation and the kernel-weighted information (density) there (S,).

    Only the seeds marked in ``todo`` (S,) are moved (the others are returned as given, with
    zero normal and density). Also returns, per seed, the box (S, 4) of absolute square
    indices (i0, i1, j0, j1), inclusive, that it looked at: its result depends only on the
    squares in the box (and on the parameters), so it holds while none of them changes.
    """
    out = seeds.copy()
    normals = np.zeros((len(seeds), 2))
    normals[:, 1] = 1.0
    density = np.zeros(len(seeds))
    box = np.zeros((len(seeds), 4), dtype=np.int64)
    span = int(math.ceil(reach_m / square_m)) + 1  # squares each side that can be in reach
    gx, gy = grid.shape
    reach2 = reach_m * reach_m
    inv_k2 = 1.0 / (kernel_scale * kernel_scale)
    near = np.empty((2 * span + 1) ** 2, dtype=np.int64)  # the squares within reach
    weight = np.empty((2 * span + 1) ** 2)                 # and their kernel weights
    for s in range(len(seeds)):
        if not todo[s]:
            normals[s, 1] = 0.0
            continue
        px, py = out[s, 0], out[s, 1]
        box[s, 0], box[s, 2] = 1 << 62, 1 << 62
        box[s, 1], box[s, 3] = -(1 << 62), -(1 << 62)
        for _ in range(iterations):
            # a square's mean lies inside it, so only squares from (p - reach) to (p + reach)
            a0 = int(math.floor((px - reach_m) / square_m))
            a1 = int(math.floor((px + reach_m) / square_m))
            b0 = int(math.floor((py - reach_m) / square_m))
            b1 = int(math.floor((py + reach_m) / square_m))
            box[s, 0], box[s, 1] = min(box[s, 0], a0), max(box[s, 1], a1)
            box[s, 2], box[s, 3] = min(box[s, 2], b0), max(box[s, 3], b1)
            i0 = max(a0 - grid_origin[0], 0)
            i1 = min(a1 - grid_origin[0] + 1, gx)
            j0 = max(b0 - grid_origin[1], 0)
            j1 = min(b1 - grid_origin[1] + 1, gy)
            m = 0
            total = 0.0
            wx = 0.0
            wy = 0.0
            for i in range(i0, i1):
                for j in range(j0, j1):
                    q = grid[i, j]
                    if q < 0:
                        continue
                    dx, dy = z[q, 0] - px, z[q, 1] - py
                    d2 = dx * dx + dy * dy
                    if d2 > reach2:
                        continue
                    k = info[q] * math.exp(-0.5 * d2 * inv_k2 / point_var[q])
                    near[m], weight[m] = q, k
                    m += 1
                    total += k
                    wx += k * z[q, 0]
                    wy += k * z[q, 1]
            density[s] = total
            if total <= 0.0:
                break
            mx, my = wx / total, wy / total
            sxx = 0.0
            sxy = 0.0
            syy = 0.0
            for t in range(m):
                q, k = near[t], weight[t]
                ex, ey = z[q, 0] - mx, z[q, 1] - my
                sxx += k * ex * ex
                sxy += k * ex * ey
                syy += k * ey * ey
            sxx /= total
            sxy /= total
            syy /= total
            theta = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # the larger eigenvalue's axis
            nx, ny = -math.sin(theta), math.cos(theta)
            normals[s, 0], normals[s, 1] = nx, ny
            step = gain * ((mx - px) * nx + (my - py) * ny)
            px += step * nx
            py += step * ny
            if abs(step) < tol_m:
                break
        out[s, 0], out[s, 1] = px, py
    return out, normals, density, box


@njit(cache=True, error_model="numpy")
def ridge_shift(seeds: np.ndarray, z: np.ndarray, info: np.ndarray, point_var: np.ndarray,
                grid: np.ndarray, grid_origin: np.ndarray, square_m: float, reach_m: float,
                kernel_scale: float, gain: float, tol_m: float, iterations: int):
    """Subspace-constrained mean shift of every seed, each until its step is below ``tol_m``.

    ``seeds`` (S, 2) start positions; ``z`` (Q, 2), ``info`` (Q,), ``point_var`` (Q,) the
    squares of measurement density; ``grid`` (GX, GY) the index of the square at grid cell
    ``grid_origin + (i, j)`` (-1 for none), cells of ``square_m``. The kernel reaches
    ``reach_m``. Returns the moved seeds (S, 2), the unit normals (S, 2) of the last
    evaluation and the kernel-weighted information (density) there (S,).
    """
    out, normals, density, _ = ridge_shift_some(
        seeds, z, info, point_var, grid, grid_origin, square_m, reach_m, kernel_scale, gain,
        tol_m, iterations, np.ones(len(seeds), dtype=np.bool_))
    return out, normals, density


@njit(cache=True, error_model="numpy")
def _buckets(points: np.ndarray, bucket_m: float):
    """``points`` (P, 2) on a grid of square buckets of ``bucket_m`` from their lower-left
    corner: that corner (x, y), each point's bucket column and row (P,), the grid's columns and
    rows, the points in bucket order (P,), and each bucket's slice of that order, ``offsets``
    (columns * rows + 1,), bucket (a, b) being number a * rows + b."""
    lo_x, lo_y = np.min(points[:, 0]), np.min(points[:, 1])
    bx = np.floor((points[:, 0] - lo_x) / bucket_m).astype(np.int64)
    by = np.floor((points[:, 1] - lo_y) / bucket_m).astype(np.int64)
    nbx, nby = np.max(bx) + 1, np.max(by) + 1
    key = bx * nby + by
    order = np.argsort(key, kind="mergesort")
    offsets = np.zeros(nbx * nby + 1, dtype=np.int64)
    for c in range(len(points)):
        offsets[key[c] + 1] += 1
    return lo_x, lo_y, bx, by, nbx, nby, order, np.cumsum(offsets)


@njit(cache=True, error_model="numpy")
def absorb_seeds(seeds: np.ndarray, normals: np.ndarray, order: np.ndarray, reach_m: float,
                 half_spacing_m: float) -> np.ndarray:
    """Greedy suppression of the seeds (S, 2) with unit normals (S, 2): in ``order``, a seed
    not yet taken is kept and takes every seed within ``reach_m`` of it that is within
    ``half_spacing_m`` of it along its boundary (the direction normal to its normal). Returns
    the kept seeds in the order they were kept."""
    n = len(seeds)
    kept = np.empty(n, dtype=np.int64)
    if n == 0:
        return kept
    # seeds bucketed on a grid of the reach, so each looks only at its 3 x 3 buckets
    _, _, bx, by, nbx, nby, by_bucket, offsets = _buckets(seeds, reach_m)
    taken = np.zeros(n, dtype=np.bool_)
    reach2 = reach_m * reach_m
    count = 0
    for i in order:
        if taken[i]:
            continue
        kept[count] = i
        count += 1
        taken[i] = True
        tx, ty = -normals[i, 1], normals[i, 0]  # along the boundary at seed i
        for a in range(max(bx[i] - 1, 0), min(bx[i] + 2, nbx)):
            for b in range(max(by[i] - 1, 0), min(by[i] + 2, nby)):
                for t in range(offsets[a * nby + b], offsets[a * nby + b + 1]):
                    j = by_bucket[t]
                    dx, dy = seeds[j, 0] - seeds[i, 0], seeds[j, 1] - seeds[i, 1]
                    if dx * dx + dy * dy <= reach2 and abs(dx * tx + dy * ty) <= half_spacing_m:
                        taken[j] = True
    return kept[:count]


@njit(cache=True, error_model="numpy")
def _weighted_mean(a: np.ndarray, w: np.ndarray, mask: np.ndarray, side: bool) -> float:
    num = 0.0
    den = 0.0
    for c in range(len(a)):
        if mask[c] == side:
            num += w[c] * a[c]
            den += w[c]
    return num / den


@njit(cache=True, error_model="numpy")
def two_boundaries(a_m: np.ndarray, info: np.ndarray, count: np.ndarray,
                   point_var_m2: np.ndarray, tol_m: float, max_iter: int) -> np.ndarray:
    """Responsibilities (C, 2) of a two-component 1-D mixture fitted by EM from the weighted
    two-means cut; an empty (0, 2) array when the cut leaves one side empty."""
    n = len(a_m)
    none = np.zeros((0, 2))
    cut = np.sum(info * a_m) / np.sum(info)
    low = a_m < cut
    for _ in range(20):  # weighted two-means: the cut halfway between the sides' means
        low = a_m < cut
        n_low = np.sum(low)
        if n_low == 0 or n_low == n:
            return none
        new = 0.5 * (_weighted_mean(a_m, info, low, True) +
                     _weighted_mean(a_m, info, low, False))
        if abs(new - cut) < tol_m:
            break
        cut = new
    low = a_m < cut
    n_low = np.sum(low)
    if n_low == 0 or n_low == n:
        return none
    mu = np.array([_weighted_mean(a_m, info, low, True), _weighted_mean(a_m, info, low, False)])
    total = np.sum(count)
    pi = np.array([np.sum(count * low), np.sum(count * ~low)]) / total
    resp = np.zeros((n, 2))
    for c in range(n):
        resp[c, 0 if low[c] else 1] = 1.0
    for _ in range(max_iter):
        log_pi0, log_pi1 = math.log(pi[0]) if pi[0] > 0 else -np.inf, \
            math.log(pi[1]) if pi[1] > 0 else -np.inf
        num0 = den0 = num1 = den1 = p0 = p1 = 0.0
        for c in range(n):
            l0 = -0.5 * (a_m[c] - mu[0]) ** 2 / point_var_m2[c] + log_pi0
            l1 = -0.5 * (a_m[c] - mu[1]) ** 2 / point_var_m2[c] + log_pi1
            top = max(l0, l1)
            e0, e1 = math.exp(l0 - top), math.exp(l1 - top)
            r0, r1 = e0 / (e0 + e1), e1 / (e0 + e1)
            resp[c, 0], resp[c, 1] = r0, r1
            num0 += r0 * info[c] * a_m[c]
            den0 += r0 * info[c]
            num1 += r1 * info[c] * a_m[c]
            den1 += r1 * info[c]
            p0 += r0 * count[c]
            p1 += r1 * count[c]
        new0, new1 = num0 / den0, num1 / den1
        pi[0], pi[1] = p0 / total, p1 / total
        moved = max(abs(new0 - mu[0]), abs(new1 - mu[1]))
        mu[0], mu[1] = new0, new1
        if moved < tol_m or pi[0] <= 0.0 or pi[1] <= 0.0:
            break
    return resp


@njit(cache=True, error_model="numpy", inline="always")
def _assign_cost(z: np.ndarray, point_var: np.ndarray, centres: np.ndarray,
                 normals: np.ndarray, i: int, j: int, half_spacing_m: float,
                 across_weight: float) -> float:
    """(along / half_spacing)^2 + across_weight (across / s_c)^2 of cell i to centre j."""
    dx, dy = z[i, 0] - centres[j, 0], z[i, 1] - centres[j, 1]
    along = dx * -normals[j, 1] + dy * normals[j, 0]
    across = dx * normals[j, 0] + dy * normals[j, 1]
    return (along / half_spacing_m) ** 2 + across_weight * across ** 2 / point_var[i]


@njit(cache=True, error_model="numpy")
def assign_cells(z: np.ndarray, point_var: np.ndarray, centres: np.ndarray, normals: np.ndarray,
                 gate_chi2: float, half_spacing_m: float, across_weight: float,
                 candidates: int) -> np.ndarray:
    """The centre (index into ``centres`` (C, 2)) each cell ``z`` (N, 2) joins, -1 for none.

    A centre is a candidate if it is among the ``candidates`` nearest to the cell and passes
    the gate |z - x|^2 / s_c^2 < gate_chi2; the candidate of least
    (along / half_spacing)^2 + across_weight (across / s_c)^2 is chosen (the nearer on a tie).
    """
    n = len(z)
    chosen = np.full(n, -1, dtype=np.int64)
    if len(centres) == 0:
        return chosen
    # centres bucketed on a grid of the widest gate, so a cell looks only at its 3 x 3 buckets
    bucket_m = math.sqrt(gate_chi2 * np.max(point_var))
    lo_x, lo_y, _, _, nbx, nby, order, offsets = _buckets(centres, bucket_m)
    cand_d2 = np.empty(len(centres))
    cand_j = np.empty(len(centres), dtype=np.int64)
    for i in range(n):
        gate_d2 = gate_chi2 * point_var[i]
        ci = int(math.floor((z[i, 0] - lo_x) / bucket_m))
        cj = int(math.floor((z[i, 1] - lo_y) / bucket_m))
        m = 0
        for a in range(max(ci - 1, 0), min(ci + 2, nbx)):
            for b in range(max(cj - 1, 0), min(cj + 2, nby)):
                for t in range(offsets[a * nby + b], offsets[a * nby + b + 1]):
                    j = order[t]
                    dx, dy = z[i, 0] - centres[j, 0], z[i, 1] - centres[j, 1]
                    d2 = dx * dx + dy * dy
                    if d2 < gate_d2:
                        cand_d2[m], cand_j[m] = d2, j
                        m += 1
        if m == 0:
            continue
        best_cost = np.inf
        if m <= candidates:
            # all of them are candidates: the least cost, on a tie the nearer (then the first
            # found), as the loop in order of distance below picks it, without the sort
            best_d2 = np.inf
            for t in range(m):
                j = cand_j[t]
                cost = _assign_cost(z, point_var, centres, normals, i, j, half_spacing_m,
                                    across_weight)
                if cost < best_cost or (cost == best_cost and cand_d2[t] < best_d2):
                    best_cost, best_d2, chosen[i] = cost, cand_d2[t], j
            continue
        by_distance = np.argsort(cand_d2[:m], kind="mergesort")[:candidates]
        for t in by_distance:
            j = cand_j[t]
            cost = _assign_cost(z, point_var, centres, normals, i, j, half_spacing_m,
                                across_weight)
            if cost < best_cost:
                best_cost, chosen[i] = cost, j
    return chosen


@njit(cache=True, error_model="numpy")
def accumulate_scan(rows: np.ndarray, inverse: np.ndarray, pts: np.ndarray, w: float, bit: int,
                    scan_key: np.ndarray, sigma_m: float, info: np.ndarray,
                    weighted: np.ndarray, count: np.ndarray, sources: np.ndarray,
                    last_key: np.ndarray, last_z: np.ndarray, last_sigma: np.ndarray) -> None:
    """Add one scan to its cells, in place. Point p of ``pts`` (P, 2) goes to row
    ``rows[inverse[p]]``; point by point, in order (the same sums as ``np.add.at``):
    ``info`` += w, ``weighted`` += z w, ``count`` += 1. Each cell's ``sources`` gets ``bit``; a
    cell whose ``last_key`` (-sigma, stamp, seq) ``scan_key`` is lexicographically greater
    than takes the scan's key, the mean of the scan's points in it (``last_z``) and
    ``sigma_m``."""
    n_cells = len(rows)
    mean = np.zeros((n_cells, 2))
    n = np.zeros(n_cells, dtype=np.int64)
    for p in range(len(pts)):
        u = inverse[p]
        r = rows[u]
        info[r] += w
        weighted[r, 0] += pts[p, 0] * w
        weighted[r, 1] += pts[p, 1] * w
        count[r] += 1
        mean[u, 0] += pts[p, 0]
        mean[u, 1] += pts[p, 1]
        n[u] += 1
    for u in range(n_cells):
        r = rows[u]
        sources[r] |= bit
        greater = False
        for j in range(3):
            if scan_key[j] > last_key[r, j]:
                greater = True
                break
            if not scan_key[j] == last_key[r, j]:
                break
        if greater:
            last_key[r, 0], last_key[r, 1], last_key[r, 2] = scan_key[0], scan_key[1], scan_key[2]
            last_z[r, 0] = mean[u, 0] / n[u]
            last_z[r, 1] = mean[u, 1] / n[u]
            last_sigma[r] = sigma_m


def warm_up() -> None:
    """Load (or compile, the first time on a machine) every kernel, so that the first map a
    process extracts does not pay for it."""
    z = np.array([[0.0, 0.0], [0.05, 0.0], [0.1, 0.0], [0.15, 0.0]])
    ones = np.ones(len(z))
    grid = np.arange(len(z), dtype=np.int64).reshape(-1, 1)
    seeds, normals, density = ridge_shift(z.copy(), z, ones, ones, grid,
                                          np.zeros(2, dtype=np.int64), 0.05, 0.1, 1.0, 2.0,
                                          1e-4, 2)
    ridge_shift_some(z.copy(), z, ones, ones, grid, np.zeros(2, dtype=np.int64), 0.05, 0.1,
                     1.0, 2.0, 1e-4, 2, np.ones(len(z), dtype=np.bool_))
    absorb_seeds(seeds, normals, np.argsort(-density), 0.1, 0.05)
    assign_cells(z, ones, seeds, normals, 9.0, 0.05, 0.1, 8)
    two_boundaries(z[:, 0].copy(), ones, ones, ones, 1e-4, 10)
    rows = np.arange(len(z), dtype=np.int64)
    accumulate_scan(rows, rows, z, 1.0, 1, np.zeros(3), 1.0, np.zeros(len(z)),
                    np.zeros((len(z), 2)), np.zeros(len(z), dtype=np.int64),
                    np.zeros(len(z), dtype=np.int64), np.full((len(z), 3), -np.inf),
                    np.zeros((len(z), 2)), np.zeros(len(z)))
