"""Shared fixtures: the paper scenario, free ports, and child processes ended by pid."""

from __future__ import annotations

import pytest

from vehicles.scenario import load_scenario
from sitl.system.launcher import ProcessGroup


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
