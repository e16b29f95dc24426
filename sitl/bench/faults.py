"""``coopnav bench faults``: the paper mission under each fault, its expected outcome beside the
outcome.

One ``coopnav run`` (at ``--speedup max``) a fault: lossy, duplicating, reordering, delaying
and corrupting MAVLink links (lockstep link proxies), each process killed with SIGKILL once
goal 1 is reached, a forged scan put on the bus by a session of its own, and a session
without the run's credentials trying to join a ``--secure`` run. Each row gives the expected
outcome, the outcome, whether they agree (``as_expected``), what was lost (scans missing from
the log by their sequence numbers, and the longest stretch of simulated time the log has no
true pose of the rover in, beyond twice its period) and the recovery time (wall seconds from a kill
to the restarted process's rejoining; the world holds meanwhile, so no simulated time passes).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import sys
import threading
import time
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Callable, Sequence, TextIO

from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from gcs.log.mcaplog import LogError, read_log
from gcs.planner.kinds import PlannerKind
from sitl.link.faults import LinkFaults
from sitl.run.mission import run
from sitl.run.options import RunOptions
from sitl.run.summary import RunSummary

#: the true pose's period on the bus (simulated s): a longer gap in the log is time lost
POSE_PERIOD_S = 0.1
#: wall seconds a disturbance waits for what it needs of the run (its endpoint, its pids)
DEADLINE_WALL_S = 120.0


def forged_scan(xy_m: tuple[float, float], sigma_m: float = 0.05,
                pose_xy_m: tuple[float, float] = (0.5, 0.5)) -> dict:
    """A scan payload of the UGV's sensor that no UGV made: an obstacle point at ``xy_m``."""
    return {"vehicle": "ugv", "sensor": "forward_range", "seq": 10**6, "stamp_s": 1.0,
            "pose": {"x_m": pose_xy_m[0], "y_m": pose_xy_m[1], "z_m": 0.0, "yaw_rad": 0.0},
            "sigma_m": sigma_m, "points": [list(xy_m)]}


def _succeeded(s: RunSummary, d: Path) -> bool:
    return s.success and s.collisions == 0


@dataclass(frozen=True)
class FaultCase:
    """One fault: its name, the run's options, what disturbs it (None: the options alone),
    the outcome expected, and the check that it happened (of the summary and the run's
    folder)."""

    name: str
    expected: str
    options: dict = field(default_factory=dict)
    disturb: str | None = None
    check: Callable[[RunSummary, Path], bool] = _succeeded


def _ugv_lost(s: RunSummary, d: Path) -> bool:
    landed = any(m.data.get("kind") == "landed" for m in read_log(s.log_path)
                 .on("coopnav/gcs/events"))
    return not s.success and "ugv ended unexpectedly" in s.reason and landed


def _recorder_lost(s: RunSummary, d: Path) -> bool:
    try:
        return not s.success and "record" in s.crashed and len(read_log(s.log_path).messages) > 0
    except LogError:
        return False


def _refused_by_fusion(s: RunSummary, d: Path) -> bool:
    text = "".join(p.read_text() for p in d.glob("fusion*.log"))
    return _succeeded(s, d) and "refused" in text


CASES = (
    FaultCase("no fault", "mission succeeds, no collision"),
    FaultCase("MAVLink loss 10%", "succeeds by the protocols' retries",
              {"link_faults": LinkFaults(loss=0.1)}),
    FaultCase("MAVLink loss 30%", "succeeds by the protocols' retries",
              {"link_faults": LinkFaults(loss=0.3)}),
    FaultCase("MAVLink duplication 20%", "succeeds (duplicates answered again, no harm)",
              {"link_faults": LinkFaults(dup=0.2)}),
    FaultCase("MAVLink reordering 20%", "succeeds (late datagrams taken as they come)",
              {"link_faults": LinkFaults(reorder=0.2)}),
    FaultCase("MAVLink delay 200 ms", "succeeds",
              {"link_faults": LinkFaults(delay_s=0.2)}),
    FaultCase("MAVLink corruption 10%", "succeeds (bad frames counted, dropped)",
              {"link_faults": LinkFaults(corrupt=0.1)}),
    FaultCase("fusion node killed", "restarted, catches up from the recorder; succeeds",
              disturb="kill fusion"),
    FaultCase("ground station killed", "restarted, takes the mission over; succeeds",
              disturb="kill gcs"),
    FaultCase("UAV killed", "the UGV goes on alone; succeeds", disturb="kill uav"),
    FaultCase("UGV killed", "mission ends, the UAV lands, exit 1 with the reason",
              disturb="kill ugv", check=_ugv_lost),
    FaultCase("recorder killed", "run stops naming it; the log readable to its last flush",
              disturb="kill record", check=_recorder_lost),
    FaultCase("forged scan (absurd sigma)", "refused by fusion, not fused; succeeds",
              disturb="forge", check=_refused_by_fusion),
    FaultCase("intruding session (--secure)", "cannot join: nothing it puts arrives; "
              "succeeds", {"secure": True}, disturb="intrude"),
)


@dataclass
class FaultRow:
    fault: str
    expected: str
    outcome: str
    as_expected: bool
    #: scans missing from the log (gaps in each sensor's sequence numbers)
    scans_lost: int
    #: simulated seconds the log has no true pose of the rover in, beyond its period
    log_s_lost: float
    #: wall seconds from a kill to the restarted process's rejoining (None: no restart)
    recovery_s: float | None
    wall_s: float
    log: str


class Disturbance:
    """What a case does to its run, from the run's progress lines (its first one names its
    folder and zenoh endpoint): a kill once goal 1 is reached, or a session of its own."""

    def __init__(self, what: str | None) -> None:
        self.what = what
        self.run_dir: Path | None = None
        self.endpoint: str | None = None
        self.killed_wall: float | None = None
        self._thread: threading.Thread | None = None
        self.heard: list[str] = []

    def progress(self, line: str) -> None:
        found = re.search(r"processes in (\S+), zenoh on (\S+)", line)
        if found:
            self.run_dir, self.endpoint = Path(found.group(1).rstrip(",")), found.group(2)
        goal = re.search(r"goals (\d+)/", line)
        if self.what and self._thread is None and goal and int(goal.group(1)) >= 1:
            self._thread = threading.Thread(target=self._act, daemon=True)
            self._thread.start()

    def _act(self) -> None:
        what = self.what or ""
        if what.startswith("kill "):
            pids = dict(line.split() for line in
                        (self.run_dir / "processes.txt").read_text().splitlines())
            self.killed_wall = time.time()
            os.kill(int(pids[what[5:]]), signal.SIGKILL)
            return
        # a session of its own: with no credentials (a --secure run refuses it) or on an open
        # bus, putting a forged scan on the UGV's key a few times
        sigma = 1e6 if what == "forge" else 0.05
        with Bus(BusConfig(connect=(self.endpoint,))) as bus:
            maps = threading.Event()
            bus.subscribe("coopnav/truth/**", lambda key, obj: self.heard.append(key))
            bus.subscribe("coopnav/map/obstacles", lambda key, obj: maps.set())
            # on an open bus, once it hears the fusion node (a --secure run it never hears)
            maps.wait(30.0 if what == "forge" else 5.0)
            for _ in range(5):
                bus.publish("coopnav/ugv/obstacles", forged_scan((1.0, 3.0), sigma))

    def join(self) -> None:
        if self._thread is not None:
            self._thread.join(DEADLINE_WALL_S)


def lost_in_log(log_path: Path) -> tuple[int, float]:
    """(scans missing by sequence number, simulated seconds without a rover pose beyond twice
    its period) of a run's log; what cannot be read counts as all lost (-1, inf)."""
    try:
        log = read_log(log_path)
    except LogError:
        return -1, math.inf
    seqs: dict[tuple[str, str], list[int]] = {}
    for m in log.on("coopnav/*/obstacles"):
        if m.topic != "coopnav/map/obstacles" and m.data.get("seq") != 10**6:
            seqs.setdefault((m.data.get("vehicle"), m.data.get("sensor")), []).append(
                int(m.data["seq"]))
    missing = sum(max(s) - min(s) + 1 - len(set(s)) for s in seqs.values() if s)
    stamps = sorted(m.data["stamp_s"] for m in log.on("coopnav/truth/ugv/pose"))
    gap = max((b - a for a, b in zip(stamps, stamps[1:])), default=0.0)
    # a pose goes out at the first physics step after it is due: one period late at worst
    return missing, max(gap - 2 * POSE_PERIOD_S, 0.0)


def recovery_wall_s(run_dir: Path, killed_wall: float | None, name: str) -> float | None:
    """Wall seconds from the kill to the restarted process's join (its log's time stamp)."""
    path = run_dir / f"{name}-2.log"
    if killed_wall is None or not path.exists():
        return None
    for line in path.read_text().splitlines():
        if "joined the run" in line:
            stamp = datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f").timestamp()
            return stamp - killed_wall
    return None


def run_case(case: FaultCase, out: Path, progress: Callable[[str], None] | None = None,
             scenario: str = "paper") -> FaultRow:
    disturbance = Disturbance(case.disturb)

    def say(line: str) -> None:
        disturbance.progress(line)
        if progress is not None:
            progress(line)
    opts = replace(RunOptions(scenario=scenario, planner=PlannerKind.ADP, speedup=math.inf,
                              out=out, progress=say, analyse_apart=True), **case.options)
    summary = run(opts)
    disturbance.join()
    run_dir = summary.log_path.parent
    # an intruder of a --secure run is to hear nothing of it
    ok = case.check(summary, run_dir) and not (case.disturb == "intrude" and disturbance.heard)
    scans, log_s = lost_in_log(summary.log_path)
    name = (case.disturb or "")[5:]
    verdict = "SUCCEEDED" if summary.success else "FAILED"
    outcome = f"{verdict}: {summary.reason}" + (f"; {summary.collisions} collision(s)"
                                                if summary.collisions else "")
    return FaultRow(case.name, case.expected, outcome, ok, scans, log_s,
                    recovery_wall_s(run_dir, disturbance.killed_wall, name), summary.wall_s,
                    str(summary.log_path))


def print_table(rows: Sequence[FaultRow], out: TextIO = sys.stdout) -> None:
    print(f"{'fault':30} {'as expected':>11} {'scans lost':>10} {'log s lost':>10} "
          f"{'recovery s':>10} {'wall s':>7}  outcome", file=out)
    for r in rows:
        recovery = "-" if r.recovery_s is None else f"{r.recovery_s:.1f}"
        print(f"{r.fault:30} {'yes' if r.as_expected else 'NO':>11} {r.scans_lost:>10} "
              f"{r.log_s_lost:>10.1f} {recovery:>10} {r.wall_s:>7.1f}  {r.outcome}", file=out)
    print(f"{sum(r.as_expected for r in rows)}/{len(rows)} as expected", file=out)


def bench_faults(names: str | None = None, json_path: Path | None = None,
                 out: Path = Path("runs/bench-faults"), scenario: str = "paper") -> int:
    """Run the cases (all, or those whose names contain one of the comma-separated ``names``)
    on ``scenario``, print the table, write ``{"faults": [rows]}`` to ``json_path``; 0 when
    every row is as expected."""
    wanted = [n.strip().lower() for n in names.split(",")] if names else None
    cases = [c for c in CASES if wanted is None or any(w in c.name.lower() for w in wanted)]
    rows = []
    for case in cases:
        print(f"bench faults: {case.name} ...", flush=True)
        rows.append(run_case(case, out, scenario=scenario))
    print_table(rows)
    if json_path is not None:
        json_path.write_text(json.dumps({"faults": [asdict(r) for r in rows]}, indent=1))
    return 0 if all(r.as_expected for r in rows) else 1
