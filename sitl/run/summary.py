"""The summary of a run that has ended (:class:`RunSummary`, :func:`summarise`): the ground
station's end of mission as the follower heard it, what the run saw of its children, and the
log's figure and per-target measures (drawn once the log is closed)."""

from __future__ import annotations

import logging
import multiprocessing
from dataclasses import dataclass, field
from pathlib import Path

from vehicles.scenario import Scenario
from vehicles.clock import completion_text, goal_times_text
from fusion.clock.protocol import RoundWall

from gcs.log.mcaplog import LogError, read_log
from gcs.log.targets import TargetMeasures
from sitl.run.follower import Follower
from sitl.run.options import Outcome, RunOptions

log = logging.getLogger(__name__)

@dataclass
class RunSummary:
    scenario: str
    planner: str
    success: bool
    status: str
    reason: str
    goals: int
    goals_reached: int
    completion_time_s: float | None
    collisions: int
    path_length_m: float
    #: simulated seconds from the mission's start to its end
    mission_s: float
    #: wall seconds of the whole run, start-up and shut-down included
    wall_s: float
    #: simulated seconds per wall second, as the rover's true poses arrived
    realtime_factor: float
    log_path: Path
    plot_path: Path | None
    crashed: list[str] = field(default_factory=list)
    interrupted: bool = False
    #: CPU seconds of each child over the run (to its last sample)
    cpu_s: dict[str, float] = field(default_factory=dict)
    #: wall seconds from the start of the children until every one was ready (t = 0)
    startup_wall_s: float | None = None
    #: the participants that held the world past the hold timeout (the run failed)
    held_by: list[str] = field(default_factory=list)
    #: the clock's grants and the wall seconds they took (grant 0 to the last)
    grants: int = 0
    clock_wall_s: float = 0.0
    #: CPU seconds of this process (the clock master and the progress) over the run
    master_cpu_s: float = 0.0
    #: when each goal was reached (t, as the ground station's goal events say), in order
    goal_times_s: list[float] = field(default_factory=list)
    #: per target of the scenario, from the log: its detection, measurement and tracking
    targets: tuple[TargetMeasures, ...] = ()
    #: the vehicles (or their link proxies) that ended during the mission, which went on
    lost: list[str] = field(default_factory=list)
    #: the children started again after they ended, once for each time
    restarts: list[str] = field(default_factory=list)
    #: signed MAVLink and authenticated zenoh (``--secure``)
    secure: bool = False
    #: when the mission started (t; None: it never did)
    start_s: float | None = None
    #: each lockstep participant's rounds and where their wall time went
    rounds: dict[str, RoundWall] = field(default_factory=dict)

    def _span(self) -> str:
        if self.start_s is None:
            return "did not start"
        return f"t = {self.start_s:.1f} s to {self.start_s + self.mission_s:.1f} s " \
               f"({self.mission_s:.1f} s simulated)"

    def lines(self) -> list[str]:
        done = completion_text(self.completion_time_s, self.start_s or 0.0) \
            if self.completion_time_s is not None else "-"
        verdict = "SUCCEEDED" if self.success else "FAILED"
        out = [f"mission {verdict}: {self.reason}",
               f"  goals reached    {self.goals_reached}/{self.goals}",
               f"  goal times (t)   {goal_times_text(self.goal_times_s)}",
               f"  completion time  {done}",
               f"  collisions       {self.collisions}",
               f"  path length      {self.path_length_m:.2f} m",
               f"  mission          {self._span()}, real-time factor "
               f"{self.realtime_factor:.1f}x ({self.wall_s:.1f} s wall in all)"]
        if self.startup_wall_s is not None:
            out.append(f"  start-up         {self.startup_wall_s:.1f} s wall, before t = 0")
        if self.grants > 1 and self.clock_wall_s > 0:
            out.append(f"  clock            {self.grants} grants, "
                       f"{(self.grants - 1) / self.clock_wall_s:.0f} per wall second")
        if self.cpu_s:
            out.append("  CPU seconds      " + ", ".join(f"{n} {c:.1f}"
                                                         for n, c in self.cpu_s.items()))
        if self.crashed:
            out.append(f"  crashed          {', '.join(self.crashed)}")
        if self.lost:
            out.append(f"  lost             {', '.join(self.lost)} (ended during the mission, "
                       "which went on without it)")
        if self.secure:
            out.append("  secured          MAVLink 2 signing, zenoh authentication (a key and "
                       "credentials of the run's, removed)")
        if self.restarts:
            out.append("  restarted        " + ", ".join(
                f"{n} {self.restarts.count(n)}x" for n in dict.fromkeys(self.restarts)))
        if self.held_by:
            out.append(f"  held by          {', '.join(self.held_by)}")
        if self.targets:
            n = len(self.targets)
            out.append(f"  targets          {sum(m.detected for m in self.targets)}/{n} "
                       f"detected, {sum(m.ugv_measured for m in self.targets)}/{n} measured "
                       "by the UGV")
        out.append(f"log:  {self.log_path}")
        out.append(f"plot: {self.plot_path if self.plot_path else '-'}")
        return out


def summarise(opts: RunOptions, scenario: Scenario, follower: Follower, log_path: Path,
              gcs_status: int | None, outcome: Outcome, ugv_lost: list[str], wall_s: float,
              cpu_s: dict[str, float], master_cpu_s: float, stats=None) -> RunSummary:
    """The summary of a run that has ended: the ground station's end of mission as the
    ``follower`` heard it, what the run saw of its children (``outcome``; ``ugv_lost``: the
    rover's parts among them), the log's figure and target measures, the clock's ``stats``
    (None: no lockstep clock)."""
    end = follower.end_event()
    data = (end or {}).get("data", {})
    reached = int(data.get("goals_reached", 0) or 0)
    status = str(data.get("status", "failed"))
    crashed, interrupted = outcome.crashed, outcome.interrupted
    reason = (end or {}).get("text") or (
        "interrupted" if interrupted else
        f"{', '.join(crashed)} ended unexpectedly" if crashed else
        f"held by {', '.join(outcome.held_by)} for {opts.hold_timeout_s:g} s"
        if outcome.held_by else "no end of mission from the ground station")
    if ugv_lost:
        reason += f" ({', '.join(ugv_lost)} ended unexpectedly)"
    success = status == "succeeded" and follower.collisions == 0 and not crashed and \
        not interrupted and not outcome.held_by and gcs_status == 0 and not ugv_lost
    plot_path, targets = _analysed(log_path, log_path.parent / "run.png", bool(scenario.targets),
                                   opts.analyse_apart)
    success = success and all(m.detected and m.ugv_measured for m in targets) and \
        len(targets) == len(scenario.targets)
    mission_s = 0.0
    if follower.started_s is not None and follower.ended_s is not None:
        mission_s = follower.ended_s - follower.started_s
    completion = data.get("completion_time_s")
    return RunSummary(scenario.name, opts.planner.value, success, status, reason,
                      len(scenario.goals), reached,
                      float(completion) if completion is not None else None,
                      follower.collisions, follower.path_length_m(), mission_s, wall_s,
                      follower.achieved_realtime_factor(), log_path, plot_path,
                      crashed, interrupted, cpu_s, outcome.startup_wall_s,
                      outcome.held_by, stats.grants if stats else 0,
                      stats.wall_s if stats else 0.0, master_cpu_s,
                      follower.goal_times_s(), targets, outcome.lost, outcome.restarts,
                      opts.secure, follower.started_s, dict(stats.rounds) if stats else {})


def _analysed(log_path: Path, png: Path, with_targets: bool, apart: bool
              ) -> tuple[Path | None, tuple[TargetMeasures, ...]]:
    """The paper's figure drawn from the log, and the per-target measures; ``apart``: made in a
    process of their own (reading a whole log makes a great many small objects, and the heap of
    a process that runs mission after mission would keep the arenas they leave)."""
    if not apart:
        return _analyse(log_path, png, with_targets)
    context = multiprocessing.get_context("spawn")
    with context.Pool(1) as pool:
        return pool.apply(_analyse, (log_path, png, with_targets))


def _analyse(log_path: Path, png: Path, with_targets: bool
             ) -> tuple[Path | None, tuple[TargetMeasures, ...]]:
    """The figure (None, with a warning, when it cannot be drawn) and the per-target measures
    (none, with a warning, when the log cannot be read) of one log, read once."""
    from gcs.log.measures import measures  # matplotlib's, for this process alone
    from gcs.log.scene import plot_at

    try:
        recorded = read_log(log_path)
    except (LogError, OSError, ValueError) as exc:
        log.warning("no plot: %s", exc)
        return None, ()
    try:
        plot = plot_at(recorded, png)
    except (LogError, OSError, ValueError) as exc:
        log.warning("no plot: %s", exc)
        plot = None
    try:
        targets = measures(recorded).targets if with_targets else ()
    except (LogError, OSError, ValueError) as exc:
        log.warning("no target measures: %s", exc)
        targets = ()
    return plot, targets
