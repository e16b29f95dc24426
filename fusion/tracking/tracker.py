"""Multi-target tracking of the moving targets of paper Section III-B from both vehicles'
detections (filterpy Kalman filters, global-nearest-neighbour association).

Model. Each track is a constant-velocity filterpy ``KalmanFilter`` of the state
x = [x_m, y_m, vx_mps, vy_mps] (local ENU), observed in position:

    x_k = F x_{k-1} + w,   F = [[I, dt I], [0, I]],   w ~ N(0, Q(dt))                  (T1)
    z_k = H x_k + v,       H = [I 0],                 v ~ N(0, R), R = sigma_m^2 I      (T2)

with sigma_m the sigma of the scan that carried the detection. The targets move by the
piecewise-constant Markov model (11)-(12): heading and speed hold for a dwell of several seconds,
then the heading turns by up to +-pi/2 and the speed is drawn anew in [v_min, v_max] (about
0.02-0.15 m/s). A constant-velocity filter follows that when its process noise lets the velocity
wander by about one manoeuvre per dwell. Q is filterpy's piecewise white-noise acceleration
(``Q_discrete_white_noise``, ``order_by_dim=False`` for the state order above) with its variance
scaled by the step:

    Q(dt) = Q_discrete_white_noise(dim=2, dt, var=q / dt, block_size=2)                (T3)

so that the velocity's variance grows by q per second (q dt per step) whatever the steps are:
the scans of two sensors come at irregular intervals, and a constant ``var`` would make the
uncertainty after a gap depend on how it was cut into steps. q is set from the manoeuvres: a
turn within +-pi/2 with a new speed changes the velocity by |dv|, E|dv|^2 = 2 E v^2 -
2 (E v)^2 E cos(dtheta) = 0.0081 m^2/s^2 for speeds uniform in [0.02, 0.15] m/s (rms 0.09 m/s,
at most 0.3 m/s), once a dwell of about 5-20 s: q ~ E|dv|^2 / 10 s ~ 1e-3 m^2/s^3. The default,
:data:`ACCEL_PSD_M2PS3` = 2e-3, doubles it: the filter then follows a pi/2 turn of the fastest
target within the gate of the coarse sensor, while a target holding its course is smoothed over
a few seconds (test_tracker measures both).

The velocity also reverts to zero over ``velocity_tau_s`` (tau, about a dwell: the Markov model
redraws heading and speed every dwell), the integrated Ornstein-Uhlenbeck model

    F = [[I, tau (1 - e^(-dt/tau)) I], [0, e^(-dt/tau) I]]                              (T1')
    Q_vv = q/(2 beta) (1 - e^(-2 beta dt)),  Q_xv = q/(2 beta^2) (1 - e^(-beta dt))^2,
    Q_xx = q/(2 beta^3) (2 beta dt - 3 + 4 e^(-beta dt) - e^(-2 beta dt)),  beta = 1/tau  (T3')

per axis (T3 where dt/tau < 1e-3): over a look's 0.2 s it is the constant-velocity filter, while
a track left unobserved stays about where its target was rather than coasting on across the
arena.

A new track starts from its first detection at rest, with the sensor's covariance in position
and ``init_speed_sigma_mps`` per axis in velocity (0.1 m/s: a speed of at most v_max = 0.15 m/s
in any direction has E[v_x^2] <= v_max^2 / 2).

Per scan (:meth:`TargetTracker.update`), in this order:

1. a scan applied before (same vehicle, sensor and sequence number) changes nothing;
2. tentative tracks not confirmed within ``birth_window_s`` of their first detection, and
   confirmed tracks that have lost their target, are dropped (at the latest stamp applied):
   unobserved for ``death_s``, or unobserved until the largest standard deviation of their
   position exceeds ``lost_sigma_m`` (a gate that wide takes other targets' detections);
   2b. a look of a full-circle (downward, unoccluded) view whose range holds a confirmed
   track's predicted position ``miss_sigmas`` sigma inside, without a detection for it, is a
   miss; ``miss_limit`` instants of misses running drop the track (a sector sensor's look says
   nothing: an obstacle the tracker does not know may hide the target from it);
3. every track is predicted to the scan's stamp by (T1), never backwards: a late scan is applied
   at the track's own time. The state and covariance predicted to a time, before any update
   there, is the track's *prior* at that time;
4. gating by the Mahalanobis distance of each detection z to each track's prior x, P:

       d^2 = y^T S^-1 y,   y = z - H x,   S = H P H^T + R,   d^2 <= gate_chi2            (T4)

   (9.21: 99 % for 2 degrees of freedom). Every scan of one instant is gated against the same
   priors, whichever of them came first; 4b. a track unobserved for ``coast_s`` gates only the
   detections within ``reacquire_m`` of its predicted position (its grown covariance would
   take another target's and drag it onto them);
5. association by global nearest neighbour: ``scipy.optimize.linear_sum_assignment`` over the
   gated pairs, each costing its negative log-likelihood (up to a constant),

       c = d^2 + ln det S                                                                (T5)

   so that a track that has gone unobserved, its S grown, does not take a detection from one
   that follows the target closely; in three stages, the confirmed tracks first, then the
   tentative ones with the detections left (a false alarm's tentative track never takes a
   detection from an established one), then the tracks started by other scans of the same
   instant. Each assigned track takes the filterpy ``update`` with its detection (T2);
6. a detection left over within ``exclusion_chi2`` (T4) of a confirmed track is taken for its
   clutter (a detection of it outside its gate, or a false alarm beside it) and dropped: without
   this, the 1 % of a target's detections outside its gate gather with a false alarm beside it
   into a second track of the same target. The others start tentative tracks.

Once an instant is over (a scan of a later stamp comes, or the tracks are asked for):

7. each tentative track with ``birth_hits`` detections (its first included) within
   ``birth_window_s`` of its first is confirmed, in the order they began, with the next id
   (1, 2, ...: ids are never reused, and false alarms, whose tentative tracks die, use none);
8. two confirmed tracks that describe the same target merge into the older (earlier first
   detection): brought to a common time, their difference is within a small Mahalanobis
   distance of their combined covariance,

       d^2 = (x_a - x_b)^T (P_a + P_b)^-1 (x_a - x_b) <= merge_chi2                      (T6)

   over position *and* velocity (3.36: 50 % for 4 degrees of freedom): two targets whose paths
   cross are at one place for a moment but not at one velocity, and keep their two tracks.
   Where one of the two has gone unobserved for ``coast_s`` (it lost its target, and the
   other has taken it up) the bound is ``coast_merge_chi2`` (13.28, 99 %).

The track that merges into another gives it its detections: both are predicted to the later of
their times and fused as two independent estimates of one state (filterpy's ``update`` with
H = I and R = P_b),

    K = P_a (P_a + P_b)^-1,   x = x_a + K (x_b - x_a),   P = (I - K) P_a                 (T7)

and its hits are added, its sources joined, its first and last seen times taken in.

Scans of one instant from several vehicles give the same tracks, ids included, in whatever
order they come: each is gated and associated against the same priors (steps 4-5), the updates
of a linear Kalman filter with independent measurements of one time commute (a new track's
prior in position is its first detection's likelihood, so two detections of one new target
make the same track whichever came first), and steps 7-8 wait for the instant to be over.

Limits (measured with the tests' simulation): two slow targets (0.05 m/s) crossing at one place
at one moment may swap their tracks; false alarms confirm a false track when three fall within
one tentative track's gate within ``birth_window_s`` (about one run in ten of two minutes of a
fine sensor with 0.02 false alarms a scan over 1.8 m^2); it is dropped after ``death_s``.

Pure: numpy, scipy and filterpy only; no clocks, no I/O. Frames: local ENU metres, stamps in
simulated seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from filterpy.kalman import predict as kalman_predict
from filterpy.kalman import update as kalman_update
from scipy.optimize import linear_sum_assignment

from vehicles.detection import TargetScan
from fusion.bus.tracks import Track

__all__ = ["ACCEL_PSD_M2PS3", "CHI2_2DOF_99", "CHI2_4DOF_50", "CHI2_4DOF_99", "TargetTracker",
           "Track", "TrackerConfig", "TrackerError", "cv_process_noise", "cv_transition"]

#: chi-square 99 % for 2 degrees of freedom: the gate (the obstacle map's gate is the same
#: number; it is not imported from :mod:`fusion.mapping.obstacle_map`, which loads compiled kernels)
CHI2_2DOF_99 = 9.210340371976184
#: chi-square 50 % and 99 % for 4 degrees of freedom: the merge test (T6) over position and
#: velocity, of two observed tracks and of one that has gone unobserved
CHI2_4DOF_50 = 3.356693980033322
CHI2_4DOF_99 = 13.276704135987622
#: q of (T3): the velocity's variance growth [m^2/s^3] (module documentation)
ACCEL_PSD_M2PS3 = 2e-3
#: H of (T2): the position of the state
_H = np.hstack([np.eye(2), np.zeros((2, 2))])
#: stamps this close [s] are one instant (the scans of several vehicles at one time)
_SAME_INSTANT_S = 1e-9
#: the cost of a pair outside the gate in the assignment (never kept)
_OUT_OF_GATE = 1e12


class TrackerError(ValueError):
    """A tracker configuration that cannot work (one line: the field and what was expected)."""


@dataclass(frozen=True)
class TrackerConfig:
    """The tracker's parameters (module documentation, steps 2-8; the chi-square values are
    Mahalanobis distances squared)."""

    #: (T4): a detection may update a track only within this Mahalanobis distance squared
    gate_chi2: float = CHI2_2DOF_99
    #: a tentative track is confirmed by this many detections (its first included) ...
    birth_hits: int = 3
    #: ... within this many seconds of its first; unconfirmed by then it is dropped
    birth_window_s: float = 5.0
    #: a detection left over within this Mahalanobis distance squared of a confirmed track
    #: (T4) is taken for its clutter: it neither starts nor feeds a tentative track
    exclusion_chi2: float = 25.0
    #: a confirmed track unobserved for this many seconds is dropped
    death_s: float = 40.0
    #: (T6): two confirmed tracks this close (4 dof, position and velocity) merge ...
    merge_chi2: float = CHI2_4DOF_50
    #: ... and this close where one of them has been unobserved for ``coast_s`` seconds (it
    #: lost its target, which the other one has taken up)
    coast_merge_chi2: float = CHI2_4DOF_99
    #: [s]: ten instants of 5 Hz scans all missing a target in view are most unlikely
    coast_s: float = 2.0
    #: q of (T3) [m^2/s^3]
    accel_psd_m2ps3: float = ACCEL_PSD_M2PS3
    #: tau of (T1') [s]: the velocity reverts to zero over about a dwell of the Markov model,
    #: which draws heading and speed anew every dwell (10-25 s in the shipped scenarios), so a
    #: track left unobserved stays about where its target was rather than coasting on
    velocity_tau_s: float = 20.0
    #: (T6): tracks further apart than this [m] never merge
    merge_distance_m: float = 0.5
    #: step 4b: a track unobserved for coast_s takes detections only this near [m]
    reacquire_m: float = 1.0
    #: a confirmed track unobserved until its position's standard deviation exceeds this [m]
    #: has lost its target and is dropped (before death_s)
    lost_sigma_m: float = 1.0
    #: step 2b: a confirmed track that an unoccluded view held (its predicted position this
    #: many sigma inside the range) without a detection, this many instants running, has
    #: lost its target and is dropped (ten 5 Hz looks: p_far = 0.6 misses ten in 1e-4)
    miss_sigmas: float = 2.0
    miss_limit: int = 10
    #: a new track's velocity standard deviation per axis [m/s]
    init_speed_sigma_mps: float = 0.1

    def __post_init__(self) -> None:
        for name in ("gate_chi2", "exclusion_chi2", "birth_window_s", "death_s", "merge_chi2",
                     "coast_merge_chi2", "coast_s", "accel_psd_m2ps3", "init_speed_sigma_mps",
                     "velocity_tau_s", "merge_distance_m", "miss_sigmas", "lost_sigma_m",
                     "reacquire_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and
                                               math.isfinite(value) and value > 0):
                raise TrackerError(f"TrackerConfig.{name}: expected a finite number > 0, "
                                   f"not {value!r}")
        for name in ("birth_hits", "miss_limit"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int) and value >= 1):
                raise TrackerError(f"TrackerConfig.{name}: expected an integer >= 1, not "
                                   f"{value!r}")


def cv_transition(dt_s: float, tau_s: float = math.inf) -> np.ndarray:
    """F (4, 4) of (T1) for a step of ``dt_s`` seconds; with a finite ``tau_s`` the velocity
    reverts to zero with that time constant (T1')."""
    f = np.eye(4)
    if math.isinf(tau_s):
        # (T1) F = [[I, dt I], [0, I]]
        f[0, 2] = f[1, 3] = dt_s
        return f
    # (T1') F = [[I, tau (1 - e^(-dt/tau)) I], [0, e^(-dt/tau) I]]
    decay = math.exp(-dt_s / tau_s)
    f[0, 2] = f[1, 3] = tau_s * (1.0 - decay)
    f[2, 2] = f[3, 3] = decay
    return f


def cv_process_noise(dt_s: float, accel_psd_m2ps3: float, tau_s: float = math.inf
                     ) -> np.ndarray:
    """Q (4, 4) of (T3) for a step of ``dt_s`` > 0 seconds, state order [x, y, vx, vy]; with a
    finite ``tau_s`` that of the mean-reverting velocity (T3')."""
    b = 0.0 if math.isinf(tau_s) else dt_s / tau_s
    if b < 1e-3:  # (T3') tends to (T3) as dt / tau -> 0
        # (T3) Q = Q_discrete_white_noise(dim=2, dt, var=q/dt): the velocity's variance
        # grows q dt
        return Q_discrete_white_noise(dim=2, dt=dt_s, var=accel_psd_m2ps3 / dt_s,
                                      block_size=2, order_by_dim=False)
    q, beta = accel_psd_m2ps3, 1.0 / tau_s
    e1, e2 = math.exp(-b), math.exp(-2.0 * b)
    # (T3') the integrated Ornstein-Uhlenbeck velocity, per axis:
    # Q_vv = q / (2 beta) (1 - e^(-2 beta dt)), Q_xv = q / (2 beta^2) (1 - e^(-beta dt))^2,
    # Q_xx = q / (2 beta^3) (2 beta dt - 3 + 4 e^(-beta dt) - e^(-2 beta dt))
    q_vv = q / (2.0 * beta) * (1.0 - e2)
    q_xv = q / (2.0 * beta ** 2) * (1.0 - e1) ** 2
    q_xx = q / (2.0 * beta ** 3) * (2.0 * b - 3.0 + 4.0 * e1 - e2)
    out = np.zeros((4, 4))
    for i in (0, 1):
        out[i, i], out[i + 2, i + 2] = q_xx, q_vv
        out[i, i + 2] = out[i + 2, i] = q_xv
    return out


class _Filter:
    """One track's filter and bookkeeping (mutable, private to the tracker)."""

    def __init__(self, z_m: np.ndarray, sigma_m: float, t_s: float, vehicle: str,
                 init_speed_sigma_mps: float) -> None:
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x = np.array([z_m[0], z_m[1], 0.0, 0.0])
        kf.P = np.diag([sigma_m ** 2, sigma_m ** 2, init_speed_sigma_mps ** 2,
                        init_speed_sigma_mps ** 2])
        kf.H = _H.copy()
        self.kf = kf
        #: the state (4,) and covariance (4, 4) predicted to ``t_s``, before any update there:
        #: what every scan of that instant is gated against, whichever came first
        self.prior_x, self.prior_P = kf.x.copy(), kf.P.copy()
        #: the order tentative tracks are confirmed in: when and where they began (the least
        #: of the detections of that instant), whichever order its scans came in
        self.birth = (t_s, float(z_m[0]), float(z_m[1]))
        self.track_id = 0  # 0 while tentative
        self.t_s = t_s
        self.hits = 1
        self.born_s = t_s
        self.first_seen_s = t_s
        self.last_seen_s = t_s
        self.sources = {vehicle}
        #: step 2b: detected, and looked for in vain, in the instant in progress; the
        #: instants running it was looked for in vain
        self.hit = self.looked = False
        self.misses = 0

    @property
    def confirmed(self) -> bool:
        return self.track_id > 0

    def update(self, z_m: np.ndarray, r_m2: np.ndarray) -> None:
        """The filterpy update with one detection (2,) of covariance ``r_m2`` (2, 2) (T2)."""
        self.kf.update(z_m, R=r_m2)

    def predict_to(self, t_s: float, q: float, tau_s: float = math.inf) -> None:
        """Predict the filter to ``t_s`` (T1'), never backwards."""
        dt = t_s - self.t_s
        if dt <= 0.0:
            return
        self.kf.F = cv_transition(dt, tau_s)
        self.kf.Q = cv_process_noise(dt, q, tau_s)
        self.kf.predict()
        self.t_s = t_s
        self.prior_x, self.prior_P = self.kf.x.copy(), self.kf.P.copy()

    def predicted(self, t_s: float, q: float, tau_s: float = math.inf
                  ) -> tuple[float, np.ndarray, np.ndarray]:
        """The time, state (4,) and covariance (4, 4) at ``t_s`` (not before the filter's own
        time), the filter unchanged."""
        dt = t_s - self.t_s
        if dt <= 0.0:
            return self.t_s, self.kf.x.copy(), self.kf.P.copy()
        x, p = kalman_predict(self.kf.x, self.kf.P, cv_transition(dt, tau_s),
                              cv_process_noise(dt, q, tau_s))
        return t_s, x, p

    def absorb(self, other: "_Filter", q: float, tau_s: float = math.inf) -> None:
        """Take ``other``'s detections: both predicted to the later of their times, the two
        estimates fused as independent ones (T7), hits added, sources joined."""
        t = max(self.t_s, other.t_s)
        self.predict_to(t, q, tau_s)
        other.predict_to(t, q, tau_s)
        # (T7) x = x_a + K (x_b - x_a), P = (I - K) P_a, K = P_a (P_a + P_b)^-1
        self.kf.x, self.kf.P = kalman_update(self.kf.x, self.kf.P, other.kf.x, other.kf.P,
                                             H=np.eye(4))
        self.hits += other.hits
        self.first_seen_s = min(self.first_seen_s, other.first_seen_s)
        self.last_seen_s = max(self.last_seen_s, other.last_seen_s)
        self.sources |= other.sources

    def record(self, t_s: float, q: float, tau_s: float = math.inf) -> Track:
        t, x, p = self.predicted(t_s, q, tau_s)
        return Track(self.track_id, t, x, p, self.hits, self.first_seen_s, self.last_seen_s,
                     tuple(sorted(self.sources)))


class TargetTracker:
    """The tracks of every target both vehicles detect (module documentation)."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config if config is not None else TrackerConfig()
        self._filters: list[_Filter] = []
        self._applied: set[tuple[str, str, int]] = set()
        self._next_id = 1
        self._now_s = -math.inf  # the latest stamp applied: the instant in progress
        self._unsettled = False  # scans applied since steps 7-8 last ran
        self.detections_applied = 0

    @property
    def scans_applied(self) -> int:
        """The distinct scans applied so far."""
        return len(self._applied)

    # -- input -------------------------------------------------------------------------------
    def update(self, scan: TargetScan) -> bool:
        """Apply one scan (module documentation, steps 1-6; steps 7-8 once its instant is
        over); False, and no change, for a scan applied before."""
        key = (scan.vehicle, scan.sensor, scan.seq)
        if key in self._applied:
            return False
        self._applied.add(key)
        cfg = self.config
        t = float(scan.stamp_s)
        if t > self._now_s + _SAME_INSTANT_S:
            self._settle()  # the instant before this one is over
            self._now_s = t
        self._prune(self._now_s)
        self._note_look(scan, t)
        z = np.asarray(scan.points_m, dtype=float).reshape(-1, 2)
        z = z[np.isfinite(z).all(axis=1)]
        if not len(z) or not scan.sigma_m > 0:
            return True
        self.detections_applied += len(z)
        self._unsettled = True
        for f in self._filters:
            f.predict_to(t, cfg.accel_psd_m2ps3, cfg.velocity_tau_s)
        r = float(scan.sigma_m) ** 2 * np.eye(2)
        confirmed, tentative, newborn = self._candidates(t)
        gated = self._reacquiring(confirmed, z, t, self._distances(confirmed, z, r))
        left = self._assign(confirmed, gated, z, np.arange(len(z)), r, t, scan.vehicle)
        # step 6: what lies near a confirmed track is its clutter, never a new track
        near = (gated[0][:, left] <= cfg.exclusion_chi2).any(axis=0)
        left = left[~near]
        for group in (tentative, newborn):
            left = self._assign(group, self._distances(group, z[left], r), z, left, r, t,
                                scan.vehicle)
        for j in left:
            self._filters.append(_Filter(z[j], float(scan.sigma_m), t, scan.vehicle,
                                         cfg.init_speed_sigma_mps))
        return True

    def _note_look(self, scan: TargetScan, t_s: float) -> None:
        """Step 2b: mark the confirmed tracks this look should have seen: a full-circle
        (downward, unoccluded) view whose range holds the track's predicted position with
        ``miss_sigmas`` of its uncertainty to spare. A sector sensor's look says nothing: an
        obstacle the tracker does not know may hide the target from it."""
        rng_m, fov_rad = scan.view
        if fov_rad < 2.0 * math.pi - 1e-9:
            return
        cfg = self.config
        x, y = float(scan.pose[0]), float(scan.pose[1])
        for f in self._filters:
            if not f.confirmed:
                continue
            _, state, cov = f.predicted(t_s, cfg.accel_psd_m2ps3, cfg.velocity_tau_s)
            sigma = math.sqrt(max(float(np.linalg.eigvalsh(cov[:2, :2]).max()), 0.0))
            if math.hypot(state[0] - x, state[1] - y) + cfg.miss_sigmas * sigma <= rng_m:
                f.looked = True
                self._unsettled = True

    def _settle(self) -> None:
        """Steps 7-8 for the scans applied since the last time: once their instant is over,
        so that they are alike in whatever order that instant's scans came; and the misses
        of step 2b counted, a track missed ``miss_limit`` instants running dropped."""
        if self._unsettled:
            self._unsettled = False
            for f in self._filters:
                if f.hit:
                    f.misses = 0
                elif f.looked:
                    f.misses += 1
                f.hit = f.looked = False
            self._filters = [f for f in self._filters if f.misses < self.config.miss_limit]
            self._confirm()
            self._merge()

    def _candidates(self, t_s: float) -> tuple[list[_Filter], list[_Filter], list[_Filter]]:
        """The tracks a scan at ``t_s`` is associated with, in three stages: the confirmed and
        the tentative tracks, then the tracks other scans of its instant started (what is
        left of their detections meets what is left of this one's, in whatever order)."""
        confirmed, tentative, newborn = [], [], []
        for f in self._filters:
            if abs(f.born_s - t_s) <= _SAME_INSTANT_S:
                newborn.append(f)
            elif f.confirmed:
                confirmed.append(f)
            else:
                tentative.append(f)
        return confirmed, tentative, newborn

    @staticmethod
    def _distances(group: list[_Filter], z: np.ndarray, r: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """d^2 (T4) of every detection z (D, 2) to every track of ``group`` (G,), as predicted
        to its time before any update there, and the cost of each pair (T5); both (G, D)."""
        d2 = np.empty((len(group), len(z)))
        cost = np.empty((len(group), len(z)))
        for i, f in enumerate(group):
            # (T4) y = z - H x, S = H P H^T + R, d^2 = y^T S^-1 y (x, P: the prior at t_s)
            y = z - _H @ f.prior_x
            s = _H @ f.prior_P @ _H.T + r
            d2[i] = np.einsum("ni,ij,nj->n", y, np.linalg.inv(s), y)
            # (T5) c = d^2 + ln det S
            cost[i] = d2[i] + math.log(np.linalg.det(s))
        return d2, cost

    def _reacquiring(self, group: list[_Filter], z: np.ndarray, t_s: float,
                     gated: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Step 4b: a track unobserved for ``coast_s`` takes a detection only within
        ``reacquire_m`` of where it predicts its target: its covariance has grown to gate
        other targets' detections too, which would drag it onto them."""
        d2, cost = gated
        cfg = self.config
        for i, f in enumerate(group):
            if t_s - f.last_seen_s >= cfg.coast_s:
                far = np.hypot(*(z - f.prior_x[:2]).T) > cfg.reacquire_m
                d2[i, far] = np.inf
        return d2, cost

    def _assign(self, group: list[_Filter], gated: tuple[np.ndarray, np.ndarray],
                z: np.ndarray, left: np.ndarray, r: np.ndarray, t_s: float, vehicle: str
                ) -> np.ndarray:
        """Assign the detections ``z[left]`` to the tracks of ``group`` by global nearest
        neighbour within the gate (step 5; ``gated``: their d^2 and costs (G, len(left)) from
        :meth:`_distances`) and update the tracks; the indexes of the detections left over."""
        if not group or not len(left):
            return left
        d2, cost = gated
        cost = np.where(d2 <= self.config.gate_chi2, cost, _OUT_OF_GATE)
        rows, cols = linear_sum_assignment(cost)
        used = np.zeros(len(left), dtype=bool)
        for i, j in zip(rows, cols):
            if cost[i, j] >= _OUT_OF_GATE:
                continue
            f = group[i]
            f.update(z[left[j]], r)
            if abs(f.born_s - t_s) <= _SAME_INSTANT_S:  # its birth, whichever scan came first
                f.birth = min(f.birth, (t_s, float(z[left[j], 0]), float(z[left[j], 1])))
            f.hits += 1
            f.hit = True
            f.last_seen_s = max(f.last_seen_s, t_s)
            f.sources.add(vehicle)
            used[j] = True
        return left[~used]

    def _prune(self, now_s: float) -> None:
        cfg = self.config
        self._filters = [f for f in self._filters if
                         (now_s - f.last_seen_s <= cfg.death_s and not self._lost(f, now_s)
                          if f.confirmed else now_s - f.first_seen_s <= cfg.birth_window_s)]

    def _lost(self, f: _Filter, now_s: float) -> bool:
        """Whether a track, unobserved, no longer knows where its target is: the largest
        standard deviation of its position at ``now_s`` beyond ``lost_sigma_m`` (a gate that
        wide would take another target's detections)."""
        cfg = self.config
        if now_s - f.last_seen_s < cfg.coast_s:
            return False
        _, _, cov = f.predicted(now_s, cfg.accel_psd_m2ps3, cfg.velocity_tau_s)
        return float(np.linalg.eigvalsh(cov[:2, :2]).max()) > cfg.lost_sigma_m ** 2

    def _confirm(self) -> None:
        """Step 7: the tentative tracks with enough hits get the next ids, in the order they
        began."""
        cfg = self.config
        ready = sorted((f for f in self._filters if not f.confirmed and
                        f.hits >= cfg.birth_hits and
                        f.last_seen_s - f.first_seen_s <= cfg.birth_window_s),
                       key=lambda f: f.birth)
        for f in ready:
            f.track_id = self._next_id
            self._next_id += 1

    def _merge(self) -> None:
        """Step 8 (T6): a confirmed track that describes the target of an older one joins it
        (T7); the threshold is wider where one of the two has gone unobserved for
        ``coast_s``, and their positions must be within ``merge_distance_m``."""
        cfg = self.config
        q, tau = cfg.accel_psd_m2ps3, cfg.velocity_tau_s
        tracks = sorted((f for f in self._filters if f.confirmed),
                        key=lambda f: (f.first_seen_s, f.track_id))
        gone: set[int] = set()
        for a_i, a in enumerate(tracks):
            if a.track_id in gone:
                continue
            for b in tracks[a_i + 1:]:
                if b.track_id in gone:
                    continue
                t = max(a.t_s, b.t_s)
                _, xa, pa = a.predicted(t, q, tau)
                _, xb, pb = b.predicted(t, q, tau)
                dx = xa - xb
                # (T6) d^2 = (x_a - x_b)^T (P_a + P_b)^-1 (x_a - x_b)
                d2 = float(dx @ np.linalg.solve(pa + pb, dx))
                coasting = self._now_s - min(a.last_seen_s, b.last_seen_s) >= cfg.coast_s
                # a coasting track's covariance grows to hold whatever is near it: two
                # tracks a metre apart are two targets, however uncertain one of them is
                near = float(np.hypot(*(xa[:2] - xb[:2]))) <= cfg.merge_distance_m
                if near and d2 <= (cfg.coast_merge_chi2 if coasting else cfg.merge_chi2):
                    a.absorb(b, q, tau)
                    gone.add(b.track_id)
        if gone:
            self._filters = [f for f in self._filters if f.track_id not in gone]

    # -- output ------------------------------------------------------------------------------
    def tracks(self, t_s: float) -> tuple[Track, ...]:
        """The confirmed tracks alive at ``t_s`` (observed within ``death_s``, not lost), each
        predicted to ``t_s`` (not before its own time) without changing its filter, by id.
        The instant of the last scans applied is taken to be over (steps 7-8)."""
        self._settle()
        q, death = self.config.accel_psd_m2ps3, self.config.death_s
        tau = self.config.velocity_tau_s
        alive = [f for f in sorted(self._filters, key=lambda f: f.track_id)
                 if f.confirmed and t_s - f.last_seen_s <= death and not self._lost(f, t_s)]
        return tuple(f.record(t_s, q, tau) for f in alive)
