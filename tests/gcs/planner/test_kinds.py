"""gcs.planner.kinds: the planners by name, as light as a shell needs, agreeing with the planners."""

from __future__ import annotations

import subprocess
import sys

import pytest

from gcs.planner.kinds import PlannerKind, map_policy_name
from gcs.planner.planners import map_policy_of


@pytest.mark.parametrize("kind", list(PlannerKind))
def test_each_planners_map_is_the_one_its_name_says(kind):
    policy = map_policy_of(kind)
    assert map_policy_name(kind) == (None if policy is None else policy.value)
    assert map_policy_name(kind.value) == map_policy_name(kind)


def test_choosing_a_planner_loads_none_of_them():
    done = subprocess.run([sys.executable, "-c", "import sys, gcs.planner.kinds, sitl.run.main; "
                           "print('gcs.planner.planners' in sys.modules, 'numba' in sys.modules)"],
                          capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["False", "False"], done.stdout + done.stderr
