"""The mission's targets: what the team has found and measured, and where the UAV searches.

Owns :class:`TargetBook`, the part of the :class:`~gcs.station.manager.MissionManager` that
follows the fused tracks (``coopnav/map/targets``): each new track is told as an event
("target_detected"), and so is the first time the UGV's sensor measured one (its detections
updated the track: "target_measured"). With targets in the scenario the mission succeeds only
when, beyond every goal, as many tracks as there are targets have been measured by the UGV
(the paper's C-target condition: its field of view met the target). The book gives the planner
the tracks as :class:`~gcs.planner.targets.TrackEstimate` records, predicted to the time of
the plan.

:class:`TargetSearch` is the rest of the targets' part of the manager: what the planner is
asked (the tracks, or a search point once every goal is reached), whether the rover holds on
purpose, and where the copter goes: pre-flying the rover's path, over the target the rover
pursues (the hand-off), or searching the nearest ground its sensor has not covered; and the
``lawnmower`` baseline's fixed patterns (:class:`~gcs.station.scout.Sweep`) in place of all
that. Both tell their events to the mission's recorder (its
:class:`~gcs.station.missionrecords.EventLog` port) and know nothing of the manager; the
snapshot of the tracks they follow (:class:`~gcs.station.missionrecords.TrackSnapshot`) and
the search mode (:class:`~gcs.station.missionrecords.SearchMode`) are the mission's records.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from fusion.bus.tracks import Track
from gcs.planner.records import Plan, PlannerSetup
from gcs.planner.roadmap import Polyline
from gcs.planner.targets import TargetMotion, TrackEstimate
from gcs.station.missionrecords import EventLog, ManagerConfig, SearchMode, TrackSnapshot
from gcs.station.scout import Coverage, Sweep, lawnmower, lead_point


__all__ = ["TargetBook", "TargetSearch", "TrackLife", "fewest_targets"]

#: two tracks seen apart count as two targets only when each was detected within this long
#: (s; the fusion node's period) before the tracks were put out
APART_FRESH_S = 1.0


class TargetBook:
    """The tracks of the mission's ``n_targets`` targets and which the UGV (``ugv``, its
    vehicle name in the tracks' sources) has measured; events told through ``recorder``.

    A track counts as measured by the UGV when the UGV's detections have updated it while it
    is where the UGV's sensor reaches (within ``reach_m`` of the UGV, and known to
    ``sure_sigma_m``): a false alarm of the UGV's that a coasting track, grown uncertain far
    away, took in does not count. A measured track that is lost and a new track born soon
    after (``same_within_s``) where its target can have got to since (``motion``: v_max
    times the time gone, at most ``same_reach_m``) are taken for one target: the new one is
    measured, not pursued and not counted again.

    The count of targets measured never claims more than the tracks prove: tracks are of
    one target unless they were once detected at the same time further apart than their gates,
    or one was born further from where the other
    was lost than its target can have got to in the time between (v_max times it, with no
    cap: the cap above says which new track is worth the UGV's detour, not that it is
    another target), or more than ``same_within_s`` after. The targets measured are the
    fewest targets that can account for the measured tracks (:func:`fewest_targets`); a
    track re-found far from where it was lost is pursued and measured, but counts only once
    it cannot be one measured before."""

    def __init__(self, n_targets: int, ugv: str, recorder: EventLog,
                 reach_m: float = 1.0, sure_sigma_m: float = 0.3,
                 motion: TargetMotion | None = None, same_within_s: float = 120.0,
                 same_reach_m: float = 1.0) -> None:
        self.n_targets = n_targets
        self.ugv = ugv
        self.recorder = recorder
        self.reach_m = reach_m
        self.sure_sigma_m = sure_sigma_m
        self.motion = motion
        self.same_within_s = same_within_s
        self.same_reach_m = same_reach_m
        #: the measured tracks that are gone: where and when they were last, and their sigma
        self._gone: dict[int, tuple[np.ndarray, float, float]] = {}
        #: the measured tracks taken for the target of one measured before (not counted again)
        self.same_as: dict[int, int] = {}
        self.snapshot = TrackSnapshot.empty()
        #: every track id seen, and those the UGV has measured
        self.seen: set[int] = set()
        self.measured: set[int] = set()
        #: each track's life: where and when it was first and last detected, with its sigma;
        #: the pairs of tracks (ids, lowest first) once seen live at once and surely apart
        self._lives: dict[int, TrackLife] = {}
        self._apart: set[tuple[int, int]] = set()

    @property
    def targets_measured(self) -> int:
        """How many targets the UGV has surely measured: the fewest targets that can account
        for the tracks it measured (:func:`fewest_targets`)."""
        return self._fewest(self.measured)

    def _fewest(self, track_ids: set[int]) -> int:
        v_max = self.motion.v_max_mps if self.motion is not None else 0.0
        return fewest_targets({k: self._lives[k] for k in track_ids if k in self._lives},
                              self._apart, v_max, self.same_within_s, self.sure_sigma_m)

    @property
    def done(self) -> bool:
        """Whether the UGV has measured as many targets as there are (always, without
        targets)."""
        return self.targets_measured >= self.n_targets

    @property
    def all_found(self) -> bool:
        """Whether the team accounts for every target: those the UGV has measured and the live
        tracks still to be measured (a track lost before the UGV measured it is to be found
        again)."""
        live = {t.track_id for t in self.snapshot.tracks}
        return self._fewest(self.measured | live) >= self.n_targets

    def follow(self, t_s: float, snapshot: TrackSnapshot,
               ugv_xy_m: tuple[float, float] | None = None) -> bool:
        """Take the latest tracks, the UGV at ``ugv_xy_m``; whether they are new (a replan may
        be due)."""
        if snapshot.version == self.snapshot.version:
            return False
        live = {t.track_id for t in snapshot.tracks}
        for track in self.snapshot.tracks:  # the measured tracks lost since the last tracks
            if track.track_id in self.measured and track.track_id not in live:
                self._gone[track.track_id] = (np.asarray(track.position_m, dtype=float),
                                              self.snapshot.stamp_s, _sigma_m(track))
        self.snapshot = snapshot
        for track in snapshot.tracks:
            self._lived(track)
        self._note_apart(snapshot.tracks, snapshot.stamp_s)
        self._take_up_new(t_s)
        for track in snapshot.tracks:
            x, y = (float(v) for v in track.position_m)
            if track.track_id not in self.seen:
                self.seen.add(track.track_id)
                was = self._lost_target_of(track, snapshot.stamp_s)
                self.recorder.event(t_s, "target_detected",
                                    f"target track {track.track_id} at ({x:.2f}, {y:.2f})" +
                                    (f", taken for the target of track {was}, measured "
                                     "before" if was is not None else ""),
                                    track=track.track_id, x_m=x, y_m=y,
                                    sources=list(track.sources), same_as=was)
                if was is not None:
                    self.measured.add(track.track_id)
                    self.same_as[track.track_id] = was
            if track.track_id not in self.measured and self._measured_now(track, ugv_xy_m):
                self.measured.add(track.track_id)
                self.recorder.event(t_s, "target_measured",
                                    f"target track {track.track_id} measured by the UGV at "
                                    f"({x:.2f}, {y:.2f}) ({self.targets_measured} of "
                                    f"{self.n_targets})", track=track.track_id, x_m=x, y_m=y)
        return True

    def _lived(self, track: Track) -> None:
        """Note where ``track`` was when it was last detected: a track's life runs from its
        first detection to its last (coasting on, undetected, it may drift off its target)."""
        p, sigma = np.asarray(track.position_m, dtype=float), _sigma_m(track)
        life = self._lives.get(track.track_id)
        if life is None:
            self._lives[track.track_id] = TrackLife(track.first_seen_s, p, sigma,
                                                    track.last_seen_s, p, sigma)
        elif track.last_seen_s > life.last_s:
            self._lives[track.track_id] = TrackLife(life.first_s, life.first_m,
                                                    life.first_sigma_m, track.last_seen_s, p,
                                                    sigma)

    def _note_apart(self, tracks: "tuple[Track, ...]", stamp_s: float) -> None:
        """The pairs of ``tracks`` (live at once, at ``stamp_s``), each detected within the
        last APART_FRESH_S, further apart than their gates: two targets. A track coasting on
        its velocity estimate, undetected, may drift off its target: no evidence."""
        fresh = [t for t in tracks if stamp_s - t.last_seen_s <= APART_FRESH_S + 1e-9]
        for x, a in enumerate(fresh):
            for b in fresh[x + 1:]:
                gap = float(np.hypot(*(np.asarray(a.position_m) - np.asarray(b.position_m))))
                if gap > 3.0 * (_sigma_m(a) + _sigma_m(b)) + self.sure_sigma_m:
                    self._apart.add((min(a.track_id, b.track_id), max(a.track_id, b.track_id)))

    def _take_up_new(self, t_s: float) -> None:
        """A track born before the measured one it stands for was lost (the target found again
        while the old track still coasted): taken for that target, as a track born after."""
        for track in self.snapshot.tracks:
            if track.track_id in self.measured or track.track_id not in self.seen or \
                    not self._gone:
                continue
            was = self._lost_target_of(track, self.snapshot.stamp_s)
            if was is not None:
                self.measured.add(track.track_id)
                self.same_as[track.track_id] = was
                self.recorder.event(t_s, "target_detected",
                                    f"target track {track.track_id} taken for the target of "
                                    f"track {was}, measured before", track=track.track_id,
                                    same_as=was)

    def _lost_target_of(self, track: Track, t_s: float) -> int | None:
        """The lost measured track whose target ``track`` is taken to be (the nearest), or
        None: lost within ``same_within_s`` and where its target can have got to since, at
        most ``same_reach_m`` on (with 3 sigma of the new track and the tolerance of a sure
        track): further, two of a few targets in an arena are as likely."""
        if self.motion is None:
            return None
        p, sigma = np.asarray(track.position_m, dtype=float), _sigma_m(track)
        best: tuple[float, int] | None = None
        for track_id, (q, lost_s, _) in list(self._gone.items()):
            since = t_s - lost_s
            if since > self.same_within_s:
                del self._gone[track_id]
                continue
            gap = float(np.hypot(*(p - q)))
            # |p - q| <= min(v_max (t - t_lost), same_reach_m) + 3 sigma + sure sigma
            reach = min(self.motion.v_max_mps * max(since, 0.0), self.same_reach_m) + \
                3.0 * sigma + self.sure_sigma_m
            if gap <= reach and (best is None or gap < best[0]):
                best = (gap, track_id)
        if best is None:
            return None
        del self._gone[best[1]]  # one lost target, one new track
        return best[1]

    def _measured_now(self, track: Track, ugv_xy_m: tuple[float, float] | None) -> bool:
        if self.ugv not in track.sources or ugv_xy_m is None:
            return False
        sigma = _sigma_m(track)
        gap = float(np.hypot(*(np.asarray(track.position_m) - np.asarray(ugv_xy_m))))
        return sigma <= self.sure_sigma_m and gap <= self.reach_m + 2.0 * sigma

    def estimates(self, t_s: float) -> tuple[TrackEstimate, ...]:
        """The tracks for the planner, each moved on at its velocity to ``t_s`` (its
        covariance grown by the velocity's over that time)."""
        out = []
        for track in self.snapshot.tracks:
            dt = max(t_s - self.snapshot.stamp_s, 0.0)
            p = np.asarray(track.position_m, dtype=float)
            v = np.asarray(track.velocity_mps, dtype=float)
            cov = np.asarray(track.cov, dtype=float)
            # x(t) = x + v dt;  P_xx(t) = P_xx + dt (P_xv + P_vx) + dt^2 P_vv
            pos_cov = cov[:2, :2] + dt * (cov[:2, 2:] + cov[2:, :2]) + dt * dt * cov[2:, 2:]
            xy = p + v * dt
            out.append(TrackEstimate(track.track_id, (float(xy[0]), float(xy[1])),
                                     (float(v[0]), float(v[1])), pos_cov, cov[2:, 2:].copy(),
                                     track.track_id in self.measured))
        return tuple(out)

    def position_of(self, track_id: int, t_s: float) -> tuple[float, float] | None:
        """Where the track of ``track_id`` is estimated at ``t_s`` (None: no such track)."""
        for est in self.estimates(t_s):
            if est.track_id == track_id:
                return est.position_m
        return None



@dataclass(frozen=True)
class TrackLife:
    """When and where a track was first and last detected (s, m (2,)), and its sigma then
    (m)."""

    first_s: float
    first_m: np.ndarray
    first_sigma_m: float
    last_s: float
    last_m: np.ndarray
    last_sigma_m: float


def fewest_targets(lives: "dict[int, TrackLife]", apart: "set[tuple[int, int]]",
                   v_max_mps: float, within_s: float, tolerance_m: float) -> int:
    """The fewest targets that can account for the tracks of ``lives`` (by track id).

    Two tracks live at once are of two targets only if they were once seen further apart
    than 3 (sigma_i + sigma_j) + ``tolerance_m`` (their ids, lowest first, in ``apart``);
    otherwise they may be one target tracked twice, and are taken as one group (its life
    from the first's start to the last's end). Then a minimum path cover of the graph where
    group i -> group j when j can be i's target found again: j born after i was last seen,
    within ``within_s``, no further than

        |p_j - p_i| <= v_max (t_j - t_i) + 3 (sigma_i + sigma_j) + tolerance

    from where i was last seen; its size is the number of groups less a maximum matching of
    the graph (Fulkerson; scipy's Hopcroft-Karp)."""
    groups = _maybe_one(lives, apart)
    n = len(groups)
    if n < 2:
        return n
    rows, cols = [], []
    for i, a in enumerate(groups):
        for j, b in enumerate(groups):
            gap_s = b.first_s - a.last_s
            if i == j or gap_s <= 0.0 or gap_s > within_s:
                continue  # live at once (or the same one), or too long after
            reach_m = v_max_mps * gap_s + 3.0 * (a.last_sigma_m + b.first_sigma_m) + \
                tolerance_m
            if float(np.hypot(*(b.first_m - a.last_m))) <= reach_m:
                rows.append(i)
                cols.append(j)
    if not rows:
        return n
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    matched = maximum_bipartite_matching(graph, perm_type="column")
    return n - int(np.count_nonzero(matched >= 0))


def _maybe_one(lives: "dict[int, TrackLife]", apart: "set[tuple[int, int]]"
               ) -> "list[TrackLife]":
    """The tracks of ``lives`` in groups of those live at once and never seen apart (union
    of such pairs), each group's life from its earliest start to its latest end."""
    ids = sorted(lives)
    parent = {k: k for k in ids}

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for x, i in enumerate(ids):
        for j in ids[x + 1:]:
            a, b = lives[i], lives[j]
            if a.first_s <= b.last_s and b.first_s <= a.last_s and (i, j) not in apart:
                parent[root(j)] = root(i)
    members: dict[int, list[TrackLife]] = {}
    for k in ids:
        members.setdefault(root(k), []).append(lives[k])
    out = []
    for group in members.values():
        first = min(group, key=lambda life: life.first_s)
        last = max(group, key=lambda life: life.last_s)
        out.append(TrackLife(first.first_s, first.first_m, first.first_sigma_m, last.last_s,
                             last.last_m, last.last_sigma_m))
    return out


def _sigma_m(track: Track) -> float:
    """The largest standard deviation of a track's position."""
    cov = np.asarray(track.position_cov_m2, dtype=float)
    return float(np.sqrt(max(float(np.linalg.eigvalsh(cov).max()), 0.0)))


class TargetSearch:
    """The targets' part of the mission of ``setup`` (see the module docstring): the book of
    tracks, the UGV's own search when it has no UAV (``with_uav`` False), and the
    ``lawnmower`` patterns when ``config.search`` asks for them."""

    def __init__(self, setup: PlannerSetup, config: ManagerConfig,
                 recorder: EventLog, ugv: str, with_uav: bool,
                 uav_sensor_range_m: float | None) -> None:
        self.config = config
        reach = (setup.sensor.range_m if setup.sensor is not None else 1.0) + \
            (setup.target_motion.radius_m if setup.target_motion is not None else 0.0)
        #: the targets' tracks, and those the UGV has measured
        self.book = TargetBook(setup.n_targets, ugv, recorder, reach,
                               motion=setup.target_motion)
        lawn = config.search is SearchMode.LAWNMOWER and setup.n_targets > 0
        share = config.sweep_share
        #: the lawnmower's fixed patterns, the UGV's and the UAV's (None: not sweeping)
        self.ugv_sweep = Sweep(lawnmower(setup.size_m, 2 * share * setup.sensor.range_m,
                                         setup.radius_m + 0.3)) \
            if lawn and setup.sensor is not None else None
        self.uav_sweep = Sweep(lawnmower(setup.size_m, 2 * share * uav_sensor_range_m,
                                         share * uav_sensor_range_m)) \
            if lawn and with_uav and uav_sensor_range_m else None
        #: the ground the UGV's own sensor has covered, where it searches once its goals are
        #: reached when it has no UAV to search for it (None: not searching)
        self.ugv_coverage = Coverage(setup.size_m, config.uav_seen_fraction *
                                     setup.sensor.range_m) \
            if not with_uav and not lawn and setup.n_targets and setup.sensor is not None \
            else None

    def follow(self, t_s: float, tracks: TrackSnapshot | None,
               ugv_xy_m: tuple[float, float]) -> None:
        """Take the latest tracks (None: none came) and where the UGV is."""
        if tracks is not None:
            self.book.follow(t_s, tracks, ugv_xy_m)
        if self.ugv_coverage is not None:
            self.ugv_coverage.see(ugv_xy_m)

    def tracks_for_plan(self, t_s: float) -> tuple[TrackEstimate, ...]:
        """The tracks the planner may pursue (none for the lawnmower, which does not)."""
        return () if self.ugv_sweep is not None else self.book.estimates(t_s)

    def search_point(self, goals_done: bool, ugv_xy_m: tuple[float, float]
                     ) -> tuple[float, float] | None:
        """Where the UGV searches once every goal is reached (``goals_done``): the
        lawnmower's next point, or, alone, the nearest ground its own sensor has not covered
        (None: no search)."""
        if not goals_done:
            return None
        if self.ugv_sweep is not None:
            # the plan ends within sweep_reach_m of the point, and the UGV's autopilot counts
            # its last waypoint reached within waypoint_reached_m of that
            self.ugv_sweep.follow(ugv_xy_m, self.config.sweep_reach_m +
                                  self.config.waypoint_reached_m)
            return self.ugv_sweep.current
        if self.ugv_coverage is not None and not self.book.all_found:
            return self.ugv_coverage.nearest_uncovered(ugv_xy_m)
        return None

    def unreachable(self, point_m: tuple[float, float]) -> None:
        """A search point the UGV cannot reach: the next one instead."""
        if self.ugv_sweep is not None:
            self.ugv_sweep.skip()
        if self.ugv_coverage is not None:
            self.ugv_coverage.see(point_m)

    def tracks_moved(self, plan: Plan | None, replanned_version: int) -> bool:
        """Whether tracks came since the plan (made on the tracks of ``replanned_version``)
        while one is pursued or still to be measured by the UGV (the pursuit follows the
        target)."""
        book = self.book
        if book.snapshot.version == replanned_version:
            return False
        return (plan is not None and plan.pursuit is not None) or \
            any(t.track_id not in book.measured for t in book.snapshot.tracks)

    def waiting(self, goals_done: bool, plan: Plan | None) -> bool:
        """Whether the UGV holds on purpose: every goal reached, targets still to be
        measured and none to pursue or search for (the UAV searches meanwhile); no stall
        then."""
        return goals_done and not self.book.done and \
            (plan is None or (plan.pursuit is None and len(plan.path_m) < 2))

    def note_plan(self, t_s: float, last: Plan | None, plan: Plan) -> None:
        """Tell a pursuit the new plan begins as an event."""
        if plan.pursuit is not None and (last is None or last.pursuit != plan.pursuit):
            self.book.recorder.event(t_s, "pursuit",
                                     f"ugv: pursuing target track {plan.pursuit}",
                                     track=plan.pursuit)

    def uav_point(self, t_s: float, plan: Plan | None, path: Polyline,
                  ugv_xy_m: tuple[float, float], uav_enu_m: tuple[float, float, float] | None,
                  coverage: Coverage | None) -> tuple[float, float]:
        """Where the UAV goes: ahead of the UGV on its ``path``, on to unseen ground of it
        (:func:`~gcs.station.scout.lead_point`, ``coverage`` the UAV's), first while that
        is unseen; then, with targets to find, over the target the UGV pursues (the
        hand-off: its track kept fresh until the UGV has measured it), else, while the team
        knows fewer targets than it has to find, to the nearest ground not yet covered (the
        search); the lawnmower's next point instead of those two."""
        config = self.config
        lead = lead_point(path, ugv_xy_m, coverage, config.uav_lead_m, config.uav_scout_m)
        # the UGV's own sensor sees too little ahead for its speed: where its way ahead is
        # unseen, scouting it comes first, whatever the search or the pursuit
        unseen_ahead = coverage is not None and not coverage.is_covered(np.array([lead]))[0]
        if self.uav_sweep is not None and uav_enu_m is not None:
            if unseen_ahead:
                return lead
            self.uav_sweep.follow((uav_enu_m[0], uav_enu_m[1]), config.sweep_reach_m)
            return self.uav_sweep.current
        if self.book.done or coverage is None or uav_enu_m is None or unseen_ahead:
            return lead
        pursued = plan.pursuit if plan is not None else None
        over = self.book.position_of(pursued, t_s) if pursued is not None else None
        if over is not None:
            return over
        if self.book.all_found:
            return lead
        search = coverage.nearest_uncovered((uav_enu_m[0], uav_enu_m[1]))
        return lead if search is None else search
