"""The fused obstacle map: measured boundary points of both vehicles merged into point features
with covariances (filterpy Kalman filters), and the paper's "last measurement only" rule as a
second policy on identical inputs.

Model. An obstacle feature is a static point of an obstacle boundary, x in R^2, observed directly:
z = x + v, v ~ N(0, R), R = sigma^2 I of the sensor that measured it (H = I, F = I, Q = 0).
For this model the Kalman update after n measurements is the information-weighted mean:

    P^-1 = sum_i R_i^-1,        x = P sum_i R_i^-1 z_i                          (K1)

which is what one filterpy ``KalmanFilter.update`` per measurement computes, in any order.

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
      ``max_sigma_m``; its estimate and covariance are a filterpy KalmanFilter updated with the
      information of its cells, each weighted by its responsibility (K1).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.spatial import cKDTree
from shapely.geometry import Point
from shapely.ops import unary_union

from vehicles.sensors import Scan

CHI2_2DOF_99 = 9.210340371976184
#: mean-shift kernel width as a fraction of the sensor sigma
KERNEL_SCALE = 1.0
#: squares of the seed grid with less than this fraction of the 90th-percentile information
#: seed no feature centre
SEED_FRACTION = 0.25
#: the kernel is summed out to this many kernel widths
KERNEL_REACH = 2.0


class Policy(enum.Enum):
    KALMAN = "kalman"
    LAST = "last"


@dataclass(frozen=True)
class MapConfig:
    cell_m: float = 0.05
    gate_chi2: float = CHI2_2DOF_99
    feature_spacing_m: float = 0.1
    #: a feature is tentative (not in the published map) until it holds ``min_count``
    #: measurements and its standard deviation is down to ``max_sigma_m``
    min_count: int = 3
    max_sigma_m: float = 0.05


@dataclass(frozen=True, eq=False)
class Feature:
    """One obstacle-boundary feature: its estimate, 2x2 covariance, measurement count and the
    vehicles whose measurements it holds."""

    feature_id: int
    position_m: np.ndarray
    covariance_m2: np.ndarray
    count: int
    sources: tuple[str, ...]

    @property
    def sigma_m(self) -> float:
        """Standard deviation per axis: sqrt(trace(P) / 2)."""
        return math.sqrt(float(np.trace(self.covariance_m2)) / 2.0)


def feature_filter(z_m: np.ndarray, r_m2: float) -> KalmanFilter:
    """A filterpy KalmanFilter of a static 2-D point feature, initialised from one (pseudo-)
    measurement z with covariance r I: x = z, P = r I, F = H = I, Q = 0."""
    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.F = np.eye(2)
    kf.H = np.eye(2)
    kf.Q = np.zeros((2, 2))
    kf.x = np.asarray(z_m, dtype=float).reshape(2, 1)
    kf.P = np.eye(2) * r_m2
    kf.R = np.eye(2) * r_m2
    return kf


@dataclass
class _Cells:
    """Grid cells with their accumulated information (arrays grow as cells appear)."""

    index: dict[tuple[int, int], int] = field(default_factory=dict)
    info: np.ndarray = field(default_factory=lambda: np.zeros(0))          # sum 1/sigma^2
    weighted: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # sum z/sigma^2
    count: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    sources: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # bitmask
    last_key: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # -sigma, stamp, seq
    last_z: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    last_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def rows_for(self, keys: np.ndarray) -> np.ndarray:
        """Row of each key (shape (K, 2) ints), creating rows for new keys."""
        rows = np.empty(len(keys), dtype=np.int64)
        new = 0
        for i, k in enumerate(map(tuple, keys.tolist())):
            row = self.index.get(k)
            if row is None:
                row = len(self.index)
                self.index[k] = row
                new += 1
            rows[i] = row
        if new:
            self._grow(new)
        return rows

    def _grow(self, n: int) -> None:
        self.info = np.concatenate([self.info, np.zeros(n)])
        self.weighted = np.vstack([self.weighted, np.zeros((n, 2))])
        self.count = np.concatenate([self.count, np.zeros(n, dtype=np.int64)])
        self.sources = np.concatenate([self.sources, np.zeros(n, dtype=np.int64)])
        self.last_key = np.vstack([self.last_key, np.full((n, 3), -np.inf)])
        self.last_z = np.vstack([self.last_z, np.zeros((n, 2))])
        self.last_sigma = np.concatenate([self.last_sigma, np.zeros(n)])


class ObstacleMap:
    """The fused obstacle map of DESIGN section 6, under one :class:`Policy`."""

    def __init__(self, policy: Policy = Policy.KALMAN, config: MapConfig | None = None) -> None:
        self.policy = policy
        self.config = config or MapConfig()
        self._cells = _Cells()
        self._applied: set[tuple[str, str, int]] = set()
        self._vehicles: list[str] = []
        self._features: list[Feature] | None = None
        self._kf_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._fresh_kf: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.points_applied = 0

    # -- input -------------------------------------------------------------------------------
    def apply(self, scan: Scan) -> bool:
        """Fuse one scan; False (and no change) if this scan was applied before."""
        key = (scan.vehicle, scan.sensor, scan.seq)
        if key in self._applied:
            return False
        self._applied.add(key)
        pts = np.asarray(scan.points_m, dtype=float).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if not len(pts) or not scan.sigma_m > 0:
            return True
        if scan.vehicle not in self._vehicles:
            self._vehicles.append(scan.vehicle)
        bit = 1 << self._vehicles.index(scan.vehicle)
        ij = np.floor(pts / self.config.cell_m).astype(np.int64)
        packed = (ij[:, 0] << 32) + (ij[:, 1] & 0xFFFFFFFF)  # one int64 per cell, for speed
        uniq, inverse = np.unique(packed, return_inverse=True)
        inverse = inverse.reshape(-1)
        first = np.zeros(len(uniq), dtype=np.int64)
        first[inverse[::-1]] = np.arange(len(pts))[::-1]
        rows = self._cells.rows_for(ij[first])
        c = self._cells
        w = 1.0 / scan.sigma_m ** 2
        # (K1) as sums: I_c += 1/sigma^2, w_c += z/sigma^2
        np.add.at(c.info, rows[inverse], w)
        np.add.at(c.weighted, rows[inverse], pts * w)
        np.add.at(c.count, rows[inverse], 1)
        c.sources[rows] |= bit
        # "last measurement only": the most accurate sensor first, then the latest scan
        scan_key = np.array([-scan.sigma_m, scan.stamp_s, scan.seq])
        per_cell = np.zeros((len(uniq), 2))
        np.add.at(per_cell, inverse, pts)
        per_cell /= np.bincount(inverse, minlength=len(uniq))[:, None]
        newer = _lexi_greater(scan_key, c.last_key[rows])
        c.last_key[rows[newer]] = scan_key
        c.last_z[rows[newer]] = per_cell[newer]
        c.last_sigma[rows[newer]] = scan.sigma_m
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

    def _extract_features(self) -> list[Feature]:
        c = self._cells
        if not c.index:
            return []
        # a fixed order (grid position), so the map does not depend on the order of the scans
        keys = np.array(list(c.index.keys()), dtype=np.int64).reshape(-1, 2)
        rows = np.array(list(c.index.values()), dtype=np.int64)[np.lexsort((keys[:, 1],
                                                                            keys[:, 0]))]
        info, weighted, count = c.info[rows], c.weighted[rows], c.count[rows]
        z = weighted / info[:, None]
        point_var = count / info  # the mean per-point variance sigma^2 of each cell
        centres, normals = _ridge_modes(z, info, point_var, self.config)
        groups, owner = _assign(z, point_var, centres, normals, self.config)
        groups, weights = _split_mixed(groups, owner, z, info, count, point_var, normals)
        # per-feature sums of the cells' (weighted) information, in one pass
        flat = np.concatenate([np.asarray(g, dtype=np.int64) for g in groups])
        r = np.concatenate(weights)
        gid = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
        f_info = np.bincount(gid, weights=r * info[flat], minlength=len(groups))
        f_w = np.column_stack([np.bincount(gid, weights=r * weighted[flat, j],
                                           minlength=len(groups)) for j in (0, 1)])
        f_n = np.rint(np.bincount(gid, weights=r * count[flat],
                                  minlength=len(groups))).astype(np.int64)
        starts = np.concatenate([[0], np.cumsum([len(g) for g in groups])[:-1]])
        f_src = np.bitwise_or.reduceat(c.sources[rows[flat]], starts)
        # tentative features (too few measurements, sigma still too large) are not published
        confirmed = (f_n >= self.config.min_count) & \
            (1.0 / np.sqrt(f_info) <= self.config.max_sigma_m + 1e-12)
        out = []
        for g in np.flatnonzero(confirmed):
            sources = tuple(v for i, v in enumerate(self._vehicles) if f_src[g] & (1 << i))
            if self.policy is Policy.KALMAN:
                position, cov = self._filtered(groups[g][0], weights[g][0], len(groups[g]) > 1,
                                               weighted, info, f_info[g], f_w[g])
            else:
                mine = groups[g][weights[g] >= 0.5]  # a shared cell counts where it belongs most
                cells = rows[mine if len(mine) else groups[g]]
                best = cells[_lexi_argmax(c.last_key[cells])]
                position = c.last_z[best].copy()
                cov = np.eye(2) * c.last_sigma[best] ** 2
            out.append(Feature(len(out), position, cov, int(f_n[g]), sources))
        return out

    def _filtered(self, first: int, r0: float, more: bool, weighted: np.ndarray,
                  info: np.ndarray, f_info: float, f_w: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """A feature's filterpy estimate: initialised from its first cell, updated with the rest
        of its cells' information as one measurement (K1). A feature whose inputs are the same
        as at the last extraction gets the same answer without building its filter again."""
        key = np.concatenate([weighted[first], [info[first], r0, f_info], f_w, [more]]).tobytes()
        hit = self._kf_cache.get(key)
        if hit is not None:
            self._fresh_kf[key] = hit
            return hit[0].copy(), hit[1].copy()
        kf = feature_filter(weighted[first] / info[first], 1.0 / (r0 * info[first]))
        rest = f_info - r0 * info[first]
        if more:
            kf.update((f_w - r0 * weighted[first]) / rest, R=np.eye(2) / rest)
        result = (kf.x.reshape(2).copy(), kf.P.copy())
        self._fresh_kf[key] = result
        return result[0].copy(), result[1].copy()

    # -- queries for the planner -------------------------------------------------------------
    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Feature positions (N, 2) and covariances (N, 2, 2)."""
        feats = self.features()
        if not feats:
            return np.empty((0, 2)), np.empty((0, 2, 2))
        return (np.array([f.position_m for f in feats]),
                np.array([f.covariance_m2 for f in feats]))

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


def _lexi_greater(key: np.ndarray, stored: np.ndarray) -> np.ndarray:
    """Rows of ``stored`` (K, 3) that ``key`` (3,) is lexicographically greater than."""
    greater = np.zeros(len(stored), dtype=bool)
    equal = np.ones(len(stored), dtype=bool)
    for j in range(stored.shape[1]):
        greater |= equal & (key[j] > stored[:, j])
        equal &= key[j] == stored[:, j]
    return greater


def _lexi_argmax(keys: np.ndarray) -> int:
    return int(np.lexsort(keys.T[::-1])[-1])


def _ridge_modes(z: np.ndarray, info: np.ndarray, point_var: np.ndarray,
                config: MapConfig, iterations: int = 20) -> np.ndarray:
    """Feature centres on the ridge of measurement density, ``feature_spacing_m`` apart.

    Subspace-constrained mean shift: seeds (one per ``feature_spacing_m`` square of cells) move
    only across the local direction of the boundary, by the mean-shift vector
    m(x) - x, m(x) = sum_c w_c K_c(x) z_c / sum_c w_c K_c(x), K_c(x) = exp(-|z_c - x|^2 / 2 s_c^2),
    projected on the eigenvector of the smallest eigenvalue of the kernel-weighted covariance
    about m(x) (the normal of the boundary), so a noise band collapses onto its boundary line
    and the seeds keep their place along it. Seeds that end closer than the spacing merge.
    """
    reach = KERNEL_REACH * KERNEL_SCALE * math.sqrt(float(point_var.max()))
    # the density is sampled on squares of the spacing (each at the information-weighted mean
    # of its cells); every square holding enough information seeds one centre (the fringes of
    # a noise band seed nothing: their neighbours reach the same ridge)
    coarse = np.floor(z / config.feature_spacing_m).astype(np.int64)
    _, inverse = np.unique(coarse, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    info_sq = np.bincount(inverse, weights=info)
    z_sq = np.column_stack([np.bincount(inverse, weights=info * z[:, j]) for j in (0, 1)])
    z_sq /= info_sq[:, None]
    var_sq = np.bincount(inverse, weights=info * point_var) / info_sq
    z, info, point_var = z_sq, info_sq, var_sq
    tree = cKDTree(z)
    seeds = z[info >= SEED_FRACTION * np.percentile(info, 90)].copy()
    nx = np.zeros(len(seeds))
    ny = np.ones(len(seeds))
    density = np.zeros(len(seeds))  # the kernel-weighted information about each seed
    active = np.arange(len(seeds))
    for _ in range(iterations):
        if not len(active):
            break
        pairs = cKDTree(seeds[active]).sparse_distance_matrix(tree, reach,
                                                              output_type="coo_matrix")
        s_idx, c_idx, dist = pairs.row, pairs.col, pairs.data
        k = info[c_idx] * np.exp(-0.5 * dist ** 2 / (KERNEL_SCALE ** 2 * point_var[c_idx]))
        n = len(active)
        total = np.bincount(s_idx, weights=k, minlength=n)
        density[active] = total
        ok = total > 0
        total[~ok] = 1.0
        mx = np.bincount(s_idx, weights=k * z[c_idx, 0], minlength=n) / total
        my = np.bincount(s_idx, weights=k * z[c_idx, 1], minlength=n) / total
        dx, dy = z[c_idx, 0] - mx[s_idx], z[c_idx, 1] - my[s_idx]
        sxx = np.bincount(s_idx, weights=k * dx * dx, minlength=n) / total
        sxy = np.bincount(s_idx, weights=k * dx * dy, minlength=n) / total
        syy = np.bincount(s_idx, weights=k * dy * dy, minlength=n) / total
        # normal = eigenvector of the smaller eigenvalue of [[sxx, sxy], [sxy, syy]]
        theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # direction of the larger eigenvalue
        nx[active], ny[active] = -np.sin(theta), np.cos(theta)
        step = (mx - seeds[active, 0]) * nx[active] + (my - seeds[active, 1]) * ny[active]
        step[~ok] = 0.0
        seeds[active] += np.column_stack([step * nx[active], step * ny[active]])
        active = active[np.abs(step) >= 1e-3 * config.feature_spacing_m]
    # densest first, a kept seed absorbs the seeds within half the spacing along the boundary
    # and within the noise band across it (seeds that had not yet reached the ridge)
    order = np.lexsort((seeds[:, 1], seeds[:, 0], -density))
    tree_s = cKDTree(seeds)
    pairs = tree_s.sparse_distance_matrix(tree_s, reach, output_type="coo_matrix")
    i_idx, j_idx = pairs.row, pairs.col
    rel = seeds[j_idx] - seeds[i_idx]
    along = np.abs(rel[:, 0] * -ny[i_idx] + rel[:, 1] * nx[i_idx])
    near = along <= 0.5 * config.feature_spacing_m
    i_idx, j_idx = i_idx[near], j_idx[near]
    by_seed = np.argsort(i_idx, kind="stable")
    bounds = np.searchsorted(i_idx[by_seed], np.arange(len(seeds) + 1))
    absorbed = [j_idx[by_seed[bounds[i]:bounds[i + 1]]] for i in range(len(seeds))]
    kept: list[int] = []
    taken = np.zeros(len(seeds), dtype=bool)
    for i in order:
        if not taken[i]:
            kept.append(i)
            taken[absorbed[i]] = True
            taken[i] = True
    keep = np.array(kept, dtype=int)
    return seeds[keep], np.column_stack([nx[keep], ny[keep]])


def _assign(z: np.ndarray, point_var: np.ndarray, centres: np.ndarray, normals: np.ndarray,
            config: MapConfig, candidates: int = 8) -> list[list[int]]:
    """Each cell (pseudo-measurement z) to a feature centre that passes the gate

        d^2 = |z - x|^2 / sigma_c^2 < gate                                            (K2)

    (sigma_c the cell's per-point sensor sigma): among the centres that pass, the nearest
    *along* the boundary, cost (along / (spacing / 2))^2 + ACROSS_WEIGHT (across / sigma_c)^2
    (the distance across is mostly the measurement error, and choosing by it would bias every
    feature toward its own side of the noise band; it only breaks ties where two boundaries
    meet). A cell that no centre takes starts its own feature. Returns the member cells of each
    feature and the centre each came from, in a fixed order.
    """
    k = min(candidates, len(centres))
    d, j = cKDTree(centres).query(z, k=k)
    d, j = d.reshape(len(z), k), j.reshape(len(z), k)
    rel = z[:, None, :] - centres[j]                                  # (N, k, 2)
    n = normals[j]
    along = rel[..., 0] * -n[..., 1] + rel[..., 1] * n[..., 0]
    ok = d ** 2 / point_var[:, None] < config.gate_chi2
    across = rel[..., 0] * n[..., 0] + rel[..., 1] * n[..., 1]
    cost = (along / (0.5 * config.feature_spacing_m)) ** 2 + \
        ACROSS_WEIGHT * across ** 2 / point_var[:, None]
    pick = np.argmin(np.where(ok, cost, np.inf), axis=1)
    gated = ok[np.arange(len(z)), pick]
    chosen = j[np.arange(len(z)), pick]
    groups: dict[int, list[int]] = {}
    for i in np.flatnonzero(gated):
        groups.setdefault(int(chosen[i]), []).append(int(i))
    keys = sorted(groups)
    out = [groups[g] for g in keys]
    owner = keys + [-1] * int((~gated).sum())
    out += [[int(i)] for i in np.flatnonzero(~gated)]
    return out, owner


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


def _split_mixed(groups: list[list[int]], owner: list[int], z: np.ndarray, info: np.ndarray,
                 count: np.ndarray, point_var: np.ndarray, normals: np.ndarray
                 ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Split the features that mix two boundaries; returns each feature's cells and the weight
    (responsibility, 0..1] each cell's information carries in it.

    Across the boundary (along the centre's normal) a feature's cells should scatter as their
    noise says: NIS = sum_c I_c (a_c - a_bar)^2 ~ chi-square(points - 1) (a cell holds points
    that fell at about the same place, so each point adds one degree). When NIS exceeds
    SPLIT_RATIO times its degrees of freedom, the cells are shared between two boundaries by
    :func:`_two_boundaries`, so that the noise band of each is not cut off where they overlap.
    """
    sizes = np.array([len(g) for g in groups])
    flat = np.concatenate([np.asarray(g, dtype=np.int64) for g in groups])
    gid = np.repeat(np.arange(len(groups)), sizes)
    centre = np.asarray(owner, dtype=np.int64)
    a = np.einsum("ij,ij->i", z[flat], normals[np.maximum(centre, 0)][gid])
    w = info[flat]
    w_sum = np.bincount(gid, weights=w, minlength=len(groups))
    a_bar = np.bincount(gid, weights=w * a, minlength=len(groups)) / w_sum
    nis = np.bincount(gid, weights=w * (a - a_bar[gid]) ** 2, minlength=len(groups))
    dof = np.bincount(gid, weights=count[flat], minlength=len(groups)) - 1
    mixed = (centre >= 0) & (sizes >= 4) & (nis > SPLIT_RATIO * dof)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    cells: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    for g in range(len(groups)):
        m = flat[starts[g]:starts[g] + sizes[g]]
        if mixed[g]:
            part = slice(starts[g], starts[g] + sizes[g])
            resp = _two_boundaries(a[part], w[part], count[m].astype(float), point_var[m])
            if resp is not None:
                for k in (0, 1):
                    keep = resp[:, k] > MIN_RESPONSIBILITY
                    cells.append(m[keep])
                    weights.append(resp[keep, k])
                continue
        cells.append(m)
        weights.append(np.ones(len(m)))
    return cells, weights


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
    cut = float(np.sum(info * a_m) / np.sum(info))
    for _ in range(20):  # weighted two-means: the cut halfway between the sides' means
        low = a_m < cut
        if low.all() or not low.any():
            return None
        new = 0.5 * (np.sum(info[low] * a_m[low]) / np.sum(info[low]) +
                     np.sum(info[~low] * a_m[~low]) / np.sum(info[~low]))
        if abs(new - cut) < MIXTURE_TOL_M:
            break
        cut = new
    low = a_m < cut
    if low.all() or not low.any():
        return None
    mu = np.array([np.sum(info[low] * a_m[low]) / np.sum(info[low]),
                   np.sum(info[~low] * a_m[~low]) / np.sum(info[~low])])
    pi = np.array([count[low].sum(), count[~low].sum()]) / count.sum()
    resp = np.column_stack([low, ~low]).astype(float)
    for _ in range(MIXTURE_MAX_ITER):
        log_r = -0.5 * (a_m[:, None] - mu[None, :]) ** 2 / point_var_m2[:, None] + np.log(pi)
        log_r -= log_r.max(axis=1, keepdims=True)
        resp = np.exp(log_r)
        resp /= resp.sum(axis=1, keepdims=True)
        rw = resp * info[:, None]
        new_mu = (rw * a_m[:, None]).sum(axis=0) / rw.sum(axis=0)
        pi = (resp * count[:, None]).sum(axis=0) / count.sum()
        moved = float(np.max(np.abs(new_mu - mu)))
        mu = new_mu
        if moved < MIXTURE_TOL_M or np.any(pi <= 0.0):
            break
    return resp
