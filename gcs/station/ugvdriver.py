"""Driving the UGV along the plan in force, with a short mission horizon.

Owns :class:`UgvDriver`, the part of the :class:`~gcs.station.manager.MissionManager` that
turns each plan into what the UGV is told: for a path, a mission of its next
``upload_waypoints`` waypoints (a round trip of the mission protocol per item keeps an upload
short), uploaded when it leaves the uploaded one by more than ``path_change_m``, restarted from
item 1 and flown in AUTO, and put back in AUTO when something else took it out; for a planner
that steers by velocity, GUIDED velocity targets; for an unreachable goal without a path, HOLD.
It keeps one upload in flight at a time, and tells the manager when the mission it uploaded
calls for a replan: the UGV past the first waypoint of a partial mission (the next ones are to
go up), or its mission complete short of the goal. Each upload the UGV takes, and what it puts
right, it tells the mission's recorder (its :class:`~gcs.station.missionrecords.UploadLog`
port); it knows nothing of the manager.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gcs.planner.records import Plan
from gcs.station.exchanges import Exchange
from gcs.station.missionitems import waypoints_from_enu
from gcs.station.missionrecords import ManagerConfig, UploadLog
from gcs.station.watchedrequests import WatchedRequests
from vehicles.mavlink import mavlink
from vehicles.scenario import GeoOrigin

if TYPE_CHECKING:
    from gcs.station.mavclient import VehicleClient

__all__ = ["UgvDriver"]


class UgvDriver:
    """The UGV's mission and guided targets from the plan in force (see the module
    docstring); its requests go through ``requests``, its uploads and events to ``recorder``."""

    def __init__(self, ugv: "VehicleClient", origin: GeoOrigin, config: ManagerConfig,
                 requests: WatchedRequests, recorder: UploadLog) -> None:
        self.ugv = ugv
        self.origin = origin
        self.config = config
        self.requests = requests
        self.recorder = recorder
        #: the waypoints the UGV's mission holds (None: none it is to fly)
        self._uploaded: np.ndarray | None = None
        #: the plan whose waypoints were last found the same as ``_uploaded`` (or uploaded):
        #: neither changes until the next replan, and neither would the comparison
        self._settled: Plan | None = None
        #: the path upload in flight: its exchange, waypoints and plan
        self._upload: tuple[Exchange, np.ndarray, Plan] | None = None

    def forget(self) -> None:
        """Forget what was uploaded and the upload in flight: the next plan goes up anew."""
        self._uploaded = self._settled = None
        self._upload = None

    def drive(self, t_s: float, plan: Plan | None) -> None:
        """The UGV told what ``plan`` asks of it, this period."""
        if plan is None or not self._upload_settled():
            return  # one upload at a time; the plan is compared again once it has ended
        if plan.velocity_enu_mps is not None:
            self.requests.ensure_mode("ugv", self.ugv, "GUIDED")
            self.requests.send("ugv", t_s,
                               lambda: self.ugv.set_velocity_target_enu(*plan.velocity_enu_mps))
            return
        if len(plan.path_m) < 2:  # nowhere to go (or to wait: for a target to be found)
            self.requests.ensure_mode("ugv", self.ugv, "HOLD")
            self._uploaded = self._settled = None
            return
        if plan is self._settled:
            self._keep_auto(t_s)
            return
        waypoints = self._horizon(plan)
        if self._path_changed(waypoints):
            # uploaded, restarted from its first waypoint (ArduPilot keeps the item it had
            # before an upload), and flown in AUTO
            exchange = self.ugv.begin_fly_mission(waypoints_from_enu(self.origin, waypoints, 0.0))
            self._upload = (exchange, waypoints, plan)
            self.requests.watch("ugv", exchange)
        else:
            self._settled = plan

    def _upload_settled(self) -> bool:
        """Whether no path upload is under way; one that has just succeeded is now the
        uploaded path."""
        if self._upload is None:
            return True
        exchange, waypoints, uploaded_plan = self._upload
        if not exchange.finished:
            return False
        self._upload = None
        if exchange.ok:
            self._uploaded, self._settled = waypoints, uploaded_plan
            self.recorder.path_uploaded()
        return True

    def _keep_auto(self, t_s: float) -> None:
        """Put the UGV back in AUTO if something else (its GCS failsafe, a pilot) took it out
        while it has a path to fly, as a ground station does when it is back in charge."""
        mode = self.ugv.state.mode
        if self._uploaded is not None and mode != "AUTO" and \
                not self.ugv.pending(what="mode AUTO"):
            self.recorder.event(t_s, "vehicle",
                                f"ugv: in {mode or 'an unknown mode'}, back to AUTO")
            self.requests.ensure_mode("ugv", self.ugv, "AUTO")

    # -- what calls for a replan ---------------------------------------------------------------
    def finished_short(self, t_s: float, last_replan_s: float, short_of: str) -> bool:
        """Whether the UGV reports its uploaded mission complete (MISSION_CURRENT) while it is
        still to get somewhere (``short_of``: the next goal, the target it pursues or the
        search point, as the event says): its path ended short of it, so it is replanned (once
        a replan period, counted from ``last_replan_s``)."""
        if self._uploaded is None or t_s - last_replan_s < self.config.replan_period_s:
            return False
        if getattr(self.ugv.state, "mission_state", 0) != mavlink.MISSION_STATE_COMPLETE:
            return False
        self.recorder.event(t_s, "mission", f"ugv: mission complete short of {short_of}; "
                                            "replanning")
        self._uploaded = self._settled = None  # the new path goes up even if it looks the same
        return True

    def horizon_passed(self) -> bool:
        """Whether the UGV has reached the first waypoint of a mission that holds only part of
        its path (MISSION_CURRENT past item 1): the next waypoints are to go up."""
        k = self.config.upload_waypoints
        plan = self._settled
        if k <= 0 or plan is None or self._upload is not None or self._uploaded is None or \
                len(plan.path_m) - 1 <= k:
            return False
        return getattr(self.ugv.state, "mission_seq", 0) >= 2

    # -- the mission horizon -------------------------------------------------------------------
    def _horizon(self, plan: Plan) -> np.ndarray:
        """The waypoints of ``plan`` that go up: its next ``upload_waypoints`` (or all), from
        the first the UGV is not already within ``waypoint_reached_m`` of (a mission of
        waypoints it stands on would be complete at once, and so would the same one
        replanned, with the UGV never moving)."""
        k = self.config.upload_waypoints
        ahead = plan.path_m[1:]
        position = self.ugv.pos_enu_m
        if position is not None and len(ahead) > 1:
            near = np.hypot(ahead[:-1, 0] - position[0], ahead[:-1, 1] - position[1]) \
                <= self.config.waypoint_reached_m
            ahead = ahead[int(np.argmin(near)) if not near.all() else len(near):]
        return ahead[:k] if k > 0 else ahead

    def _path_changed(self, waypoints: np.ndarray) -> bool:
        old = self._uploaded
        if old is None or len(old) != len(waypoints):
            return True
        return bool(np.max(np.hypot(*(old - waypoints).T)) > self.config.path_change_m)
