"""``coopnav bench planners``: every planner on every scenario, in the deterministic harness.

Each scenario is flown once per planner by :func:`sitl.system.missionsim.run_mission` (both vehicles,
both sensors, fusion, planner and mission manager in one process); the oracle's time for the
scenario (its shortest collision-free path at the UGV's top speed) is the yardstick. One row per
planner: success rate, median and worst completion time as a ratio to the oracle's time,
collisions, minimum clearance, replan latency (median and p95), roadmap size and the in-process
real-time factor. Scenarios run in ``--jobs`` worker processes, one scenario (all planners) a job.
"""

from __future__ import annotations

import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence, TextIO

import numpy as np

from gcs.planner.planners import OraclePlanner, PlannerKind
from sitl.system.scenariogen import generate, scenario_toml
from sitl.system.missionsim import MissionResult, run_mission
from vehicles.scenario import ScenarioError, load_scenario, parse_scenario, resolve_scenario


class BenchError(ValueError):
    """A ``--planner`` or ``--scenarios`` value that names nothing runnable."""


@dataclass(frozen=True)
class ScenarioSource:
    """One scenario to fly: its name and its TOML text (text crosses process boundaries)."""

    name: str
    text: str
    source: str


def parse_planners(text: str) -> tuple[PlannerKind, ...]:
    out = []
    for item in filter(None, (t.strip() for t in text.split(","))):
        try:
            out.append(PlannerKind(item))
        except ValueError:
            raise BenchError(f"--planner: {item!r} is not one of "
                             f"{', '.join(k.value for k in PlannerKind)}") from None
    if not out:
        raise BenchError("--planner: expected planner names separated by commas")
    return tuple(dict.fromkeys(out))


def resolve_scenarios(text: str, seed: int) -> list[ScenarioSource]:
    """``paper,random:50,dir/,file.toml``: built-in names, N generated scenarios (from
    ``seed``), directories (every ``*.toml`` in them) and files."""
    out: list[ScenarioSource] = []
    for item in filter(None, (t.strip() for t in text.split(","))):
        if item.startswith("random:"):
            try:
                count = int(item.split(":", 1)[1])
            except ValueError:
                count = -1
            if count < 1:
                raise BenchError(f"--scenarios: {item!r}: expected random:N with N >= 1")
            out += [ScenarioSource(s.name, scenario_toml(s), f"random seed {seed}")
                    for s in generate(count, seed)]
            continue
        path = Path(item)
        files = sorted(path.glob("*.toml")) if path.is_dir() else None
        if files is not None and not files:
            raise BenchError(f"--scenarios: {item}: a directory with no *.toml files")
        for f in files if files is not None else [None]:
            try:
                resolved = resolve_scenario(f if f is not None else item)
                scenario = load_scenario(resolved)
            except ScenarioError as e:
                raise BenchError(f"--scenarios: {e}") from None
            out.append(ScenarioSource(scenario.name, resolved.read_text(encoding="utf-8"),
                                      str(resolved)))
    if not out:
        raise BenchError("--scenarios: expected scenario names, files, directories or random:N")
    return out


def fly_scenario(source: ScenarioSource, planners: Sequence[PlannerKind]) -> list[MissionResult]:
    """Every planner on one scenario (the oracle built once for all of them)."""
    scenario = parse_scenario(source.text, source=source.source)
    oracle = OraclePlanner.for_scenario(scenario)
    return [run_mission(scenario, kind, oracle=oracle) for kind in planners]


@dataclass
class PlannerRow:
    planner: str
    missions: int
    success_rate: float
    time_ratio_median: float | None
    time_ratio_worst: float | None
    collisions: int
    min_clearance_m: float
    replan_median_ms: float | None
    replan_p95_ms: float | None
    roadmap_nodes: int
    roadmap_edges: int
    realtime_factor: float


def summarise(kind: PlannerKind, results: Sequence[MissionResult]) -> PlannerRow:
    ratios = [r.time_ratio for r in results if r.success and r.time_ratio is not None]
    replans = [ms for r in results for ms in r.replan_ms]
    sim = sum(r.sim_s for r in results)
    wall = sum(r.wall_s for r in results)
    return PlannerRow(
        planner=kind.value, missions=len(results),
        success_rate=sum(r.success for r in results) / len(results) if results else 0.0,
        time_ratio_median=float(np.median(ratios)) if ratios else None,
        time_ratio_worst=float(np.max(ratios)) if ratios else None,
        collisions=sum(r.collisions for r in results),
        min_clearance_m=min((r.min_clearance_m for r in results), default=math.inf),
        replan_median_ms=float(np.median(replans)) if replans else None,
        replan_p95_ms=float(np.percentile(replans, 95)) if replans else None,
        roadmap_nodes=int(np.median([r.roadmap_nodes for r in results])) if results else 0,
        roadmap_edges=int(np.median([r.roadmap_edges for r in results])) if results else 0,
        realtime_factor=sim / wall if wall > 0 else math.inf)


class Progress:
    """A one-line progress bar on a terminal (plain lines otherwise)."""

    def __init__(self, total: int, stream: TextIO = sys.stderr, width: int = 30) -> None:
        self.total, self.done, self.stream, self.width = total, 0, stream, width
        self.tty = getattr(stream, "isatty", lambda: False)()

    def step(self, label: str) -> None:
        self.done += 1
        filled = int(self.width * self.done / max(self.total, 1))
        line = f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} {label}"
        if self.tty:
            self.stream.write("\r" + line[:100].ljust(100))
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _fmt(value: float | None, spec: str) -> str:
    width = int(spec.split(".")[0])
    return "-".rjust(width) if value is None else format(value, spec)


def bench_planners(planners_text: str, scenarios_text: str, seed: int, jobs: int,
                   json_path: Path | None, out: TextIO = sys.stdout) -> int:
    planners = parse_planners(planners_text)
    sources = resolve_scenarios(scenarios_text, seed)
    progress = Progress(len(sources))
    by_scenario: dict[str, list[MissionResult]] = {}
    if jobs > 1 and len(sources) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(fly_scenario, s, planners): s.name for s in sources}
            for future in as_completed(futures):
                name = futures[future]
                by_scenario[name] = future.result()
                progress.step(name)
    else:
        for s in sources:
            by_scenario[s.name] = fly_scenario(s, planners)
            progress.step(s.name)
    rows = []
    for i, kind in enumerate(planners):
        rows.append(summarise(kind, [by_scenario[s.name][i] for s in sources]))
    _print_table(rows, len(sources), out)
    for s in sources:
        for r in by_scenario[s.name]:
            if not r.success:
                print(f"  {r.planner:9s} {r.scenario}: {r.reason}", file=out)
    if json_path is not None:
        doc = {"seed": seed, "scenarios": [s.name for s in sources], "planners": {}}
        for i, (kind, row) in enumerate(zip(planners, rows)):
            entry = asdict(row)
            entry["scenarios"] = {s.name: _scenario_entry(by_scenario[s.name][i])
                                  for s in sources}
            doc["planners"][kind.value] = entry
        json_path.write_text(json.dumps(doc, indent=2, default=_json_default))
    return 0


def _scenario_entry(r: MissionResult) -> dict:
    return {"success": r.success, "completion_time_s": r.completion_time_s,
            "oracle_time_s": r.oracle_time_s, "time_ratio": r.time_ratio,
            "goals_reached": r.goals_reached, "goals": r.goals, "collisions": r.collisions,
            "min_clearance_m": r.min_clearance_m, "path_length_m": r.path_length_m,
            "reason": r.reason, "stalled_at_m": r.stalled_at_m,
            "replans": len(r.replan_ms), "realtime_factor": r.realtime_factor}


def _json_default(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f"not JSON: {type(value).__name__}")


def _print_table(rows: Sequence[PlannerRow], n_scenarios: int, out: TextIO) -> None:
    print(f"planners on {n_scenarios} scenario(s); times as a ratio to the oracle's "
          "(its path at the UGV's top speed)", file=out)
    head = (f"{'planner':10s}{'success':>8s}{'time x':>8s}{'worst x':>9s}{'collis.':>8s}"
            f"{'min clr':>9s}{'replan ms':>11s}{'p95 ms':>8s}{'roadmap':>14s}{'RT factor':>11s}")
    print(head, file=out)
    for r in rows:
        roadmap = f"{r.roadmap_nodes}/{r.roadmap_edges}" if r.roadmap_nodes else "-"
        print(f"{r.planner:10s}{r.success_rate:7.0%} {_fmt(r.time_ratio_median, '7.2f')} "
              f"{_fmt(r.time_ratio_worst, '8.2f')} {r.collisions:7d} "
              f"{r.min_clearance_m:7.2f} m {_fmt(r.replan_median_ms, '10.1f')} "
              f"{_fmt(r.replan_p95_ms, '7.1f')} {roadmap:>13s} {r.realtime_factor:9.1f}x",
              file=out)
