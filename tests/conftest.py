"""Shared fixtures: the paper scenario, free ports, and child processes ended by pid."""

from __future__ import annotations

import pytest

from vehicles.scenario import load_scenario
from sitl.run.launcher import ProcessGroup


@pytest.fixture(scope="session")
def paper():
    return load_scenario("paper")


@pytest.fixture
def processes(tmp_path):
    """A ProcessGroup whose children are stopped by pid at teardown, pass or fail."""
    group = ProcessGroup(log_dir=tmp_path / "logs")
    try:
        yield group
    finally:
        group.stop_all(timeout_s=5.0)


#: the test files that fly whole missions with real processes, the longest first: the two
#: workers take them at the start and the short tests fill the gaps after, so that neither
#: ends its share long before the other
LONG_FIRST = ("tests/sitl/run/test_run_faults.py", "tests/sitl/run/test_run_disturbed.py",
              "tests/sitl/run/test_run_missions.py", "tests/sitl/run/test_ardupilot.py",
              "tests/sitl/run/test_run.py", "tests/sitl/bench/test_bench.py",
              "tests/sitl/bench/test_soak.py", "tests/sitl/bench/test_bench_faults.py")


def pytest_collection_modifyitems(session, config, items) -> None:
    """Run the files of LONG_FIRST before the others (each file's tests kept in order)."""
    def rank(item) -> int:
        path = item.nodeid.split("::", 1)[0]
        return LONG_FIRST.index(path) if path in LONG_FIRST else len(LONG_FIRST)
    items.sort(key=rank)  # stable: the order within a rank stays
