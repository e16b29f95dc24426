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

import numpy as np
from scipy.spatial import cKDTree
from shapely.geometry import Point
from shapely.ops import unary_union

from fusion.mapping.policy import Policy
from fusion.mapping.kernels import accumulate_scan
from fusion.mapping.cells import Cells, grid_order, packed_keys
from vehicles.sensors import Scan, seen_free
from fusion.mapping.config import MapConfig
from fusion.mapping.features import KF_BATCH, Feature, feature_estimate, feature_estimates
from fusion.mapping.grouping import assign_cells_to_centres, ridge_modes, split_mixed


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
        centres, normals = ridge_modes(z, info, point_var, self.config, memo=self._ridge_memo)
        groups, owner = assign_cells_to_centres(z, point_var, centres, normals, self.config)
        groups = split_mixed(groups, owner, z, info, count, point_var, normals)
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
