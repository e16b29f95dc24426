"""``coopnav bench targets``: the team's search, tracking and pursuit of targets against two
baselines, in the deterministic harness.

Each scenario is flown by :func:`sitl.sim.missionsim.run_mission` three ways:

- ``adp``: the team. The UAV pre-flies the UGV's path and searches the ground not yet covered,
  the fusion node tracks what both sensors detect, and the ADP planner pursues a track when its
  information value is worth the detour (:mod:`gcs.planner.targets`), the UAV over it until the
  UGV has measured it;
- ``ugv-only``: the UGV alone with the same planner (no UAV: only its own detections);
- ``lawnmower``: both vehicles sweep a fixed pattern (the UAV from the start, the UGV once its
  goals are reached), with no pursuit.

A scenario without targets (``random:N``, a file) is given the ``targets`` family's targets
(:func:`~sitl.scenarios.generator.with_targets`, from the bench's seed and the scenario's place
in the list). Success is every goal visited, every target detected and each measured by the
UGV's sensor, with no collision. One row per planner: success rate, the fraction of targets
detected, the median time to the first detection, the median fraction of the mission under
track, and the median track RMS error; ``adp`` first.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence, TextIO

import numpy as np

from gcs.log.targets import TargetMeasures, summary
from gcs.planner.planners import OraclePlanner
from gcs.planner.records import PlanError
from gcs.planner.kinds import PlannerKind
from gcs.station.missionrecords import ManagerConfig, SearchMode
from sitl.bench.planners import ScenarioSource, Skipped, _json_default, fly_all, resolve_scenarios
from sitl.sim.missionsim import MissionResult, run_mission
from sitl.scenarios.generator import scenario_toml, with_targets
from vehicles.scenario import parse_scenario

#: the ways the targets are searched for, in the table's order
WAYS = ("adp", "ugv-only", "lawnmower")


@dataclass(frozen=True)
class TargetRow:
    way: str
    missions: int
    success_rate: float
    detected_fraction: float | None
    ugv_measured_fraction: float | None
    first_detection_s_median: float | None
    tracked_fraction_median: float | None
    track_rmse_m_median: float | None


def give_targets(sources: Sequence[ScenarioSource], seed: int) -> list[ScenarioSource]:
    """Each source, a scenario without targets given the ``targets`` family's (drawn from
    ``seed`` and its place); one with no room for them is left as it is."""
    out = []
    for i, source in enumerate(sources):
        scenario = parse_scenario(source.text, source=source.source)
        if not scenario.targets:
            drawn = with_targets(np.random.default_rng([seed, i]), scenario)
            if drawn is not None:
                source = replace(source, text=scenario_toml(drawn))
        out.append(source)
    return out


def fly_ways(source: ScenarioSource) -> list[MissionResult] | Skipped:
    """The scenario flown each of the WAYS (the oracle built once for all), or why not."""
    scenario = parse_scenario(source.text, source=source.source)
    try:
        oracle = OraclePlanner.for_scenario(scenario)
    except PlanError as exc:
        return Skipped(source.label, source.source, str(exc))
    adp = PlannerKind.ADP
    return [run_mission(scenario, adp, oracle=oracle),
            run_mission(scenario, adp, oracle=oracle, with_uav=False),
            run_mission(scenario, adp, oracle=oracle,
                        config=ManagerConfig(search=SearchMode.LAWNMOWER))]


def row_of(way: str, results: Sequence[MissionResult]) -> TargetRow:
    pooled: list[TargetMeasures] = [m for r in results for m in r.targets]
    s = summary(pooled)
    return TargetRow(way, len(results),
                     sum(r.success for r in results) / len(results) if results else 0.0,
                     s["detected_fraction"], s["ugv_measured_fraction"],
                     s["first_detection_s_median"], s["tracked_fraction_median"],
                     s["track_rmse_m_median"])


def bench_targets(scenarios_text: str, seed: int, jobs: int, json_path: Path | None,
                  out: TextIO = sys.stdout) -> int:
    sources = give_targets(resolve_scenarios(scenarios_text, seed), seed)
    outcome = fly_all(sources, fly_ways, jobs)
    skipped = [o for o in outcome if isinstance(o, Skipped)]
    flown = {s.name: o for s, o in zip(sources, outcome) if isinstance(o, list)}
    rows = [row_of(way, [results[i] for results in flown.values()])
            for i, way in enumerate(WAYS)]
    _print_table(rows, len(flown), out)
    for skip in skipped:
        print(f"  skipped {skip.scenario}: {skip.reason}", file=out)
    for results in flown.values():
        for way, r in zip(WAYS, results):
            if not r.success:
                print(f"  {way:9s} {r.scenario}: {_failure(r)}", file=out)
    if json_path is not None:
        doc = {"seed": seed, "scenarios": list(flown), "planners": {},
               "skipped": [vars(skip) for skip in skipped]}
        for i, (way, row) in enumerate(zip(WAYS, rows)):
            entry = dict(vars(row))
            entry["scenarios"] = {name: _scenario_entry(results[i])
                                  for name, results in flown.items()}
            doc["planners"][way] = entry
        json_path.write_text(json.dumps(doc, indent=2, default=_json_default))
    return 0


def _failure(r: MissionResult) -> str:
    """Why a mission failed: the manager's reason, and the targets left undone."""
    missed = [f"target {m.index + 1} " + ("undetected" if not m.detected else
                                          "not measured by the UGV")
              for m in r.targets if not (m.detected and m.ugv_measured)]
    return "; ".join([r.reason] + missed)


def _scenario_entry(r: MissionResult) -> dict:
    entry = dict(vars(row_of("", [r])))
    del entry["way"], entry["missions"]
    entry.update(success=r.success, reason=r.reason, goals_reached=r.goals_reached,
                 goals=r.goals, collisions=r.collisions,
                 completion_time_s=r.completion_time_s,
                 targets=[vars(m) for m in r.targets])
    return entry


def _fmt(value: float | None, spec: str, scale: float = 1.0) -> str:
    width = int(spec.split(".")[0])
    return "-".rjust(width) if value is None else format(value * scale, spec)


def _print_table(rows: Sequence[TargetRow], n_scenarios: int, out: TextIO) -> None:
    print(f"targets on {n_scenarios} scenario(s): success = every goal, every target detected "
          "and measured by the UGV, no collision", file=out)
    print(f"{'way':11s}{'success':>8s}{'detected':>10s}{'UGV meas.':>11s}{'1st det. s':>12s}"
          f"{'tracked':>9s}{'RMS m':>8s}", file=out)
    for r in rows:
        print(f"{r.way:11s}{r.success_rate:7.0%} {_fmt(r.detected_fraction, '8.0f', 100)}% "
              f"{_fmt(r.ugv_measured_fraction, '9.0f', 100)}% "
              f"{_fmt(r.first_detection_s_median, '11.1f')} "
              f"{_fmt(r.tracked_fraction_median, '7.0f', 100)}% "
              f"{_fmt(r.track_rmse_m_median, '7.3f')}", file=out)
