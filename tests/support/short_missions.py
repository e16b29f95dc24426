"""The short scenarios made for the system tests (tests/support/scenarios): a test of the
run's machinery, a fault or a benchmark's shell flies the smallest mission that shows what it
checks; the paper's mission is flown once, by test_run.py's ``adp_run``."""

from __future__ import annotations

from pathlib import Path

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
#: two goals past one obstacle, about 23 simulated s from the mission's start
SHORT = str(SCENARIOS / "short.toml")
#: four close goals round one obstacle, the last leg longer than the UAV's heartbeat timeout
SHORT_FOUR = str(SCENARIOS / "short_four.toml")
#: a C-shaped cup between goal 1 and goal 2, where the potential field stalls
SHORT_CUP = str(SCENARIOS / "short_cup.toml")
#: a wall whose one opening the UAV's features close until the UGV looks
SHORT_PASSAGE = str(SCENARIOS / "short_passage.toml")
#: two goals and two targets, one of them moving
SHORT_TARGETS = str(SCENARIOS / "short_targets.toml")
#: two goals and a stationary target off the rover's way: the UGV alone's search after its goals
SHORT_SEARCH = str(SCENARIOS / "short_search.toml")
