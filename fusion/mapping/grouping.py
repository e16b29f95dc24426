"""How the obstacle map groups its cells into features (steps 2a-2c of
:mod:`fusion.mapping.obstacle_map`): ridge modes by constrained mean shift, the association of
cells to centres (K2), and a feature holding two boundaries split by a two-component mixture."""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import maximum_filter

from fusion.mapping.kernels import (absorb_seeds, assign_cells, ridge_shift, ridge_shift_some,
                                    two_boundaries)
from fusion.mapping.cells import packed_keys
from fusion.mapping.config import KERNEL_REACH, KERNEL_SCALE, RIDGE_GAIN, RIDGE_TOL, SEED_FRACTION, MapConfig
from fusion.mapping.features import Ragged

def ridge_modes(z: np.ndarray, info: np.ndarray, point_var: np.ndarray,
                config: MapConfig, iterations: int = 20, memo: dict | None = None
                ) -> np.ndarray:
    """Feature centres on the ridge of measurement density, ``feature_spacing_m`` apart.

    Subspace-constrained mean shift: seeds (one per ``feature_spacing_m`` square of cells) move
    only across the local direction of the boundary, by the mean-shift vector (RIDGE_GAIN 1)
    m(x) - x, m(x) = sum_c w_c K_c(x) z_c / sum_c w_c K_c(x), K_c(x) = exp(-|z_c - x|^2 / 2 s_c^2),
    projected on the eigenvector of the smallest eigenvalue of the kernel-weighted covariance
    about m(x) (the normal of the boundary), so a noise band collapses onto its boundary line
    and the seeds keep their place along it (:func:`fusion.mapping.kernels.ridge_shift`). Seeds that
    end closer than the spacing merge.

    With a ``memo`` (a dict kept between calls), a seed none of whose squares in reach changed
    since the last call keeps its last result instead of being moved again (the same numbers).
    """
    reach = KERNEL_REACH * KERNEL_SCALE * math.sqrt(float(point_var.max()))
    # the density is sampled on squares of the spacing (each at the information-weighted mean
    # of its cells); every square holding enough information seeds one centre (the fringes of
    # a noise band seed nothing: their neighbours reach the same ridge)
    coarse = np.floor(z / config.feature_spacing_m).astype(np.int64)
    packed = packed_keys(coarse)
    _, first, inverse = np.unique(packed, return_index=True, return_inverse=True)
    keys = coarse[first]
    inverse = inverse.reshape(-1)
    info_sq = np.bincount(inverse, weights=info)
    z_sq = np.column_stack([np.bincount(inverse, weights=info * z[:, j]) for j in (0, 1)])
    z_sq /= info_sq[:, None]
    var_sq = np.bincount(inverse, weights=info * point_var) / info_sq
    z, info, point_var = z_sq, info_sq, var_sq
    # each square's index on a dense grid of squares, for the neighbour search of the shift
    grid_origin = keys.min(axis=0)
    grid = np.full(tuple(keys.max(axis=0) - grid_origin + 1), -1, dtype=np.int64)
    grid[tuple((keys - grid_origin).T)] = np.arange(len(keys))
    # a square seeds when it holds SEED_FRACTION of the most measurements of a square within
    # the kernel's reach: the core of its own noise band, whatever the sensor (a threshold on
    # the whole map's information would leave a UAV-only wall unseeded, unmapped, once the
    # UGV's 9-times-finer points elsewhere set it)
    count_sq = info * point_var  # sum(1/s^2) * n / sum(1/s^2) = n
    dense = np.zeros(grid.shape)
    dense[tuple((keys - grid_origin).T)] = count_sq
    span = 2 * math.ceil(reach / config.feature_spacing_m) + 1
    local_max = maximum_filter(dense, size=span, mode="constant")[tuple((keys - grid_origin).T)]
    is_seed = count_sq >= SEED_FRACTION * local_max
    seeds = z[is_seed]
    if memo is None:
        seeds, normals, density = ridge_shift(
            seeds, z, info, point_var, grid, grid_origin, config.feature_spacing_m, reach,
            KERNEL_SCALE, RIDGE_GAIN, RIDGE_TOL * config.feature_spacing_m, iterations)
    else:
        seeds, normals, density = _ridge_shift_reusing(
            memo, packed[first], keys, z, info, point_var, is_seed, grid, grid_origin, reach,
            config, iterations)
    # densest first, a kept seed absorbs the seeds within half the spacing along the boundary
    # and within the noise band across it (seeds that had not yet reached the ridge)
    order = np.lexsort((seeds[:, 1], seeds[:, 0], -density))
    keep = absorb_seeds(seeds, normals, order, reach, 0.5 * config.feature_spacing_m)
    return seeds[keep], normals[keep]


def _ridge_shift_reusing(memo: dict, sq_packed: np.ndarray, keys: np.ndarray, z: np.ndarray,
                         info: np.ndarray, point_var: np.ndarray, is_seed: np.ndarray,
                         grid: np.ndarray, grid_origin: np.ndarray, reach: float,
                         config: MapConfig, iterations: int):
    """:func:`fusion.mapping.kernels.ridge_shift` of the seeds ``z[is_seed]``, reusing from ``memo``
    the result of every seed that starts where it did at the last call and none of whose
    squares (the box it looked at) has changed, appeared or vanished since. ``sq_packed`` (Q,)
    are the squares' ascending packed keys, ``keys`` (Q, 2) their indices."""
    params = (reach, config.feature_spacing_m, KERNEL_SCALE, RIDGE_GAIN, RIDGE_TOL, iterations)
    values = np.column_stack([z, info, point_var]).view(np.int64)  # compared bit for bit
    n_seeds = int(is_seed.sum())
    todo = np.ones(n_seeds, dtype=bool)
    seed_rows = np.flatnonzero(is_seed)
    prev = memo.get("squares")
    if prev is not None and memo.get("params") == params and len(prev[0]):
        prev_packed, prev_keys, prev_values, prev_seeds = prev
        # squares that changed, appeared or vanished, on a grid over old and new squares
        pos = np.minimum(np.searchsorted(prev_packed, sq_packed), len(prev_packed) - 1)
        same = (prev_packed[pos] == sq_packed) & np.all(prev_values[pos] == values, axis=1)
        still = np.zeros(len(prev_packed), dtype=bool)
        still[pos[prev_packed[pos] == sq_packed]] = True
        dirty = np.concatenate([keys[~same], prev_keys[~still]])
        lo = np.minimum(keys.min(axis=0), prev_keys.min(axis=0))
        hi = np.maximum(keys.max(axis=0), prev_keys.max(axis=0))
        counts = np.zeros(tuple(hi - lo + 2), dtype=np.int64)  # counts[1 + i, 1 + j]
        counts[tuple((dirty - lo + 1).T)] = 1  # each a distinct square
        summed = counts.cumsum(axis=0).cumsum(axis=1)
        # the seeds that were seeds last time too, from the same start
        p_packed, p_start, p_out, p_normals, p_density, p_box = prev_seeds
        sp = sq_packed[seed_rows]
        at = np.minimum(np.searchsorted(p_packed, sp), max(len(p_packed) - 1, 0))
        if len(p_packed):
            was = (p_packed[at] == sp) & \
                np.all(p_start[at].view(np.int64) == z[seed_rows].view(np.int64), axis=1)
            box = p_box[at]
            i0 = np.clip(box[:, 0] - lo[0], 0, hi[0] - lo[0] + 1)
            i1 = np.clip(box[:, 1] - lo[0] + 1, 0, hi[0] - lo[0] + 1)
            j0 = np.clip(box[:, 2] - lo[1], 0, hi[1] - lo[1] + 1)
            j1 = np.clip(box[:, 3] - lo[1] + 1, 0, hi[1] - lo[1] + 1)
            n_dirty = summed[i1, j1] - summed[i0, j1] - summed[i1, j0] + summed[i0, j0]
            todo = ~(was & (n_dirty == 0))
    out, normals, density, box = ridge_shift_some(
        z[seed_rows], z, info, point_var, grid, grid_origin, config.feature_spacing_m, reach,
        KERNEL_SCALE, RIDGE_GAIN, RIDGE_TOL * config.feature_spacing_m, iterations, todo)
    if not todo.all():
        kept = ~todo
        out[kept], normals[kept], density[kept] = p_out[at[kept]], p_normals[at[kept]], \
            p_density[at[kept]]
        box[kept] = p_box[at[kept]]
    memo["params"] = params
    memo["squares"] = (sq_packed, keys, values,
                       (sq_packed[seed_rows], z[seed_rows], out, normals, density, box))
    return out, normals, density


def assign_cells_to_centres(z: np.ndarray, point_var: np.ndarray, centres: np.ndarray, normals: np.ndarray,
            config: MapConfig, candidates: int = 8) -> tuple["Ragged", np.ndarray]:
    """Each cell (pseudo-measurement z) to a feature centre that passes the gate

        d^2 = |z - x|^2 / sigma_c^2 < gate                                            (K2)

    (sigma_c the cell's per-point sensor sigma): among the centres that pass, the nearest
    *along* the boundary, cost (along / (spacing / 2))^2 + ACROSS_WEIGHT (across / sigma_c)^2
    (the distance across is mostly the measurement error, and choosing by it would bias every
    feature toward its own side of the noise band; it only breaks ties where two boundaries
    meet). A cell that no centre takes starts its own feature. Returns the member cells of each
    feature (each with weight 1) and the centre each came from (-1: none), in a fixed order.
    """
    chosen = assign_cells(z, point_var, centres, normals, config.gate_chi2,
                          0.5 * config.feature_spacing_m, ACROSS_WEIGHT, candidates)
    gated = chosen >= 0
    taken = np.flatnonzero(gated)
    taken = taken[np.argsort(chosen[taken], kind="stable")]  # by centre, cells in grid order
    owner, sizes = np.unique(chosen[taken], return_counts=True)
    alone = np.flatnonzero(~gated)
    return Ragged(np.concatenate([taken, alone]), np.ones(len(taken) + len(alone)),
                  np.concatenate([sizes, np.ones(len(alone), dtype=np.int64)])), \
        np.concatenate([owner, np.full(len(alone), -1, dtype=np.int64)])


#: in choosing among the centres that pass the gate, the weight of the distance across the
#: boundary against the distance along it (a tie-breaker where two boundaries meet)
ACROSS_WEIGHT = 0.1

#: A feature whose cells scatter across the boundary this many times more than their noise
#: explains holds two boundaries (the two sides of a thin obstacle, or a corner): it is split.
SPLIT_RATIO = 2.0
#: the two-boundary mixture fit stops when neither boundary moves more than this (m)
MIXTURE_TOL_M = 1e-4
MIXTURE_MAX_ITER = 100
#: a cell holding less than this share of a boundary's responsibility is left out of it
MIN_RESPONSIBILITY = 1e-3


def split_mixed(groups: "Ragged", owner: np.ndarray, z: np.ndarray, info: np.ndarray,
                 count: np.ndarray, point_var: np.ndarray, normals: np.ndarray) -> "Ragged":
    """Split the features that mix two boundaries; returns each feature's cells and the weight
    (responsibility, 0..1] each cell's information carries in it.

    Across the boundary (along the centre's normal) a feature's cells should scatter as their
    noise says: NIS = sum_c I_c (a_c - a_bar)^2 ~ chi-square(points - 1) (a cell holds points
    that fell at about the same place, so each point adds one degree). When NIS exceeds
    SPLIT_RATIO times its degrees of freedom, the cells are shared between two boundaries by
    :func:`_two_boundaries`, so that the noise band of each is not cut off where they overlap.
    """
    flat, sizes, starts = groups.cells, groups.sizes, groups.starts
    n_groups = len(sizes)
    gid = np.repeat(np.arange(n_groups), sizes)
    a = np.einsum("ij,ij->i", z[flat], normals[np.maximum(owner, 0)][gid])
    w = info[flat]
    w_sum = np.bincount(gid, weights=w, minlength=n_groups)
    a_bar = np.bincount(gid, weights=w * a, minlength=n_groups) / w_sum
    nis = np.bincount(gid, weights=w * (a - a_bar[gid]) ** 2, minlength=n_groups)
    dof = np.bincount(gid, weights=count[flat], minlength=n_groups) - 1
    mixed = np.flatnonzero((owner >= 0) & (sizes >= 4) & (nis > SPLIT_RATIO * dof))
    # the groups between mixed ones are kept whole; each mixed one becomes two shared ones
    cells, weights, new_sizes = [], [], []
    done = 0
    for g in mixed:
        lo, hi = starts[g], starts[g] + sizes[g]
        resp = _two_boundaries(a[lo:hi], w[lo:hi], count[flat[lo:hi]].astype(float),
                               point_var[flat[lo:hi]])
        if resp is None:
            continue
        cells.append(flat[starts[done]:lo] if done < g else flat[:0])
        weights.append(groups.weights[starts[done]:lo] if done < g else groups.weights[:0])
        new_sizes.append(sizes[done:g])
        for k in (0, 1):
            keep = resp[:, k] > MIN_RESPONSIBILITY
            cells.append(flat[lo:hi][keep])
            weights.append(resp[keep, k])
            new_sizes.append(np.array([int(keep.sum())]))
        done = g + 1
    if done == 0:
        return groups
    cells.append(flat[starts[done]:] if done < n_groups else flat[:0])
    weights.append(groups.weights[starts[done]:] if done < n_groups else groups.weights[:0])
    new_sizes.append(sizes[done:])
    return Ragged(np.concatenate(cells), np.concatenate(weights), np.concatenate(new_sizes))


def _two_boundaries(a_m: np.ndarray, info: np.ndarray, count: np.ndarray,
                    point_var_m2: np.ndarray) -> np.ndarray | None:
    """Responsibilities (C, 2) of two boundaries across which cells at offsets ``a_m`` (C,)
    scatter, or None if a two-means cut leaves one side empty.

    A 1-D Gaussian mixture of known noise (each cell's per-point variance s_c^2), fitted by EM
    from the two-means cut:

        r_ck = pi_k N(a_c; mu_k, s_c^2) / sum_j pi_j N(a_c; mu_j, s_c^2)          (E step)
        mu_k = sum_c r_ck I_c a_c / sum_c r_ck I_c,  pi_k = sum_c r_ck n_c / sum_c n_c  (M)

    (I_c the cell's information, n_c its point count).
    """
    resp = two_boundaries(np.asarray(a_m, dtype=float), np.asarray(info, dtype=float),
                          np.asarray(count, dtype=float), np.asarray(point_var_m2, dtype=float),
                          MIXTURE_TOL_M, MIXTURE_MAX_ITER)
    return resp if len(resp) else None
