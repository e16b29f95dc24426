"""What ``coopnav run`` is asked to fly (:class:`RunOptions`), its limits and constants, how the
wait for its end came out (:class:`Outcome`), its folder, and :class:`RunError`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from vehicles.scenario import Scenario

from gcs.planner.kinds import PlannerKind
from sitl.link.faults import LinkFaults

#: wall seconds the children may take to be ready (loaded, connected, subscribed)
STARTUP_TIMEOUT_WALL_S = 120.0
#: wall seconds between progress lines
PROGRESS_WALL_S = 2.0
UAV_SYSID, UGV_SYSID = 1, 2
#: the children started again when they end during a run (each at most MAX_RESTARTS times):
#: the fusion node, which rejoins the clock and catches up on the scans it missed, and the
#: ground station, killed (by a signal) before the mission's end, which takes it over
RESTARTABLE = ("fusion", "gcs")
MAX_RESTARTS = 3


class RunError(Exception):
    """A run that could not be carried out (one line)."""


@dataclass(frozen=True)
class RunOptions:
    scenario: str = "paper"
    planner: PlannerKind = PlannerKind.ADP
    #: simulated seconds per wall second at the most (math.inf: as fast as the processes go)
    speedup: float = 10.0
    out: Path = Path("runs")
    with_uav: bool = True
    #: printed progress (None: quiet)
    progress: Callable[[str], None] | None = print
    #: wall seconds the world may be held by a participant before the run fails
    hold_timeout_s: float = 60.0
    #: the faults of each vehicle's MAVLink link, each way (any: a lockstep linkproxy in
    #: front of each vehicle), and the seed of their draws
    link_faults: LinkFaults = LinkFaults()
    link_seed: int = 0
    #: MAVLink 2 signing on every vehicle link and zenoh authentication on every session,
    #: with a key and credentials made for the run (:mod:`sitl.run.runsecrets`)
    secure: bool = False
    #: the vehicles: coopnav's own SITL ("coopnav") or ArduPilot's ("ardupilot",
    #: :mod:`sitl.run.ardupilot_mission`), whose folder is ``ardupilot_dir`` (None:
    #: ``$COOPNAV_ARDUPILOT``)
    autopilot: str = "coopnav"
    ardupilot_dir: Path | None = None
    #: the log's figure and measures made in a process of their own: for a process that flies
    #: mission after mission (a soak, a benchmark), whose heap would keep what reading each
    #: whole log leaves; a run on its own makes them in its own process, which ends after it
    analyse_apart: bool = False


@dataclass
class Outcome:
    """How the wait for the ground station ended, besides its end of mission."""

    crashed: list[str] = field(default_factory=list)
    #: the vehicles (or their link proxies) that ended during the mission, which went on
    lost: list[str] = field(default_factory=list)
    #: the children started again after they ended, once for each time
    restarts: list[str] = field(default_factory=list)
    interrupted: bool = False
    held_by: list[str] = field(default_factory=list)
    startup_wall_s: float | None = None


def run_folder(opts: RunOptions, scenario: Scenario) -> Path:
    """A new folder for the run: ``OUT/SCENARIO-PLANNER-STAMP`` (``-2`` and on, if taken)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    kind = "" if opts.autopilot == "coopnav" else f"-{opts.autopilot}"
    run_dir = opts.out / f"{scenario.name}-{opts.planner.value}{kind}-{stamp}"
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = opts.out / f"{scenario.name}-{opts.planner.value}{kind}-{stamp}-{suffix}"
    return run_dir
