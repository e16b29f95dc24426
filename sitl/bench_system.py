"""``coopnav bench system``: the multi-process mission (``coopnav run``) on one scenario at each
speedup, side by side: success, goals, completion time, collisions, the real-time factor the
processes achieved (simulated seconds per wall second of the rover's true poses as they
arrived), and each process's share of one CPU core."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence, TextIO

from gcs.planner import PlannerKind
from gcs.run import RunOptions, RunSummary, run
from sitl.bench_planners import Progress

PROCESSES = ("gcs", "fusion", "record", "uav", "ugv")


@dataclass(frozen=True)
class SystemRow:
    speedup: float
    success: bool
    goals_reached: int
    goals: int
    completion_time_s: float | None
    collisions: int
    realtime_factor: float
    wall_s: float
    #: CPU seconds of each process over the run per wall second of it (1.0 = one core)
    cpu_share: dict[str, float]
    reason: str
    log: str


def row_of(speedup: float, s: RunSummary) -> SystemRow:
    share = {n: c / s.wall_s for n, c in s.cpu_s.items()} if s.wall_s > 0 else {}
    return SystemRow(speedup, s.success, s.goals_reached, s.goals, s.completion_time_s,
                     s.collisions, s.realtime_factor, s.wall_s, share, s.reason,
                     str(s.log_path))


def bench_system(scenario: str, planner: PlannerKind, speedups: Sequence[float], out_dir: Path,
                 json_path: Path | None, out: TextIO = sys.stdout) -> int:
    progress = Progress(len(speedups))
    rows = []
    for k in speedups:
        summary = run(RunOptions(scenario, planner, k, out_dir, progress=None))
        rows.append(row_of(k, summary))
        progress.step(f"{k:g}x: {'ok' if summary.success else 'FAILED'}")
    print(f"{scenario}, planner {planner.value}: the multi-process mission at each speedup",
          file=out)
    head = " ".join(f"{n:>6s}" for n in PROCESSES)
    print(f"speedup  success  goals   time s  collis.  achieved   wall s   CPU {head}", file=out)
    for r in rows:
        done = f"{r.completion_time_s:8.1f}" if r.completion_time_s is not None else "       -"
        cpu = " ".join(f"{r.cpu_share.get(n, float('nan')):6.0%}" for n in PROCESSES)
        print(f"{r.speedup:6g}x  {'yes' if r.success else 'NO':>7s}  {r.goals_reached}/{r.goals}"
              f"  {done}  {r.collisions:7d}  {r.realtime_factor:7.1f}x  {r.wall_s:7.1f}   "
              f"    {cpu}", file=out)
    for r in rows:
        if not r.success:
            print(f"  {r.speedup:g}x: {r.reason} ({r.log})", file=out)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps({"scenario": scenario, "planner": planner.value,
                                         "runs": [asdict(r) for r in rows]}, indent=2))
    return 0
