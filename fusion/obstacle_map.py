"""The fused obstacle map: measured boundary points of both vehicles merged into point features
with covariances (filterpy Kalman filters), and the paper's "last measurement only" rule as a
second policy on identical inputs.

Model. An obstacle feature is a static point of an obstacle boundary, x in R^2, observed directly:
z = x + v, v ~ N(0, R), R = sigma^2 I of the sensor that measured it (H = I, F = I, Q = 0).
For this model the Kalman update after n measurements is the information-weighted mean:

    P^-1 = sum_i R_i^-1,        x = P sum_i R_i^-1 z_i                          (K1)

which is what one filterpy Kalman ``update`` per measurement computes, in any order.

Pipeline, so that the map is a function of the *set* of scans applied (duplicates and order do
not matter):

1. ``apply(scan)`` bins each measured point into a fixed grid cell of ``cell_m`` and adds its
   information to the cell: I_c += 1/sigma^2, w_c += z/sigma^2, n_c += 1 (K1 is a sum, so this
   commutes). The "last" policy keeps, per cell, the measurement of the most accurate sensor and,
   among those, the latest (paper Section V).
2. ``features()`` turns the cells into features, in a fixed order:
   a. centres on the ridge of measurement density (subspace-constrained mean shift: seeds
      move only across the boundary), ``feature_spacing_m`` apart along it;
   b. each cell's pseudo-measurement z_c = w_c / I_c joins a centre whose gate it passes,

          d^2 = |z_c - x|^2 / sigma_c^2  <  gate (chi-square, 2 dof)              (K2)

      (sigma_c its points' sensor sigma), the one nearest along the boundary; a cell no centre
      takes starts a feature of its own;
   c. a feature whose cells scatter across the boundary more than their noise explains holds
      two boundaries: its cells are shared between the two by a two-component mixture fit
      across the boundary (EM), each cell's information weighted by its responsibility, so
      neither noise band is cut off where they overlap;
   d. a feature is published once it holds ``min_count`` measurements and its sigma is down to
      ``max_sigma_m``; its estimate and covariance are filterpy's Kalman update of the
      information of its cells, each weighted by its responsibility (K1);
   e. the published covariance adds a bias allowance to the Kalman one:

          P = P_K + (b sigma_s)^2 I                                              (K3)

      sigma_s the mean sigma of its measurements, each weighted as its estimate weighs it
      (1 / sigma^2: the finest sensor's where it dominates, more where a coarser one's
      measurements, and their bias, carry weight), b ``bias_fraction``. Where the noise bands
      of several boundaries overlap (a wall's end, a thin wall, a corner) the ridge and the
      association settle a fraction of sigma_s off the true boundary, which P_K, shrinking as
      sigma_s / sqrt(n), does not know: measured in the fusion bench, up to 1.3 sigma_s inside
      for the UAV (0.20 m of its 0.15 m) and 0.02 sigma_s for the UGV. With b = 0.4 the
      C-space's k = 3 sigma_f covers 1.2 sigma_s of it, so its margin need not (``bench
      fusion`` prints the bias against both covariances).

Free space. A ray sensor's scan (its ``view``: the UGV's) also says where it saw nothing: the
cells its rays crossed before their first hit (:func:`~vehicles.sensors.seen_free`). Each scan
adds one *look* to every cell it saw free. A cell whose measurements are all of sensors coarser
than ``clear_ratio`` times the finest that looked at it, and that such a sensor saw free in
``free_looks`` scans, is *cleared*: its measurements are left out of the features (the UAV's
noise, or a bias of its overlapping bands, where the UGV sees open ground). A point the finer
sensor measures there later keeps the cell. Looks are counts, so the map stays a function of
the set of scans. The "last" policy, the paper's rule, keeps every cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from filterpy.kalman import update as kalman_update
from scipy.ndimage import maximum_filter
from scipy.spatial import cKDTree
from shapely.geometry import Point
from shapely.ops import unary_union

from fusion.policy import Policy
from fusion.kernels import (absorb_seeds, accumulate_scan, assign_cells, ridge_shift,
                            ridge_shift_some, two_boundaries)
from fusion.cells import Cells, grid_order, packed_keys
from vehicles.sensors import Scan, seen_free

CHI2_2DOF_99 = 9.210340371976184
#: mean-shift kernel width as a fraction of the sensor sigma
KERNEL_SCALE = 1.0
#: squares of the seed grid with less than this fraction of the most measurements of a square
#: within the kernel's reach seed no feature centre
SEED_FRACTION = 0.25
#: the kernel is summed out to this many kernel widths
KERNEL_REACH = 2.0
#: the mean-shift step is this many times the mean-shift vector. Across a lone Gaussian noise
#: band of the kernel's width twice the vector is the whole way to the ridge, but where the bands
#: of two boundaries overlap (thin walls, their ends) the longer step settles elsewhere: with 2
#: one scenario of the planners' benchmark had the rover touch the end of a 0.3 m wall
RIDGE_GAIN = 1.0
#: a seed has converged when its step is below this fraction of the feature spacing
RIDGE_TOL = 1e-3


@dataclass(frozen=True)
class MapConfig:
    cell_m: float = 0.05
    gate_chi2: float = CHI2_2DOF_99
    feature_spacing_m: float = 0.1
    #: a feature is tentative (not in the published map) until it holds ``min_count``
    #: measurements and its standard deviation is down to ``max_sigma_m``
    min_count: int = 3
    max_sigma_m: float = 0.05
    #: b of (K3): the bias allowance per axis, as a fraction of the best sensor's sigma
    bias_fraction: float = 0.4
    #: a cell is cleared once a sensor at least ``clear_ratio`` times finer than all that
    #: measured it saw it free in ``free_looks`` scans (see the module docstring)
    free_looks: int = 3
    clear_ratio: float = 2.0


@dataclass(frozen=True, eq=False)
class Feature:
    """One obstacle-boundary feature: its estimate, 2x2 covariance (K3), measurement count, the
    vehicles whose measurements it holds, and the bias allowance (b sigma_s)^2 in the
    covariance (the Kalman part is the rest)."""

    feature_id: int
    position_m: np.ndarray
    covariance_m2: np.ndarray
    count: int
    sources: tuple[str, ...]
    bias_var_m2: float = 0.0

    @property
    def kalman_covariance_m2(self) -> np.ndarray:
        """P_K of (K3): the covariance less its bias allowance."""
        return self.covariance_m2 - self.bias_var_m2 * np.eye(2)

    @property
    def sigma_m(self) -> float:
        """Standard deviation per axis: sqrt(trace(P) / 2)."""
        return math.sqrt(float(np.trace(self.covariance_m2)) / 2.0)


def feature_estimate(z0_m: np.ndarray, r0_m2: float, z_m: np.ndarray | None = None,
                     r_m2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The filterpy Kalman estimate (2,) and covariance (2, 2) of a static 2-D point feature
    (F = H = I, Q = 0): initialised from one (pseudo-)measurement ``z0_m`` with covariance
    ``r0_m2`` I (x = z0, P = r0 I), then updated with ``z_m`` of covariance ``r_m2`` I if given."""
    x = np.asarray(z0_m, dtype=float).reshape(2, 1)
    p = _EYE2 * r0_m2
    if z_m is not None:
        x, p = kalman_update(x, p, np.asarray(z_m, dtype=float).reshape(2, 1), _EYE2 * r_m2,
                             H=_EYE2)
    return x.reshape(2), p


#: features updated together by :func:`feature_estimates` (one filterpy call)
KF_BATCH = 8


def feature_estimates(z0_m: np.ndarray, r0_m2: np.ndarray, z_m: np.ndarray, r_m2: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`feature_estimate` of n features at once, with one filterpy Kalman ``update``:
    ``z0_m`` (n, 2), ``r0_m2`` (n,), ``z_m`` (n, 2), ``r_m2`` (n,); returns the estimates
    (n, 2) and covariances (n, 2, 2).

    The features are independent, so their states stack into one of 2n with block-diagonal
    (here diagonal) P, R and H = I: every entry of the products filterpy forms is a single
    product of the same numbers as for one feature alone (the other terms are exact zeros),
    and the inverse of the diagonal S is its reciprocals, so each feature gets the same
    numbers, bit for bit, as from its own update."""
    n = len(r0_m2)
    m, diag = 2 * n, np.arange(2 * n)
    p = np.zeros((m, m))
    p[diag, diag] = np.repeat(np.asarray(r0_m2, dtype=float), 2)
    r = np.zeros((m, m))
    r[diag, diag] = np.repeat(np.asarray(r_m2, dtype=float), 2)
    x, p = kalman_update(np.asarray(z0_m, dtype=float).reshape(m, 1), p,
                         np.asarray(z_m, dtype=float).reshape(m, 1), r, H=np.eye(m))
    each = np.arange(n)
    return x.reshape(n, 2), p.reshape(n, 2, n, 2)[each, :, each, :]


_EYE2 = np.eye(2)
_EYE2.flags.writeable = False


@dataclass(frozen=True, eq=False)
class Ragged:
    """The member cells of each feature, end to end: ``cells`` (M,) row indices and their
    ``weights`` (M,) (responsibilities), ``sizes`` (G,) how many belong to each feature."""

    cells: np.ndarray
    weights: np.ndarray
    sizes: np.ndarray

    @cached_property
    def starts(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.sizes)[:-1]]).astype(np.int64)

    def of(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """The cells of feature ``g`` and their weights."""
        lo = int(self.starts[g])
        return self.cells[lo:lo + self.sizes[g]], self.weights[lo:lo + self.sizes[g]]


class ObstacleMap:
    """The fused obstacle map of DESIGN section 6, under one :class:`Policy`."""

    def __init__(self, policy: Policy = Policy.KALMAN, config: MapConfig | None = None) -> None:
        self.policy = policy
        self.config = config or MapConfig()
        self._cells = Cells()
        self._applied: set[tuple[str, str, int]] = set()
        self._vehicles: list[str] = []
        self._features: list[Feature] | None = None
        self._arrays: tuple[np.ndarray, np.ndarray] = (np.empty((0, 2)), np.empty((0, 2, 2)))
        self._kf_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._ridge_memo: dict = {}  # what the last ridge shift computed, to reuse
        self._fresh_kf: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.points_applied = 0
        #: the looks at cells seen free that hold no measurement yet, by packed key: (scans
        #: that saw it free, the finest sigma among them); a cell's row takes them over
        self._pending_looks: dict[int, tuple[int, float]] = {}

    # -- input -------------------------------------------------------------------------------
    def apply(self, scan: Scan) -> bool:
        """Fuse one scan; False (and no change) if this scan was applied before."""
        key = (scan.vehicle, scan.sensor, scan.seq)
        if key in self._applied:
            return False
        self._applied.add(key)
        pts = np.asarray(scan.points_m, dtype=float).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if not scan.sigma_m > 0:
            return True
        self._add_looks(scan)
        if not len(pts):
            return True
        if scan.vehicle not in self._vehicles:
            self._vehicles.append(scan.vehicle)
        bit = 1 << self._vehicles.index(scan.vehicle)
        ij = np.floor(pts / self.config.cell_m).astype(np.int64)
        packed = packed_keys(ij)
        uniq, inverse = np.unique(packed, return_inverse=True)
        inverse = inverse.reshape(-1)
        first = np.zeros(len(uniq), dtype=np.int64)
        first[inverse[::-1]] = np.arange(len(pts))[::-1]
        c = self._cells
        n_before = c.n
        rows = c.rows_for(uniq, ij[first])
        if self._pending_looks:
            self._take_pending_looks(uniq[rows >= n_before], rows[rows >= n_before])
        w = 1.0 / scan.sigma_m ** 2
        # (K1) as sums: I_c += 1/sigma^2, w_c += z/sigma^2 (point by point, in order); and
        # "last measurement only": the most accurate sensor first, then the latest scan
        accumulate_scan(rows, inverse.astype(np.int64, copy=False), pts, w, bit,
                        np.array([-scan.sigma_m, scan.stamp_s, scan.seq], dtype=float),
                        float(scan.sigma_m), c.info, c.weighted, c.count, c.sources,
                        c.last_key, c.last_z, c.last_sigma)
        self.points_applied += len(pts)
        self._features = None
        return True

    # -- features ----------------------------------------------------------------------------
    def features(self) -> list[Feature]:
        """The map's confirmed features (computed once per change), in a fixed order."""
        if self._features is None:
            self._features = self._extract()
        return self._features

    def _extract(self) -> list[Feature]:
        self._fresh_kf = {}
        try:
            return self._extract_features()
        finally:
            # the next extraction reuses what this one computed (and nothing older)
            self._kf_cache = self._fresh_kf

    def _add_looks(self, scan: Scan) -> None:
        """One look at each cell ``scan`` saw free (none for a sensor without a view): on the
        cell's row where it has one, else kept until it has."""
        free = seen_free(scan, self.config.cell_m)
        if not len(free):
            return
        self._features = None
        c, sigma = self._cells, float(scan.sigma_m)
        packed = packed_keys(free).tolist()
        found = [c.index.get(k, -1) for k in packed]
        rows = np.array([r for r in found if r >= 0], dtype=np.int64)
        if len(rows):  # one look per scan: the cells of one scan are distinct
            c.looks[rows] += 1
            c.look_sigma[rows] = np.minimum(c.look_sigma[rows], sigma)
        pending = self._pending_looks
        for k, r in zip(packed, found):
            if r < 0:
                n, finest = pending.get(k, (0, sigma))
                pending[k] = (n + 1, min(finest, sigma))

    def _take_pending_looks(self, packed: np.ndarray, rows: np.ndarray) -> None:
        """New cells' rows (``rows``, keys ``packed``) take over the looks they had pending."""
        c, pending = self._cells, self._pending_looks
        for k, r in zip(packed.tolist(), rows.tolist()):
            looked = pending.pop(k, None)
            if looked is not None:
                c.looks[r], c.look_sigma[r] = looked

    def _cleared(self, rows: np.ndarray) -> np.ndarray:
        """Which of the cells ``rows`` are cleared (see the module docstring), bool."""
        c, cfg = self._cells, self.config
        if self.policy is not Policy.KALMAN:
            return np.zeros(len(rows), dtype=bool)
        best = -c.last_key[rows, 0]  # the finest sigma that measured each cell
        return (c.looks[rows] >= cfg.free_looks) & (best > cfg.clear_ratio * c.look_sigma[rows])

    def _extract_features(self) -> list[Feature]:
        c = self._cells
        if not len(c.keys):
            return []
        # a fixed order (grid position), so the map does not depend on the order of the scans
        rows = grid_order(c.keys)  # row r holds the cell c.keys[r]
        rows = rows[~self._cleared(rows)]
        if not len(rows):
            self._arrays = (np.empty((0, 2)), np.empty((0, 2, 2)))
            return []
        info, weighted, count = c.info[rows], c.weighted[rows], c.count[rows]
        z = weighted / info[:, None]
        point_var = count / info  # the mean per-point variance sigma^2 of each cell
        centres, normals = _ridge_modes(z, info, point_var, self.config, memo=self._ridge_memo)
        groups, owner = _assign(z, point_var, centres, normals, self.config)
        groups = _split_mixed(groups, owner, z, info, count, point_var, normals)
        # per-feature sums of the cells' (weighted) information, in one pass
        flat, r, sizes, starts = groups.cells, groups.weights, groups.sizes, groups.starts
        gid = np.repeat(np.arange(len(sizes)), sizes)
        f_info = np.bincount(gid, weights=r * info[flat], minlength=len(sizes))
        f_w = np.column_stack([np.bincount(gid, weights=r * weighted[flat, j],
                                           minlength=len(sizes)) for j in (0, 1)])
        f_n = np.rint(np.bincount(gid, weights=r * count[flat],
                                  minlength=len(sizes))).astype(np.int64)
        f_src = np.bitwise_or.reduceat(c.sources[rows[flat]], starts)
        # tentative features (too few measurements, sigma still too large) are not published
        confirmed = (f_n >= self.config.min_count) & \
            (1.0 / np.sqrt(f_info) <= self.config.max_sigma_m + 1e-12)
        conf = np.flatnonzero(confirmed)
        if self.policy is Policy.KALMAN:
            first = flat[starts[conf]]
            positions, covariances = self._filtered(first, r[starts[conf]], sizes[conf] > 1,
                                                    weighted, info, f_info[conf], f_w[conf])
            # (K3) P = P_K + (b sigma_s)^2 I, sigma_s = sum_i w_i sigma_i / sum_i w_i over its
            # points (w_i = 1/sigma_i^2, the weights of its estimate), bounded above per cell by
            # sum_i 1/sigma_i <= sqrt(n sum_i 1/sigma_i^2) = sqrt(count info)
            f_root = np.bincount(gid, weights=r * np.sqrt(count[flat] * info[flat]),
                                 minlength=len(sizes))
            sigma_s = (f_root / f_info)[conf]
            bias_var = self.config.bias_fraction ** 2 * sigma_s ** 2
            covariances = covariances + bias_var[:, None, None] * np.eye(2)[None]
        else:
            bias_var = np.zeros(len(conf))
        if self.policy is Policy.LAST:
            # per feature, among its cells (those that belong to it most, if any) the one of
            # the lexicographically greatest (-sigma, stamp, seq), the last such on a tie
            mine = r >= 0.5  # a shared cell counts where it belongs most
            any_mine = np.bitwise_or.reduceat(mine, starts) if len(flat) else mine
            eligible = mine | ~any_mine[gid]
            at = np.flatnonzero(eligible)
            lk = c.last_key[rows[flat[at]]]
            by = np.lexsort((lk[:, 2], lk[:, 1], lk[:, 0], gid[at]))
            g_sorted = gid[at][by]
            ends = np.flatnonzero(np.r_[g_sorted[1:] != g_sorted[:-1], True])
            best = np.empty(len(sizes), dtype=np.int64)
            best[g_sorted[ends]] = rows[flat[at[by[ends]]]]
            best = best[conf]
            positions = c.last_z[best]
            covariances = np.eye(2)[None] * (c.last_sigma[best] ** 2)[:, None, None]
        names = {}
        out = []
        f_src_l, f_n_l, bias_l = f_src.tolist(), f_n.tolist(), bias_var.tolist()
        for k, g in enumerate(conf.tolist()):
            src = f_src_l[g]
            if src not in names:
                names[src] = tuple(v for i, v in enumerate(self._vehicles) if src & (1 << i))
            out.append(Feature(k, positions[k], covariances[k], f_n_l[g], names[src], bias_l[k]))
        self._arrays = (positions, covariances)
        return out

    def _filtered(self, first: np.ndarray, r0: np.ndarray, more: np.ndarray,
                  weighted: np.ndarray, info: np.ndarray, f_info: np.ndarray, f_w: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """The features' filterpy estimates (G, 2) and covariances (G, 2, 2): each initialised
        from its first cell (index ``first``, responsibility ``r0``), updated with the rest of
        its cells' information as one measurement (K1) where it has ``more`` cells. A feature
        whose inputs are the same as at the last extraction gets the same answer without
        running the update again."""
        keys = np.column_stack([weighted[first], info[first], r0, f_info, f_w, more])
        n, width = len(first), keys.shape[1] * keys.itemsize
        blob = keys.tobytes()
        key_list = [blob[k * width:(k + 1) * width] for k in range(n)]
        cache = self._kf_cache
        hits = [cache.get(key) for key in key_list]
        updates = []
        for k in [k for k, hit in enumerate(hits) if hit is None]:
            i = first[k]
            z0, r0_m2 = weighted[i] / info[i], 1.0 / (r0[k] * info[i])
            if more[k]:
                rest = f_info[k] - r0[k] * info[i]
                updates.append((k, z0, r0_m2, (f_w[k] - r0[k] * weighted[i]) / rest, 1.0 / rest))
            else:
                hits[k] = feature_estimate(z0, r0_m2)
        for lo in range(0, len(updates), KF_BATCH):
            ks, z0s, r0s, zs, rs = zip(*updates[lo:lo + KF_BATCH])
            xs, ps = feature_estimates(np.array(z0s), np.array(r0s), np.array(zs), np.array(rs))
            for t, k in enumerate(ks):
                hits[k] = (xs[t], ps[t])
        self._fresh_kf.update(zip(key_list, hits))
        if not n:
            return np.empty((0, 2)), np.empty((0, 2, 2))
        return np.array([hit[0] for hit in hits]), np.array([hit[1] for hit in hits])

    # -- queries for the planner -------------------------------------------------------------
    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Feature positions (N, 2) and covariances (N, 2, 2)."""
        feats = self.features()
        if not feats:
            return np.empty((0, 2)), np.empty((0, 2, 2))
        positions, covariances = self._arrays  # the features' own, as extracted
        return positions.copy(), covariances.copy()

    def nearest_distance_m(self, x_m: float, y_m: float) -> float:
        """Distance from (x, y) to the nearest obstacle estimate (inf on an empty map)."""
        pts, _ = self.points()
        if not len(pts):
            return math.inf
        d, _ = cKDTree(pts).query([x_m, y_m])
        return float(d)

    def inflated(self, radius_m: float, k_sigma: float = 2.0, quad_segs: int = 8):
        """The obstacle estimate inflated by ``radius_m`` plus ``k_sigma`` of each feature's own
        standard deviation: the union of disks r + k sigma_f about every feature (shapely)."""
        return unary_union([Point(f.position_m).buffer(radius_m + k_sigma * f.sigma_m,
                                                       quad_segs=quad_segs)
                            for f in self.features()])

    @property
    def scans_applied(self) -> int:
        return len(self._applied)


def _ridge_modes(z: np.ndarray, info: np.ndarray, point_var: np.ndarray,
                config: MapConfig, iterations: int = 20, memo: dict | None = None
                ) -> np.ndarray:
    """Feature centres on the ridge of measurement density, ``feature_spacing_m`` apart.

    Subspace-constrained mean shift: seeds (one per ``feature_spacing_m`` square of cells) move
    only across the local direction of the boundary, by the mean-shift vector (RIDGE_GAIN 1)
    m(x) - x, m(x) = sum_c w_c K_c(x) z_c / sum_c w_c K_c(x), K_c(x) = exp(-|z_c - x|^2 / 2 s_c^2),
    projected on the eigenvector of the smallest eigenvalue of the kernel-weighted covariance
    about m(x) (the normal of the boundary), so a noise band collapses onto its boundary line
    and the seeds keep their place along it (:func:`fusion.kernels.ridge_shift`). Seeds that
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
    """:func:`fusion.kernels.ridge_shift` of the seeds ``z[is_seed]``, reusing from ``memo``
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


def _assign(z: np.ndarray, point_var: np.ndarray, centres: np.ndarray, normals: np.ndarray,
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


def _split_mixed(groups: "Ragged", owner: np.ndarray, z: np.ndarray, info: np.ndarray,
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
