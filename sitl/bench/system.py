"""``coopnav bench system``: the multi-process mission (``coopnav run``) on one scenario at each
speedup, side by side: success, goals, completion time and how far each run's goal times are
from the first run's (the lockstep clock makes them the same), collisions, the real-time factor
the processes achieved (simulated seconds per wall second of the rover's true poses as they
arrived), each process's share of one CPU core, and the clock's own cost: its grants per wall
second and the share of a core of ``coopnav run`` (the clock master)."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence, TextIO

from gcs.planner.kinds import PlannerKind
from gcs.log.record import speedup_text
from sitl.run.mission import run
from sitl.run.options import RunOptions
from sitl.run.summary import RunSummary
from sitl.bench.planners import Progress

PROCESSES = ("gcs", "fusion", "record", "uav", "ugv")


@dataclass(frozen=True)
class SystemRow:
    speedup: float
    success: bool
    goals_reached: int
    goals: int
    completion_time_s: float | None
    goal_times_s: list[float]
    collisions: int
    realtime_factor: float
    wall_s: float
    #: CPU seconds of each process over the run per wall second of it (1.0 = one core)
    cpu_share: dict[str, float]
    #: the clock's grants per wall second, and the clock master's share of a core
    grants_per_wall_s: float
    master_share: float
    startup_wall_s: float | None
    reason: str
    log: str
    #: per process: its rounds and, per round, the wall milliseconds it spent waiting (for the
    #: grant and its inputs), working and sending (publishing, its done included)
    rounds: dict[str, dict[str, float]]


def row_of(speedup: float, s: RunSummary) -> SystemRow:
    share = {n: c / s.wall_s for n, c in s.cpu_s.items()} if s.wall_s > 0 else {}
    grants = (s.grants - 1) / s.clock_wall_s if s.grants > 1 and s.clock_wall_s > 0 \
        else math.nan
    return SystemRow(speedup, s.success, s.goals_reached, s.goals, s.completion_time_s,
                     list(s.goal_times_s), s.collisions, s.realtime_factor, s.wall_s, share,
                     grants, s.master_cpu_s / s.wall_s if s.wall_s > 0 else math.nan,
                     s.startup_wall_s, s.reason, str(s.log_path),
                     {name: {"rounds": w.rounds, **w.per_round_ms()}
                      for name, w in sorted(s.rounds.items())})


def _print_rounds(rows: Sequence[SystemRow], out: TextIO) -> None:
    """Per speedup, each process's wall milliseconds per round spent waiting, working and
    sending."""
    print("a round, per process: wall ms waiting / working / sending", file=out)
    print("speedup" + "".join(f"  {n:>20s}" for n in PROCESSES), file=out)
    for r in rows:
        k = speedup_text(r.speedup)
        cells = []
        for n in PROCESSES:
            split = r.rounds.get(n)
            cells.append(f"{split['wait_ms']:6.2f} / {split['work_ms']:4.2f} / "
                         f"{split['send_ms']:4.2f}" if split else "-")
        print(f"{k if k == 'max' else k + 'x':>7s}" + "".join(f"  {c:>20s}" for c in cells),
              file=out)


def goal_spread_s(row: SystemRow, first: SystemRow) -> float:
    """The largest difference between this row's goal times and the first row's (inf when
    they did not reach the same goals)."""
    if len(row.goal_times_s) != len(first.goal_times_s):
        return math.inf
    return max((abs(a - b) for a, b in zip(row.goal_times_s, first.goal_times_s)), default=0.0)


def bench_system(scenario: str, planner: PlannerKind, speedups: Sequence[float], out_dir: Path,
                 json_path: Path | None, out: TextIO = sys.stdout) -> int:
    progress = Progress(len(speedups))
    rows = []
    for k in speedups:
        summary = run(RunOptions(scenario, planner, k, out_dir, progress=None,
                                 analyse_apart=True))
        rows.append(row_of(k, summary))
        progress.step(f"{speedup_text(k)}: {'ok' if summary.success else 'FAILED'}")
    print(f"{scenario}, planner {planner.value}: the multi-process mission at each speedup "
          f"(lockstep clock)", file=out)
    head = " ".join(f"{n:>6s}" for n in PROCESSES)
    print(f"speedup  success  goals   time s  vs 1st  collis.  achieved   wall s  grants/s  "
          f"clock  CPU {head}", file=out)
    for r in rows:
        done = f"{r.completion_time_s:8.1f}" if r.completion_time_s is not None else "       -"
        spread = goal_spread_s(r, rows[0])
        cpu = " ".join(f"{r.cpu_share.get(n, float('nan')):6.0%}" for n in PROCESSES)
        k = speedup_text(r.speedup)
        print(f"{k if k == 'max' else k + 'x':>7s}  {'yes' if r.success else 'NO':>7s}  "
              f"{r.goals_reached}/{r.goals}  {done}  {spread:6.3f}  {r.collisions:7d}  "
              f"{r.realtime_factor:7.1f}x  {r.wall_s:7.1f}  {r.grants_per_wall_s:8.0f}  "
              f"{r.master_share:5.0%}      {cpu}", file=out)
    _print_rounds(rows, out)
    for r in rows:
        if not r.success:
            print(f"  {speedup_text(r.speedup)}: {r.reason} ({r.log})", file=out)
    print("  vs 1st: the largest difference of the goal times from the first row's (s); "
          "clock: coopnav run's share of a core (the clock master)", file=out)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        rows_json = [{**asdict(r), "speedup": speedup_text(r.speedup)} for r in rows]
        json_path.write_text(json.dumps({"scenario": scenario, "planner": planner.value,
                                         "runs": rows_json}, indent=2))
    return 0
