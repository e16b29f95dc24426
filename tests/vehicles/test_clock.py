"""How times are shown: goal times rounded up to the round, mission-relative times said so."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from vehicles.clock import QUANTUM_S, completion_text, goal_times_text, reached_by_s


@pytest.mark.parametrize("t_s, shown", [(59.722, 59.8), (59.8, 59.8), (59.80000000001, 59.8),
                                        (0.0, 0.0), (27.401, 27.5), (106.6, 106.6)])
def test_a_moment_is_shown_as_the_end_of_its_round(t_s, shown):
    assert reached_by_s(t_s) == pytest.approx(shown, abs=1e-9)


@given(st.floats(min_value=0.0, max_value=1e6, allow_nan=False))
def test_the_shown_time_is_never_before_the_moment_and_less_than_a_round_after(t_s):
    shown = reached_by_s(t_s)
    assert t_s - 1e-5 <= shown < t_s + QUANTUM_S


def test_goal_times_and_a_mission_time_read_as_everywhere():
    assert goal_times_text([27.43, 59.72, 78.0]) == "27.5, 59.8, 78.0 s"
    assert goal_times_text([]) == "-"
    assert completion_text(97.06, 9.5) == "97.1 s after the start at t = 9.5 s"
