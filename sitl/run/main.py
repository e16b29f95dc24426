"""``coopnav run``'s entry: the mission with coopnav's own vehicles (:mod:`sitl.run.mission`) or
ArduPilot's (:mod:`sitl.run.ardupilot_mission`), and its summary printed."""

from __future__ import annotations

from sitl.run.ardupilot_mission import run_ardupilot
from sitl.run.mission import run
from sitl.run.options import RunOptions

def run_main(opts: RunOptions) -> int:
    if opts.autopilot == "ardupilot":
        summary = run_ardupilot(opts)
    else:
        summary = run(opts)
    for line in summary.lines():
        print(line, flush=True)
    if summary.interrupted:
        return 130
    return 0 if summary.success else 1
