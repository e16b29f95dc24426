"""C-obstacles and C-targets of a disk-shaped vehicle (paper Sections III-IV, DESIGN section 6).

C-obstacles come from two sources and are kept in the form each is best checked in:

- the fused obstacle map's point features: a disk of radius r + margin + k sigma_f about each
  feature (r the vehicle radius, sigma_f the feature's own standard deviation), so a region only
  the UAV has measured (sigma 0.15 m a point) is avoided more widely than one the UGV has
  (sigma 0.05 m), and a corridor opens as the UGV confirms it;
- obstacles known as polygons (the scenario's prior map, or the truth for the oracle), buffered
  by r + margin.

Space nobody has measured is free. The arena fence is a C-obstacle too: the vehicle's centre
stays ``radius_m`` inside it.

C-targets (Definition 4.1): a stationary goal point maps to the disk of the goal tolerance about
it. :class:`CTarget` is the interface the planner needs of any C-target (the distance rho of (14)
and membership), so the cone-like C-targets of moving targets (Proposition 4.2) can join later.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np
import shapely
from numba import njit
from scipy.spatial import cKDTree
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from vehicles.scenario import Obstacle


@dataclass(frozen=True)
class CSpaceConfig:
    """How obstacle estimates are inflated: r + ``margin_m`` + ``k_sigma`` sigma_f."""

    k_sigma: float = 3.0
    margin_m: float = 0.02


def feature_sigma_m(covariances_m2: np.ndarray) -> np.ndarray:
    """Each feature's standard deviation per axis, sigma_f, from its covariance (N, 2, 2);
    shape (N,)."""
    cov = np.asarray(covariances_m2, dtype=float).reshape(-1, 2, 2)
    # sigma_f = sqrt(trace(P) / 2)
    return np.sqrt(np.trace(cov, axis1=1, axis2=2) / 2.0)


def disk_radii_m(radius_m: float, covariances_m2: np.ndarray, config: CSpaceConfig,
                 sigma_cap_m: float = np.inf) -> np.ndarray:
    """The radius of each feature's C-obstacle disk, r + margin + k sigma_f, sigma_f capped
    at ``sigma_cap_m`` (what a further measurement would leave of it); shape (N,)."""
    sigma = np.minimum(feature_sigma_m(covariances_m2), sigma_cap_m)
    return radius_m + config.margin_m + config.k_sigma * sigma


@dataclass(frozen=True, eq=False)
class CObstacles:
    """The C-obstacles of one vehicle: disks (centres (N, 2), radii (N,)), inflated polygons,
    and the arena ``size_m`` shrunk by ``radius_m``."""

    centres_m: np.ndarray
    radii_m: np.ndarray
    polygons: tuple[BaseGeometry, ...]
    size_m: tuple[float, float]
    radius_m: float
    _union: BaseGeometry | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        centres = np.asarray(self.centres_m, dtype=float).reshape(-1, 2)
        radii = np.asarray(self.radii_m, dtype=float).reshape(-1)
        object.__setattr__(self, "centres_m", centres)
        object.__setattr__(self, "radii_m", radii)
        object.__setattr__(self, "_union", _prepared_union(self.polygons)
                           if self.polygons else None)

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def build(cls, size_m: tuple[float, float], radius_m: float,
              features_m: np.ndarray | None = None, covariances_m2: np.ndarray | None = None,
              known: Sequence[Obstacle] = (), config: CSpaceConfig | None = None
              ) -> "CObstacles":
        """C-obstacles from map features (N, 2) with covariances (N, 2, 2) and known obstacles."""
        config = config or CSpaceConfig()
        polys = tuple(ob.polygon().buffer(radius_m + config.margin_m, quad_segs=8)
                      for ob in known)
        return cls(np.empty((0, 2)), np.empty(0), polys, size_m, radius_m).with_features(
            features_m, covariances_m2, config)

    def with_features(self, features_m: np.ndarray | None, covariances_m2: np.ndarray | None,
                      config: CSpaceConfig | None = None) -> "CObstacles":
        """These C-obstacles' polygons and arena with the disks of map features (N, 2) with
        covariances (N, 2, 2) instead of the present ones: the polygons are not buffered
        again (a planner builds its known obstacles once and adds each new map to them)."""
        config = config or CSpaceConfig()
        pts = np.empty((0, 2)) if features_m is None else np.asarray(features_m, float)
        pts = pts.reshape(-1, 2)
        if len(pts):
            radii = disk_radii_m(self.radius_m, covariances_m2, config)
        else:
            radii = np.empty(0)
        return CObstacles(pts, radii, self.polygons, self.size_m, self.radius_m)

    @property
    def max_radius_m(self) -> float:
        return float(self.radii_m.max()) if len(self.radii_m) else 0.0

    @functools.cached_property
    def _tree(self) -> cKDTree:
        """A k-d tree of the disks' centres, built only for the searches that need one."""
        return cKDTree(self.centres_m)

    @functools.cached_property
    def _by_x(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The disks' centre x, centre y and radius (M,) each, sorted by x (for the windowed
        searches of the compiled checks)."""
        order = np.argsort(self.centres_m[:, 0], kind="stable")
        return (np.ascontiguousarray(self.centres_m[order, 0]),
                np.ascontiguousarray(self.centres_m[order, 1]), self.radii_m[order].copy())

    @functools.cached_property
    def _disk_key_list(self) -> list[tuple[int, int, int]]:
        q = np.rint(np.column_stack([self.centres_m, self.radii_m]) * 1000.0).astype(np.int64)
        return list(map(tuple, q.tolist()))

    @functools.cached_property
    def _disk_key_set(self) -> frozenset[tuple[int, int, int]]:
        return frozenset(self._disk_key_list)

    def disks_not_in(self, other: "CObstacles") -> np.ndarray:
        """The indices of the disks here that ``other`` has not (compared by their keys)."""
        theirs = other._disk_key_set
        return np.array([i for i, k in enumerate(self._disk_key_list) if k not in theirs],
                        dtype=np.intp)

    def disks_m(self, which: np.ndarray) -> np.ndarray:
        """Disks ``which`` as (K, 3) rows of centre x, y and radius."""
        return np.column_stack([self.centres_m[which], self.radii_m[which]])

    # -- queries -----------------------------------------------------------------------------
    def in_arena(self, points_m: np.ndarray) -> np.ndarray:
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        w, h = self.size_m
        r = self.radius_m
        return (p[:, 0] >= r) & (p[:, 0] <= w - r) & (p[:, 1] >= r) & (p[:, 1] <= h - r)

    def points_free(self, points_m: np.ndarray) -> np.ndarray:
        """(N,) True where a configuration (N, 2) lies in C-free."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        return self.segments_free(p, p)

    def segments_free(self, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
        """(N,) True where the straight segment from a to b (each (N, 2)) stays in C-free."""
        a = np.asarray(a_m, dtype=float).reshape(-1, 2)
        b = np.asarray(b_m, dtype=float).reshape(-1, 2)
        if not len(a):
            return np.zeros(0, dtype=bool)
        # both ends in the arena (it is convex), and no disk the segment comes closer to than
        # its radius (d < r), among those in x-reach (compiled)
        cx, cy, r = self._by_x
        w, h = self.size_m
        rv = self.radius_m
        free = _segments_free_of_disks(a[:, 0].copy(), a[:, 1].copy(), b[:, 0].copy(),
                                       b[:, 1].copy(), cx, cy, r, self.max_radius_m,
                                       rv, w - rv, rv, h - rv)
        if self._union is not None:
            idx = np.flatnonzero(free)
            if len(idx):
                same = np.all(a[idx] == b[idx], axis=1)
                geoms = np.empty(len(idx), dtype=object)
                geoms[same] = shapely.points(a[idx[same]])
                geoms[~same] = shapely.linestrings(np.stack([a[idx[~same]], b[idx[~same]]],
                                                            axis=1))
                free[idx] = ~shapely.intersects(self._union, geoms)
        return free

    def disks_near(self, points_m: np.ndarray, reach_m: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every pair of a point of ``points_m`` (N, 2) and a disk whose centre is within
        ``reach_m`` of it: point indices, disk indices and centre distances, each (P,)."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        if not len(self.centres_m) or not len(p):
            return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp), np.empty(0)
        pairs = cKDTree(p).sparse_distance_matrix(self._tree, reach_m, output_type="ndarray")
        return pairs["i"].astype(np.intp), pairs["j"].astype(np.intp), pairs["v"]

    def clearance_m(self, points_m: np.ndarray, within_m: float = np.inf) -> np.ndarray:
        """(N,) signed distance from each configuration to the nearest C-obstacle (disks and
        polygons; negative inside one), ignoring the arena fence.

        With ``within_m`` finite the distance is exact where it is below ``within_m`` and
        reported as inf elsewhere (only the disks within reach are searched): all that a term
        that vanishes beyond some distance (the repulsion of (13) beyond d0) needs.
        """
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        out = np.full(len(p), np.inf)
        if len(self.centres_m) and len(p):
            if np.isfinite(within_m):
                # min over the disks of |p - c_j| - r_j, where that can be below within_m (a
                # disk further than within_m + r_max in x gives more; compiled)
                cx, cy, r = self._by_x
                out = _min_disk_clearance(p[:, 0].copy(), p[:, 1].copy(), cx, cy, r,
                                          within_m + self.max_radius_m)
            else:
                k = min(8, len(self.centres_m))
                d, j = self._tree.query(p, k=k)
                d, j = d.reshape(len(p), k), j.reshape(len(p), k)
                out = np.min(d - self.radii_m[j], axis=1)
        if self._union is not None and len(p):
            geoms = shapely.points(p)
            d_poly = shapely.distance(self._union.boundary, geoms)
            inside = shapely.intersects(self._union, geoms)
            out = np.minimum(out, np.where(inside, -d_poly, d_poly))
        return np.where(out < within_m, out, np.inf)


@functools.lru_cache(maxsize=16)
def _prepared_union(polygons: tuple[BaseGeometry, ...]) -> BaseGeometry:
    """The union of a set of polygons, prepared for fast tests; C-obstacles that share their
    polygons share it."""
    union = unary_union(polygons)
    shapely.prepare(union)
    return union


#: slack on the windows of the compiled disk searches, far above the rounding of a coordinate
_WINDOW_SLACK_M = 1e-9


@njit(cache=True, error_model="numpy")
def _segments_free_of_disks(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
                            cx: np.ndarray, cy: np.ndarray, r: np.ndarray, r_max: float,
                            x_lo: float, x_hi: float, y_lo: float, y_hi: float) -> np.ndarray:
    """(N,) True where segment a b (coordinates (N,) each) has both ends in the box [x_lo, x_hi]
    x [y_lo, y_hi] (the tests of :meth:`CObstacles.in_arena`) and comes no closer than r_j to
    any disk centre c_j ((M,) each, sorted by x; r_max the largest r_j, 0 for none).

    The distance is that of :func:`_projection`, operation for operation: t = clip((c - a).(b -
    a) / |b - a|^2, 0, 1) (0 for a point), d = |a + t (b - a) - c| = hypot(e). Only the disks
    whose x lies within r_max of the segment's x-range are looked at (the others have |e_x| >
    r_max), and hypot(e) >= max(|e_x|, |e_y|), so a component at r_j or beyond settles d >= r_j.
    """
    n = len(ax)
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        x0, y0 = ax[i], ay[i]
        if not (x0 >= x_lo and x0 <= x_hi and y0 >= y_lo and y0 <= y_hi and bx[i] >= x_lo and
                bx[i] <= x_hi and by[i] >= y_lo and by[i] <= y_hi):
            continue
        out[i] = True
        abx, aby = bx[i] - x0, by[i] - y0
        denom = abx * abx + aby * aby
        lo = np.searchsorted(cx, min(x0, bx[i]) - r_max - _WINDOW_SLACK_M)
        hi = np.searchsorted(cx, max(x0, bx[i]) + r_max + _WINDOW_SLACK_M)
        for j in range(lo, hi):
            px, py = cx[j], cy[j]
            t = 0.0
            if denom > 0.0:
                t = ((px - x0) * abx + (py - y0) * aby) / denom
                t = min(max(t, 0.0), 1.0)
            ex, ey = x0 + t * abx - px, y0 + t * aby - py
            if abs(ex) < r[j] and abs(ey) < r[j] and math.hypot(ex, ey) < r[j]:
                out[i] = False
                break
    return out


@njit(cache=True, error_model="numpy")
def _min_disk_clearance(px: np.ndarray, py: np.ndarray, cx: np.ndarray, cy: np.ndarray,
                        r: np.ndarray, reach_m: float) -> np.ndarray:
    """(N,) min over the disks j whose x is within ``reach_m`` of p's of |p - c_j| - r_j (inf
    for none), with |p - c| = sqrt(dx^2 + dy^2) as the tree search computes it, bit for bit.
    The disks ((M,) each) are sorted by x."""
    n = len(px)
    out = np.full(n, np.inf)
    for i in range(n):
        lo = np.searchsorted(cx, px[i] - reach_m - _WINDOW_SLACK_M)
        hi = np.searchsorted(cx, px[i] + reach_m + _WINDOW_SLACK_M)
        best = np.inf
        for j in range(lo, hi):
            dx, dy = px[i] - cx[j], py[i] - cy[j]
            d = math.sqrt(dx * dx + dy * dy) - r[j]
            if d < best:
                best = d
        out[i] = best
    return out


def warm_up() -> None:
    """Load (or compile, the first time on a machine) the compiled checks, so that the first
    plan a process makes does not pay for it."""
    xy = np.zeros(1)
    _segments_free_of_disks(xy, xy, xy, xy, xy, xy, np.ones(1), 1.0, 0.0, 1.0, 0.0, 1.0)
    _min_disk_clearance(xy, xy, xy, xy, np.ones(1), 1.0)


def segment_projection(p: np.ndarray, a: np.ndarray, b: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Where points p fall on segments ab (all (N, 2)): the fraction t along each segment of
    the nearest point, t = clip((p - a).(b - a) / |b - a|^2, 0, 1), and the distance
    d = |a + t (b - a) - p|; shapes (N,), (N,)."""
    return _projection(p[:, 0], p[:, 1], a[:, 0], a[:, 1], b[:, 0], b[:, 1])


def _projection(px: np.ndarray, py: np.ndarray, ax: np.ndarray, ay: np.ndarray, bx: np.ndarray,
                by: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`segment_projection` on coordinates given one array (N,) each (flat arrays are
    gathered and combined much faster than (N, 2) ones)."""
    abx, aby = bx - ax, by - ay
    denom = abx * abx + aby * aby
    dot = (px - ax) * abx + (py - ay) * aby
    t = np.divide(dot, denom, out=np.zeros_like(denom), where=denom > 0)
    t = np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)  # clip to [0, 1]
    return t, np.hypot(ax + t * abx - px, ay + t * aby - py)


# ------------------------------------------------------------------------------------------
# C-targets


class CTarget(Protocol):
    """What the planner needs of a C-target region CR_j (Definition 4.1)."""

    #: the target's information value H (expected entropy reduction), > 0
    info_value: float

    def distance_m(self, points_m: np.ndarray) -> np.ndarray:
        """rho of (14): (N,) distance from each configuration (N, 2) to the region (0 inside)."""

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """(N,) True for configurations (N, 2) inside the region."""


@dataclass(frozen=True)
class DiskCTarget:
    """The C-target of a stationary goal point: the disk of the goal tolerance about it."""

    centre_m: tuple[float, float]
    radius_m: float
    info_value: float = 1.0

    def distance_m(self, points_m: np.ndarray) -> np.ndarray:
        # rho = min over x in CT of |x - q| = max(0, |q - c| - radius)   (W = I: position only)
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        return np.maximum(np.hypot(p[:, 0] - self.centre_m[0], p[:, 1] - self.centre_m[1])
                          - self.radius_m, 0.0)

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        return np.hypot(p[:, 0] - self.centre_m[0], p[:, 1] - self.centre_m[1]) <= self.radius_m
