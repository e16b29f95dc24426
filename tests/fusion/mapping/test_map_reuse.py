"""The fast paths of the fused map give the same numbers, bit for bit, as the plain ones: the
compiled scan accumulation, the reuse of unchanged seeds of the ridge shift, the batched filterpy
update, the grid order and the candidate choice without a sort."""

from __future__ import annotations

import numpy as np

from fusion.mapping.kernels import accumulate_scan, assign_cells, ridge_shift, ridge_shift_some
from fusion.mapping.obstacle_map import ObstacleMap
from fusion.mapping.config import MapConfig
from fusion.mapping.features import feature_estimate, feature_estimates
from fusion.mapping.grouping import ridge_modes
from fusion.mapping.policy import Policy
from vehicles.sensors import Scan


def _bits_equal(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_accumulate_scan_matches_add_at_point_by_point():
    rng = np.random.default_rng(1)
    n_rows, n_pts = 12, 40
    info0 = rng.random(n_rows)
    weighted0 = rng.normal(size=(n_rows, 2))
    count0 = rng.integers(0, 5, n_rows)
    last_key0 = np.full((n_rows, 3), -np.inf)
    last_key0[:4] = [[-0.05, 3.0, 1], [-0.05, 9.0, 1], [-0.15, 1.0, 1], [-0.05, 5.0, 7]]
    rows = rng.permutation(n_rows)[:8].astype(np.int64)
    inverse = np.concatenate([np.arange(8), rng.integers(0, 8, n_pts - 8)]).astype(np.int64)
    pts = rng.normal(size=(n_pts, 2))
    w = 1.0 / 0.05 ** 2
    key = np.array([-0.05, 5.0, 3.0])
    info, weighted, count = info0.copy(), weighted0.copy(), count0.copy()
    sources, last_key = np.zeros(n_rows, dtype=np.int64), last_key0.copy()
    last_z, last_sigma = np.zeros((n_rows, 2)), np.zeros(n_rows)
    accumulate_scan(rows, inverse, pts, w, 2, key, 0.05, info, weighted, count, sources,
                    last_key, last_z, last_sigma)
    ref_info, ref_w, ref_n = info0.copy(), weighted0.copy(), count0.copy()
    np.add.at(ref_info, rows[inverse], w)
    np.add.at(ref_w, rows[inverse], pts * w)
    np.add.at(ref_n, rows[inverse], 1)
    mean = np.zeros((8, 2))
    np.add.at(mean, inverse, pts)
    mean /= np.bincount(inverse, minlength=8)[:, None]
    assert _bits_equal(info, ref_info) and _bits_equal(weighted, ref_w)
    assert (count == ref_n).all()
    assert (sources[rows] == 2).all() and (np.delete(sources, rows) == 0).all()
    for u, r in enumerate(rows):
        newer = tuple(key) > tuple(last_key0[r])
        assert _bits_equal(last_key[r], key if newer else last_key0[r])
        assert _bits_equal(last_z[r], mean[u] if newer else [0.0, 0.0])
        assert last_sigma[r] == (0.05 if newer else 0.0)


def _squares(rng, n=300):
    z = np.column_stack([rng.uniform(0, 2, n), 1.0 + 0.05 * rng.normal(size=n)])
    keys = np.floor(z / 0.1).astype(np.int64)
    _, first = np.unique(keys[:, 0] * 1000 + keys[:, 1], return_index=True)
    z, keys = z[first], keys[first]
    origin = keys.min(axis=0)
    grid = np.full(tuple(keys.max(axis=0) - origin + 1), -1, dtype=np.int64)
    grid[tuple((keys - origin).T)] = np.arange(len(keys))
    return z, keys, grid, origin


def test_ridge_shift_some_is_ridge_shift_for_the_seeds_it_moves():
    rng = np.random.default_rng(2)
    z, keys, grid, origin = _squares(rng)
    info, var = rng.uniform(50, 400, len(z)), np.full(len(z), 0.05 ** 2)
    args = (z, info, var, grid, origin, 0.1, 0.1, 1.0, 1.0, 1e-4, 20)
    out, normals, density = ridge_shift(z.copy(), *args)
    todo = rng.random(len(z)) < 0.5
    out2, normals2, density2, box = ridge_shift_some(z.copy(), *args, todo)
    assert _bits_equal(out2[todo], out[todo]) and _bits_equal(normals2[todo], normals[todo])
    assert _bits_equal(density2[todo], density[todo])
    assert _bits_equal(out2[~todo], z[~todo]) and (density2[~todo] == 0).all()
    # each moved seed's box holds its own square and the squares within reach of it
    sq = np.floor(z[todo] / 0.1).astype(np.int64)
    b = box[todo]
    assert ((b[:, 0] <= sq[:, 0] - 1) & (sq[:, 0] + 1 <= b[:, 1])).all()
    assert ((b[:, 2] <= sq[:, 1] - 1) & (sq[:, 1] + 1 <= b[:, 3])).all()


def test_ridge_modes_reusing_seeds_gives_the_same_centres():
    rng = np.random.default_rng(3)
    memo = {}
    n = 0
    z = np.zeros((0, 2))
    for step in range(6):
        # a wall seen a bit more each time: some squares change, some appear, most stay
        new = np.column_stack([rng.uniform(0, 1 + 0.3 * step, 60),
                               2.0 + 0.05 * rng.normal(size=60)])
        z = np.vstack([z, new]) if step < 3 else np.vstack([z[:n - 20], new])
        n = len(z)
        info = np.full(n, 400.0)
        info[::7] *= 1 + 0.1 * step
        var = np.full(n, 0.05 ** 2)
        fresh = ridge_modes(z, info, var, MapConfig())
        reused = ridge_modes(z, info, var, MapConfig(), memo=memo)
        assert _bits_equal(fresh[0], reused[0]) and _bits_equal(fresh[1], reused[1])
    assert memo["squares"] is not None


def test_batched_filterpy_update_matches_one_update_per_feature():
    rng = np.random.default_rng(4)
    n = 11
    z0, z = rng.normal(size=(n, 2)) * 5, rng.normal(size=(n, 2)) * 5
    r0, r = rng.uniform(1e-4, 0.05, n), rng.uniform(1e-5, 0.03, n)
    xs, ps = feature_estimates(z0, r0, z, r)
    for k in range(n):
        x, p = feature_estimate(z0[k], r0[k], z[k], r[k])
        assert _bits_equal(xs[k], x) and _bits_equal(ps[k], p)



def _assign_reference(z, var, centres, normals, gate, half, across_w, candidates):
    chosen = np.full(len(z), -1)
    for i in range(len(z)):
        d2 = ((z[i] - centres) ** 2).sum(axis=1)
        cand = np.flatnonzero(d2 < gate * var[i])
        if not len(cand):
            continue
        best = np.inf
        for j in cand[np.argsort(d2[cand], kind="stable")][:candidates]:
            dx, dy = z[i] - centres[j]
            along = dx * -normals[j, 1] + dy * normals[j, 0]
            across = dx * normals[j, 0] + dy * normals[j, 1]
            cost = (along / half) ** 2 + across_w * across ** 2 / var[i]
            if cost < best:
                best, chosen[i] = cost, j
    return chosen


def test_assign_cells_matches_the_sorted_choice_with_ties():
    rng = np.random.default_rng(6)
    # centres on a lattice, cells on it too: many equal costs and distances
    centres = np.array([[0.05 * i, 0.05 * j] for i in range(8) for j in range(3)], dtype=float)
    normals = np.tile([0.0, 1.0], (len(centres), 1))
    z = np.vstack([centres[rng.integers(0, len(centres), 40)] + 0.025,
                   rng.uniform(0, 0.4, (80, 2))])
    var = np.full(len(z), 0.03 ** 2)
    for candidates in (1, 3, 8, 30):
        got = assign_cells(z, var, centres, normals, 9.21, 0.05, 0.1, candidates)
        ref = _assign_reference(z, var, centres, normals, 9.21, 0.05, 0.1, candidates)
        assert (got == ref).all()


def test_map_read_often_equals_map_read_once_bit_for_bit():
    rng = np.random.default_rng(7)
    truth = np.column_stack([np.linspace(0, 3, 120), np.full(120, 1.5)])
    scans = [Scan("uav" if i % 2 else "ugv", "s", i, float(i), (0, 0, 0, 0),
                  0.15 if i % 2 else 0.05,
                  truth[(i * 7) % 80:(i * 7) % 80 + 40] + rng.normal(0, 0.15 if i % 2 else 0.05,
                                                                     (40, 2)))
             for i in range(24)]
    for policy in Policy:
        often, once = ObstacleMap(policy), ObstacleMap(policy)
        for s in scans:
            often.apply(s)
            often.points()
            once.apply(s)
        a, b = often.points(), once.points()
        assert _bits_equal(a[0], b[0]) and _bits_equal(a[1], b[1])
        assert [(f.count, f.sources) for f in often.features()] == \
            [(f.count, f.sources) for f in once.features()]
