"""``coopnav bench planners``: every planner on every scenario, in the deterministic harness.

Each scenario is flown once per planner by :func:`sitl.sim.missionsim.run_mission` (both vehicles,
both sensors, fusion, planner and mission manager in one process); the oracle's time for the
scenario (its shortest collision-free path at the UGV's top speed) is the yardstick. One row per
planner: success rate, median and worst completion time as a ratio to the oracle's time,
collisions, minimum clearance, replan latency (median and p95), roadmap size and the in-process
real-time factor. Scenarios run in ``--jobs`` worker processes, one scenario (all planners) a job.
A scenario the oracle finds no path through is skipped: one line after the table says which and
why, and the rows count the scenarios flown.
"""

from __future__ import annotations

import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from functools import partial
from typing import Callable, Sequence, TextIO

import numpy as np

from gcs.planner.planners import OraclePlanner
from gcs.planner.records import PlanError
from gcs.planner.kinds import PlannerKind
from sitl.scenarios.generator import Family, generate, scenario_toml
from sitl.sim.missionsim import MissionResult, run_mission
from vehicles.scenario import ScenarioError, load_scenario, parse_scenario, resolve_scenario


class BenchError(ValueError):
    """A ``--planner`` or ``--scenarios`` value that names nothing runnable."""


@dataclass(frozen=True)
class ScenarioSource:
    """One scenario to fly: its name and its TOML text (text crosses process boundaries), where
    it came from, and how a report names it (its file's name, or a generated one's name)."""

    name: str
    text: str
    source: str
    label: str


@dataclass(frozen=True)
class Skipped:
    """A scenario not flown: the oracle finds no path through its goals."""

    scenario: str
    source: str
    reason: str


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


#: ``<prefix>:N`` in ``--scenarios``: N generated scenarios of the family
GENERATED = {"random": Family.MIXED, "passage": Family.PASSAGE, "targets": Family.TARGETS}


def resolve_scenarios(text: str, seed: int) -> list[ScenarioSource]:
    """``paper,random:50,passage:20,dir/,file.toml``: built-in names, N generated scenarios
    (from ``seed``; ``random`` the mixed family, ``passage`` the wall with one opening,
    ``targets`` the mixed family with targets),
    directories (every ``*.toml`` in them) and files."""
    out: list[ScenarioSource] = []
    for item in filter(None, (t.strip() for t in text.split(","))):
        prefix, colon, number = item.partition(":")
        if colon and prefix in GENERATED:
            try:
                count = int(number)
            except ValueError:
                count = -1
            if count < 1:
                raise BenchError(f"--scenarios: {item!r}: expected {prefix}:N with N >= 1")
            out += [ScenarioSource(s.name, scenario_toml(s), f"{prefix} seed {seed}", s.name)
                    for s in generate(count, seed, family=GENERATED[prefix])]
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
                                      str(resolved), resolved.name))
    if not out:
        raise BenchError("--scenarios: expected scenario names, files, directories, random:N "
                         "or passage:N")
    return out


def fly_scenario(source: ScenarioSource, planners: Sequence[PlannerKind]
                 ) -> list[MissionResult] | Skipped:
    """Every planner on one scenario (the oracle built once for all of them), or why not."""
    scenario = parse_scenario(source.text, source=source.source)
    try:
        oracle = OraclePlanner.for_scenario(scenario)
    except PlanError as exc:
        return Skipped(source.label, source.source, str(exc))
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
    #: test decisions made, and openings confirmed and abandoned, over all missions
    tests: int = 0
    openings_confirmed: int = 0
    openings_abandoned: int = 0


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
        realtime_factor=sim / wall if wall > 0 else math.inf,
        tests=sum(r.tests for r in results),
        openings_confirmed=sum(r.openings_confirmed for r in results),
        openings_abandoned=sum(r.openings_abandoned for r in results))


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


def fly_all(sources: Sequence[ScenarioSource],
            fly: Callable[[ScenarioSource], list[MissionResult] | Skipped], jobs: int
            ) -> list[list[MissionResult] | Skipped]:
    """``fly`` on every source, in ``jobs`` worker processes when more than one, with the
    progress on stderr; the outcomes in the sources' order."""
    progress = Progress(len(sources))
    outcome: list = [None] * len(sources)
    if jobs > 1 and len(sources) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(fly, s): i for i, s in enumerate(sources)}
            for future in as_completed(futures):
                i = futures[future]
                outcome[i] = future.result()
                progress.step(sources[i].name)
    else:
        for i, s in enumerate(sources):
            outcome[i] = fly(s)
            progress.step(s.name)
    return outcome


def bench_planners(planners_text: str, scenarios_text: str, seed: int, jobs: int,
                   json_path: Path | None, out: TextIO = sys.stdout) -> int:
    planners = parse_planners(planners_text)
    sources = resolve_scenarios(scenarios_text, seed)
    outcome = fly_all(sources, partial(fly_scenario, planners=planners), jobs)
    skipped = [o for o in outcome if isinstance(o, Skipped)]
    flown = {s.name: o for s, o in zip(sources, outcome) if isinstance(o, list)}
    rows = [summarise(kind, [results[i] for results in flown.values()])
            for i, kind in enumerate(planners)]
    _print_table(rows, len(flown), len(skipped), out)
    for skip in skipped:
        print(f"  skipped {skip.scenario}: {skip.reason}", file=out)
    for results in flown.values():
        for r in results:
            if not r.success:
                print(f"  {r.planner:9s} {r.scenario}: {r.reason}", file=out)
    if json_path is not None:
        doc = {"seed": seed, "scenarios": list(flown), "planners": {},
               "skipped": [asdict(skip) for skip in skipped]}
        for i, (kind, row) in enumerate(zip(planners, rows)):
            entry = asdict(row)
            entry["scenarios"] = {name: _scenario_entry(results[i])
                                  for name, results in flown.items()}
            doc["planners"][kind.value] = entry
        json_path.write_text(json.dumps(doc, indent=2, default=_json_default))
    return 0


def _scenario_entry(r: MissionResult) -> dict:
    return {"success": r.success, "completion_time_s": r.completion_time_s,
            "oracle_time_s": r.oracle_time_s, "time_ratio": r.time_ratio,
            "goals_reached": r.goals_reached, "goals": r.goals, "collisions": r.collisions,
            "min_clearance_m": r.min_clearance_m, "path_length_m": r.path_length_m,
            "reason": r.reason, "stalled_at_m": r.stalled_at_m,
            "replans": len(r.replan_ms), "realtime_factor": r.realtime_factor,
            "tests": r.tests, "openings_confirmed": r.openings_confirmed,
            "openings_abandoned": r.openings_abandoned}


def _json_default(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f"not JSON: {type(value).__name__}")


def _print_table(rows: Sequence[PlannerRow], n_scenarios: int, n_skipped: int,
                 out: TextIO) -> None:
    skipped = f" ({n_skipped} skipped: no oracle path)" if n_skipped else ""
    print(f"planners on {n_scenarios} scenario(s){skipped}; times as a ratio to the oracle's "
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
    for r in rows:
        if r.tests:
            print(f"{r.planner:10s}test decisions {r.tests}, openings confirmed "
                  f"{r.openings_confirmed}, abandoned {r.openings_abandoned}", file=out)
