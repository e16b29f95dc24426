"""Per-target measures of a run (DESIGN section 7: targets) from the target messages of its log.

The three kinds of target message (JSON payloads, exactly as on the bus) and what is read:

| key | what | read as |
|---|---|---|
| ``coopnav/<vehicle>/targets`` | one look of a sensor for targets | :class:`TargetScan` |
| ``coopnav/map/targets`` | the fused tracks, once a second | :class:`TrackFrame` |
| ``coopnav/truth/targets`` | SITL truth, every 0.1 s | :class:`TruthSample` |

:func:`target_measures` gives, per true target: the time to its first detection, the time the
UGV's field of view first covered it (paper (10): it can be measured only when
S_i intersect T_l is not empty), the fraction of the mission it was under track, and the track's
RMS error against the truth. :func:`summary` reduces them to the few numbers the benchmarks
print; :func:`ellipse_m` is the n-sigma outline of a position covariance that the figure and
the Foxglove scene both draw.

Pure: no I/O, no clocks. Frames: local ENU metres (x east, y north), yaw radians
counter-clockwise from east; stamps in simulated seconds since the run's start, measured times
in mission seconds (stamp - the mission's start).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fusion.bus.schemas import TARGETS_KEY_PATTERN, TRACKS_KEY, TRUTH_TARGETS_KEY
from fusion.bus.codecs import detections_from_json, tracks_from_json, truth_targets_from_json
from vehicles.detection import TargetScan, fov_intersects

#: the bus key pattern of the looks (DESIGN section 5)
LOOKS_PATTERN = TARGETS_KEY_PATTERN

#: a detection within DETECTION_SIGMAS sigma_m (plus the target's radius) of a target is its
DETECTION_SIGMAS = 3.0
#: a track within this Mahalanobis distance of a target's true position tracks it ...
TRACK_GATE_SIGMAS = 3.0
#: ... when it knows its position to this standard deviation [m] (a track coasting unobserved
#: grows a covariance that would hold any target near it)
TRACK_SIGMA_MAX_M = 0.5


# ============================================================================ records


@dataclass(frozen=True, eq=False)
class TruthSample:
    """The true targets at one stamp: ``index`` (T,) in increasing order, ``xy_m`` (T, 2),
    ``radii_m`` (T,)."""

    stamp_s: float
    index: np.ndarray
    xy_m: np.ndarray
    radii_m: np.ndarray


@dataclass(frozen=True, eq=False)
class TruthSeries:
    """The true targets over time: stamps ``t_s`` (K,) strictly increasing, positions
    ``xy_m`` (K, T, 2), radii ``radii_m`` (T,); ``indices`` (T,) the targets' indices in the
    truth messages (default 0 .. T-1)."""

    t_s: np.ndarray
    xy_m: np.ndarray
    radii_m: np.ndarray
    indices: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        t, xy, r = (np.asarray(a, dtype=float) for a in (self.t_s, self.xy_m, self.radii_m))
        if t.ndim != 1 or len(t) == 0 or (len(t) > 1 and not (np.diff(t) > 0).all()):
            raise ValueError("TruthSeries: t_s must be (K,), K >= 1, strictly increasing")
        if xy.shape != (len(t), len(r), 2) or r.ndim != 1:
            raise ValueError(f"TruthSeries: xy_m {xy.shape} must be (K, T, 2) with K = "
                             f"{len(t)} and T = {r.shape} radii")
        indices = tuple(int(i) for i in self.indices) or tuple(range(len(r)))
        if len(indices) != len(r):
            raise ValueError(f"TruthSeries: {len(indices)} indices for {len(r)} targets")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "xy_m", xy)
        object.__setattr__(self, "radii_m", r)
        object.__setattr__(self, "indices", indices)

    @property
    def targets(self) -> int:
        return len(self.radii_m)

    def at(self, t_s: float) -> np.ndarray:
        """(T, 2) positions at ``t_s``: linear interpolation between the samples about it,
        the first (last) sample before (after) them."""
        # x(t) = x_k + (t - t_k) / (t_k+1 - t_k) (x_k+1 - x_k), t_k <= t < t_k+1 (clamped)
        x = [np.interp(t_s, self.t_s, self.xy_m[:, i, 0]) for i in range(self.targets)]
        y = [np.interp(t_s, self.t_s, self.xy_m[:, i, 1]) for i in range(self.targets)]
        return np.column_stack([x, y]) if self.targets else np.zeros((0, 2))


@dataclass(frozen=True, eq=False)
class TrackFrame:
    """The fused tracks at one stamp: ``ids`` (N,), positions ``xy_m`` (N, 2) and their
    covariances ``cov_m2`` (N, 2, 2) (the position block of each track's 4x4 covariance)."""

    stamp_s: float
    ids: np.ndarray
    xy_m: np.ndarray
    cov_m2: np.ndarray

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids).reshape(-1)
        xy = np.asarray(self.xy_m, dtype=float).reshape(-1, 2)
        cov = np.asarray(self.cov_m2, dtype=float).reshape(-1, 2, 2)
        if not len(ids) == len(xy) == len(cov):
            raise ValueError(f"TrackFrame: {len(ids)} ids, {len(xy)} positions and "
                             f"{len(cov)} covariances")
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "xy_m", xy)
        object.__setattr__(self, "cov_m2", cov)


@dataclass(frozen=True)
class TargetMeasures:
    """The measures of one true target (DESIGN section 7). Times are mission seconds (stamp
    minus the mission's start); None where the event never happened."""

    #: the target's index in the truth messages
    index: int
    #: the first look with a detection of it (any vehicle)
    first_detection_s: float | None
    #: the first look of the UGV whose field of view intersected it
    ugv_measured_s: float | None
    #: the fraction of the mission's track frames in which a track was within 3 sigma of it
    tracked_fraction: float
    #: RMS distance of the tracking track to it over those frames (None: never tracked)
    track_rmse_m: float | None
    #: the ids of the fused tracks that tracked it (the ids the ground station's events name),
    #: in the order they first did
    track_ids: tuple[int, ...] = ()

    @property
    def detected(self) -> bool:
        return self.first_detection_s is not None

    @property
    def ugv_measured(self) -> bool:
        return self.ugv_measured_s is not None


# ============================================================================ the measures


def _mahalanobis2(truth_xy_m: np.ndarray, frame: TrackFrame) -> np.ndarray:
    """(T, N) squared Mahalanobis distances of the true positions (T, 2) to the tracks of
    ``frame`` under each track's position covariance; inf for a covariance that is not
    positive definite."""
    e = truth_xy_m[:, None, :] - frame.xy_m[None, :, :]                      # (T, N, 2)
    p = 0.5 * (frame.cov_m2 + np.swapaxes(frame.cov_m2, 1, 2))               # symmetric part
    a, b, d = p[:, 0, 0], p[:, 0, 1], p[:, 1, 1]
    det = a * d - b * b
    ok = (a > 0) & (det > 0)
    safe = np.where(ok, det, 1.0)
    # d^2 = e^T P^-1 e, with P^-1 = [[d, -b], [-b, a]] / det for P = [[a, b], [b, d]]
    d2 = (d * e[..., 0] ** 2 - 2.0 * b * e[..., 0] * e[..., 1] + a * e[..., 1] ** 2) / safe
    return np.where(ok[None, :], d2, np.inf)


def target_number(index: int) -> int:
    """The number a target goes by in every output (replay's table, the figure): its index in
    the truth messages, counted from 1 as the goals are."""
    return int(index) + 1


def sure_tracks(frame: TrackFrame) -> np.ndarray:
    """(N,) bool: the tracks of ``frame`` that know their target's position, their largest
    position standard deviation TRACK_SIGMA_MAX_M or less (a coasting track's grows past it)."""
    if len(frame.ids) == 0:
        return np.zeros(0, dtype=bool)
    # sigma_max^2 = the largest eigenvalue of the symmetric part of P
    return np.linalg.eigvalsh(0.5 * (frame.cov_m2 + np.swapaxes(frame.cov_m2, 1, 2))
                              )[:, -1] <= TRACK_SIGMA_MAX_M ** 2


def target_measures(truth: TruthSeries, looks: Sequence[TargetScan],
                    frames: Sequence[TrackFrame], ugv: str, start_s: float, end_s: float
                    ) -> tuple[TargetMeasures, ...]:
    """The :class:`TargetMeasures` of each target of ``truth`` over the mission from stamp
    ``start_s`` to ``end_s`` (looks and frames outside it are not counted).

    - first detection: the first look, of any vehicle, with a detection within
      3 sigma_m + radius of the target's true position at the look's stamp;
    - the UGV's measurement: the first look of vehicle ``ugv`` whose field of view
      (pose, view) intersects the target's disk at its stamp (:func:`fov_intersects`);
    - tracked fraction: of the track frames, those in which some track is within Mahalanobis
      distance 3 of the target's true position (under the track's position covariance) and
      knows its position to TRACK_SIGMA_MAX_M (the largest standard deviation of it);
    - track RMS: over those frames, the RMS distance of the track nearest by Mahalanobis
      distance to the true position.
    A mission without frames has a tracked fraction 0 and no track RMS."""
    n = truth.targets
    first: list[float | None] = [None] * n
    measured: list[float | None] = [None] * n
    span = sorted((s for s in looks if start_s <= s.stamp_s <= end_s), key=lambda s: s.stamp_s)
    for look in span:
        if all(v is not None for v in first) and all(v is not None for v in measured):
            break
        xy = truth.at(look.stamp_s)                                          # (T, 2)
        pts = np.asarray(look.points_m, dtype=float).reshape(-1, 2)          # (D, 2)
        if len(pts):
            # a detection is the target's position displaced by N(0, sigma^2 I) (paper (10)):
            # |z - x_l| <= 3 sigma + r_l
            dist = np.hypot(*(pts[None, :, :] - xy[:, None, :]).transpose(2, 0, 1))  # (T, D)
            hit = (dist <= DETECTION_SIGMAS * look.sigma_m + truth.radii_m[:, None]).any(axis=1)
            for i in np.flatnonzero(hit):
                if first[i] is None:
                    first[i] = look.stamp_s - start_s
        if look.vehicle == ugv:
            x, y, _, yaw = look.pose
            # measurable only when S_i intersect T_l is not empty (paper (10))
            seen = fov_intersects(x, y, yaw, look.view[0], look.view[1], xy, truth.radii_m)
            for i in np.flatnonzero(np.asarray(seen, dtype=bool)):
                if measured[i] is None:
                    measured[i] = look.stamp_s - start_s

    in_span = [f for f in frames if start_s <= f.stamp_s <= end_s]
    tracked = np.zeros(n, dtype=int)
    sq_err = np.zeros(n)
    ids: list[list[int]] = [[] for _ in range(n)]
    for frame in in_span:
        if len(frame.ids) == 0:
            continue
        xy = truth.at(frame.stamp_s)
        d2 = _mahalanobis2(xy, frame)                                        # (T, N)
        d2 = np.where(sure_tracks(frame)[None, :], d2, np.inf)
        nearest = np.argmin(d2, axis=1)                                      # (T,)
        near_d2 = d2[np.arange(n), nearest]
        # tracked: min_j (x_l - m_j)^T P_j^-1 (x_l - m_j) <= 3^2
        ok = near_d2 <= TRACK_GATE_SIGMAS ** 2
        err = np.hypot(*(xy - frame.xy_m[nearest]).T)                        # (T,)
        tracked += ok
        sq_err += np.where(ok, err ** 2, 0.0)
        for i in np.flatnonzero(ok):
            track_id = int(frame.ids[nearest[i]])
            if track_id not in ids[i]:
                ids[i].append(track_id)
    total = len(in_span)
    return tuple(TargetMeasures(
        index=truth.indices[i], first_detection_s=first[i], ugv_measured_s=measured[i],
        tracked_fraction=float(tracked[i]) / total if total else 0.0,
        # RMS = sqrt(sum_k |x_l(t_k) - m(t_k)|^2 / K_tracked)
        track_rmse_m=math.sqrt(sq_err[i] / tracked[i]) if tracked[i] else None,
        track_ids=tuple(ids[i]))
        for i in range(n))


def _median(values: Iterable[float | None]) -> float | None:
    got = [v for v in values if v is not None]
    return float(np.median(got)) if got else None


def summary(measures: Sequence[TargetMeasures]) -> dict[str, float | None]:
    """The benchmarks' numbers of a run's target measures: ``detected_fraction`` and
    ``ugv_measured_fraction`` (of the targets), ``first_detection_s_median`` (over the detected
    ones), ``tracked_fraction_median`` (over all), ``track_rmse_m_median`` (over the tracked
    ones); None where there is no value (no targets, none detected, none tracked)."""
    n = len(measures)
    return {
        "detected_fraction": sum(m.detected for m in measures) / n if n else None,
        "ugv_measured_fraction": sum(m.ugv_measured for m in measures) / n if n else None,
        "first_detection_s_median": _median(m.first_detection_s for m in measures),
        "tracked_fraction_median": _median(m.tracked_fraction for m in measures),
        "track_rmse_m_median": _median(m.track_rmse_m for m in measures),
    }


def ellipse_m(mean_m: np.ndarray, cov_m2: np.ndarray, n_sigma: float = 2.0,
              segments: int = 48) -> np.ndarray:
    """(segments + 1, 2) closed outline (the last point is the first) of the ``n_sigma``
    ellipse of a 2-D Gaussian with mean ``mean_m`` (2,) and covariance ``cov_m2`` (2, 2): the
    points x with (x - m)^T P^-1 (x - m) = n_sigma^2. A singular covariance gives the
    degenerate ellipse (a segment or the point)."""
    p = np.asarray(cov_m2, dtype=float).reshape(2, 2)
    lam, vec = np.linalg.eigh(0.5 * (p + p.T))                          # P = V diag(lam) V^T
    a = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    a[-1] = 0.0                                                          # closed exactly
    circle = np.column_stack([np.cos(a), np.sin(a)])                     # (S + 1, 2)
    # x = m + n V diag(sqrt(lam)) [cos a, sin a]^T
    return np.asarray(mean_m, dtype=float).reshape(2) \
        + n_sigma * (circle * np.sqrt(np.clip(lam, 0.0, None))) @ vec.T


# ============================================================================ payloads
# decoded by the bus's own codecs (fusion.bus.schemas); these give the measures' records of them


def look_from_json(obj: Any) -> TargetScan:
    """The :class:`TargetScan` of a ``coopnav/<vehicle>/targets`` payload; SchemaError for a
    payload that breaks its schema."""
    return detections_from_json(obj)


def track_frame_from_json(obj: Any) -> TrackFrame:
    """A :class:`TrackFrame` of a ``coopnav/map/targets`` payload (each track's covariance cut
    to its position block); SchemaError for a payload that breaks its schema."""
    stamp, tracks = tracks_from_json(obj)
    return TrackFrame(stamp, np.array([t.track_id for t in tracks], dtype=int),
                      np.array([t.position_m for t in tracks], dtype=float).reshape(-1, 2),
                      np.array([t.position_cov_m2 for t in tracks],
                               dtype=float).reshape(-1, 2, 2))


def truth_sample_from_json(obj: Any) -> TruthSample:
    """A :class:`TruthSample` of a ``coopnav/truth/targets`` payload, its targets in index
    order; SchemaError for a payload that breaks its schema or gives an index twice."""
    stamp, xy, _, radii = truth_targets_from_json(obj)
    index = np.array(sorted(int(t["index"]) for t in obj["targets"]), dtype=int)
    return TruthSample(stamp, index, xy, radii)


def truth_series(samples: Sequence[TruthSample]) -> tuple[TruthSeries | None, int]:
    """The :class:`TruthSeries` of ``samples`` (in any order) and how many were left out: those
    whose target indices differ from the first sample's, and all but the last of several at
    one stamp. (None, len(samples)) without a sample of at least one target."""
    usable = [s for s in samples if len(s.index)]
    if not usable:
        return None, len(samples)
    first = usable[0].index
    same = [s for s in usable if np.array_equal(s.index, first)]
    by_stamp = {s.stamp_s: s for s in same}                   # the last at each stamp
    ordered = [by_stamp[t] for t in sorted(by_stamp)]
    series = TruthSeries(np.array([s.stamp_s for s in ordered]),
                         np.stack([s.xy_m for s in ordered]), ordered[-1].radii_m,
                         tuple(first.tolist()))
    return series, len(samples) - len(ordered)


__all__ = ["DETECTION_SIGMAS", "LOOKS_PATTERN", "TRACKS_KEY", "TRACK_GATE_SIGMAS",
           "TRACK_SIGMA_MAX_M", "TRUTH_TARGETS_KEY", "TargetMeasures", "TrackFrame",
           "TruthSample", "TruthSeries", "ellipse_m", "look_from_json", "summary",
           "sure_tracks", "target_measures", "target_number", "track_frame_from_json", "truth_sample_from_json",
           "truth_series"]
